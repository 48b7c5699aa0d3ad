"""C99 generator of the roll autopilot, and compilation / running of its replay harness.

Three files go to the output folder (every ``.c`` in it compiles together,
``cc -std=c99 ... DIR/*.c -lm -o replay``):

``gpcpid_autopilot.h``
    The interface: ``gpcpid_real`` (``double``; ``float`` with ``-DGPCPID_SINGLE``), the
    parameter, state and command structs, ``gpcpid_init`` and ``gpcpid_step``; a comment block
    with every parameter, the package version and the design hash.
``gpcpid_autopilot.c``
    The controller: the equations of :mod:`gpcpid.control.pid` (``pid_core``, ``pid_integrate``,
    ``pid_update``, ``pair_update``) operation for operation and in the same order, so that
    compiled without floating-point contraction (``-ffp-contract=off``) it computes bit for bit
    what :func:`gpcpid.control.pid.pid_step` / :func:`gpcpid.control.pid.pair_step` compute; for a
    schedule,
    the gain tables and their bilinear interpolation (:mod:`gpcpid.export.schedule`). No
    dynamic memory, no recursion, fixed-size arrays, ``<math.h>`` only.
``gpcpid_replay.c``
    A harness with its own ``main``: ``replay IN.csv OUT.csv [Y0]`` reads a ``trace.csv``
    (columns found by name: ``t``, ``reference``, ``roll_measured``, for a schedule also the
    two scheduling variables) and writes ``t,u_fin,u_thruster``, one row per input row.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.control.pid import ANTI_WINDUP_MODES, DiscretePid
from gpcpid.errors import InputError
from gpcpid.export.replay import (
    compare_commands,
    initial_reading,
    read_trace,
    replay_controllers,
    replay_schedule,
)
from gpcpid.export.schedule import SCHEDULE_PARAMS, Schedule, constant_value
from gpcpid.plant.roll import CHANNELS
from gpcpid.version import VERSION

__all__ = [
    "FILES",
    "STRICT_CFLAGS",
    "TOLERANCE",
    "CExport",
    "compile_replay",
    "controllers_for",
    "design_export",
    "design_hash",
    "reference_model_for",
    "run_replay",
    "schedule_export",
    "verify_export",
    "write_export",
]

FILES = ("gpcpid_autopilot.h", "gpcpid_autopilot.c", "gpcpid_replay.c", "gpcpid_selftest.c")
SELFTEST_SAMPLES = 256
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                 "-ffp-contract=off")
TOLERANCE = 1e-12
FORMAT = "gpcpid-c/1"
MODES = {"independent": 0, "pair-fin": 1, "pair-thruster": 2}


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("gpcpid")
    except Exception:  # pragma: no cover - not installed
        return VERSION


def _cnum(x: float) -> str:
    """A C literal that reads back as exactly ``x`` (shortest round-trip repr)."""
    x = float(x)
    if math.isnan(x):
        raise InputError("export", "a parameter is NaN")
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(x)


def _creal(x: float) -> str:
    """A ``gpcpid_real`` literal: the exact double, converted explicitly (``GPCPID_C``) so that
    a single-precision build rounds it once and says so (no -Wfloat-conversion)."""
    return f"GPCPID_C({_cnum(x)})"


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


def _ident(name: str) -> str:
    s = re.sub(r"[^0-9A-Za-z_]", "_", name).lower() or "v"
    return ("v_" + s) if s[0].isdigit() else s


def _pid_record(pid: DiscretePid) -> dict[str, Any]:
    p = pid.params()
    return {"kp": float(p[0]), "ki": float(p[1]), "kd": float(p[2]), "tf": float(p[3]),
            "Ts": float(p[4]), "b": float(p[5]), "u_min": float(p[6]), "u_max": float(p[7]),
            "anti_windup": pid.anti_windup, "tt": float(p[9]), "rate": float(p[10]),
            "derivative_on": pid.derivative_on, "post": float(p[12]),
            "overflow": float(p[13])}


def _mode_of(channels: Sequence[str], overflow: Mapping[str, bool]) -> str:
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
        if self.schedule is not None:
            return replay_schedule(self.schedule, trace["reference"], trace["roll_measured"],
                                   trace[self.schedule.x_name], trace[self.schedule.y_name], y0)
        assert self.controllers is not None
        r = np.asarray(trace["reference"], dtype=float)
        if self.reference_model is not None:  # what the controllers see, as the simulator
            Ts = next(iter(self.controllers.values())).Ts
            r = self.reference_model.shape(r, Ts, y0)
        return replay_controllers(self.controllers, r, trace["roll_measured"], y0)


def controllers_for(design: Any, *, plant: Any = None, limits: bool = True
                    ) -> dict[str, DiscretePid]:
    """The controllers the simulator runs for ``design`` (an ``AutopilotDesign`` or a mapping
    of :class:`DiscretePid`): :func:`gpcpid.sim.simulate.resolve_controllers`, with each actuator's
    limit of ``plant`` (by default the design's plant) applied as the simulator applies it
    (``limits=False``: no saturation and no rate limit, as ``gpcpid simulate --no-limits``)."""
    from gpcpid.plant.roll import RollPlant
    from gpcpid.sim.simulate import _effective_pid, resolve_controllers

    ctl = resolve_controllers(design)
    plant = getattr(design, "plant", None) if plant is None else plant
    if not isinstance(plant, RollPlant):
        raise InputError("plant", "a RollPlant is needed for the actuator limits")
    return {ch: _effective_pid(pid, plant, ch, limits) for ch, pid in ctl.items()}


def reference_model_for(design: Any) -> Any:
    """The reference model the simulator runs with ``design`` (its ``reference_model`` when
    it is a :class:`gpcpid.control.reference_model.ReferenceModel`, else None), as
    ``simulate(plant, design)`` takes it."""
    from gpcpid.control.reference_model import ReferenceModel

    rm = getattr(design, "reference_model", None)
    return rm if isinstance(rm, ReferenceModel) else None


# ---------------------------------------------------------------------------------------
# C text

_CORE = r"""
/* ---- the controller equations: gpcpid.control.pid.pid_core, pid_integrate, pid_update and
 * pair_update, operation for operation and in the same order ---- */

/* Output part of one channel (no integrator update). ff is added to the command before the
 * post filter (the pair's overflow; 0 otherwise). Returns the command after rate limit and
 * saturation; *w_out the unlimited command, *d_out the new derivative-filter state, *x_out
 * the sample the derivative acts on, *e_out the error r - y. */
static gpcpid_real pid_core(const gpcpid_pid_params *p, const gpcpid_pid_state *s,
                            gpcpid_real r, gpcpid_real y, gpcpid_real ff,
                            gpcpid_real *w_out, gpcpid_real *d_out, gpcpid_real *x_out,
                            gpcpid_real *e_out)
{
    const gpcpid_real e = r - y;
    gpcpid_real x;
    gpcpid_real dsign;
    gpcpid_real d;
    gpcpid_real v;
    gpcpid_real w;
    gpcpid_real u;
    if (p->derivative_on_error) {
        x = e;
        dsign = (gpcpid_real)1;
    } else {
        x = y;
        dsign = (gpcpid_real)-1;
    }
    /* derivative: backward Euler of kd s / (tf s + 1) */
    d = (p->tf * s->dfilt + dsign * p->kd * (x - s->prev)) / (p->tf + p->ts);
    if (GPCPID_FABS(d) < GPCPID_TINY) {
        d = (gpcpid_real)0; /* flush before it turns subnormal (as the simulator does) */
    }
    v = p->kp * (p->b * r - y) + s->integral + d + ff;
    w = v - p->post * s->w_prev; /* optional post filter u = v - post u_prev */
    u = w;
    if (p->rate < GPCPID_NO_RATE) {
        const gpcpid_real du_max = p->rate * p->ts;
        const gpcpid_real hi = s->u_prev + du_max;
        const gpcpid_real lo = s->u_prev - du_max;
        u = u > hi ? hi : u;
        u = u < lo ? lo : u;
    }
    u = u > p->u_max ? p->u_max : u;
    u = u < p->u_min ? p->u_min : u;
    *w_out = w;
    *d_out = d;
    *x_out = x;
    *e_out = e;
    return u;
}

/* Integrator update with anti-windup: du is the unmet command (u - w), sat_hi / sat_lo
 * whether the unlimited command lies above / below the limits. */
static gpcpid_real pid_integrate(const gpcpid_pid_params *p, gpcpid_real s0, gpcpid_real e,
                                 gpcpid_real du, int sat_hi, int sat_lo)
{
    gpcpid_real inc = p->ki * p->ts * e;
    if (p->anti_windup == GPCPID_AW_BACK_CALCULATION) {
        inc += (p->ts / p->tt) * du;
    } else if (p->anti_windup == GPCPID_AW_CONDITIONAL) {
        if ((sat_hi && inc > 0) || (sat_lo && inc < 0)) {
            inc = (gpcpid_real)0;
        }
    }
    return s0 + inc;
}
"""

_UPDATE = r"""
/* One sample of one channel with its own integral. */
static gpcpid_real pid_update(const gpcpid_pid_params *p, gpcpid_pid_state *s, gpcpid_real r,
                              gpcpid_real y)
{
    gpcpid_real w;
    gpcpid_real d;
    gpcpid_real x;
    gpcpid_real e;
    const gpcpid_real u = pid_core(p, s, r, y, (gpcpid_real)0, &w, &d, &x, &e);
    s->integral = pid_integrate(p, s->integral, e, u - w, w > p->u_max, w < p->u_min);
    s->dfilt = d;
    s->prev = x;
    s->u_prev = u;
    s->w_prev = w;
    return u;
}
"""

_PAIR = r"""
/* One sample of a primary / secondary pair sharing ONE integral: the primary (pa, overflow
 * > 0) holds it; the part of its command its saturation cuts off, (w_a - u_a) * overflow, is
 * added to the secondary's command; the primary's anti-windup acts on what the secondary
 * cannot deliver, (u_b - w_b) / overflow. The secondary's integral state is left as it is. */
static void pair_update(const gpcpid_pid_params *pa, gpcpid_pid_state *sa,
                        const gpcpid_pid_params *pb, gpcpid_pid_state *sb, gpcpid_real r,
                        gpcpid_real y, gpcpid_real *ua_out, gpcpid_real *ub_out)
{
    gpcpid_real wa;
    gpcpid_real da;
    gpcpid_real xa;
    gpcpid_real e;
    gpcpid_real wb;
    gpcpid_real db;
    gpcpid_real xb;
    gpcpid_real eb;
    const gpcpid_real ua = pid_core(pa, sa, r, y, (gpcpid_real)0, &wa, &da, &xa, &e);
    const gpcpid_real ub = pid_core(pb, sb, r, y, (wa - ua) * pa->overflow, &wb, &db, &xb,
                                    &eb);
    (void)eb;
    sa->integral = pid_integrate(pa, sa->integral, e, (ub - wb) / pa->overflow,
                                 wb > pb->u_max, wb < pb->u_min);
    sa->dfilt = da;
    sa->prev = xa;
    sa->u_prev = ua;
    sa->w_prev = wa;
    sb->dfilt = db;
    sb->prev = xb;
    sb->u_prev = ub;
    sb->w_prev = wb;
    *ua_out = ua;
    *ub_out = ub;
}
"""

_INIT_CH = r"""
static void channel_init(gpcpid_pid_state *c, int derivative_on_error, gpcpid_real r0,
                         gpcpid_real y0)
{
    c->integral = (gpcpid_real)0;
    c->dfilt = (gpcpid_real)0;
    c->prev = derivative_on_error ? r0 - y0 : y0;
    c->u_prev = (gpcpid_real)0;
    c->w_prev = (gpcpid_real)0;
}
"""

_PRELUDE_C = r"""#include <math.h>

#include "gpcpid_autopilot.h"

/* a parameter literal (the exact double value) as gpcpid_real */
#define GPCPID_C(x) ((gpcpid_real)(x))

#ifdef GPCPID_SINGLE
#define GPCPID_FABS(x) fabsf(x)
#define GPCPID_SQRT(x) sqrtf(x)
#define GPCPID_TINY 1e-30f     /* flush-to-zero threshold of the derivative filter */
#define GPCPID_NO_RATE 1e30f   /* rate limits at or above this mean none */
#else
#define GPCPID_FABS(x) fabs(x)
#define GPCPID_SQRT(x) sqrt(x)
#define GPCPID_TINY 1e-290
#define GPCPID_NO_RATE 1e300
#endif
"""

_TYPES_H = r"""
#ifdef GPCPID_SINGLE
typedef float gpcpid_real;   /* -DGPCPID_SINGLE: single precision (see docs/flight-code.md) */
#else
typedef double gpcpid_real;  /* default: double precision, as the simulator */
#endif

#define GPCPID_AW_NONE 0
#define GPCPID_AW_BACK_CALCULATION 1
#define GPCPID_AW_CONDITIONAL 2

#define GPCPID_MODE_INDEPENDENT 0           /* each actuator its own PID and integral */
#define GPCPID_MODE_PAIR_FIN_PRIMARY 1      /* one shared integral, held by the fin */
#define GPCPID_MODE_PAIR_THRUSTER_PRIMARY 2 /* one shared integral, held by the thruster */

/* One channel's parameters (gpcpid.control.pid.DiscretePid.params()); angles in deg, time in s. */
typedef struct {
    gpcpid_real kp;       /* proportional gain [deg/deg] */
    gpcpid_real ki;       /* integral gain [1/s] */
    gpcpid_real kd;       /* derivative gain [s] */
    gpcpid_real tf;       /* derivative filter time constant [s] */
    gpcpid_real ts;       /* sample time [s] */
    gpcpid_real b;        /* set-point weight of the proportional term */
    gpcpid_real u_min;    /* command saturation [deg] */
    gpcpid_real u_max;
    gpcpid_real tt;       /* back-calculation tracking time [s] */
    gpcpid_real rate;     /* command rate limit [deg/s] (INFINITY: none) */
    gpcpid_real post;     /* post-filter coefficient u = v - post u_prev (0: none) */
    gpcpid_real overflow; /* pair mode: saturation excess -> other actuator (0: off) */
    int anti_windup;      /* GPCPID_AW_* */
    int derivative_on_error; /* 1: derivative of the error, 0: of the measurement */
} gpcpid_pid_params;

/* One channel's state (gpcpid.control.pid state layout). */
typedef struct {
    gpcpid_real integral; /* integral term, in command units [deg] */
    gpcpid_real dfilt;    /* derivative filter output [deg] */
    gpcpid_real prev;     /* previous measurement (or error) [deg] */
    gpcpid_real u_prev;   /* previous command after rate limit and saturation [deg] */
    gpcpid_real w_prev;   /* previous unlimited command [deg] */
} gpcpid_pid_state;

/* Both actuator commands of one sample [deg]: fin deflection, thruster command. */
typedef struct {
    gpcpid_real fin;
    gpcpid_real thruster;
} gpcpid_commands;
"""


def _comment_block(lines: Sequence[str]) -> str:
    import textwrap

    out = ["/*"]
    for ln in lines:
        # user text (paths, flag values) may not end the comment or leave ASCII
        ln = (ln.replace("/*", "/ *").replace("*/", "* /").encode("ascii", "replace")
              .decode("ascii"))
        ln = re.sub(r"\?(?=\?)", "? ", ln)  # and no trigraph (??/ and the like)
        ind = " " * (len(ln) - len(ln.lstrip()))
        for piece in (textwrap.wrap(ln, 92, initial_indent="", subsequent_indent=ind + "  ",
                                    break_long_words=False, break_on_hyphens=False)
                      or [""]):
            out.append((" * " + piece).rstrip())
    out.append(" */")
    return "\n".join(out)


def _params_lines(ch: str, rec: Mapping[str, Any] | None) -> list[str]:
    if rec is None:
        return [f"{ch}: not used (command 0)"]
    return [f"{ch}: kp={rec['kp']!r} ki={rec['ki']!r} kd={rec['kd']!r} tf={rec['tf']!r}",
            f"    Ts={rec['Ts']!r} b={rec['b']!r} u_min={rec['u_min']!r} u_max={rec['u_max']!r}"
            f" rate={rec['rate']!r}",
            f"    anti_windup={rec['anti_windup']} tt={rec['tt']!r}"
            f" derivative_on={rec['derivative_on']} post={rec['post']!r}"
            f" overflow={rec['overflow']!r}"]


def _mode_text(mode: str) -> str:
    if mode == "independent":
        return "independent (each actuator in use has its own PID and its own integral)"
    prim = mode.split("-", 1)[1]
    sec = "thruster" if prim == "fin" else "fin"
    return (f"pair: one shared integral held by the {prim}; its saturation excess times "
            f"overflow goes to the {sec}, whose anti-windup feedback returns to the {prim}'s "
            "integral")


def _info_lines(info: Mapping[str, Any]) -> list[str]:
    return [f"  {k} = {v}" for k, v in info.items()]


_SELFTEST_DECL = """
/* Self test (gpcpid_selftest.c, optional): runs the autopilot on the built-in input sequence
 * and returns the largest deviation from the commands the generator computed with the
 * project's reference, relative to their range (0 in double precision built with
 * -ffp-contract=off; ~1e-16 with fused multiply-add; 1e-7 to 1e-4 in single precision). */
double gpcpid_selftest(void);
"""


def _header(lines_top: list[str], macros: list[str], decls: str) -> str:
    return "\n".join([
        "/* gpcpid_autopilot.h: roll autopilot (fin + thruster), generated C99. */",
        _comment_block(lines_top),
        "#ifndef GPCPID_AUTOPILOT_H",
        "#define GPCPID_AUTOPILOT_H",
        _TYPES_H,
        *macros,
        "",
        decls,
        _SELFTEST_DECL,
        "#endif /* GPCPID_AUTOPILOT_H */",
        ""])


def _init_fn(derr: Mapping[str, int], extra: str = "", pre: str = "", r0: str = "r0") -> str:
    body = ["void gpcpid_init(gpcpid_state *s, gpcpid_real r0, gpcpid_real y0)", "{"]
    if pre:
        body.append(pre)
    body += [f"    channel_init(&s->{ch}, {int(derr.get(ch, 0))}, {r0}, y0);" for ch in CHANNELS]
    if extra:
        body.append(extra)
    body.append("}")
    return "\n".join(body)


def _step_body(mode: str, channels: Sequence[str], pf: str, pt: str, r: str = "r"
               ) -> list[str]:
    """Statements computing u.fin / u.thruster from the params expressions ``pf`` / ``pt``
    and the reference the controllers see, ``r``."""
    if mode == "pair-fin":
        return [f"    pair_update({pf}, &s->fin, {pt}, &s->thruster, {r}, y,",
                "                &u.fin, &u.thruster);"]
    if mode == "pair-thruster":
        return [f"    pair_update({pt}, &s->thruster, {pf}, &s->fin, {r}, y,",
                "                &u.thruster, &u.fin);"]
    out = []
    if "fin" in channels:
        out.append(f"    u.fin = pid_update({pf}, &s->fin, {r}, y);")
    if "thruster" in channels:
        out.append(f"    u.thruster = pid_update({pt}, &s->thruster, {r}, y);")
    return out


def _params_init(rec: Mapping[str, Any]) -> str:
    names = ("kp", "ki", "kd", "tf", "ts", "b", "u_min", "u_max", "tt", "rate", "post",
             "overflow")
    keys = ("kp", "ki", "kd", "tf", "Ts", "b", "u_min", "u_max", "tt", "rate", "post",
            "overflow")
    aw = ANTI_WINDUP_MODES[rec["anti_windup"]]
    derr = 1 if rec["derivative_on"] == "error" else 0
    items = [(_creal(rec[k]), n) for k, n in zip(keys, names, strict=True)]
    items += [(str(aw), f"anti_windup ({rec['anti_windup']})"),
              (str(derr), f"derivative_on_error ({rec['derivative_on']})")]
    last = len(items) - 1
    body = "\n".join(f"    {v + (',' if i < last else ''):<34} /* {n} */"
                     for i, (v, n) in enumerate(items))
    return "{\n" + body + "\n}"


def _top_lines(kind: str, version: str, h: str, mode: str, info: Mapping[str, Any],
               recs: Mapping[str, Mapping[str, Any] | None]) -> list[str]:
    lines = [f"Generated by gpcpid {version} (gpcpid export --format c); do not edit.",
             f"Design hash: {h}",
             "  (sha256 of the canonical record of every parameter below and, for a schedule,",
             "  of the gain tables; the same hash means the same controller).",
             "",
             f"Kind: {kind}",
             f"Mode: {_mode_text(mode)}"]
    if info:
        lines += ["", "Design:", *_info_lines(info)]
    lines += ["", "Parameters (as the simulator runs them; gpcpid.control.pid.DiscretePid):"]
    for ch in CHANNELS:
        lines += ["  " + ln for ln in _params_lines(ch, recs.get(ch))]
    lines += ["",
              "Units: reference, measurement and commands in degrees; time in seconds.",
              "Timing: call gpcpid_init once, then gpcpid_step exactly once per GPCPID_TS s",
              "  with the sensor reading of that instant; the commands hold until the next",
              "  call. Not reentrant per state; one gpcpid_state per autopilot instance."]
    return lines


def _harness(step_call: str, sched_cols: Sequence[str]) -> str:
    find_extra = "".join(
        f'    c_s{i} = find_col(fields, nf, "{name}");\n'
        f'    if (c_s{i} < 0) {{\n'
        f'        return fail("input has no column ", "{name}");\n'
        f'    }}\n' for i, name in enumerate(sched_cols))
    decl_extra = "".join(f"    int c_s{i};\n" for i in range(len(sched_cols)))
    read_extra = "".join(f"        s{i} = num(fields[c_s{i}], &ok);\n"
                         for i in range(len(sched_cols)))
    vdecl_extra = "".join(f"    double s{i} = 0.0;\n" for i in range(len(sched_cols)))
    return r"""/* gpcpid_replay.c: replay harness of the generated autopilot (not flight code).
 *
 *   replay IN.csv OUT.csv [Y0]
 *   replay --selftest       (gpcpid_selftest: exit 0 if it passes)
 *
 * IN.csv: a trace.csv of gpcpid simulate; columns are found by their header names: t,
 * reference, roll_measured (and, for a schedule, the scheduling variables). One autopilot
 * step per row, in order. The autopilot starts from the sensor reading Y0 (the controllers'
 * "previous sample", the reference model's start); by default the noise-free roll of the
 * first row (column roll, which equals the simulator's noise-free initial sensor reading for
 * a run that starts at rest), or the first roll_measured if there is no roll column.
 * OUT.csv: t,u_fin,u_thruster (17 significant digits), one row per input row.
 * Errors: one line on stderr, exit code 2.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gpcpid_autopilot.h"

#define REPLAY_LINE 65536
#define REPLAY_MAX_COLS 512
#ifdef GPCPID_SINGLE
#define REPLAY_SELFTEST_TOL 1e-3
#else
#define REPLAY_SELFTEST_TOL 1e-12
#endif

static char line[REPLAY_LINE];
static char *fields[REPLAY_MAX_COLS];

static int fail(const char *msg, const char *arg)
{
    fprintf(stderr, "replay: error: %s%s\n", msg, arg ? arg : "");
    return 2;
}

/* read one line into `line` without its end of line; 1 ok, 0 end of file, -1 too long */
static int read_line(FILE *f)
{
    size_t n;
    if (!fgets(line, sizeof line, f)) {
        return 0;
    }
    n = strlen(line);
    if (n == sizeof line - 1 && line[n - 1] != '\n' && !feof(f)) {
        return -1;
    }
    while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) {
        line[--n] = '\0';
    }
    return 1;
}

static int split(char *s)
{
    int n = 1;
    fields[0] = s;
    for (; *s; ++s) {
        if (*s == ',') {
            if (n == REPLAY_MAX_COLS) {
                return -1;
            }
            *s = '\0';
            fields[n++] = s + 1;
        }
    }
    return n;
}

static int find_col(char **f, int n, const char *name)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (strcmp(f[i], name) == 0) {
            return i;
        }
    }
    return -1;
}

/* a CSV number; an empty field is NaN (how pandas writes a missing value) */
static double num(const char *s, int *ok)
{
    char *end;
    double v;
    if (*s == '\0') {
        return NAN;
    }
    v = strtod(s, &end);
    if (end == s || *end != '\0') {
        *ok = 0;
    }
    return v;
}

int main(int argc, char **argv)
{
    FILE *in;
    FILE *out;
    int nf;
    int c_t;
    int c_r;
    int c_y;
    int c_roll;
""" + decl_extra + r"""    int rc;
    int ok = 1;
    int have_y0 = 0;
    long row = 0;
    double y0 = 0.0;
    double t;
    double r;
    double y;
""" + vdecl_extra + r"""    char where[64];
    gpcpid_state st;
    gpcpid_commands u;

    if (argc == 2 && strcmp(argv[1], "--selftest") == 0) {
        const double dev = gpcpid_selftest();
        printf("selftest: largest deviation %.3g of the command range\n", dev);
        return dev <= REPLAY_SELFTEST_TOL ? 0 : 1;
    }
    if (argc != 3 && argc != 4) {
        return fail("usage: replay IN.csv OUT.csv [Y0] | replay --selftest", NULL);
    }
    if (argc == 4) {
        y0 = num(argv[3], &ok);
        if (!ok || !(y0 == y0)) {
            return fail("Y0 must be a number, got ", argv[3]);
        }
        have_y0 = 1;
    }
    in = fopen(argv[1], "r");
    if (!in) {
        return fail("cannot open ", argv[1]);
    }
    rc = read_line(in);
    if (rc <= 0) {
        fclose(in);
        return fail(rc < 0 ? "header line too long in " : "empty input ", argv[1]);
    }
    nf = split(line);
    if (nf < 0) {
        fclose(in);
        return fail("too many columns in ", argv[1]);
    }
    c_t = find_col(fields, nf, "t");
    c_r = find_col(fields, nf, "reference");
    c_y = find_col(fields, nf, "roll_measured");
    c_roll = find_col(fields, nf, "roll");
    if (c_t < 0 || c_r < 0 || c_y < 0) {
        fclose(in);
        return fail("input needs the columns t, reference, roll_measured: ", argv[1]);
    }
""" + find_extra + r"""    out = fopen(argv[2], "w");
    if (!out) {
        fclose(in);
        return fail("cannot write ", argv[2]);
    }
    fprintf(out, "t,u_fin,u_thruster\n");
    while ((rc = read_line(in)) != 0) {
        if (rc < 0 || split(line) != nf) {
            sprintf(where, "%ld", row + 2);
            fclose(in);
            fclose(out);
            return fail(rc < 0 ? "line too long: line " : "wrong number of fields: line ",
                        where);
        }
        t = num(fields[c_t], &ok);
        r = num(fields[c_r], &ok);
        y = num(fields[c_y], &ok);
""" + read_extra + r"""        if (!ok) {
            sprintf(where, "%ld", row + 2);
            fclose(in);
            fclose(out);
            return fail("not a number: line ", where);
        }
        if (row == 0) {
            if (!have_y0) {
                y0 = c_roll >= 0 ? num(fields[c_roll], &ok) : y;
            }
            gpcpid_init(&st, (gpcpid_real)r, (gpcpid_real)y0);
        }
        u = """ + step_call + r""";
        fprintf(out, "%.17g,%.17g,%.17g\n", t, (double)u.fin, (double)u.thruster);
        ++row;
    }
    fclose(in);
    if (fclose(out) != 0) {
        return fail("cannot write ", argv[2]);
    }
    return 0;
}
"""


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
    return tr


def _selftest_c(export: CExport, Ts: float) -> str:
    tr = _selftest_inputs(Ts, export.schedule)
    y0 = float(tr["roll_measured"][0])
    uf, ut = export.reference(tr, y0)
    if not (np.all(np.isfinite(uf)) and np.all(np.isfinite(ut))):
        raise InputError("export", "the controller's self-test commands are not finite")

    def arr(name: str, v: np.ndarray) -> str:
        vals = [_cnum(x) for x in v]
        lines, cur = [], "   "
        for i, x in enumerate(vals):
            piece = " " + x + ("," if i < len(vals) - 1 else "")
            if len(cur) + len(piece) > 96:
                lines.append(cur)
                cur = "   "
            cur += piece
        lines.append(cur)
        return f"static const double {name}[GPCPID_SELFTEST_N] = {{\n" + "\n".join(lines) + "\n};"

    sched = export.schedule
    args = ", (gpcpid_real)st_sx[k], (gpcpid_real)st_sy[k]" if sched is not None else ""
    parts = [f"/* gpcpid_selftest.c: self test of the generated autopilot (design hash\n"
             f" * {export.hash}).",
             " * The expected commands were computed by the generator with the project's own",
             " * controller step (gpcpid.control.pid, strict IEEE double) on the inputs below. */",
             "#include <math.h>", "", '#include "gpcpid_autopilot.h"', "",
             f"#define GPCPID_SELFTEST_N {SELFTEST_SAMPLES}", "",
             arr("st_r", tr["reference"]), arr("st_y", tr["roll_measured"])]
    if sched is not None:
        parts += [arr("st_sx", tr[sched.x_name]), arr("st_sy", tr[sched.y_name])]
    parts += [arr("st_fin", uf), arr("st_thruster", ut), "",
              "double gpcpid_selftest(void)", "{", "    gpcpid_state s;",
              "    gpcpid_commands u;", "    double worst = 0.0;", "    double range = 0.0;",
              "    double d;", "    int k;",
              "    for (k = 0; k < GPCPID_SELFTEST_N; ++k) {",
              "        range = fabs(st_fin[k]) > range ? fabs(st_fin[k]) : range;",
              "        range = fabs(st_thruster[k]) > range ? fabs(st_thruster[k]) : range;",
              "    }",
              "    gpcpid_init(&s, (gpcpid_real)st_r[0], (gpcpid_real)st_y[0]);",
              "    for (k = 0; k < GPCPID_SELFTEST_N; ++k) {",
              f"        u = gpcpid_step(&s, (gpcpid_real)st_r[k], (gpcpid_real)st_y[k]{args});",
              "        d = fabs((double)u.fin - st_fin[k]);",
              "        worst = (d > worst || d != d) ? d : worst;",
              "        d = fabs((double)u.thruster - st_thruster[k]);",
              "        worst = (d > worst || d != d) ? d : worst;",
              "    }",
              "    return range > 0.0 ? worst / range : worst;", "}", ""]
    return "\n".join(parts)


def _with_selftest(export: CExport, Ts: float) -> CExport:
    files = dict(export.files)
    files[FILES[3]] = _selftest_c(export, Ts)
    return dataclasses.replace(export, files=files)


def design_export(controllers: Mapping[str, DiscretePid], *, reference_model: Any = None,
                  info: Mapping[str, Any] | None = None) -> CExport:
    """Generate the C of one design.

    Parameters
    ----------
    controllers : mapping ``{"fin": DiscretePid, "thruster": DiscretePid}``
        The controllers exactly as they run (limits applied: see :func:`controllers_for`);
        an actuator left out is not used (command 0). Pair mode as in the simulator: both
        channels in use and one with ``overflow > 0``.
    reference_model : :class:`gpcpid.control.reference_model.ReferenceModel`, optional
        The autopilot's reference model (the design's, see :func:`reference_model_for`): the
        controllers then see its trajectory, started at rest at the initial sensor reading,
        as the simulator does.
    info : mapping, optional
        Design settings recorded in the header (condition, horizons, weights, ...).
    """
    from gpcpid.control.reference_model import ReferenceModel
    from gpcpid.sim.simulate import resolve_controllers

    if reference_model is not None and not isinstance(reference_model, ReferenceModel):
        raise InputError("reference_model", "must be a ReferenceModel or None",
                         type(reference_model).__name__)

    pids = resolve_controllers(dict(controllers))
    Ts_set = {pid.Ts for pid in pids.values()}
    if len(Ts_set) != 1:
        raise InputError("controllers", "all controllers must share one Ts", sorted(Ts_set))
    Ts = Ts_set.pop()
    chans = tuple(ch for ch in CHANNELS if ch in pids)
    recs = {ch: _pid_record(pids[ch]) for ch in chans}
    mode = _mode_of(chans, {ch: pids[ch].overflow > 0 for ch in chans})
    record: dict[str, Any] = {"format": FORMAT, "kind": "design", "mode": mode,
                              "Ts": float(Ts), "channels": recs}
    rm_c, rm_rec = ("", None) if reference_model is None else _reference_model_c(
        reference_model, Ts)
    if rm_rec is not None:
        record["reference_model"] = rm_rec
    h = design_hash(record)
    version = _version()
    info = dict(info or {})

    macros = [f'#define GPCPID_VERSION "{version}"',
              f'#define GPCPID_DESIGN_HASH "{h}"',
              f"#define GPCPID_TS {_cnum(Ts)} /* sample time [s] */",
              f"#define GPCPID_MODE {MODES[mode]}",
              f"#define GPCPID_USES_FIN {int('fin' in chans)}",
              f"#define GPCPID_USES_THRUSTER {int('thruster' in chans)}",
              "#define GPCPID_SCHEDULED 0",
              f"#define GPCPID_REFERENCE_MODEL {int(rm_rec is not None)}"]
    rm_state = ([] if rm_rec is None else
                ["    gpcpid_real ref_x1; /* reference model: trajectory [deg] */",
                 "    gpcpid_real ref_x2; /* reference model: its rate [deg/s] */",
                 "    gpcpid_real ref_z1; /* smoothing filter output [deg] */",
                 "    gpcpid_real ref_z2; /* smoothing filter rate [deg/s] */"])
    decls = "\n".join([
        "/* The autopilot's state (both channels; an unused one stays as initialised). */",
        "typedef struct {",
        "    gpcpid_pid_state fin;",
        "    gpcpid_pid_state thruster;",
        *rm_state,
        "} gpcpid_state;",
        "",
        *[f"/* the {ch} channel's parameters */\n"
          f"extern const gpcpid_pid_params gpcpid_{ch}_params;" for ch in chans],
        "",
        "/* Start (or restart) the autopilot: integral and derivative filter 0, previous",
        " * sample = this sensor reading y0 [deg] (no derivative kick); r0 the reference"
        + (" (unused: the\n * reference model starts at rest at y0). */" if rm_rec else ". */"),
        "void gpcpid_init(gpcpid_state *s, gpcpid_real r0, gpcpid_real y0);",
        "",
        "/* One sample, once per GPCPID_TS: reference r [deg] and sensor reading y [deg] in,",
        " * both actuator commands [deg] out (after saturation; an unused actuator gets 0). */",
        "gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y);",
        ""])
    top = _top_lines("one design", version, h, mode, info,
                     {ch: recs.get(ch) for ch in CHANNELS})
    if rm_rec is not None:
        i = top.index("Parameters (as the simulator runs them; gpcpid.control.pid.DiscretePid):")
        om = rm_rec["omega"]
        top[i:i] = ["Reference model (gpcpid.control.reference_model): the controllers see the "
                    "trajectory "
                    "r_c of a time-optimal, acceleration-bounded model (Han's fhan) driven by "
                    f"the raw reference r: accel = {rm_rec['accel']!r} deg/s^2, smoothing "
                    + ("none" if om is None else f"omega^2/(s + omega)^2 with omega = {om!r} "
                       "rad/s") + "; it starts at rest at the sensor reading y0.", ""]
    hdr = _header(top, macros, decls)

    derr = {ch: int(recs[ch]["derivative_on"] == "error") for ch in chans}
    parts = [f"/* gpcpid_autopilot.c: generated by gpcpid {version}.\n * Design hash: {h} */",
             _PRELUDE_C]
    for ch in chans:
        parts.append(f"const gpcpid_pid_params gpcpid_{ch}_params = {_params_init(recs[ch])};")
    parts.append(_CORE)
    parts.append(_PAIR if mode != "independent" else _UPDATE)
    parts.append(_INIT_CH)
    if rm_rec is None:
        parts.append(_init_fn(derr))
        rc_line: list[str] = []
        rname = "r"
    else:
        parts.append(rm_c)
        parts.append(_init_fn(derr, pre="    (void)r0;\n    s->ref_x1 = y0;\n"
                                        "    s->ref_x2 = (gpcpid_real)0;\n"
                                        "    s->ref_z1 = y0;\n    s->ref_z2 = (gpcpid_real)0;",
                              r0="y0"))
        rc_line = ["    const gpcpid_real rc = reference_model(s, r); /* what the PIDs see */"]
        rname = "rc"
    step = ["", "gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y)",
            "{", "    gpcpid_commands u;", *rc_line, "    u.fin = (gpcpid_real)0;",
            "    u.thruster = (gpcpid_real)0;",
            *_step_body(mode, chans, "&gpcpid_fin_params", "&gpcpid_thruster_params", rname),
            "    return u;", "}", ""]
    parts.append("\n".join(step))
    src = "\n".join(parts)
    harness = _harness("gpcpid_step(&st, (gpcpid_real)r, (gpcpid_real)y)", ())
    files = {FILES[0]: hdr, FILES[1]: src, FILES[2]: harness}
    return _with_selftest(CExport(files=files, hash=h, mode=mode, channels=chans,
                                  controllers=dict(pids), reference_model=reference_model,
                                  info=info), Ts)


def _reference_model_c(rm: Any, Ts: float) -> tuple[str, dict[str, Any]]:
    """C of the reference model (:func:`gpcpid.control.reference_model.reference_step` and the
    smoothing filter of :func:`gpcpid.control.reference_model.shape_reference`, operation for
    operation) and its canonical record."""
    rec: dict[str, Any] = {"kind": "time-optimal", "accel": float(rm.accel),
                           "omega": None if rm.omega is None else float(rm.omega)}
    lines = ["", "/* ---- the reference model (gpcpid.control.reference_model): time-optimal "
             "trajectory "
             "(Han's fhan) ----", " * the controllers see its output r_c, not the raw "
             "reference ---- */",
             f"static const gpcpid_real ref_accel = {_creal(rm.accel)}; /* [deg/s^2] */",
             f"static const gpcpid_real ref_ts = {_creal(Ts)};"]
    if rm.omega is not None:
        from gpcpid.control.reference_model import smoothing_filter

        ad, bd = smoothing_filter(float(rm.omega), float(Ts))
        rec["Ad"] = [[float(v) for v in row] for row in ad]
        rec["Bd"] = [float(v) for v in bd]
        lines += [f"/* smoothing filter omega^2/(s + omega)^2, omega = {float(rm.omega)!r} "
                  "rad/s, exact ZOH */",
                  "static const gpcpid_real ref_ad[2][2] = {",
                  f"    {{{_creal(ad[0, 0])}, {_creal(ad[0, 1])}}},",
                  f"    {{{_creal(ad[1, 0])}, {_creal(ad[1, 1])}}}",
                  "};",
                  "static const gpcpid_real ref_bd[2] = {",
                  f"    {_creal(bd[0])}, {_creal(bd[1])}",
                  "};"]
    lines += ["",
              "/* One sample: returns the reference the controllers see now, advances the model",
              " * towards the raw reference r. */",
              "static gpcpid_real reference_model(gpcpid_state *s, gpcpid_real r)",
              "{",
              "    const gpcpid_real x1 = s->ref_x1;",
              "    const gpcpid_real x2 = s->ref_x2;",
              "    gpcpid_real rc;",
              "    gpcpid_real d;",
              "    gpcpid_real d0;",
              "    gpcpid_real y;",
              "    gpcpid_real a0;",
              "    gpcpid_real sy;",
              "    gpcpid_real a;",
              "    gpcpid_real sa;",
              "    gpcpid_real u;"]
    if rm.omega is not None:
        lines += ["    const gpcpid_real z1 = s->ref_z1;",
                  "    const gpcpid_real z2 = s->ref_z2;",
                  "    rc = z1;",
                  "    s->ref_z1 = ref_ad[0][0] * z1 + ref_ad[0][1] * z2 + ref_bd[0] * x1;",
                  "    s->ref_z2 = ref_ad[1][0] * z1 + ref_ad[1][1] * z2 + ref_bd[1] * x1;"]
    else:
        lines += ["    rc = x1;"]
    lines += ["    d = ref_accel * ref_ts;",
              "    d0 = ref_ts * d;",
              "    y = (x1 - r) + ref_ts * x2;",
              "    a0 = GPCPID_SQRT(d * d + GPCPID_C(8.0) * ref_accel * GPCPID_FABS(y));",
              "    sy = y > 0 ? (gpcpid_real)1 : (gpcpid_real)-1;",
              "    a = GPCPID_FABS(y) > d0 ? x2 + GPCPID_C(0.5) * (a0 - d) * sy : x2 + y / ref_ts;",
              "    sa = a > 0 ? (gpcpid_real)1 : (gpcpid_real)-1;",
              "    u = GPCPID_FABS(a) > d ? -ref_accel * sa : -ref_accel * a / d;",
              "    s->ref_x1 = x1 + ref_ts * x2;",
              "    s->ref_x2 = x2 + ref_ts * u;",
              "    return rc;",
              "}",
              ""]
    return "\n".join(lines), rec


def _table(name: str, tab: np.ndarray) -> str:
    rows = []
    for row in tab:
        vals = [_creal(v) for v in row]
        chunks, cur = [], "        "
        for i, v in enumerate(vals):
            piece = v + ("," if i < len(vals) - 1 else "")
            if len(cur) + len(piece) + 1 > 96:
                chunks.append(cur.rstrip())
                cur = "        "
            cur += piece + " "
        chunks.append(cur.rstrip())
        rows.append("    {\n" + "\n".join(chunks) + "\n    }")
    return (f"static const gpcpid_real {name}[GPCPID_SCHED_NY][GPCPID_SCHED_NX] = {{\n"
            + ",\n".join(rows) + "\n};")


def _axis(name: str, g: np.ndarray, macro: str) -> str:
    return (f"static const gpcpid_real {name}[{macro}] = {{"
            + ", ".join(_creal(v) for v in g) + "};")


_CELL_FN = r"""
/* Clamped interpolation cell of v on the increasing axis g[0..n-1] (n >= 2): returns i with
 * g[i] <= v < g[i+1] and *t = (v - g[i]) / (g[i+1] - g[i]); below the axis i = 0, t = 0; at
 * or above its end i = n - 2, t = 1 (no extrapolation). */
static int sched_cell(const gpcpid_real *g, int n, gpcpid_real v, gpcpid_real *t)
{
    int i = 0;
    if (v <= g[0]) {
        *t = (gpcpid_real)0;
        return 0;
    }
    if (v >= g[n - 1]) {
        *t = (gpcpid_real)1;
        return n - 2;
    }
    while (v >= g[i + 1]) {
        ++i;
    }
    *t = (v - g[i]) / (g[i + 1] - g[i]);
    return i;
}
"""

_LERP_FN = r"""
/* Bilinear value on the cell (i..i1) x (j..j1); exactly the node's value at a node. */
static gpcpid_real sched_lerp(const gpcpid_real tab[GPCPID_SCHED_NY][GPCPID_SCHED_NX], int i,
                              int i1, int j, int j1, gpcpid_real tx, gpcpid_real ty)
{
    const gpcpid_real a = (1 - tx) * tab[j][i] + tx * tab[j][i1];
    const gpcpid_real b = (1 - tx) * tab[j1][i] + tx * tab[j1][i1];
    return (1 - ty) * a + ty * b;
}
"""

_TT_FN = r"""
/* Back-calculation tracking time from the (interpolated) gains, as
 * gpcpid.control.pid.DiscretePid.effective_tracking_time: sqrt(Ti Td) with a derivative, Ti / 2
 * without, at least Ts; max(Ts, 1) without an integral or a proportional part. */
static gpcpid_real tracking_time(gpcpid_real kp, gpcpid_real ki, gpcpid_real kd,
                                 gpcpid_real ts)
{
    gpcpid_real ti;
    gpcpid_real td;
    gpcpid_real tt;
    if (!(ki < 0 || ki > 0) || !(kp < 0 || kp > 0)) { /* ki == 0 or kp == 0 */
        return ts < 1 ? (gpcpid_real)1 : ts;
    }
    ti = GPCPID_FABS(kp / ki);
    td = GPCPID_FABS(kd / kp);
    tt = td > 0 ? GPCPID_SQRT(ti * td) : (gpcpid_real)0.5 * ti;
    return tt > ts ? tt : ts;
}
"""


def schedule_export(schedule: Schedule, *, info: Mapping[str, Any] | None = None) -> CExport:
    """Generate the C of a gain schedule (:class:`~gpcpid.export.schedule.Schedule`)."""
    sc = schedule
    chans = sc.channels
    prim = sc.primary
    mode = f"pair-{prim}" if prim else "independent"
    record = {"format": FORMAT, "kind": "schedule", "mode": mode, "schedule": sc.record()}
    h = design_hash(record)
    version = _version()
    info = dict(info or {})
    nx, ny = len(sc.x), len(sc.y)
    vx, vy = _ident(sc.x_name), _ident(sc.y_name)
    if vx == vy:
        vx, vy = vx + "_x", vy + "_y"
    aw = ANTI_WINDUP_MODES[sc.anti_windup]
    derr = 1 if sc.derivative_on == "error" else 0
    macros = [f'#define GPCPID_VERSION "{version}"',
              f'#define GPCPID_DESIGN_HASH "{h}"',
              f"#define GPCPID_TS {_cnum(sc.Ts)} /* sample time [s] */",
              f"#define GPCPID_MODE {MODES[mode]}",
              f"#define GPCPID_USES_FIN {int('fin' in chans)}",
              f"#define GPCPID_USES_THRUSTER {int('thruster' in chans)}",
              "#define GPCPID_SCHEDULED 1",
              f'#define GPCPID_SCHED_X_NAME "{sc.x_name}" /* first scheduling variable */',
              f'#define GPCPID_SCHED_Y_NAME "{sc.y_name}" /* second scheduling variable */',
              f"#define GPCPID_SCHED_NX {nx}",
              f"#define GPCPID_SCHED_NY {ny}"]
    decls = "\n".join([
        "/* The autopilot's state: both channels and the last valid scheduling variables. */",
        "typedef struct {",
        "    gpcpid_pid_state fin;",
        "    gpcpid_pid_state thruster;",
        f"    gpcpid_real sched_x; /* last valid {sc.x_name} */",
        f"    gpcpid_real sched_y; /* last valid {sc.y_name} */",
        "} gpcpid_state;",
        "",
        "/* Start (or restart) the autopilot: integral and derivative filter 0, previous",
        " * sample = this sensor reading y0 [deg] (no derivative kick); r0 the reference.",
        " * The scheduling variables start at the lower edge of the grid until a valid value",
        " * arrives. */",
        "void gpcpid_init(gpcpid_state *s, gpcpid_real r0, gpcpid_real y0);",
        "",
        "/* One sample, once per GPCPID_TS: reference r [deg], sensor reading y [deg] and the",
        f" * scheduling variables {vx} ({sc.x_name}) and {vy} ({sc.y_name}) in (units of the",
        " * sweep's grid; clamped to the grid; a NaN holds the last valid value); both",
        " * actuator commands [deg] out (after saturation; an unused actuator gets 0). */",
        f"gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y, "
        f"gpcpid_real {vx},",
        f"                            gpcpid_real {vy});",
        "",
        "/* The parameters the schedule gives at (sx, sy) (clamped; no NaN handling): for",
        " * telemetry and tests; an unused channel gets all-zero parameters. */",
        "void gpcpid_schedule_params(gpcpid_real sx, gpcpid_real sy, gpcpid_pid_params *fin,",
        "                            gpcpid_pid_params *thruster);",
        ""])
    # header: fixed settings and the grid (tables in the .c)
    fixed = {}
    for ch in chans:
        lo, hi = sc.limits[ch]
        tt = ("from the interpolated gains" if sc.tracking_time is None
              else repr(sc.tracking_time))
        fixed[ch] = (f"{ch}: u_min={lo!r} u_max={hi!r} rate={sc.rate_limit.get(ch, math.inf)!r}"
                     f" anti_windup={sc.anti_windup} tracking_time={tt}"
                     f" derivative_on={sc.derivative_on}")
    top = [f"Generated by gpcpid {version} (gpcpid export --format c --schedule); do not edit.",
           f"Design hash: {h}",
           "  (sha256 of the canonical record of the grid, the gain tables and the fixed",
           "  settings; the same hash means the same controller).",
           "",
           "Kind: gain schedule (bilinear interpolation on the grid, clamped at its edges)",
           f"Mode: {_mode_text(mode)}",
           f"Schedule: {sc.source.get('file', 'schedule.csv')}, design "
           f"'{sc.source.get('design', '')}', grid {sc.x_name} ({nx} points) x {sc.y_name} "
           f"({ny} points), Ts = {sc.Ts!r} s",
           f"  {sc.x_name}: " + ", ".join(f"{v:.9g}" for v in sc.x),
           f"  {sc.y_name}: " + ", ".join(f"{v:.9g}" for v in sc.y),
           "  Scheduled per channel: kp, ki, kd, tf, b (set-point weight), post, overflow",
           "  (tables in gpcpid_autopilot.c, full precision; a parameter constant over the",
           "  grid is that constant)."]
    if info:
        top += ["", "Design:", *_info_lines(info)]
    sw = sc.source.get("sweep") or {}
    if sw:
        top += ["", "Sweep definition (sweep.json):",
                *[f"  {k} = {v}" for k, v in sw.items() if not isinstance(v, dict)]]
    top += ["", "Fixed settings:", *["  " + fixed[ch] for ch in chans]]
    top += [f"  {ch}: not used (command 0)" for ch in CHANNELS if ch not in chans]
    top += ["",
            "Bumpless transfer: the gains move continuously with the scheduling variables",
            "  (bilinear, clamped); the integral and the derivative filter are stored in",
            "  command units, so a gain change acts on future errors only and never steps",
            "  the stored terms. A jump of a scheduling variable is a jump of kp (b r - y):",
            "  feed smooth (filtered) scheduling variables.",
            "",
            "Units: reference, measurement and commands in degrees; time in seconds;",
            "  scheduling variables in the units of the sweep's grid.",
            "Timing: call gpcpid_init once, then gpcpid_step exactly once per GPCPID_TS s",
            "  with the sensor reading of that instant; the commands hold until the next",
            "  call. One gpcpid_state per autopilot instance."]
    hdr = _header(top, macros, decls)

    parts = [f"/* gpcpid_autopilot.c: generated by gpcpid {version} (gain schedule).\n"
             f" * Design hash: {h} */",
             _PRELUDE_C,
             _axis("gpcpid_sched_x", sc.x, "GPCPID_SCHED_NX"),
             _axis("gpcpid_sched_y", sc.y, "GPCPID_SCHED_NY")]
    # a parameter constant over the grid is that constant (as Schedule.values_at)
    const: dict[str, dict[str, float | None]] = {}
    for ch in chans:
        const[ch] = {}
        for k in SCHEDULE_PARAMS:
            tab = sc.tables[ch][k]
            const[ch][k] = constant_value(tab)
            if const[ch][k] is None:
                parts.append(_table(f"gpcpid_sched_{ch}_{k}", tab))
    parts.append(_CORE)
    parts.append(_PAIR if mode != "independent" else _UPDATE)
    any_var = any(v is None for c in const.values() for v in c.values())
    if any_var:
        parts.append(_CELL_FN)
        parts.append(_LERP_FN)
    if sc.tracking_time is None:
        parts.append(_TT_FN)
    fill = ["", "void gpcpid_schedule_params(gpcpid_real sx, gpcpid_real sy, "
            "gpcpid_pid_params *fin,", "                            gpcpid_pid_params "
            "*thruster)", "{"]
    if any_var:
        fill += ["    gpcpid_real tx;", "    gpcpid_real ty;", "    int i;", "    int i1;",
                 "    int j;", "    int j1;"]
    else:  # the same controller everywhere on the grid
        fill += ["    (void)sx;", "    (void)sy;"]
    if not any_var:
        pass
    elif nx > 1:
        fill += ["    i = sched_cell(gpcpid_sched_x, GPCPID_SCHED_NX, sx, &tx);",
                 "    i1 = i + 1;"]
    else:
        fill += ["    (void)sx;", "    tx = (gpcpid_real)0;", "    i = 0;", "    i1 = 0;"]
    if not any_var:
        pass
    elif ny > 1:
        fill += ["    j = sched_cell(gpcpid_sched_y, GPCPID_SCHED_NY, sy, &ty);",
                 "    j1 = j + 1;"]
    else:
        fill += ["    (void)sy;", "    ty = (gpcpid_real)0;", "    j = 0;", "    j1 = 0;"]
    for ch in CHANNELS:
        p = ch
        if ch not in chans:
            fill += [f"    {p}->{f} = (gpcpid_real)0;" for f in
                     ("kp", "ki", "kd", "tf", "ts", "b", "u_min", "u_max", "tt", "rate", "post",
                      "overflow")]
            fill += [f"    {p}->anti_windup = 0;", f"    {p}->derivative_on_error = 0;"]
            continue
        for k in SCHEDULE_PARAMS:
            cv = const[ch][k]
            if cv is None:
                fill.append(f"    {p}->{k} = sched_lerp(gpcpid_sched_{ch}_{k}, i, i1, j, j1, "
                            "tx, ty);")
            else:
                fill.append(f"    {p}->{k} = {_creal(cv)};")
        lo, hi = sc.limits[ch]
        fill += [f"    {p}->ts = {_creal(sc.Ts)};",
                 f"    {p}->u_min = {_creal(lo)};",
                 f"    {p}->u_max = {_creal(hi)};",
                 f"    {p}->rate = {_creal(sc.rate_limit.get(ch, math.inf))};",
                 f"    {p}->anti_windup = {aw};",
                 f"    {p}->derivative_on_error = {derr};"]
        if sc.tracking_time is None:
            fill.append(f"    {p}->tt = tracking_time({p}->kp, {p}->ki, {p}->kd, {p}->ts);")
        else:
            fill.append(f"    {p}->tt = {_creal(float(sc.tracking_time))};")
    fill += ["}"]
    parts.append("\n".join(fill))
    parts.append(_INIT_CH)
    parts.append(_init_fn(dict.fromkeys(chans, derr),
                          extra="    s->sched_x = gpcpid_sched_x[0];\n"
                                "    s->sched_y = gpcpid_sched_y[0];"))
    step = ["", f"gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y, "
                f"gpcpid_real {vx},",
            f"                            gpcpid_real {vy})",
            "{", "    gpcpid_commands u;", "    gpcpid_pid_params pf;",
            "    gpcpid_pid_params pt;",
            f"    if (!isnan({vx})) {{", f"        s->sched_x = {vx};", "    }",
            f"    if (!isnan({vy})) {{", f"        s->sched_y = {vy};", "    }",
            "    gpcpid_schedule_params(s->sched_x, s->sched_y, &pf, &pt);",
            "    u.fin = (gpcpid_real)0;", "    u.thruster = (gpcpid_real)0;",
            *_step_body(mode, chans, "&pf", "&pt"),
            "    return u;", "}", ""]
    if "thruster" not in chans:
        step.insert(step.index("    u.fin = (gpcpid_real)0;"), "    (void)pt;")
    parts.append("\n".join(step))
    src = "\n".join(parts)
    harness = _harness("gpcpid_step(&st, (gpcpid_real)r, (gpcpid_real)y, (gpcpid_real)s0, "
                       "(gpcpid_real)s1)", (sc.x_name, sc.y_name))
    files = {FILES[0]: hdr, FILES[1]: src, FILES[2]: harness}
    return _with_selftest(CExport(files=files, hash=h, mode=mode, channels=chans, schedule=sc,
                                  info=info), sc.Ts)


# ---------------------------------------------------------------------------------------
# files, compiler, harness


def write_export(export: CExport, out: str | Path) -> Path:
    """Write the export's files into ``out`` under the project's output rule
    (:mod:`gpcpid.files.outputs`: staged beside it and swapped in whole, under the output lock; an
    existing ``out`` may hold only a previous export, so no other ``.c`` file compiles with
    it). Raises :class:`InputError` before writing anything otherwise."""
    from gpcpid.files.outputs import staged_dir

    with staged_dir(out, "export") as tmp:
        for name, text in export.files.items():
            (tmp / name).write_text(text, encoding="ascii")
    return Path(out)


def compile_replay(src_dir: str | Path, exe: str | Path, *, cc: str = "cc",
                   cflags: Sequence[str] = STRICT_CFLAGS, defines: Sequence[str] = (),
                   timeout: float = 120.0) -> Path:
    """Compile every ``.c`` in ``src_dir`` into the program ``exe``
    (``cc CFLAGS DEFINES src_dir/*.c -lm -o exe``); raises :class:`InputError` (field
    ``--cc``) if the compiler is missing or fails (first line of its diagnostics)."""
    srcs = sorted(str(p) for p in Path(src_dir).glob("*.c"))
    if not srcs:
        raise InputError("export", "no .c files in the folder", str(src_dir))
    path = shutil.which(cc)
    if path is None:
        raise InputError("--cc", "C compiler not found", cc)
    cmd = [path, *cflags, *defines, *srcs, "-lm", "-o", str(exe)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise InputError("--cc", f"could not run the C compiler ({err.__class__.__name__})",
                         cc) from None
    if p.returncode != 0:
        first = next((ln for ln in (p.stderr + p.stdout).splitlines() if ln.strip()), "")
        raise InputError("--cc", f"compilation failed: {first.strip()[:300]}", cc)
    return Path(exe)


def run_replay(exe: str | Path, trace: str | Path, out_csv: str | Path, *,
               y0: float | None = None, timeout: float = 300.0) -> dict[str, np.ndarray]:
    """Run the compiled harness on ``trace`` and read its output (``t, u_fin, u_thruster``)."""
    import pandas as pd

    cmd = [str(exe), str(trace), str(out_csv)] + ([repr(float(y0))] if y0 is not None else [])
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise InputError("replay", f"could not run the harness ({err.__class__.__name__})",
                         str(exe)) from None
    if p.returncode != 0:
        msg = (p.stderr.strip().splitlines() or [f"exit code {p.returncode}"])[-1]
        raise InputError("replay", msg.replace("replay: error: ", ""), str(trace))
    df = pd.read_csv(out_csv)
    return {c: np.asarray(df[c], dtype=float) for c in ("t", "u_fin", "u_thruster")}


def verify_export(export: CExport, src_dir: str | Path, trace: str | Path, *, cc: str = "cc",
                  tol: float = TOLERANCE, y0: float | None = None) -> dict[str, Any]:
    """Compile ``src_dir`` (strict flags), replay ``trace`` and compare.

    Returns ``{"ok", "samples", "python": {...}, "trace": {...} or None}``: the differences
    (:func:`~gpcpid.export.replay.compare_commands`) of the C commands from the Python
    reference replay (strict IEEE; must agree to ``tol`` relative, sample by sample) and, for
    a design, from the trace's own ``u_fin``/``u_thruster`` (``u_thruster_command`` when the
    trace has it: an on/off thruster, whose modulator is not part of the export) -- the
    simulator kernel, which may fuse multiply-adds: must agree to ``tol`` relative to each
    channel's command range."""
    tr = read_trace(trace, export.trace_columns)
    with tempfile.TemporaryDirectory(prefix="gpcpid-verify-") as td:
        exe = compile_replay(src_dir, Path(td) / "replay", cc=cc)
        c = run_replay(exe, trace, Path(td) / "out.csv", y0=y0)
    if c["u_fin"].size != tr["t"].size:
        raise InputError("replay", "harness wrote a different number of rows",
                         (c["u_fin"].size, tr["t"].size))
    ref = export.reference(tr, y0)
    out: dict[str, Any] = {"samples": int(tr["t"].size), "tolerance": tol}
    ok = True
    py = {}
    for i, ch in enumerate(CHANNELS):
        d = compare_commands(c[f"u_{ch}"], ref[i])
        py[ch] = d
        ok &= d["max_rel"] <= tol and d["nonfinite_mismatch"] == 0
    out["python"] = py
    out["trace"] = None
    # with an on/off thruster (simulate thruster="pwpf") u_thruster is the valve and
    # u_thruster_command the autopilot's command before the modulator: compare with that
    col = {"fin": "u_fin", "thruster": ("u_thruster_command" if "u_thruster_command" in tr
                                        else "u_thruster")}
    out["trace_columns"] = col
    if export.kind == "design" and all(col[ch] in tr for ch in CHANNELS):
        tq = {}
        for ch in CHANNELS:
            d = compare_commands(c[f"u_{ch}"], tr[col[ch]])
            tq[ch] = d
            ok &= d["max_rel_range"] <= tol and d["nonfinite_mismatch"] == 0
        out["trace"] = tq
    out["ok"] = bool(ok)
    return out
