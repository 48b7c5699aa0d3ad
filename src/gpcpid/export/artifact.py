"""A generated autopilot (:class:`CExport`: the file texts, the design hash, the Python
reference of the same controller) and the parts both generators (one design, a gain schedule)
write alike: the header, the step's controller calls, the replay harness and the self test."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import measurement_filter_coefficients
from gpcpid.control.pid import DiscretePid
from gpcpid.control.schedule import Schedule
from gpcpid.errors import InputError
from gpcpid.export.feedforward_c import feedforward_signals
from gpcpid.export.literals import c_real, comment_block, double_array
from gpcpid.export.replay import (
    initial_reading,
    replay_controllers,
    replay_schedule,
    setpoint_inputs,
)
from gpcpid.export.templates import render, template
from gpcpid.plant.roll import CHANNELS
from gpcpid.version import VERSION

__all__ = ["FILES", "FORMAT", "MODES", "SELFTEST_SAMPLES", "CExport", "channel_starts",
           "channel_update",
           "design_hash", "filter_lines", "filter_parts", "filter_record", "header",
           "info_lines", "mode_of", "mode_text", "package_version",
           "params_lines", "pid_record", "replay_harness", "step_calls", "with_selftest"]

FILES = ("gpcpid_autopilot.h", "gpcpid_autopilot.c", "gpcpid_replay.c", "gpcpid_selftest.c")
SELFTEST_SAMPLES = 256
FORMAT = "gpcpid-c/1"
MODES = {"independent": 0, "pair-fin": 1, "pair-thruster": 2}


def package_version() -> str:
    """The installed package's version (the source tree's when not installed)."""
    try:
        return version("gpcpid")
    except Exception:  # pragma: no cover - not installed
        return VERSION


def _canon(obj: Any) -> Any:
    if isinstance(obj, float):
        return repr(obj)
    if isinstance(obj, Mapping):
        return {str(k): _canon(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    return obj


def design_hash(record: Mapping[str, Any]) -> str:
    """``sha256:`` of the canonical JSON of ``record`` (floats as round-trip strings)."""
    text = json.dumps(_canon(record), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def pid_record(pid: DiscretePid) -> dict[str, Any]:
    """One channel's parameters as they run (:meth:`DiscretePid.params`), by name."""
    p = pid.params()
    return {"kp": float(p[0]), "ki": float(p[1]), "kd": float(p[2]), "tf": float(p[3]),
            "Ts": float(p[4]), "b": float(p[5]), "u_min": float(p[6]), "u_max": float(p[7]),
            "anti_windup": pid.anti_windup, "tt": float(p[9]), "rate": float(p[10]),
            "derivative_on": pid.derivative_on, "post": float(p[12]),
            "overflow": float(p[13])}


def mode_of(channels: Sequence[str], overflow: Mapping[str, bool]) -> str:
    """``independent``, or ``pair-<primary>`` for two channels of which one overflows."""
    if len(channels) == 2:
        for ch in CHANNELS:
            if overflow.get(ch):
                return f"pair-{ch}"
    return "independent"


@dataclass(frozen=True, eq=False)
class CExport:
    """A generated autopilot: the file texts, its hash and what it was made from.

    ``controllers`` (one design) or ``schedule`` is set; :meth:`reference` replays a trace
    with the Python reference of the same controller."""

    files: dict[str, str]
    hash: str
    mode: str
    channels: tuple[str, ...]
    controllers: dict[str, DiscretePid] | None = None
    schedule: Schedule | None = None
    reference_model: Any = None
    info: dict[str, Any] = field(default_factory=dict)
    feedforward: Any = None

    @property
    def kind(self) -> str:
        return "schedule" if self.schedule is not None else "design"

    @property
    def trace_columns(self) -> tuple[str, ...]:
        """Columns the replay needs besides ``t, reference, roll_measured``."""
        return (self.schedule.x_name, self.schedule.y_name) if self.schedule else ()

    def reference(self, trace: Mapping[str, np.ndarray], y0: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``(u_fin, u_thruster)`` of the Python reference on a trace (see
        :mod:`gpcpid.export.replay`)."""
        y0 = initial_reading(trace) if y0 is None else float(y0)
        if self.schedule is not None:  # the set-point path of a flight runs upstream
            r_seen, uff = setpoint_inputs(trace)
            return replay_schedule(self.schedule, r_seen, trace["roll_measured"],
                                   trace[self.schedule.x_name], trace[self.schedule.y_name], y0,
                                   uff)
        assert self.controllers is not None
        r = np.asarray(trace["reference"], dtype=float)
        Ts = next(iter(self.controllers.values())).Ts
        if self.feedforward is not None:  # r_seen and u_ff, as the C computes them
            r, uff = feedforward_signals(self.feedforward, self.reference_model, r, Ts, y0)
            return replay_controllers(self.controllers, r, trace["roll_measured"], y0, uff)
        if self.reference_model is not None:  # what the controllers see, as the simulator
            r = self.reference_model.shape(r, Ts, y0)
        return replay_controllers(self.controllers, r, trace["roll_measured"], y0)


# ---------------------------------------------------------------------------------------
# the header's comment block


def params_lines(ch: str, rec: Mapping[str, Any] | None) -> list[str]:
    """The header's lines of one channel's parameters (``rec`` None: not used)."""
    if rec is None:
        return [f"{ch}: not used (command 0)"]
    return [f"{ch}: kp={rec['kp']!r} ki={rec['ki']!r} kd={rec['kd']!r} tf={rec['tf']!r}",
            f"    Ts={rec['Ts']!r} b={rec['b']!r} u_min={rec['u_min']!r} u_max={rec['u_max']!r}"
            f" rate={rec['rate']!r}",
            f"    anti_windup={rec['anti_windup']} tt={rec['tt']!r}"
            f" derivative_on={rec['derivative_on']} post={rec['post']!r}"
            f" overflow={rec['overflow']!r}"]


def mode_text(mode: str) -> str:
    """The header's sentence on the mode."""
    if mode == "independent":
        return "independent (each actuator in use has its own PID and its own integral)"
    prim = mode.split("-", 1)[1]
    sec = "thruster" if prim == "fin" else "fin"
    return (f"pair: one shared integral held by the {prim}; its saturation excess times "
            f"overflow goes to the {sec}, whose anti-windup feedback returns to the {prim}'s "
            "integral")


def info_lines(info: Mapping[str, Any]) -> list[str]:
    """The header's lines of the design settings ``info``."""
    return [f"  {k} = {v}" for k, v in info.items()]


def header(lines_top: list[str], interface: str) -> str:
    """``gpcpid_autopilot.h``: the comment ``lines_top``, the common types and the rendered
    ``interface`` (macros, state, entry points)."""
    return render("autopilot.h", comment=comment_block(lines_top), interface=interface)


# ---------------------------------------------------------------------------------------
# pieces of gpcpid_autopilot.c


def channel_starts(derivative_on_error: Mapping[str, int], r0: str = "r0") -> str:
    """The ``gpcpid_init`` lines starting each channel (both, used or not)."""
    derr = derivative_on_error
    return "\n".join(f"    channel_init(&s->{ch}, {int(derr.get(ch, 0))}, {r0}, y0);"
                     for ch in CHANNELS)


def step_calls(mode: str, channels: Sequence[str], pf: str, pt: str, r: str = "r",
               y: str = "y", ff: tuple[str, str] | None = None) -> str:
    """Statements computing u.fin / u.thruster from the params expressions ``pf`` / ``pt``,
    the reference the controllers see, ``r``, and the measurement they act on, ``y``;
    ``ff`` the fin's and the thruster's feedforward commands (None: no feedforward, the
    calls of before it existed)."""
    f = ("", "") if ff is None else (f", {ff[0]}", f", {ff[1]}")
    if mode == "pair-fin":
        return "\n".join([f"    pair_update({pf}, &s->fin, {pt}, &s->thruster, {r}, {y}"
                          f"{f[0]}{f[1]},", "                &u.fin, &u.thruster);"])
    if mode == "pair-thruster":
        return "\n".join([f"    pair_update({pt}, &s->thruster, {pf}, &s->fin, {r}, {y}"
                          f"{f[1]}{f[0]},", "                &u.thruster, &u.fin);"])
    out = []
    if "fin" in channels:
        out.append(f"    u.fin = pid_update({pf}, &s->fin, {r}, {y}{f[0]});")
    if "thruster" in channels:
        out.append(f"    u.thruster = pid_update({pt}, &s->thruster, {r}, {y}{f[1]});")
    return "\n".join(out)


def channel_update(mode: str, feedforward: bool = False) -> str:
    """The C of ``pid_update`` (independent channels) or ``pair_update`` (pair mode), with
    the feedforward arguments when ``feedforward`` (else the text of before they existed)."""
    if mode == "independent":
        if not feedforward:
            return render("pid_update.c", ff_note="", ff_parameter="", ff="(gpcpid_real)0")
        return render("pid_update.c", ff_note="; ff its feedforward command (added before "
                      "the limits)", ff_parameter=", gpcpid_real ff", ff="ff")
    if not feedforward:
        return render("pair_update.c", ff_note="", ff_parameters="", ffa="(gpcpid_real)0",
                      ffb="")
    return render("pair_update.c",
                  ff_note="\n * ffa, ffb: the primary's and the secondary's feedforward "
                  "commands, added before the\n * limits (the secondary's after the overflow: "
                  "(w_a - u_a) overflow + ffb).",
                  ff_parameters=" gpcpid_real ffa, gpcpid_real ffb,\n                       ",
                  ffa="ffa", ffb=" + ffb")


# ---------------------------------------------------------------------------------------
# the measurement filter (gpcpid.control.measurement_filter), shared by both generators


def filter_record(filter_tf: float, Ts: float) -> dict[str, Any] | None:
    """The canonical record of the measurement filter that runs (None without one: the
    record, hence the hash, of a loop without a filter is that of before the filter
    existed)."""
    if filter_tf <= 0.0:
        return None
    c = measurement_filter_coefficients(filter_tf, Ts)
    return {"filter_tf": float(filter_tf),
            "coefficients": dict(zip(("b0", "b1", "b2", "a1", "a2"),
                                     (float(v) for v in c), strict=True))}


def filter_parts(rec: Mapping[str, Any] | None) -> dict[str, str]:
    """The template values of the measurement filter (all empty without one)."""
    if rec is None:
        return dict.fromkeys(("measurement_filter_macro", "measurement_filter_state",
                              "measurement_filter", "measurement_filter_start",
                              "measurement_filter_call"), "")
    c = rec["coefficients"]
    text = render("measurement_filter.c", filter_tf=repr(rec["filter_tf"]),
                  **{k: c_real(v) for k, v in c.items()})
    return {"measurement_filter_macro": template("measurement_filter_macro.h"),
            "measurement_filter_state": template("measurement_filter_state.h"),
            "measurement_filter": "\n\n" + text,
            "measurement_filter_start": template("measurement_filter_start.c"),
            "measurement_filter_call": template("measurement_filter_call.c")}


def filter_lines(rec: Mapping[str, Any] | None) -> list[str]:
    """The header comment's paragraph on the measurement filter (none without one)."""
    if rec is None:
        return []
    c = rec["coefficients"]
    return ["Measurement filter (gpcpid.control.measurement_filter): the PIDs act on",
            f"  y_f = F(y), F(s) = 1/(1 + s Tf + (s Tf)^2/2), Tf = {rec['filter_tf']!r} s, "
            "Tustin at Ts:",
            f"  b0={c['b0']!r} b1={c['b1']!r} b2={c['b2']!r}",
            f"  a1={c['a1']!r} a2={c['a2']!r}",
            "  (started at rest at the sensor reading y0; the reference is not filtered).", ""]


# ---------------------------------------------------------------------------------------
# the replay harness and the self test


def _setpoint_parts(ff_step_call: str | None) -> dict[str, str]:
    """The harness's reading of the optional set-point columns of a ``gpcpid fly`` trace
    (``reference_seen``, ``ff_fin``, ``ff_thruster``; by header name) and its step call with
    the feedforward, ``ff_step_call`` (None: the harness of before, without them)."""
    if ff_step_call is None:
        return dict.fromkeys(("setpoint_declarations", "setpoint_lookups", "setpoint_reads"),
                             "")
    names = ("reference_seen", "ff_fin", "ff_thruster")
    return {
        "setpoint_declarations": "".join(f"    int c_{n};\n" for n in names)
        + "    double ff0 = 0.0;\n    double ff1 = 0.0;\n",
        "setpoint_lookups": "".join(f'    c_{n} = find_col(fields, nf, "{n}");\n'
                                    for n in names),
        "setpoint_reads": ("        if (c_reference_seen >= 0) { /* what the PIDs see */\n"
                           "            r = num(fields[c_reference_seen], &ok);\n"
                           "        }\n"
                           "        ff0 = c_ff_fin >= 0 ? num(fields[c_ff_fin], &ok) : 0.0;\n"
                           "        ff1 = c_ff_thruster >= 0 ? num(fields[c_ff_thruster], &ok)"
                           " : 0.0;\n")}


def replay_harness(step_call: str, sched_cols: Sequence[str],
                   ff_step_call: str | None = None) -> str:
    """``gpcpid_replay.c``, calling the autopilot with ``step_call``; ``sched_cols`` the trace
    columns of the scheduling variables (s0, s1, ...); ``ff_step_call`` the call with the
    feedforward commands ``ff0``, ``ff1`` (fin, thruster), made when the trace has an
    ``ff_fin`` or ``ff_thruster`` column (the reference ``r`` is then the trace's
    ``reference_seen`` when it has one; None: neither is read)."""
    n = range(len(sched_cols))
    call = (step_call if ff_step_call is None else
            f"(c_ff_fin >= 0 || c_ff_thruster >= 0)\n            ? {ff_step_call}\n"
            f"            : {step_call}")
    return render(
        "replay.c", step_call=call,
        column_declarations="".join(f"    int c_s{i};\n" for i in n),
        value_declarations="".join(f"    double s{i} = 0.0;\n" for i in n),
        column_lookups="".join(
            f'    c_s{i} = find_col(fields, nf, "{name}");\n'
            f'    if (c_s{i} < 0) {{\n'
            f'        return fail("input has no column ", "{name}");\n'
            f'    }}\n' for i, name in enumerate(sched_cols)),
        value_reads="".join(f"        s{i} = num(fields[c_s{i}], &ok);\n" for i in n),
        **_setpoint_parts(ff_step_call))


def _selftest_inputs(Ts: float, schedule: Schedule | None) -> dict[str, np.ndarray]:
    """The self test's inputs: reference steps, a measurement with slow and fast parts, and
    for a schedule both scheduling variables swept from below to above the grid."""
    k = np.arange(SELFTEST_SAMPLES, dtype=float)
    tr = {"t": k * Ts,
          "reference": np.where(k >= 10, 10.0, 0.0) - np.where(k >= 140, 25.0, 0.0),
          "roll_measured": 8.0 * np.sin(0.05 * k) + 0.5 * np.sin(1.3 * k)}
    if schedule is not None:
        for name, g in ((schedule.x_name, schedule.x), (schedule.y_name, schedule.y)):
            span = float(g[-1] - g[0]) or 1.0
            tr[name] = np.linspace(g[0] - 0.25 * span, g[-1] + 0.25 * span, k.size)
        # feedforward commands (gpcpid_step_ff), large enough to reach the limits at times
        tr["ff_fin"] = 6.0 * np.sin(0.031 * k)
        tr["ff_thruster"] = 2.0 * np.cos(0.047 * k)
    return tr


def _selftest_c(export: CExport, Ts: float) -> str:
    tr = _selftest_inputs(Ts, export.schedule)
    y0 = float(tr["roll_measured"][0])
    uf, ut = export.reference(tr, y0)
    if not (np.all(np.isfinite(uf)) and np.all(np.isfinite(ut))):
        raise InputError("export", "the controller's self-test commands are not finite")
    sched = export.schedule
    arrays = [("st_r", tr["reference"]), ("st_y", tr["roll_measured"])]
    call = "gpcpid_step(&s, (gpcpid_real)st_r[k], (gpcpid_real)st_y[k])"
    if sched is not None:  # a schedule's self test runs gpcpid_step_ff (gpcpid_step = ff 0)
        arrays += [("st_sx", tr[sched.x_name]), ("st_sy", tr[sched.y_name]),
                   ("st_ff_fin", tr["ff_fin"]), ("st_ff_thruster", tr["ff_thruster"])]
        call = ("gpcpid_step_ff(&s, (gpcpid_real)st_r[k], (gpcpid_real)st_y[k],\n"
                "                           (gpcpid_real)st_ff_fin[k], "
                "(gpcpid_real)st_ff_thruster[k],\n"
                "                           (gpcpid_real)st_sx[k], (gpcpid_real)st_sy[k])")
    arrays += [("st_fin", uf), ("st_thruster", ut)]
    return render(
        "selftest.c", hash=export.hash, samples=str(SELFTEST_SAMPLES),
        tables="\n".join(double_array(name, v, "GPCPID_SELFTEST_N") for name, v in arrays),
        step_call=call)


def with_selftest(export: CExport, Ts: float) -> CExport:
    """``export`` with its ``gpcpid_selftest.c``: the commands its Python reference gives on
    the built-in inputs."""
    files = dict(export.files)
    files[FILES[3]] = _selftest_c(export, Ts)
    return dataclasses.replace(export, files=files)
