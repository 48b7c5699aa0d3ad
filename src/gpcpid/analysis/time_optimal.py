"""Physical bounds: the fastest any controller can move the roll with these actuators.

:func:`time_optimal` is the minimum time to turn the roll by ``step`` degrees and stop, with
both actuators at their limits: time-optimal (bang-bang) control of the rigid body
``phi'' = -A2 phi' + M``, ``|M| <= M_max = |A1| fin.limit + |K A3| thruster.limit`` (full
acceleration for ``t1``, full deceleration for ``t2`` to zero rate at the target), plus the
shortest transport delay before any actuator acts. The actuators' second-order lags only slow
the moment's build-up, so this is a lower bound on every settling time (it is reached only by a
controller that knew the future and had instantaneous actuators).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from gpcpid.defaults import DEFAULT_STEP
from gpcpid.errors import InputError, check_finite

__all__ = ["TimeOptimal", "bang_bang_time", "time_optimal"]


@dataclass(frozen=True)
class TimeOptimal:
    """Minimum-time manoeuvre: acceleration and deceleration phases [s], the delay added
    [s], the total ``time_s`` [s] and the moment bound ``m_max`` [deg/s^2]."""

    t_accel: float
    t_decel: float
    delay: float
    m_max: float

    @property
    def time_s(self) -> float:
        return self.t_accel + self.t_decel + self.delay

    def to_dict(self) -> dict[str, float]:
        return {"time_s": self.time_s, "t_accel": self.t_accel, "t_decel": self.t_decel,
                "delay": self.delay, "m_max": self.m_max}


def bang_bang_time(step: float, a: float, m_max: float) -> tuple[float, float]:
    """``(t1, t2)`` of the bang-bang move of ``v' = -a v + u``, ``phi' = v``, ``|u| <= m_max``
    from rest to rest over ``|step|``.

    Phase 1 (``+m``): ``v1 = m (1 - e^{-a t1})/a``; phase 2 (``-m``) until ``v = 0``:
    ``t2 = ln(1 + a v1/m)/a``. With ``q = e^{-a t1}`` the distance covered is
    ``-(m/a^2) ln(q (2 - q))``, so ``q (2 - q) = e^{-|step| a^2/m}`` in closed form:
    ``s = sqrt(1 - e^{-|step| a^2/m})``, ``q = 1 - s`` (``a > 0``) or ``1 + s`` (``a < 0``, an
    unstable rigid body), i.e. with ``T = ln(1 + s)/|a|``: ``t2 = T``, ``t1 = T + |step| a/m``
    for ``a > 0`` and ``t1 = T``, ``t2 = T + |step| |a|/m`` for ``a < 0``. For ``a = 0``:
    ``t1 = t2 = sqrt(|step|/m)``.
    """
    d = abs(check_finite("step", step))
    a = check_finite("A2", a)
    m = check_finite("m_max", m_max)
    if m <= 0:
        raise InputError("m_max", "must be > 0 (no actuator authority)", m)
    if d == 0:
        return 0.0, 0.0
    if abs(a) < 1e-12:
        t = math.sqrt(d / m)
        return t, t
    s = math.sqrt(-math.expm1(-d * a * a / m))
    T = math.log1p(s) / abs(a)
    extra = d * abs(a) / m
    return (T + extra, T) if a > 0 else (T, T + extra)


def time_optimal(plant: Any, step: float = DEFAULT_STEP,
                 actuators: tuple[str, ...] = ("fin", "thruster")) -> TimeOptimal:
    """Lower bound on the time to move the roll by ``step`` [deg] and stop (module docstring)
    with the actuators ``actuators`` at their limits."""
    m = 0.0
    delays = []
    for ch in actuators:
        act = plant.actuator(ch)
        if math.isinf(act.limit):
            raise InputError(f"{ch}.limit", "must be finite for a time-optimal bound", act.limit)
        m += abs(plant.effectiveness(ch)) * act.limit
        delays.append(act.delay)
    if m == 0:
        raise InputError("actuators", "no actuator authority for a time-optimal bound")
    t1, t2 = bang_bang_time(step, plant.A2, m)
    return TimeOptimal(t_accel=t1, t_decel=t2, delay=min(delays) if delays else 0.0, m_max=m)
