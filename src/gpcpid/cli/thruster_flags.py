"""Command-line flags of the thruster valve, shared by ``gpcpid simulate``, ``campaign`` and
``sweep`` (imported by :mod:`gpcpid.cli.root` only).

``--thruster continuous|pwpf`` selects the valve; ``--km``, ``--tm``, ``--u-on``, ``--u-off``,
``--min-on``, ``--substeps`` set the PWPF modulator (:class:`~gpcpid.control.pwpf.
PwpfSettings`; defaults there). In ``gpcpid sweep --pwpf`` the four settings ``--km --tm
--u-on --u-off`` are axes (``LO:HI:N[:log]`` or one value) of :mod:`gpcpid.sweeps.pwpf`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from gpcpid.errors import InputError

# (.pwpf, which compiles numba code, is imported where it is used: gpcpid --help stays fast)

__all__ = ["FLAG_OF", "SCENARIO_FLAGS", "pwpf_sweep_command", "sweep_thruster",
           "thruster_from_flags", "thruster_options", "thruster_overrides"]

# scenario key / PwpfSettings field -> command-line flag
FLAG_OF = {"model": "--thruster", "km": "--km", "tm": "--tm", "u_on": "--u-on",
           "u_off": "--u-off", "min_on": "--min-on", "substeps": "--substeps"}
SCENARIO_FLAGS = {f"thruster.{k}": v for k, v in FLAG_OF.items()}


def thruster_options(axes: bool = False) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The click options ``--thruster`` and the modulator settings (as strings when ``axes``:
    ``gpcpid sweep`` takes axes for its ``--pwpf`` sweep)."""
    num: Any = str if axes else float
    ax = " (LO:HI:N[:log] with --pwpf)" if axes else ""
    opts = [
        click.option("--thruster", "thruster", type=str, default=None,
                     help="Thruster valve: continuous (the paper's) or pwpf (on/off valve "
                          "driven by a PWPF modulator) [continuous]."),
        click.option("--km", "km", type=num, default=None,
                     help=f"PWPF prefilter gain Km{ax} [4.5]."),
        click.option("--tm", "tm", type=num, default=None,
                     help=f"PWPF prefilter time constant Tm [s]{ax} [0.85]."),
        click.option("--u-on", "u_on", type=num, default=None,
                     help=f"PWPF trigger on-level, relative to the full opening{ax} [0.45]."),
        click.option("--u-off", "u_off", type=num, default=None,
                     help=f"PWPF trigger off-level (< u-on){ax} [0.15]."),
        click.option("--min-on", "min_on", type=float, default=None,
                     help="Valve minimum on-time [s] [0.01]."),
        click.option("--substeps", "substeps", type=int, default=None,
                     help="Modulator samples per control sample [10]."),
    ]

    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        for o in reversed(opts):
            fn = o(fn)
        return fn

    return deco


def _given(**vals: Any) -> dict[str, Any]:
    return {k: v for k, v in vals.items() if v is not None}


def thruster_overrides(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """Scenario overrides (``thruster.model``, ``thruster.km``, ...) from the flags given."""
    out = {"thruster.model": thruster} if thruster is not None else {}
    out.update({f"thruster.{k}": v for k, v in _given(**settings).items()})
    return out


def thruster_from_flags(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """``{"thruster": "pwpf", "pwpf": PwpfSettings}`` or ``{}`` (continuous valve) from the
    flags; errors name the flag."""
    from gpcpid.control.pwpf import THRUSTER_MODELS, PwpfSettings

    model = "continuous" if thruster is None else thruster
    if model not in THRUSTER_MODELS:
        raise InputError("--thruster", f"must be one of {list(THRUSTER_MODELS)}", thruster)
    given = _given(**settings)
    if model == "continuous":
        if given:
            k = next(iter(given))
            raise InputError(FLAG_OF[k], "modulator settings need --thruster pwpf", given[k])
        return {}
    try:
        return {"thruster": "pwpf", "pwpf": PwpfSettings(**given)}
    except InputError as err:
        key = err.field.removeprefix("pwpf.")
        raise InputError(FLAG_OF.get(key, err.field), err.allowed, err.got) from None


def sweep_thruster(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """:func:`thruster_from_flags` for the envelope sweep, whose setting flags are strings
    (one value each; axes belong to ``--pwpf``)."""
    from gpcpid.sweeps.pwpf import parse_setting_axis

    vals: dict[str, Any] = {}
    for k, v in _given(**settings).items():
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
