"""Command-line flags of the thruster valve, shared by ``gpcpid simulate``, ``campaign`` and
``sweep``.

``--thruster continuous|pwpf`` selects the valve; ``--km``, ``--tm``, ``--u-on``, ``--u-off``,
``--min-on``, ``--substeps`` set the PWPF modulator (:class:`~gpcpid.control.pwpf.
PwpfSettings`; defaults there). In ``gpcpid sweep --pwpf`` the four settings ``--km --tm
--u-on --u-off`` are axes (``LO:HI:N[:log]`` or one value) of :mod:`gpcpid.sweeps.pwpf`
(:mod:`gpcpid.cli.sweep`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from gpcpid.errors import InputError

# (gpcpid.control.pwpf, which compiles numba code, is imported where it is used, so that
# gpcpid --help stays fast)

__all__ = ["FLAG_OF", "SCENARIO_FLAGS", "given_settings", "thruster_from_flags",
           "thruster_options", "thruster_overrides"]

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


def given_settings(**vals: Any) -> dict[str, Any]:
    """The modulator settings given on the command line (those not ``None``)."""
    return {k: v for k, v in vals.items() if v is not None}


def thruster_overrides(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """Scenario overrides (``thruster.model``, ``thruster.km``, ...) from the flags given."""
    out = {"thruster.model": thruster} if thruster is not None else {}
    out.update({f"thruster.{k}": v for k, v in given_settings(**settings).items()})
    return out


def thruster_from_flags(thruster: str | None, **settings: Any) -> dict[str, Any]:
    """``{"thruster": "pwpf", "pwpf": PwpfSettings}`` or ``{}`` (continuous valve) from the
    flags; errors name the flag."""
    from gpcpid.control.pwpf import THRUSTER_MODELS, PwpfSettings

    model = "continuous" if thruster is None else thruster
    if model not in THRUSTER_MODELS:
        raise InputError("--thruster", f"must be one of {list(THRUSTER_MODELS)}", thruster)
    given = given_settings(**settings)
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
