"""A trajectory: the flight condition (dynamic pressure, speed, altitude) as a time history.

:class:`Trajectory` holds the rows ``t [s], qbar [Pa], speed [m/s]`` and, when known,
``altitude [m]`` (the Mach number is then computed from the atmosphere's speed of sound) and any
further columns of its file; between rows the condition is interpolated linearly in time
(:meth:`Trajectory.at`). A trajectory comes from

* a CSV file (:func:`read_trajectory`): a header row with ``t, qbar, speed`` or ``t, altitude,
  speed`` (``qbar`` then from :func:`gpcpid.plant.atmosphere.dynamic_pressure`; both given: they
  must agree within :data:`~gpcpid.defaults.TRAJECTORY_QBAR_TOLERANCE`), in any order, optional
  further columns kept; blank lines and lines starting with ``#`` are skipped;
* a point-mass profile (:func:`generate_trajectory`, ``gpcpid trajectory``): flat earth,
  constant gravity ``g0``, constant flight-path angle ``gamma`` (the guidance holds it; lift is
  whatever that takes), constant ballistic coefficient ``beta = m / (C_D S)`` [kg/m^2] and
  thrust per unit mass ``a_T`` [m/s^2]::

      dV/dt = a_T - qbar / beta - g0 sin(gamma),   dh/dt = V sin(gamma),
      qbar = rho(h) V^2 / 2

  integrated by :func:`scipy.integrate.solve_ivp` (DOP853, ``rtol = 1e-10``) in the ICAO 1993
  atmosphere (:mod:`gpcpid.plant.atmosphere`), written at ``t = k dt`` and at the stop (the
  final altitude or the duration, whichever comes first).

Every bad input raises :class:`~gpcpid.errors.InputError` naming the field (for a file: the
column and the line).
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from gpcpid.defaults import (
    DEFAULT_TRAJECTORY_BETA,
    DEFAULT_TRAJECTORY_DT,
    DEFAULT_TRAJECTORY_GAMMA,
    DEFAULT_TRAJECTORY_H0,
    DEFAULT_TRAJECTORY_MAX_DURATION,
    DEFAULT_TRAJECTORY_PROFILE,
    DEFAULT_TRAJECTORY_THRUST_ACCEL,
    DEFAULT_TRAJECTORY_V0,
    MAX_TRAJECTORY_ROWS,
    TRAJECTORY_QBAR_TOLERANCE,
)
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.files.modes import public_mode
from gpcpid.plant.atmosphere import ALTITUDE_RANGE, dynamic_pressure, speed_of_sound
from gpcpid.resources import MAX_TABLE_BYTES

__all__ = ["COLUMNS", "G0", "PROFILES", "Trajectory", "generate_trajectory", "read_trajectory",
           "trajectory_columns", "write_trajectory"]

G0 = 9.80665
"""Standard gravity [m/s^2] (constant: flat earth)."""
PROFILES = ("descent", "ascent", "glide")
"""The point-mass profiles of :func:`generate_trajectory`."""
COLUMNS = ("t", "qbar", "speed", "altitude", "mach")
"""The columns :func:`write_trajectory` writes first (``altitude`` and ``mach`` when known)."""
GLIDE_MAX_DEG = 15.0
"""Steepest flight-path angle [deg] of a glide."""
_RTOL, _ATOL_V, _ATOL_H = 1e-10, 1e-9, 1e-7
_T_SLACK = 1e-9  # a time this much (relative) past the last row is the last row


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The flight condition at the times ``t`` (module docstring).

    Attributes
    ----------
    t : numpy.ndarray
        Times [s], strictly increasing from exactly 0.
    qbar : numpy.ndarray
        Dynamic pressure [Pa], ``>= 0``.
    speed : numpy.ndarray
        Airspeed [m/s], ``> 0``.
    altitude : numpy.ndarray or None
        Geometric altitude [m] (within the atmosphere's range), None when not known.
    source : str
        Where it comes from (a file's path, ``"descent(h0=..., ...)"``).
    extra : mapping of str to numpy.ndarray
        Further columns of the file (numbers, or text where a column is not numeric), kept and
        written back, not interpolated (read-only).

    Equality is identity (the arrays make value equality ambiguous).
    mach : numpy.ndarray or None
        ``speed / a(altitude)`` (computed; None without altitude).
    """

    t: np.ndarray
    qbar: np.ndarray
    speed: np.ndarray
    altitude: np.ndarray | None = None
    source: str = "custom"
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    mach: np.ndarray | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        t = _frozen(np.atleast_1d(np.asarray(self.t, dtype=float)))
        n = t.size
        if t.ndim != 1 or n < 1 or n > MAX_TRAJECTORY_ROWS:
            raise InputError("t", f"must be 1 to {MAX_TRAJECTORY_ROWS} times", t.shape)
        if not np.all(np.isfinite(t)) or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise InputError("t", "must be finite times [s] strictly increasing from exactly 0")
        arrays = {"t": t}
        for name, lo, strict in (("qbar", 0.0, False), ("speed", 0.0, True)):
            a = _frozen(np.atleast_1d(np.asarray(getattr(self, name), dtype=float)))
            ok = np.isfinite(a) & ((a > lo) if strict else (a >= lo))
            if a.shape != t.shape or not np.all(ok):
                raise InputError(name, f"must be {n} finite numbers {'>' if strict else '>='} "
                                 f"{lo:g} (one per time)")
            arrays[name] = a
        mach = None
        if self.altitude is not None:
            h = _frozen(np.atleast_1d(np.asarray(self.altitude, dtype=float)))
            if h.shape != t.shape:
                raise InputError("altitude", f"must be {n} altitudes [m] (one per time)")
            mach = _frozen(arrays["speed"] / speed_of_sound(h))
            arrays["altitude"] = h
        for name, a in arrays.items():
            object.__setattr__(self, name, a)
        object.__setattr__(self, "mach", mach)
        extra = {}
        for name, col in dict(self.extra).items():
            c = np.array(col)
            if c.shape != t.shape:
                raise InputError(f"extra.{name}", f"must have {n} values (one per time)")
            c.setflags(write=False)
            extra[str(name)] = c
        object.__setattr__(self, "extra", MappingProxyType(extra))
        if not isinstance(self.source, str):
            raise InputError("source", "must be a string", type(self.source).__name__)

    @property
    def duration(self) -> float:
        """The last row's time [s]."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return int(self.t.size)

    def at(self, times: Any, *, hold: bool = False
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(qbar, speed, altitude or None)`` at ``times`` [s], linearly interpolated between
        rows. A time before 0 is refused; one after the last row is refused unless ``hold``
        (the last row's condition then holds)."""
        x = np.asarray(times, dtype=float)
        if not np.all(np.isfinite(x)) or np.any(x < 0.0):
            raise InputError("times", "must be finite times >= 0 [s] (the trajectory starts "
                             "at t = 0)")
        end = self.duration
        if not hold and x.size and float(np.max(x)) > end + _T_SLACK * max(1.0, end):
            raise InputError("times", f"must end by the trajectory's last row, t = {end:g} s "
                             "(or hold its last condition: hold=True)", float(np.max(x)))
        xc = np.minimum(x, end)
        h = None if self.altitude is None else np.interp(xc, self.t, self.altitude)
        return np.interp(xc, self.t, self.qbar), np.interp(xc, self.t, self.speed), h

    def sample(self, Ts: float, n: int, *, hold: bool = False
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`at` the sample times ``t = k Ts``, ``k = 0 .. n-1``."""
        Ts = check_positive("Ts", Ts)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError("n", "must be an integer >= 1 (samples)", n)
        return self.at(np.arange(int(n)) * Ts, hold=hold)


# ----------------------------------------------------------------------------- files
def trajectory_columns(traj: Trajectory) -> dict[str, np.ndarray]:
    """The columns :func:`write_trajectory` writes, in order: :data:`COLUMNS` (``altitude`` and
    ``mach`` only when the altitude is known), then the extra columns."""
    cols: dict[str, np.ndarray] = {"t": traj.t, "qbar": traj.qbar, "speed": traj.speed}
    if traj.altitude is not None and traj.mach is not None:
        cols["altitude"] = traj.altitude
        cols["mach"] = traj.mach
    for name, c in traj.extra.items():
        if name not in cols:
            cols[name] = c
    return cols


def _cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def write_trajectory(traj: Trajectory, path: str | os.PathLike[str]) -> Path:
    """Write ``traj`` as CSV (:func:`trajectory_columns`, full float precision) to ``path``
    atomically (a temporary file beside it, renamed over it; the umask's normal mode). The
    parent directory must exist. Returns the path."""
    p = Path(path)
    cols = trajectory_columns(traj)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(list(cols))
            arrays = list(cols.values())
            for i in range(len(traj)):
                w.writerow([_cell(a[i]) for a in arrays])
        public_mode(tmp, directory=False)  # mkstemp's 0600 would survive the rename
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


_ALLOWED = {"t": "a time [s]", "qbar": "a finite number >= 0 [Pa]",
            "speed": "a finite number > 0 [m/s]",
            "altitude": f"an altitude within {ALTITUDE_RANGE[0]:g} .. {ALTITUDE_RANGE[1]:g} m "
                        "(the ICAO 1993 atmosphere)",
            "mach": "a finite number > 0"}


def _read_rows(path: Path, field: str) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The header and the data rows ``(line number, cells)`` of a CSV file."""
    try:
        size = path.stat().st_size
        if size > MAX_TABLE_BYTES:
            raise InputError(field, f"must be a CSV file of at most {MAX_TABLE_BYTES} bytes",
                             f"{size} bytes")
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(field, "must be an existing CSV file (not found)", str(path)) from None
    except IsADirectoryError:
        raise InputError(field, "must be a CSV file (it is a directory)", str(path)) from None
    except UnicodeDecodeError:
        raise InputError(field, "must be a UTF-8 text CSV file", str(path)) from None
    except OSError as e:
        raise InputError(field, f"cannot read the file ({e.strerror})", str(path)) from None
    lines = [(i, s) for i, s in enumerate(text.splitlines(), 1)
             if s.strip() and not s.lstrip().startswith("#")]
    if not lines:
        raise InputError(field, "is empty: needs a header row (t,qbar,speed or "
                         "t,altitude,speed) and at least one data row", str(path))
    header = [c.strip() for c in next(csv.reader([lines[0][1]]))]
    rows = [(i, [c.strip() for c in r]) for i, s in lines[1:] for r in csv.reader([s])]
    if len(rows) > MAX_TRAJECTORY_ROWS:
        raise InputError(field, f"must have at most {MAX_TRAJECTORY_ROWS} data rows",
                         len(rows))
    return header, rows


def _check_header(header: list[str], field: str) -> None:
    seen: set[str] = set()
    for k, name in enumerate(header, 1):
        if not name:
            raise InputError(f"{field}.header", f"column {k} has no name (the header row "
                             "names every column)")
        if name in seen:
            raise InputError(f"{field}.header", "names each column once", name)
        seen.add(name)
    missing = [c for c in ("t", "speed") if c not in seen]
    if missing or not ({"qbar", "altitude"} & seen):
        need = missing + ([] if {"qbar", "altitude"} & seen else ["qbar or altitude"])
        raise InputError(f"{field}.header", "must name the columns t, qbar, speed (or t, "
                         f"altitude, speed); missing: {', '.join(need)}", ",".join(header))


def _numbers(col: str, cells: list[tuple[int, str]], field: str) -> np.ndarray:
    out = np.empty(len(cells))
    for k, (line, s) in enumerate(cells):
        try:
            v = float(s)
        except ValueError:
            v = math.nan
        out[k] = v
        ok = math.isfinite(v)
        if col in ("qbar",):
            ok = ok and v >= 0.0
        elif col in ("speed", "mach"):
            ok = ok and v > 0.0
        elif col == "altitude":
            ok = ok and ALTITUDE_RANGE[0] <= v <= ALTITUDE_RANGE[1]
        if not ok:
            raise InputError(f"{field}.{col}", f"line {line}: must be {_ALLOWED[col]}", s)
    return out


def _times(t: np.ndarray, lines: list[int], field: str) -> None:
    if t[0] != 0.0:
        raise InputError(f"{field}.t", f"line {lines[0]}: the first time must be exactly 0 [s]",
                         float(t[0]))
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(f"{field}.t", f"line {lines[k]}: times must increase strictly (after "
                         f"{t[k - 1]!r} s)", float(t[k]))


def read_trajectory(path: str | os.PathLike[str], *, field: str = "trajectory") -> Trajectory:
    """Read a trajectory CSV file (module docstring); ``field`` names it in the errors (the
    CLI passes its flag). Columns other than ``t, qbar, speed, altitude, mach`` are kept as
    :attr:`Trajectory.extra` (numbers where every cell is one, else text). A ``mach`` column is
    checked against the atmosphere within the same tolerance as ``qbar`` when the altitude is
    given, and kept as an extra column when it is not."""
    p = Path(os.fspath(path))
    header, rows = _read_rows(p, field)
    _check_header(header, field)
    if not rows:
        raise InputError(field, "must have at least one data row below the header", str(p))
    for line, cells in rows:
        if len(cells) != len(header):
            raise InputError(f"{field}.row", f"line {line}: must have {len(header)} cells "
                             f"(one per header column: {','.join(header)})", len(cells))
    lines = [line for line, _ in rows]
    raw = {name: [(line, cells[k]) for line, cells in rows] for k, name in enumerate(header)}
    cols = {name: _numbers(name, raw[name], field)
            for name in ("t", "qbar", "speed", "altitude", "mach") if name in raw}
    _times(cols["t"], lines, field)
    qbar, speed, h = cols.get("qbar"), cols["speed"], cols.get("altitude")
    if h is not None:
        q_atm = dynamic_pressure(h, speed, field=f"{field}.altitude")
        if qbar is None:
            qbar = q_atm
        else:
            _consistent("qbar", qbar, q_atm, lines, field)
        if "mach" in cols:
            _consistent("mach", cols["mach"], speed / speed_of_sound(h), lines, field)
    extra: dict[str, np.ndarray] = {}
    for name in header:
        if name in ("t", "qbar", "speed", "altitude") or (name == "mach" and h is not None):
            continue
        cells = [s for _, s in raw[name]]
        try:
            extra[name] = np.array([float(s) for s in cells])
        except ValueError:
            extra[name] = np.array(cells, dtype=object)
    return Trajectory(t=cols["t"], qbar=qbar, speed=speed, altitude=h, source=str(p),
                      extra=extra)


def _consistent(name: str, given: np.ndarray, atm: np.ndarray, lines: list[int],
                field: str) -> None:
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(given - atm) / np.maximum(np.abs(atm), 1e-300)
    bad = np.flatnonzero(~(rel <= TRAJECTORY_QBAR_TOLERANCE))
    if bad.size:
        k = int(bad[0])
        what = "rho(altitude) speed^2 / 2" if name == "qbar" else "speed / a(altitude)"
        raise InputError(f"{field}.{name}", f"line {lines[k]}: must agree with the ICAO 1993 "
                         f"atmosphere's {what} = {atm[k]:.6g} within "
                         f"{100 * TRAJECTORY_QBAR_TOLERANCE:g} % (or give only one of qbar "
                         "and altitude)", float(given[k]))


# ----------------------------------------------------------------------------- generator
def _profile_args(profile: str, h0: float, v0: float, gamma: float | None, beta: float,
                  thrust_accel: float, h_end: float | None, duration: float | None,
                  dt: float) -> dict[str, Any]:
    if not isinstance(profile, str) or profile not in PROFILES:
        raise InputError("profile", f"must be one of {', '.join(PROFILES)}", profile)
    lo, hi = ALTITUDE_RANGE
    h0 = check_finite("h0", h0)
    if not lo <= h0 <= hi:
        raise InputError("h0", f"must be within {lo:g} .. {hi:g} m (the ICAO 1993 atmosphere)",
                         h0)
    v0 = check_positive("v0", v0)
    g = DEFAULT_TRAJECTORY_GAMMA[profile] if gamma is None else check_finite("gamma", gamma)
    if profile == "descent" and not -90.0 <= g < 0.0:
        raise InputError("gamma", "a descent needs a flight-path angle in [-90, 0) deg", g)
    if profile == "glide" and not -GLIDE_MAX_DEG <= g < 0.0:
        raise InputError("gamma", f"a glide needs a shallow flight-path angle in "
                         f"[-{GLIDE_MAX_DEG:g}, 0) deg (steeper: --profile descent)", g)
    if profile == "ascent" and not 0.0 < g <= 90.0:
        raise InputError("gamma", "an ascent needs a flight-path angle in (0, 90] deg", g)
    b = check_positive("beta", beta) if not (isinstance(beta, float) and beta == math.inf) \
        else math.inf
    a_t = check_nonneg("thrust_accel", thrust_accel)
    if profile == "glide" and a_t != 0.0:
        raise InputError("thrust_accel", "must be 0 for a glide (unpowered; with thrust: "
                         "--profile descent or ascent)", a_t)
    if h_end is None and profile != "ascent":
        h_end = max(0.0, lo) if h0 > 0.0 else None
    if h_end is not None:
        h_end = check_finite("h_end", h_end)
        if not lo <= h_end <= hi:
            raise InputError("h_end", f"must be within {lo:g} .. {hi:g} m", h_end)
        if (profile == "ascent") != (h_end > h0):
            raise InputError("h_end", f"must be {'above' if profile == 'ascent' else 'below'} "
                             f"h0 = {h0:g} m for {'an' if profile == 'ascent' else 'a'} "
                             f"{profile}", h_end)
    dur = DEFAULT_TRAJECTORY_MAX_DURATION if duration is None else check_positive("duration",
                                                                                  duration)
    if dur > DEFAULT_TRAJECTORY_MAX_DURATION:
        raise InputError("duration", f"must be at most {DEFAULT_TRAJECTORY_MAX_DURATION:g} s",
                         dur)
    dt = check_positive("dt", dt)
    if dur / dt > MAX_TRAJECTORY_ROWS:
        raise InputError("dt", f"gives more than {MAX_TRAJECTORY_ROWS} rows over {dur:g} s",
                         dt)
    return {"profile": profile, "h0": h0, "v0": v0, "gamma": g, "beta": b, "thrust_accel": a_t,
            "h_end": h_end, "duration": dur, "dt": dt}


def generate_trajectory(profile: str = DEFAULT_TRAJECTORY_PROFILE, *,
                        h0: float = DEFAULT_TRAJECTORY_H0, v0: float = DEFAULT_TRAJECTORY_V0,
                        gamma: float | None = None, beta: float = DEFAULT_TRAJECTORY_BETA,
                        thrust_accel: float = DEFAULT_TRAJECTORY_THRUST_ACCEL,
                        h_end: float | None = None, duration: float | None = None,
                        dt: float = DEFAULT_TRAJECTORY_DT) -> Trajectory:
    """A point-mass trajectory (module docstring's equations).

    Parameters
    ----------
    profile : {"descent", "ascent", "glide"}
        ``descent``: a guided dive, ``gamma`` in ``[-90, 0)`` deg, thrust allowed; ``ascent``:
        ``gamma`` in ``(0, 90]`` deg, normally with thrust; ``glide``: unpowered, shallow
        ``gamma`` in ``[-15, 0)`` deg, lift balancing the normal part of gravity (the speed
        tends to the equilibrium ``qbar = -beta g0 sin(gamma)``).
    h0, v0 : float
        Initial altitude [m] and speed [m/s].
    gamma : float, optional
        Flight-path angle [deg], held constant (default per profile,
        :data:`~gpcpid.defaults.DEFAULT_TRAJECTORY_GAMMA`).
    beta : float
        Ballistic coefficient ``m / (C_D S)`` [kg/m^2]; ``inf``: no drag.
    thrust_accel : float
        Thrust per unit mass [m/s^2] along the velocity, ``>= 0``.
    h_end : float, optional
        Final altitude [m]: the flight stops on reaching it (default: the ground, 0 m, for a
        descent or glide; none for an ascent).
    duration : float, optional
        Longest flight [s] (default and at most
        :data:`~gpcpid.defaults.DEFAULT_TRAJECTORY_MAX_DURATION`).
    dt : float
        Row spacing [s]; the last row is at the stop time.

    Returns
    -------
    Trajectory
        With altitude (so Mach). A flight that stalls (speed to 0) or leaves the atmosphere
        model before its stop is refused (:class:`~gpcpid.errors.InputError`).
    """
    from scipy.integrate import solve_ivp  # heavy: scipy, only for the integration

    a = _profile_args(profile, h0, v0, gamma, beta, thrust_accel, h_end, duration, dt)
    sg = math.sin(math.radians(a["gamma"]))
    inv_beta = 0.0 if math.isinf(a["beta"]) else 1.0 / a["beta"]
    lo, hi = ALTITUDE_RANGE

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        v, h = y[0], min(max(y[1], lo), hi)
        q = float(dynamic_pressure(h, v)) if inv_beta else 0.0
        return np.array([a["thrust_accel"] - q * inv_beta - G0 * sg, v * sg])

    def stall(_t: float, y: np.ndarray) -> float:
        return y[0] - 1e-3 * a["v0"]

    def leave(_t: float, y: np.ndarray) -> float:
        return min(y[1] - lo, hi - y[1])

    events: list[Any] = [stall, leave]
    if a["h_end"] is not None:
        events.append(lambda _t, y: y[1] - a["h_end"])
    for ev in events:
        ev.terminal = True
    sol = solve_ivp(rhs, (0.0, a["duration"]), [a["v0"], a["h0"]], method="DOP853",
                    rtol=_RTOL, atol=[_ATOL_V, _ATOL_H], events=events,
                    dense_output=True)
    if sol.status < 0:
        raise InputError("profile", f"the integration failed ({sol.message})", a["profile"])
    t_stop = float(sol.t[-1])
    if sol.t_events[0].size:
        raise InputError("thrust_accel" if a["profile"] == "ascent" else "v0",
                         f"the {a['profile']} stalls (speed to 0) at t = {t_stop:.4g} s before "
                         "its stop: more thrust, a shallower angle or a lower --h-end",
                         a["thrust_accel"] if a["profile"] == "ascent" else a["v0"])
    if sol.t_events[1].size:
        raise InputError("duration", f"the {a['profile']} leaves the ICAO 1993 atmosphere "
                         f"({lo:g} .. {hi:g} m) at t = {t_stop:.4g} s: give --h-end within it "
                         "or a shorter --duration", a["duration"])
    n = math.floor(t_stop / a["dt"] * (1 + 1e-12))
    t = np.arange(n + 1) * a["dt"]
    t = t[t < t_stop - 1e-9 * max(1.0, t_stop)]
    t = np.append(t, t_stop)
    y = sol.sol(t)
    y[:, 0] = [a["v0"], a["h0"]]
    y[:, -1] = sol.y[:, -1]
    if a["h_end"] is not None and sol.t_events[2].size:
        y[1, -1] = a["h_end"]
    v, h = y[0], y[1]
    src = (f"{a['profile']}(h0={a['h0']:g} m, v0={a['v0']:g} m/s, gamma={a['gamma']:g} deg, "
           f"beta={a['beta']:g} kg/m^2, thrust_accel={a['thrust_accel']:g} m/s^2, "
           f"h_end={'none' if a['h_end'] is None else format(a['h_end'], 'g')}, "
           f"duration<={a['duration']:g} s, dt={a['dt']:g} s)")
    return Trajectory(t=t, qbar=dynamic_pressure(h, v), speed=v, altitude=h, source=src)
