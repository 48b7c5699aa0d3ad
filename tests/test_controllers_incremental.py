"""Incremental GPC (Δu cost, CARIMA model): offset-free without an integral weight, first move
against a numerical minimisation, exact PID form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

from gpcpid import condition
from gpcpid.controllers.incremental import design_incremental, incremental_gpc
from gpcpid.controllers.linear import analyse
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate


@pytest.fixture(scope="module")
def low_auto():
    return design_incremental(condition("low"), "both")


def test_offset_free_without_integral_weight(low_auto):
    g = low_auto
    assert "q_integral" not in g.to_info()
    pl = condition("low")
    a = analyse(g.state_space_controller(), pl, margins=False)
    assert a.stable and a.ms <= 1.6 + 1e-9
    # a constant input disturbance on each actuator and +30 % on A1: still no offset
    res = simulate(pl.replace(A1=pl.A1 * 1.3), g, duration=60.0,
                   disturbances=Disturbances(fin=1.0, fin_start=20.0, thruster=0.3,
                                             thruster_start=20.0))
    m = res.metrics.run(0)
    assert abs(m["steady_state_error"]) < 1e-6
    assert abs(m["steady_state_thruster"]) < 1e-3  # the fin holds the steady state


def _carima_predict(models, y3, past, dU, p, m):
    """y(k+1..k+p) from the difference equation of the incremental model, written out
    (lumped numerators, delays h_i): y3 = (y(k), y(k-1), y(k-2)); past[i] = Δu_i(k-1),
    Δu_i(k-2), ...; dU[i] = the m moves of input i."""
    a1, a2 = models[0].a1, models[0].a2
    ys = list(reversed(y3))  # y(k-2), y(k-1), y(k)
    hist = [dict(enumerate(past[i], start=1)) for i in range(len(models))]  # lag -> value
    out = []
    for l in range(p):  # y(k+l+1)
        dy1 = ys[-1] - ys[-2]
        dy0 = ys[-2] - ys[-3]
        inc = -a1 * dy1 - a2 * dy0
        for i, dm in enumerate(models):
            j = l - dm.h  # Δu_i(k + l - h)
            du = (dU[i][j] if j < m else 0.0) if j >= 0 else hist[i].get(-j, 0.0)
            inc += (dm.b1 + dm.b2) * du
        ys.append(ys[-1] + inc)
        out.append(ys[-1])
    return np.array(out)


def test_first_move_equals_a_numerical_minimisation_of_the_cost(low_auto):
    g = dataclasses.replace(low_auto)
    rng = np.random.default_rng(5)
    nu, m, p = g.nu, g.m, g.p
    y3 = rng.normal(size=3)
    past = [rng.normal(size=dm.h) * 0.1 for dm in g.models]
    u_prev = rng.normal(size=nu)
    r = 2.0
    lims = g.limits
    beta = g.beta

    def J(x):
        dU = x.reshape(nu, m)
        y = _carima_predict(g.models, y3, past, dU, p, m)
        yprev = np.r_[y3[0], y[:-1]]
        c = float(np.sum((y - r) ** 2 + g.q_rate * (y - yprev) ** 2)) / beta**2
        for i in range(nu):
            c += g.lam * float(np.sum((dU[i] / lims[i]) ** 2))
        if nu == 2:
            ut = u_prev[1] + np.r_[np.cumsum(dU[1]), np.full(p - m, np.sum(dU[1]))]
            c += g.lam * g.hold * float(np.sum((ut / lims[1]) ** 2))
        return c

    # the law's state ζ = [y(k), y(k-1), y(k-2), Δu_fin(k-1..), Δu_thr(k-1..), u(k-1)]
    zeta = np.concatenate([y3, *past, u_prev])
    first = -g.K @ zeta + g.Kr * r
    # J is quadratic: central differences of the direct cost give its gradient and Hessian
    # exactly (up to rounding) for any step; one Newton step is then its minimiser
    n = nu * m
    h = 1.0
    E = np.eye(n) * h
    x0 = np.zeros(n)
    grad = np.array([(J(x0 + E[i]) - J(x0 - E[i])) / (2 * h) for i in range(n)])
    Hn = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Hn[i, j] = (J(E[i] + E[j]) - J(E[i] - E[j]) - J(-E[i] + E[j]) + J(-E[i] - E[j])
                        ) / (4 * h * h)
    x = np.linalg.solve(Hn, -grad)
    assert np.allclose(x.reshape(nu, m)[:, 0], first, rtol=1e-6,
                       atol=1e-9 * np.max(np.abs(first)))
    # and a general-purpose minimiser started there does not find a lower cost
    res = minimize(J, x, method="BFGS", options={"gtol": 1e-12})
    assert J(g.moves(zeta, r)) <= res.fun * (1 + 1e-9)


def test_pid_form_is_exact_without_dead_time_and_runs_the_same_commands(low_auto):
    dm = dataclasses.replace(low_auto.models[0], h=0)
    g = incremental_gpc([dm], ("fin",), p=30, m=6, lam=1e7, q_rate=10.0, limits=[10.0])
    pf = g.pid_form()
    assert pf["exact"] and pf["dropped"] <= 1e-12 * np.max(np.abs(g.K))
    pid = pf["pid"]["fin"]
    assert pid.gains.tf == 0.0 and pid.derivative_on == "measurement"
    pl = condition("low")
    ss = g.state_space_controller()
    a = simulate(pl, ss, duration=5.0, limits=False, reference="step:5",
                 disturbances=Disturbances(fin=0.5, fin_start=2.0))
    b = simulate(pl, {"fin": pid}, duration=5.0, limits=False, reference="step:5",
                 disturbances=Disturbances(fin=0.5, fin_start=2.0))
    ua, ub = a.signal("u_fin")[0], b.signal("u_fin")[0]
    assert np.max(np.abs(ua)) > 1.0
    assert np.max(np.abs(ua - ub)) < 1e-9 * max(1.0, np.max(np.abs(ub)))
    # with the dead time the PID form is truncated (it drops the past-move feedback)
    trunc = incremental_gpc([low_auto.models[0]], ("fin",), p=30, m=6, lam=1e7, q_rate=10.0,
                            limits=[10.0]).pid_form()
    assert low_auto.models[0].h > 0 and not trunc["exact"] and trunc["dropped"] > 0
