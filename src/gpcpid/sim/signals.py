"""Reference and disturbance signals of the simulator (degrees, seconds).

The loop is sampled: a signal matters only through its values at ``t_k = k Ts``, which is
what :meth:`sample` returns. Every signal is a frozen, picklable dataclass.

References (``parse_reference`` accepts the CLI spelling):

=====================  ==========================================================
``step:A[:T0]``        ``A`` for ``t >= T0`` (default ``T0 = 0``), else 0
``ramp:S[:T0]``        ``S (t - T0)`` for ``t >= T0``, else 0 (``S`` in deg/s)
``square:A:P[:T0]``    ``+A`` on the first half of each period ``P``, ``-A`` on the
                       second half, from ``T0`` on; 0 before
``steps:T1=A1,T2=A2``  held commands: ``A_i`` from ``T_i`` until the next ``T``, 0
                       before ``T1`` (``T`` increasing; a flight's roll commands)
``csv:PATH``           table with columns ``t, reference``; linearly interpolated at
                       the samples, held constant before the first and after the last row
=====================  ==========================================================

Disturbances (:class:`Disturbances`): steps on the fin input, on the thruster input (added to
the saturated command, before the actuator's delay and dynamics) and on the body moment
``M_dis`` (the plant's third input), each with its own start time. ``Disturbances.paper()``
is the paper's Fig. 8 case: 1 deg on the fin input and 0.3 deg on the thruster input, from
100 s.

>>> import numpy as np
>>> parse_reference("step:20").sample(np.array([0.0, 1.0]))
array([20., 20.])
>>> parse_reference("square:5:2").sample(np.array([0.0, 0.5, 1.0, 1.5]))
array([ 5.,  5., -5., -5.])
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive

MAX_STEPS = 10_000
"""The most commands a ``steps:`` reference holds."""

__all__ = [
    "Disturbances",
    "Ramp",
    "Reference",
    "Square",
    "Step",
    "Steps",
    "TableReference",
    "parse_reference",
]

# a sample at t_k counts as "at or after" an event time T when t_k >= T - _EPS_T * Ts
_EPS_T = 1e-9


def _after(t: np.ndarray, t0: float) -> np.ndarray:
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    return t >= t0 - _EPS_T * dt


@dataclass(frozen=True)
class Step:
    """``amplitude`` for ``t >= start``, 0 before."""

    amplitude: float = 20.0
    start: float = 0.0

    def __post_init__(self) -> None:
        check_finite("reference.amplitude", self.amplitude)
        check_nonneg("reference.start", self.start)

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where(_after(t, self.start), float(self.amplitude), 0.0)

    @property
    def spec(self) -> str:
        return f"step:{self.amplitude:g}" + (f":{self.start:g}" if self.start else "")


@dataclass(frozen=True)
class Ramp:
    """``slope (t - start)`` for ``t >= start``, 0 before (``slope`` in deg/s)."""

    slope: float
    start: float = 0.0

    def __post_init__(self) -> None:
        check_finite("reference.slope", self.slope)
        check_nonneg("reference.start", self.start)

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where(_after(t, self.start), float(self.slope) * (t - self.start), 0.0)

    @property
    def spec(self) -> str:
        return f"ramp:{self.slope:g}" + (f":{self.start:g}" if self.start else "")


@dataclass(frozen=True)
class Square:
    """``+amplitude`` on the first half of each ``period``, ``-amplitude`` on the second half,
    from ``start`` on; 0 before."""

    amplitude: float
    period: float
    start: float = 0.0

    def __post_init__(self) -> None:
        check_finite("reference.amplitude", self.amplitude)
        check_positive("reference.period", self.period)
        check_nonneg("reference.start", self.start)

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        dt = float(t[1] - t[0]) if t.size > 1 else 1.0
        # phase in half periods, robust to round-off at the switching samples
        ph = np.floor((t - self.start) / (0.5 * self.period) + _EPS_T * dt)
        val = np.where(np.mod(ph, 2.0) == 0.0, float(self.amplitude), -float(self.amplitude))
        return np.where(_after(t, self.start), val, 0.0)

    @property
    def spec(self) -> str:
        return (f"square:{self.amplitude:g}:{self.period:g}"
                + (f":{self.start:g}" if self.start else ""))


@dataclass(frozen=True)
class Steps:
    """Held commands: ``values[i]`` from ``times[i]`` [s] until the next time, 0 before the
    first (times strictly increasing, >= 0)."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or t.size < 1 or t.shape != v.shape or t.size > MAX_STEPS:
            raise InputError("reference", f"steps: needs 1 to {MAX_STEPS} T=A pairs",
                             self.spec)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))) or t[0] < 0 or \
                (t.size > 1 and not np.all(np.diff(t) > 0)):
            raise InputError("reference", "steps: times must be finite, >= 0 and strictly "
                             "increasing, values finite", self.spec)

    def sample(self, t: np.ndarray) -> np.ndarray:
        tt = np.asarray(t, dtype=float)
        idx = np.searchsorted(np.asarray(self.times), tt, side="right") - 1
        vals = np.concatenate([[0.0], np.asarray(self.values, dtype=float)])
        return vals[idx + 1]

    @property
    def spec(self) -> str:
        return "steps:" + ",".join(f"{a:g}={b:g}" for a, b in zip(self.times, self.values,
                                                                  strict=False))


@dataclass(frozen=True, eq=False)
class TableReference:
    """Tabulated reference: linear interpolation of ``(t, values)`` at the samples, constant
    before the first and after the last row."""

    t: tuple[float, ...]
    values: tuple[float, ...]
    source: str = "table"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or t.size < 1 or t.shape != v.shape:
            raise InputError("reference.t", "table needs >= 1 row and as many values as times",
                             (t.size, v.size))
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise InputError("reference", "table values must be finite numbers", self.source)
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise InputError("reference.t", "table times must be strictly increasing",
                             self.source)

    def sample(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, dtype=float), np.asarray(self.t), np.asarray(self.values))

    @property
    def spec(self) -> str:
        return f"csv:{self.source}"

    @classmethod
    def from_csv(cls, path: str | Path) -> TableReference:
        """Read a CSV with a header row naming the columns ``t`` and ``reference``."""
        p = Path(path)
        if not p.is_file():
            raise InputError("reference", "csv file not found", str(path))
        try:
            with p.open(newline="") as fh:
                rows = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError) as err:
            raise InputError("reference", f"cannot read csv file ({err.__class__.__name__})",
                             str(path)) from None
        if not rows:
            raise InputError("reference", "csv file is empty", str(path))
        head = [h.strip() for h in rows[0]]
        if "t" not in head or "reference" not in head:
            raise InputError("reference", "csv needs a header with columns 't' and 'reference'",
                             head)
        it, ir = head.index("t"), head.index("reference")
        ts, vs = [], []
        for n, row in enumerate(rows[1:], start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                ts.append(float(row[it]))
                vs.append(float(row[ir]))
            except (ValueError, IndexError):
                raise InputError("reference", f"csv line {n}: 't' and 'reference' must be numbers",
                                 str(path)) from None
        return cls(tuple(ts), tuple(vs), source=str(path))


Reference = Step | Ramp | Square | Steps | TableReference


def _num(field: str, s: str) -> float:
    try:
        x = float(s)
    except ValueError:
        raise InputError(field, "must be a number", s) from None
    if not math.isfinite(x):
        raise InputError(field, "must be a finite number", s)
    return x


_REF_HELP = ("must be step:AMP[:T0], ramp:SLOPE[:T0], square:AMP:PERIOD[:T0], "
             "steps:T1=A1,T2=A2,... or csv:PATH")


def parse_reference(spec: str | float | Reference) -> Reference:
    """A reference from its CLI/TOML spelling (see the module docstring); a number ``A`` means
    ``step:A``; reference objects pass through."""
    if isinstance(spec, (Step, Ramp, Square, Steps, TableReference)):
        return spec
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return Step(float(spec))
    if not isinstance(spec, str):
        raise InputError("reference", _REF_HELP, spec)
    kind, _, rest = spec.strip().partition(":")
    kind = kind.lower()
    if kind == "csv":
        if not rest:
            raise InputError("reference", _REF_HELP, spec)
        return TableReference.from_csv(rest)
    if kind == "steps":
        pairs = [p.partition("=") for p in rest.split(",")] if rest else []
        if not pairs or len(pairs) > MAX_STEPS or any(not eq for _, eq, _ in pairs):
            raise InputError("reference", _REF_HELP, spec)
        return Steps(tuple(_num("reference", a) for a, _, _ in pairs),
                     tuple(_num("reference", b) for _, _, b in pairs))
    parts = rest.split(":") if rest else []
    if kind == "step" and 1 <= len(parts) <= 2:
        vals = [_num("reference", p) for p in parts]
        return Step(*vals)
    if kind == "ramp" and 1 <= len(parts) <= 2:
        vals = [_num("reference", p) for p in parts]
        return Ramp(*vals)
    if kind == "square" and 2 <= len(parts) <= 3:
        vals = [_num("reference", p) for p in parts]
        return Square(*vals)
    raise InputError("reference", _REF_HELP, spec)


@dataclass(frozen=True)
class Disturbances:
    """Step disturbances (degrees): ``fin`` and ``thruster`` add to the actuator inputs (after
    the command saturation, before the delay and actuator dynamics), ``moment`` is ``M_dis``
    (the body's third input, deg/s^2), each from its own start time [s]."""

    fin: float = 0.0
    fin_start: float = 0.0
    thruster: float = 0.0
    thruster_start: float = 0.0
    moment: float = 0.0
    moment_start: float = 0.0

    def __post_init__(self) -> None:
        for name in ("fin", "thruster", "moment"):
            check_finite(f"disturbance.{name}", getattr(self, name))
            check_nonneg(f"disturbance.{name}_start", getattr(self, f"{name}_start"))

    @classmethod
    def paper(cls) -> Disturbances:
        """The paper's Fig. 8 case: 1 deg on the fin input, 0.3 deg on the thruster input,
        both from t = 100 s."""
        return cls(fin=1.0, fin_start=100.0, thruster=0.3, thruster_start=100.0)

    @property
    def any(self) -> bool:
        return bool(self.fin or self.thruster or self.moment)

    def inactive(self, t_end: float) -> dict[str, str]:
        """``{"disturbance.<name>_start": reason}`` for each non-zero step that starts after
        the last sample ``t_end`` [s] of a run (it never acts on that run)."""
        out = {}
        for name in ("fin", "thruster", "moment"):
            t0 = float(getattr(self, f"{name}_start"))
            if getattr(self, name) and not _after(np.array([t_end]), t0)[0]:
                out[f"disturbance.{name}_start"] = (f"the {name} disturbance starts at {t0:g} s, "
                                                    f"after the end of the run ({t_end:g} s): "
                                                    "it does not act")
        return out

    def sample(self, t: np.ndarray) -> np.ndarray:
        """``(len(t), 3)`` array of ``[d_fin, d_thruster, M_dis]`` at the samples."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 3))
        for j, name in enumerate(("fin", "thruster", "moment")):
            a = float(getattr(self, name))
            if a:
                out[:, j] = np.where(_after(t, getattr(self, f"{name}_start")), a, 0.0)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {k: float(getattr(self, k)) for k in ("fin", "fin_start", "thruster",
                                                     "thruster_start", "moment",
                                                     "moment_start")}
