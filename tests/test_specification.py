"""The design specification (issue 19): the grid margins against python-control, the noise RMS
against a long Monte Carlo simulation, the exact check of the vehicle's design against an
independent python-control analysis, the refusal of a specification that cannot be met, and
the model-following feedforward against scipy."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import signal

from gpcpid.analysis.specification import LoopSpecification, grid_margins
from gpcpid.control.pid import PidGains, pid_tf
from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.verify import setpoint_step
from gpcpid.plant import condition

TS = 0.01


def _pm_all(pm: np.ndarray) -> float:
    return float(np.min(np.abs((np.asarray(pm) + 180.0) % 360.0 - 180.0)))


@pytest.mark.filterwarnings("ignore:stability_margins")
@pytest.mark.parametrize("ftf", [0.0, 0.05, 0.3])
def test_grid_margins_match_python_control(ftf: float) -> None:
    """Every crossover of a PID + measurement filter on 1/(s (s + 0.5)) with 5 samples of
    delay: the smallest gain margin (up or down) and phase margin against
    control.stability_margins(returnall=True)."""
    G = control.c2d(control.tf([1.0], [1.0, 0.5, 0.0]), TS) * control.tf([1.0], [1.0] + [0.0] * 5,
                                                                       TS)
    _, Cy = pid_tf(PidGains(kp=0.8, ki=0.15, kd=0.9, tf=0.01, filter_tf=ftf), TS)
    L = Cy * G
    gm, pm, _, _, _, _ = control.stability_margins(L, returnall=True)
    w = np.geomspace(1e-4, math.pi / TS, 20000)
    Lw = L(np.exp(1j * w * TS))
    g, p = grid_margins(Lw[None])
    ref_gm = float(np.min(np.abs(20.0 * np.log10(np.asarray(gm, dtype=float)))))
    assert g[0] == pytest.approx(ref_gm, rel=2e-3, abs=2e-3)
    assert p[0] == pytest.approx(_pm_all(pm), rel=2e-3, abs=2e-2)


def _closed_loop(d):
    """The exact discrete closed loop of a design: ``(Acl, B_noise, C_u)`` with the sensor
    noise added to the measurement and the commands as outputs (an independent construction
    from the design's plant and its loop controller)."""
    model = d.loop_model()
    Ap, Bp, Cp = model.Ap, model.Bp, model.Cp
    A, B, C, D = d.loop_controller()
    rows = [0 if ch == "fin" else 1 for ch in d.channels]
    C, D = C[rows], D[rows]
    By, Dy = B[:, 1:], D[:, 1:]
    npl = Ap.shape[0]
    Acl = np.block([[Ap + Bp @ Dy @ Cp, Bp @ C], [By @ Cp, A]])
    Bn = np.vstack([Bp @ Dy, By])
    Cu = np.hstack([Dy @ Cp, C])
    assert Acl.shape[0] == npl + A.shape[0]
    return Acl, Bn, Cu, Dy


@pytest.fixture(scope="module")
def middle():
    return design_autopilot(condition("middle"))


def test_noise_rms_matches_a_long_monte_carlo(middle) -> None:
    d = middle
    Acl, Bn, Cu, Dy = _closed_loop(d)
    rng = np.random.default_rng(7)
    n = 200_000
    sigma = math.sqrt(d.specification.sensor_noise)
    noise = sigma * rng.standard_normal(n)
    x = np.zeros(Acl.shape[0])
    u2 = np.zeros(Cu.shape[0])
    burn = 5000
    for k in range(n):
        u = Cu @ x + Dy[:, 0] * noise[k]
        if k >= burn:
            u2 += u * u
        x = Acl @ x + Bn[:, 0] * noise[k]
    rms = np.sqrt(u2 / (n - burn))
    for i, ch in enumerate(d.channels):
        assert rms[i] == pytest.approx(d.check.noise_rms[ch], rel=0.03), ch
    # and the exact H2 norm (discrete Lyapunov equation) agrees with the check's integral
    P = scipy.linalg.solve_discrete_lyapunov(Acl, np.outer(Bn[:, 0], Bn[:, 0]))
    h2 = np.sqrt(np.diag(Cu @ P @ Cu.T) + Dy[:, 0] ** 2) * sigma
    for i, ch in enumerate(d.channels):
        assert h2[i] == pytest.approx(d.check.noise_rms[ch], rel=5e-3), ch


def _python_control_loop(d):
    """The loop broken at the sensor as a python-control state space, built from the design's
    controller coefficients and the plant's full-order channels (delay = whole samples);
    summed in state-space form (a sum of high-order transfer functions loses the digits)."""
    L = None
    for ch, cd in d.channels.items():
        num, den, delay = d.plant.channel_coeffs(ch)
        k = round(delay / TS)
        assert abs(k * TS - delay) < 1e-12
        Gd = control.c2d(control.ss(control.tf(num, den)), TS) * control.ss(
            control.tf([1.0], [1.0] + [0.0] * k, TS))
        ny, dy = cd.controller_coefficients()[1]
        term = control.ss(control.tf(ny, dy, TS)) * Gd
        L = term if L is None else control.parallel(L, term)
    return L


def _frd_margins(L, w):
    """Smallest gain margin (up or down) [dB] and phase margin [deg] over every crossover,
    by python-control's frequency-data method on ``L``'s response at ``w``."""
    resp = L(np.exp(1j * w * TS))
    mag, phase = np.abs(resp), np.degrees(np.unwrap(np.angle(resp)))
    gm, pm, *_ = control.stability_margins((mag, phase, w), returnall=True)
    gm = np.asarray(gm, dtype=float)
    gm = gm[np.isfinite(gm) & (gm > 0)]
    return float(np.min(np.abs(20 * np.log10(gm)))), _pm_all(pm)


def test_the_design_meets_its_specification_by_python_control(middle) -> None:
    d = middle
    spec = d.specification
    assert d.check.all_met
    L = _python_control_loop(d)
    w = np.geomspace(1e-4, math.pi / TS, 20000)
    Lw = L(np.exp(1j * w * TS))
    ms = np.max(np.abs(1.0 / (1.0 + Lw)))
    assert ms <= spec.ms * (1 + 1e-6)
    gm, pm = _frd_margins(L, w)
    assert gm >= spec.gain_margin_db - 1e-3
    assert pm >= spec.phase_margin_deg - 1e-2
    # closed-loop stability by python-control: the plant (exact ZOH, delays as z^-1) in
    # feedback with the loop's minimal controller (one shared integrator), y -> u
    A, B, C, _ = d.plant.state_space()
    cols = [0 if ch == "fin" else 1 for ch in d.channels]
    P = control.c2d(control.ss(A, B[:, cols], C[:1], np.zeros((1, len(cols)))), TS)
    P = P * control.ss(control.tf([1.0], [1.0, 0.0], TS)) if len(cols) == 1 else P * \
        control.append(*[control.ss(control.tf([1.0], [1.0, 0.0], TS)) for _ in cols])
    Ak, Bk, Ck, Dk = d.loop_controller()
    K = control.ss(Ak, Bk[:, 1:], Ck[cols], Dk[cols, 1:], TS)
    assert np.all(np.abs(control.poles(control.feedback(P * K, 1, sign=1))) < 1.0)


def test_a_specification_that_cannot_be_met_names_the_binding_constraint() -> None:
    with pytest.raises(InputError) as e:
        design_autopilot(condition("high"), noise_cap=1e-9)
    assert e.value.field == "noise_cap"
    assert "best noise rms reached" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(InputError, match="margins"):
        design_autopilot(condition("high"), margins="strict")
    with pytest.raises(InputError, match="noise_cap"):
        design_autopilot(condition("high"), noise_cap=0.0)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ms=st.floats(1.3, 2.2), cap=st.floats(0.03, 0.6), mil=st.booleans())
def test_no_returned_design_misses_its_specification(ms: float, cap: float, mil: bool) -> None:
    try:
        d = design_autopilot(condition("middle"), ms=ms, noise_cap=cap,
                             margins="mil" if mil else "none")
    except InputError:
        return
    assert d.check.all_met
    L = _python_control_loop(d)
    w = np.geomspace(1e-4, math.pi / TS, 20000)
    assert np.max(np.abs(1.0 / (1.0 + L(np.exp(1j * w * TS))))) <= ms * (1 + 1e-6)


def test_loop_specification_validates() -> None:
    with pytest.raises(InputError, match="sensor_noise"):
        LoopSpecification(ms=1.6, sensor_noise=-1.0)
    with pytest.raises(InputError, match="ms"):
        LoopSpecification(ms=1.0)
    with pytest.raises(InputError, match="overshoot"):
        LoopSpecification(ms=1.6, overshoot=-0.1)


def test_feedforward_model_and_zero_error_on_the_nominal_plant(middle) -> None:
    d = middle
    ff, rm = d.feedforward, d.reference_model
    assert ff is not None and rm is not None and rm.omega is None
    n = 1500
    raw = np.full(n, 20.0)
    traj = rm.trajectory(raw, TS)
    np.testing.assert_array_equal(traj[:, 0], rm.shape(raw, TS))
    r_seen, uff = ff.signals(traj)
    # the model's output against scipy's dlsim of the same matrices
    _, ym, _ = signal.dlsim((ff.Ad, ff.Bd, ff.Cd, np.zeros((1, 2)), TS), uff)
    num, den = (np.array(c) for c in
                __import__("gpcpid.control.measurement_filter",
                           fromlist=["x"]).measurement_filter_tf(ff.filter_tf, TS))
    np.testing.assert_allclose(r_seen, signal.lfilter(num, den, ym[:, 0]), atol=1e-9)
    # on the nominal plant the measured roll follows the model exactly: the PIDs' error is 0
    y = setpoint_step(d, n, r_seen, uff)
    np.testing.assert_allclose(y, ym[:, 0], atol=1e-8)
    assert abs(y[-1] - 20.0) < 0.05 * 20.0


def test_tightened_specification_and_a_design_with_a_reserve() -> None:
    """``LoopSpecification.tightened(f)``: ``Ms - 1`` and the noise cap over ``f``, the
    margins times ``f``; a design with ``reserve=f`` meets the tightened specification by
    python-control's loop (the gain schedule's nodes: ``gpcpid sweep --spec-reserve``)."""
    s = LoopSpecification(ms=1.6, sensor_noise=0.09, noise_cap=0.1, margins="mil")
    t = s.tightened(1.2)
    assert t.ms == pytest.approx(1.5, rel=1e-15)
    assert t.noise_cap == pytest.approx(0.1 / 1.2, rel=1e-15)
    assert (t.gain_margin_db, t.phase_margin_deg) == pytest.approx((7.2, 54.0), rel=1e-15)
    assert s.tightened(1.0) is s
    for bad in (0.99, 2.5, math.nan):
        with pytest.raises(InputError, match="reserve"):
            s.tightened(bad)
    d = design_autopilot(condition("middle"), reserve=1.2)
    assert d.specification.ms == pytest.approx(1.5, rel=1e-15)
    L = _python_control_loop(d)
    w = np.geomspace(1e-4, math.pi / TS, 20000)
    assert np.max(np.abs(1.0 / (1.0 + L(np.exp(1j * w * TS))))) <= 1.5 * (1 + 1e-6)
    gm, pm = _frd_margins(L, w)
    assert gm >= 7.2 - 1e-3 and pm >= 54.0 - 1e-2
    with pytest.raises(InputError, match="reserve"):
        design_autopilot(condition("middle"), weights="manual", reserve=1.1)
