"""``gpcpid compare``: every controller on one scenario set (:mod:`gpcpid.compare`)."""

from __future__ import annotations

import click

from gpcpid.cli.options import given_options, vehicle_options
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import resolve_vehicle
from gpcpid.defaults import DEFAULT_COMPARE_RUNS, DEFAULT_DURATION, DEFAULT_TS
from gpcpid.errors import InputError

# (the comparison (numba, osqp, matplotlib) is imported inside the command, so that
# gpcpid --help stays fast)

__all__ = ["compare_cmd"]


@click.command("compare")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (compare.csv, compare.md, compare.html, figures).")
@click.option("--controllers", type=str, default=None,
              help="Comma-separated subset of gpc-pid-joint, gpc-pid-independent, "
                   "incremental, full-gpc, mpc, zn, simc, amigo [all].")
@click.option("--thruster", type=str, default="continuous", show_default=True,
              help="continuous or pwpf (on/off valve with the PWPF modulator).")
@click.option("--condition", type=str, default="high", show_default=True,
              help="Flight condition: high, middle or low.")
@click.option("--runs", type=int, default=DEFAULT_COMPARE_RUNS, show_default=True,
              help="Monte Carlo runs (A1, A2 dispersed by +-30 %).")
@click.option("--duration", type=float, default=DEFAULT_DURATION, show_default=True,
              help="Length of every run [s].")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
@vehicle_options
@guarded
def compare_cmd(out: str, controllers: str | None, thruster: str, condition: str,
                runs: int, duration: float, quiet: bool, vehicle: str | None = None,
                point: str | None = None, qbar: float | None = None,
                speed: float | None = None, altitude: float | None = None) -> None:
    """Every controller on one scenario set: step, disturbance, noise, +-30 % on A1/A2,
    Monte Carlo; writes DIR (docs/controllers.md). --vehicle FILE --point NAME: on the
    vehicle's plant, with its sensor noise (docs/vehicle.md)."""
    from gpcpid.compare import CompareOptions, run_compare
    from gpcpid.compare.registry import parse_controllers

    res, veh, _rec = resolve_vehicle(
        {"vehicle": vehicle, "point": point, "qbar": qbar, "speed": speed,
         "altitude": altitude, "condition": condition},
        given_options(click.get_current_context(), ("condition",)), noise_key=None)
    extra = {}
    if veh is not None:
        if veh.Ts != DEFAULT_TS:
            raise InputError("--vehicle", f"gpcpid compare runs at Ts = {DEFAULT_TS:g}; the "
                             f"vehicle file sets Ts = {veh.Ts:g}", vehicle)
        extra = {"plant": res["plant"], "noise_var": veh.sensor_noise}
    names = parse_controllers(controllers)
    opt = CompareOptions(controllers=tuple(names), thruster=thruster,
                         condition=res["condition"], runs=runs, duration=duration,
                         **extra).checked()
    rows = run_compare(out, opt, progress=None if quiet else
                       (lambda msg: click.echo(msg, err=True)))
    n_sc = len({r["scenario"] for r in rows})
    click.echo(f"gpcpid compare: {len(names)} controllers x {n_sc} scenarios; wrote "
               f"{out}/compare.csv, compare.md, compare.html and figures")
