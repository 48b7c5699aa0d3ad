"""The specification a loop is designed to and judged against, and its fast check on a grid.

:class:`LoopSpecification` is what an engineer signs off (docs/tuning.md, "The
specification"):

* ``ms``: robustness, ``max_w |S| <= ms`` with the loop broken at the sensor;
* ``mt``: optionally ``max_w |T| <= mt``;
* ``sensor_noise`` [deg^2 per sample] and ``noise_cap``: with white sensor noise of that
  variance, each command's closed-loop noise RMS stays at most ``noise_cap`` times that
  actuator's limit (``sigma_u_i^2 = sensor_noise / pi * int_0^pi |Cy_i S|^2 dtheta``);
  ``sensor_noise = 0``: no noise constraint;
* ``margins``: ``"mil"`` (MIL-F-9490D: gain margin at least ``gain_margin_db`` up AND down and
  phase margin at least ``phase_margin_deg`` at every crossover, at every loop break point: the
  sensor and each actuator input with the other loop closed) or ``"none"``;
* ``overshoot``: a cap on the linear loop's overshoot of a unit set-point step (the 2-DOF
  part's; checked on the design, not in the weight search).

:func:`screen_specification` is the vectorised frequency-domain check of many candidate loops at
once on a :class:`gpcpid.analysis.loop_model.LoopModel`'s grid (the weight searches' inner
loop): every gain crossover and phase crossover is located by linear interpolation between grid
points (complex interpolation of ``L``), the Nyquist frequency's real value counted as a phase
crossover. The searches then check the candidate that wins exactly (the margins module's
refined crossovers, the refined ``Ms``) before it is returned.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gpcpid.defaults import MIL_GAIN_MARGIN_DB, MIL_PHASE_MARGIN_DEG
from gpcpid.errors import InputError, check_finite, check_nonneg

__all__ = [
    "MARGIN_RULES",
    "MAX_RESERVE",
    "LoopSpecification",
    "ScreenResult",
    "grid_margins",
    "noise_ratio",
    "screen_specification",
]

MARGIN_RULES = ("mil", "none")
"""The flight-control margin rules: MIL-F-9490D's, or none."""

MAX_RESERVE = 2.0
"""Largest reserve factor of :meth:`LoopSpecification.tightened` (2: half of ``Ms - 1``, twice
the margins; beyond it no design meets the MIL margins' doubled phase, 90 deg)."""


@dataclass(frozen=True)
class LoopSpecification:
    """What a designed loop must meet (module docstring). ``limits`` are the actuators' limits
    in the channels' order (the noise cap's scale; ``inf``: no cap on that channel)."""

    ms: float
    mt: float | None = None
    sensor_noise: float = 0.0
    noise_cap: float = 0.1
    margins: str = "none"
    gain_margin_db: float = MIL_GAIN_MARGIN_DB
    phase_margin_deg: float = MIL_PHASE_MARGIN_DEG
    overshoot: float | None = None

    def __post_init__(self) -> None:
        ms = check_finite("ms", self.ms)
        if not ms > 1.0:
            raise InputError("ms", "must be a number > 1 (maximum sensitivity target)", ms)
        if self.mt is not None and not check_finite("mt", self.mt) > 1.0:
            raise InputError("mt", "must be a number > 1 (or None)", self.mt)
        if not math.isfinite(check_nonneg("sensor_noise", self.sensor_noise)):
            raise InputError("sensor_noise", "must be a finite variance >= 0 [deg^2 per sample]",
                             self.sensor_noise)
        cap = check_finite("noise_cap", self.noise_cap)
        if not cap > 0.0:
            raise InputError("noise_cap", "must be a fraction > 0 of each actuator's limit",
                             self.noise_cap)
        if not isinstance(self.margins, str) or self.margins not in MARGIN_RULES:
            raise InputError("margins", f"must be one of {list(MARGIN_RULES)}", self.margins)
        if self.overshoot is not None:
            ov = check_finite("overshoot", self.overshoot)
            if ov < 0.0:
                raise InputError("overshoot", "must be a fraction >= 0 of the step (or None)",
                                 self.overshoot)

    @property
    def noise_active(self) -> bool:
        return self.sensor_noise > 0.0

    @property
    def margins_active(self) -> bool:
        return self.margins == "mil"

    def tightened(self, f: float) -> LoopSpecification:
        """This specification with its frequency-domain constraints tightened by ``f >= 1``:
        ``Ms - 1`` and the noise cap divided by ``f``, the margins multiplied by it (``f = 1``:
        itself; ``mt`` and ``overshoot`` unchanged). A design to ``tightened(f)`` meets this
        specification with that reserve."""
        f = check_finite("reserve", f)
        if not 1.0 <= f <= MAX_RESERVE:
            raise InputError("reserve", f"must be a factor in [1, {MAX_RESERVE:g}] (1: the "
                             "specification itself)", f)
        if f == 1.0:
            return self
        return dataclasses.replace(
            self, ms=1.0 + (self.ms - 1.0) / f, noise_cap=self.noise_cap / f,
            gain_margin_db=self.gain_margin_db * f, phase_margin_deg=self.phase_margin_deg * f)

    def to_dict(self) -> dict[str, object]:
        return {"ms": self.ms, "mt": self.mt, "sensor_noise": self.sensor_noise,
                "noise_cap": self.noise_cap, "margins": self.margins,
                "gain_margin_db": self.gain_margin_db if self.margins_active else None,
                "phase_margin_deg": self.phase_margin_deg if self.margins_active else None,
                "overshoot": self.overshoot}

    def describe(self) -> str:
        """One line: the specification as the errors and tables state it."""
        parts = [f"Ms <= {self.ms:g}"]
        if self.mt is not None:
            parts.append(f"Mt <= {self.mt:g}")
        if self.noise_active:
            parts.append(f"noise rms <= {self.noise_cap:g} x limit at {self.sensor_noise:g} "
                         "deg^2")
        if self.margins_active:
            parts.append(f"GM >= {self.gain_margin_db:g} dB up/down, PM >= "
                         f"{self.phase_margin_deg:g} deg at every break point")
        return ", ".join(parts)


@dataclass(frozen=True)
class ScreenResult:
    """Per candidate (``(B,)`` arrays): whether each constraint holds on the grid and its
    value: ``ms``; ``noise`` the largest command noise RMS as a fraction of its cap (``<= 1``
    passes; 0 without noise); ``gm_db`` the smallest gain margin, up or down, over every break
    point (``inf`` if none); ``pm_deg`` the smallest phase margin (``inf`` if no crossover)."""

    ms: np.ndarray
    ms_ok: np.ndarray
    mt_ok: np.ndarray
    noise: np.ndarray
    noise_ok: np.ndarray
    gm_db: np.ndarray
    pm_deg: np.ndarray
    margins_ok: np.ndarray

    @property
    def passes(self) -> np.ndarray:
        return self.ms_ok & self.mt_ok & self.noise_ok & self.margins_ok


def grid_margins(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(gm_db, pm_deg)`` of each row of ``L`` (``(B, N)`` on an increasing grid ending at the
    Nyquist frequency): the smallest gain margin over every phase crossover, up (``|L| < 1``
    there) or down (``|L| > 1``), as a positive number of dB, and the smallest phase margin
    ``|wrap(180 + arg L)|`` over every gain crossover; ``inf`` where there is none."""
    L = np.atleast_2d(L)
    with np.errstate(all="ignore"):
        im, re = L.imag, L.real
        a, b = L[:, :-1], L[:, 1:]
        # phase crossovers: Im L changes sign (or touches 0) with Re L < 0 at the crossing
        ia, ib = im[:, :-1], im[:, 1:]
        cross = ((ia > 0) & (ib <= 0)) | ((ia < 0) & (ib >= 0))
        f = np.where(cross, ia / (ia - ib), 0.0)
        rex = re[:, :-1] + f * (re[:, 1:] - re[:, :-1])
        neg = cross & (rex < 0)
        gm = np.where(neg, np.abs(20.0 * np.log10(-rex)), np.inf)
        gm_db = np.min(gm, axis=1)
        last = L[:, -1]
        nyq = (last.real < 0) & (np.abs(last.imag) <= 1e-9 * np.abs(last))
        gm_db = np.where(nyq, np.minimum(gm_db, np.abs(20.0 * np.log10(-last.real))), gm_db)
        # gain crossovers: |L| crosses 1
        la, lb = np.log(np.abs(a)), np.log(np.abs(b))
        gc = ((la > 0) & (lb <= 0)) | ((la < 0) & (lb >= 0))
        g = np.where(gc, la / (la - lb), 0.0)
        Lx = a + g * (b - a)
        ph = np.degrees(np.angle(-Lx))  # 180 + arg L, wrapped to (-180, 180]
        pm = np.where(gc, np.abs(ph), np.inf)
        pm_deg = np.min(pm, axis=1)
    bad = ~np.all(np.isfinite(L), axis=1)
    gm_db[bad] = 0.0
    pm_deg[bad] = 0.0
    return gm_db, pm_deg


def _noise_rms(Cu: np.ndarray, S: np.ndarray, th: np.ndarray, var: float) -> np.ndarray:
    v = np.abs(Cu * S[:, None, :]) ** 2
    integral = 0.5 * np.sum((v[..., 1:] + v[..., :-1]) * np.diff(th), axis=-1)
    return np.sqrt(var / math.pi * integral)


def noise_ratio(Cu: np.ndarray, G: np.ndarray, w: np.ndarray, Ts: float,
                spec: LoopSpecification, limits: Sequence[float]) -> np.ndarray:
    """The largest command noise RMS as a fraction of its cap, per candidate (``(B,)``; the
    noise part of :func:`screen_specification`, alone: what the measurement filter's choice
    reads); 0 without sensor noise."""
    if not spec.noise_active:
        return np.zeros(Cu.shape[0])
    caps = np.array([spec.noise_cap * u if math.isfinite(u) and u > 0 else math.inf
                     for u in limits])
    with np.errstate(all="ignore"):
        Sc = 1.0 / (1.0 + np.sum(Cu * G[None], axis=1))
        rms = _noise_rms(Cu, Sc, w * Ts, spec.sensor_noise)
        noise = np.max(np.where(np.isfinite(caps), rms / caps, 0.0), axis=1)
    return np.where(np.all(np.isfinite(rms), axis=1), noise, math.inf)


def screen_specification(Cu: np.ndarray, G: np.ndarray, w: np.ndarray, Ts: float,
                         spec: LoopSpecification, limits: Sequence[float]) -> ScreenResult:
    """The grid check of ``B`` candidate controllers ``u_i = -Cy_i y``: ``Cu`` their responses
    ``(B, n_u, N)`` on the grid ``w``, ``G`` the plant branches ``(n_u, N)``
    (:class:`gpcpid.analysis.loop_model.LoopModel`'s). Margins at the sensor (``L = sum_i
    Cy_i G_i``) and, with two actuators, at each actuator input with the other loop closed
    (``L_i = Cy_i G_i / (1 + Cy_j G_j)``)."""
    with np.errstate(all="ignore"):
        Li = Cu * G[None]
        L = np.sum(Li, axis=1)
        Sc = 1.0 / (1.0 + L)
        S = np.abs(Sc)
        finite = np.all(np.isfinite(S), axis=1)
        ms = np.full(L.shape[0], math.inf)
        ms[finite] = np.max(S[finite], axis=1)
        ms_ok = ms <= spec.ms
        mt_ok = np.ones_like(ms_ok)
        if spec.mt is not None:
            mt_ok = np.max(np.abs(L * Sc), axis=1) <= spec.mt
        noise = np.zeros(L.shape[0])
        noise_ok = np.ones_like(ms_ok)
        if spec.noise_active:
            caps = np.array([spec.noise_cap * u if math.isfinite(u) and u > 0 else math.inf
                             for u in limits])
            rms = _noise_rms(Cu, Sc, w * Ts, spec.sensor_noise)
            noise = np.max(np.where(np.isfinite(caps), rms / caps, 0.0), axis=1)
            noise = np.where(np.all(np.isfinite(rms), axis=1), noise, math.inf)
            noise_ok = noise <= 1.0
        gm_db = np.full(L.shape[0], math.inf)
        pm_deg = np.full(L.shape[0], math.inf)
        margins_ok = np.ones_like(ms_ok)
        if spec.margins_active:
            loops = [L]
            n = Cu.shape[1]
            if n == 2:
                loops += [Li[:, 0] / (1.0 + Li[:, 1]), Li[:, 1] / (1.0 + Li[:, 0])]
            for Lb in loops:
                g, p = grid_margins(Lb)
                gm_db = np.minimum(gm_db, g)
                pm_deg = np.minimum(pm_deg, p)
            margins_ok = (gm_db >= spec.gain_margin_db) & (pm_deg >= spec.phase_margin_deg)
    return ScreenResult(ms=ms, ms_ok=ms_ok, mt_ok=mt_ok, noise=noise, noise_ok=noise_ok,
                        gm_db=gm_db, pm_deg=pm_deg, margins_ok=margins_ok)
