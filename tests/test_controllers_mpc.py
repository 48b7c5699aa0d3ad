"""Constrained MPC (OSQP): limits, equality with the unconstrained full-order GPC, QP
solutions against an independent solver."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from gpcpid import condition
from gpcpid.controllers.full_gpc import design_full_gpc
from gpcpid.controllers.mpc import Mpc
from gpcpid.sim.pyloop import simulate_mpc
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate


@pytest.fixture(scope="module")
def high_mpc():
    g = design_full_gpc(condition("high"), "both", weights="manual", rho=0.03, q_dist=5e-7)
    return Mpc(g, rate_limits=(400.0, 300.0))


@pytest.fixture(scope="module")
def saturating_run(high_mpc):
    return simulate_mpc(high_mpc, condition("high"), duration=12.0, log=True,
                             disturbances=Disturbances(fin=1.0, fin_start=6.0,
                                                       thruster=0.3, thruster_start=6.0))


def test_never_exceeds_a_limit(high_mpc, saturating_run):
    res, run = saturating_run
    uf, ut = res.signal("u_fin"), res.signal("u_thruster")
    assert run.osqp_calls > 50  # constraints were active
    assert np.max(np.abs(uf)) <= 10.0 and np.max(np.abs(ut)) <= 3.0
    assert np.max(np.abs(uf)) == 10.0  # and reached
    du = np.abs(np.diff(np.c_[uf, ut], axis=0))
    assert np.all(du <= np.array([400.0, 300.0]) * 0.01 * (1 + 1e-6) + 1e-7)


def test_without_active_constraint_equals_the_unconstrained_full_gpc():
    pl = condition("low")
    g = design_full_gpc(pl, "both", weights="manual", rho=0.03, q_dist=1e-3)
    lin = simulate(pl, g, duration=10.0, reference="step:0.2",
                   disturbances=Disturbances(fin=0.02, fin_start=5.0))
    tr = lin.traces[0]
    assert np.max(np.abs(tr[:, 4])) < 9.0 and np.max(np.abs(tr[:, 5])) < 2.7
    for shortcut in (True, False):  # the feasibility test, and OSQP (polished) every sample
        mpc = Mpc(g, shortcut=shortcut)
        res, run = simulate_mpc(mpc, pl, duration=10.0, reference="step:0.2",
                                disturbances=Disturbances(fin=0.02, fin_start=5.0))
        assert run.osqp_calls == (0 if shortcut else run.samples)
        for j in (1, 4, 5):  # roll, u_fin, u_thruster: 1e-9 of each signal's range
            tol = 1e-9 * max(1.0, np.max(np.abs(tr[:, j])))
            assert np.max(np.abs(res.traces[:, j] - tr[:, j])) < tol, (shortcut, j)


def test_qp_solutions_match_an_independent_solver(high_mpc, saturating_run):
    _, run = saturating_run
    mpc = high_mpc
    H = mpc.gpc.H
    used = [e for e in run.log if e[3][0]]
    rng = np.random.default_rng(0)
    picks = rng.choice(len(used), size=8, replace=False)
    for j in picks:
        f, u_prev, dU, _ = used[j]
        lo, hi = mpc._bounds(u_prev)
        s = mpc.scale  # the same problem, solved by SLSQP on scaled variables

        def J(z, f=f, s=s):
            x = z * s
            return float(x @ H @ x + 2 * f @ x)

        def dJ(z, f=f, s=s):
            return (2 * H @ (z * s) + 2 * f) * s

        con = LinearConstraint(mpc.Acon * s[None, :], lo, hi)
        ref = minimize(J, np.zeros_like(dU), jac=dJ, constraints=[con], method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 1000})
        assert ref.success
        x_ref = ref.x * s
        c = mpc.Acon @ dU
        assert np.all(c >= lo - 1e-6) and np.all(c <= hi + 1e-6)
        Jo, Jr = J(dU / s), J(ref.x)
        # OSQP (refined on its active set) is at least as good as SLSQP, and the two agree
        # (SLSQP's own accuracy on this conditioning is ~1e-5 deg per move)
        assert Jo <= Jr + 1e-9 * max(1.0, abs(Jr))
        assert abs(Jo - Jr) <= 1e-6 * max(1.0, abs(Jr))
        assert np.max(np.abs(dU[mpc.first] - x_ref[mpc.first])) < 1e-4


def test_cost_per_sample_is_measured(saturating_run):
    _, run = saturating_run
    cpu = np.array(run.cpu_s)
    assert cpu.size == run.samples
    assert np.median(cpu) < 1e-3  # far inside the 10 ms sample (p99: docs/controllers.md)
