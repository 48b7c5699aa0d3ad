"""Tests for Ziegler–Nichols ultimate-gain tuning on the exact (delayed) response."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import fsolve

from gpcpid.control.pid import PidGains
from gpcpid.errors import InputError
from gpcpid.tuning.ziegler_nichols import (
    UltimatePoint,
    ZieglerNicholsDesign,
    ultimate_point,
    zn_gains,
    zn_table,
)


def test_third_order_lag_textbook() -> None:
    # 1/(s+1)^3: -3 atan(w) = -pi -> w = sqrt(3); |G| = (1 + 3)^(-3/2) = 1/8
    up = ultimate_point(control.tf([1], [1, 3, 3, 1]))
    assert up.wu == pytest.approx(math.sqrt(3), rel=1e-9)
    assert up.ku == pytest.approx(8.0, rel=1e-9)
    assert up.tu == pytest.approx(2 * math.pi / math.sqrt(3), rel=1e-9)


def test_first_order_plus_delay_against_fsolve() -> None:
    # e^{-s}/(s+1): w + atan(w) = pi, Ku = sqrt(1 + w^2)
    w = float(fsolve(lambda x: x + np.arctan(x) - np.pi, 2.0, xtol=1e-14)[0])
    up = ultimate_point(control.tf([1], [1, 1]), delay=1.0)
    assert up.wu == pytest.approx(w, rel=1e-9)
    assert up.ku == pytest.approx(math.sqrt(1 + w * w), rel=1e-9)
    assert up.tu == pytest.approx(2 * math.pi / w, rel=1e-9)


@pytest.mark.parametrize("L", [0.01, 0.3, 2.0])
def test_integrator_with_delay(L: float) -> None:
    # e^{-Ls}/s: -pi/2 - w L = -pi -> wu = pi/(2L); |G| = 1/wu -> Ku = pi/(2L)
    up = ultimate_point(control.tf([1], [1, 0]), delay=L)
    assert up.wu == pytest.approx(math.pi / (2 * L), rel=1e-9)
    assert up.ku == pytest.approx(math.pi / (2 * L), rel=1e-9)


def test_roll_plant_integrator_lag_delay() -> None:
    # c e^{-Ls}/(s (s + A2)): atan(w/A2) + w L = pi/2; Ku = w sqrt(w^2 + A2^2)/c
    c, A2, L = 0.35, 0.1, 0.03
    w = float(fsolve(lambda x: np.arctan(x / A2) + x * L - np.pi / 2, 10.0, xtol=1e-14)[0])
    up = ultimate_point(control.tf([c], [1, A2, 0]), delay=L)
    assert up.wu == pytest.approx(w, rel=1e-9)
    assert up.ku == pytest.approx(w * math.hypot(w, A2) / c, rel=1e-9)


def test_rhp_zero_phase_branch() -> None:
    # (1 - s)/(s + 1)^2: phase -3 atan(w) (the zero lags like a pole), |G| = 1/sqrt(1+w^2)
    up = ultimate_point(control.tf([-1, 1], [1, 2, 1]))
    assert up.wu == pytest.approx(math.sqrt(3), rel=1e-9)
    assert up.ku == pytest.approx(2.0, rel=1e-9)


def test_against_independent_unwrap() -> None:
    # a plant with a complex pole pair, a zero and a delay: compare with np.unwrap on a grid
    G = control.tf([2, 1], [1, 1.2, 4, 0.5])
    L = 0.2
    up = ultimate_point(G, L)
    w = np.linspace(1e-3, 20, 400001)
    resp = np.asarray(G(1j * w)) * np.exp(-1j * w * L)
    ph = np.unwrap(np.angle(resp))
    i = int(np.flatnonzero(ph < -np.pi)[0])
    assert up.wu == pytest.approx(w[i], abs=2 * (w[1] - w[0]))
    assert up.ku == pytest.approx(1 / abs(G(1j * up.wu)), rel=1e-12)


def test_crossing_is_exact_phase() -> None:
    G = control.tf([1], [1, 0.1, 0])
    up = ultimate_point(G, 0.03)
    val = complex(G(1j * up.wu)) * np.exp(-1j * up.wu * 0.03)
    assert abs(val.imag) <= 1e-12 * abs(val)
    assert val.real < 0
    assert abs(val) * up.ku == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize(
    ("num", "den", "delay"),
    [([1], [1, 1], 0.0), ([1], [1, 2, 1], 0.0), ([1], [1, 0], 0.0), ([1], [1, 0, 0], 0.0),
     ([1], [1, 0, 0], 0.1), ([1], [1, 0, 0, 0], 0.1)],
)
def test_no_crossing(num: list[float], den: list[float], delay: float) -> None:
    with pytest.raises(InputError) as exc:
        ultimate_point(control.tf(num, den), delay)
    msg = str(exc.value)
    assert msg.startswith("tf: ")
    assert "no -180 deg phase crossing" in msg and "simc" in msg
    assert "\n" not in msg


def test_bad_inputs() -> None:
    with pytest.raises(InputError, match="delay"):
        ultimate_point(control.tf([1], [1, 1]), -1.0)
    with pytest.raises(InputError, match="delay"):
        ultimate_point(control.tf([1], [1, 1]), math.nan)
    with pytest.raises(InputError, match="continuous"):
        ultimate_point(control.tf([1], [1, 0.5], 0.1))
    with pytest.raises(InputError, match="TransferFunction"):
        ultimate_point("1/(s+1)")
    with pytest.raises(InputError, match="positive low-frequency"):
        ultimate_point(control.tf([-1], [1, 1]), 1.0)
    with pytest.raises(InputError, match="imaginary axis"):
        ultimate_point(control.tf([1], [1, 0, 4]), 0.1)
    with pytest.raises(InputError, match="kind"):
        zn_gains(control.tf([1], [1, 3, 3, 1]), kind="pd")
    with pytest.raises(InputError, match="ku"):
        zn_table(0.0, 1.0)
    with pytest.raises(InputError, match="tu"):
        zn_table(1.0, math.inf)


def test_table() -> None:
    ku, tu = 8.0, 4.0
    p = zn_table(ku, tu, "p")
    assert (p.kp, p.ki, p.kd) == (4.0, 0.0, 0.0)
    pi = zn_table(ku, tu, "PI", tf=0.0)
    assert pi.kp == pytest.approx(3.6)
    assert pi.ki == pytest.approx(3.6 / (4.0 / 1.2))
    assert pi.kd == 0.0 and pi.tf == 0.0
    pid = zn_table(ku, tu, "pid")
    assert pid.kp == pytest.approx(4.8)
    assert pid.ki == pytest.approx(4.8 / 2.0)
    assert pid.kd == pytest.approx(4.8 * 0.5)
    assert pid.tf == 0.01


def test_zn_gains() -> None:
    d = zn_gains(control.tf([1], [1, 3, 3, 1]), kind="pid", tf=0.02)
    assert isinstance(d, ZieglerNicholsDesign)
    assert isinstance(d.ultimate, UltimatePoint)
    assert isinstance(d.gains, PidGains)
    assert d.kind == "pid"
    assert d.gains.kp == pytest.approx(0.6 * 8.0, rel=1e-9)
    assert d.gains.ki == pytest.approx(0.6 * 8.0 / (math.pi / math.sqrt(3)), rel=1e-9)
    assert d.gains.kd == pytest.approx(0.6 * 8.0 * 2 * math.pi / math.sqrt(3) / 8, rel=1e-9)
    assert d.gains.tf == 0.02


def test_zn_loop_is_stable() -> None:
    # the classic ZN PID on e^{-s}/(s+1)^2 gives a stable (if oscillatory) loop
    G = control.tf([1], [1, 2, 1])
    d = zn_gains(G, 1.0, "pid", tf=0.0)
    g = d.gains
    C = control.tf([g.kd, g.kp, g.ki], [1, 0])
    num, den = control.pade(1.0, 12)
    Lp = C * G * control.tf(num, den)
    poles = control.feedback(Lp, 1).poles()
    assert np.all(poles.real < 0)


def test_ultimate_points_against_reference_table() -> None:
    """Reference data in tests/data/zn_ultimate.csv (closed-form phase conditions, source named
    in the file): Ku to 1e-8 relative, Tu to 1e-8 relative."""
    import csv
    from pathlib import Path

    from gpcpid.lti.expr import parse_tf_control

    path = Path(__file__).parent / "data" / "zn_ultimate.csv"
    rows = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    table = list(csv.DictReader(rows))
    assert len(table) == 5
    for row in table:
        up = ultimate_point(parse_tf_control(row["tf"]), float(row["delay"]))
        assert up.ku == pytest.approx(float(row["ku"]), rel=1e-8), row
        assert up.tu == pytest.approx(float(row["tu"]), rel=1e-8), row
