"""The simulator's state-space controller kind (kernel) and the full-order GPC."""

from __future__ import annotations

import numpy as np
import pytest

from gpcpid import condition, design_autopilot
from gpcpid.control.statespace import StateSpaceController, step
from gpcpid.controllers.full_gpc import design_full_gpc, prediction_model
from gpcpid.controllers.linear import analyse
from gpcpid.lti.zoh import zoh_input_delays
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate


@pytest.fixture(scope="module")
def middle_design():
    return design_autopilot(condition("middle"), "both")


@pytest.fixture(scope="module")
def full_high():
    return design_full_gpc(condition("high"), "both", weights="manual", rho=1e-4,
                           q_dist=1e-3)


def test_pid_as_state_space_equals_the_pid_path(middle_design):
    d = middle_design
    A, B, C, D = d.loop_controller()
    ss = StateSpaceController(d.Ts, A, B, C, D, reference_model=d.reference_model)
    pl = condition("middle")
    r1 = simulate(pl, d, duration=20.0, limits=False)
    # the design's 2-DOF part (reference model and feedforward) given explicitly
    plan = d.reference_model if d.feedforward is None else (d.reference_model, d.feedforward)
    r2 = simulate(pl, ss, duration=20.0, limits=False, reference_model=plan)
    assert np.max(np.abs(r1.traces - r2.traces)) < 1e-9 * np.max(np.abs(r1.traces))
    assert r2.controllers[0]["fin"].anti_windup == "observer"


def _python_loop(plant, ctl, nk, ref, dist):
    """Independent loop: scipy ZOH (discretize.zoh_input_delays), statespace.step."""
    A, Bm, _, _ = plant.state_space()
    Phi, G0, G1, dd = zoh_input_delays(A, Bm, ctl.Ts, plant.input_delays)
    lo, hi = ctl.limits_for(plant, True)
    x = np.zeros(8)
    xc = ctl.x0.copy()
    v = np.zeros((nk + 10, 3))
    out = np.zeros((nk, 3))
    for k in range(nk):
        u, xc = step(ctl, xc, ref[k], x[6], lo, hi)
        out[k] = (x[0], u[0], u[1])
        v[k] = (u[0] + dist[k, 0], u[1] + dist[k, 1], dist[k, 2])
        xn = Phi @ x
        for i in range(3):
            d = int(dd[i])
            a = v[k - d, i] if k - d >= 0 else 0.0
            b = v[k - d - 1, i] if k - d - 1 >= 0 else 0.0
            xn += G0[:, i] * a + G1[:, i] * b
        x = xn
    return out


def test_kernel_state_space_with_saturation_matches_an_independent_loop(full_high):
    pl = condition("high")
    ss = full_high.state_space_controller()
    ss = StateSpaceController(ss.Ts, ss.A, ss.B, ss.C, ss.D, K=ss.K, channels=ss.channels)
    dist = Disturbances(fin=1.0, fin_start=3.0, thruster=0.3, thruster_start=4.0)
    res = simulate(pl, ss, duration=8.0, disturbances=dist, reference="step:20")
    tr = res.traces[0]
    ref = tr[:, 0]
    assert np.mean(np.abs(tr[:, 4]) >= 10.0 - 1e-12) > 0.05  # the fin saturates
    py = _python_loop(pl, ss, tr.shape[0], ref, res.inputs)
    assert np.max(np.abs(tr[:, 1] - py[:, 0])) < 1e-8
    assert np.max(np.abs(tr[:, 4] - py[:, 1])) < 1e-8
    assert np.max(np.abs(tr[:, 5] - py[:, 2])) < 1e-8
    assert np.all(np.abs(tr[:, 4]) <= 10.0) and np.all(np.abs(tr[:, 5]) <= 3.0)


def test_batch_mixes_pid_and_state_space_runs(middle_design, full_high):
    pl = condition("middle")
    ss = design_full_gpc(pl, "both", weights="manual", rho=1e-3).state_space_controller()
    one_pid = simulate(pl, middle_design, duration=10.0, record=False, noise_var=0.09, seed=3)
    one_ss = simulate(pl, ss, duration=10.0, record=False, noise_var=0.09, seed=4)
    both = simulate([pl, pl], [middle_design, ss], duration=10.0, record=False,
                    noise_var=0.09, seed=[3, 4])
    # (the single PID run takes the lane kernel, the mixed batch the scalar one: rounding)
    assert abs(both.metrics.iae[0] - one_pid.metrics.iae[0]) <= 1e-12 * one_pid.metrics.iae[0]
    assert abs(both.metrics.iae[1] - one_ss.metrics.iae[0]) <= 1e-12 * one_ss.metrics.iae[0]


def test_full_gpc_prediction_equals_a_direct_simulation_of_the_plant(full_high):
    g = full_high
    pl = condition("high")
    rng = np.random.default_rng(1)
    md = prediction_model(pl, ("fin", "thruster"), g.Ts)
    xa = rng.normal(size=md.n)
    u_prev = rng.normal(size=2)
    dU = rng.normal(size=2 * g.m)
    U = np.repeat(u_prev, g.p) + g.S @ dU
    Y = g.Psi @ xa + g.Gam @ U
    # direct: the 8-state continuous plant, exact ZOH per input with its delay; the
    # registers of xa hold u(k-1) of each input (delays of one sample), d is a moment
    A, Bm, _, _ = pl.state_space()
    Phi, G0, G1, dd = zoh_input_delays(A, Bm, g.Ts, pl.input_delays)
    assert list(dd[:2]) == [1, 1] and not np.any(G1)
    x = xa[:8].copy()
    past = xa[8:10].copy()  # u_fin(k-1), u_thr(k-1) as the registers hold them
    d = xa[10]
    Ud = U.reshape(2, g.p).T
    ys = []
    for j in range(g.p):
        x = Phi @ x + G0[:, 0] * past[0] + G0[:, 1] * past[1] + G0[:, 2] * d
        past = Ud[j]
        ys.append(x[6])
    assert np.max(np.abs(np.array(ys) - Y)) < 1e-9 * max(1.0, np.max(np.abs(Y)))


def test_full_gpc_closed_loop_eigenvalues_two_ways(full_high):
    g = full_high
    pl = condition("high")
    ss = g.state_space_controller()
    a = analyse(ss, pl, margins=False)
    # separation principle on the augmented model: state feedback on [xa, u_prev] and the
    # estimator error dynamics; the disturbance mode (z = 1) is not in the real plant
    md = g.model
    n = md.n
    Kx, Ku, _ = g.gains()
    Az = np.zeros((n + 2, n + 2))
    Az[:n, :n] = md.Aa
    Az[:n, n:] = md.Ba
    Az[n:, n:] = np.eye(2)
    Bz = np.vstack([md.Ba, np.eye(2)])
    Kz = np.hstack([Kx, Ku])
    sf = np.linalg.eigvals(Az - Bz @ Kz)
    est = np.linalg.eigvals(md.Aa - md.Aa @ g.L.reshape(n, 1) @ md.Ca)
    sep = np.concatenate([sf, est])
    j = int(np.argmin(np.abs(sep - 1.0)))
    assert abs(sep[j] - 1.0) < 1e-9
    sep = np.delete(sep, j)
    p1 = np.sort_complex(np.round(a.poles, 6))
    p2 = np.sort_complex(np.round(sep, 6))
    assert p1.size == p2.size
    for z in a.poles:
        assert np.min(np.abs(sep - z)) < 1e-6 * max(1.0, abs(z))


def test_full_gpc_auto_is_offset_free_and_meets_ms():
    pl = condition("low")
    g = design_full_gpc(pl, "both")
    ss = g.state_space_controller()
    a = analyse(ss, pl)
    assert a.stable and a.ms <= 1.6 + 1e-9
    res = simulate(pl, g, duration=100.0, disturbances=Disturbances(fin=1.0, fin_start=10.0,
                                                                    thruster=0.3,
                                                                    thruster_start=10.0))
    m = res.metrics.run(0)
    assert abs(m["steady_state_error"]) < 1e-4
    assert abs(m["steady_state_thruster"]) < 0.05  # the fin holds the steady state
