"""``gpcpid serve``: the interactive autopilot tuner, a local web page (:mod:`gpcpid.web`)."""

from __future__ import annotations

import socket

import click

from gpcpid.cli.root import guarded
from gpcpid.errors import InputError, check_int_range

# (the web application (uvicorn, starlette) is imported inside the command, so that
# gpcpid --help stays fast)

__all__ = ["serve_cmd"]


@click.command("serve")
@click.option("--host", type=str, default="127.0.0.1", show_default=True,
              help="Address to bind (the page has no authentication: keep it local).")
@click.option("--port", type=int, default=8765, show_default=True, help="TCP port.")
@click.option("--open", "open_browser", is_flag=True, help="Open the page in a browser.")
@click.option("--workers", type=int, default=2, show_default=True,
              help="Worker threads computing the page's updates.")
@guarded
def serve_cmd(host: str, port: int, open_browser: bool, workers: int) -> None:
    """Interactive autopilot tuner: a local web page that redraws on every change."""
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
