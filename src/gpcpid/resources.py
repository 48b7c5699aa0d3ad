"""Documented resource bounds, checked before any work or any write (``docs/reliability.md``).

Every check raises :class:`~gpcpid.errors.InputError` whose field is the name the caller
passes (the command-line flag, e.g. ``--ts``, when called from the CLI), so the one-line error
names what the user typed, not an internal variable.

Bounds
------
=========================  =====================  ==========================================
bound                      value                  why
=========================  =====================  ==========================================
closed-loop order          ``MAX_CLOSED_LOOP_ORDER``  dense eigen-analysis is O(n^3) time and
                           (1024 states)          O(n^2) memory: 1024 states take ~5 s
delay buffer               ``MAX_DELAY_SAMPLES``  ring buffer of the simulator per actuator
                           (100 000 samples)
samples per traced run     ``MAX_TRACE_SAMPLES``  ``simulate`` keeps and writes the trace
                           (4 000 000)            (~0.4 GB in memory, ~1 GB of CSV)
samples per streamed run   ``MAX_RUN_SAMPLES``    ``campaign`` / ``sweep`` / ``reproduce``
                           (10 000 000)           runs (metrics only, no trace)
sweep grid points          ``MAX_GRID_POINTS``    one design + two simulations per point
                           (10 000)
scenario file size         ``MAX_SCENARIO_BYTES`` (1 MiB)
scenario nesting depth     ``MAX_NESTING`` (16)
text values (names)        ``MAX_NAME_CHARS`` (256)
reference CSV file         ``MAX_TABLE_BYTES`` (64 MiB)
output path                ``MAX_PATH_BYTES`` (4096 bytes, 255 per component)
=========================  =====================  ==========================================
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from gpcpid.errors import InputError

__all__ = [
    "MAX_CLOSED_LOOP_ORDER",
    "MAX_DELAY_SAMPLES",
    "MAX_GRID_POINTS",
    "MAX_NAME_CHARS",
    "MAX_NESTING",
    "MAX_PATH_BYTES",
    "MAX_RUN_SAMPLES",
    "MAX_SCENARIO_BYTES",
    "MAX_TABLE_BYTES",
    "MAX_TRACE_SAMPLES",
    "TRACE_CSV_BYTES_PER_SAMPLE",
    "check_design_size",
    "check_free_space",
    "check_full_order_size",
    "check_nesting",
    "check_samples",
    "check_siso_size",
    "check_text",
    "closed_loop_order",
    "delay_samples",
    "samples",
]

MAX_CLOSED_LOOP_ORDER = 1024
MAX_DELAY_SAMPLES = 100_000
MAX_TRACE_SAMPLES = 4_000_000
MAX_RUN_SAMPLES = 10_000_000
MAX_GRID_POINTS = 10_000
MAX_SCENARIO_BYTES = 1 << 20
MAX_NESTING = 16
MAX_NAME_CHARS = 256
MAX_TABLE_BYTES = 64 << 20
MAX_PATH_BYTES = 4096
MAX_COMPONENT_BYTES = 255
# 15 columns of %.17g text (~24 bytes each) per trace.csv row: an upper estimate
TRACE_CSV_BYTES_PER_SAMPLE = 15 * 25
_PLANT_STATES = 8  # rigid body (2), two servos (2 x 2), sensor (2)
_CONTROLLER_STATES = 3  # per PID channel (integrator, filtered derivative, one spare)


def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def delay_samples(delay: float, Ts: float) -> int:
    """Shift-register length of a transport delay ``delay`` at sample time ``Ts``
    (``ceil(delay / Ts) + 1``; the +1 holds a fractional remainder)."""
    q = _num(delay) / _num(Ts)
    if not math.isfinite(q):
        return 2**62
    return max(0, math.ceil(q - 1e-9)) + 1


def closed_loop_order(delays: Iterable[float], Ts: float, plant_states: int = _PLANT_STATES,
                      channels: int | None = None) -> int:
    """An upper estimate of the order of the full-order sampled-data closed loop: the plant's
    states, one shift register per delayed input and the controllers' states."""
    ds = list(delays)
    n_ch = len(ds) if channels is None else channels
    return int(plant_states + sum(delay_samples(d, Ts) for d in ds)
               + _CONTROLLER_STATES * n_ch)


def check_design_size(plant: Any, actuators: str, Ts: Any, field: str = "Ts") -> None:
    """Refuse a design whose closed-loop analysis would exceed
    :data:`MAX_CLOSED_LOOP_ORDER` states (too small a ``Ts`` for the plant's delays) or whose
    delays exceed :data:`MAX_DELAY_SAMPLES` samples. ``field`` names the sample-time input
    (``--ts`` on the command line, ``design.Ts`` in a scenario)."""
    ts = _num(Ts)
    if isinstance(Ts, bool) or not (math.isfinite(ts) and ts > 0):
        raise InputError(field, "must be a finite number > 0", Ts)
    chans = {"both": ("fin", "thruster"), "fin": ("fin",),
             "thruster": ("thruster",)}.get(actuators, ("fin", "thruster"))
    delays = [getattr(plant, ch).delay for ch in chans]
    sensor_delay = getattr(getattr(plant, "sensor", None), "delay", 0.0) or 0.0
    if sensor_delay:
        delays.append(sensor_delay)
    worst = max(delays) if delays else 0.0
    if delay_samples(worst, ts) > MAX_DELAY_SAMPLES:
        raise InputError(field, f"a delay of {worst:g} s at this sample time needs "
                         f"{delay_samples(worst, ts)} delay-buffer samples (at most "
                         f"{MAX_DELAY_SAMPLES}); use a larger sample time", Ts)
    n = closed_loop_order(delays, ts, channels=len(chans))
    if n > MAX_CLOSED_LOOP_ORDER:
        smallest = _smallest_ts(delays, len(chans))
        raise InputError(field, f"closed-loop order would be {n} states (at most "
                         f"{MAX_CLOSED_LOOP_ORDER}: delays {', '.join(f'{d:g}' for d in delays)}"
                         f" s); use a sample time >= {smallest:.3g} s", Ts)


def check_full_order_size(plant: Any, actuators: str, Ts: Any, field: str, limit: int) -> None:
    """Refuse a full-order GPC or MPC design (their model holds every delay sample) whose
    closed-loop order would exceed ``limit`` states (the callers pass
    :data:`gpcpid.defaults.MAX_FULL_ORDER_STATES`): too small a ``Ts`` for the plant's delays.
    Checked before any computation."""
    check_design_size(plant, actuators, Ts, field)
    ts = _num(Ts)
    chans = {"both": ("fin", "thruster"), "fin": ("fin",),
             "thruster": ("thruster",)}.get(actuators, ("fin", "thruster"))
    delays = [getattr(plant, ch).delay for ch in chans]
    n = closed_loop_order(delays, ts, channels=len(chans))
    if n > limit:
        budget = limit - _PLANT_STATES - (_CONTROLLER_STATES + 2) * len(chans)
        total = sum(max(d, 0.0) for d in delays)
        smallest = total / budget if budget > 0 and total > 0 else math.inf
        raise InputError(field, f"the full-order GPC / MPC model would have {n} states at this "
                         f"sample time (at most {limit}: delays "
                         f"{', '.join(f'{d:g}' for d in delays)} s); use a sample time >= "
                         f"{smallest:.3g} s", Ts)


def _smallest_ts(delays: list[float], channels: int) -> float:
    budget = MAX_CLOSED_LOOP_ORDER - _PLANT_STATES - (_CONTROLLER_STATES + 2) * channels
    total = sum(max(d, 0.0) for d in delays)
    return total / budget if budget > 0 and total > 0 else math.inf


def check_siso_size(plant_order: int, delay: Any, Ts: Any, field: str = "Ts") -> None:
    """The same bound for a SISO plant of order ``plant_order`` with one input delay."""
    ts = _num(Ts)
    if isinstance(Ts, bool) or not (math.isfinite(ts) and ts > 0):
        raise InputError(field, "must be a finite number > 0", Ts)
    d = _num(delay)
    if not math.isfinite(d) or d < 0:
        return  # the delay's own check reports it
    if delay_samples(d, ts) > MAX_DELAY_SAMPLES:
        raise InputError(field, f"a delay of {d:g} s at this sample time needs "
                         f"{delay_samples(d, ts)} delay-buffer samples (at most "
                         f"{MAX_DELAY_SAMPLES}); use a larger sample time", Ts)
    n = closed_loop_order([d], ts, plant_states=int(plant_order), channels=1)
    if n > MAX_CLOSED_LOOP_ORDER:
        raise InputError(field, f"closed-loop order would be {n} states (at most "
                         f"{MAX_CLOSED_LOOP_ORDER}); use a larger sample time", Ts)


def samples(duration: float, Ts: float) -> int:
    """Samples of a run, ``floor(duration / Ts) + 1`` (as the simulator counts them)."""
    q = _num(duration) / _num(Ts)
    if not math.isfinite(q):
        return 2**62
    return math.floor(q + 1e-9) + 1


def check_samples(duration: Any, Ts: float, limit: int, field: str = "duration") -> int:
    """``duration`` must be a finite number with ``Ts <= duration`` and at most ``limit``
    samples; returns the number of samples."""
    d = _num(duration)
    if isinstance(duration, bool) or not (math.isfinite(d) and d > 0):
        raise InputError(field, "must be a finite number > 0", duration)
    if d < Ts:
        raise InputError(field, f"must be >= the sample time {Ts:g} s", duration)
    n = samples(d, Ts)
    if n > limit:
        raise InputError(field, f"{n} samples per run at Ts = {Ts:g} s; at most {limit} "
                         f"(duration <= {(limit - 1) * Ts:g} s)", duration)
    return n


def check_free_space(path: str | os.PathLike[str], need: int, field: str = "out") -> None:
    """Refuse when the filesystem holding ``path`` (or its nearest existing parent) has less
    than ``need`` bytes free (plus 1 % of its size as a margin)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        du = shutil.disk_usage(p)
    except OSError:
        return
    if need + du.total // 100 > du.free:
        raise InputError(field, f"the output needs about {_size(need)} but {p} has "
                         f"{_size(du.free)} free")


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover


def check_text(field: str, value: Any, max_chars: int = MAX_NAME_CHARS) -> str:
    """A string of at most ``max_chars`` characters without control characters."""
    if not isinstance(value, str):
        raise InputError(field, "must be a string", type(value).__name__)
    if len(value) > max_chars:
        raise InputError(field, f"at most {max_chars} characters", f"{len(value)} characters")
    if any(ord(c) < 32 and c not in "\t" for c in value):
        raise InputError(field, "must not contain control characters or newlines")
    return value


def check_nesting(data: Any, field: str = "scenario", limit: int = MAX_NESTING) -> None:
    """Refuse nested tables/arrays deeper than ``limit`` (iterative, no recursion)."""
    stack: list[tuple[Any, int]] = [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            raise InputError(field, f"tables and arrays nested at most {limit} deep")
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node)
