"""``gpcpid serve``: the interactive autopilot tuner, a local web page (:mod:`gpcpid.web`)."""

from __future__ import annotations

import socket

import click

from gpcpid.cli.root import guarded
from gpcpid.cli.validate import read_vehicle
from gpcpid.defaults import DEFAULT_SERVE_TIMEOUT
from gpcpid.errors import InputError, check_int_range, check_positive

# (the web application (uvicorn, starlette) is imported inside the command, so that
# gpcpid --help stays fast)

__all__ = ["MAX_SERVE_TIMEOUT", "serve_cmd"]

MAX_SERVE_TIMEOUT = 3600.0
"""Longest per-request time limit ``--timeout`` accepts [s]."""


@click.command("serve")
@click.option("--host", type=str, default="127.0.0.1", show_default=True,
              help="Address to bind (the page has no authentication: keep it local).")
@click.option("--port", type=int, default=8765, show_default=True, help="TCP port.")
@click.option("--open", "open_browser", is_flag=True, help="Open the page in a browser.")
@click.option("--workers", type=int, default=2, show_default=True,
              help="Worker threads computing the page's updates.")
@click.option("--timeout", type=float, default=DEFAULT_SERVE_TIMEOUT, show_default=True,
              help="Time limit [s] of one API request (beyond: 503 with the reason).")
@click.option("--vehicle", "vehicle", type=str, default=None,
              help="Vehicle TOML file (docs/vehicle.md): its [points.NAME] are the page's "
                   "presets, its actuators, sensor and Ts the page's plant [the paper's "
                   "three conditions].")
@guarded
def serve_cmd(host: str, port: int, open_browser: bool, workers: int, timeout: float,
              vehicle: str | None = None) -> None:
    """Interactive autopilot tuner: a local web page that redraws on every change.

    Every request is checked before any work (docs/serve.md: its bounds and error format);
    SIGINT or SIGTERM stops the server within a few seconds, even mid-computation. With
    --vehicle FILE the page designs for the file's vehicle at its named points (read once,
    at start; docs/serve.md, "A vehicle file")."""
    check_int_range("port", port, 1, 65535)
    check_int_range("workers", workers, 1, 16)
    if check_positive("--timeout", timeout) > MAX_SERVE_TIMEOUT:
        raise InputError("--timeout", f"must be a finite number in (0, {MAX_SERVE_TIMEOUT:g}] "
                         "seconds", timeout)
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError):
        raise InputError("host", "must be an address or name of this machine", host) from None
    page_vehicle = None
    if vehicle is not None:  # read (and refused) before the port is taken
        from gpcpid.web.vehicle import PageVehicle

        page_vehicle = PageVehicle(read_vehicle(vehicle), vehicle)
    with socket.socket(info[0][0], socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(info[0][4])
        except OSError as err:
            raise InputError("port", f"cannot listen on {host}:{port} ({err.strerror})",
                             port) from None
    from gpcpid.web.app import serve

    if page_vehicle is not None:
        click.echo(f"gpcpid serve: vehicle {page_vehicle.vehicle.name} ({vehicle}), points "
                   + ", ".join(page_vehicle.names), err=True)
    serve(host, port, open_browser=open_browser, workers=workers, timeout=timeout,
          echo=lambda line: click.echo(line, err=line.startswith("gpcpid: warning")),
          vehicle=page_vehicle)
