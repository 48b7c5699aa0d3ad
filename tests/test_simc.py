"""Tests for Skogestad's SIMC rules (Skogestad 2003, J. Process Control 13:291-309)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from gpcpid.analysis.margins import loop_margins
from gpcpid.control.pid import pid_tf
from gpcpid.errors import InputError
from gpcpid.tuning.simc import SimcDesign, series_to_parallel, simc_gains


def _parallel(kc: float, ti: float, td: float) -> tuple[float, float, float]:
    # Kc (1 + 1/(ti s)) (1 + td s) = Kc (1 + td/ti) + Kc/(ti s) + Kc td s
    return kc * (1 + td / ti), kc / ti, kc * td


def _check(d: SimcDesign, kc: float, ti: float, td: float) -> None:
    assert d.kc == pytest.approx(kc, rel=1e-12)
    assert d.tau_i == pytest.approx(ti, rel=1e-12)
    assert d.tau_d == pytest.approx(td, rel=1e-12, abs=1e-15)
    kp, ki, kd = _parallel(kc, ti, td)
    assert d.gains.kp == pytest.approx(kp, rel=1e-12)
    assert d.gains.ki == pytest.approx(ki, rel=1e-12)
    assert d.gains.kd == pytest.approx(kd, rel=1e-12, abs=1e-15)


def test_stable_second_order_tau_i_limited() -> None:
    # g = 1/((s+0.5)(s+2)) e^{-0.1 s} = 1/((2s+1)(0.5s+1)) e^{-0.1s}: k = 1, tau1 = 2, tau2 = 0.5
    # tau_c = theta = 0.1: Kc = tau1/(k (tau_c+theta)) = 2/0.2 = 10,
    # tauI = min(tau1, 4 (tau_c+theta)) = min(2, 0.8) = 0.8, tauD = tau2 = 0.5
    d = simc_gains(c=1.0, d=0.0, a=0.5, b=2.0, delay=0.1)
    assert d.form == "stable" and d.tau_c == 0.1 and d.theta == 0.1
    assert (d.gain, d.tau1, d.tau2) == pytest.approx((1.0, 2.0, 0.5))
    _check(d, 10.0, 0.8, 0.5)
    # kp = 10 (1 + 0.5/0.8) = 16.25, ki = 12.5, kd = 5
    assert (d.gains.kp, d.gains.ki, d.gains.kd) == pytest.approx((16.25, 12.5, 5.0))


def test_stable_second_order_tau_i_equals_tau1() -> None:
    # same plant, theta = 1: Kc = 2/(1*2) = 1, tauI = min(2, 8) = 2, tauD = 0.5;
    # pole order does not matter (a and b swapped)
    d = simc_gains(c=1.0, d=0.0, a=2.0, b=0.5, delay=1.0)
    _check(d, 1.0, 2.0, 0.5)


def test_second_order_plus_delay_by_hand() -> None:
    # a second-order-plus-delay model as produced by Skogestad's half rule,
    # g = k e^{-theta s}/((tau1 s+1)(tau2 s+1)) with k = 1, tau1 = 2, tau2 = 1.22, theta = 0.77:
    # tau_c = theta: Kc = 2/(2*0.77) = 1.2987, tauI = min(2, 6.16) = 2, tauD = 1.22
    a, b = 1 / 2.0, 1 / 1.22
    d = simc_gains(c=a * b, d=0.0, a=a, b=b, delay=0.77)
    _check(d, 2 / 1.54, 2.0, 1.22)


def test_integrating_with_lag_roll_plant() -> None:
    # high-altitude roll channel: 0.02/(s (s+0.1)) e^{-0.05 s} = k'/(s (tau2 s + 1)) with
    # k' = c/b = 0.2, tau2 = 1/b = 10; tau_c = theta = 0.05:
    # Kc = 1/(k' (tau_c+theta)) = 1/(0.2*0.1) = 50, tauI = 4*0.1 = 0.4, tauD = 10
    d = simc_gains(c=0.02, d=0.0, a=0.0, b=0.1, delay=0.05)
    assert d.form == "integrating" and d.tau1 == math.inf
    assert d.gain == pytest.approx(0.2) and d.tau2 == pytest.approx(10.0)
    _check(d, 50.0, 0.4, 10.0)
    # the integrator may be either pole
    d2 = simc_gains(c=0.02, d=0.0, a=0.1, b=0.0, delay=0.05)
    _check(d2, 50.0, 0.4, 10.0)


def test_double_integrator() -> None:
    # k''/s^2 with k'' = 2, theta = 0.5, tau_c = theta:
    # Kc = 1/(k'' 4 (tau_c+theta)^2) = 1/(2*4*1) = 0.125, tauI = tauD = 4 (tau_c+theta) = 4
    d = simc_gains(c=2.0, d=0.0, a=0.0, b=0.0, delay=0.5)
    assert d.form == "double-integrating"
    _check(d, 0.125, 4.0, 4.0)
    assert d.gains.kp == pytest.approx(0.25)


def test_explicit_tau_c_and_zero_delay() -> None:
    # tau_c = 0.3, theta = 0: Kc = 1/(k' tau_c) = 1/(0.2*0.3), tauI = 1.2
    d = simc_gains(c=0.02, d=0.0, a=0.0, b=0.1, delay=0.0, tau_c=0.3, tf=0.0)
    _check(d, 1 / 0.06, 1.2, 10.0)
    assert d.tau_c == 0.3 and d.gains.tf == 0.0


def test_negative_gain_gives_negative_kc() -> None:
    d = simc_gains(c=-1.0, d=0.0, a=0.5, b=2.0, delay=0.1)
    _check(d, -10.0, 0.8, 0.5)


@pytest.mark.parametrize(
    ("args", "rule", "form", "gain", "tau1", "tau2"),
    [
        # T3: T0 = 0.3 <= tau_fast = 1 -> tau0 = 1; T0 < 5 theta = 0.5:
        # tau0~ = min(1, 0.5) = 0.5, factor (0.5/1)/((0.5-0.3)s+1):
        # g ~ 1 * 0.5/((0.2 s+1)(s+0.5)) = 1/((2s+1)(0.2s+1))
        ((1.0, 0.3, 0.5, 1.0, 0.1), "T3", "stable", 1.0, 2.0, 0.2),
        # T2: T0 = 1, tau0 = 2 (closest larger), T0 >= 5 theta: (s+1)/(2s+1) ~ 1/2:
        # g ~ 1/(s+0.1) = 10/(10 s+1)
        ((1.0, 1.0, 0.1, 0.5, 0.1), "T2", "stable", 10.0, 10.0, 0.0),
        # T1: T0 = 5 exceeds both (2, 1) -> tau0 = 2 >= theta: (5s+1)/(2s+1) ~ 5/2:
        # g ~ 5/(s+1)
        ((1.0, 5.0, 0.5, 1.0, 0.1), "T1", "stable", 5.0, 1.0, 0.0),
        # T1a: T0 = 0.5 >= theta = 0.3 >= tau0 = 0.25: factor T0/theta:
        # g ~ 0.25 * (0.5/0.3)/(s+5)
        ((1.0, 0.5, 4.0, 5.0, 0.3), "T1a", "stable", 0.25 * 0.5 / 0.3 / 5, 0.2, 0.0),
        # T1b: theta = 1 >= T0 = 0.5 >= tau0 = 0.25: factor 1 (DC gain kept): g ~ 0.25/(s+5)
        ((1.0, 0.5, 4.0, 5.0, 1.0), "T1b", "stable", 0.05, 0.2, 0.0),
        # integrator + zero, tau0 = inf, T0 = 2 >= 5 theta: (2s+1)/s ~ 2 -> g ~ 2/(s+1)
        ((1.0, 2.0, 0.0, 1.0, 0.1), "T2", "stable", 2.0, 1.0, 0.0),
        # double integrator + zero, T3 with tau0 = inf: tau0~ = 5 theta = 0.5:
        # (0.3 s+1)/s ~ 0.5/(0.2 s+1) -> g ~ 0.5/(s (0.2 s+1))
        ((1.0, 0.3, 0.0, 0.0, 0.1), "T3", "integrating", 0.5, math.inf, 0.2),
    ],
)
def test_lhp_zero_rules(args: tuple[float, ...], rule: str, form: str, gain: float,
                        tau1: float, tau2: float) -> None:
    c, dd, a, b, L = args
    d = simc_gains(c, dd, a, b, L)
    assert d.zero_rule == rule
    assert d.form == form
    assert d.gain == pytest.approx(gain, rel=1e-12)
    assert d.tau1 == pytest.approx(tau1, rel=1e-12)
    assert d.tau2 == pytest.approx(tau2, rel=1e-12, abs=1e-15)


def test_zero_free_model_has_no_rule() -> None:
    assert simc_gains(1.0, 0.0, 1.0, 2.0, 0.1).zero_rule is None


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"c": 0.0}, "c"),
        ({"c": math.nan}, "c"),
        ({"d": math.inf}, "d"),
        ({"d": -0.5}, "d"),  # right-half-plane zero at s = 2
        ({"a": -0.1}, "a"),
        ({"b": math.nan}, "b"),
        ({"delay": -0.01}, "delay"),
        ({"delay": 0.0}, "tau_c"),
        ({"tau_c": 0.0}, "tau_c"),
        ({"tau_c": -1.0}, "tau_c"),
        ({"tau_c": math.inf}, "tau_c"),
        ({"tf": -0.01}, "tf"),
    ],
)
def test_errors(kwargs: dict[str, float], field: str) -> None:
    args = {"c": 1.0, "d": 0.0, "a": 0.0, "b": 1.0, "delay": 0.1} | kwargs
    with pytest.raises(InputError) as exc:
        simc_gains(**args)
    assert exc.value.field == field
    assert str(exc.value).startswith(f"{field}: ")
    assert "\n" not in str(exc.value)


def test_rhp_zero_message() -> None:
    with pytest.raises(InputError, match="right-half-plane zero"):
        simc_gains(1.0, -0.5, 0.0, 1.0, 0.1)


def test_series_to_parallel() -> None:
    g = series_to_parallel(2.0, 4.0, 1.0, tf=0.0)
    assert (g.kp, g.ki, g.kd, g.tf) == (2.5, 0.5, 2.0, 0.0)
    with pytest.raises(InputError, match="tau_i"):
        series_to_parallel(1.0, 0.0, 1.0)


def _continuous_margins(kp: float, ki: float, kd: float, G: control.TransferFunction,
                        L: float) -> tuple[float, float]:
    # (python-control's FRD margins cost grows fast with the grid; 2001 points suffice here)
    w = np.geomspace(1e-2, 1e3, 2001)
    s = 1j * w
    Lw = (kp + ki / s + kd * s) * np.asarray(G(s)) * np.exp(-s * L)
    gm, pm, *_ = control.stability_margins(control.frd(Lw, w))
    return float(gm), float(pm)


def test_integrating_plus_delay_closed_loop() -> None:
    # roll-like plant 3.5/(s (s+10)) e^{-0.05 s}: k' = 0.35, tau2 = 0.1. With tf = 0 the ideal
    # series PID cancels the lag exactly, leaving Kc (1 + 1/(4*2 theta s)) k' e^{-theta s}/s,
    # for which tight SIMC (tau_c = theta) gives GM = 2.96 and PM = 46.9 deg (Skogestad's
    # values for integrating processes).
    c, b, L = 3.5, 10.0, 0.05
    d = simc_gains(c, 0.0, 0.0, b, L, tf=0.0)
    G = control.tf([c], [1, b, 0])
    gm, pm = _continuous_margins(d.gains.kp, d.gains.ki, d.gains.kd, G, L)
    assert gm == pytest.approx(2.96, abs=0.01)
    assert pm == pytest.approx(46.9, abs=0.1)
    assert 45.0 <= pm <= 60.0
    # closed-loop poles (delay by a high-order Pade approximant) are all stable
    g = d.gains
    C = control.tf([g.kd, g.kp, g.ki], [1, 0])
    num, den = control.pade(L, 10)
    T = control.feedback(C * G * control.tf(num, den), 1)
    assert np.all(T.poles().real < 0)


def test_integrating_plus_delay_sampled_loop() -> None:
    # the same design run as the project's discrete PID at Ts = 0.005 with the exact
    # sampled-data margins: a little less phase (ZOH ~ Ts/2 extra delay, filter tf) but
    # still in the SIMC range
    c, b, L, Ts = 3.5, 10.0, 0.05, 0.005
    d = simc_gains(c, 0.0, 0.0, b, L, tf=0.002)
    _, Cy = pid_tf(d.gains, Ts)
    m = loop_margins(Cy, control.tf([c], [1, b, 0]), L, Ts)
    assert 38.0 <= m.phase_deg <= 50.0
    assert m.gain_db > 6.0
    assert m.delay_s > 0.02
