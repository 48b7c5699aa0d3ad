"""Python reference replay of a trace and the comparison of command sequences.

The reference is the project's own controller step (:func:`gpcpid.control.pid.pid_step` and
:func:`gpcpid.control.pid.pair_step`, compiled without floating-point contraction, i.e. strict IEEE
double), called per sample as the simulator kernel calls it (:mod:`gpcpid.sim.kernel`):
measurement -> measurement filter (when the PIDs' ``filter_tf > 0``, at rest at ``y0``) ->
controllers -> commands; an actuator not in use has command 0; pair mode when
both channels are in use and one has ``overflow > 0``; initial state: integral 0, derivative
filter 0, previous sample = the initial sensor reading ``y0`` (no derivative kick).

The kernel itself lets LLVM fuse multiply-adds (``fastmath={"contract"}``), so its commands can
differ from this strict replay (and from the generated C, compiled with
``-ffp-contract=off``) in the last bits: :func:`compare_commands` reports both the
sample-by-sample relative difference and the difference relative to the channel's command range.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import (
    measurement_filter_coefficients,
    measurement_filter_init,
    measurement_filter_step,
    shared_filter_tf,
)
from gpcpid.control.pid import (
    DiscretePid,
    pair_step,
    pair_update,
    pid_init_state,
    pid_step,
    pid_update,
)
from gpcpid.control.schedule import Schedule
from gpcpid.errors import InputError
from gpcpid.plant.roll import CHANNELS

__all__ = ["SETPOINT_COLUMNS", "compare_commands", "filtered_measurement", "initial_reading",
           "read_trace", "replay_controllers", "replay_schedule", "setpoint_inputs"]


#: the optional columns of a trace with the set-point path's outputs (``gpcpid fly``): the
#: reference the controllers see and the feedforward commands added before their limits
SETPOINT_COLUMNS = ("reference_seen", "ff_fin", "ff_thruster")


def read_trace(path: str | Path, columns: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Columns of a ``trace.csv`` (``t, reference, roll_measured`` and ``columns``; ``roll``,
    ``u_fin``, ``u_thruster``, ``u_thruster_command`` and the 2-DOF inputs of a ``gpcpid fly``
    trace, ``reference_seen``, ``ff_fin``, ``ff_thruster``, when present) as float arrays."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise InputError("--verify", "trace file not found", str(path))
    try:
        df = pd.read_csv(p)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as err:
        raise InputError("--verify", f"cannot read as CSV ({err.__class__.__name__})",
                         str(path)) from None
    need = ["t", "reference", "roll_measured", *columns]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError("--verify", "trace needs the column(s) " + ", ".join(missing), str(p))
    if len(df) == 0:
        raise InputError("--verify", "trace has no rows", str(p))
    out = {}
    for c in [*need, "roll", "u_fin", "u_thruster", "u_thruster_command", *SETPOINT_COLUMNS]:
        if c in df.columns and c not in out:
            try:
                out[c] = np.asarray(df[c], dtype=float)
            except (TypeError, ValueError):
                raise InputError("--verify", f"column {c} must be numbers", str(p)) from None
    return out


def initial_reading(trace: Mapping[str, np.ndarray]) -> float:
    """The sensor reading the controllers start from (their "previous sample"): the simulator
    uses the noise-free sensor state at ``t = 0``, which a trace does not record; for a run
    that starts at rest (every ``gpcpid simulate`` run) it equals the noise-free roll ``roll``
    of the first row. Without a ``roll`` column, the first ``roll_measured``. The replay
    harness makes the same choice."""
    if "roll" in trace:
        return float(trace["roll"][0])
    return float(trace["roll_measured"][0])


def _pair_primary(pids: Mapping[str, DiscretePid]) -> str | None:
    if len(pids) < 2:
        return None
    for ch in CHANNELS:
        if ch in pids and pids[ch].overflow > 0:
            return ch
    return None


def filtered_measurement(filter_tf: float, Ts: float, measured: np.ndarray, y0: float
                         ) -> np.ndarray:
    """What the PIDs act on: ``measured`` through the measurement filter of ``filter_tf``
    (:func:`gpcpid.control.measurement_filter.measurement_filter_step`, strict IEEE, started
    at rest at ``y0`` as the simulator starts it), or ``measured`` itself for no filter. The
    filter is linear and the PIDs do not feed back into it, so filtering the whole sequence
    first is the same as filtering sample by sample in the loop."""
    y = np.asarray(measured, dtype=float)
    if filter_tf <= 0.0:
        return y
    c = measurement_filter_coefficients(filter_tf, Ts)
    st = np.array(measurement_filter_init(c, y0))
    out = np.empty_like(y)
    for k in range(y.size):
        out[k], st = measurement_filter_step(c, st, float(y[k]))
    return out


def _replay_feedforward(pids: Mapping[str, DiscretePid], r: np.ndarray, y: np.ndarray,
                        y0: float, uff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`replay_controllers` with the feedforward commands ``uff`` (``(n, 2)``: fin,
    thruster), through the kernel's own scalar steps (:func:`gpcpid.control.pid.pid_update`,
    :func:`gpcpid.control.pid.pair_update`, strict IEEE)."""
    n = r.size
    u = {ch: np.zeros(n) for ch in CHANNELS}
    col = {"fin": 0, "thruster": 1}
    prm = {ch: tuple(float(v) for v in pid.params()) for ch, pid in pids.items()}
    st = {ch: tuple(float(v) for v in pid_init_state(float(r[0]), float(y0), pid.derivative_on))
          for ch, pid in pids.items()}
    prim = _pair_primary(pids)
    if prim is not None:
        sec = "thruster" if prim == "fin" else "fin"
        pa, pb, sa, sb = prm[prim], prm[sec], st[prim], st[sec]
        fa, fb = uff[:, col[prim]], uff[:, col[sec]]
        for k in range(n):
            out = pair_update(pa, *sa, pb, *sb, float(r[k]), float(y[k]), float(fa[k]),
                              float(fb[k]))
            u[prim][k], sa, u[sec][k], sb = out[0], out[1:6], out[6], out[7:12]
        return u["fin"], u["thruster"]
    for ch in pids:
        p, s, f = prm[ch], st[ch], uff[:, col[ch]]
        for k in range(n):
            out = pid_update(p, *s, float(r[k]), float(y[k]), float(f[k]))
            u[ch][k], s = out[0], out[1:]
    return u["fin"], u["thruster"]


def replay_controllers(pids: Mapping[str, DiscretePid], reference: np.ndarray,
                       measured: np.ndarray, y0: float, uff: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``(u_fin, u_thruster)`` of the controllers ``pids`` (as the simulator runs them: limits
    applied) over the samples ``reference[k], measured[k]``; ``uff`` the feedforward commands
    (``(n, 2)``, fin and thruster; :mod:`gpcpid.control.feedforward`) added to the commands
    before the limits (None: none)."""
    r = np.asarray(reference, dtype=float)
    tf = shared_filter_tf(pid.gains.filter_tf for pid in pids.values())
    Ts = next(iter(pids.values())).Ts
    y = filtered_measurement(tf, Ts, measured, y0)
    if uff is not None:
        return _replay_feedforward(pids, r, y, y0, np.asarray(uff, dtype=float))
    n = r.size
    u = {ch: np.zeros(n) for ch in CHANNELS}
    prm = {ch: pid.params() for ch, pid in pids.items()}
    st = {ch: pid_init_state(float(r[0]), float(y0), pid.derivative_on)
          for ch, pid in pids.items()}
    prim = _pair_primary(pids)
    if prim is not None:
        sec = "thruster" if prim == "fin" else "fin"
        pa, pb, sa, sb = prm[prim], prm[sec], st[prim], st[sec]
        ua, ub = u[prim], u[sec]
        for k in range(n):
            ua[k], ub[k], sa, sb = pair_step(pa, sa, pb, sb, r[k], y[k])
    else:
        for ch in pids:
            p, s, uc = prm[ch], st[ch], u[ch]
            for k in range(n):
                uc[k], s = pid_step(p, s, r[k], y[k])
    return u["fin"], u["thruster"]


def _schedule_step(schedule: Schedule, pids: Mapping[str, DiscretePid],
                   st: dict[str, tuple[float, ...]], r: float, y: float, ffk: np.ndarray
                   ) -> tuple[float, float]:
    """One sample of the scheduled controllers with the feedforward commands ``ffk`` (fin,
    thruster) through the kernel's scalar steps (:func:`gpcpid.control.pid.pid_update`,
    :func:`gpcpid.control.pid.pair_update`), as :mod:`gpcpid.sim.flight_kernel` calls them;
    ``st`` (the channels' states) is updated in place."""
    u = dict.fromkeys(CHANNELS, 0.0)
    col = {"fin": 0, "thruster": 1}
    prim = schedule.primary
    if prim is not None:
        sec = "thruster" if prim == "fin" else "fin"
        out = pair_update(tuple(float(v) for v in pids[prim].params()), *st[prim],
                          tuple(float(v) for v in pids[sec].params()), *st[sec], r, y,
                          float(ffk[col[prim]]), float(ffk[col[sec]]))
        u[prim], st[prim], u[sec], st[sec] = out[0], out[1:6], out[6], out[7:12]
    else:
        for ch in schedule.channels:
            out = pid_update(tuple(float(v) for v in pids[ch].params()), *st[ch], r, y,
                             float(ffk[col[ch]]))
            u[ch], st[ch] = out[0], out[1:]
    return u["fin"], u["thruster"]


def replay_schedule(schedule: Schedule, reference: np.ndarray, measured: np.ndarray,
                    sx: np.ndarray, sy: np.ndarray, y0: float, uff: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(u_fin, u_thruster)`` of the scheduled controller: at every sample the gains are
    interpolated at ``(sx[k], sy[k])`` (:meth:`Schedule.controllers_at`; a NaN holds the last
    valid value, initially the lower edge of the axis) and one controller step runs with the
    state carried over from the previous sample. A scheduled measurement filter
    (:attr:`Schedule.filter_scheduled`) runs with the coefficients of the ``Tf`` interpolated
    at that sample (:func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`),
    its states carried over, started at rest at ``y0`` with the first sample's coefficients.

    ``reference`` is what the controllers see (a ``gpcpid fly`` trace's ``reference_seen``:
    the set-point path runs upstream, :func:`gpcpid.flight.fly.flight_reference`); ``uff``
    (``(n, 2)``: fin, thruster) the feedforward commands added before the limits, through the
    kernel's scalar steps as :mod:`gpcpid.sim.flight_kernel` runs them (None: none, the
    array steps of before)."""
    r = np.asarray(reference, dtype=float)
    sched_filter = schedule.filter_scheduled
    y = (np.asarray(measured, dtype=float) if sched_filter else
         filtered_measurement(schedule.filter_tf, schedule.Ts, measured, y0))
    mf_state = np.zeros(2)
    n = r.size
    u = {ch: np.zeros(n) for ch in CHANNELS}
    lx, ly = float(schedule.x[0]), float(schedule.y[0])
    st: dict[str, Any] = {ch: pid_init_state(float(r[0]), float(y0), schedule.derivative_on)
                          for ch in schedule.channels}
    if uff is not None:
        uff = np.asarray(uff, dtype=float)
        st = {ch: tuple(float(v) for v in s) for ch, s in st.items()}
    prim = schedule.primary
    for k in range(n):
        vx, vy = float(sx[k]), float(sy[k])
        lx = lx if math.isnan(vx) else vx
        ly = ly if math.isnan(vy) else vy
        pids = schedule.controllers_at(lx, ly)
        yk = y[k]
        if sched_filter:
            c = measurement_filter_coefficients(schedule.filter_tf_at(lx, ly), schedule.Ts)
            if k == 0:
                mf_state = np.array(measurement_filter_init(c, y0))
            yk, mf_state = measurement_filter_step(c, mf_state, float(y[k]))
        if uff is not None:
            u["fin"][k], u["thruster"][k] = _schedule_step(schedule, pids, st, float(r[k]),
                                                           float(yk), uff[k])
        elif prim is not None:
            sec = "thruster" if prim == "fin" else "fin"
            (u[prim][k], u[sec][k], st[prim], st[sec]) = pair_step(
                pids[prim].params(), st[prim], pids[sec].params(), st[sec], r[k], yk)
        else:
            for ch in schedule.channels:
                u[ch][k], st[ch] = pid_step(pids[ch].params(), st[ch], r[k], yk)
    return u["fin"], u["thruster"]


def setpoint_inputs(trace: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray | None]:
    """The reference the controllers see and the feedforward commands (``(n, 2)``: fin,
    thruster; None without them) of a trace: its ``reference_seen`` (else ``reference``) and
    its ``ff_fin``, ``ff_thruster`` (a missing one 0)."""
    r = np.asarray(trace.get("reference_seen", trace["reference"]), dtype=float)
    if "ff_fin" not in trace and "ff_thruster" not in trace:
        return r, None
    zero = np.zeros(r.size)
    uff = np.column_stack([np.asarray(trace.get(f"ff_{ch}", zero), dtype=float)
                           for ch in CHANNELS])
    return r, uff


def compare_commands(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """Differences between two command sequences (finite samples of ``b``).

    Returns ``n``, ``exact`` (samples bit-equal), ``max_abs``, ``max_rel`` (sample by sample,
    ``|a - b| / |b|``; 0 where both are 0), ``max_rel_range`` (``|a - b| / max_k |b_k|``) and
    ``nonfinite_mismatch`` (samples where exactly one of the two is non-finite)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise InputError("replay", "command sequences differ in length", (a.size, b.size))
    fa, fb = np.isfinite(a), np.isfinite(b)
    ok = fa & fb
    d = np.abs(a[ok] - b[ok])
    mag = np.abs(b[ok])
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(d == 0, 0.0, d / mag)
    rng = float(mag.max()) if mag.size else 0.0
    return {"n": int(a.size), "exact": int(np.sum(a[ok] == b[ok])),
            "max_abs": float(d.max()) if d.size else 0.0,
            "max_rel": float(rel.max()) if rel.size else 0.0,
            "max_rel_range": (float(d.max()) / rng if d.size and rng > 0
                              else (0.0 if not d.size or d.max() == 0 else math.inf)),
            "nonfinite_mismatch": int(np.sum(fa != fb))}
