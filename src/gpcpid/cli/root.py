"""The ``gpcpid`` command group: one-line errors and exit codes.

Every bad input ends with one line ``gpcpid: error: <field>: <what is allowed>`` on stderr
and exit code 2 (no traceback, nothing half-written). The commands live in one module each
(:mod:`gpcpid.cli.design`, ...) and are added to :data:`main` by :mod:`gpcpid.cli`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from typing import Any

import click

from gpcpid.cli.validate import usage_line
from gpcpid.errors import InputError
from gpcpid.files.outputs import cli_guard

__all__ = ["fail", "guarded", "main", "warn"]


def warn(field: str, why: str) -> None:
    """Print one line ``gpcpid: warning: <field>: <why>`` on stderr (a flag or setting that
    cannot act, a value that cannot be computed); the command goes on."""
    click.echo(f"gpcpid: warning: {field}: {why}", err=True)


def fail(msg: str) -> None:
    """Print ``gpcpid: error: <msg>`` on stderr and exit with code 2."""
    click.echo(f"gpcpid: error: {msg}", err=True)
    sys.exit(2)


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn :class:`InputError` (and click usage errors) into one line + exit code 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except InputError as err:
            fail(str(err))
        return None

    return wrapper


class _Group(click.Group):
    def main(self, *args: Any, **kwargs: Any) -> Any:  # one-line usage errors, exit 2
        kwargs.setdefault("standalone_mode", False)

        def run() -> Any:
            try:
                return super(_Group, self).main(*args, **kwargs)
            except click.exceptions.Exit as e:
                sys.exit(e.exit_code)
            except click.exceptions.Abort:
                fail("aborted")
            except click.UsageError as e:
                fail(usage_line(e))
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
