"""The data of a designed loop's analysis: pure functions returning frozen dataclasses of arrays
(python-control's split: ``*_response`` computes, :mod:`gpcpid.analyze.plots` draws).

Every response is evaluated on the exact sampled-data loop of an
:class:`~gpcpid.gpc.autopilot.AutopilotDesign`: each actuator's controller ``Cy_i(z)`` from
:meth:`gpcpid.gpc.channel.ChannelDesign.controller_coefficients` (so any term of the
controller, a measurement filter included, flows in) times the exact ZOH
response ``Gd_i(e^{j w Ts})`` of its full-order channel with its delay
(:class:`gpcpid.analysis.freqresp.LoopResponse`). The loop is broken

* at the sensor (``where="sensor"``): ``L = sum_i Cy_i Gd_i``;
* at actuator ``i``'s input (``where="fin"`` / ``"thruster"``), the other loop closed:
  ``L_i = Cy_i Gd_i / (1 + Cy_j Gd_j)``.

The responses:

* :func:`loop_frequency_response`: Bode data, magnitude and continuous phase
  (:func:`continuous_phase`: ``np.unwrap``, the lowest frequency's phase in ``[-360, 0]`` deg,
  python-control's ``bode_plot`` rule);
* :func:`nyquist_response`: the Nyquist curve with ``Ms`` and its circle (radius ``1/Ms``
  about ``-1``);
* :func:`sensitivity_response`: ``|S| = |1/(1+L)|`` and ``|T| = |L/(1+L)|`` with their peaks;
* :func:`disk_margin_response`: the balanced (skew 0) disk margin against frequency,
  ``alpha(w) = 1/|S(w) - 1/2| = 2 |1 + L| / |1 - L|`` (Seiler, Packard & Gahinet 2020, "An
  introduction to disk margins", eq. for ``sigma = 0``), with the disk-based gain and phase
  margins it guarantees at each frequency, ``[(2 - a)/(2 + a), (2 + a)/(2 - a)]`` and
  ``2 atan(a/2)``; the loop's disk margin is its minimum (``0`` when the closed loop is
  unstable);
* :func:`step_response`: the linear loop's unit set-point step (no limits, no reference model)
  from the design's :meth:`loop_controller <gpcpid.gpc.autopilot.AutopilotDesign.loop_controller>`
  and the full-order plant with its delays as shift registers.

:func:`frequency_data` (Bode data of any complex response) is what the ``gpcpid serve`` page
uses too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gpcpid.analysis.freqresp import LoopResponse, frequency_grid, input_loop, sensor_loop
from gpcpid.analysis.peaks import refine_peak_parabola
from gpcpid.defaults import (
    DEFAULT_ANALYZE_POINTS,
    DEFAULT_ANALYZE_STEP_DURATION,
    DEFAULT_ANALYZE_W_MIN,
)
from gpcpid.errors import InputError, check_positive
from gpcpid.gpc.autopilot import AutopilotDesign
from gpcpid.lti.zoh import delayed_ss_mimo
from gpcpid.resources import MAX_RUN_SAMPLES

__all__ = [
    "DiskMarginResponse",
    "FrequencyResponse",
    "NyquistResponse",
    "SensitivityResponse",
    "StepResponse",
    "analysis_grid",
    "continuous_phase",
    "disk_gain_phase",
    "disk_margin_alpha",
    "disk_margin_response",
    "frequency_data",
    "loop_breaks",
    "loop_frequency_response",
    "loop_function",
    "nyquist_response",
    "sensitivity_response",
    "step_response",
]


# ----------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Bode data of a loop: ``w`` [rad/s], the complex ``response``, ``mag_db`` and the
    continuous ``phase_deg``; ``where`` the loop break."""

    where: str
    w: np.ndarray
    response: np.ndarray
    mag_db: np.ndarray
    phase_deg: np.ndarray

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)


@dataclass(frozen=True, eq=False)
class NyquistResponse:
    """The Nyquist curve ``L(e^{j w Ts})`` for ``w`` in ``(0, pi/Ts]`` (the negative
    frequencies are its mirror image, ``conj``), ``ms`` its maximum sensitivity at ``w_ms``;
    the curve stays outside the circle of radius ``1/ms`` about ``-1``."""

    where: str
    w: np.ndarray
    response: np.ndarray
    ms: float
    w_ms: float

    @property
    def circle_radius(self) -> float:
        return 1.0 / self.ms


@dataclass(frozen=True, eq=False)
class SensitivityResponse:
    """``S = 1/(1+L)`` and ``T = L/(1+L)`` (complex) on ``w`` with their peaks ``ms`` (at
    ``w_ms``) and ``mt`` (at ``w_mt``)."""

    where: str
    w: np.ndarray
    S: np.ndarray
    T: np.ndarray
    ms: float
    w_ms: float
    mt: float
    w_mt: float


@dataclass(frozen=True, eq=False)
class DiskMarginResponse:
    """The balanced (skew 0) disk margin ``alpha`` against frequency and the gain (``gain_lo``,
    ``gain_hi``: factors; ``gain_db``: ``20 log10 gain_hi``) and phase (``phase_deg``) margins
    it guarantees at each frequency; ``disk_margin`` the minimum over the grid at ``w_min``
    (``0`` when the closed loop is unstable: ``stable``)."""

    where: str
    w: np.ndarray
    alpha: np.ndarray
    gain_lo: np.ndarray
    gain_hi: np.ndarray
    gain_db: np.ndarray
    phase_deg: np.ndarray
    disk_margin: float
    w_min: float
    stable: bool

    def summary(self) -> dict[str, float | bool | None]:
        """The loop's disk margin, where it is reached and the gain (factors and dB) and phase
        margins it guarantees (JSON-ready; ``null`` for an unstable loop)."""
        a = self.disk_margin
        if not a > 0:
            return {"alpha": 0.0, "w": None, "stable": self.stable, "gain_lo": None,
                    "gain_hi": None, "gain_db": None, "phase_deg": None}
        lo, hi, pm = disk_gain_phase(np.array([a]))
        return {"alpha": a, "w": self.w_min, "stable": self.stable, "gain_lo": float(lo[0]),
                "gain_hi": float(hi[0]), "gain_db": float(20 * np.log10(hi[0])),
                "phase_deg": float(pm[0])}


@dataclass(frozen=True, eq=False)
class StepResponse:
    """The linear loop's unit set-point step: ``t`` [s], the sensor reading ``y``, the roll
    angle ``roll`` and each actuator's command ``u[ch]`` (per unit of the step)."""

    t: np.ndarray
    y: np.ndarray
    roll: np.ndarray
    u: dict[str, np.ndarray]


# ----------------------------------------------------------------------------- array level
def continuous_phase(response: np.ndarray) -> np.ndarray:
    """The phase [deg] of a complex response along its frequency grid, continuous
    (``np.unwrap``) and shifted by whole turns so that the first value is in ``[-360, 0]``
    (python-control's ``bode_plot`` rule with ``initial_phase`` unset)."""
    ph = np.unwrap(np.angle(np.asarray(response, dtype=complex)))
    if ph.size and abs(ph[0] + math.pi) > math.pi:
        ph = ph - 2 * math.pi * round((ph[0] + math.pi) / (2 * math.pi))
    return np.degrees(ph)


def frequency_data(w: np.ndarray, response: np.ndarray, where: str = "") -> FrequencyResponse:
    """Bode data (magnitude in dB, :func:`continuous_phase`) of a complex response on ``w``."""
    r = np.asarray(response, dtype=complex)
    mag_db = 20 * np.log10(np.maximum(np.abs(r), 1e-300))
    return FrequencyResponse(where, np.asarray(w, dtype=float), r, mag_db, continuous_phase(r))


def disk_margin_alpha(L: np.ndarray) -> np.ndarray:
    """The balanced (skew 0) disk margin at each frequency of a loop response ``L``:
    ``alpha = 1/|S - 1/2| = 2 |1 + L| / |1 - L|`` (``inf`` where ``L = 1``)."""
    L = np.asarray(L, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * np.abs(1.0 + L) / np.abs(1.0 - L)


def disk_gain_phase(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(gain_lo, gain_hi, phase_deg)`` a balanced disk margin ``alpha`` guarantees: the gain
    factors ``(2 - a)/(2 + a)`` and ``(2 + a)/(2 - a)`` (``0`` and ``inf`` for ``a >= 2``) and
    the phase ``2 atan(a/2)`` [deg]."""
    a = np.asarray(alpha, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(a < 2, (2 - a) / (2 + a), 0.0)
        hi = np.where(a < 2, (2 + a) / (2 - a), np.inf)
    return lo, hi, np.degrees(2 * np.arctan(a / 2))


def _peak(w: np.ndarray, vals: np.ndarray, f: Callable[[np.ndarray], np.ndarray]
          ) -> tuple[float, float]:
    with np.errstate(all="ignore"):
        return refine_peak_parabola(w, vals, f)


# ----------------------------------------------------------------------------- design level
def loop_breaks(design: AutopilotDesign) -> tuple[str, ...]:
    """Where the loop of ``design`` can be broken: ``"sensor"`` and each actuator in use."""
    return ("sensor", *design.channels)


def analysis_grid(design: AutopilotDesign, n: int = DEFAULT_ANALYZE_POINTS,
                  w_min: float = DEFAULT_ANALYZE_W_MIN) -> np.ndarray:
    """``n`` log-spaced frequencies [rad/s] from ``w_min`` to the Nyquist frequency
    ``pi/Ts``."""
    return frequency_grid(design.Ts, w_min, n)


def loop_function(design: AutopilotDesign, where: str = "sensor"
                  ) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> L(e^{j w Ts})`` of the loop of ``design`` broken at ``where`` (module
    docstring)."""
    breaks = loop_breaks(design)
    if where not in breaks:
        raise InputError("where", f"must be one of {', '.join(breaks)}", where)
    branches = []
    for ch, cd in design.channels.items():
        _, cy = cd.controller_coefficients()
        num, den, delay = design.plant.channel_coeffs(ch)
        branches.append(LoopResponse.from_coeffs(cy, (num, den), delay, design.Ts))
    i = breaks.index(where) - 1

    def L(w: np.ndarray) -> np.ndarray:
        parts = np.array([b(np.atleast_1d(np.asarray(w, dtype=float))) for b in branches])
        return sensor_loop(parts) if i < 0 else input_loop(parts, i)

    return L


def _grid(design: AutopilotDesign, w: np.ndarray | None) -> np.ndarray:
    if w is None:
        return analysis_grid(design)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if w.ndim != 1 or w.size < 3 or not np.all(np.isfinite(w)) or np.any(w <= 0) \
            or np.any(np.diff(w) <= 0):
        raise InputError("w", "must be at least 3 increasing positive frequencies", None)
    return w


def loop_frequency_response(design: AutopilotDesign, where: str = "sensor",
                            w: np.ndarray | None = None) -> FrequencyResponse:
    """Bode data of the loop broken at ``where`` on ``w`` (default :func:`analysis_grid`)."""
    L = loop_function(design, where)
    w = _grid(design, w)
    return frequency_data(w, L(w), where)


def nyquist_response(design: AutopilotDesign, where: str = "sensor",
                     w: np.ndarray | None = None) -> NyquistResponse:
    """The Nyquist curve of the loop broken at ``where`` with its ``Ms`` (grid maximum of
    ``|1/(1+L)|`` refined by :func:`gpcpid.analysis.peaks.refine_peak_parabola`)."""
    L = loop_function(design, where)
    w = _grid(design, w)
    Lw = L(w)
    ms, w_ms = _peak(w, 1.0 / np.abs(1.0 + Lw), lambda x: 1.0 / np.abs(1.0 + L(x)))
    return NyquistResponse(where, w, Lw, ms, w_ms)


def sensitivity_response(design: AutopilotDesign, where: str = "sensor",
                         w: np.ndarray | None = None) -> SensitivityResponse:
    """``S`` and ``T`` of the loop broken at ``where``, with their refined peaks."""
    L = loop_function(design, where)
    w = _grid(design, w)
    Lw = L(w)
    with np.errstate(all="ignore"):
        S = 1.0 / (1.0 + Lw)
        T = Lw / (1.0 + Lw)
    ms, w_ms = _peak(w, np.abs(S), lambda x: 1.0 / np.abs(1.0 + L(x)))
    mt, w_mt = _peak(w, np.abs(T), lambda x: np.abs(L(x) / (1.0 + L(x))))
    return SensitivityResponse(where, w, S, T, ms, w_ms, mt, w_mt)


def disk_margin_response(design: AutopilotDesign, where: str = "sensor",
                         w: np.ndarray | None = None) -> DiskMarginResponse:
    """The balanced disk margin of the loop broken at ``where`` against frequency (module
    docstring); its minimum is the loop's disk margin when the closed loop is stable (the
    design's closed-loop eigenvalues), else ``0``."""
    L = loop_function(design, where)
    w = _grid(design, w)
    alpha = disk_margin_alpha(L(w))
    lo, hi, pm = disk_gain_phase(alpha)
    stable = bool(design.stable)
    k = int(np.nanargmin(alpha))
    dm = float(alpha[k]) if stable else 0.0
    with np.errstate(divide="ignore"):
        gdb = 20 * np.log10(hi)
    return DiskMarginResponse(where, w, alpha, lo, hi, gdb, pm, dm, float(w[k]), stable)


def step_response(design: AutopilotDesign,
                  duration: float = DEFAULT_ANALYZE_STEP_DURATION) -> StepResponse:
    """The linear loop's unit set-point step (no limits, no reference model, no noise): the
    design's :meth:`~gpcpid.gpc.autopilot.AutopilotDesign.loop_controller` (``[r, y]`` to
    ``[u_fin, u_thruster]``) on the full-order plant discretised exactly (ZOH, the delays as
    shift registers, :func:`gpcpid.lti.zoh.delayed_ss_mimo`), from rest, ``r = 1`` from
    ``t = 0``."""
    duration = check_positive("duration", duration)
    Ts = design.Ts
    n = math.floor(duration / Ts + 1e-9) + 1
    if n > MAX_RUN_SAMPLES:
        raise InputError("duration", f"at most {MAX_RUN_SAMPLES} samples of Ts", duration)
    pl = design.plant
    A, B, C, _ = pl.state_space()
    Ap, Bp, Cp = delayed_ss_mimo(A, B[:, :2], C, Ts, pl.input_delays[:2])
    Ac, Bc, Cc, Dc = design.loop_controller()
    npl, nc = Ap.shape[0], Ac.shape[0]
    cy = Cp[0]
    # closed loop, state [x; xc]: u = Cc xc + Dc[:, 0] r + Dc[:, 1] y, y = cy x
    Acl = np.zeros((npl + nc, npl + nc))
    Acl[:npl, :npl] = Ap + Bp @ np.outer(Dc[:, 1], cy)
    Acl[:npl, npl:] = Bp @ Cc
    Acl[npl:, :npl] = np.outer(Bc[:, 1], cy)
    Acl[npl:, npl:] = Ac
    bcl = np.concatenate([Bp @ Dc[:, 0], Bc[:, 0]])
    Ccl = np.zeros((4, npl + nc))
    Ccl[:2, :npl] = Cp
    Ccl[2:, :npl] = np.outer(Dc[:, 1], cy)
    Ccl[2:, npl:] = Cc
    dcl = np.array([0.0, 0.0, Dc[0, 0], Dc[1, 0]])
    out = np.empty((n, 4))
    x = np.zeros(npl + nc)
    for k in range(n):
        out[k] = Ccl @ x + dcl
        x = Acl @ x + bcl
    t = np.arange(n) * Ts
    u = {ch: out[:, 2 + j] for j, ch in enumerate(("fin", "thruster")) if ch in design.channels}
    return StepResponse(t, out[:, 0], out[:, 1], u)
