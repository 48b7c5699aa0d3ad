"""The page's loop analysis: margins, ``Ms``, ``Mt``, spectral radius and the Bode / Nyquist
data of a :class:`~gpcpid.web.designs.PidSet` on the full-order plant, from the library's
frequency-response core (:mod:`gpcpid.analysis.freqresp`, :mod:`gpcpid.analysis.margins`,
:mod:`gpcpid.analysis.peaks`)."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from gpcpid.analysis.closed_loop import spectral_radius
from gpcpid.analysis.freqresp import RollPlantResponse
from gpcpid.analysis.margins import margins_from_function
from gpcpid.analysis.peaks import refine_peak_parabola
from gpcpid.analyze.responses import frequency_data
from gpcpid.plant import RollPlant
from gpcpid.web.arrays import encode_array
from gpcpid.web.designs import PidSet

__all__ = ["N_GRID", "PLOT_STRIDE", "W_MIN", "loop_analysis", "plant_response"]

N_GRID = 4000
"""Frequency grid of the margins (log-spaced from ``W_MIN`` to ``pi/Ts``, as the library's)."""
W_MIN = 1e-4
PLOT_STRIDE = 8
"""Every ``PLOT_STRIDE``-th grid frequency is sent for the Bode and Nyquist plots."""


_PR_LOCK = threading.Lock()
_PR_CACHE: OrderedDict[tuple[RollPlant, float], RollPlantResponse] = OrderedDict()


def plant_response(plant: RollPlant, Ts: float) -> RollPlantResponse:
    """Cached :class:`~gpcpid.analysis.freqresp.RollPlantResponse` on the page's grid
    (:data:`N_GRID` points from :data:`W_MIN` to ``pi/Ts``; the plant's response does not change
    with the tuning)."""
    key = (plant, float(Ts))
    with _PR_LOCK:
        hit = _PR_CACHE.get(key)
        if hit is not None:
            _PR_CACHE.move_to_end(key)
            return hit
    pr = RollPlantResponse(plant, Ts, grid=np.geomspace(W_MIN, math.pi / Ts, N_GRID))
    with _PR_LOCK:
        _PR_CACHE[key] = pr
        while len(_PR_CACHE) > 32:
            _PR_CACHE.popitem(last=False)
    return pr


def loop_analysis(plant: RollPlant, ctl: PidSet, Ts: float, ms_target: float
                  ) -> dict[str, Any]:
    """Loop broken at the sensor, ``L = sum_i Cy_i Gd_i``: margins (the library's
    :func:`~gpcpid.analysis.margins.margins_from_function` on the exact response),
    ``Ms = max|1/(1+L)|`` and ``Mt = max|L/(1+L)|`` (grid maximum refined by a parabola,
    :func:`~gpcpid.analysis.peaks.refine_peak_parabola`, checked on the exact response),
    closed-loop spectral radius on the full-order plant, and the plot data."""
    pr = plant_response(plant, Ts)
    fb = ctl.feedback()
    idx = {"fin": 0, "thruster": 1}

    def L(w: np.ndarray) -> np.ndarray:
        z, G = pr.at(w)
        out = np.zeros(z.shape, dtype=complex)
        for ch, (num, den) in fb.items():
            out += np.polyval(num, z) / np.polyval(den, z) * G[idx[ch]]
        return out

    mg = margins_from_function(L, Ts, w_min=W_MIN, n=N_GRID)
    w = pr.grid
    Lg = L(w)

    def s_mag(x: np.ndarray) -> np.ndarray:
        return 1.0 / np.abs(1.0 + x)

    def t_mag(x: np.ndarray) -> np.ndarray:
        return np.abs(x / (1.0 + x))

    # the grid is 0.4 % wide: the parabola through the grid maximum and its neighbours
    ms, w_ms = refine_peak_parabola(w, s_mag(Lg), lambda x: s_mag(L(x)))
    mt, _ = refine_peak_parabola(w, t_mag(Lg), lambda x: t_mag(L(x)))
    rho = float(spectral_radius(pr.closed_loop_poles(fb)))
    sl = slice(None, None, PLOT_STRIDE)
    # the Bode data of `gpcpid analyze` (continuous phase, one convention for every curve),
    # unwrapped on the full grid before it is thinned for the plot
    fr = frequency_data(w, Lg)
    Lp = fr.response[sl]
    return {
        "margins": mg.to_dict(), "ms": ms, "w_ms": w_ms, "mt": mt,
        "ms_ok": bool(ms <= ms_target), "spectral_radius": rho, "stable": bool(rho < 1.0),
        "freq": {"w": encode_array(w[sl]), "mag_db": encode_array(fr.mag_db[sl]),
                 "phase_deg": encode_array(fr.phase_deg[sl]),
                 "re": encode_array(Lp.real), "im": encode_array(Lp.imag)},
    }
