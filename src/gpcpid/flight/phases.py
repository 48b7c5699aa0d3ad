"""The roll-tracking specification of a flight, judged command by command.

A flight's roll command ``r(t)`` is piecewise constant (steps); a **phase** is a maximal
interval on which it is constant, from the sample the command changes to the sample before the
next change (the first phase starts at ``t = 0``). For every phase (definitions; ``e = r -
phi`` with the true roll ``phi``, the step ``A = r_i - phi(t_i)`` from the roll at the phase's
start ``t_i``):

``settling_s``
    The time after ``t_i`` from which ``|phi - r_i| <= band |A|`` holds to the end of the phase
    (``band`` 2 %, :data:`gpcpid.defaults.DEFAULT_SETTLING_BAND`); None (with ``reason``) when
    the roll is outside the band at the phase's last sample. A phase without a step
    (``|A|`` below ``hold_tolerance`` degrees) is a **hold**: no settling, no overshoot.
``bound_s``
    The time-optimal bound (:func:`gpcpid.analysis.time_optimal.time_optimal`) of the frozen
    plant at ``t_i`` for ``|A|``: no autopilot on that plant settles faster.
``settle_ratio``
    ``settling_s / bound_s``; the specification asks ``<= settle_factor`` (2,
    :data:`gpcpid.defaults.DEFAULT_SETTLE_FACTOR`).
``overshoot``
    ``max((phi - r_i) sign(A)) / |A|`` over the phase, at least 0; the specification asks
    ``<= overshoot_cap`` (the design's 5 %, :data:`gpcpid.defaults.DEFAULT_OVERSHOOT`).
``saturated_steady``
    The share of the phase's samples after settling (of a hold: all of them) at which a
    command sits on its limit (``|u| >= limit (1 - 1e-9)``); the specification asks 0 ("no
    command saturates in steady flight").
``max_error_steady``
    ``max |e|`` over the same samples [deg].

``meets`` is the conjunction of the criteria above; ``reason`` names the first that fails.
A phase shorter than ``settle_factor * bound_s`` cannot show settling and fails with that
reason (choose the commands' spacing accordingly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from gpcpid.analysis.time_optimal import time_optimal
from gpcpid.defaults import DEFAULT_OVERSHOOT, DEFAULT_SETTLE_FACTOR, DEFAULT_SETTLING_BAND
from gpcpid.errors import InputError, check_positive
from gpcpid.plant.roll import RollPlant

__all__ = ["PhaseMetrics", "TrackingSpec", "phase_bounds", "phase_metrics"]

#: a command change smaller than this [deg] starts no new phase (numerical noise of a CSV)
COMMAND_TOLERANCE = 1e-9


@dataclass(frozen=True)
class TrackingSpec:
    """The roll-tracking specification a flight is judged by (module docstring)."""

    band: float = DEFAULT_SETTLING_BAND
    settle_factor: float = DEFAULT_SETTLE_FACTOR
    overshoot_cap: float = DEFAULT_OVERSHOOT
    hold_tolerance: float = 0.5

    def __post_init__(self) -> None:
        b = check_positive("band", self.band)
        if b >= 1:
            raise InputError("band", "must be in (0, 1)", self.band)
        check_positive("settle_factor", self.settle_factor)
        if not (math.isfinite(self.overshoot_cap) and self.overshoot_cap >= 0):
            raise InputError("overshoot_cap", "must be a finite number >= 0", self.overshoot_cap)
        check_positive("hold_tolerance", self.hold_tolerance)


@dataclass(frozen=True)
class PhaseMetrics:
    """One phase of a flight (module docstring for the definitions); times in seconds from the
    start of the flight, angles in degrees."""

    index: int
    t_start: float
    t_end: float
    command: float
    step: float
    hold: bool
    settling_s: float | None
    bound_s: float | None
    settle_ratio: float | None
    overshoot: float | None
    saturated_steady: float
    max_error_steady: float | None
    meets: bool
    reason: str | None

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def phase_bounds(reference: np.ndarray) -> list[tuple[int, int]]:
    """``[(k0, k1), ...]``: the sample ranges ``k0 <= k < k1`` on which ``reference`` is
    constant (to :data:`COMMAND_TOLERANCE`)."""
    r = np.asarray(reference, dtype=float)
    if r.ndim != 1 or r.size == 0:
        raise InputError("reference", "must be a non-empty 1-D array", list(r.shape))
    starts = [0, *(np.nonzero(np.abs(np.diff(r)) > COMMAND_TOLERANCE)[0] + 1).tolist()]
    ends = [*starts[1:], r.size]
    return list(zip(starts, ends, strict=True))


def _on_limit(u: np.ndarray, limit: float) -> np.ndarray:
    if not math.isfinite(limit):
        return np.zeros(u.shape, dtype=bool)
    return np.abs(u) >= limit * (1.0 - 1e-9)


def phase_metrics(t: np.ndarray, reference: np.ndarray, roll: np.ndarray,
                  commands: Sequence[tuple[np.ndarray, float]], plants: Sequence[RollPlant],
                  *, spec: TrackingSpec | None = None,
                  actuators: tuple[str, ...] = ("fin", "thruster")) -> list[PhaseMetrics]:
    """The phases of one flight (module docstring): ``t``, the raw roll command
    ``reference``, the true ``roll`` at the samples, ``commands`` as ``(u, limit)`` per
    actuator in use, and the frozen plant at every sample (``plants[k]``, for the
    time-optimal bound at each phase's start)."""
    sp = spec or TrackingSpec()
    t = np.asarray(t, dtype=float)
    r = np.asarray(reference, dtype=float)
    y = np.asarray(roll, dtype=float)
    if not (t.shape == r.shape == y.shape) or len(plants) != t.size:
        raise InputError("flight", "t, reference, roll and plants must have one entry per "
                                   "sample", [t.size, r.size, y.size, len(plants)])
    sat = np.zeros(t.size, dtype=bool)
    for u, lim in commands:
        sat |= _on_limit(np.asarray(u, dtype=float), lim)
    out: list[PhaseMetrics] = []
    for idx, (k0, k1) in enumerate(phase_bounds(r)):
        ri = float(r[k0])
        A = ri - float(y[k0])
        seg = slice(k0, k1)
        err = ri - y[seg]
        hold = abs(A) < sp.hold_tolerance
        t_end = float(t[k1 - 1])
        if not np.all(np.isfinite(y[seg])):
            out.append(PhaseMetrics(idx, float(t[k0]), t_end, ri, A, hold, None, None, None,
                                    None, float(np.mean(sat[seg])), None, False, "diverged"))
            continue
        if hold:
            steady = np.arange(k0, k1)
            settling = bound = ratio = over = None
        else:
            outside = np.nonzero(np.abs(err) > sp.band * abs(A))[0]
            k_set = k0 if outside.size == 0 else k0 + int(outside[-1]) + 1
            settled = k_set < k1
            settling = float(t[k_set] - t[k0]) if settled else None
            plant = plants[k0]
            acts = tuple(ch for ch in actuators if plant.effectiveness(ch) != 0.0)
            bound = float(time_optimal(plant, step=abs(A), actuators=acts).time_s)
            ratio = settling / bound if settling is not None and bound > 0 else None
            over = max(0.0, float(np.max(-err * math.copysign(1.0, A))) / abs(A))
            steady = np.arange(k_set, k1)
        sat_share = float(np.mean(sat[steady])) if steady.size else 0.0
        max_e = float(np.max(np.abs(ri - y[steady]))) if steady.size else None
        reason = None
        if not hold and settling is None:
            short = bound is not None and (t_end - t[k0]) < sp.settle_factor * bound
            reason = ("phase shorter than settle_factor x bound" if short
                      else "not settled within the 2 % band by the phase's end")
        elif ratio is not None and ratio > sp.settle_factor:
            reason = f"settling {ratio:.3g} x bound > {sp.settle_factor:g}"
        elif over is not None and over > sp.overshoot_cap:
            reason = f"overshoot {over:.3g} > {sp.overshoot_cap:g}"
        elif sat_share > 0:
            reason = f"a command on its limit in steady flight ({sat_share:.3g} of samples)"
        out.append(PhaseMetrics(idx, float(t[k0]), t_end, ri, A, hold, settling, bound, ratio,
                                over, sat_share, max_e, reason is None, reason))
    return out
