"""Issue 8: automatic weights from an Ms target, the joint two-actuator design, the shared
integral, the reference model and the time-optimal bound -- each against an independent check."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.time_optimal import bang_bang_time, time_optimal
from gpcpid.control.reference_model import parse_reference_authority, shape_reference
from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.channel import design_siso
from gpcpid.gpc.law import gpc_gain_multi, gpc_multi_matrices
from gpcpid.gpc.weights import GpcProblem, design_gains
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.simulate import simulate


@pytest.fixture(scope="module")
def designs():
    return {c: design_autopilot(condition(c), "both") for c in ("high", "middle", "low")}


# ------------------------------------------------------------------- the joint GPC gain
def test_joint_gain_equals_numerical_minimisation_of_the_two_input_cost():
    """Row i of D is input i's first move of the minimiser of
    J = sum ||X(k+l)||_Q^2 + sum_i R_i sum_j u_i(k+j)^2 (scipy BFGS on the cost written out by
    simulating the error model, not through the prediction matrices)."""
    a1, a2 = -1.999, 0.999
    bs = [2e-6, 3.5e-5]
    p, m = 12, 3
    Q = np.array([[0.3, -0.3, 0.0], [-0.3, 1.3, 0.0], [0.0, 0.0, 0.02]]) * 1e8
    Rs = [0.5, 2.0]
    F = np.array([[0.0, 1.0, 0.0], [-a2, -a1, 0.0], [0.0, 1.0, 1.0]])
    X0 = np.array([0.3, 0.5, -1.2])

    def cost(v):
        u = v.reshape(2, m)
        X = X0.copy()
        J = 0.0
        for k in range(p):
            uk = [u[i, min(k, m - 1)] for i in range(2)]  # moves held from step m on
            X = F @ X + np.array([0.0, -(bs[0] * uk[0] + bs[1] * uk[1]), 0.0])
            J += X @ Q @ X
        return J + sum(Rs[i] * np.sum(u[i] ** 2) for i in range(2))

    # the cost is quadratic: its gradient and Hessian by central differences of the simulated
    # cost are exact up to rounding; the minimiser solves H v = -g, then BFGS polishes it
    n = 2 * m
    h = 1e3
    E = np.eye(n) * h
    g = np.array([(cost(E[i]) - cost(-E[i])) / (2 * h) for i in range(n)])
    H = np.array([[(cost(E[i] + E[j]) - cost(E[i] - E[j]) - cost(-E[i] + E[j])
                    + cost(-E[i] - E[j])) / (4 * h * h) for j in range(n)] for i in range(n)])
    v0 = np.linalg.solve(H, -g)
    sol = minimize(cost, v0, method="BFGS", options={"gtol": 1e-12, "maxiter": 5000})
    assert cost(sol.x) <= cost(v0) * (1 + 1e-12)
    D = gpc_gain_multi(a1, a2, bs, p, m, Q, Rs)
    # the receding-horizon law u_i(k) = -D_i X(k) is the minimiser's first move of each input
    np.testing.assert_allclose(-D @ X0, v0[[0, m]], rtol=1e-7)
    np.testing.assert_allclose(-D @ X0, sol.x[[0, m]], rtol=1e-5)
    F_, G, _ = gpc_multi_matrices(a1, a2, bs, p, m)
    assert np.allclose(G[:3], np.eye(3)) and np.allclose(F_, F)
    # one input reduces to the SISO gain
    from gpcpid.gpc.law import gpc_gain

    np.testing.assert_allclose(gpc_gain_multi(a1, a2, [bs[0]], p, m, Q, [Rs[0]])[0],
                               gpc_gain(a1, a2, bs[0], p, m, Q, Rs[0]), rtol=1e-12)


def test_fast_search_path_equals_the_design_path():
    """GpcProblem (precomputed matrices, the search's inner loop) gives the gains design_gains
    (gpc_pid / joint_gpc) gives for the same normalised weights."""
    from gpcpid.gpc.channel import reduce_and_discretize

    plant = condition("high")
    models = []
    for ch in ("fin", "thruster"):
        G, L = plant.channel(ch)
        models.append(reduce_and_discretize(np.asarray(G.num[0][0]), np.asarray(G.den[0][0]),
                                            L, 0.01, "dominant", None, "round")[1])
    for joint in (True, False):
        for x in ([6.0, -3.0, 2.0], [9.0, 1.0, 5.0], [3.0, -6.0, -2.0]):
            prob = GpcProblem(models, p=30, m=6, joint=joint, limits=[10.0, 3.0])
            fast = prob.gains(x)
            slow, _, _ = design_gains(models, x, p=30, m=6, joint=joint, tau_f=0.01,
                                      limits=[10.0, 3.0])
            for (kp, ki, kd), g in zip(fast, slow, strict=True):
                np.testing.assert_allclose([kp, ki, kd], [g.Kp, g.Ki, g.Kd], rtol=1e-7)


# ------------------------------------------------------------------- loop checks
def test_loop_model_agrees_with_python_control():
    """LoopModel's Ms and closed-loop poles against python-control's feedback of the same
    discrete loop (delayed ZOH plant from delayed_ss, PID from pid_tf)."""
    from gpcpid.control.pid import PidGains, pid_tf
    from gpcpid.lti.zoh import delayed_ss

    num, den, L, Ts = [1.0], [1.0, 1.0, 0.0], 0.3, 0.05
    g = PidGains(kp=1.2, ki=0.4, kd=0.8, tf=0.01)
    _, Cy = pid_tf(g, Ts)
    model = LoopModel.from_siso(num, den, L, Ts)
    ev = model.evaluate([(np.asarray(Cy.num[0][0]), np.asarray(Cy.den[0][0]))], refine=True)
    ss = control.ss(control.tf(num, den))
    P = delayed_ss(np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D), Ts, L)
    cl = control.feedback(P * Cy)
    assert ev.stable == bool(np.max(np.abs(cl.poles())) < 1)
    w = np.geomspace(1e-3, math.pi / Ts, 200000)
    S = 1.0 / (1.0 + control.frequency_response(P * Cy, w).complex.ravel())
    assert ev.ms == pytest.approx(float(np.max(np.abs(S))), rel=1e-4)


@pytest.mark.parametrize("cond", ["high", "middle", "low"])
def test_vehicle_defaults_stable_robust_and_settle(designs, cond):
    """Defaults at each condition: stable on the full-order plant, Ms within 2 % of the target,
    the saturated 20 deg step settles (2 %) within the run, +-30 % on A1 and on A2 stable and
    settled; at high and middle altitude within 2x the time-optimal bound."""
    d = designs[cond]
    assert d.allocation == "joint" and d.integral == "fin"
    assert d.stable and d.spectral_radius < 1.0
    ev = d.loop_evaluation()
    assert ev.stable and ev.ms <= 1.6 * 1.02
    t_opt = d.time_optimal().time_s
    plant = condition(cond)
    res = simulate(plant, d, duration=200.0)
    m = res.metrics.run(0)
    assert not m["diverged"] and math.isfinite(m["settling_time"])
    assert m["settling_time"] < 100.0
    if cond != "low":  # low altitude: see docs/tuning.md (the bound ignores the delays)
        assert m["settling_time"] <= 2.0 * t_opt
    # the thruster does not hold a command at rest
    assert abs(m["steady_state_thruster"]) < 1e-6
    assert np.max(np.abs(res.signal("u_fin"))) <= plant.fin.limit
    assert np.max(np.abs(res.signal("u_thruster"))) <= plant.thruster.limit
    for k in ("A1", "A2"):
        for f in (0.7, 1.3):
            pl = perturb(plant, **{k: getattr(plant, k) * f})
            r = simulate(pl, d, duration=200.0, record=False).metrics.run(0)
            assert not r["diverged"] and math.isfinite(r["settling_time"]), (k, f)


def test_shared_integral_no_mode_on_the_unit_circle(designs):
    d = designs["high"]
    poles = d.closed_loop_poles()
    assert np.min(np.abs(np.abs(poles) - 1.0)) > 1e-6
    assert d.channels["thruster"].gains.ki == 0.0
    assert d.channels["fin"].overflow == pytest.approx(
        d.plant.A1 / d.plant.KA3, rel=1e-9)


def test_loop_controller_state_space_runs_what_the_simulator_runs(designs):
    """The JSON's loop.controller (A, B, C, D from [r, y] to [u_fin, u_thruster]) driven by the
    trace's reference seen by the controllers and sensor reading reproduces the simulator's
    commands (limits off)."""
    d = designs["middle"]
    # (the step after the start: a PID with its derivative on the error starts with the
    # previous error = the first error, the state space from x = 0; both 0 before the step)
    res = simulate(d.plant, d, duration=5.0, limits=False, reference_model=False,
                   noise_var=0.01, seed=3, reference="step:20:0.5")
    A, B, C, D = (np.asarray(M) for M in d.loop_controller())
    r = res.signal("reference")[0]
    y = res.signal("roll_measured")[0]
    x = np.zeros(A.shape[0])
    u = np.zeros((r.size, 2))
    for k in range(r.size):
        v = np.array([r[k], y[k]])
        u[k] = C @ x + D @ v
        x = A @ x + B @ v
    # the PIDs start with "previous measurement = first measurement": same as x = 0 here
    np.testing.assert_allclose(u[:, 0], res.signal("u_fin")[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(u[:, 1], res.signal("u_thruster")[0], rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------- SISO auto tuning
@pytest.mark.parametrize(("num", "den", "L", "Ts"), [
    ([1.0], [1.0, 1.0], 1.0, 0.05),                    # FOTD, balanced
    ([1.0], [1.0, 1.0, 0.0], 0.3, 0.05),              # integrating
    ([2.0], [1.0, 4.0, 3.0], 0.2, 0.05),              # issue's example
    ([0.5, 1.0], [1.0, 2.2, 0.4], 0.1, 0.05),         # issue's example, LHP zero
    ([1.0], [1.0, 1.1, 0.1], 0.3, 0.1),               # issue's example, lag-dominant
    ([1.0], [10.0, 1.0], 0.5, 0.05),                  # lag-dominant
])
def test_siso_auto_meets_ms_is_stable_and_offset_free(num, den, L, Ts):
    cd = design_siso(num, den, L, Ts=Ts)
    assert cd.tuning.weights == "auto"
    assert cd.tuning.ms <= 1.6 * 1.02
    model = LoopModel.from_siso(num, den, L, Ts)
    _, (ny, dy) = cd.controller_coefficients()
    assert np.max(np.abs(model.closed_loop_poles([(ny, dy)]))) < 1.0
    # closed-loop step on the exact ZOH plant settles at the set point (offset-free)
    from gpcpid.lti.zoh import delayed_ss

    ss = control.ss(control.tf(num, den))
    P = delayed_ss(np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D), Ts, L)
    Cr, Cy = cd.controller_tf()
    T = control.feedback(P, Cy) * Cr
    t = np.arange(0, 400.0, Ts)
    y = control.forced_response(T, T=t, U=np.ones_like(t)).outputs
    assert abs(y[-1] - 1.0) < 1e-3


def test_issue_hard_integrating_case_reaches_simc_class_ki():
    """e^{-0.3 s}/(s (1 + s)): the issue measured ki <= 0.025 at Ms <= 1.6 for the GPC-PID;
    with the rate weight the search reaches SIMC's order (SIMC: ki = 1/(4 (tau_c+theta)^2)
    = 0.69 with tau_c = theta)."""
    cd = design_siso([1.0], [1.0, 1.0, 0.0], 0.3, Ts=0.05)
    assert cd.gains.ki > 0.5


def test_auto_design_refuses_unreachable_ms_target():
    with pytest.raises(InputError, match=r"^ms: .*best Ms reached"):
        design_siso([1.0], [1.0, 0.0, 0.0], 0.5, Ts=0.05, ms=1.0001)


def test_weight_flags_imply_manual_and_keep_old_meaning():
    d = design_autopilot(condition("high"), "both", R_fin=125.0, R_thruster=250.0)
    assert d.tuning.weights == "manual" and d.allocation == "independent"
    assert d.integral == "separate" and d.reference_model is None
    assert (d.p, d.m) == (30, 6)
    with pytest.raises(InputError, match=r"^weights:"):
        design_autopilot(condition("high"), "both", weights="auto", R_fin=1.0)


# ------------------------------------------------------------------- bounds and reference model
@pytest.mark.parametrize(("step", "a", "m"), [(20.0, 0.1, 1.25), (20.0, 1.0, 201.05),
                                              (5.0, 0.0, 2.0), (-20.0, 0.1, 10.35),
                                              (20.0, -0.5, 3.0), (20.0, -0.3, 1.25),
                                              (20.0, 6.0, 3.0)])
def test_bang_bang_time_against_ode_integration(step, a, m):
    """Integrating v' = -a v + u with the bang-bang switching of bang_bang_time reaches
    |step| with zero rate (scipy solve_ivp, tight tolerances)."""
    t1, t2 = bang_bang_time(step, a, m)

    def f(t, x):
        u = m if t < t1 else -m
        return [x[1], -a * x[1] + u]

    s1 = solve_ivp(f, (0, t1), [0, 0], rtol=1e-11, atol=1e-12)
    s2 = solve_ivp(f, (t1, t1 + t2), s1.y[:, -1], rtol=1e-11, atol=1e-12)
    assert s2.y[0, -1] == pytest.approx(abs(step), rel=1e-7)
    assert abs(s2.y[1, -1]) < 1e-6 * m * (t1 + t2)
    if a == 0:
        assert t1 + t2 == pytest.approx(2 * math.sqrt(abs(step) / m))


def test_time_optimal_bound_of_the_vehicle():
    to = time_optimal(condition("high"), 20.0)
    assert to.m_max == pytest.approx(0.02 * 10 + 0.35 * 3)
    assert 2 * math.sqrt(20 / to.m_max) < to.time_s < 10.0  # damping only slows it


def test_reference_model_reaches_without_overshoot_and_respects_the_bound():
    Ts, accel = 0.01, 0.625
    r = np.full(3001, 20.0)
    x = shape_reference(r, accel, Ts)
    assert x.max() <= 20.0 * (1 + 1e-5) and abs(x[-1] - 20.0) < 1e-9
    acc = np.diff(x, 2) / Ts**2
    assert np.max(np.abs(acc)) <= accel * (1 + 1e-9)
    t_reach = np.argmax(np.abs(x - 20.0) < 1e-6) * Ts
    assert t_reach == pytest.approx(2 * math.sqrt(20 / accel), abs=3 * Ts)
    xs = shape_reference(r, accel, Ts, omega=2.0)
    assert abs(xs[-1] - 20.0) < 1e-6 and xs.max() <= 20.0 + 1e-6


# ------------------------------------------------------------------- margins tell the truth
def test_unstable_loop_gets_no_margins():
    """Issue example: tune --tf 1/(1+s) --delay 1 --ts 0.02 --method gpc --r 1e-4 is unstable
    (rho > 1); its margins are null beside stable = false, never positive."""
    cd = design_siso([1.0], [1.0, 1.0], 1.0, Ts=0.02, R=1e-4)
    from gpcpid.analysis.margins import loop_margins

    _, Cy = cd.controller_tf()
    mg = loop_margins(Cy, control.tf([1.0], [1.0, 1.0]), 1.0, 0.02)
    assert mg.stable is False
    assert all(math.isnan(v) for v in (mg.gain_db, mg.phase_deg, mg.delay_s))
    assert len(mg.phase_crossovers) >= 1 and len(mg.gain_crossovers) >= 1


def test_margins_agree_with_eigenvalues_over_a_grid():
    """Over a grid of manual designs, a positive gain and phase margin appears only on loops
    the closed-loop eigenvalues call stable."""
    from gpcpid.analysis.margins import loop_margins

    G = control.tf([1.0], [1.0, 1.0])
    for R in (1e-4, 1e-2, 1.0, 1e2):
        for qi in (1e-5, 1e-2):
            cd = design_siso([1.0], [1.0, 1.0], 1.0, Ts=0.02, R=R, q_integral=qi)
            _, Cy = cd.controller_tf()
            mg = loop_margins(Cy, G, 1.0, 0.02)
            model = LoopModel.from_siso([1.0], [1.0, 1.0], 1.0, 0.02)
            stable = bool(np.max(np.abs(model.closed_loop_poles(
                [cd.controller_coefficients()[1]]))) < 1)
            assert mg.stable is stable
            if not stable:
                assert not (mg.gain_db > 0 and mg.phase_deg > 0)


def test_parse_reference_authority_one_grammar() -> None:
    """``auto | none | FRACTION``, the form of --reference-model and of a scenario's
    design.reference_model, read by one parser."""
    assert parse_reference_authority("auto") == "auto"
    assert parse_reference_authority("none") is None
    assert parse_reference_authority("0.25") == 0.25
    assert parse_reference_authority(1) == 1.0
    for bad in ("half", "0", "1.5", "nan", -0.5, 2.0, True, None):
        with pytest.raises(InputError, match=r"^design.reference_model: must be 'auto', 'none'"):
            parse_reference_authority(bad, "design.reference_model")
    with pytest.raises(InputError) as err:
        parse_reference_authority("2", "--reference-model", "must be auto, none or a number "
                                  "in (0, 1]")
    assert str(err.value) == "--reference-model: must be auto, none or a number in (0, 1] (got '2')"
    with pytest.raises(InputError, match=r"got '0\.5'"):  # typed (TOML): a string is no number
        parse_reference_authority("0.5", "design.reference_model", text=False)
    assert parse_reference_authority(0.5, "design.reference_model", text=False) == 0.5
