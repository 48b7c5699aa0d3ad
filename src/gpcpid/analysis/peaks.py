"""The peak of a sensitivity (``Ms = max|1/(1+L)|``, ``Mt = max|L/(1+L)|``) past its grid
maximum: the package's two refinements, side by side.

Both start from the maximum of the values on a log-spaced frequency grid and evaluate the
exact response only near it; they are different procedures and give different last digits, so
each caller keeps its own (the numbers they report stay those they always gave):

* :func:`refine_peak_zoom` (:meth:`gpcpid.analysis.loop_model.LoopModel.evaluate` with
  ``refine=True``: the weight searches, MIGO, the design's reported ``Ms``/``Mt``): three
  passes of 41 log-spaced points between the neighbours of the current best, never below the
  grid's maximum;
* :func:`refine_peak_parabola` (the ``gpcpid serve`` page): the vertex of the parabola in
  ``log w`` through the grid maximum and its two neighbours, taken when the exact value there
  is larger.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["refine_peak_parabola", "refine_peak_zoom"]


def refine_peak_zoom(w: np.ndarray, j: int, f: Callable[[np.ndarray], np.ndarray]
                     ) -> tuple[float, float]:
    """``(peak, w_peak)`` of ``f`` (exact values at any frequencies) around the grid point
    ``w[j]``: three passes of 41 log-spaced points, each between the neighbours of the previous
    pass's best (the first between ``w[j-1]`` and ``w[j+1]``)."""
    lo = w[max(j - 1, 0)]
    hi = w[min(j + 1, w.size - 1)]
    best_v, best_w = -math.inf, math.nan
    for _ in range(3):
        x = np.geomspace(lo, hi, 41)
        with np.errstate(all="ignore"):
            v = f(x)
        k = int(np.argmax(v))
        if v[k] > best_v:
            best_v, best_w = float(v[k]), float(x[k])
        lo, hi = x[max(k - 1, 0)], x[min(k + 1, x.size - 1)]
    return best_v, best_w


def refine_peak_parabola(w: np.ndarray, vals: np.ndarray,
                         f: Callable[[np.ndarray], np.ndarray]) -> tuple[float, float]:
    """``(peak, w_peak)``: the grid maximum of ``vals`` (``f`` on the grid ``w``), refined by the
    vertex of the parabola through it and its neighbours in ``log w``, kept when ``f`` (exact)
    is larger there."""
    k = int(np.argmax(vals))
    best, wbest = float(vals[k]), float(w[k])
    if 0 < k < w.size - 1:
        x = np.log(w[k - 1:k + 2])
        y = vals[k - 1:k + 2]
        den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
        a2 = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
        a1 = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0])
              + x[0] ** 2 * (y[1] - y[2])) / den
        if a2 < 0:
            xv = float(np.clip(-a1 / (2 * a2), x[0], x[2]))
            v = float(f(np.array([math.exp(xv)]))[0])
            if v > best:
                best, wbest = v, math.exp(xv)
    return best, wbest
