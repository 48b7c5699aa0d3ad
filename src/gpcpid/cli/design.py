"""``gpcpid design``: the GPC-based PID of each actuator for a flight condition, or (with
``--controller``) another controller of :mod:`gpcpid.compare.registry`.

``--controller gpc-pid`` (the default) designs the GPC-PID (:func:`build_design`, shared with
``gpcpid export``); ``incremental``, ``full-gpc`` or ``mpc`` designs that controller for the
condition and prints its JSON (docs/controllers.md).
"""

from __future__ import annotations

from typing import Any

import click

from gpcpid.cli.options import (
    CONTROLLER,
    JSON,
    TS,
    M,
    P,
    channel_table,
    emit,
    fmt,
    given_options,
    help_number,
    margin_lines,
    spec_kwargs,
    spec_options,
    vehicle_options,
)
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import (
    DESIGN_FLAGS,
    check_actuators,
    check_controller,
    check_controller_design,
    check_design,
    check_design_flags,
    check_design_plant,
    flag_names,
    plant_condition,
    resolve_vehicle,
    unread_flags_line,
)
from gpcpid.defaults import DEFAULT_KAPPA, DEFAULT_MS, DEFAULT_Q_INTEGRAL, DEFAULT_TS
from gpcpid.files.jsonio import dumps, insert_after

# (the design and the controllers compile numba code: they are imported inside the functions,
# so that gpcpid --help stays fast)

__all__ = ["build_design", "design_cmd", "design_table", "vehicle_line", "with_vehicle"]


def design_table(d: dict[str, Any]) -> str:
    """The text table of ``gpcpid design`` (the design's JSON as lines)."""
    pl = d["plant"]
    lines = [f"gpcpid design: condition={d['condition']} Ts={d['Ts']} p={d['p']} m={d['m']}"
             f"  A1={pl['A1']} A2={pl['A2']} KA3={pl['KA3']}"]
    if d.get("vehicle"):
        lines.append(vehicle_line(d["vehicle"]))
    two = len(d["channels"]) > 1
    for name, ch in d["channels"].items():
        lines += channel_table(name + (" (margins at its input, the other loop closed)" if two
                                       else ""), ch)
    lp = d.get("loop")
    if lp:
        lines.append(f"[loop at the sensor] closed-loop spectral radius="
                     f"{lp['spectral_radius']:.9f} ({'stable' if lp['stable'] else 'UNSTABLE'})")
        lines += margin_lines(lp["margins"])
        if "ms" in lp:
            lines.append(f"  Ms={fmt(lp['ms'])}  Mt={fmt(lp.get('mt'))}")
    tun = d.get("tuning")
    if tun:
        tgt = tun.get("ms_target")
        lines.append(f"[tuning] weights={tun['weights']} allocation={d.get('allocation')} "
                     f"integral={d.get('integral')}"
                     + (f" ms_target={fmt(tgt)}" if tgt is not None else "")
                     + f"  ki={fmt(tun['ki'])}")
    lines += spec_lines(d)
    if d.get("time_optimal_s") is not None:
        rm = d.get("reference_model")
        lines.append(f"[bounds] time-optimal 20 deg step: {fmt(d['time_optimal_s'])} s"
                     + (f"  reference model accel={fmt(rm['accel'])} deg/s^2" if rm else
                        "  no reference model"))
    return "\n".join(lines)


def vehicle_line(v: dict[str, Any]) -> str:
    """The ``[vehicle]`` line of a table: the file and the flight condition."""
    alt = v.get("altitude")
    return (f"[vehicle] {v['file']}" + (f" point={v['point']}" if v.get("point") else "")
            + f"  qbar={fmt(v['qbar'])} Pa  speed={fmt(v['speed'])} m/s"
            + (f"  altitude={fmt(alt)} m" if alt is not None else ""))


def with_vehicle(d: dict[str, Any], rec: dict[str, Any] | None) -> dict[str, Any]:
    """The design's JSON with ``vehicle`` (the record of ``--vehicle``) after ``condition``."""
    return d if rec is None else insert_after(d, "condition", "vehicle", rec)


def spec_lines(d: dict[str, Any]) -> list[str]:
    """The specification, the measurement filter and what the exact loop meets."""
    out = []
    mf = d.get("measurement_filter")
    if mf:
        out.append(f"[measurement filter] Tf={fmt(mf['tf'])} s  {mf['form']}"
                   + ("  (none)" if mf["tf"] == 0 else ""))
    ff = d.get("feedforward")
    if ff:
        out.append(f"[feedforward] {ff['kind']}: u_ff = (a + {fmt(ff['damping'])} v) x "
                   f"(fin {fmt(ff['shares']['fin'])}, thruster {fmt(ff['shares']['thruster'])})")
    chk = d.get("specification_check")
    if chk:
        out.append(f"[specification] {_describe(chk['specification'])}")
        met = chk["met"]
        noise = "  ".join(f"{ch} {fmt(v)}" for ch, v in chk["noise_rms"].items())
        out.append(f"  met: {'yes' if chk['all_met'] else 'NO'}  Ms={fmt(chk['ms'])}"
                   f"  noise rms [{noise}] = {fmt(chk['noise_share'])} of the cap"
                   f"  overshoot={fmt(100 * chk['overshoot'])} %")
        for where, mg in chk["margins"].items():
            out.append(f"  margins at the {where}: GM >= {fmt(mg['gain_db'])} dB up/down"
                       f"  PM >= {fmt(mg['phase_deg'])} deg")
        bad = [k for k, v in met.items() if not v]
        if bad:
            out.append(f"  NOT met: {', '.join(bad)}")
    return out


def _describe(s: dict[str, Any]) -> str:
    parts = [f"Ms <= {fmt(s['ms'])}"]
    if s.get("sensor_noise"):
        parts.append(f"noise rms <= {fmt(s['noise_cap'])} x limit at {fmt(s['sensor_noise'])}"
                     " deg^2")
    if s.get("margins") == "mil":
        parts.append(f"MIL-F-9490D (GM {fmt(s['gain_margin_db'])} dB, PM "
                     f"{fmt(s['phase_margin_deg'])} deg)")
    if s.get("overshoot") is not None:
        parts.append(f"overshoot <= {fmt(100 * s['overshoot'])} %")
    return ", ".join(parts)


@click.command("design")
@click.option("--condition", type=str, default="high", show_default=True,
              help="Flight condition: high, middle or low.")
@click.option("--actuators", type=str, default="both", show_default=True,
              help="both, fin or thruster.")
@P
@M
@TS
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
@click.option("--ms", "ms", type=float, default=DEFAULT_MS, show_default=True,
              help="Maximum-sensitivity target of the automatic weights.")
@click.option("--allocation", type=str, default=None,
              help="joint (one cost over both actuators) or independent (two SISO designs "
                   "summed, the paper's) [joint with automatic weights, else independent].")
@click.option("--integral", type=str, default=None,
              help="Which actuator holds the pair's single integral: fin, thruster, or "
                   "separate (one per channel) [fin with automatic weights, else separate].")
@click.option("--q-integral", "q_integral", type=float, default=None,
              help=f"Manual weights: integral weight of Q [{help_number(DEFAULT_Q_INTEGRAL)}].")
@click.option("--kappa", "kappa", type=float, default=None,
              help=f"Manual weights: scale of the normalised Q [{help_number(DEFAULT_KAPPA)}].")
@click.option("--q-scale", "q_scale", type=str, default=None,
              help="Manual weights: normalized (Q / (b1+b2)^2) or absolute [normalized].")
@click.option("--reference-model", "reference_model", type=str, default="auto",
              show_default=True,
              help="auto (time-optimal trajectory at half the authority with automatic "
                   "weights, none with manual ones), none, or a fraction in (0, 1] of the "
                   "actuators' authority.")
@spec_options
@vehicle_options
@JSON
@CONTROLLER
@guarded
def design_cmd(condition: str, actuators: str, p: int | None, m: int | None, ts: float,
               r_fin: float | None, r_thruster: float | None, reduction: str, numerator: str,
               weights: str | None, ms: float, allocation: str | None, integral: str | None,
               q_integral: float | None, kappa: float | None, q_scale: str | None,
               reference_model: str, as_json: bool, controller: str | None = None,
               sensor_noise: float | None = None, noise_cap: float | None = None,
               margins: str | None = None, overshoot: str | None = None,
               filter_tf: str | None = None, vehicle: str | None = None,
               point: str | None = None, qbar: float | None = None,
               speed: float | None = None, altitude: float | None = None) -> None:
    """Design the GPC-based PID of each actuator for a flight condition (--condition) or for
    a vehicle file's flight point (--vehicle FILE --point NAME, docs/vehicle.md)."""
    kind = check_controller(controller)
    ctx = click.get_current_context()
    res, _veh, rec = resolve_vehicle(
        {"vehicle": vehicle, "point": point, "qbar": qbar, "speed": speed,
         "altitude": altitude, "condition": condition, "ts": ts, "sensor_noise": sensor_noise},
        given_options(ctx, ("condition", "ts")))
    condition, ts, sensor_noise = res["condition"], res["ts"], res["sensor_noise"]
    plant = res.get("plant")
    if kind != "gpc-pid":
        opts = {"p": p, "m": m, "r_fin": r_fin, "r_thruster": r_thruster,
                "reduction": reduction, "numerator": numerator, "weights": weights, "ms": ms,
                "allocation": allocation, "integral": integral, "q_integral": q_integral,
                "kappa": kappa, "q_scale": q_scale, "reference_model": reference_model}
        check_design_flags(opts)  # the GPC-PID's checks, whichever controller runs
        given = {k: v for k, v in opts.items()
                 if (src := ctx.get_parameter_source(k)) is not None
                 and src.name in ("COMMANDLINE", "ENVIRONMENT")}
        _design_controller(kind, condition, actuators, ts, as_json, given, plant=plant,
                           vehicle=rec)
        return
    with flag_names(DESIGN_FLAGS):
        d = build_design(condition=condition, actuators=actuators, p=p, m=m, ts=ts,
                         r_fin=r_fin, r_thruster=r_thruster, reduction=reduction,
                         numerator=numerator, weights=weights, ms=ms, allocation=allocation,
                         integral=integral, q_integral=q_integral, kappa=kappa,
                         q_scale=q_scale, reference_model=reference_model,
                         sensor_noise=sensor_noise, noise_cap=noise_cap, margins=margins,
                         overshoot=overshoot, filter_tf=filter_tf, plant=plant)
        emit(with_vehicle(d.to_dict(), rec), as_json, design_table)


def build_design(**opts: Any) -> Any:
    """The ``AutopilotDesign`` of ``gpcpid design``'s options (keyword = option name, ``--json``
    and ``--controller`` excluded); ``gpcpid export`` takes the same options and builds its
    design here. ``plant``: the plant to design for (``--vehicle``, see
    :func:`gpcpid.cli.validate.resolve_vehicle`) instead of ``condition``'s."""
    from gpcpid.control.reference_model import parse_reference_authority
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.plant import condition as make_condition

    check_design_flags(opts)
    plant = opts.get("plant")
    if plant is None:
        check_design(opts["condition"], opts["actuators"], opts["ts"], opts.get("r_fin"),
                     opts.get("r_thruster"))
        plant = make_condition(opts["condition"])
    else:
        check_design_plant(plant, opts["actuators"], opts["ts"], opts.get("r_fin"),
                           opts.get("r_thruster"))
    extra = {k: opts[k] for k in ("q_integral", "kappa", "q_scale") if opts.get(k) is not None}
    spec = spec_kwargs(*(opts.get(k) for k in ("sensor_noise", "noise_cap", "margins",
                                                 "overshoot", "filter_tf")))
    extra.update({k: v for k, v in spec.items() if v is not None})
    return design_autopilot(plant, opts["actuators"], p=opts["p"],
                            m=opts["m"], Ts=opts["ts"], R_fin=opts["r_fin"],
                            R_thruster=opts["r_thruster"], reduction=opts["reduction"],
                            numerator=opts["numerator"], weights=opts.get("weights"),
                            ms=opts.get("ms", DEFAULT_MS), allocation=opts.get("allocation"),
                            integral=opts.get("integral"),
                            reference_authority=parse_reference_authority(
                                opts.get("reference_model", "auto"), "--reference-model",
                                "must be auto, none or a number in (0, 1]"), **extra)


def _design_controller(kind: str, condition: str | None, actuators: str | None,
                       ts: float | None, as_json: bool, given: dict[str, Any], *,
                       plant: Any = None, vehicle: dict[str, Any] | None = None) -> None:
    """``gpcpid design --controller KIND`` for a controller other than the GPC-PID
    (``plant``: the plant of ``--vehicle``, recorded as ``vehicle``)."""
    from gpcpid.compare.registry import build

    if plant is None:
        plant = plant_condition(condition or "high")
    act = actuators or "both"
    check_actuators(act)
    Ts = DEFAULT_TS if ts is None else ts
    check_controller_design(kind, plant, act, Ts)  # size bounds, before any computation
    warn = unread_flags_line(kind, given)
    if warn:
        click.echo(warn, err=True)
    with flag_names(DESIGN_FLAGS):
        b = build(kind, plant, Ts=Ts, actuators=act)
    d = with_vehicle(b.design, vehicle)
    if as_json:
        click.echo(dumps(d))
        return
    lp = d["loop"]
    mg = lp["margins"]
    lines = [f"gpcpid design --controller {kind}: condition={d['condition']} Ts={d['Ts']} "
             f"order={d['controller']['order']}  Ms={lp['ms']:.4g}  spectral radius="
             f"{lp['spectral_radius']:.9f} ({'stable' if lp['stable'] else 'UNSTABLE'})  "
             f"(--json for the matrices)"]
    for ch, mg_ch in lp.get("margins_at", {}).items():
        lines += [f"[{ch} input, the other loop closed]", *margin_lines(mg_ch)]
    lines += ["[loop at the sensor]", *margin_lines(mg)]
    click.echo("\n".join(lines))
