"""The integral action of a pair of actuators on one rigid body (pair mode).

Both actuators drive the same rigid body, so their integral gains add up as one integral
moment: ``sum_i Ki_i bd_i`` with ``bd_i = b1 + b2`` channel ``i``'s discrete input
effectiveness. In pair mode (:mod:`gpcpid.control.pid`) that whole moment runs on one actuator,
the primary; the other's integral is 0 and the primary's overflow goes to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from gpcpid.control.pid import PidGains
from gpcpid.errors import InputError
from gpcpid.gpc.law import GpcPid
from gpcpid.gpc.spec import INTEGRAL_MODES

__all__ = ["integral_on", "loop_ki", "pair_integral", "runtime_integral"]


def integral_on(Kis: list[Any], bd: list[float], ref: int) -> Any:
    """``sum_i Ki_i bd_i / bd_ref``: the channels' integral gains as one integral moment on
    the rigid body, in units of channel ``ref``'s command. ``Kis`` may be numbers or arrays
    (one candidate per element)."""
    return sum(k * b for k, b in zip(Kis, bd, strict=True)) / bd[ref]


def pair_integral(Kis: list[Any], bd: list[float], ip: int) -> list[Any]:
    """Discrete integral gains with the pair's whole integral action on channel ``ip``:
    :func:`integral_on` ``ip`` there (the same integral moment on the rigid body), 0 on the
    other channels."""
    total = integral_on(Kis, bd, ip)
    return [total if i == ip else 0.0 for i in range(len(Kis))]


def runtime_integral(gpcs: Sequence[GpcPid], models: Sequence[Any], integral: str,
                     names: list[str]) -> tuple[list[float | None], list[float]]:
    """``(Ki_run, overflow)`` per channel: the pair's integral moved onto the primary
    (``sum_i Ki_i bd_i / bd_primary``, same integral action on the rigid body), 0 on the
    other; ``overflow = bd_primary / bd_other``. ``models`` are the channels'
    :class:`gpcpid.gpc.channel.DiscreteModel`."""
    n = len(gpcs)
    if n < 2 or integral == "separate":
        return [None] * n, [0.0] * n
    if integral not in names:
        raise InputError("integral", f"must be one of {list(INTEGRAL_MODES)}", integral)
    ip = names.index(integral)
    bd = [dm.b1 + dm.b2 for dm in models]
    ki: list[float | None] = list(pair_integral([g.Ki for g in gpcs], bd, ip))
    ovf = [0.0] * n
    other = 1 - ip
    ovf[ip] = abs(bd[ip] / bd[other])
    return ki, ovf


def loop_ki(gains: Sequence[PidGains], models: Sequence[Any], ref: int) -> float:
    """Integral action of the loop in units of channel ``ref`` (rigid-body moment per unit
    of ``ref``'s command)."""
    return integral_on([g.ki for g in gains], [dm.b1 + dm.b2 for dm in models], ref)
