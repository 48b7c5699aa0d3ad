"""The measurement filter of the PID loop: ``F(s) = 1 / (1 + s Tf + (s Tf)^2 / 2)``.

Åström and Hägglund's second-order filter on the measurement (Åström & Hägglund, *Advanced PID
Control*, 2006, section 3.5; Romero Segovia, Hägglund & Åström, J. Process Control 2014): a
Butterworth-like pair of poles at ``s = (-1 +- j)/Tf``, unit gain at DC, roll-off 40 dB/decade
above ``1/Tf``. The PID then acts on the filtered measurement ``yf`` in all its terms
(proportional, integral, derivative), so its high-frequency gain to sensor noise is bounded:
the filter is part of the controller (designed with the gains by the GPC-PID's search, run by
the simulator's kernels and by the exported C, analysed in every loop check).

Discrete form run at ``Ts``: the bilinear (Tustin) transform of ``F(s)`` without prewarping,
``s = (2/Ts)(z - 1)/(z + 1)``, with ``c = 2 Tf / Ts``::

    F(z) = (z + 1)^2 / (a0 z^2 + (2 - c^2) z + (1 - c + c^2/2)),   a0 = 1 + c + c^2/2

normalised to a monic denominator; run in transposed direct form II (``yf = b0 y + w1``,
``w1' = b1 y - a1 yf + w2``, ``w2' = b2 y - a2 yf``). The bilinear map keeps the unit DC gain
exactly, maps the stable continuous poles inside the unit circle for every ``Tf > 0`` and puts
the filter's double zero at ``z = -1`` (no gain to noise at the Nyquist frequency); it adds no
sample of delay (a step-invariant form would). ``Tf = 0`` is no filter (``F = 1``): the kernels
then skip it, so a loop without a filter runs exactly as before the filter existed.

Pure numpy (and an inlined numba update); importing this module compiles nothing.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numba as nb
import numpy as np

from gpcpid.errors import InputError, check_nonneg, check_positive

__all__ = [
    "MF_LEN",
    "check_filter_tf",
    "filter_sequence",
    "measurement_filter_coefficients",
    "measurement_filter_init",
    "measurement_filter_ss",
    "measurement_filter_step",
    "measurement_filter_tf",
    "mfilter_rest",
    "mfilter_update",
    "shared_filter_tf",
]

MF_LEN = 5
"""Length of the coefficient vector ``(b0, b1, b2, a1, a2)``."""


def check_filter_tf(value: object) -> float:
    """The filter's time constant ``Tf`` [s]: a finite number >= 0 (0: no filter)."""
    tf = check_nonneg("filter_tf", value)
    if not math.isfinite(tf):
        raise InputError("filter_tf", "must be a finite number >= 0 [s] (0: no filter)", value)
    return tf


def shared_filter_tf(values: Iterable[float]) -> float:
    """The one ``Tf`` of a loop's channels (``values``: their ``filter_tf``; one sensor, one
    filter, so they must agree; 0 for no channel)."""
    tfs = sorted({check_filter_tf(v) for v in values})
    if len(tfs) > 1:
        raise InputError("filter_tf", "the channels of one loop share one measurement filter "
                         "(one sensor): give them the same filter_tf", tfs)
    return tfs[0] if tfs else 0.0


def measurement_filter_coefficients(filter_tf: float, Ts: float) -> np.ndarray:
    """``(b0, b1, b2, a1, a2)`` of the discrete filter (module docstring); ``(1, 0, 0, 0, 0)``
    for ``filter_tf = 0``."""
    tf = check_filter_tf(filter_tf)
    Ts = check_positive("Ts", Ts)
    if tf == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    c = 2.0 * tf / Ts
    a0 = 1.0 + c + 0.5 * c * c
    return np.array([1.0 / a0, 2.0 / a0, 1.0 / a0, (2.0 - c * c) / a0,
                     (1.0 - c + 0.5 * c * c) / a0])


def measurement_filter_tf(filter_tf: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of ``F(z)`` in descending powers of ``z`` (monic ``den``); ``([1], [1])``
    for no filter."""
    b0, b1, b2, a1, a2 = measurement_filter_coefficients(filter_tf, Ts)
    if filter_tf == 0.0:
        return np.array([1.0]), np.array([1.0])
    return np.array([b0, b1, b2]), np.array([1.0, a1, a2])


def measurement_filter_ss(filter_tf: float, Ts: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of the filter ``y -> yf`` with the states of the transposed direct form
    II that runs (``w1, w2``); empty state for no filter."""
    b0, b1, b2, a1, a2 = measurement_filter_coefficients(filter_tf, Ts)
    if filter_tf == 0.0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    A = np.array([[-a1, 1.0], [-a2, 0.0]])
    B = np.array([[b1 - a1 * b0], [b2 - a2 * b0]])
    C = np.array([[1.0, 0.0]])
    D = np.array([[b0]])
    return A, B, C, D


def measurement_filter_init(coeffs: np.ndarray, y0: float) -> tuple[float, float]:
    """The states ``(w1, w2)`` at rest with the measurement at ``y0`` (``yf = y0``: no start
    transient)."""
    _, b1, b2, a1, a2 = (float(c) for c in coeffs)
    return mfilter_rest(b1, b2, a1, a2, float(y0))


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def mfilter_rest(c1: float, c2: float, c3: float, c4: float, y0: float) -> tuple[float, float]:
    """The states ``(w1, w2)`` at rest at ``y0`` from the coefficients ``(b1, b2, a1, a2)``
    (:func:`measurement_filter_init` on scalars; the kernels and the exported C start the filter
    with these expressions, in this order)."""
    return (((c1 - c3) + c2) - c4) * y0, (c2 - c4) * y0


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="never")
def mfilter_update(c0: float, c1: float, c2: float, c3: float, c4: float, w1: float,
                   w2: float, y: float) -> tuple[float, float, float]:
    """One filter sample on scalars: coefficients ``(b0, b1, b2, a1, a2)``, states ``w1, w2``
    and the measurement ``y``; returns ``(yf, w1', w2')``. The single source of truth of the
    filter's equations (the kernels call it; the C export restates it, tested to 1e-12).

    Not inlined (``inline="never"``), so that it keeps its own strict IEEE arithmetic inside
    the kernels, which let LLVM fuse multiply-adds elsewhere: the filter's slow poles (near
    ``z = 1`` for ``Tf >> Ts``) carry a last-bit difference for many samples and the PID's
    gain amplifies it (a fused kernel filter differed from the strict C by 1.3e-12 of the
    command range at ``Tf = 0.2 s``); strict, the kernels' filtered measurement equals the
    Python reference's and the generated C's bit for bit, in the scalar and the lane kernel
    alike."""
    yf = c0 * y + w1
    w1n = c1 * y - c3 * yf + w2
    w2n = c2 * y - c4 * yf
    if abs(w1n) < 1e-290:  # flush before subnormal (see gpcpid.control.pid.pid_core)
        w1n = 0.0
    if abs(w2n) < 1e-290:
        w2n = 0.0
    return yf, w1n, w2n


def measurement_filter_step(coeffs: np.ndarray, state: np.ndarray, y: float
                            ) -> tuple[float, np.ndarray]:
    """Pure step: ``(yf, new_state) = measurement_filter_step(coeffs, (w1, w2), y)``."""
    c = [float(v) for v in coeffs]
    yf, w1, w2 = mfilter_update(c[0], c[1], c[2], c[3], c[4], float(state[0]),
                                float(state[1]), float(y))
    return yf, np.array([w1, w2])


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _filter_sequence(c: np.ndarray, y: np.ndarray, y0: float) -> np.ndarray:
    out = np.empty_like(y)
    w1, w2 = mfilter_rest(c[1], c[2], c[3], c[4], y0)
    for k in range(y.shape[0]):
        out[k], w1, w2 = mfilter_update(c[0], c[1], c[2], c[3], c[4], w1, w2, y[k])
    return out


def filter_sequence(filter_tf: float, Ts: float, y: np.ndarray, y0: float = 0.0) -> np.ndarray:
    """The filter run over the samples ``y`` from rest at ``y0`` (the kernels' equations,
    :func:`mfilter_rest` and :func:`mfilter_update`); ``y`` itself for no filter."""
    y = np.ascontiguousarray(y, dtype=float)
    if filter_tf == 0.0:
        return y.copy()
    return _filter_sequence(measurement_filter_coefficients(filter_tf, Ts), y, float(y0))
