"""Disk margins (skew 0) of the sampled-data loop with the exact plant delay: loop-at-a-time at
the sensor and at each actuator input, and the two-input multiloop margin at both actuator
inputs at once.

Definitions (Seiler, Packard and Gahinet, "An introduction to disk margins", IEEE Control
Systems Magazine 40(5), 2020; skew ``sigma = 0``, the "balanced" disk; MATLAB ``diskmargin``,
python-control ``disk_margins``):

* A loop ``L`` (negative feedback: ``S = (I + L)^-1``; ``L = Cy Gd`` with ``u = -Cy y``) is
  perturbed at its break point by a multiplicative factor ``f = (1 + delta/2) / (1 - delta/2)``
  with complex ``|delta| < alpha`` (a disk in the complex plane, symmetric in dB about 1: gain
  and phase changes at the same time). The **disk margin** is the largest such ``alpha`` for
  which the closed loop stays stable for every perturbation of that size::

      alpha = 1 / max_w |S(e^{j w Ts}) - 1/2|         (SISO)

  maximised over ``w`` in ``(w_min, pi/Ts]`` on the dense log-spaced grid of
  :mod:`gpcpid.analysis.margins` (20000 points from 1e-4 rad/s), the peak refined on the exact
  response (:func:`gpcpid.analysis.peaks.refine_peak_zoom`); ``w`` is the frequency of that
  critical point. It needs the nominal closed loop stable (``stable``; ``nan`` margins beside
  ``"stable": false`` otherwise, as :class:`gpcpid.analysis.margins.Margins`).
* **Disk gain margin**: the real points of the disk, ``gain_lower_db = 20 log10((1 - alpha/2) /
  (1 + alpha/2))`` and ``gain_upper_db = 20 log10((1 + alpha/2) / (1 - alpha/2))`` (``-inf`` /
  ``inf`` when ``alpha >= 2``); symmetric in dB for skew 0. Always inside the classic gain
  margins: gain alone, with no phase change, is one perturbation of the disk.
* **Disk phase margin**: ``phase_deg = 2 atan(alpha/2)`` [deg], the pure phase change on the
  disk's boundary (``|f| = 1``); always at most the classic phase margin.
* **Multiloop disk margin** at both actuator inputs: the loop broken at the plant input is the
  2x2 ``L_in = C G``, ``C = [Cy_fin; Cy_thruster]`` (2x1) and ``G = [Gd_fin, Gd_thruster]``
  (1x2), ``S_in = (I + L_in)^-1 = I - C G / (1 + G C)``; each input gets its own independent
  ``f_i`` (diagonal ``Delta = diag(delta_1, delta_2)``), and ``alpha = 1 / max_w mu(S_in -
  I/2)``, ``mu`` the structured singular value for two complex scalar blocks. It is computed
  as the D-scaled upper bound ``inf_{d > 0} sigma_max(D M D^-1)``, ``D = diag(d, 1)``, which
  for two blocks *equals* ``mu`` (Doyle 1982: the bound is exact for up to three complex
  blocks), in closed form: with ``F(d) = ||D M D^-1||_F^2`` and ``|det M|`` fixed,
  ``sigma_max^2 = (F + sqrt(F^2 - 4 |det M|^2)) / 2`` grows with ``F``, whose minimum over
  ``d`` is ``|m11|^2 + |m22|^2 + 2 |m12 m21|``. python-control's ``disk_margins`` computes the
  same ``mu`` bound with SLICOT's AB13MD. ``alpha_unstructured = 1 / max_w sigma_max(S_in -
  I/2)`` (a full complex 2x2 perturbation, coupling the inputs) is reported beside it: a
  conservative lower bound on ``alpha``.

Loop-at-a-time margins perturb one break point with the others nominal; the multiloop margin
perturbs both inputs at once, so it is at most the smaller of the two input margins.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gpcpid.analysis.freqresp import LoopResponse, frequency_grid, input_loop, sensor_loop
from gpcpid.analysis.margins import siso_loop_stable
from gpcpid.analysis.peaks import refine_peak_zoom
from gpcpid.errors import InputError, check_positive

__all__ = [
    "BreakPointDisks",
    "DiskMargin",
    "branches_cg",
    "break_point_disk_margins",
    "disk_margin",
    "disk_margin_from_function",
    "loop_disk_margin",
    "mu_diagonal_2x2",
    "multiloop_disk_margin_from_function",
    "sigma_max_2x2",
]

_N_GRID = 20000
_W_MIN = 1e-4

ControllerPlant = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``w -> (Cy, Gd)``: each actuator's controller ``Cy_i(e^{j w Ts})`` and plant
``Gd_i(e^{j w Ts})`` (from its command to the sensor), both ``(n_inputs, len(w))``."""


@dataclass(frozen=True)
class DiskMargin:
    """Disk margin (skew 0) at one break point (definitions: the module docstring).

    Attributes
    ----------
    alpha : float
        Disk size: stable for every ``f = (1 + delta/2)/(1 - delta/2)``, ``|delta| < alpha``.
    gain_lower_db, gain_upper_db : float
        Disk gain margins [dB] (``<= 0`` and ``>= 0``; ``-inf``/``inf`` when ``alpha >= 2``).
    phase_deg : float
        Disk phase margin [deg], ``2 atan(alpha/2)``.
    w : float
        Frequency [rad/s] of the critical point (the peak of ``|S - 1/2|`` or of ``mu``).
    stable : bool or None
        The nominal closed loop's verdict (``False``: margins ``nan``).
    inputs : int
        Number of break points perturbed at once (1: loop-at-a-time; 2: multiloop).
    alpha_unstructured : float
        Multiloop only: ``1 / max_w sigma_max(S - I/2)``, the conservative bound for a full
        (coupling) perturbation; equal to ``alpha`` loop-at-a-time.
    """

    alpha: float
    gain_lower_db: float
    gain_upper_db: float
    phase_deg: float
    w: float
    stable: bool | None = None
    inputs: int = 1
    alpha_unstructured: float = math.nan

    @classmethod
    def from_alpha(cls, alpha: float, w: float, *, stable: bool | None = None, inputs: int = 1,
                   alpha_unstructured: float | None = None) -> DiskMargin:
        """The margins of a disk of size ``alpha`` (skew 0)."""
        a = float(alpha)
        au = a if alpha_unstructured is None else float(alpha_unstructured)
        if stable is False:
            nan = math.nan
            return cls(nan, nan, nan, nan, float(w), False, inputs, nan)
        h = a / 2.0
        if h >= 1.0:
            lower, upper = -math.inf, math.inf
        else:
            upper = 20.0 * math.log10((1.0 + h) / (1.0 - h))
            lower = -upper
        phase = 180.0 if math.isinf(a) else math.degrees(2.0 * math.atan(h))
        return cls(a, lower, upper, phase, float(w), stable, inputs, au)

    def to_dict(self) -> dict[str, object]:
        return {"alpha": self.alpha, "gain_lower_db": self.gain_lower_db,
                "gain_upper_db": self.gain_upper_db, "phase_deg": self.phase_deg,
                "w": self.w, "stable": self.stable, "skew": 0.0, "inputs": self.inputs,
                "alpha_unstructured": self.alpha_unstructured}

    def with_stability(self, stable: bool | None) -> DiskMargin:
        """The same margin with the closed loop's verdict (``False``: ``nan`` margins)."""
        if stable is False:
            return DiskMargin.from_alpha(math.nan, self.w, stable=False, inputs=self.inputs)
        return dataclasses.replace(self, stable=stable)


@dataclass(frozen=True)
class BreakPointDisks:
    """Disk margins of a loop with several actuators and one sensor: ``sensor`` (loop broken
    at the sensor, ``L = sum_i Cy_i Gd_i``), ``inputs[i]`` (broken at actuator ``i``'s input,
    the other loops closed) and ``multiloop`` (both inputs at once; ``None`` with one
    actuator)."""

    sensor: DiskMargin
    inputs: tuple[DiskMargin, ...]
    multiloop: DiskMargin | None


# ------------------------------------------------------------------------------ matrices
def sigma_max_2x2(M: np.ndarray) -> np.ndarray:
    """Largest singular value of each 2x2 matrix of ``M`` (``(..., 2, 2)``), closed form."""
    M = np.asarray(M, dtype=complex)
    F = np.sum(np.abs(M) ** 2, axis=(-2, -1))
    det = np.abs(M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0])
    return np.sqrt(0.5 * (F + np.sqrt(np.maximum(F * F - 4.0 * det * det, 0.0))))


def mu_diagonal_2x2(M: np.ndarray) -> np.ndarray:
    """Structured singular value of each 2x2 ``M`` (``(..., 2, 2)``) for ``Delta = diag(delta_1,
    delta_2)``, complex: ``inf_d sigma_max(diag(d, 1) M diag(1/d, 1))`` in closed form (exact
    for two blocks; the module docstring)."""
    M = np.asarray(M, dtype=complex)
    a = np.abs(M)
    F = a[..., 0, 0] ** 2 + a[..., 1, 1] ** 2 + 2.0 * a[..., 0, 1] * a[..., 1, 0]
    det = np.abs(M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0])
    return np.sqrt(0.5 * (F + np.sqrt(np.maximum(F * F - 4.0 * det * det, 0.0))))


def _input_sensitivity_offset(c: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``S_in - I/2`` (``(N, k, k)``) of ``L_in = C G`` from ``c``, ``g`` (``(k, N)``):
    ``S_in = I - C G / (1 + G C)``."""
    k = c.shape[0]
    gc = np.sum(g * c, axis=0)
    with np.errstate(all="ignore"):
        outer = c.T[:, :, None] * g.T[:, None, :] / (1.0 + gc)[:, None, None]
    return 0.5 * np.eye(k)[None] - outer


# ------------------------------------------------------------------------------ the peak
def _from_peak(w: np.ndarray, vals: np.ndarray, exact: Callable[[np.ndarray], np.ndarray],
               stable: bool | None, inputs: int = 1,
               unstructured: tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]] | None = None
               ) -> DiskMargin:
    """The disk margin of the peak of ``vals`` (``|S - 1/2|`` or ``mu``) on ``w``, refined on
    ``exact``."""
    if stable is False:
        return DiskMargin.from_alpha(math.nan, math.nan, stable=False, inputs=inputs)
    peak, wp = _refined(w, vals, exact)
    alpha = 0.0 if math.isinf(peak) else (math.inf if peak == 0 else 1.0 / peak)
    au = None
    if unstructured is not None:
        pu, _ = _refined(w, *unstructured)
        au = 0.0 if math.isinf(pu) else (math.inf if pu == 0 else 1.0 / pu)
    return DiskMargin.from_alpha(alpha, wp, stable=stable, inputs=inputs, alpha_unstructured=au)


def _refined(w: np.ndarray, vals: np.ndarray, exact: Callable[[np.ndarray], np.ndarray]
             ) -> tuple[float, float]:
    vals = np.where(np.isnan(vals), np.inf, vals)  # 1 + L = 0 on the grid: a pole on |z| = 1
    j = int(np.argmax(vals))
    if not math.isfinite(vals[j]):
        return math.inf, float(w[j])
    peak, wp = refine_peak_zoom(w, j, lambda x: np.nan_to_num(exact(x), nan=-np.inf))
    if not peak >= vals[j]:
        peak, wp = float(vals[j]), float(w[j])
    return peak, wp


def _siso_offset(L: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        return np.abs(1.0 / (1.0 + L) - 0.5)


# ------------------------------------------------------------------------------ public
def disk_margin_from_function(func: Callable[[np.ndarray], np.ndarray], Ts: float, *,
                              w_min: float = _W_MIN, n: int = _N_GRID,
                              stable: bool | None = None) -> DiskMargin:
    """Loop-at-a-time disk margin of a SISO loop given as ``w -> L(e^{j w Ts})`` (vectorised)
    on ``n`` log-spaced frequencies from ``w_min`` to ``pi/Ts``, the peak refined on ``func``.
    """
    Ts = check_positive("Ts", Ts)
    w = frequency_grid(Ts, w_min, n)

    def offset(x: np.ndarray) -> np.ndarray:
        return _siso_offset(np.asarray(func(np.atleast_1d(x)), dtype=complex))

    return _from_peak(w, offset(w), offset, stable)


def loop_disk_margin(Cy, plant_tf, delay: float, Ts: float, *, w_min: float = _W_MIN,
                     n: int = _N_GRID, stable: bool | None = None,
                     check_stability: bool = True) -> DiskMargin:
    """Disk margin of the single loop ``Cy(z) Gd(z)`` given as python-control objects (as
    :func:`gpcpid.analysis.margins.loop_margins`: discrete ``Cy`` with ``dt = Ts``, continuous
    SISO ``plant_tf``, its input delay [s]); the closed loop's verdict is computed from its
    eigenvalues unless given (or ``check_stability=False``)."""
    Ts = check_positive("Ts", Ts)
    lf = LoopResponse(Cy, plant_tf, delay, Ts)
    if stable is None and check_stability:
        stable = siso_loop_stable(lf, plant_tf, delay, Ts)
    return disk_margin_from_function(lf, Ts, w_min=w_min, n=n, stable=stable)


def disk_margin(w: np.ndarray, L: np.ndarray, *, stable: bool | None = None) -> DiskMargin:
    """Disk margin of a sampled response ``L`` at ``w`` (grid maximum, no refinement)."""
    w = np.asarray(w, dtype=float)
    L = np.asarray(L, dtype=complex)
    if w.ndim != 1 or w.shape != L.shape or w.size < 2:
        raise InputError("w/L", "must be 1-D arrays of the same length >= 2",
                         (np.shape(w), np.shape(L)))
    vals = _siso_offset(L)
    return _from_peak(w, vals, lambda x: np.interp(x, w, vals), stable)


def multiloop_disk_margin_from_function(func: Callable[[np.ndarray], np.ndarray], Ts: float,
                                        *, w_min: float = _W_MIN, n: int = _N_GRID,
                                        stable: bool | None = None) -> DiskMargin:
    """Multiloop disk margin of a 2x2 loop at the plant input given as ``w -> L_in`` (``(len(w),
    2, 2)``): independent disks at both inputs, ``alpha = 1 / max_w mu(S_in - I/2)`` (and the
    unstructured ``alpha_unstructured``)."""
    Ts = check_positive("Ts", Ts)
    w = frequency_grid(Ts, w_min, n)

    def offset(x: np.ndarray) -> np.ndarray:
        Lin = np.asarray(func(np.atleast_1d(x)), dtype=complex)
        if Lin.shape[-2:] != (2, 2):
            raise InputError("L_in", "must be 2x2 at each frequency", Lin.shape)
        with np.errstate(all="ignore"):
            return np.linalg.inv(np.eye(2)[None] + Lin) - 0.5 * np.eye(2)[None]

    return _multiloop(w, offset(w), offset, stable)


def _multiloop(w: np.ndarray, M: np.ndarray, offset: Callable[[np.ndarray], np.ndarray],
               stable: bool | None) -> DiskMargin:
    """The multiloop margin from ``M = S_in - I/2`` on the grid and ``offset`` (exact)."""

    def mu(x: np.ndarray) -> np.ndarray:
        return mu_diagonal_2x2(offset(x))

    def sig(x: np.ndarray) -> np.ndarray:
        return sigma_max_2x2(offset(x))

    return _from_peak(w, mu_diagonal_2x2(M), mu, stable, inputs=2,
                      unstructured=(sigma_max_2x2(M), sig))


def branches_cg(brs: Sequence[LoopResponse]) -> ControllerPlant:
    """``w -> (Cy, Gd)`` of loop branches already built (each's ``c`` and ``g``)."""
    def cg(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([b.c(w) for b in brs]), np.array([b.g(w) for b in brs])

    return cg


def break_point_disk_margins(cg: ControllerPlant, Ts: float, *, w_min: float = _W_MIN,
                             n: int = _N_GRID, stable: bool | None = None) -> BreakPointDisks:
    """Disk margins at every break point of a loop with ``k`` actuators and one sensor.

    Parameters
    ----------
    cg : callable
        ``w -> (Cy, Gd)``, each ``(k, len(w))``: the actuators' controllers (``u_i = -Cy_i y``)
        and plants (command ``i`` to the sensor) at ``w`` [rad/s] (:func:`branches_cg` of
        :class:`~gpcpid.analysis.freqresp.LoopResponse` branches, or any controller's own
        response: only the frequency responses are used).
    Ts : float
        Sample time [s].
    w_min, n : float, int
        Grid (as :func:`gpcpid.analysis.margins.loop_margins`).
    stable : bool, optional
        The nominal closed loop's verdict (closed-loop eigenvalues).

    Returns
    -------
    BreakPointDisks
        At the sensor, at each input (the other loops closed) and, for ``k = 2``, at both
        inputs at once. The grid is evaluated once for all of them.
    """
    Ts = check_positive("Ts", Ts)
    w = frequency_grid(Ts, w_min, n)
    c, g = (np.asarray(a, dtype=complex) for a in cg(w))
    if c.ndim != 2 or c.shape != g.shape or c.shape[1] != w.size:
        raise InputError("cg", "must return two (n_inputs, len(w)) arrays", (c.shape, g.shape))
    k = c.shape[0]
    parts = c * g

    def parts_at(x: np.ndarray) -> np.ndarray:
        cx, gx = cg(np.atleast_1d(x))
        return np.asarray(cx, dtype=complex) * np.asarray(gx, dtype=complex)

    sensor = _from_peak(w, _siso_offset(sensor_loop(parts)),
                        lambda x: _siso_offset(sensor_loop(parts_at(x))), stable)
    inputs = tuple(
        _from_peak(w, _siso_offset(input_loop(parts, i)),
                   lambda x, i=i: _siso_offset(input_loop(parts_at(x), i)), stable)
        for i in range(k))
    multi = None
    if k == 2:
        def offset(x: np.ndarray) -> np.ndarray:
            cx, gx = cg(np.atleast_1d(x))
            return _input_sensitivity_offset(np.asarray(cx, dtype=complex),
                                             np.asarray(gx, dtype=complex))

        multi = _multiloop(w, _input_sensitivity_offset(c, g), offset, stable)
    return BreakPointDisks(sensor, inputs, multi)
