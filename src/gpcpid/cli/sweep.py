"""``gpcpid sweep``: the flight-envelope sweep (:mod:`gpcpid.sweeps.envelope`: gain schedule,
margins, IAE and energy split over a grid) or, with ``--pwpf``, the sweep over the PWPF
modulator's settings at one condition (:mod:`gpcpid.sweeps.pwpf`: ``--km --tm --u-on --u-off``
as axes ``LO:HI:N[:log]`` or one value)."""

from __future__ import annotations

import sys
from typing import Any

import click

from gpcpid.cli.options import TS, M, P, spec_kwargs, spec_options
from gpcpid.cli.root import guarded, warn
from gpcpid.cli.thruster_flags import (
    FLAG_OF,
    given_settings,
    thruster_from_flags,
    thruster_options,
)
from gpcpid.cli.validate import (
    DESIGN_FLAGS,
    check_actuators,
    check_sweep,
    check_workers,
    flag_errors,
    plant_condition,
)
from gpcpid.defaults import DEFAULT_DURATION, DEFAULT_MS, DEFAULT_R, DEFAULT_STEP
from gpcpid.errors import InputError
from gpcpid.files.outputs import locked_out

# (the sweeps (numba, pandas, matplotlib) are imported inside the functions, so that
# gpcpid --help stays fast)

__all__ = ["pwpf_sweep_command", "sweep_cmd", "sweep_thruster"]


@click.command("sweep")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (sweep.csv, schedule.csv, heatmaps.png, sweep.json).")
@click.option("--a1", "a1", type=str, default=None,
              help="A1 axis LO:HI:N[:log] (aero grid; default 0.02:20:8:log).")
@click.option("--a2", "a2", type=str, default=None,
              help="A2 axis LO:HI:N[:log] (aero grid; default 0.1:1:8:log).")
@click.option("--ka3", "ka3", type=float, default=0.35, show_default=True,
              help="Thruster effectiveness K*A3 (aero grid).")
@click.option("--vehicle", "vehicle", type=str, default=None,
              help="Vehicle TOML file (docs/vehicle.md): its plant at every (qbar, speed) point "
                   "of the physical grid (--qbar/--speed or --trajectory), its Ts and sensor "
                   "noise.")
@click.option("--trajectory", "trajectory", type=str, default=None,
              help="Trajectory CSV (docs/flight.md), with --vehicle: the grid spans its "
                   "(qbar, speed) envelope (--grid-size points).")
@click.option("--grid-size", "grid_size", type=str, default=None,
              help="NX:NY points of the --trajectory grid (qbar geometric, speed linear) [6:3].")
@click.option("--qbar", "qbar", type=str, default=None,
              help="Dynamic pressure axis [Pa] (physical grid; default 100:100000:8:log).")
@click.option("--speed", "speed", type=str, default=None,
              help="Speed axis [m/s] (physical grid; default 150:900:8).")
@P
@M
@TS
@click.option("--weights", "weights", type=str, default=None,
              help="auto (every point the default design of gpcpid design, for the "
                   "specification flags) or manual (the paper's move weights at every point; "
                   "implied by --r-fin/--r-thruster) [auto].")
@click.option("--ms", "ms", type=float, default=DEFAULT_MS, show_default=True,
              help="Maximum-sensitivity target of the automatic weights (the specification).")
@spec_options
@click.option("--spec-reserve", "spec_reserve", type=float, default=1.0, show_default=True,
              help="Design every point to the specification tightened by this factor in "
                   "[1, 2] (Ms - 1 and the noise cap divided by it, the margins times it), so "
                   "that the gains interpolated between the points still meet it (1: the "
                   "specification itself; automatic weights only).")
@click.option("--r-fin", "r_fin", type=float, default=None,
              help=f"Manual move weight R of the fin channel "
                   f"[{DEFAULT_R['custom']['fin']:g} with --weights manual].")
@click.option("--r-thruster", "r_thruster", type=float, default=None,
              help=f"Manual move weight R of the thruster channel "
                   f"[{DEFAULT_R['custom']['thruster']:g} with --weights manual].")
@click.option("--duration", type=float, default=DEFAULT_DURATION, show_default=True,
              help="Simulated time per point [s].")
@click.option("--step", "step", type=float, default=DEFAULT_STEP, show_default=True,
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
@thruster_options(axes=True)
@guarded
@flag_errors(DESIGN_FLAGS)
def sweep_cmd(out: str, a1: str | None, a2: str | None, ka3: float, qbar: str | None,
              speed: str | None, p: int | None, m: int | None, ts: float,
              r_fin: float | None, r_thruster: float | None,
              duration: float, step: float, workers: int, no_plot: bool, pwpf: bool = False,
              weights: str | None = None, ms: float = DEFAULT_MS,
              sensor_noise: float | None = None, noise_cap: float | None = None,
              margins: str | None = None, overshoot: str | None = None,
              filter_tf: str | None = None, vehicle: str | None = None,
              trajectory: str | None = None, grid_size: str | None = None,
              spec_reserve: float = 1.0, condition: str | None = None,
              actuators: str | None = None, noise: float | None = None,
              thruster: str | None = None, km: str | None = None, tm: str | None = None,
              u_on: str | None = None, u_off: str | None = None, min_on: float | None = None,
              substeps: int | None = None) -> None:
    """Flight-envelope sweep: gain schedule, margins, IAE and energy split over a grid
    (--pwpf: a sweep over the PWPF modulator's settings instead)."""
    pw = {"km": km, "tm": tm, "u_on": u_on, "u_off": u_off, "min_on": min_on,
          "substeps": substeps}
    check_workers(workers)
    if pwpf:
        if any(v is not None for v in (a1, a2, qbar, speed)):
            raise InputError("--pwpf", "sweeps the modulator's settings at one --condition; "
                             "--a1/--a2/--qbar/--speed are for the envelope sweep")
        given = [f for f, v in (("--weights", weights), ("--sensor-noise", sensor_noise),
                                ("--noise-cap", noise_cap), ("--margins", margins),
                                ("--overshoot", overshoot), ("--filter-tf", filter_tf))
                 if v is not None]
        if spec_reserve != 1.0:
            given.append("--spec-reserve")
        if given or ms != DEFAULT_MS:
            raise InputError(given[0] if given else "--ms", "is an option of the envelope "
                             "sweep's designs (the --pwpf sweep runs the design of "
                             "--condition with its defaults)")
        # the one validation path and output rule of the envelope sweep (its grid: one point)
        condition = "high" if condition is None else condition
        actuators = "both" if actuators is None else actuators
        plant_condition(condition)
        check_actuators(actuators)
        check_sweep(out, ts, p, m, r_fin, r_thruster, ka3, duration, 1)
        with locked_out(out, "sweep"):
            line = pwpf_sweep_command(out, thruster=thruster, condition=condition or "high",
                                      actuators=actuators or "both", p=p, m=m, ts=ts,
                                      duration=duration, step=step,
                                      noise=0.0 if noise is None else noise,
                                      plot=not no_plot, **pw)
        click.echo(line)
        return
    for flag, v in (("--condition", condition), ("--actuators", actuators), ("--noise", noise)):
        if v is not None:
            raise InputError(flag, "is an option of the --pwpf sweep (the envelope sweep's "
                             "grid sets the plant)", v)
    thr = sweep_thruster(thruster, **pw)
    from gpcpid.sweeps.envelope import (
        SweepConfig,
        design_failures,
        parse_axis,
        run_sweep,
        spec_misses,
    )

    veh, qbar, speed, ts = _vehicle_grid(vehicle, trajectory, grid_size, qbar, speed, ts,
                                         a1 is not None or a2 is not None)
    if veh is not None and sensor_noise is None:
        sensor_noise = veh.sensor_noise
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
    if weights is None:
        weights = "manual" if (r_fin is not None or r_thruster is not None) else "auto"
    spec = spec_kwargs(sensor_noise, noise_cap, margins, overshoot, filter_tf)
    cfg = SweepConfig(grid="physical" if physical else "aero", x=x, y=y, KA3=ka3, p=p, m=m,
                      Ts=ts, R_fin=r_fin, R_thruster=r_thruster, duration=duration, step=step,
                      weights=weights, ms=ms, **spec, **thr, vehicle=veh,
                      vehicle_file=vehicle, trajectory_file=trajectory, reserve=spec_reserve)
    with locked_out(out, "sweep"):
        df = run_sweep(out, cfg, workers=workers, progress=sys.stderr.isatty(),
                       plot=not no_plot)
    for where, tags, why in design_failures(df):  # (all points failing: an error, exit 2)
        warn(f"sweep point {where}", f"the {tags} design failed, its columns are empty: {why}")
    miss, fin_miss = spec_misses(df)  # (points without a design: warned above)
    if miss:
        warn("sweep", f"{miss} of {len(df)} points miss the specification (two actuators; "
             f"the fin alone at {fin_miss}): flagged in schedule.csv (both_meets_spec, "
             "both_spec_reason) and on the heat maps; gpcpid export --schedule refuses them "
             "without --allow-failing-points")
    along = df.attrs.get("along_trajectory")
    if along is not None and not along["all_pass"]:
        warn("sweep", f"the scheduled loop along the trajectory meets the specification at "
             f"{100 * along['pass_share']:.0f} % of {along['samples']} analysed samples (Ms "
             f"max {along['ms_max']:.3g}; schedule_along.csv): a denser --grid-size or "
             "--spec-reserve > 1 closes the gaps between the points")
    n_fail = int(df["fin_fails"].sum())
    click.echo(f"gpcpid sweep: {len(df)} points ({cfg.grid} grid {x.name} x {y.name}, "
               f"{cfg.weights} weights); "
               f"fin alone cannot hold the loop at {n_fail}; two actuators fail at "
               f"{int(df['both_fails'].sum())}; wrote {out}/sweep.csv, schedule.csv"
               + ("" if no_plot else ", heatmaps.png") + ", sweep.json")


def _vehicle_grid(vehicle: str | None, trajectory: str | None, grid_size: str | None,
                  qbar: str | None, speed: str | None, ts: float, aero: bool
                  ) -> tuple[Any, str | None, str | None, float]:
    """``--vehicle`` / ``--trajectory`` / ``--grid-size``: the vehicle, the physical grid's
    axes (from the trajectory's envelope when given) and the sample time (the vehicle's)."""
    from gpcpid.defaults import DEFAULT_TS

    if vehicle is None:
        for flag, v in (("--trajectory", trajectory), ("--grid-size", grid_size)):
            if v is not None:
                raise InputError(flag, "needs --vehicle FILE")
        return None, qbar, speed, ts
    if aero:
        raise InputError("--vehicle", "sweeps the physical grid (--qbar/--speed or "
                         "--trajectory), not --a1/--a2")
    from gpcpid.cli.validate import check_vehicle_ts, read_vehicle

    veh = read_vehicle(vehicle)
    ts = check_vehicle_ts(veh, ts, ts != DEFAULT_TS)
    if trajectory is None:
        if grid_size is not None:
            raise InputError("--grid-size", "sets the --trajectory grid")
        if qbar is None or speed is None:
            raise InputError("--vehicle", "give --qbar and --speed axes or --trajectory FILE")
        return veh, qbar, speed, ts
    if qbar is not None or speed is not None:
        raise InputError("--trajectory", "sets the grid's axes: give --trajectory or "
                         "--qbar/--speed, not both")
    from gpcpid.flight.trajectory import read_trajectory
    from gpcpid.sweeps.flight_envelope import trajectory_axes

    text = "6:3" if grid_size is None else grid_size
    parts = text.split(":")
    if len(parts) != 2 or not all(p.isdigit() and 1 <= int(p) <= 100 for p in parts):
        raise InputError("--grid-size", "must be NX:NY, integers in [1, 100]", grid_size)
    q_axis, v_axis = trajectory_axes(read_trajectory(trajectory, field="--trajectory"),
                                     int(parts[0]), int(parts[1]))
    return veh, q_axis, v_axis, ts


def sweep_thruster(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """:func:`~gpcpid.cli.thruster_flags.thruster_from_flags` for the envelope sweep, whose
    setting flags are strings (one value each; axes belong to ``--pwpf``)."""
    from gpcpid.sweeps.pwpf import parse_setting_axis

    vals: dict[str, Any] = {}
    for k, v in given_settings(**settings).items():
        if k in ("km", "tm", "u_on", "u_off"):
            a = parse_setting_axis(FLAG_OF[k], v)
            if a.n != 1:
                raise InputError(FLAG_OF[k], "one value for the envelope sweep (axes of the "
                                 "modulator's settings need --pwpf)", v)
            v = a.lo
        vals[k] = v
    return thruster_from_flags(thruster, **vals)


def pwpf_sweep_command(out: str, *, thruster: str | None, condition: str, actuators: str,
                       p: int, m: int, ts: float, duration: float, step: float, noise: float,
                       plot: bool, **settings: Any) -> str:
    """``gpcpid sweep --pwpf``: run :func:`gpcpid.sweeps.pwpf.run_pwpf_sweep` with the flags'
    axes (progress on stderr); returns the summary line."""
    from gpcpid.sweeps.pwpf import PwpfSweepConfig, parse_setting_axis, run_pwpf_sweep

    if thruster not in (None, "pwpf"):
        raise InputError("--thruster", "the --pwpf sweep runs the on/off valve (pwpf)",
                         thruster)
    kw: dict[str, Any] = {}
    for k in ("km", "tm", "u_on", "u_off"):
        if settings.get(k) is not None:
            kw[k] = parse_setting_axis(FLAG_OF[k], settings[k])
    for k in ("min_on", "substeps"):
        if settings.get(k) is not None:
            kw[k] = settings[k]
    cfg = PwpfSweepConfig(condition=condition, actuators=actuators, p=p, m=m, Ts=ts,
                          duration=duration, step=step, noise_var=noise, **kw)
    df = run_pwpf_sweep(out, cfg, plot=plot,
                        progress=lambda line: click.echo(line, err=True))
    return (f"gpcpid sweep --pwpf: {len(df)} settings ({int(df['valid'].sum())} valid), "
            f"{int(df['pareto'].sum())} on the Pareto front of (IAE, firings, propellant); "
            f"wrote {out}/pwpf_sweep.csv" + ("" if not plot else ", pwpf_tradeoff.png")
            + ", pwpf_sweep.json")
