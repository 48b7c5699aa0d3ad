"""Options and output helpers shared by several commands; their help texts read the defaults
from :mod:`gpcpid.defaults` instead of restating them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from gpcpid.defaults import DEFAULT_HORIZONS, DEFAULT_TS, PAPER_HORIZONS
from gpcpid.files.jsonio import dumps

__all__ = [
    "CONTROLLER",
    "HORIZONS_SEARCHED",
    "JSON",
    "TS",
    "M",
    "P",
    "channel_table",
    "emit",
    "fmt",
    "help_number",
    "margin_lines",
]


def help_number(x: float) -> str:
    """A default as the help texts write it (``1e-5``, not ``1e-05``)."""
    return f"{x:g}".replace("e-0", "e-").replace("e+0", "e+")


#: the horizons the automatic weight search tries, as the help texts name them
HORIZONS_SEARCHED = " and ".join(str(h) for h in DEFAULT_HORIZONS)

P = click.option("--p", "p", type=int, default=None,
                 help=f"Prediction horizon (samples) [automatic weights: chosen among "
                      f"{HORIZONS_SEARCHED}; manual: {PAPER_HORIZONS[0]}].")
M = click.option("--m", "m", type=int, default=None,
                 help=f"Control horizon (samples), 1 <= m <= p [automatic: chosen; manual: "
                      f"{PAPER_HORIZONS[1]}].")
TS = click.option("--ts", "ts", type=float, default=DEFAULT_TS, show_default=True,
                  help="Sample time [s].")
JSON = click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
CONTROLLER = click.option("--controller", "controller", type=str, default=None,
                          help="gpc-pid (default), incremental, full-gpc or mpc "
                               "(docs/controllers.md).")


def emit(data: dict[str, Any], as_json: bool, table: Callable[[dict[str, Any]], str]) -> None:
    """Print ``data`` as JSON (``--json``) or as the command's text table."""
    click.echo(dumps(data) if as_json else table(data))


def fmt(x: Any) -> str:
    """A number of a text table (6 significant digits)."""
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def channel_table(name: str, ch: dict[str, Any]) -> list[str]:
    """The text-table lines of one designed channel (reduced model, discrete model, gains,
    margins), shared by ``gpcpid design`` and ``gpcpid tune``."""
    g, mg, dm, rd = ch["gains"], ch.get("margins", {}), ch["discrete"], ch["reduced"]
    lines = [f"[{name}]",
             f"  reduced   num={[fmt(v) for v in rd['num']]} den={[fmt(v) for v in rd['den']]}"
             f" delay={fmt(rd['delay'])} s",
             f"  discrete  b1={fmt(dm['b1'])} b2={fmt(dm['b2'])} a1={fmt(dm['a1'])}"
             f" a2={fmt(dm['a2'])} h={dm['h']}",
             f"  gains     kp={fmt(g['kp'])} ki={fmt(g['ki'])} kd={fmt(g['kd'])}"
             f" tf={fmt(g['tf'])}"]
    if mg:
        lines += margin_lines(mg)
    return lines


def _num(x: Any, spec: str, sign: bool = False) -> str:
    """A margin of a table: ``-`` for ``null`` (an unstable loop's), ``inf`` kept."""
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    if isinstance(x, float) and x in (float("inf"), float("-inf")):
        return ("+" if sign and x > 0 else "") + str(x)
    return format(x, ("+" if sign else "") + spec)


def margin_lines(mg: dict[str, Any], indent: str = "  ") -> list[str]:
    """The lines of one break point's margins (a ``margins`` dict of the design JSON): the
    classic upper/lower gain margins by name, phase and delay margins (never negative on a
    stable loop), the crossover, and the disk margin (skew 0) when present."""
    lines = [f"{indent}margins   GM {_num(mg.get('gain_upper_db'), '.3g', True)}"
             f"/{_num(mg.get('gain_lower_db'), '.3g', True)} dB (up/down)"
             f"  PM {_num(mg.get('phase_deg'), '.3g')} deg  DM {_num(mg.get('delay_s'), '.3g')} s"
             f"  wc={fmt(mg.get('wc'))} rad/s"
             + ("" if mg.get("stable") is not False else "  (loop UNSTABLE: no margins)")]
    for key, name in (("disk", "disk"), ("multiloop_disk", "both-input disk")):
        dk = mg.get(key)
        if dk:
            lines.append(f"{indent}{name + ' ' * max(0, 9 - len(name))} "
                         f"GM {_num(dk.get('gain_upper_db'), '.3g', True)}"
                         f"/{_num(dk.get('gain_lower_db'), '.3g', True)} dB"
                         f"  PM {_num(dk.get('phase_deg'), '.3g')} deg"
                         f"  alpha={_num(dk.get('alpha'), '.4g')}"
                         f" at {_num(dk.get('w'), '.4g')} rad/s"
                         + (f" (unstructured bound {_num(dk.get('alpha_unstructured'), '.3g')})"
                            if key == "multiloop_disk" else ""))
    return lines
