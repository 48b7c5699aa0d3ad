"""``gpcpid trajectory``: a point-mass flight (descent, ascent or glide) in the ICAO 1993
atmosphere, written as a trajectory CSV (``t, qbar, speed, altitude, mach``) that ``--trajectory``
reads (:mod:`gpcpid.flight.trajectory`; docs/flight.md).

The output is one file, under the project's output rule adapted to a file: ``--out`` names a
``.csv`` file whose directory exists and is writable (never created); an existing file is
replaced only when it is a previous ``gpcpid trajectory`` output (its header row is this
command's), anything else (another file, a directory, a link) is refused before any work; the
target is locked (``.NAME.gpcpid-lock`` beside it) while the command writes, and the file is
written beside it and renamed over it (all or nothing) with the umask's normal mode.
"""

from __future__ import annotations

import click

from gpcpid.cli.options import fmt
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import flag_names
from gpcpid.defaults import (
    DEFAULT_TRAJECTORY_BETA,
    DEFAULT_TRAJECTORY_DT,
    DEFAULT_TRAJECTORY_GAMMA,
    DEFAULT_TRAJECTORY_H0,
    DEFAULT_TRAJECTORY_MAX_DURATION,
    DEFAULT_TRAJECTORY_PROFILE,
    DEFAULT_TRAJECTORY_THRUST_ACCEL,
    DEFAULT_TRAJECTORY_V0,
)
from gpcpid.files.outputs import OutputLock, check_out_file

# (the trajectory module (the plant package loads scipy) is imported inside the command, so
# that gpcpid --help stays fast)

__all__ = ["trajectory_cmd"]

_FLAGS = {"profile": "--profile", "h0": "--h0", "v0": "--v0", "gamma": "--gamma",
          "beta": "--beta", "thrust_accel": "--thrust-accel", "h_end": "--h-end",
          "duration": "--duration", "dt": "--dt"}
_OWN_HEADERS = ("t,qbar,speed,altitude,mach", "t,qbar,speed")


def check_trajectory_out(out: str) -> None:
    """The output rule for the one CSV file (module docstring;
    :func:`gpcpid.files.outputs.check_out_file`)."""
    check_out_file(out, "trajectory", _OWN_HEADERS)


@click.command("trajectory")
@click.option("--profile", "profile", type=str, default=DEFAULT_TRAJECTORY_PROFILE,
              show_default=True, help="descent (guided dive), ascent (with thrust) or glide.")
@click.option("--h0", "h0", type=float, default=DEFAULT_TRAJECTORY_H0, show_default=True,
              help="Initial altitude [m].")
@click.option("--v0", "v0", type=float, default=DEFAULT_TRAJECTORY_V0, show_default=True,
              help="Initial speed [m/s].")
@click.option("--gamma", "gamma", type=float, default=None,
              help="Flight-path angle [deg], held constant (default: "
                   + ", ".join(f"{k} {v:g}" for k, v in DEFAULT_TRAJECTORY_GAMMA.items())
                   + ").")
@click.option("--beta", "beta", type=float, default=DEFAULT_TRAJECTORY_BETA, show_default=True,
              help="Ballistic coefficient m/(C_D S) [kg/m^2]; inf: no drag.")
@click.option("--thrust-accel", "thrust_accel", type=float,
              default=DEFAULT_TRAJECTORY_THRUST_ACCEL, show_default=True,
              help="Thrust per unit mass along the velocity [m/s^2].")
@click.option("--h-end", "h_end", type=float, default=None,
              help="Final altitude [m]: stop on reaching it (default: the ground, 0 m, for a "
                   "descent or glide; none for an ascent).")
@click.option("--duration", "duration", type=float, default=None,
              help=f"Longest flight [s] (default and at most "
                   f"{DEFAULT_TRAJECTORY_MAX_DURATION:g}).")
@click.option("--dt", "dt", type=float, default=DEFAULT_TRAJECTORY_DT, show_default=True,
              help="Row spacing of the CSV [s] (the last row is at the stop).")
@click.option("--out", "out", type=str, required=True,
              help="Output file FILE.csv (t, qbar, speed, altitude, mach).")
@guarded
def trajectory_cmd(profile: str, h0: float, v0: float, gamma: float | None, beta: float,
                   thrust_accel: float, h_end: float | None, duration: float | None, dt: float,
                   out: str) -> None:
    """A point-mass trajectory (flat earth, constant flight-path angle, ICAO 1993 atmosphere)
    as a CSV file for --trajectory. See docs/flight.md."""
    from gpcpid.flight.trajectory import generate_trajectory, write_trajectory

    check_trajectory_out(out)  # the output rule, before any work
    with OutputLock(out, "trajectory", "--out"):
        with flag_names(_FLAGS):
            traj = generate_trajectory(profile, h0=h0, v0=v0, gamma=gamma, beta=beta,
                                       thrust_accel=thrust_accel, h_end=h_end,
                                       duration=duration, dt=dt)
        check_trajectory_out(out)  # once more, just before the write
        write_trajectory(traj, out)
    assert traj.altitude is not None
    click.echo(f"gpcpid trajectory: wrote {out} ({len(traj)} rows, t 0 .. {fmt(traj.duration)} "
               f"s, altitude {fmt(float(traj.altitude[0]))} -> {fmt(float(traj.altitude[-1]))} "
               f"m, speed {fmt(float(traj.speed[0]))} -> {fmt(float(traj.speed[-1]))} m/s, "
               f"qbar {fmt(float(traj.qbar.min()))} .. {fmt(float(traj.qbar.max()))} Pa)")
