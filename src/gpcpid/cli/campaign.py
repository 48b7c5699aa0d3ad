"""``gpcpid campaign``: a Monte Carlo campaign, the nominal design on dispersed plants, in a
resumable campaign directory (:mod:`gpcpid.campaign.directory`)."""

from __future__ import annotations

from pathlib import Path

import click
import tomllib

from gpcpid.cli.options import given_options, vehicle_options
from gpcpid.cli.root import guarded
from gpcpid.cli.thruster_flags import thruster_from_flags, thruster_options
from gpcpid.cli.validate import (
    DESIGN_FLAGS,
    check_campaign,
    check_campaign_flags,
    flag_errors,
    flag_names,
    plant_condition,
    read_vehicle,
    resolve_vehicle,
)
from gpcpid.defaults import (
    DEFAULT_CHUNK,
    DEFAULT_DURATION,
    DEFAULT_REFERENCE,
    DEFAULT_TS,
    DEFAULT_UNCERTAINTY,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError
from gpcpid.files.outputs import OutputLock

# (the design, the simulator (numba) and the campaign runner (pyarrow, Dask) are imported
# inside the command, so that gpcpid --help stays fast)

__all__ = ["campaign_cmd"]


@click.command("campaign")
@click.option("--runs", type=int, required=True, help="Number of Monte Carlo runs.")
@click.option("--condition", type=str, default="high", show_default=True,
              help="Nominal flight condition (design point): high, middle or low.")
@click.option("--actuators", type=str, default="both", show_default=True,
              help="both, fin or thruster.")
@click.option("--p", "p", type=int, default=PAPER_HORIZONS[0], show_default=True,
              help="Prediction horizon.")
@click.option("--m", "m", type=int, default=PAPER_HORIZONS[1], show_default=True,
              help="Control horizon.")
@click.option("--duration", type=float, default=DEFAULT_DURATION, show_default=True,
              help="Simulated time per run [s].")
@click.option("--reference", type=str, default=DEFAULT_REFERENCE, show_default=True,
              help="Reference signal (as for simulate).")
@click.option("--uncertainty", type=float, default=DEFAULT_UNCERTAINTY, show_default=True,
              help="A1 and A2 dispersed uniformly by +-this fraction around the condition.")
@click.option("--noise", "noise", type=float, default=0.0, show_default=True,
              help="Measurement-noise variance [deg^2].")
@click.option("--disturbance", is_flag=True, default=False,
              help="The paper's input disturbances at t = 100 s.")
@click.option("--no-limits", "no_limits", is_flag=True, default=False,
              help="Remove every saturation and rate limit.")
@click.option("--seed", type=int, default=0, show_default=True, help="Campaign seed.")
@click.option("--chunk-size", "chunk_size", type=int, default=DEFAULT_CHUNK, show_default=True,
              help="Runs per chunk (memory bound; results do not depend on it).")
@click.option("--workers", type=int, default=None,
              help="Run on a new local Dask cluster with N worker processes (default: in this "
                   "process).")
@click.option("--scheduler", type=str, default=None,
              help="Run on the existing Dask cluster at tcp://HOST:PORT.")
@click.option("--quiet", is_flag=True, default=False, help="No progress bar.")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (runs.parquet, summary.json).")
@click.option("--trajectory", "trajectory", type=str, default=None,
              help="With --vehicle: a flight campaign along this trajectory CSV "
                   "(docs/flight.md): dispersed derivatives, speed profile and noise seed.")
@click.option("--schedule", "schedule", type=str, default=None,
              help="With --trajectory: the schedule.csv the flights fly (as gpcpid fly).")
@click.option("--frozen-point", "frozen_point", type=str, default=None,
              help="With --trajectory: one point's design for the whole flight.")
@click.option("--nodes", "nodes", type=int, default=None,
              help="With --trajectory: default designs at N points along it [8].")
@click.option("--speed-scatter", "speed_scatter", type=float, default=None,
              help="With --trajectory: the speed profile scaled by 1 +- this fraction per "
                   "flight [0.05].")
@click.option("--setpoint", "setpoint", type=str, default="feedforward", show_default=True,
              help="With --trajectory: the set-point path (as gpcpid fly).")
@thruster_options()
@vehicle_options
@guarded
@flag_errors(DESIGN_FLAGS)
def campaign_cmd(runs: int, condition: str, actuators: str, p: int, m: int, duration: float,
                 reference: str, uncertainty: float, noise: float, disturbance: bool,
                 no_limits: bool, seed: int, chunk_size: int, quiet: bool, out: str,
                 workers: int | None = None, scheduler: str | None = None,
                 thruster: str | None = None, km: float | None = None, tm: float | None = None,
                 u_on: float | None = None, u_off: float | None = None,
                 min_on: float | None = None, substeps: int | None = None,
                 vehicle: str | None = None, point: str | None = None,
                 qbar: float | None = None, speed: float | None = None,
                 altitude: float | None = None, trajectory: str | None = None,
                 schedule: str | None = None, frozen_point: str | None = None,
                 nodes: int | None = None, speed_scatter: float | None = None,
                 setpoint: str = "feedforward") -> None:
    """Monte Carlo campaign: the nominal design on dispersed plants; writes DIR.

    DIR/runs.parquet is a dataset of parts, one per chunk; rerunning the same command on DIR
    resumes it (finished chunks are kept), a different campaign on DIR is refused.
    --vehicle FILE --point NAME: the vehicle's plant at the point is the nominal one, its Ts,
    rate limits and (unless --noise) sensor noise apply (docs/vehicle.md)."""
    from gpcpid.campaign.directory import run_campaign_dir, summary_line
    from gpcpid.campaign.run import CampaignSpec
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.sim.signals import Disturbances

    ctx = click.get_current_context()
    flight_flags = {"--schedule": schedule, "--frozen-point": frozen_point, "--nodes": nodes,
                    "--speed-scatter": speed_scatter}
    if trajectory is not None:
        if vehicle is None:
            raise InputError("--trajectory", "needs --vehicle FILE")
        _flight_campaign(ctx, vehicle=vehicle, trajectory=trajectory, schedule=schedule,
                         frozen_point=frozen_point, nodes=nodes, speed_scatter=speed_scatter,
                         setpoint=setpoint, runs=runs, seed=seed, uncertainty=uncertainty,
                         reference=reference, noise=noise, duration=duration,
                         chunk_size=chunk_size, workers=workers, scheduler=scheduler,
                         quiet=quiet, out=out)
        return
    for flag, v in flight_flags.items():
        if v is not None:
            raise InputError(flag, "is for a flight campaign (--vehicle F --trajectory T)")
    res, veh, rec = resolve_vehicle(
        {"vehicle": vehicle, "point": point, "qbar": qbar, "speed": speed,
         "altitude": altitude, "condition": condition},
        given_options(ctx, ("condition",)), noise_key=None)
    Ts = DEFAULT_TS if veh is None else veh.Ts
    if veh is not None and "noise" not in given_options(ctx, ("noise",)):
        noise = veh.sensor_noise
    ref = check_campaign_flags(runs, chunk_size, seed, actuators, uncertainty, noise,
                               duration, reference, out, workers, scheduler)
    # lock --out now (a second driver is refused at once); released when the command ends
    click.get_current_context().call_on_close(OutputLock(out, "campaign", "--out").acquire()
                                              .release)
    plant = plant_condition(condition) if veh is None else res["plant"]
    thr = thruster_from_flags(thruster, km=km, tm=tm, u_on=u_on, u_off=u_off, min_on=min_on,
                              substeps=substeps)  # before the design (seconds)
    with flag_names(DESIGN_FLAGS):
        design = design_autopilot(plant, actuators, p=p, m=m, Ts=Ts)
    rate = {} if veh is None else veh.rate_limits
    spec = CampaignSpec(plant=plant, controllers={
        ch: cd.pid(**({"rate_limit": rate[ch]} if ch in rate else {}))
        for ch, cd in design.channels.items()},
                        runs=runs, seed=seed, uncertainty=uncertainty, duration=duration,
                        reference=ref, noise_var=noise,
                        disturbances=Disturbances.paper() if disturbance else Disturbances(),
                        limits=not no_limits, reference_model=design.reference_model,
                        feedforward=design.feedforward, **thr)
    check_campaign(spec, out)  # one run in-process: whatever a worker would refuse
    gains = {ch: cd.gains.to_dict() for ch, cd in design.channels.items()}
    rm = None if design.reference_model is None else design.reference_model.to_dict()
    summ = run_campaign_dir(spec, out, chunk_size=chunk_size, workers=workers,
                            scheduler=scheduler, progress=not quiet,
                            on_repair=lambda msg: click.echo(f"gpcpid: {msg}", err=True),
                            summary_extra={"definition": spec.to_definition(),
                                           "design": {"condition": res["condition"],
                                                      "actuators": actuators, "p": p, "m": m,
                                                      "gains": gains,
                                                      "reference_model": rm,
                                                      **({} if rec is None else
                                                         {"vehicle": rec})}})
    click.echo(summary_line(summ), err=True)
    click.echo(f"gpcpid campaign: {runs} runs, {summ['diverged']} diverged; wrote "
               f"{out}/runs.parquet and {out}/summary.json")


def _flight_campaign(ctx: click.Context, *, vehicle: str, trajectory: str,
                     schedule: str | None, frozen_point: str | None, nodes: int | None,
                     speed_scatter: float | None, setpoint: str, runs: int, seed: int,
                     uncertainty: float, reference: str, noise: float, duration: float,
                     chunk_size: int, workers: int | None, scheduler: str | None, quiet: bool,
                     out: str) -> None:
    """``campaign --vehicle F --trajectory T``: a flight campaign (:mod:`gpcpid.campaign.
    flights`) in the campaign directory ``out``."""
    from gpcpid.campaign.flights import DEFAULT_SPEED_SCATTER, FlightCampaignSpec
    from gpcpid.campaign.flights import run_flight_campaign_dir as run_flights
    from gpcpid.flight.fly import SETPOINT_MODES
    from gpcpid.flight.trajectory import read_trajectory

    if sum(x is not None for x in (schedule, frozen_point, nodes)) > 1:
        raise InputError("--schedule", "give one of --schedule, --frozen-point, --nodes")
    if setpoint not in SETPOINT_MODES:
        raise InputError("--setpoint", f"must be one of {list(SETPOINT_MODES)}", setpoint)
    given = given_options(ctx, ("noise", "duration", "chunk_size"))
    veh = read_vehicle(vehicle)
    data = tomllib.loads(Path(vehicle).read_text(encoding="utf-8"))
    traj = read_trajectory(trajectory, field="--trajectory")
    sched_text = None
    if schedule is not None:
        from gpcpid.control.schedule import read_schedule

        with flag_names({"schedule": "--schedule", "path": "--schedule"}):
            # (refused now, not in a worker)
            read_schedule(schedule, Ts=veh.Ts, allow_failing_points=True)
        sched_text = Path(schedule).read_text(encoding="utf-8")
    mode = "schedule" if schedule else ("frozen" if frozen_point else "nodes")
    if frozen_point is not None:
        with flag_names({"point": "--frozen-point"}):
            veh.point(frozen_point)
    with flag_names({"runs": "--runs", "seed": "--seed", "uncertainty": "--uncertainty",
                     "speed_scatter": "--speed-scatter", "nodes": "--nodes"}):
        spec = FlightCampaignSpec(
            vehicle_data=data, trajectory=traj, runs=runs, controllers=mode,
            schedule_text=sched_text, point=frozen_point,
            nodes=8 if nodes is None else nodes, seed=seed, uncertainty=uncertainty,
            speed_scatter=DEFAULT_SPEED_SCATTER if speed_scatter is None else speed_scatter,
            reference=reference, setpoint=setpoint,
            noise_var=noise if "noise" in given else None,
            duration=duration if "duration" in given else None)
    ctx.call_on_close(OutputLock(out, "campaign", "--out").acquire().release)
    summ = run_flights(spec, out, chunk_size=chunk_size if "chunk_size" in given else 16,
                       workers=workers, scheduler=scheduler, progress=not quiet,
                       on_repair=lambda msg: click.echo(f"gpcpid: {msg}", err=True))
    worst = ", ".join(str(w["seed"]) for w in summ["worst"][:3])
    click.echo(f"gpcpid campaign: {summ['flights']} flights, {summ['meeting']} "
               f"({100 * summ['meets_fraction']:.3g} %) meet the tracking specification, "
               f"{summ['diverged']} diverged; worst flights' seeds {worst}; wrote "
               f"{out}/runs.parquet and {out}/summary.json")
