"""Command-line interface. Parses, builds library objects, calls the library, prints.

Every bad input ends with one line ``gpcpid: error: <field>: <what is allowed>`` on stderr
and exit code 2 (no traceback, nothing half-written).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from typing import Any

import click

from gpcpid.cli.validate import (
    DESIGN_FLAGS,
    TUNE_FLAGS,
    check_campaign,
    check_cluster,
    check_design,
    check_reference,
    check_reproduce,
    check_simulate,
    check_sweep,
    check_tune,
    flag_errors,
    flag_names,
    usage_line,
)
from gpcpid.errors import InputError

__all__ = ["main"]


def _fail(msg: str) -> None:
    click.echo(f"gpcpid: error: {msg}", err=True)
    sys.exit(2)


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn :class:`InputError` (and click usage errors) into one line + exit code 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except InputError as err:
            _fail(str(err))
        return None

    return wrapper


class _Group(click.Group):
    def main(self, *args: Any, **kwargs: Any) -> Any:  # one-line usage errors, exit 2
        kwargs.setdefault("standalone_mode", False)
        from gpcpid.files.outputs import cli_guard

        def run() -> Any:
            try:
                return super(_Group, self).main(*args, **kwargs)
            except click.exceptions.Exit as e:
                sys.exit(e.exit_code)
            except click.exceptions.Abort:
                _fail("aborted")
            except click.UsageError as e:
                _fail(usage_line(e))
            return None

        # signals, full disk, permission and worker errors: one line, non-zero exit code
        res, code = cli_guard(run, lambda line: click.echo(f"gpcpid: error: {line}", err=True))
        if code is not None:
            sys.exit(code)
        return res


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="gpcpid")
def main() -> None:
    """gpcpid: GPC-based PID design and exact simulation for dual-actuator roll autopilots."""


# ---- design / tune commands (core) ----

def _emit(data: dict[str, Any], as_json: bool, table: Callable[[dict[str, Any]], str]) -> None:
    from gpcpid.files.jsonio import dumps

    click.echo(dumps(data) if as_json else table(data))


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def _channel_table(name: str, ch: dict[str, Any]) -> list[str]:
    g, mg, dm, rd = ch["gains"], ch.get("margins", {}), ch["discrete"], ch["reduced"]
    lines = [f"[{name}]",
             f"  reduced   num={[_fmt(v) for v in rd['num']]} den={[_fmt(v) for v in rd['den']]}"
             f" delay={_fmt(rd['delay'])} s",
             f"  discrete  b1={_fmt(dm['b1'])} b2={_fmt(dm['b2'])} a1={_fmt(dm['a1'])}"
             f" a2={_fmt(dm['a2'])} h={dm['h']}",
             f"  gains     kp={_fmt(g['kp'])} ki={_fmt(g['ki'])} kd={_fmt(g['kd'])}"
             f" tf={_fmt(g['tf'])}"]
    if mg:
        lines.append(f"  margins   GM={_fmt(mg['gain_db'])} dB  PM={_fmt(mg['phase_deg'])} deg"
                     f"  DM={_fmt(mg['delay_s'])} s  wc={_fmt(mg['wc'])} rad/s")
    return lines


def _design_table(d: dict[str, Any]) -> str:
    pl = d["plant"]
    lines = [f"gpcpid design: condition={d['condition']} Ts={d['Ts']} p={d['p']} m={d['m']}"
             f"  A1={pl['A1']} A2={pl['A2']} KA3={pl['KA3']}"]
    for name, ch in d["channels"].items():
        lines += _channel_table(name, ch)
    lp = d.get("loop")
    if lp:
        mg = lp["margins"]
        lines.append(f"[loop at the sensor] GM={_fmt(mg['gain_db'])} dB  PM={_fmt(mg['phase_deg'])}"
                     f" deg  DM={_fmt(mg['delay_s'])} s  closed-loop spectral radius="
                     f"{lp['spectral_radius']:.9f} ({'stable' if lp['stable'] else 'UNSTABLE'})")
        if "ms" in lp:
            lines.append(f"  Ms={_fmt(lp['ms'])}  Mt={_fmt(lp.get('mt'))}")
    tun = d.get("tuning")
    if tun:
        tgt = tun.get("ms_target")
        lines.append(f"[tuning] weights={tun['weights']} allocation={d.get('allocation')} "
                     f"integral={d.get('integral')}"
                     + (f" ms_target={_fmt(tgt)}" if tgt is not None else "")
                     + f"  ki={_fmt(tun['ki'])}")
    if d.get("time_optimal_s") is not None:
        rm = d.get("reference_model")
        lines.append(f"[bounds] time-optimal 20 deg step: {_fmt(d['time_optimal_s'])} s"
                     + (f"  reference model accel={_fmt(rm['accel'])} deg/s^2" if rm else
                        "  no reference model"))
    return "\n".join(lines)


_P = click.option("--p", "p", type=int, default=None,
                  help="Prediction horizon (samples) [automatic weights: chosen among (30, 6) "
                       "and (80, 4); manual: 30].")
_M = click.option("--m", "m", type=int, default=None,
                  help="Control horizon (samples), 1 <= m <= p [automatic: chosen; manual: 6].")
_TS = click.option("--ts", "ts", type=float, default=0.01, show_default=True,
                   help="Sample time [s].")
_JSON = click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")


@main.command("design")
@click.option("--condition", type=str, default="high", show_default=True,
              help="Flight condition: high, middle or low.")
@click.option("--actuators", type=str, default="both", show_default=True,
              help="both, fin or thruster.")
@_P
@_M
@_TS
@click.option("--r-fin", "r_fin", type=float, default=None,
              help="Move weight R of the fin channel (default per condition, paper Tables 3-4).")
@click.option("--r-thruster", "r_thruster", type=float, default=None,
              help="Move weight R of the thruster channel (default per condition).")
@click.option("--reduction", type=str, default="dominant", show_default=True,
              help="Order reduction: dominant, half_rule or frequency.")
@click.option("--numerator", type=str, default="lump", show_default=True,
              help="Treatment of b1 z + b2: lump (DC-preserving) or filter (paper literal).")
@click.option("--weights", type=str, default=None,
              help="auto (largest integral gain with Ms <= --ms on the full-order loop) or "
                   "manual (the weight flags; implied by any of them) [auto].")
@click.option("--ms", "ms", type=float, default=1.6, show_default=True,
              help="Maximum-sensitivity target of the automatic weights.")
@click.option("--allocation", type=str, default=None,
              help="joint (one cost over both actuators) or independent (two SISO designs "
                   "summed, the paper's) [joint with automatic weights, else independent].")
@click.option("--integral", type=str, default=None,
              help="Which actuator holds the pair's single integral: fin, thruster, or "
                   "separate (one per channel) [fin with automatic weights, else separate].")
@click.option("--q-integral", "q_integral", type=float, default=None,
              help="Manual weights: integral weight of Q [1e-5].")
@click.option("--kappa", "kappa", type=float, default=None,
              help="Manual weights: scale of the normalised Q [1e-5].")
@click.option("--q-scale", "q_scale", type=str, default=None,
              help="Manual weights: normalized (Q / (b1+b2)^2) or absolute [normalized].")
@click.option("--reference-model", "reference_model", type=str, default="auto",
              show_default=True,
              help="auto (time-optimal trajectory at half the authority with automatic "
                   "weights, none with manual ones), none, or a fraction in (0, 1] of the "
                   "actuators' authority.")
@_JSON
@guarded
@flag_errors(DESIGN_FLAGS)
def design_cmd(condition: str, actuators: str, p: int | None, m: int | None, ts: float,
               r_fin: float | None, r_thruster: float | None, reduction: str, numerator: str,
               weights: str | None, ms: float, allocation: str | None, integral: str | None,
               q_integral: float | None, kappa: float | None, q_scale: str | None,
               reference_model: str, as_json: bool) -> None:
    """Design the GPC-based PID of each actuator for a flight condition."""
    d = _build_design(condition=condition, actuators=actuators, p=p, m=m, ts=ts, r_fin=r_fin,
                      r_thruster=r_thruster, reduction=reduction, numerator=numerator,
                      weights=weights, ms=ms, allocation=allocation, integral=integral,
                      q_integral=q_integral, kappa=kappa, q_scale=q_scale,
                      reference_model=reference_model)
    _emit(d.to_dict(), as_json, _design_table)


def _reference_authority(spec: str) -> float | str | None:
    if spec in ("auto", "none"):
        return None if spec == "none" else "auto"
    try:
        x = float(spec)
    except ValueError:
        raise InputError("--reference-model", "must be auto, none or a number in (0, 1]",
                         spec) from None
    if not (x > 0 and x <= 1):
        raise InputError("--reference-model", "must be auto, none or a number in (0, 1]", spec)
    return x


def _build_design(**opts: Any) -> Any:
    """The ``AutopilotDesign`` of ``gpcpid design``'s options (keyword = option name, ``--json``
    excluded); ``gpcpid export`` takes the same options and builds its design here."""
    from gpcpid.gpc.channel import design_autopilot
    from gpcpid.plant import condition as make_condition

    check_design(opts["condition"], opts["actuators"], opts["ts"], opts.get("r_fin"),
                 opts.get("r_thruster"))
    extra = {k: opts[k] for k in ("q_integral", "kappa", "q_scale") if opts.get(k) is not None}
    return design_autopilot(make_condition(opts["condition"]), opts["actuators"], p=opts["p"],
                            m=opts["m"], Ts=opts["ts"], R_fin=opts["r_fin"],
                            R_thruster=opts["r_thruster"], reduction=opts["reduction"],
                            numerator=opts["numerator"], weights=opts.get("weights"),
                            ms=opts.get("ms", 1.6), allocation=opts.get("allocation"),
                            integral=opts.get("integral"),
                            reference_authority=_reference_authority(
                                opts.get("reference_model", "auto")), **extra)


def _tune_table(d: dict[str, Any]) -> str:
    pl = d["plant"]
    lines = [f"gpcpid tune: method={d['method']} Ts={d['Ts']}  plant num={pl['num']}"
             f" den={pl['den']} delay={pl['delay']} s"]
    if "ultimate" in d:
        lines.append(f"  ultimate  ku={_fmt(d['ultimate']['ku'])} tu={_fmt(d['ultimate']['tu'])} s")
    if d.get("reduced") is not None and d.get("discrete") is not None:
        lines += _channel_table("controller", d)
    else:
        g = d["gains"]
        lines += ["[controller]", f"  gains     kp={_fmt(g['kp'])} ki={_fmt(g['ki'])}"
                  f" kd={_fmt(g['kd'])} tf={_fmt(g['tf'])}"]
    tu, mg = d.get("tuning"), d.get("margins", {})
    if tu:
        ratio = d.get("ki_ratio_migo")
        lines.append(f"  loop      {'stable' if mg.get('stable') else 'UNSTABLE'}"
                     f"  Ms={_fmt(tu['ms'])} (target {_fmt(tu['ms_target'])})"
                     f"  Mt={_fmt(tu['mt'])}  weights={tu['weights']}")
        lines.append(f"  ki/ki_migo={_fmt(ratio)} (MIGO ki={_fmt(d.get('ki_migo'))} at "
                     f"Ms <= {_fmt(d.get('ms_migo'))})")
    return "\n".join(lines)


@main.command("tune")
@click.option("--tf", "tf_expr", type=str, required=True,
              help='Plant as a rational function of s, e.g. "2*(s+0.5)/(s*(s+1)^2)".')
@click.option("--delay", type=float, default=0.0, show_default=True, help="Dead time [s].")
@_TS
@click.option("--method", type=str, required=True, help="gpc, zn, simc, amigo or migo.")
@click.option("--ms", "ms", type=float, default=1.6, show_default=True,
              help="Maximum sensitivity target: the gpc design's (automatic weights), migo's, "
                   "and the ki_migo reference of every method.")
@click.option("--weights", type=str, default=None,
              help="gpc weights: auto (searched for --ms; the default) or manual (implied by "
                   "any weight flag).")
@click.option("--p", "p", type=int, default=None,
              help="Prediction horizon (gpc; default: searched among 30 and 80 with auto "
                   "weights, 30 with manual).")
@click.option("--m", "m", type=int, default=None, help="Control horizon (gpc), 1 <= m <= p.")
@click.option("--r", "r", type=float, default=None, help="Move weight R (gpc, manual).")
@click.option("--q-integral", "q_integral", type=float, default=None,
              help="Integral weight of the normalised Q (gpc, manual).")
@click.option("--kappa", "kappa", type=float, default=None,
              help="Error weight of the normalised Q (gpc, manual).")
@click.option("--q-scale", "q_scale", type=str, default=None,
              help="normalized or absolute Q (gpc, manual).")
@click.option("--reduction", "reduction", type=str, default=None,
              help="Order reduction for gpc and simc: dominant (default), half_rule or "
                   "frequency (needed for right-half-plane poles).")
@click.option("--kind", type=str, default=None,
              help="Table row: p, pi or pid for zn; pi or pid for amigo (default pid).")
@click.option("--tau-c", "tau_c", type=float, default=None,
              help="SIMC closed-loop time constant [s] (default: the effective delay).")
@_JSON
@guarded
@flag_errors(TUNE_FLAGS)
def tune_cmd(tf_expr: str, delay: float, ts: float, method: str, ms: float,
             weights: str | None, p: int | None, m: int | None, r: float | None,
             q_integral: float | None, kappa: float | None, q_scale: str | None,
             reduction: str | None, kind: str | None, tau_c: float | None,
             as_json: bool) -> None:
    """Tune a PID for any plant given as an expression in s."""
    from gpcpid.tuning.tune import tune

    check_tune(click.get_current_context(), tf_expr, method, delay, ts)
    with flag_names({"ms": "--ms", "weights": "--weights", "q_integral": "--q-integral",
                     "kappa": "--kappa", "q_scale": "--q-scale", "reduction": "--reduction",
                     "R": "--r", "p": "--p", "m": "--m", "kind": "--kind",
                     "tau_c": "--tau-c"}):
        res = tune(tf_expr, delay=delay, Ts=ts, method=method, ms=ms, weights=weights, p=p,
                   m=m, R=r, q_integral=q_integral, kappa=kappa, q_scale=q_scale,
                   reduction=reduction, kind=kind, tau_c=tau_c)
    _emit(res, as_json, _tune_table)


# ---- simulate / campaign commands (simulator) ----

_SIM_FLAGS = {"plant.condition": "--condition", "design.actuators": "--actuators",
              "design.p": "--p", "design.m": "--m", "simulation.duration": "--duration",
              "simulation.reference": "--reference", "simulation.noise_var": "--noise",
              "simulation.seed": "--seed", "simulation.limits": "--no-limits",
              **{f"thruster.{k}": v for k, v in {
                  "model": "--thruster", "km": "--km", "tm": "--tm", "u_on": "--u-on",
                  "u_off": "--u-off", "min_on": "--min-on", "substeps": "--substeps"}.items()}}


def _flag_error(err: Any, given: dict[str, Any]) -> Any:
    """Name the command-line flag in an error about a value that came from that flag (else
    the scenario key)."""
    from gpcpid.errors import InputError

    field = getattr(err, "field", "")
    if field in ("reference", "duration", "noise_var", "seed"):  # simulate()'s own names
        field = f"simulation.{field}"
    if field in _SIM_FLAGS and given.get(field) is not None:
        return InputError(_SIM_FLAGS[field], err.allowed, err.got)
    if field != getattr(err, "field", ""):
        return InputError(field, err.allowed, err.got)
    return err


def _thruster_options(axes: bool = False) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    from gpcpid.cli.thruster_flags import thruster_options

    return thruster_options(axes)


@main.command("simulate")
@click.argument("scenario", required=False, type=str)
@click.option("--condition", type=str, default=None,
              help="Flight condition: high, middle or low [scenario or high].")
@click.option("--actuators", type=str, default=None, help="both, fin or thruster [both].")
@click.option("--p", "p", type=int, default=None, help="Prediction horizon [30].")
@click.option("--m", "m", type=int, default=None, help="Control horizon [6].")
@click.option("--duration", type=float, default=None, help="Simulated time [s] [200].")
@click.option("--reference", type=str, default=None,
              help="step:AMP[:T0], ramp:SLOPE[:T0], square:AMP:PERIOD[:T0] or csv:PATH "
                   "[step:20].")
@click.option("--no-limits", "no_limits", is_flag=True, default=False,
              help="Remove every saturation and rate limit (linear loop).")
@click.option("--noise", "noise", type=float, default=None,
              help="Variance [deg^2] of the Gaussian measurement noise [0].")
@click.option("--disturbance", is_flag=True, default=False,
              help="The paper's input disturbances: 1 deg on the fin input and 0.3 deg on the "
                   "thruster input at t = 100 s.")
@click.option("--seed", type=int, default=None, help="Noise seed [0].")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (trace.csv, metrics.json, design.json, roll.png).")
@_thruster_options()
@guarded
@flag_errors({"out": "--out"})
def simulate_cmd(scenario: str | None, condition: str | None, actuators: str | None,
                 p: int | None, m: int | None, duration: float | None, reference: str | None,
                 no_limits: bool, noise: float | None, disturbance: bool, seed: int | None,
                 out: str, thruster: str | None = None, km: float | None = None,
                 tm: float | None = None, u_on: float | None = None, u_off: float | None = None,
                 min_on: float | None = None, substeps: int | None = None) -> None:
    """Simulate the closed roll loop (exact sampled-data, both actuators) and write DIR."""
    from gpcpid.errors import InputError
    from gpcpid.scenarios.runner import write_scenario_outputs
    from gpcpid.scenarios.schema import Scenario, load_scenario

    sc = load_scenario(scenario) if scenario else Scenario()
    over: dict[str, Any] = {"plant.condition": condition, "design.actuators": actuators,
                            "design.p": p, "design.m": m, "simulation.duration": duration,
                            "simulation.reference": reference, "simulation.noise_var": noise,
                            "simulation.seed": seed}
    from gpcpid.cli.thruster_flags import thruster_overrides

    over.update(thruster_overrides(thruster, km=km, tm=tm, u_on=u_on, u_off=u_off,
                                   min_on=min_on, substeps=substeps))
    if no_limits:
        over["simulation.limits"] = False
    if disturbance:
        over.update({"disturbance.paper": True, "disturbance.fin": 0.0,
                     "disturbance.thruster": 0.0, "disturbance.moment": 0.0})
    try:
        sc = sc.with_overrides(**over)
        check_simulate(sc, out, over)  # sizes, disk, --out rule: before any work
        met = write_scenario_outputs(sc, out)
    except InputError as err:
        raise _flag_error(err, over) from None
    div = " DIVERGED" if met["diverged"] else ""
    click.echo(f"gpcpid simulate: wrote {out}/{{trace.csv,metrics.json,design.json,roll.png}}"
               f"  IAE={met['iae']:.6g}  overshoot={met['overshoot']:.4g}%{div}"
               + (f"  firings={met['thruster_firings']:.0f}"
                  f" on-time={met['thruster_on_time_s']:.4g}s"
                  if met.get("thruster_firings") == met.get("thruster_firings") else ""))


@main.command("campaign")
@click.option("--runs", type=int, required=True, help="Number of Monte Carlo runs.")
@click.option("--condition", type=str, default="high", show_default=True,
              help="Nominal flight condition (design point): high, middle or low.")
@click.option("--actuators", type=str, default="both", show_default=True,
              help="both, fin or thruster.")
@click.option("--p", "p", type=int, default=30, show_default=True, help="Prediction horizon.")
@click.option("--m", "m", type=int, default=6, show_default=True, help="Control horizon.")
@click.option("--duration", type=float, default=200.0, show_default=True,
              help="Simulated time per run [s].")
@click.option("--reference", type=str, default="step:20", show_default=True,
              help="Reference signal (as for simulate).")
@click.option("--uncertainty", type=float, default=0.3, show_default=True,
              help="A1 and A2 dispersed uniformly by +-this fraction around the condition.")
@click.option("--noise", "noise", type=float, default=0.0, show_default=True,
              help="Measurement-noise variance [deg^2].")
@click.option("--disturbance", is_flag=True, default=False,
              help="The paper's input disturbances at t = 100 s.")
@click.option("--no-limits", "no_limits", is_flag=True, default=False,
              help="Remove every saturation and rate limit.")
@click.option("--seed", type=int, default=0, show_default=True, help="Campaign seed.")
@click.option("--chunk-size", "chunk_size", type=int, default=2048, show_default=True,
              help="Runs per chunk (memory bound; results do not depend on it).")
@click.option("--workers", type=int, default=None,
              help="Run on a new local Dask cluster with N worker processes (default: in this "
                   "process).")
@click.option("--scheduler", type=str, default=None,
              help="Run on the existing Dask cluster at tcp://HOST:PORT.")
@click.option("--quiet", is_flag=True, default=False, help="No progress bar.")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (runs.parquet, summary.json).")
@_thruster_options()
@guarded
@flag_errors(DESIGN_FLAGS)
def campaign_cmd(runs: int, condition: str, actuators: str, p: int, m: int, duration: float,
                 reference: str, uncertainty: float, noise: float, disturbance: bool,
                 no_limits: bool, seed: int, chunk_size: int, quiet: bool, out: str,
                 workers: int | None = None, scheduler: str | None = None,
                 thruster: str | None = None, km: float | None = None, tm: float | None = None,
                 u_on: float | None = None, u_off: float | None = None,
                 min_on: float | None = None, substeps: int | None = None) -> None:
    """Monte Carlo campaign: the nominal design on dispersed plants; writes DIR.

    DIR/runs.parquet is a dataset of parts, one per chunk; rerunning the same command on DIR
    resumes it (finished chunks are kept), a different campaign on DIR is refused."""
    from gpcpid.campaign.run import MAX_RUNS, CampaignSpec
    from gpcpid.cli.thruster_flags import thruster_from_flags
    from gpcpid.errors import InputError, check_int_range
    from gpcpid.files.outputs import OutputLock, check_out
    from gpcpid.gpc.channel import ACTUATOR_SETS, design_autopilot
    from gpcpid.plant import condition as make_condition
    from gpcpid.sim.signals import Disturbances, parse_reference

    check_int_range("--runs", runs, 1, MAX_RUNS)
    check_int_range("--chunk-size", chunk_size, 1, MAX_RUNS)
    check_int_range("--seed", seed, 0, 2**64 - 1)
    if actuators not in ACTUATOR_SETS:
        raise InputError("--actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)
    if not 0.0 <= uncertainty < 1.0:
        raise InputError("--uncertainty", "must be a relative dispersion in [0, 1)",
                         uncertainty)
    if not noise >= 0.0 or noise == float("inf"):
        raise InputError("--noise", "variance must be a finite number >= 0", noise)
    if not 0.0 < duration < float("inf"):
        raise InputError("--duration", "must be a finite number > 0", duration)
    try:
        ref = parse_reference(reference)
    except InputError as err:
        raise InputError("--reference", err.allowed, err.got) from None
    check_out(out, "campaign")
    check_reference(ref, duration, 0.01, "--reference")  # before the design (seconds)
    check_cluster(workers, scheduler)
    # lock --out now (a second driver is refused at once); released when the command ends
    click.get_current_context().call_on_close(OutputLock(out, "campaign", "--out").acquire()
                                              .release)
    try:
        plant = make_condition(condition)
    except InputError as err:
        raise InputError("--condition", err.allowed, err.got) from None
    with flag_names(DESIGN_FLAGS):
        design = design_autopilot(plant, actuators, p=p, m=m)
    spec = CampaignSpec(plant=plant, controllers={ch: cd.pid() for ch, cd in
                                                  design.channels.items()},
                        runs=runs, seed=seed, uncertainty=uncertainty, duration=duration,
                        reference=ref, noise_var=noise,
                        disturbances=Disturbances.paper() if disturbance else Disturbances(),
                        limits=not no_limits, reference_model=design.reference_model,
                        **thruster_from_flags(thruster, km=km, tm=tm, u_on=u_on, u_off=u_off,
                                              min_on=min_on, substeps=substeps))
    from gpcpid.campaign.directory import run_campaign_dir, summary_line

    if workers is not None:
        check_int_range("--workers", workers, 1, 1024)
    check_campaign(spec, out)  # one run in-process: whatever a worker would refuse
    gains = {ch: cd.gains.to_dict() for ch, cd in design.channels.items()}
    summ = run_campaign_dir(spec, out, chunk_size=chunk_size, workers=workers,
                            scheduler=scheduler, progress=not quiet,
                            on_repair=lambda msg: click.echo(f"gpcpid: {msg}", err=True),
                            summary_extra={"definition": spec.to_definition(),
                                           "design": {"condition": condition,
                                                      "actuators": actuators, "p": p, "m": m,
                                                      "gains": gains,
                                                      "reference_model": (
                                                          None if design.reference_model
                                                          is None else
                                                          design.reference_model.to_dict())}})
    click.echo(summary_line(summ), err=True)
    click.echo(f"gpcpid campaign: {runs} runs, {summ['diverged']} diverged; wrote "
               f"{out}/runs.parquet and {out}/summary.json")

# ---- reproduce command ----

@main.command("reproduce")
@click.option("--out", "out", type=click.Path(file_okay=False), required=True,
              help="Output directory (claims.json, report.html, report.md, figures/).")
@click.option("--only", type=str, default=None,
              help="Comma-separated subset of E1..E8, e.g. E1,E6 (default: all).")
@click.option("--duration", type=float, default=None,
              help="Length of every run [s] (default 200; event times scale for shorter runs).")
@click.option("--condition", type=str, default=None,
              help="Flight condition of E5-E8: high (default), middle or low.")
@click.option("--zn-mode", "zn_mode", type=str, default=None,
              help="Ziegler-Nichols on two actuators: both (default), fin or split.")
@click.option("--anti-windup", "anti_windup", type=str, default=None,
              help="Anti-windup of every PID: back-calculation (default), conditional, none.")
@click.option("--energy", type=str, default=None,
              help="Headline energy definition: integral (default), mean, sum, integral_rad.")
@click.option("--weights", type=str, default=None,
              help="GPC-PID weights: auto (default: largest integral gain at the Ms target) or "
                   "manual (the previous default weights in the paper's literal loop).")
@click.option("--allocation", type=str, default=None,
              help="Two actuators: joint (default with auto weights) or independent.")
@click.option("--ms", type=float, default=None,
              help="Ms target of the automatic weights (default 1.6).")
@click.option("--zn-reference-model", "zn_reference_model", is_flag=True,
              help="Feed the ZN-PID the GPC-PID's reference model too (default: raw step).")
@click.option("--no-sensitivity", "no_sensitivity", is_flag=True,
              help="Skip re-running each experiment under the other readings of the open "
                   "points.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@guarded
@flag_errors(DESIGN_FLAGS)
def reproduce_cmd(out: str, only: str | None, duration: float | None, condition: str | None,
                  zn_mode: str | None, anti_windup: str | None, energy: str | None,
                  weights: str | None, allocation: str | None, ms: float | None,
                  zn_reference_model: bool, no_sensitivity: bool, quiet: bool) -> None:
    """Run the paper's experiments E1-E8: figures, data, claims.json and reports."""
    from gpcpid.report import ReproduceOptions, reproduce

    check_reproduce(out, duration)
    kw: dict[str, Any] = {k: v for k, v in {
        "duration": duration, "condition": condition, "zn_mode": zn_mode,
        "anti_windup": anti_windup, "energy": energy, "weights": weights,
        "allocation": allocation, "ms": ms}.items() if v is not None}
    if zn_reference_model:
        kw["zn_reference_model"] = True
    if no_sensitivity:
        kw["sensitivity"] = False
    opt = ReproduceOptions(**kw)
    claims = reproduce(out, only=only, options=opt, progress=not quiet,
                       command="gpcpid " + " ".join(sys.argv[1:]))
    for c in claims:
        verdict = {True: "holds", False: "does NOT hold", None: "not checkable"}[c.holds]
        click.echo(f"{c.id}: {verdict}")
    from pathlib import Path

    click.echo(f"wrote {Path(out) / 'claims.json'}, report.html, report.md, figures/")


# ---- sweep command ----

@main.command("sweep")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (sweep.csv, schedule.csv, heatmaps.png, sweep.json).")
@click.option("--a1", "a1", type=str, default=None,
              help="A1 axis LO:HI:N[:log] (aero grid; default 0.02:20:8:log).")
@click.option("--a2", "a2", type=str, default=None,
              help="A2 axis LO:HI:N[:log] (aero grid; default 0.1:1:8:log).")
@click.option("--ka3", "ka3", type=float, default=0.35, show_default=True,
              help="Thruster effectiveness K*A3 (aero grid).")
@click.option("--qbar", "qbar", type=str, default=None,
              help="Dynamic pressure axis [Pa] (physical grid; default 100:100000:8:log).")
@click.option("--speed", "speed", type=str, default=None,
              help="Speed axis [m/s] (physical grid; default 150:900:8).")
@_P
@_M
@_TS
@click.option("--r-fin", "r_fin", type=float, default=125.0, show_default=True,
              help="Move weight R of the fin channel.")
@click.option("--r-thruster", "r_thruster", type=float, default=250.0, show_default=True,
              help="Move weight R of the thruster channel.")
@click.option("--duration", type=float, default=200.0, show_default=True,
              help="Simulated time per point [s].")
@click.option("--step", "step", type=float, default=20.0, show_default=True,
              help="Reference step [deg].")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Processes designing the grid points in parallel (1: in this process).")
@click.option("--no-plot", "no_plot", is_flag=True, help="Skip heatmaps.png.")
@click.option("--pwpf", "pwpf", is_flag=True, default=False,
              help="Sweep the PWPF modulator's settings instead (--km --tm --u-on --u-off as "
                   "axes) at one condition: pwpf_sweep.csv, pwpf_tradeoff.png, pwpf_sweep.json.")
@click.option("--condition", "condition", type=str, default=None,
              help="Flight condition of the --pwpf sweep: high, middle or low [high].")
@click.option("--actuators", "actuators", type=str, default=None,
              help="Actuators of the --pwpf sweep: both or thruster [both].")
@click.option("--noise", "noise", type=float, default=None,
              help="Measurement-noise variance [deg^2] of the --pwpf sweep [0].")
@_thruster_options(axes=True)
@guarded
@flag_errors(DESIGN_FLAGS)
def sweep_cmd(out: str, a1: str | None, a2: str | None, ka3: float, qbar: str | None,
              speed: str | None, p: int, m: int, ts: float, r_fin: float, r_thruster: float,
              duration: float, step: float, workers: int, no_plot: bool, pwpf: bool = False,
              condition: str | None = None, actuators: str | None = None,
              noise: float | None = None,
              thruster: str | None = None, km: str | None = None, tm: str | None = None,
              u_on: str | None = None, u_off: str | None = None, min_on: float | None = None,
              substeps: int | None = None) -> None:
    """Flight-envelope sweep: gain schedule, margins, IAE and energy split over a grid
    (--pwpf: a sweep over the PWPF modulator's settings instead)."""
    from gpcpid.cli.thruster_flags import pwpf_sweep_command, sweep_thruster

    pw = {"km": km, "tm": tm, "u_on": u_on, "u_off": u_off, "min_on": min_on,
          "substeps": substeps}
    if pwpf:
        if any(v is not None for v in (a1, a2, qbar, speed)):
            raise InputError("--pwpf", "sweeps the modulator's settings at one --condition; "
                             "--a1/--a2/--qbar/--speed are for the envelope sweep")
        click.echo(pwpf_sweep_command(out, thruster=thruster, condition=condition or "high",
                                      actuators=actuators or "both", p=p, m=m, ts=ts,
                                      duration=duration, step=step,
                                      noise=0.0 if noise is None else noise,
                                      plot=not no_plot, **pw))
        return
    for flag, v in (("--condition", condition), ("--actuators", actuators), ("--noise", noise)):
        if v is not None:
            raise InputError(flag, "is an option of the --pwpf sweep (the envelope sweep's "
                             "grid sets the plant)", v)
    thr = sweep_thruster(thruster, **pw)
    from gpcpid.sweeps.envelope import SweepConfig, parse_axis, run_sweep

    physical = qbar is not None or speed is not None
    if physical and (a1 is not None or a2 is not None):
        raise InputError("grid", "give --a1/--a2 (aero grid) or --qbar/--speed (physical), "
                                 "not both")
    if physical:
        x = parse_axis("qbar", "100:100000:8:log" if qbar is None else qbar)
        y = parse_axis("speed", "150:900:8" if speed is None else speed)
    else:
        x = parse_axis("A1", "0.02:20:8:log" if a1 is None else a1, positive=False)
        y = parse_axis("A2", "0.1:1:8:log" if a2 is None else a2, positive=False)
    check_sweep(out, ts, p, m, r_fin, r_thruster, ka3, duration, x.n * y.n)
    cfg = SweepConfig(grid="physical" if physical else "aero", x=x, y=y, KA3=ka3, p=p, m=m,
                      Ts=ts, R_fin=r_fin, R_thruster=r_thruster, duration=duration, step=step,
                      **thr)
    df = run_sweep(out, cfg, workers=workers, progress=sys.stderr.isatty(), plot=not no_plot)
    n_fail = int(df["fin_fails"].sum())
    click.echo(f"gpcpid sweep: {len(df)} points ({cfg.grid} grid {x.name} x {y.name}); "
               f"fin alone cannot hold the loop at {n_fail}; two actuators fail at "
               f"{int(df['both_fails'].sum())}; wrote {out}/sweep.csv, schedule.csv"
               + ("" if no_plot else ", heatmaps.png") + ", sweep.json")


# ---- serve command ----

@main.command("serve")
@click.option("--host", type=str, default="127.0.0.1", show_default=True,
              help="Address to bind (the page has no authentication: keep it local).")
@click.option("--port", type=int, default=8765, show_default=True, help="TCP port.")
@click.option("--open", "open_browser", is_flag=True, help="Open the page in a browser.")
@click.option("--workers", type=int, default=2, show_default=True,
              help="Worker threads computing the page's updates.")
@guarded
def serve_cmd(host: str, port: int, open_browser: bool, workers: int) -> None:
    """Interactive autopilot tuner: a local web page that redraws on every change."""
    import socket

    from gpcpid.errors import check_int_range

    check_int_range("port", port, 1, 65535)
    check_int_range("workers", workers, 1, 16)
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError):
        raise InputError("host", "must be an address or name of this machine", host) from None
    with socket.socket(info[0][0], socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(info[0][4])
        except OSError as err:
            raise InputError("port", f"cannot listen on {host}:{port} ({err.strerror})",
                             port) from None
    from gpcpid.web.app import serve

    serve(host, port, open_browser=open_browser, workers=workers,
          echo=lambda line: click.echo(line, err=line.startswith("gpcpid: warning")))


# ---- export command (flight code) ----

def _design_options() -> list[click.Parameter]:
    """Copies of ``gpcpid design``'s options (all but ``--json``): ``gpcpid export`` takes them."""
    import copy

    return [copy.copy(p) for p in design_cmd.params if p.name != "as_json"]


@main.command("export")
@click.option("--format", "fmt", type=str, default="c", show_default=True,
              help="Output language: c (C99).")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (gpcpid_autopilot.h, gpcpid_autopilot.c, gpcpid_replay.c).")
@click.option("--schedule", "schedule", type=str, default=None,
              help="schedule.csv of gpcpid sweep: export the gain schedule (instead of the "
                   "design of --condition).")
@click.option("--allow-unstable", "allow_unstable", is_flag=True,
              help="Export a schedule even with grid points the sweep found unstable.")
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
               **design_opts: Any) -> None:
    """Flight code: the autopilot as dependency-free C99, with a replay harness.

    Give --condition C [design flags] (the design of `gpcpid design`) or --schedule
    schedule.csv (the gain schedule of `gpcpid sweep`). See docs/flight-code.md."""
    from click.core import ParameterSource

    from gpcpid.export.c import (
        FILES,
        controllers_for,
        design_export,
        reference_model_for,
        schedule_export,
        verify_export,
        write_export,
    )
    from gpcpid.export.replay import read_trace
    from gpcpid.export.schedule import read_schedule
    from gpcpid.files.outputs import check_out

    if fmt != "c":
        raise InputError("--format", "must be 'c' (C99)", fmt)
    opts = {p.name: p for p in _design_options() if p.name in design_opts}
    given = [name for name in opts
             if ctx.get_parameter_source(name) == ParameterSource.COMMANDLINE]
    flag = {name: max(p.opts, key=len) for name, p in opts.items()}
    check_out(out, "export")  # the output rule, before any work
    if schedule is not None:
        extra = [flag[n] for n in given if n not in ("ts", "actuators")]
        if extra:
            raise InputError("--schedule", "exports the sweep's designs; "
                             f"{', '.join(extra)} only apply to --condition", None)
        sched = read_schedule(schedule, actuators=design_opts.get("actuators", "both"),
                              Ts=design_opts.get("ts") if "ts" in given else None,
                              limits=not no_limits, allow_unstable=allow_unstable)
        info = {"schedule": schedule, "design": design_opts.get("actuators", "both"),
                "limits": "off (--no-limits)" if no_limits else "actuator limits"}
        ex = schedule_export(sched, info=info)
    else:
        if "condition" not in given:
            raise InputError("--condition", "give --condition C [design flags] (one design) "
                             "or --schedule schedule.csv (the gain schedule)")
        if allow_unstable:
            raise InputError("--allow-unstable", "only applies to --schedule")
        design = _build_design(**design_opts)
        ctl = controllers_for(design, limits=not no_limits)
        info = {flag[n]: design_opts[n] for n in opts}
        pl = getattr(design, "plant", None)
        if pl is not None:
            info["plant"] = f"A1={pl.A1!r} A2={pl.A2!r} KA3={pl.KA3!r}"
        info["limits"] = "off (--no-limits)" if no_limits else "actuator limits"
        ex = design_export(ctl, reference_model=reference_model_for(design), info=info)
    if verify is not None:
        read_trace(verify, ex.trace_columns)  # a bad trace fails before anything is written
    write_export(ex, out)
    click.echo(f"gpcpid export: wrote {out}/{{{','.join(FILES)}}}  ({ex.kind}, mode "
               f"{ex.mode}, {ex.hash[:19]})")
    if verify is None:
        return
    rep = verify_export(ex, out, verify, cc=cc)
    py = rep["python"]
    click.echo(f"verify {verify}: {rep['samples']} samples; C vs Python controller (strict "
               "IEEE): " + ", ".join(f"{ch} max rel {d['max_rel']:.3g} ({d['exact']} exact)"
                                     for ch, d in py.items()))
    if rep["trace"] is not None:
        click.echo("verify: C vs simulator trace (kernel with fused multiply-add): "
                   + ", ".join(f"{ch} max |diff| {d['max_abs']:.3g} = {d['max_rel_range']:.3g}"
                               " of its range" for ch, d in rep["trace"].items()))
    if not rep["ok"]:
        click.echo(f"gpcpid: error: verify: the C commands differ from the simulator by more "
                   f"than {rep['tolerance']:g} (was the trace simulated with this design: the "
                   "same design flags, horizons and reference model included?)", err=True)
        sys.exit(1)
    click.echo(f"verify: PASS (tolerance {rep['tolerance']:g})")


export_cmd.params.extend(_design_options())


def _controllers_extension() -> None:
    """``--controller`` on design/simulate and the ``compare`` command
    (:mod:`gpcpid.cli.controllers`)."""
    from gpcpid.cli.controllers import extend

    extend(main, design_cmd, simulate_cmd, guarded)


_controllers_extension()


