"""Options and output helpers shared by several commands; their help texts read the defaults
from :mod:`gpcpid.defaults` instead of restating them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from gpcpid.defaults import (
    DEFAULT_HORIZONS,
    DEFAULT_NOISE_CAP,
    DEFAULT_OVERSHOOT,
    DEFAULT_SENSOR_NOISE,
    DEFAULT_TS,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError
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
    "given_options",
    "help_number",
    "margin_lines",
    "spec_kwargs",
    "spec_options",
    "vehicle_options",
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


SENSOR_NOISE = click.option(
    "--sensor-noise", "sensor_noise", type=float, default=None,
    help=f"Sensor noise variance [deg^2 per sample] the design must tolerate "
         f"[{help_number(DEFAULT_SENSOR_NOISE)} for the vehicle, the paper's; 0: none].")
NOISE_CAP = click.option(
    "--noise-cap", "noise_cap", type=float, default=None,
    help=f"Cap on each command's noise rms as a fraction of its limit "
         f"[{help_number(DEFAULT_NOISE_CAP)}].")
MARGINS = click.option(
    "--margins", "margins", type=str, default=None,
    help="Flight-control margins: mil (MIL-F-9490D: GM >= 6 dB up and down, PM >= 45 deg at "
         "the sensor and at each actuator input) or none [mil for the vehicle].")
OVERSHOOT = click.option(
    "--overshoot", "overshoot", type=str, default=None,
    help=f"Cap on the set-point overshoot (a fraction, or none) "
         f"[{help_number(DEFAULT_OVERSHOOT)}].")
FILTER_TF = click.option(
    "--filter-tf", "filter_tf", type=str, default=None,
    help="Measurement filter 1/(1 + s Tf + (s Tf)^2/2): auto (designed with the weights) or "
         "Tf [s] (0: none) [auto with automatic weights, 0 with manual ones].")


def spec_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The specification's flags (``--sensor-noise``, ``--noise-cap``, ``--margins``,
    ``--overshoot``, ``--filter-tf``) of ``design``, ``export`` and ``tune``."""
    for opt in (FILTER_TF, OVERSHOOT, MARGINS, NOISE_CAP, SENSOR_NOISE):
        f = opt(f)
    return f


VEHICLE = click.option(
    "--vehicle", "vehicle", type=str, default=None,
    help="Vehicle TOML file (docs/vehicle.md): the plant at --point NAME or at --qbar/--speed "
         "[--altitude]; its Ts and sensor noise are the defaults (instead of --condition).")
POINT = click.option("--point", "point", type=str, default=None,
                     help="With --vehicle: one of the file's [points.NAME] [the only point].")
QBAR = click.option("--qbar", "qbar", type=float, default=None,
                    help="With --vehicle: dynamic pressure [Pa] (with --speed).")
SPEED = click.option("--speed", "speed", type=float, default=None,
                     help="With --vehicle: airspeed [m/s] (with --qbar).")
ALTITUDE = click.option("--altitude", "altitude", type=float, default=None,
                        help="With --vehicle and --qbar/--speed: altitude [m] [from the "
                             "density 2 qbar / V^2].")


def vehicle_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The vehicle's flags (``--vehicle``, ``--point``, ``--qbar``, ``--speed``,
    ``--altitude``) of ``design``, ``export``, ``simulate`` and ``compare``."""
    for opt in (ALTITUDE, SPEED, QBAR, POINT, VEHICLE):
        f = opt(f)
    return f


def given_options(ctx: click.Context, names: Any) -> set[str]:
    """The option names among ``names`` given on the command line (or the environment)."""
    out = set()
    for n in names:
        src = ctx.get_parameter_source(n)
        if src is not None and src.name in ("COMMANDLINE", "ENVIRONMENT"):
            out.add(n)
    return out


def spec_kwargs(sensor_noise: float | None, noise_cap: float | None, margins: str | None,
                overshoot: str | None, filter_tf: str | None) -> dict[str, Any]:
    """The library keywords of the specification's flags (text forms parsed: ``none``, ``auto``
    and numbers); a value that is not one refuses with the flag named."""
    out: dict[str, Any] = {"sensor_noise": sensor_noise, "noise_cap": noise_cap,
                           "margins": margins}
    out["overshoot"] = _number_or("--overshoot", overshoot, "none",
                                  "must be a fraction >= 0 or none")
    out["filter_tf"] = _number_or("--filter-tf", filter_tf, "auto",
                                  "must be auto or a time constant >= 0 [s]")
    return out


def _number_or(flag: str, value: str | None, word: str, allowed: str) -> Any:
    if value is None or value == word:
        return value
    try:
        return float(value)
    except ValueError:
        raise InputError(flag, allowed, value) from None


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
