"""``gpcpid export``: flight code, the autopilot as dependency-free C99 with a replay harness
(:mod:`gpcpid.export`); takes ``gpcpid design``'s options (all but ``--json`` and
``--controller``)."""

from __future__ import annotations

import copy
import shutil
import sys
from pathlib import Path
from typing import Any

import click
from click.core import ParameterSource

from gpcpid.cli.design import build_design, design_cmd
from gpcpid.cli.root import guarded, warn
from gpcpid.cli.validate import resolve_vehicle
from gpcpid.errors import InputError
from gpcpid.files.outputs import check_out, locked_out

# (the exporter and the design (numba) are imported inside the command, so that gpcpid --help
# stays fast)

__all__ = ["export_cmd"]


def _design_options() -> list[click.Parameter]:
    """Copies of ``gpcpid design``'s options (all but ``--json`` and ``--controller``):
    ``gpcpid export`` takes them."""
    return [copy.copy(p) for p in design_cmd.params if p.name not in ("as_json", "controller")]


@click.command("export")
@click.option("--format", "fmt", type=str, default="c", show_default=True,
              help="Output language: c (C99).")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (gpcpid_autopilot.h, gpcpid_autopilot.c, gpcpid_replay.c).")
@click.option("--schedule", "schedule", type=str, default=None,
              help="schedule.csv of gpcpid sweep: export the gain schedule (instead of the "
                   "design of --condition).")
@click.option("--allow-unstable", "allow_unstable", is_flag=True,
              help="Export a schedule even with grid points the sweep found unstable.")
@click.option("--allow-failing-points", "allow_failing", is_flag=True,
              help="Export a schedule even with grid points whose design misses the "
                   "specification (schedule.csv {design}_meets_spec; a warning).")
@click.option("--no-limits", "no_limits", is_flag=True,
              help="No saturation, no rate limit (to replay a 'simulate --no-limits' trace).")
@click.option("--verify", "verify", type=str, default=None,
              help="TRACE.csv: compile the export with the system C compiler, replay the trace "
                   "and compare with the simulator (exit 1 if they differ).")
@click.option("--cc", "cc", type=str, default="cc", show_default=True,
              help="C compiler for --verify.")
@click.pass_context
@guarded
def export_cmd(ctx: click.Context, fmt: str, out: str, schedule: str | None,
               allow_unstable: bool, no_limits: bool, verify: str | None, cc: str,
               allow_failing: bool = False, **design_opts: Any) -> None:
    """Flight code: the autopilot as dependency-free C99, with a replay harness.

    Give --condition C [design flags] (the design of `gpcpid design`), --vehicle FILE
    --point NAME [design flags] (docs/vehicle.md) or --schedule schedule.csv (the gain
    schedule of `gpcpid sweep`). See docs/flight-code.md."""
    from gpcpid.export.c import FILES, write_export
    from gpcpid.export.harness import write_verified_export
    from gpcpid.export.replay import read_trace

    if fmt != "c":
        raise InputError("--format", "must be 'c' (C99)", fmt)
    opts = {p.name: p for p in _design_options() if p.name in design_opts}
    given = [name for name in opts
             if ctx.get_parameter_source(name) == ParameterSource.COMMANDLINE]
    flag = {name: max(p.opts, key=len) for name, p in opts.items()}
    check_out(out, "export")  # the output rule, before any work
    if verify is not None and not Path(verify).is_file():
        raise InputError("--verify", "trace file not found (a trace.csv of gpcpid simulate)",
                         verify)
    if verify is not None and shutil.which(cc) is None:
        raise InputError("--cc", "C compiler not found (--verify compiles the export)", cc)
    # the lock before the work, held to the end of --verify: a second export on --out is
    # refused at once and cannot replace the files this one verifies
    with locked_out(out, "export"):
        if schedule is None and allow_failing:
            raise InputError("--allow-failing-points", "only applies to --schedule")
        ex = _build_export(schedule, allow_unstable, no_limits, design_opts, given, opts, flag,
                           allow_failing)
        if verify is None:
            write_export(ex, out)
            click.echo(f"gpcpid export: wrote {out}/{{{','.join(FILES)}}}  ({ex.kind}, mode "
                       f"{ex.mode}, {ex.hash[:19]})")
            return
        read_trace(verify, ex.trace_columns)  # a bad trace fails before anything is written
        rep = write_verified_export(ex, out, verify, cc=cc)  # staged: an error leaves nothing
    click.echo(f"gpcpid export: wrote {out}/{{{','.join(FILES)}}}  ({ex.kind}, mode "
               f"{ex.mode}, {ex.hash[:19]})")
    _report_verify(rep, verify, ex.kind)


def _build_export(schedule: str | None, allow_unstable: bool, no_limits: bool,
                  design_opts: dict[str, Any], given: list[str], opts: dict[str, Any],
                  flag: dict[str, str], allow_failing: bool = False) -> Any:
    """The export of the schedule (``--schedule``) or of the design of ``--condition``."""
    from gpcpid.export.c import (
        controllers_for,
        design_export,
        feedforward_for,
        reference_model_for,
        schedule_export,
    )
    from gpcpid.export.schedule import read_schedule

    if schedule is not None:
        extra = [flag[n] for n in given if n not in ("ts", "actuators")]
        if extra:
            raise InputError("--schedule", "exports the sweep's designs; "
                             f"{', '.join(extra)} only apply to --condition", None)
        sched = read_schedule(schedule, actuators=design_opts.get("actuators", "both"),
                              Ts=design_opts.get("ts") if "ts" in given else None,
                              limits=not no_limits, allow_unstable=allow_unstable,
                              allow_failing_points=allow_failing)
        if sched.failing:
            warn("--schedule", f"{len(sched.failing)} of {sched.x.size * sched.y.size} grid "
                 f"points miss the specification, exported anyway (--allow-failing-points; "
                 f"first: {sched.failing[0]})")
        info = {"schedule": schedule, "design": design_opts.get("actuators", "both"),
                "limits": "off (--no-limits)" if no_limits else "actuator limits"}
        ex = schedule_export(sched, info=info)
    else:
        if "condition" not in given and design_opts.get("vehicle") is None:
            raise InputError("--condition", "give --condition C [design flags] (one design), "
                             "--vehicle FILE --point NAME [design flags] or --schedule "
                             "schedule.csv (the gain schedule)")
        if allow_unstable:
            raise InputError("--allow-unstable", "only applies to --schedule")
        resolved, veh, rec = resolve_vehicle(design_opts, set(given))
        design = build_design(**resolved)
        ctl = controllers_for(design, limits=not no_limits)
        if veh is not None and not no_limits:  # the vehicle's command rate limits, as simulate
            ctl = {ch: pid.replace(rate_limit=veh.rate_limits[ch]) if ch in veh.rate_limits
                   else pid for ch, pid in ctl.items()}
        info = {flag[n]: resolved.get(n, design_opts[n]) for n in opts
                if n in resolved or design_opts[n] is not None}
        if rec is not None:
            info["vehicle"] = (f"{rec['file']} point={rec['point']} qbar={rec['qbar']!r} "
                               f"speed={rec['speed']!r} altitude={rec['altitude']!r}")
        pl = getattr(design, "plant", None)
        if pl is not None:
            info["plant"] = f"A1={pl.A1!r} A2={pl.A2!r} KA3={pl.KA3!r}"
        info["limits"] = "off (--no-limits)" if no_limits else "actuator limits"
        ex = design_export(ctl, reference_model=reference_model_for(design), info=info,
                           feedforward=feedforward_for(design))
    return ex


def _report_verify(rep: dict[str, Any], verify: str, kind: str = "design") -> None:
    """``--verify``: print the comparison (exit 1 if it fails)."""
    py = rep["python"]
    click.echo(f"verify {verify}: {rep['samples']} samples; C vs Python controller (strict "
               "IEEE): " + ", ".join(f"{ch} max rel {d['max_rel']:.3g} ({d['exact']} exact)"
                                     for ch, d in py.items()))
    if rep["trace"] is not None:
        click.echo("verify: C vs simulator trace (kernel with fused multiply-add): "
                   + ", ".join(f"{ch} max |diff| {d['max_abs']:.3g} = {d['max_rel_range']:.3g}"
                               " of its range" for ch, d in rep["trace"].items()))
    if not rep["ok"]:
        hint = ("flown with this schedule: gpcpid fly --schedule, the same actuators"
                if kind == "schedule" else "simulated with this design: the same design "
                "flags, horizons and reference model included")
        click.echo(f"gpcpid: error: verify: the C commands differ from the simulator by more "
                   f"than {rep['tolerance']:g} (was the trace {hint}?)", err=True)
        sys.exit(1)
    click.echo(f"verify: PASS (tolerance {rep['tolerance']:g})")


export_cmd.params.extend(_design_options())
