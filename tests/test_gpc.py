"""GPC-based PID: prediction, optimal gain, PID form and the paper's two traps.

References are independent of the matrix formulas: a direct simulation of the error model, a
numerical minimisation of the cost, python-control's c2d and the textbook ZOH formula."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from gpcpid import InputError, condition
from gpcpid.analysis.closed_loop import closed_loop_poles, simo_realization
from gpcpid.control.pid import (
    DiscretePid,
    PidGains,
    continuous_to_discrete,
    discrete_to_continuous,
    pid_init_state,
    pid_step,
    pid_tf_coefficients,
)
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.channel import design_channel, discretize_reduced
from gpcpid.gpc.law import gpc_gain, gpc_matrices, gpc_pid
from gpcpid.lti.reduction import reduce

MODEL = dict(a1=-1.999, a2=0.999, b1=2e-5)


def _simulate_error_model(X0, U, a1, a2, b1, p, m, tail):
    """X(k+1) = F X(k) + B u~ with F, B written from eq. 17 directly (no matrices)."""
    e_prev, e, th = X0
    out = []
    for i in range(p):
        u = U[min(i, m - 1)] if (tail == "hold" or i < m) else 0.0
        e_next = -a1 * e - a2 * e_prev - b1 * u
        th = th + e
        e_prev, e = e, e_next
        out.append([e_prev, e, th])
    return np.array(out).ravel()


@pytest.mark.parametrize("tail", ["hold", "zero"])
def test_prediction_matches_direct_simulation(tail):
    p, m = 12, 4
    F, _B, G, A = gpc_matrices(MODEL["a1"], MODEL["a2"], MODEL["b1"], p, m, tail)
    rng = np.random.default_rng(0)
    X0, U = rng.standard_normal(3), rng.standard_normal(m)
    pred = G @ F @ X0 + A @ U
    ref = _simulate_error_model(X0, U, MODEL["a1"], MODEL["a2"], MODEL["b1"], p, m, tail)
    np.testing.assert_allclose(pred, ref, rtol=1e-12, atol=1e-12)


def test_optimal_gain_matches_numerical_minimisation():
    p, m = 15, 3
    a1, a2, b1 = -1.8, 0.85, 0.3
    Q = np.diag([0.2, 1.0, 0.05])
    R = 0.7
    X0 = np.array([0.4, -1.2, 2.0])

    def J(U):
        x = _simulate_error_model(X0, U, a1, a2, b1, p, m, "hold").reshape(p, 3)
        return float(sum(xi @ Q @ xi for xi in x) + R * U @ U)

    sol = minimize(J, np.zeros(m), method="BFGS", options={"gtol": 1e-12})
    D = gpc_gain(a1, a2, b1, p, m, Q, R, "hold")
    assert -D @ X0 == pytest.approx(sol.x[0], rel=1e-6)


def test_pid_gains_eq24_and_state_feedback_equivalence():
    """With tf = 0 and the derivative on the error, the PID step reproduces u~ = -K(h) X(k)."""
    Ts = 0.01
    g = gpc_pid(2e-4, 1.9e-4, -1.99, 0.99, 3, Ts=Ts, p=30, m=6, R=1.0, tau_f=0.0)
    K1, K2, K3 = g.K
    assert (g.Kp, g.Ki, g.Kd) == pytest.approx((-(K1 + K2), -K3, K1))
    pid = DiscretePid(g.gains, Ts, derivative_on="error")
    prm = pid.params()
    rng = np.random.default_rng(3)
    e = rng.standard_normal(50)
    s = pid_init_state(r0=e[0], y0=0.0, derivative_on="error")
    theta, e_prev = 0.0, e[0]
    for k in range(50):
        u, s = pid_step(prm, s, e[k], 0.0)
        X = np.array([e_prev, e[k], theta])
        assert u == pytest.approx(-(g.K @ X), rel=1e-9, abs=1e-12)
        theta += e[k]
        e_prev = e[k]


def test_discretisation_matches_textbook_zoh():
    """ZOH of c/(s(s+b)): b1 = c/b (T - (1-E)/b), b2 = c/b ((1-E)/b - T E), E = e^{-bT}."""
    c, b, T = 0.35, 0.1, 0.01
    red = reduce([c], [1.0, b, 0.0], 0.03)
    dm = discretize_reduced(red, T)
    E = math.exp(-b * T)
    assert dm.b1 == pytest.approx(c / b * (T - (1 - E) / b), rel=1e-8)
    assert dm.b2 == pytest.approx(c / b * ((1 - E) / b - T * E), rel=1e-8)
    assert (dm.a1, dm.a2) == pytest.approx((-(1 + E), E), rel=1e-12)
    assert dm.h == 3


def test_trap1_literal_numerator_filter_rings_at_nyquist():
    """numerator='filter' keeps u = u~ - (b2/b1) u(k-1): a controller pole at -b2/b1 ~ -1.
    The closed loop then has a pole next to z = -1 (a Nyquist-frequency ring); 'lump' does not."""
    plant = condition("high")
    lit = design_channel(plant, "thruster", numerator="filter", R=250.0)
    assert lit.post == pytest.approx(lit.discrete.b2 / lit.discrete.b1)
    assert lit.post > 0.99
    den = lit.controller_coefficients()[1][1]
    assert np.min(np.abs(np.roots(den) + lit.post)) < 1e-9
    poles_lit = closed_loop_poles(plant, {"thruster": lit.controller_coefficients()[1]}, 0.01)
    near_minus_one = poles_lit[np.real(poles_lit) < -0.9]
    assert near_minus_one.size and np.max(np.abs(near_minus_one)) > 0.98
    lump = design_channel(plant, "thruster", numerator="lump", R=250.0)
    poles_lump = closed_loop_poles(plant, {"thruster": lump.controller_coefficients()[1]}, 0.01)
    assert np.all(np.real(poles_lump[np.abs(poles_lump) > 0.5]) > -0.9)


def test_trap2_two_integrators_have_a_redundant_mode_at_one():
    """Two PIDs on one error, realised separately, carry an eigenvalue at exactly z = 1 (the
    difference of the integrator states); the shared realisation used for analysis does not."""
    d = design_autopilot(condition("middle"), "both")
    tfs = [d.channels[ch].controller_coefficients()[1] for ch in ("fin", "thruster")]
    sep = [simo_realization([t])[0] for t in tfs]
    Ash = simo_realization(tfs)[0]
    assert Ash.shape[0] == sep[0].shape[0]  # one integrator + one filter, shared
    # separate realisation: build the loop by hand, eigenvalue at 1
    from gpcpid.lti.zoh import delayed_ss_mimo

    A, B, C, _ = d.plant.state_space()
    Ap, Bp, Cp = delayed_ss_mimo(A, B[:, :2], C[:1], 0.01, d.plant.input_delays[:2])
    blocks = [simo_realization([t]) for t in tfs]
    n = Ap.shape[0]
    nc = sum(b[0].shape[0] for b in blocks)
    Acl = np.zeros((n + nc, n + nc))
    Acl[:n, :n] = Ap
    off = n
    for i, (Ac, Bc, Cc, Dc) in enumerate(blocks):
        k = Ac.shape[0]
        Acl[:n, :n] -= np.outer(Bp[:, i], Dc[0, 0] * Cp[0])
        Acl[:n, off:off + k] = -np.outer(Bp[:, i], Cc[0])
        Acl[off:off + k, :n] = np.outer(Bc[:, 0], Cp[0])
        Acl[off:off + k, off:off + k] = Ac
        off += k
    ev = np.linalg.eigvals(Acl)
    assert np.min(np.abs(ev - 1.0)) < 1e-6
    assert np.max(np.abs(d.closed_loop_poles())) < 1.0


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3),
       st.sampled_from([0.001, 0.01, 0.05]))
def test_form_conversion_round_trip(Kp, Ki, Kd, Ts):
    g = discrete_to_continuous(Kp, Ki, Kd, Ts)
    assert continuous_to_discrete(g, Ts) == pytest.approx((Kp, Ki, Kd), rel=1e-12, abs=1e-12)


def _gains_from_controller(num, den, Ts, tf):
    """Recover kp, ki, kd from Cy(z) by partial fractions (independent of pid_tf)."""
    num, den = np.asarray(num), np.asarray(den)
    p_int = 1.0
    # residue at z = 1: ki Ts
    q, _ = np.polydiv(den, [1.0, -1.0])
    res1 = np.polyval(num, p_int) / np.polyval(q, p_int)
    zf = tf / (tf + Ts)
    q2, _ = np.polydiv(den, [1.0, -zf])
    res2 = np.polyval(num, zf) / np.polyval(q2, zf)  # = kd (zf - 1)/(tf + Ts)
    kd = res2 * (tf + Ts) / (zf - 1.0)
    kp = num[0] / den[0] - kd / (tf + Ts)
    return kp, res1 / Ts, kd


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 100), st.floats(0.001, 10), st.floats(0.001, 10),
       st.sampled_from([0.005, 0.01]), st.sampled_from([0.005, 0.01, 0.02]))
def test_controller_coefficients_reproduce_gains(kp, ki, kd, tf, Ts):
    _, (num, den) = pid_tf_coefficients(PidGains(kp, ki, kd, tf), Ts)
    assert _gains_from_controller(num, den, Ts, tf) == pytest.approx((kp, ki, kd), rel=1e-7)


def test_pid_step_equals_linear_transfer_functions():
    g = PidGains(2.0, 0.7, 0.3, 0.01)
    Ts = 0.01
    pid = DiscretePid(g, Ts, anti_windup="none")
    prm = pid.params()
    rng = np.random.default_rng(5)
    r = np.ones(200)
    y = np.cumsum(rng.standard_normal(200)) * 0.1
    s = pid_init_state(r0=r[0], y0=0.0)
    s[2] = 0.0  # the linear transfer function starts from y(-1) = 0
    u = []
    for k in range(200):
        uk, s = pid_step(prm, s, r[k], y[k])
        u.append(uk)
    (nr, dr), (ny, dy) = pid_tf_coefficients(g, Ts)
    t = np.arange(200) * Ts
    ur = control.forced_response(control.tf(nr, dr, Ts), t, r).outputs
    uy = control.forced_response(control.tf(ny, dy, Ts), t, y).outputs
    np.testing.assert_allclose(u, ur - uy, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("kw", "field"), [
    (dict(p=5, m=6), "m"), (dict(p=0), "p"), (dict(m=0), "m"), (dict(p=10**7), "p"),
    (dict(R=0.0), "R"), (dict(R=-1.0), "R"), (dict(R=float("nan")), "R"),
    (dict(Q=np.diag([1.0, -1.0, 0.0])), "Q"), (dict(Q=[[0, 1, 0], [0, 0, 0], [0, 0, 0]]), "Q"),
    (dict(Ts=0.0), "Ts"), (dict(Ts=float("inf")), "Ts"), (dict(numerator="x"), "numerator"),
])
def test_bad_design_inputs(kw, field):
    base = dict(Ts=0.01, p=30, m=6, R=1.0)
    base.update(kw)
    with pytest.raises(InputError) as ei:
        gpc_pid(2e-4, 1.9e-4, -1.99, 0.99, 3, **base)
    assert str(ei.value).startswith(field)
    assert "\n" not in str(ei.value)
