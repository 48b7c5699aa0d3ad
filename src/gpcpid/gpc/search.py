"""The deterministic search of every "largest integral gain subject to ``Ms <= target``" tuner.

Each candidate is judged by :class:`gpcpid.analysis.loop_model.LoopModel` (the fast robustness
checks of the full-order sampled-data loop).

:func:`maximize` is the search used by every "largest integral gain subject to ``Ms <= target``"
tuner of the package (the GPC weights, MIGO): a coarse grid over the box, then a compass
(pattern) search with halving steps from the best feasible point. It is deterministic: same
inputs, same answer. Given a batch form of the objective it evaluates the grid in one call and
the compass step's neighbours speculatively in batches, and takes exactly the same path
(:func:`maximize`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gpcpid.errors import InputError

__all__ = ["SearchResult", "maximize"]


@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`maximize`: the best feasible point ``x`` (``None`` if none), its
    objective ``value``, and the smallest ``ms`` seen anywhere (for the error message when
    nothing is feasible)."""

    x: np.ndarray | None
    value: float
    best_ms: float
    evaluations: int


def _better(v: float, than: float) -> bool:
    """A relative improvement of more than 1e-12 (for a negative best too: with
    ``best * (1 + 1e-12)`` alone an equal or slightly worse value would count as an
    improvement and the search could cycle between equal points)."""
    need = than * (1.0 + 1e-12) if than >= 0 else than * (1.0 - 1e-12)
    return v > need


def maximize(func: Callable[[np.ndarray], tuple[bool, float, float]], lower: Sequence[float],
             upper: Sequence[float], step: float | Sequence[float] = 0.5,
             tol: float = 1.0 / 64.0, *,
             batch: Callable[[np.ndarray], Sequence[tuple[bool, float, float]]] | None = None,
             starts: int = 1) -> SearchResult:
    """Maximise ``value`` over the box subject to ``feasible``, with
    ``func(x) -> (feasible, value, ms)``.

    A full grid of spacing ``step`` (a number, or one per axis) over ``[lower, upper]``, then a
    compass search (the ``3^n - 1`` neighbours at the current step, half the grid's spacing on
    each axis at first, taken in a fixed order, moving to the first that improves the value by
    more than ``1e-12`` relative; the step halved when none does)
    from the best feasible grid point down to ``tol``. Points outside the box are not tried.

    ``batch(X) -> [func(x) for x in X]`` (``X`` of shape ``(k, n)``), when given, must return
    what ``func`` returns for each row; it serves the grid in one call and, in the compass
    stage, every neighbour still to be tried from the current point in one call (points that
    the sequential search then never consults are computed but ignored). The search's path, its
    result and the reported ``evaluations`` (points consulted) and ``best_ms`` are those of the
    sequential search with ``func``.

    ``starts > 1`` also searches around each of the next ``starts - 1`` best feasible grid
    points (in decreasing value; grid order on a tie): a grid of half the spacing over one grid
    step around the point, then its compass search; the best end point is kept (the first
    search's on a tie, so the result is never worse than with one start). A feasible region
    made of thin pieces, which the coarse grid crosses at poor points, otherwise leaves the
    search at a poor local optimum.
    """
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    steps = np.broadcast_to(np.asarray(step, dtype=float), lo.shape)
    axes = [np.arange(a, b + 1e-9, st) for a, b, st in zip(lo, hi, steps, strict=True)]
    best_x: np.ndarray | None = None
    best_v = -math.inf
    best_ms = math.inf
    failed = (False, -math.inf, math.inf)
    computed: dict[tuple[float, ...], tuple[bool, float, float]] = {}
    consulted: set[tuple[float, ...]] = set()

    def key(x: np.ndarray) -> tuple[float, ...]:
        return tuple(np.round(x, 12))

    def compute(X: np.ndarray) -> None:
        todo = [x for x in X if key(x) not in computed]
        if not todo:
            return
        if batch is not None and len(todo) > 1:
            try:
                rs = list(batch(np.array(todo)))
            except (InputError, np.linalg.LinAlgError, FloatingPointError, ValueError):
                rs = [None] * len(todo)  # find the culprit one by one
            for x, r in zip(todo, rs, strict=True):
                computed[key(x)] = r if r is not None else _one(x)
        else:
            for x in todo:
                computed[key(x)] = _one(x)

    def _one(x: np.ndarray) -> tuple[bool, float, float]:
        try:
            return func(x)
        except (InputError, np.linalg.LinAlgError, FloatingPointError, ValueError):
            return failed

    def call(x: np.ndarray) -> tuple[bool, float, float]:
        nonlocal best_ms
        k = key(x)
        if k not in computed:
            compute(x[None, :])
        r = computed[k]
        if k not in consulted:
            consulted.add(k)
            if math.isfinite(r[2]):
                best_ms = min(best_ms, r[2])
        return r

    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T
    if batch is not None:
        compute(grid)
    feasible: list[tuple[float, int]] = []
    for i, pt in enumerate(grid):
        ok, v, _ = call(pt)
        if ok:
            feasible.append((-v, i))
    if not feasible:
        return SearchResult(None, -math.inf, best_ms, len(consulted))
    feasible.sort()
    dirs = np.array([d for d in np.ndindex(*(3,) * len(axes)) if any(c != 1 for c in d)],
                    dtype=float) - 1.0

    def inside(x: np.ndarray) -> bool:
        return not (np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12))

    def compass(x0: np.ndarray, v0: float) -> tuple[np.ndarray, float]:
        bx, bv = x0, v0
        frac = 0.5  # the compass step, a fraction of each axis's grid step
        smax = float(np.max(steps))
        while frac * smax >= tol:
            h = frac * steps
            improved = True
            while improved:
                improved = False
                for j, d in enumerate(dirs):
                    x = bx + h * d
                    if not inside(x):
                        continue
                    if batch is not None and key(x) not in computed:
                        ahead = [y for y in (bx + h * dirs[j:]) if inside(y)]
                        compute(np.array(ahead))
                    ok, v, _ = call(x)
                    if ok and _better(v, bv):
                        bx, bv, improved = x, v, True
            frac /= 2.0
        return bx, bv

    best_x, best_v = compass(grid[feasible[0][1]].copy(), -feasible[0][0])
    extra = 0
    for _neg, i in feasible[1:max(1, int(starts))]:
        # a local search around the next best grid point: the box of one grid step around it,
        # half the grid's spacing, then its compass search
        x0 = grid[i]
        sub = maximize(func, np.maximum(lo, x0 - steps), np.minimum(hi, x0 + steps),
                       step=steps / 2.0, tol=tol, batch=batch)
        extra += sub.evaluations
        best_ms = min(best_ms, sub.best_ms)
        if sub.x is not None and _better(sub.value, best_v):
            best_x, best_v = sub.x, sub.value
    return SearchResult(best_x, best_v, best_ms, len(consulted) + extra)
