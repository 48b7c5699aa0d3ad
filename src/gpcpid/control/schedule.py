"""The gain schedule of ``gpcpid sweep`` (``schedule.csv``): reading, validation and the Python
reference of its interpolation.

``schedule.csv`` (written by :func:`gpcpid.sweeps.envelope.run_sweep`) has one row per grid point:
``ix, iy``, the two grid coordinates (``A1, A2`` for the aero grid, ``qbar, speed`` for the
physical grid; they are the third and fourth columns), ``A1, A2, KA3``, ``both_stable``,
``fin_stable`` and the PID gains ``{design}_{channel}_{kp,ki,kd,tf}`` of the two-actuator
design (``design = both``, channels ``fin`` and ``thruster``) and of the fin-alone design
(``design = fin``). Optional columns ``{design}_{channel}_b``, ``{design}_{channel}_post`` and
``{design}_{channel}_overflow`` carry the set-point weight, the post-filter coefficient and
the pair mode's overflow factor (:class:`gpcpid.control.pid.DiscretePid`); absent, they are 1
(``setpoint_weight``), 0 and 0. Optional columns ``{design}_{channel}_filter_tf`` carry the
measurement filter's ``Tf`` (absent: no filter; empty or 0 at a point: none there). One sensor,
one filter: both channels must have the same ``Tf`` at each grid point. The filter is
scheduled: ``Tf`` may differ between grid points (the default designs choose 0.03 .. 0.41 s
along the envelope); it is interpolated like the gains and the filter's Tustin coefficients are
computed from the interpolated ``Tf`` at every sample
(:func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`, the same formula
and operation order in the generated C); the filter's states (transposed direct form II,
``w1, w2``) carry over when its coefficients change, and it starts at rest at the first
reading ``y0`` with the coefficients of the first sample. A ``Tf`` the same at every point is
one constant filter (the generated C's literal coefficients, as before the filter was
scheduled).

Optional text columns ``{design}_{channel}_derivative_on`` (``measurement``, ``error``) and
``{design}_{channel}_anti_windup`` carry the design's derivative input and anti-windup (the
default designs: ``error``, ``conditional``); they must be the same at every point and for
every channel (one controller structure; absent: the ``pid_kw`` settings, by default
``measurement`` and ``back-calculation``, as before).

Optional columns ``{design}_meets_spec`` (and ``{design}_spec_reason``) say whether each
point's design meets the specification (:mod:`gpcpid.sweeps.point_design`): a schedule with any
point that misses it is refused unless ``allow_failing_points`` (those points are then listed
in :attr:`Schedule.failing` and in the generated header). A file without the column (written
before issue 20) records no verdict (:attr:`Schedule.spec_recorded` is False).

Interpolation (the same operations, in the same order, as the generated C): for a value ``v``
of a scheduling variable on an axis ``g[0] < ... < g[n-1]``, the cell is ``i`` with
``g[i] <= v < g[i+1]`` and ``t = (v - g[i]) / (g[i+1] - g[i])``; below ``g[0]`` the cell is 0
with ``t = 0``, at or above ``g[n-1]`` the cell is ``n-2`` with ``t = 1`` (clamped: no
extrapolation); an axis of one point has ``t = 0``. A gain is then
``(1 - ty) ((1 - tx) G[j][i] + tx G[j][i+1]) + ty ((1 - tx) G[j+1][i] + tx G[j+1][i+1])``,
which is exactly the node's gain at a node; a parameter constant over the grid is that constant
(no interpolation rounding). Interpolation is linear in the variable itself
(also on an axis the sweep spaced geometrically). A NaN scheduling variable holds the last
valid value (the lower edge of the axis before any valid value).

The controller at a point is :class:`gpcpid.control.pid.DiscretePid` built from the interpolated
gains
(so the derived quantities, e.g. the back-calculation tracking time, follow the interpolated
gains exactly as the simulator derives them), with the actuator limits of the default
:class:`gpcpid.plant.RollPlant` (the plant the sweep designs for at every point).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import check_filter_tf
from gpcpid.control.pid import ANTI_WINDUP_MODES, DiscretePid, PidGains
from gpcpid.errors import InputError, check_finite, check_positive
from gpcpid.plant.roll import RollPlant

__all__ = ["SCHEDULE_PARAMS", "Schedule", "cell", "constant_value", "lerp2", "read_schedule"]

SCHEDULE_PARAMS = ("kp", "ki", "kd", "tf", "b", "post", "overflow")
_REQUIRED_GAINS = ("kp", "ki", "kd", "tf")
_OPTIONAL = ("b", "post", "overflow", "filter_tf")
DESIGN_CHANNELS = {"both": ("fin", "thruster"), "fin": ("fin",)}


def cell(g: np.ndarray, v: float) -> tuple[int, int, float]:
    """``(i, i1, t)``: the clamped interpolation cell of ``v`` on the increasing axis ``g``
    (see the module docstring; ``i1 = i + 1`` except on a one-point axis)."""
    n = len(g)
    if n < 2 or v <= g[0]:
        return 0, (1 if n > 1 else 0), 0.0
    if v >= g[n - 1]:
        return n - 2, n - 1, 1.0
    i = 0
    while v >= g[i + 1]:
        i += 1
    return i, i + 1, float((v - g[i]) / (g[i + 1] - g[i]))


def constant_value(tab: np.ndarray) -> float | None:
    """The value of a table that is the same at every node, else None."""
    v = float(tab.flat[0])
    return v if bool(np.all(tab == v)) else None


def lerp2(tab: np.ndarray, i: int, i1: int, j: int, j1: int, tx: float, ty: float) -> float:
    """Bilinear value of ``tab[iy, ix]`` on the cell ``(i..i1) x (j..j1)``."""
    a = (1.0 - tx) * float(tab[j, i]) + tx * float(tab[j, i1])
    b = (1.0 - tx) * float(tab[j1, i]) + tx * float(tab[j1, i1])
    return (1.0 - ty) * a + ty * b


@dataclass(frozen=True, eq=False)
class Schedule:
    """A validated gain schedule on a rectangular grid.

    Attributes
    ----------
    x_name, y_name : str
        The scheduling variables (grid axes), e.g. ``"A1", "A2"`` or ``"qbar", "speed"``.
    x, y : ndarray
        Strictly increasing grid values.
    Ts : float
        Sample time [s].
    channels : tuple of str
        Actuators in use (``("fin", "thruster")`` or ``("fin",)``).
    tables : dict
        ``tables[channel][param]``: ``(len(y), len(x))`` arrays for :data:`SCHEDULE_PARAMS`.
    limits : dict
        ``(u_min, u_max)`` per channel [deg].
    anti_windup, tracking_time, derivative_on, rate_limit
        The fixed (not scheduled) settings of every channel's :class:`DiscretePid`.
    source : dict
        Where it came from (file, design, sweep definition) for the generated header.
    filter_tf : float
        The measurement filter's ``Tf`` [s] (0: none) when it is the same on the whole grid.
    filter_tf_table : ndarray or None
        ``(len(y), len(x))``: the scheduled filter's ``Tf`` per grid point (None: the constant
        ``filter_tf``; see the module docstring).
    failing : tuple of str
        The grid points whose design misses the specification (exported anyway: read with
        ``allow_failing_points``), one line each.
    spec_recorded : bool
        Whether ``schedule.csv`` records the specification's verdict per point.
    """

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    Ts: float
    channels: tuple[str, ...]
    tables: dict[str, dict[str, np.ndarray]]
    limits: dict[str, tuple[float, float]]
    anti_windup: str = "back-calculation"
    tracking_time: float | None = None
    derivative_on: str = "measurement"
    rate_limit: dict[str, float] = field(default_factory=dict)
    source: dict[str, Any] = field(default_factory=dict)
    filter_tf: float = 0.0
    filter_tf_table: np.ndarray | None = None
    failing: tuple[str, ...] = ()
    spec_recorded: bool = False

    def __post_init__(self) -> None:
        check_filter_tf(self.filter_tf)
        self._filter_table()
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise InputError("anti_windup", f"must be one of {sorted(ANTI_WINDUP_MODES)}",
                             self.anti_windup)
        for ax, name in ((self.x, self.x_name), (self.y, self.y_name)):
            if ax.ndim != 1 or ax.size < 1 or not np.all(np.isfinite(ax)) or np.any(
                    np.diff(ax) <= 0):
                raise InputError(f"schedule.{name}", "grid must be finite and strictly "
                                 "increasing")
        # every node must give a valid controller (and the same pair structure)
        self.primary  # noqa: B018 - validates the pair structure

    def _filter_table(self) -> None:
        """The scheduled filter's two forms made one: ``filter_tf_table``, or per-channel
        tables ``tables[ch]["filter_tf"]`` (as :func:`gpcpid.sim.flight.scheduled_parameters`
        reads them; the channels must agree); a scheduled filter carries both, a constant
        one neither (its ``filter_tf``)."""
        tab = self.filter_tf_table
        per_ch = [np.asarray(self.tables[ch]["filter_tf"], dtype=float)
                  for ch in self.channels if "filter_tf" in self.tables.get(ch, {})]
        if tab is None and per_ch:
            tab = per_ch[0]
        if tab is None:
            return
        tab = np.asarray(tab, dtype=float)
        if (tab.shape != self.shape or not np.all(np.isfinite(tab)) or np.any(tab < 0)
                or any(t.shape != tab.shape or np.any(t != tab) for t in per_ch)):
            raise InputError("schedule.filter_tf", "must be finite numbers >= 0 [s] on the "
                             "grid, the same for every channel (one sensor, one filter)")
        const = constant_value(tab)
        if const is not None:  # one filter: the constant form
            object.__setattr__(self, "filter_tf", check_filter_tf(const))
            tab = None
        object.__setattr__(self, "filter_tf_table", None if tab is None else tab.copy())
        tables = {}
        for ch, t in self.tables.items():
            t = {k: v for k, v in t.items() if k != "filter_tf"}
            if tab is not None and ch in self.channels:
                t["filter_tf"] = self.filter_tf_table
            tables[ch] = t
        object.__setattr__(self, "tables", tables)

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.y), len(self.x))

    @property
    def primary(self) -> str | None:
        """The channel that holds the pair's shared integral (overflow > 0 at every node), or
        ``None`` (independent channels)."""
        prim = []
        for ch in self.channels:
            ov = self.tables[ch]["overflow"]
            if np.any(ov > 0):
                if not np.all(ov > 0):
                    raise InputError(f"schedule.{ch}_overflow", "must be > 0 at every grid "
                                     "point or at none (pair mode cannot switch on the grid)")
                prim.append(ch)
        if len(self.channels) < 2:
            return None
        if len(prim) > 1:
            raise InputError("schedule.overflow", "only one channel may hold the shared "
                             "integral (overflow > 0)")
        if prim:
            other = next(ch for ch in self.channels if ch != prim[0])
            if np.any(self.tables[other]["ki"] != 0):
                raise InputError(f"schedule.{other}_ki", f"must be 0 at every grid point when "
                                 f"the {prim[0]} holds the shared integral")
        return prim[0] if prim else None

    def pid_kwargs(self, ch: str) -> dict[str, Any]:
        """The fixed :class:`DiscretePid` settings of channel ``ch``."""
        lo, hi = self.limits[ch]
        return {"u_min": lo, "u_max": hi,
                "anti_windup": self.anti_windup, "tracking_time": self.tracking_time,
                "rate_limit": self.rate_limit.get(ch, math.inf),
                "derivative_on": self.derivative_on}

    def values_at(self, sx: float, sy: float) -> dict[str, dict[str, float]]:
        """Interpolated :data:`SCHEDULE_PARAMS` of every channel at ``(sx, sy)`` (clamped)."""
        i, i1, tx = cell(self.x, float(sx))
        j, j1, ty = cell(self.y, float(sy))
        out = {}
        for ch in self.channels:
            out[ch] = {}
            for k in SCHEDULE_PARAMS:
                tab = self.tables[ch][k]
                const = constant_value(tab)
                out[ch][k] = const if const is not None else lerp2(tab, i, i1, j, j1, tx, ty)
        return out

    @property
    def filter_scheduled(self) -> bool:
        """Whether the measurement filter's ``Tf`` differs between grid points."""
        return self.filter_tf_table is not None

    def filter_tf_at(self, sx: float, sy: float) -> float:
        """The measurement filter's ``Tf`` [s] at ``(sx, sy)``: interpolated like the gains
        (clamped; exactly the node's at a node), or the constant one."""
        if self.filter_tf_table is None:
            return float(self.filter_tf)
        i, i1, tx = cell(self.x, float(sx))
        j, j1, ty = cell(self.y, float(sy))
        return lerp2(self.filter_tf_table, i, i1, j, j1, tx, ty)

    def controllers_at(self, sx: float, sy: float) -> dict[str, DiscretePid]:
        """The controllers the schedule runs at ``(sx, sy)`` (the Python reference of the
        generated C's interpolation; their ``filter_tf`` the filter's there)."""
        out = {}
        ftf = self.filter_tf_at(sx, sy)
        for ch, v in self.values_at(sx, sy).items():
            out[ch] = DiscretePid(PidGains(v["kp"], v["ki"], v["kd"], v["tf"],
                                           filter_tf=ftf), self.Ts,
                                  setpoint_weight=v["b"], post=v["post"],
                                  overflow=v["overflow"], **self.pid_kwargs(ch))
        return out

    def record(self) -> dict[str, Any]:
        """Canonical description (hashed into the generated header; ``filter_tf`` only for a
        schedule with a measurement filter)."""
        extra: dict[str, Any] = ({"filter_tf": float(self.filter_tf)} if self.filter_tf > 0
                                 else {})
        if self.filter_tf_table is not None:
            extra = {"filter_tf_table": [[float(v) for v in row]
                                         for row in self.filter_tf_table]}
        return {**extra, "x_name": self.x_name, "y_name": self.y_name,
                "x": [float(v) for v in self.x], "y": [float(v) for v in self.y],
                "Ts": float(self.Ts), "channels": list(self.channels),
                "tables": {ch: {k: [[float(v) for v in row] for row in self.tables[ch][k]]
                                for k in SCHEDULE_PARAMS} for ch in self.channels},
                "limits": {ch: [float(a) for a in self.limits[ch]] for ch in self.channels},
                "anti_windup": self.anti_windup, "tracking_time": self.tracking_time,
                "derivative_on": self.derivative_on,
                "rate_limit": {ch: float(self.rate_limit.get(ch, math.inf))
                               for ch in self.channels}}


def _read_csv(path: Path):
    import pandas as pd

    if not path.is_file():
        raise InputError("--schedule", "file not found", str(path))
    try:
        df = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as err:
        raise InputError("--schedule", f"cannot read as CSV ({err.__class__.__name__})",
                         str(path)) from None
    return df


def read_schedule(path: str | Path, *, actuators: str = "both", Ts: float | None = None,
                  limits: bool = True, allow_unstable: bool = False,
                  pid_kw: Mapping[str, Any] | None = None,
                  allow_failing_points: bool = False) -> Schedule:
    """Read and validate ``schedule.csv`` of ``gpcpid sweep``.

    Parameters
    ----------
    path : path of ``schedule.csv``
    actuators : {"both", "fin"}
        Which of the sweep's designs to schedule: the two-actuator design or the fin alone.
    Ts : float, optional
        Sample time [s]; by default the ``Ts`` of ``sweep.json`` beside the file (an explicit
        value must agree with it).
    limits : bool
        Saturate each command at its actuator's limit (the default :class:`RollPlant`'s, as in
        the sweep's simulations); False: no limits (the linear loop).
    allow_unstable : bool
        Accept grid points whose design the sweep found unstable (``{design}_stable``).
    allow_failing_points : bool
        Accept grid points whose design misses the specification (``{design}_meets_spec``
        False); they are listed in :attr:`Schedule.failing`.
    pid_kw : mapping, optional
        Fixed :class:`DiscretePid` settings: ``anti_windup``, ``tracking_time``,
        ``derivative_on``, ``setpoint_weight``, ``rate_limit`` (per channel mapping or number).

    Raises
    ------
    InputError
        Missing columns, non-finite values, an incomplete or non-monotone grid, unstable
        points or points that miss the specification (unless allowed), a sample time that
        disagrees with ``sweep.json``, channels whose filters differ at a point.
    """
    p = Path(path)
    if actuators not in DESIGN_CHANNELS:
        raise InputError("--actuators", "a schedule holds the designs 'both' and 'fin'",
                         actuators)
    df = _read_csv(p)
    chans = DESIGN_CHANNELS[actuators]
    xn, yn, need = _columns(df, actuators, chans, p)
    num = _numbers(df, need, actuators, chans, p)
    order, nx, ny, xg, yg = _grid(num, len(df), xn, yn)

    def grid(c: str) -> np.ndarray:
        return num[c][order].reshape(ny, nx)

    stable = np.asarray(df[f"{actuators}_stable"])
    stab = np.array([str(s).strip().lower() in ("true", "1", "1.0") for s in stable])
    if not allow_unstable and not np.all(stab):
        k = int(np.nonzero(~stab)[0][0])
        raise InputError(f"schedule.{actuators}_stable", "the design is unstable at a grid point "
                         f"({xn}={num[xn][k]:g}, {yn}={num[yn][k]:g}); pass --allow-unstable to "
                         "export it anyway")
    failing = _failing_points(df, num, actuators, xn, yn)
    if failing and not allow_failing_points:
        raise InputError(f"schedule.{actuators}_meets_spec", f"the design misses the "
                         f"specification at {len(failing)} of {len(df)} grid points (first: "
                         f"{failing[0]}); pass --allow-failing-points to export it anyway "
                         "(allow_failing_points=True to read it)")
    kw_b = check_finite("setpoint_weight", (pid_kw or {}).get("setpoint_weight", 1.0))
    tables: dict[str, dict[str, np.ndarray]] = {}
    for ch in chans:
        tables[ch] = {}
        for k in SCHEDULE_PARAMS:
            c = f"{actuators}_{ch}_{k}"
            default = float(kw_b) if k == "b" else 0.0
            tables[ch][k] = grid(c) if c in num else np.full((ny, nx), default)
        if np.any(tables[ch]["tf"] < 0) or np.any(tables[ch]["overflow"] < 0):
            raise InputError(f"schedule.{actuators}_{ch}_tf/overflow", "must be >= 0")
    Ts, definition = _sample_time(p, Ts)
    lim, rate_d, kw = _fixed_settings(num, chans, limits,
                                      {**_structure(df, actuators, chans),
                                       **_limit_columns(df, actuators, chans),
                                       **(pid_kw or {})})
    ftab = _filter_tf(num, actuators, chans, grid)
    sched = Schedule(x_name=xn, y_name=yn, x=xg, y=yg, Ts=Ts, channels=chans, tables=tables,
                     limits=lim, rate_limit=rate_d, filter_tf=float(ftab.flat[0]),
                     filter_tf_table=ftab,
                     source={"file": p.name, "design": actuators, "sweep": definition},
                     failing=tuple(failing),
                     spec_recorded=f"{actuators}_meets_spec" in df.columns, **kw)
    # every node must make a valid DiscretePid (same checks as the simulator's)
    for jy in range(ny):
        for jx in range(nx):
            sched.controllers_at(xg[jx], yg[jy])
    return sched


def _filter_tf(num: Mapping[str, np.ndarray], actuators: str, chans: tuple[str, ...],
               grid: Any) -> np.ndarray:
    """The measurement filter's ``Tf`` per grid point (optional columns
    ``{design}_{channel}_filter_tf``; absent: 0): one sensor, one filter, so the channels
    must agree at every point (the grid's points may differ: the filter is scheduled)."""
    cols = [c for c in (f"{actuators}_{ch}_filter_tf" for ch in chans) if c in num]
    if not cols:
        return np.zeros_like(grid(f"{actuators}_{chans[0]}_kp"))
    tabs = [grid(c) for c in cols]
    for t in tabs[1:]:
        if np.any(t != tabs[0]):
            k = np.argwhere(t != tabs[0])[0]
            raise InputError(f"schedule.{actuators}_<channel>_filter_tf", "the channels share "
                             "one measurement filter (one sensor): must be the same for every "
                             f"channel at each grid point (iy={int(k[0])}, ix={int(k[1])})")
    for v in tabs[0].flat:
        check_filter_tf(float(v))
    return tabs[0].copy()


def _failing_points(df: Any, num: Mapping[str, np.ndarray], actuators: str, xn: str, yn: str
                    ) -> list[str]:
    """The points whose design misses the specification (column ``{design}_meets_spec``; a
    file without it: none), each as ``"xn=.., yn=..: reason"``."""
    col = f"{actuators}_meets_spec"
    if col not in df.columns:
        return []
    ok = np.array([str(v).strip().lower() in ("true", "1", "1.0") for v in df[col]])
    why = (df[f"{actuators}_spec_reason"] if f"{actuators}_spec_reason" in df.columns
           else [""] * len(df))
    return [f"{xn}={num[xn][k]:g}, {yn}={num[yn][k]:g}: "
            + " ".join(str(why[k] if str(why[k]) != "nan" else "").split())
            for k in np.nonzero(~ok)[0]]


def _limit_columns(df: Any, actuators: str, chans: tuple[str, ...]) -> dict[str, Any]:
    """The commands' limits a sweep of a vehicle records (optional columns
    ``{design}_{channel}_u_limit`` [deg] and ``_rate_limit`` [deg/s], ``inf``: none), one
    value per channel over the grid: ``u_limit`` (a mapping, read by
    :func:`_fixed_settings`) and ``rate_limit`` (as ``pid_kw``'s)."""
    out: dict[str, Any] = {}
    for key in ("u_limit", "rate_limit"):
        vals = {}
        for ch in chans:
            c = f"{actuators}_{ch}_{key}"
            if c not in df.columns:
                continue
            try:
                a = np.asarray(df[c], dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"schedule.{c}", "must be numbers") from None
            if np.any(np.isnan(a)) or np.any(a <= 0) or np.any(a != a[0]):
                raise InputError(f"schedule.{c}", "must be one number > 0 (inf: none) at "
                                 "every grid point")
            vals[ch] = float(a[0])
        if vals:
            out[key] = vals
    return out


def _structure(df: Any, actuators: str, chans: tuple[str, ...]) -> dict[str, str]:
    """``derivative_on`` and ``anti_windup`` of the designs (optional text columns
    ``{design}_{channel}_derivative_on`` / ``_anti_windup``): one for the whole grid."""
    out = {}
    for key in ("derivative_on", "anti_windup"):
        cols = [f"{actuators}_{ch}_{key}" for ch in chans
                if f"{actuators}_{ch}_{key}" in df.columns]
        vals = sorted({str(v).strip() for c in cols for v in df[c]})
        if len(vals) > 1:
            raise InputError(f"schedule.{actuators}_<channel>_{key}", "must be the same at "
                             "every grid point and for every channel (one controller "
                             "structure)", vals)
        if vals:
            out[key] = vals[0]
    return out


def _columns(df: Any, actuators: str, chans: tuple[str, ...], p: Path
             ) -> tuple[str, str, list[str]]:
    """The grid coordinates' names and the columns a schedule needs (all checked present)."""
    cols = list(df.columns)
    need = ["ix", "iy"]
    if len(cols) >= 4 and cols[:2] == ["ix", "iy"]:
        xn, yn = str(cols[2]), str(cols[3])
    else:
        xn, yn = "A1", "A2"
    for name in (xn, yn):  # they become C identifiers and strings in the generated code
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", name):
            raise InputError("--schedule", "grid coordinate names (third and fourth columns) "
                             "must be identifiers (letters, digits, _)", name)
    need += [*dict.fromkeys([xn, yn, "A1", "A2", "KA3"]), f"{actuators}_stable"]
    need += [f"{actuators}_{ch}_{k}" for ch in chans for k in _REQUIRED_GAINS]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError("--schedule", "missing column(s) " + ", ".join(missing)
                         + " (a schedule.csv of gpcpid sweep has ix, iy, the two grid "
                         "coordinates, both_stable and {design}_{channel}_{kp,ki,kd,tf})")
    if len(df) == 0:
        raise InputError("--schedule", "has no rows", str(p))
    return xn, yn, need


def _numbers(df: Any, need: list[str], actuators: str, chans: tuple[str, ...], p: Path
             ) -> dict[str, np.ndarray]:
    """The numeric columns (the needed ones and the optional gains), checked finite."""
    num = {}
    for c in need:
        if c == f"{actuators}_stable":
            continue
        v = np.asarray(df[c], dtype=object)
        try:
            a = np.array([float(x) for x in v], dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"schedule.{c}", "must be numbers", None) from None
        bad = np.nonzero(~np.isfinite(a))[0]
        if bad.size:
            raise InputError(f"schedule.{c}", f"must be finite at every grid point (row "
                             f"{int(bad[0]) + 2} of {p.name} is {v[bad[0]]!r})")
        num[c] = a
    for k in _OPTIONAL:
        for ch in chans:
            c = f"{actuators}_{ch}_{k}"
            if c in df.columns:
                a = np.asarray(df[c], dtype=float)
                if not np.all(np.isfinite(a)):
                    raise InputError(f"schedule.{c}", "must be finite at every grid point")
                num[c] = a
    return num


def _grid(num: Mapping[str, np.ndarray], rows: int, xn: str, yn: str
          ) -> tuple[np.ndarray, int, int, np.ndarray, np.ndarray]:
    """``(order, nx, ny, x, y)``: the rows in grid order (iy-major), the grid's size and its
    axes, checked complete, rectangular and strictly increasing."""
    ix, iy = num["ix"], num["iy"]
    if np.any(ix != np.round(ix)) or np.any(iy != np.round(iy)) or ix.min() < 0 or iy.min() < 0:
        raise InputError("schedule.ix/iy", "must be non-negative integers")
    nx, ny = int(ix.max()) + 1, int(iy.max()) + 1
    seen = np.zeros((ny, nx), dtype=int)
    np.add.at(seen, (iy.astype(int), ix.astype(int)), 1)
    if rows != nx * ny or np.any(seen != 1):
        raise InputError("schedule.ix/iy", f"must list every point of the {nx} x {ny} grid "
                         "exactly once")
    order = np.lexsort((ix, iy))  # iy-major

    def grid(c: str) -> np.ndarray:
        return num[c][order].reshape(ny, nx)

    X, Y = grid(xn), grid(yn)
    if np.any(X[0:1, :] != X) or np.any(Y[:, 0:1] != Y):
        raise InputError(f"schedule.{xn}/{yn}", "must form a rectangular grid (one value per "
                         "ix and one per iy)")
    xg, yg = X[0].copy(), Y[:, 0].copy()
    for g, name, idx in ((xg, xn, "ix"), (yg, yn, "iy")):
        if np.any(np.diff(g) <= 0):
            raise InputError(f"schedule.{name}", f"grid must be strictly increasing with {idx}",
                             [float(v) for v in g])
    return order, nx, ny, xg, yg


def _sample_time(p: Path, Ts: float | None) -> tuple[float, dict[str, Any]]:
    """The sample time (given, or the sweep's) and the sweep's definition (``sweep.json``
    beside the schedule; empty without one)."""
    definition: dict[str, Any] = {}
    sj = p.parent / "sweep.json"
    if sj.is_file():
        try:
            definition = json.loads(sj.read_text()).get("definition", {}) or {}
        except (OSError, ValueError):
            definition = {}
    ts_file = definition.get("Ts")
    if Ts is None:
        if ts_file is None:
            raise InputError("--ts", "unknown: no sweep.json beside the schedule; give the "
                             "sample time the sweep designed for")
        Ts = float(ts_file)
    Ts = check_positive("--ts", Ts)
    if ts_file is not None and float(ts_file) != Ts:
        raise InputError("--ts", f"must agree with the sweep's Ts = {ts_file} (sweep.json)", Ts)
    return Ts, definition


def _fixed_settings(num: Mapping[str, np.ndarray], chans: tuple[str, ...], limits: bool,
                    pid_kw: Mapping[str, Any] | None
                    ) -> tuple[dict[str, tuple[float, float]], dict[str, float], dict[str, Any]]:
    """The limits and rate limits of each channel and the other fixed PID settings."""
    # the sweep designs every point for RollPlant(A1, A2, KA3) with the default actuators
    plant = RollPlant(A1=float(num["A1"][0]), A2=float(num["A2"][0]), KA3=float(num["KA3"][0]))
    kw = dict(pid_kw or {})
    ulim = kw.pop("u_limit", {})  # a vehicle's actuators (schedule.csv), else the default's
    lim = {}
    for ch in chans:
        L = float(ulim.get(ch, plant.actuator(ch).limit)) if limits else math.inf
        lim[ch] = (-L, L)
    kw.pop("setpoint_weight", None)  # the default of the b table (above)
    rate = kw.pop("rate_limit", math.inf)
    rate_d = ({ch: float(rate.get(ch, math.inf)) for ch in chans} if isinstance(rate, Mapping)
              else {ch: float(rate) for ch in chans})
    if not limits:
        rate_d = dict.fromkeys(chans, math.inf)
    unknown = set(kw) - {"anti_windup", "tracking_time", "derivative_on", "setpoint_weight"}
    if unknown:
        raise InputError("pid_kw", "allowed keys: anti_windup, tracking_time, derivative_on, "
                         "setpoint_weight, rate_limit", sorted(unknown))
    return lim, rate_d, kw
