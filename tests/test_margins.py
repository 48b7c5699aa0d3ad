"""Tests for the sampled-data loop margins with the exact plant delay."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcpid.analysis.freqresp import (
    controller_response,
    loop_frequency_response,
    plant_frequency_response,
)
from gpcpid.analysis.margins import (
    Margins,
    loop_margins,
    loop_margins_at_input,
    loop_margins_multi,
    margins_from_function,
    margins_from_response,
)
from gpcpid.control.pid import PidGains, pid_tf
from gpcpid.errors import InputError
from gpcpid.lti.zoh import delayed_ss

TS = 0.1
PLANT = control.tf([1], [1, 1, 0])  # 1/(s (s+1))


def _pi(kp: float = 0.5, ki: float = 0.1, Ts: float = TS) -> control.TransferFunction:
    return pid_tf(PidGains(kp, ki, 0.0, 0.0), Ts)[1]


def _control_margins(L: control.TransferFunction, method: str = "poly"
                     ) -> tuple[float, ...]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, w180, wc, _ = control.stability_margins(L, method=method)
    return float(gm), float(pm), float(w180), float(wc)


@pytest.mark.parametrize(
    ("kp", "ki", "kd", "nd", "method"),
    [(0.5, 0.1, 0.0, 2, "poly"), (0.5, 0.1, 0.0, 0, "poly"), (1.0, 0.3, 0.2, 1, "poly"),
     # with 4 delay samples python-control's polynomial roots are off by ~1e-6 relative
     # (and it reports a spurious crossing near w = 1.6e-4); its FRD method is accurate
     (0.3, 0.05, 0.0, 4, "frd")],
)
def test_against_python_control_integer_delay(kp: float, ki: float, kd: float,
                                              nd: int, method: str) -> None:
    # integer delay nd*Ts: Gd = ZOH(plant) z^-nd exactly, so python-control's own
    # margins of the discrete loop must agree
    _, Cy = pid_tf(PidGains(kp, ki, kd, 0.05), TS)
    z = control.tf([1, 0], [1], TS)
    L = Cy * control.c2d(PLANT, TS, "zoh")
    for _ in range(nd):
        L = L / z
    gm, pm, w180, wc = _control_margins(L, method)
    m = loop_margins(Cy, PLANT, nd * TS, TS)
    assert m.gain_db == pytest.approx(20 * math.log10(gm), rel=1e-6)
    assert m.w180 == pytest.approx(w180, rel=1e-6)
    assert m.phase_deg == pytest.approx(pm, rel=1e-6)
    assert m.wc == pytest.approx(wc, rel=1e-6)
    assert m.delay_s == pytest.approx(math.radians(pm) / wc, rel=1e-6)


@pytest.mark.parametrize("delay", [0.0, 0.1, 0.25, 0.37, 1.0])
def test_plant_response_equals_delayed_ss(delay: float) -> None:
    # fractional delays too: the closed-form response is that of delayed_ss
    G = control.tf([2, 1], [1, 3, 2, 0])
    sysd = delayed_ss(*control.ssdata(control.ss(G)), TS, delay)
    w = np.geomspace(1e-3, math.pi / TS * 0.999, 60)
    ref = np.asarray(sysd.frequency_response(w).complex).ravel()
    got = plant_frequency_response(G, delay, TS, w)
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_plant_with_feedthrough_and_fractional_delay() -> None:
    G = control.tf([1, 2], [1, 3])  # D = 1
    for delay in (0.0, 0.1, 0.15):
        sysd = delayed_ss(*control.ssdata(control.ss(G)), TS, delay)
        w = np.geomspace(1e-2, 30.0, 20)
        ref = np.asarray(sysd.frequency_response(w).complex).ravel()
        np.testing.assert_allclose(plant_frequency_response(G, delay, TS, w), ref, rtol=1e-10)


def test_loop_response_is_product() -> None:
    Cy = _pi()
    w = np.array([0.1, 1.0, 10.0])
    L = loop_frequency_response(Cy, PLANT, 0.2, TS, w)
    z = np.exp(1j * w * TS)
    np.testing.assert_allclose(controller_response(Cy, TS, w), np.asarray(Cy(z)), rtol=1e-12)
    np.testing.assert_allclose(L, np.asarray(Cy(z)) * plant_frequency_response(PLANT, 0.2,
                                                                               TS, w))


def test_nyquist_endpoint_crossing() -> None:
    # a loop whose only -180 deg point is at the Nyquist frequency, where L(-1) < 0 is real:
    # L(z) = k/(z + 0.5), phase -arg(z + 0.5) in (-180, 0) inside; L(-1) = -2k, so the
    # gain margin is -20 log10(2k)
    w_nyq = math.pi / TS

    def func(w: np.ndarray) -> np.ndarray:
        z = np.exp(1j * w * TS)
        z = np.where(np.isclose(w, w_nyq, rtol=1e-14), -1.0 + 0j, z)
        return 0.2 / (z + 0.5)

    m = margins_from_function(func, TS)
    assert m.w180 == pytest.approx(w_nyq)
    assert m.gain_db == pytest.approx(-20 * math.log10(0.4), rel=1e-12)
    assert m.phase_deg == math.inf and m.delay_s == math.inf and math.isnan(m.wc)


def test_no_crossings() -> None:
    # a small P gain on a stable lag: |L| < 1 everywhere
    Cp = control.tf([0.1], [1], TS)
    m = loop_margins(Cp, control.tf([1], [1, 1]), 0.0, TS)
    assert m.phase_deg == math.inf and m.delay_s == math.inf and math.isnan(m.wc)
    assert isinstance(m, Margins)
    assert set(m.to_dict()) == {"gain_db", "phase_deg", "delay_s", "wc", "w180",
                                "gain_upper_db", "gain_lower_db", "stable", "gain_crossovers",
                                "phase_crossovers", "phase_signed_deg", "delay_signed_s"}
    assert m.stable is True


def test_unstable_loop_has_negative_margins() -> None:
    # very high gain on an integrator with delay: Nyquist encircles -1
    Cy = _pi(kp=20.0, ki=1.0)
    # the closed loop's verdict: unstable, so no margins (never a positive one)
    v = loop_margins(Cy, PLANT, 0.2, TS)
    assert v.stable is False
    assert math.isnan(v.gain_db) and math.isnan(v.phase_deg) and math.isnan(v.delay_s)
    assert len(v.gain_crossovers) >= 1
    # the raw crossover quantities (no verdict): the signed ones are negative; the phase and
    # delay margins are perturbation sizes, never negative
    m = loop_margins(Cy, PLANT, 0.2, TS, check_stability=False)
    assert m.stable is None
    assert m.gain_db < 0
    assert m.phase_signed_deg < 0
    assert m.delay_signed_s < 0
    assert m.phase_deg == -m.phase_signed_deg
    assert m.delay_s >= 0
    # python-control agrees on the (negative) phase margin
    z = control.tf([1, 0], [1], TS)
    L = Cy * control.c2d(PLANT, TS, "zoh") / (z * z)
    _, pm, _, wc = _control_margins(L)
    assert m.phase_signed_deg == pytest.approx(pm, rel=1e-6)
    assert m.wc == pytest.approx(wc, rel=1e-6)
    cl = control.feedback(L, 1)
    assert np.max(np.abs(cl.poles())) > 1.0


def test_delay_margin_is_consistent() -> None:
    # adding an extra delay of (almost exactly) the delay margin, as a multiple of Ts where
    # the sampled delay margin is exact, drives the phase margin to ~0
    Cy = _pi(kp=0.3, ki=0.02)
    m = loop_margins(Cy, PLANT, 0.0, TS)
    k = math.floor(m.delay_s / TS)
    m_more = loop_margins(Cy, PLANT, k * TS, TS)
    m_over = loop_margins(Cy, PLANT, (k + 1) * TS, TS, check_stability=False)
    assert m_more.phase_signed_deg > 0 > m_over.phase_signed_deg
    assert m_more.stable is True
    assert loop_margins(Cy, PLANT, (k + 1) * TS, TS).stable is False


def test_margins_from_response_matches_exact() -> None:
    Cy = _pi()
    w = np.geomspace(1e-4, math.pi / TS, 20000)
    L = loop_frequency_response(Cy, PLANT, 0.2, TS, w)
    a = margins_from_response(w, L)
    b = loop_margins(Cy, PLANT, 0.2, TS)
    assert a.gain_db == pytest.approx(b.gain_db, rel=1e-6)
    assert a.phase_deg == pytest.approx(b.phase_deg, rel=1e-6)
    assert a.wc == pytest.approx(b.wc, rel=1e-6)
    assert a.w180 == pytest.approx(b.w180, rel=1e-6)


_W = np.geomspace(1e-4, math.pi / TS, 20000)
_L = loop_frequency_response(_pi(), PLANT, 0.2, TS, _W)
_M = margins_from_response(_W, _L)


@settings(max_examples=40, deadline=None)
@given(st.floats(min_value=0.05, max_value=20.0))
def test_gain_scaling_property_sampled(k: float) -> None:
    m = margins_from_response(_W, k * _L)
    assert m.w180 == pytest.approx(_M.w180, rel=1e-12)
    assert m.gain_db == pytest.approx(_M.gain_db - 20 * math.log10(k), rel=1e-9, abs=1e-9)


_M_EXACT = loop_margins(_pi(), PLANT, 0.2, TS, check_stability=False)


@settings(max_examples=6, deadline=None)
@given(st.floats(min_value=0.1, max_value=10.0))
def test_gain_scaling_property_exact(k: float) -> None:
    m = loop_margins(_pi() * k, PLANT, 0.2, TS, check_stability=False)
    assert m.w180 == pytest.approx(_M_EXACT.w180, rel=1e-9)
    assert m.gain_db == pytest.approx(_M_EXACT.gain_db - 20 * math.log10(k), rel=1e-9,
                                      abs=1e-9)


N = 5000  # a coarser grid keeps the multi-branch tests fast


def test_multi_branch_sum() -> None:
    # two identical branches = one branch with twice the gain: GM 6.02 dB lower
    Cy = _pi()
    one = loop_margins(Cy, PLANT, 0.2, TS, n=N)
    two = loop_margins_multi([(Cy, PLANT, 0.2), (Cy, PLANT, 0.2)], TS, n=N)
    assert two.gain_db == pytest.approx(one.gain_db - 20 * math.log10(2), rel=1e-9)
    assert two == loop_margins(Cy * 2, PLANT, 0.2, TS, n=N, check_stability=False)
    # different actuators (a fin with a servo lag and a thruster) summed at the sensor
    fin = control.tf([0.02 * 3600], [1, 72, 3600]) * PLANT
    thr = control.tf([0.35], [1, 0.1, 0])
    C1, C2 = _pi(2.0, 0.2), _pi(1.0, 0.1)
    m = loop_margins_multi([(C1, fin, 0.01), (C2, thr, 0.013)], TS, n=N)
    w = np.geomspace(1e-4, math.pi / TS, N)
    Lsum = (loop_frequency_response(C1, fin, 0.01, TS, w)
            + loop_frequency_response(C2, thr, 0.013, TS, w))
    ref = margins_from_response(w, Lsum)
    assert m.phase_deg == pytest.approx(ref.phase_deg, rel=1e-6)
    # the reference interpolates log|L| on the grid; at this (higher) crossover the grid's
    # own interpolation error is a few 1e-6
    assert m.gain_db == pytest.approx(ref.gain_db, rel=2e-5)


def test_margins_at_input() -> None:
    Cy = _pi()
    zero = control.tf([0.0], [1], TS)
    # the other branch does nothing: the broken loop is the single loop
    a = loop_margins_at_input([(Cy, PLANT, 0.2), (zero, PLANT, 0.0)], 0, TS, n=N)
    assert a == loop_margins(Cy, PLANT, 0.2, TS, n=N, check_stability=False)
    # two identical branches: L1 = L/(1+L), check against the explicit function
    b = loop_margins_at_input([(Cy, PLANT, 0.2), (Cy, PLANT, 0.2)], 1, TS, n=N)

    def func(w: np.ndarray) -> np.ndarray:
        L = loop_frequency_response(Cy, PLANT, 0.2, TS, w)
        return L / (1 + L)

    ref = margins_from_function(func, TS, n=N)
    assert b == ref
    # a single branch is just the loop itself
    single = loop_margins_at_input([(Cy, PLANT, 0.2)], 0, TS, n=N)
    assert single == loop_margins(Cy, PLANT, 0.2, TS, n=N, check_stability=False)


def test_bad_inputs() -> None:
    Cy = _pi()
    with pytest.raises(InputError, match="Ts"):
        loop_margins(Cy, PLANT, 0.0, 0.2)  # Cy has dt = 0.1
    with pytest.raises(InputError, match="discrete"):
        loop_margins(control.tf([1], [1, 1]), PLANT, 0.0, TS)
    with pytest.raises(InputError, match="delay"):
        loop_margins(Cy, PLANT, -0.1, TS)
    with pytest.raises(InputError, match="plant_tf"):
        loop_margins(Cy, control.tf([1], [1, 0.5], TS), 0.0, TS)
    with pytest.raises(InputError, match="proper"):
        loop_margins(Cy, control.tf([1, 0, 0], [1, 1]), 0.0, TS)
    with pytest.raises(InputError, match="Ts"):
        loop_margins(Cy, PLANT, 0.0, -1.0)
    with pytest.raises(InputError, match="branches"):
        loop_margins_multi([], TS)
    with pytest.raises(InputError, match=r"branches\[0\]"):
        loop_margins_multi([(Cy, PLANT)], TS)
    with pytest.raises(InputError, match=r"branches\[1\]\.delay"):
        loop_margins_multi([(Cy, PLANT, 0.0), (Cy, PLANT, math.nan)], TS)
    with pytest.raises(InputError, match=r"^i: "):
        loop_margins_at_input([(Cy, PLANT, 0.0)], 1, TS)
    with pytest.raises(InputError, match="w"):
        margins_from_response([1.0, 0.5], [1.0, 1.0])
    with pytest.raises(InputError, match="w/L"):
        margins_from_response([1.0, 2.0], [1.0])
    with pytest.raises(InputError, match="w_min"):
        loop_margins(Cy, PLANT, 0.0, TS, w_min=100.0)


def test_conditionally_stable_loop_reports_both_gain_margins() -> None:
    """Ziegler-Nichols PID on 1/(s(s+0.1)) e^{-0.03 s}: two integrators in the loop make it
    conditionally stable. python-control's convention (margin closest to 0 dB) is `gain_db`;
    the upper and lower margins are both given, and the closed loop is stable."""
    from gpcpid.control.pid import pid_tf_coefficients
    from gpcpid.tuning.ziegler_nichols import zn_gains

    Ts = 0.01
    G = control.tf([1.0], [1.0, 0.1, 0.0])
    z = zn_gains(G, 0.03)
    _, (n, d) = pid_tf_coefficients(z.gains, Ts)
    Cy = control.tf(n, d, Ts)
    m = loop_margins(Cy, G, 0.03, Ts)
    assert m.gain_lower_db < 0 < m.gain_upper_db
    assert m.gain_db in (m.gain_lower_db, m.gain_upper_db)
    assert abs(m.gain_db) == min(abs(m.gain_lower_db), abs(m.gain_upper_db))
    # stable: closed-loop poles of the integer-delay loop (3 samples) inside the unit circle
    Gd = control.c2d(control.ss(G), Ts, "zoh") * control.tf([1], [1, 0, 0, 0], Ts)
    cl = control.feedback(Gd, Cy)
    assert np.max(np.abs(cl.poles())) < 1.0
    # python-control's own margin agrees on the reported gain margin
    gm, _, _, _ = control.margin(Cy * Gd)
    assert 20 * math.log10(gm) == pytest.approx(m.gain_db, rel=1e-4)
    # by name: the upper and lower margins are python-control's (FRD, all crossovers)
    w = np.geomspace(1e-4, math.pi / Ts, 20000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gms, pms, _, _, wcs, _ = control.stability_margins(control.frd(Cy * Gd, w),
                                                           returnall=True)
    gm_db = 20 * np.log10(np.asarray(gms))
    assert m.gain_upper_db == pytest.approx(np.min(gm_db[gm_db > 0]), rel=1e-5)
    assert m.gain_lower_db == pytest.approx(np.max(gm_db[gm_db <= 0]), rel=1e-5)
    # phase and delay margins of a stable conditionally stable loop: never negative
    assert m.phase_deg >= 0 and m.delay_s >= 0
    pms, wcs = np.asarray(pms), np.asarray(wcs)
    assert m.phase_deg == pytest.approx(np.min(np.abs(pms)), rel=1e-5)
    assert m.delay_s == pytest.approx(np.min(np.radians(np.mod(pms, 360)) / wcs), rel=1e-4)


def test_phase_and_delay_margins_are_perturbation_sizes() -> None:
    """On a response with a crossover below -180 deg: ``phase_deg`` is the smallest lead or lag
    to -1 (here a lead), ``delay_s`` the smallest lag divided by its crossover frequency, both
    computed here from the crossover phases; the signed values stay under their own keys."""
    w = np.geomspace(0.01, 100.0, 20001)
    # |L| crosses 1 up at w = 1 and down at w = 10 (phase -210 and -150 deg there)
    mag = np.where(w < 1, np.sqrt(w), np.where(w < 10, 1.0 + 0.5 * np.sin(np.pi * np.log10(w)),
                                          10 / w))
    ph = np.interp(np.log10(w), [-2, 0, 1, 2], np.radians([-200, -210, -150, -100]))
    m = margins_from_response(w, mag * np.exp(1j * ph))
    assert sorted(m.gain_crossovers) == pytest.approx([1.0, 10.0], rel=1e-6)
    assert m.phase_signed_deg == pytest.approx(-30.0, abs=1e-4)
    assert m.phase_deg == pytest.approx(30.0, abs=1e-4)
    assert m.delay_s == pytest.approx(math.radians(30.0) / 10.0, rel=1e-5)  # lag at w = 10
    assert m.delay_signed_s == pytest.approx(math.radians(-30.0) / 1.0, rel=1e-5)
