"""``gpcpid fly``: the autopilot flown along a trajectory, the plant's coefficients changing
sample by sample and the gains scheduled in flight (:mod:`gpcpid.flight.fly`; docs/flight.md).

Controllers: ``--schedule FILE`` (a ``schedule.csv`` over ``(qbar, speed)``, interpolated as
the exported C does), ``--frozen-point NAME`` (one point's default design for the whole
flight) or ``--nodes N`` (the reference answer: the default design at N points along the
trajectory, the gains linear in time between them; the default, with 8 nodes).
"""

from __future__ import annotations

from typing import Any

import click

from gpcpid.cli.options import fmt
from gpcpid.cli.root import guarded, warn
from gpcpid.cli.validate import flag_names, read_vehicle
from gpcpid.defaults import (
    DEFAULT_FLY_NODES,
    DEFAULT_MS,
    DEFAULT_REFERENCE,
    DEFAULT_REFERENCE_AUTHORITY,
)
from gpcpid.errors import InputError
from gpcpid.files.outputs import locked_out, staged_dir

# (the flight's modules compile numba code: they are imported inside the command, so that
# gpcpid --help stays fast)

__all__ = ["fly_cmd"]

_FLAGS = {"reference": "--reference", "setpoint": "--setpoint", "noise_var": "--noise",
          "seed": "--seed", "duration": "--duration", "nodes": "--nodes",
          "perturbation.A1": "--perturb", "perturbation.A2": "--perturb",
          "stride": "--stride", "authority": "--authority", "schedule": "--schedule",
          "point": "--frozen-point", "times": "--duration"}


def _perturbation(text: str | None) -> tuple[float, float] | None:
    """``--perturb F1,F2`` as factors; ``worst``: None (the frozen-time search decides)."""
    allowed = "must be F1,F2 (the factors on A1 and A2, e.g. 0.7,1.3) or worst"
    if text is None:
        return 1.0, 1.0
    if text == "worst":
        return None
    parts = text.split(",")
    try:
        f1, f2 = (float(x) for x in parts)
    except ValueError:
        raise InputError("--perturb", allowed, text) from None
    if not all(0 < f < 10 for f in (f1, f2)):
        raise InputError("--perturb", "factors must be in (0, 10)", text)
    return f1, f2


@click.command("fly")
@click.option("--vehicle", "vehicle", type=str, required=True,
              help="Vehicle TOML file (docs/vehicle.md).")
@click.option("--trajectory", "trajectory", type=str, required=True,
              help="Trajectory CSV (t, qbar, speed or t, altitude, speed; `gpcpid trajectory`).")
@click.option("--schedule", "schedule", type=str, default=None,
              help="schedule.csv over (qbar, speed) (`gpcpid sweep --vehicle F --trajectory T`).")
@click.option("--frozen-point", "frozen_point", type=str, default=None,
              help="Fly one vehicle point's default design for the whole flight.")
@click.option("--nodes", "nodes", type=int, default=None,
              help=f"Default designs at N points along the trajectory, gains linear in time "
                   f"between them [{DEFAULT_FLY_NODES} when neither --schedule nor "
                   f"--frozen-point is given].")
@click.option("--reference", "reference", type=str, default=DEFAULT_REFERENCE,
              show_default=True,
              help="Roll commands: step:A[:T0], steps:T1=A1,T2=A2,..., square:A:P[:T0], "
                   "ramp:S[:T0] or csv:PATH (a CSV with a header row t,reference).")
@click.option("--setpoint", "setpoint", type=str, default="feedforward", show_default=True,
              help="Set-point path: feedforward (reference model + model-following "
                   "feedforward), model (reference model only) or raw (the command itself).")
@click.option("--authority", "authority", type=float, default=DEFAULT_REFERENCE_AUTHORITY,
              show_default=True,
              help="The reference model's share of the actuators' authority.")
@click.option("--noise", "noise", type=float, default=None,
              help="Sensor noise variance [deg^2 per sample] [the vehicle's sensor_noise].")
@click.option("--seed", "seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--perturb", "perturb", type=str, default=None,
              help="Factors F1,F2 on the plant's A1 and A2 along the whole flight, or worst "
                   "(the +-30 % corner the frozen-time analysis finds worst) [1,1].")
@click.option("--time-scale", "time_scale", type=float, default=1.0, show_default=True,
              help="Fly the trajectory K times faster (its times divided by K): how fast the "
                   "condition may change before the loop misses the specification.")
@click.option("--duration", "duration", type=float, default=None,
              help="Fly the first DURATION s [the whole trajectory].")
@click.option("--stride", "stride", type=int, default=None,
              help="Frozen-time analysis every STRIDE samples [at most ~400 samples].")
@click.option("--no-analysis", "no_analysis", is_flag=True, default=False,
              help="Skip the frozen-time analysis along the flight (along.csv, along.png).")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (trace.csv, metrics.json, along.csv, flight.png, "
                   "gains.png, along.png).")
@guarded
def fly_cmd(vehicle: str, trajectory: str, schedule: str | None, frozen_point: str | None,
            nodes: int | None, reference: str, setpoint: str, authority: float,
            noise: float | None, seed: int, perturb: str | None, time_scale: float,
            duration: float | None, stride: int | None, no_analysis: bool, out: str) -> None:
    """Fly the autopilot along a trajectory and write DIR (docs/flight.md)."""
    given = [x for x in (schedule, frozen_point, nodes) if x is not None]
    if len(given) > 1:
        raise InputError("--schedule", "give one of --schedule, --frozen-point, --nodes")
    if stride is not None and (stride < 1 or stride > 10**6):
        raise InputError("--stride", "must be an integer in [1, 1000000]", stride)
    if noise is not None and not (noise >= 0 and noise < 1e6):
        raise InputError("--noise", "must be a variance in [0, 1e6) [deg^2]", noise)
    pert = _perturbation(perturb)
    if not (time_scale > 0 and time_scale <= 1000):
        raise InputError("--time-scale", "must be a number in (0, 1000]", time_scale)
    with flag_names({"out": "--out"}), locked_out(out, "fly"), flag_names(_FLAGS):
        info = _fly(vehicle, trajectory, schedule, frozen_point, nodes, reference,
                    setpoint, authority, noise, seed, pert, time_scale, duration, stride,
                    no_analysis, out)
    f = info["flight"]
    if not f["meets"]:
        warn("fly", f"{f['phases'] - f['phases_meeting']} of {f['phases']} roll commands miss "
                    "the tracking specification (metrics.json: phases)")
    al = info.get("along")
    if al is not None and not al["all_pass"]:
        warn("fly", "the frozen-time loop misses the specification along the flight "
                    "(metrics.json: along; along.png)")
    click.echo(f"gpcpid fly: wrote {out}/  {f['controllers']} gains, set point "
               f"{f['setpoint']}: {f['phases_meeting']} of {f['phases']} commands meet the "
               f"specification" + ("" if al is None else
                                   f"; frozen-time Ms max {fmt(al['ms_max'])}"))


def _fly(vehicle: str, trajectory: str, schedule: str | None, frozen_point: str | None,
         nodes: int | None, reference: str, setpoint: str, authority: float,
         noise: float | None, seed: int, pert: tuple[float, float] | None, time_scale: float,
         duration: float | None, stride: int | None, no_analysis: bool, out: str
         ) -> dict[str, Any]:
    from gpcpid.control.schedule import read_schedule
    from gpcpid.flight import fly as fl
    from gpcpid.flight.trajectory import Trajectory, read_trajectory
    from gpcpid.flight.write import analyse_flight, worst_corner, write_flight
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.gpc.spec import resolve_specification

    veh = read_vehicle(vehicle)
    traj = read_trajectory(trajectory, field="--trajectory")
    if time_scale != 1.0:
        traj = Trajectory(t=traj.t / time_scale, qbar=traj.qbar, speed=traj.speed,
                          altitude=traj.altitude,
                          source=f"{traj.source} ({time_scale:g}x faster)")

    def conditions(f1: float = 1.0, f2: float = 1.0) -> Any:
        return fl.flight_conditions(veh, traj, duration=duration, perturbation=(f1, f2))

    cond = conditions()
    kw = {"Ts": veh.Ts, "sensor_noise": veh.sensor_noise}
    if schedule is not None:
        with flag_names({"schedule": "--schedule", "path": "--schedule"}):
            sc = read_schedule(schedule, Ts=veh.Ts, allow_failing_points=True)
        if sc.failing:  # flown to see what it does; export refuses it unless told
            warn("fly", f"the schedule misses the specification at {len(sc.failing)} grid "
                        f"point(s) (first: {sc.failing[0]})")
        ctl = fl.schedule_controllers(sc, cond, source={"schedule": schedule,
                                                        "failing_points": list(sc.failing)})
    elif frozen_point is not None:
        with flag_names({"point": "--frozen-point"}):
            plant = veh.plant_at(frozen_point)
        ctl = fl.frozen_controllers(design_autopilot(plant, **kw), frozen_point)
    else:
        ctl = fl.node_controllers(cond, DEFAULT_FLY_NODES if nodes is None else nodes,
                                  design_autopilot, **kw)
    spec = (ctl.designs[0].specification if ctl.designs else
            resolve_specification(ms=DEFAULT_MS, mt=None, sensor_noise=veh.sensor_noise,
                                  noise_cap=None, margins=None, overshoot=None))
    extra: dict[str, Any] = {"time_scale": time_scale}
    if pert is None:
        pert, extra["worst_perturbation"] = worst_corner(conditions, lambda _c: ctl, spec,
                                                         stride=stride)
    if pert != (1.0, 1.0):
        cond = conditions(*pert)
    flight = fl.fly(cond, ctl, reference=reference, setpoint=setpoint, authority=authority,
                    noise_var=noise, seed=seed)
    along = None if no_analysis else analyse_flight(flight, spec, stride=stride)
    with staged_dir(out, "fly") as tmp:
        return write_flight(flight, tmp, along=along, extra=extra)
