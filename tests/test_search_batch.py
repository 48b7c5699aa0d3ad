"""The weight search's batch path (issue 12: a design fast enough for a live page).

The grid and the compass neighbours are evaluated in batches; these tests show that the batch
path is the sequential search: the same point, value, evaluations and best Ms on synthetic
problems (against a plain sequential reimplementation of the search) and on the vehicle's
designs, and that the batched pieces (gains, frequency screen, eigenvalues) agree row by row
with their one-candidate forms and with python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gpcpid.gpc.weights as gpc_auto
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.control.pid import PidGains, loop_controller, pid_tf_coefficients
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.channel import reduce_and_discretize
from gpcpid.gpc.memo import SEARCHES
from gpcpid.gpc.search import maximize
from gpcpid.gpc.weights import GpcProblem
from gpcpid.plant import condition


def _reference_maximize(func, lo, hi, step, tol):
    """The search as its docstring states it, written out plainly (no cache, no batches)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.arange(a, b + 1e-9, step) for a, b in zip(lo, hi, strict=True)]
    seen: dict[tuple, tuple] = {}

    def f(x):
        k = tuple(np.round(x, 12))
        if k not in seen:
            seen[k] = func(x)
        return seen[k]

    best_x, best_v = None, -math.inf
    for pt in np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T:
        ok, v, _ = f(pt)
        if ok and v > best_v:
            best_x, best_v = pt.copy(), v
    if best_x is None:
        return None, -math.inf, len(seen)
    dirs = np.array([d for d in np.ndindex(*(3,) * len(axes)) if any(c != 1 for c in d)],
                    float) - 1.0
    h = step / 2.0
    while h >= tol:
        improved = True
        while improved:
            improved = False
            for d in dirs:
                x = best_x + h * d
                if np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12):
                    continue
                ok, v, _ = f(x)
                if ok and v > best_v + 1e-12 * abs(best_v):
                    best_x, best_v, improved = x, v, True
        h /= 2.0
    return best_x, best_v, len(seen)


@settings(max_examples=40, deadline=None)
@given(c=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       r=st.floats(0.5, 4.0), n=st.integers(2, 3))
def test_batch_search_takes_the_sequential_path(c, r, n):
    """A smooth objective with a ball constraint: batch == no batch == the plain search."""
    c = np.asarray(c[:n])

    def func(x):
        v = -float(np.sum((x - c) ** 2)) + 0.3 * float(np.sin(3 * x[0]))
        return bool(np.sum(x**2) <= r * r), v, float(np.sum(x**2))

    calls = []

    def batch(X):
        calls.append(len(X))
        return [func(x) for x in X]

    lo, hi = [-4.0] * n, [4.0] * n
    seq = maximize(func, lo, hi, step=1.0, tol=1 / 32)
    bat = maximize(func, lo, hi, step=1.0, tol=1 / 32, batch=batch)
    ref_x, ref_v, ref_n = _reference_maximize(func, lo, hi, 1.0, 1 / 32)
    assert calls and calls[0] == 9**n  # the grid in one call
    assert seq.x is not None and bat.x is not None
    np.testing.assert_array_equal(bat.x, seq.x)
    np.testing.assert_array_equal(seq.x, ref_x)
    assert bat.value == seq.value == ref_v
    assert bat.evaluations == seq.evaluations == ref_n
    assert bat.best_ms == seq.best_ms


def test_batch_failures_fall_back_to_single_points():
    """A batch that raises is redone point by point; a point that raises is infeasible."""
    def func(x):
        if x[0] > 1.5:
            raise np.linalg.LinAlgError("singular")
        return True, -float((x[0] - 1.0) ** 2 + x[1] ** 2), 1.0

    def batch(X):
        return [func(x) for x in X]

    a = maximize(func, [-3, -3], [3, 3], step=1.0, tol=1 / 16)
    b = maximize(func, [-3, -3], [3, 3], step=1.0, tol=1 / 16, batch=batch)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.evaluations == b.evaluations
    np.testing.assert_allclose(b.x, [1.0, 0.0])


def _models(plant, Ts=0.01):
    out = []
    for ch in ("fin", "thruster"):
        G, L = plant.channel(ch)
        out.append(reduce_and_discretize(np.asarray(G.num[0][0]), np.asarray(G.den[0][0]), L,
                                         Ts, "dominant", None, "round")[1])
    return out


def test_batched_gains_are_the_single_gains_row_by_row():
    models = _models(condition("middle"))
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-4, 12, 40), rng.uniform(-9, 4, 40),
                         rng.uniform(-4, 8, 40)])
    for joint in (True, False):
        prob = GpcProblem(models, p=30, m=6, joint=joint, limits=[10.0, 3.0])
        K = prob.gains_many(X)
        for i, x in enumerate(X):
            np.testing.assert_array_equal(K[i], np.array(prob.gains(x)))
        # a row alone gives the same bits as in the batch
        np.testing.assert_array_equal(prob.gains_many(X[7:8])[0], K[7])


def test_screen_and_spectral_radii_agree_with_python_control():
    """The batched frequency screen and eigenvalues against python-control's feedback loop
    for a few PID pairs on the full-order high-altitude plant."""
    plant = condition("high")
    Ts = 0.01
    model = LoopModel.from_roll(plant, ("fin", "thruster"), Ts)
    rng = np.random.default_rng(1)
    cands = [[PidGains(kp=rng.uniform(0.5, 20), ki=rng.uniform(0.01, 5),
                       kd=rng.uniform(0.1, 10), tf=0.01) for _ in range(2)]
             for _ in range(6)]
    nums, dens, ctrls = [], [], []
    for gs in cands:
        tfs = [pid_tf_coefficients(g, Ts)[1] for g in gs]
        k = max(len(t[0]) for t in tfs)
        nums.append([np.pad(t[0], (k - len(t[0]), 0)) for t in tfs])
        dens.append([np.pad(t[1], (k - len(t[1]), 0)) for t in tfs])
        A, B, C, D = loop_controller({ch: (g, 0.0, "measurement")
                                      for ch, g in zip(("fin", "thruster"), gs, strict=True)},
                                     Ts)
        ctrls.append((A, B[:, 1:], C, D[:, 1:]))
    L = np.array([model.loop_response([(np.array(nums[i][j]), np.array(dens[i][j]))
                                       for j in range(2)]) for i in range(len(cands))])
    ok, ms = model.screen_response(L, 1e9)
    rho = model.spectral_radii(ctrls)
    assert np.all(ok == np.isfinite(ms))
    for i in range(len(cands)):
        tfs = [(np.array(nums[i][j]), np.array(dens[i][j])) for j in range(2)]
        ev = model.evaluate(tfs)
        assert ms[i] == pytest.approx(ev.ms, rel=1e-12)
        # python-control: the same loop from the shift-register plant and the controller
        P = control.ss(model.Ap, model.Bp, model.Cp, np.zeros((1, 2)), Ts)
        K = control.ss(*ctrls[i], Ts)  # y -> u, sign included
        cl = control.feedback(P, K, sign=+1)
        assert rho[i] == pytest.approx(float(np.max(np.abs(cl.poles()))), rel=1e-9)


@pytest.mark.parametrize("cond", ["high", "low"])
def test_vehicle_design_is_the_same_with_and_without_batches(cond, monkeypatch):
    """design_autopilot with the batch path (the default) and with the search forced to
    one candidate at a time give the same weights, horizons, evaluations and gains."""
    fast = design_autopilot(condition(cond))
    orig = gpc_auto.maximize

    def sequential(func, lo, hi, step=0.5, tol=1 / 64, *, batch=None, starts=1):
        return orig(func, lo, hi, step, tol, starts=starts)

    monkeypatch.setattr(gpc_auto, "maximize", sequential)
    SEARCHES.clear()  # search again (gpcpid.gpc.memo), one candidate at a time
    slow = design_autopilot(condition(cond))
    assert SEARCHES.info()["hits"] == 0
    SEARCHES.clear()  # (not kept for later tests: searched under the patch)
    assert fast.tuning.to_dict() == slow.tuning.to_dict()
    for ch in fast.channels:
        assert fast.channels[ch].gains == slow.channels[ch].gains


def test_search_ends_on_a_negative_plateau():
    """A flat negative objective: no neighbour improves, so the search stops (it used to cycle
    between equal points when the best value was negative)."""
    r = maximize(lambda x: (True, -1.0, 1.0), [-2, -2], [2, 2], step=1.0, tol=1 / 8)
    np.testing.assert_array_equal(r.x, [-2.0, -2.0])
    assert r.value == -1.0 and r.evaluations == 25 + 3 * 3  # 3 neighbours in the box per step


def test_more_starts_are_never_worse_and_escape_a_poor_optimum():
    """``starts``: the local searches around the next best grid points keep the first search's
    result unless one is better. On a plateau with a narrow peak between grid points, away
    from the best grid point's basin, one start ends at the plateau's best grid point; four
    find the peak."""
    def f(x):
        # a broad hill around (0, 0) (value up to 1) and a narrow one at (1.1, 2.9) (up to 5)
        v = 1.0 - 0.01 * (x[0] ** 2 + x[1] ** 2)
        peak = 5.0 - 40.0 * ((x[0] - 1.1) ** 2 + (x[1] - 2.9) ** 2)
        return True, float(max(v, peak)), 1.0

    one = maximize(f, [-4, -4], [4, 4], step=2.0, tol=1 / 64)
    four = maximize(f, [-4, -4], [4, 4], step=2.0, tol=1 / 64, starts=4)
    assert one.value < 1.0 + 1e-9
    assert four.value > 4.9 and four.value >= one.value
    same = maximize(lambda x: (True, -float(np.sum(x ** 2)), 1.0), [-4, -4], [4, 4], step=2.0,
                    starts=4)
    base = maximize(lambda x: (True, -float(np.sum(x ** 2)), 1.0), [-4, -4], [4, 4], step=2.0)
    np.testing.assert_array_equal(same.x, base.x)
