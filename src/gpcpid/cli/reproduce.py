"""``gpcpid reproduce``: the paper's experiments E1-E8 (:mod:`gpcpid.report`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from gpcpid.cli.options import help_number
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import DESIGN_FLAGS, check_reproduce, flag_errors
from gpcpid.defaults import DEFAULT_MS

# (the experiments (numba, matplotlib) are imported inside the command, so that gpcpid --help
# stays fast)

__all__ = ["reproduce_cmd"]


@click.command("reproduce")
@click.option("--out", "out", type=click.Path(file_okay=False), required=True,
              help="Output directory (claims.json, report.html, report.md, figures/).")
@click.option("--only", type=str, default=None,
              help="Comma-separated subset of E1..E8, e.g. E1,E6 (default: all).")
@click.option("--duration", type=float, default=None,
              help="Length of every run [s] (default 200; event times scale for shorter runs).")
@click.option("--condition", type=str, default=None,
              help="Flight condition of E5-E8: high (default), middle or low.")
@click.option("--zn-mode", "zn_mode", type=str, default=None,
              help="Ziegler-Nichols on two actuators: both (default), fin or split.")
@click.option("--anti-windup", "anti_windup", type=str, default=None,
              help="Anti-windup of every PID: back-calculation (default), conditional, none.")
@click.option("--energy", type=str, default=None,
              help="Headline energy definition: integral (default), mean, sum, integral_rad.")
@click.option("--weights", type=str, default=None,
              help="GPC-PID weights: auto (default: largest integral gain at the Ms target) or "
                   "manual (the previous default weights in the paper's literal loop).")
@click.option("--allocation", type=str, default=None,
              help="Two actuators: joint (default with auto weights) or independent.")
@click.option("--ms", type=float, default=None,
              help=f"Ms target of the automatic weights (default {help_number(DEFAULT_MS)}).")
@click.option("--zn-reference-model", "zn_reference_model", is_flag=True,
              help="Feed the ZN-PID the GPC-PID's reference model too (default: raw step).")
@click.option("--no-sensitivity", "no_sensitivity", is_flag=True,
              help="Skip re-running each experiment under the other readings of the open "
                   "points.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@guarded
@flag_errors(DESIGN_FLAGS)
def reproduce_cmd(out: str, only: str | None, duration: float | None, condition: str | None,
                  zn_mode: str | None, anti_windup: str | None, energy: str | None,
                  weights: str | None, allocation: str | None, ms: float | None,
                  zn_reference_model: bool, no_sensitivity: bool, quiet: bool) -> None:
    """Run the paper's experiments E1-E8: figures, data, claims.json and reports."""
    from gpcpid.report import ReproduceOptions, reproduce

    check_reproduce(out, duration)
    kw: dict[str, Any] = {k: v for k, v in {
        "duration": duration, "condition": condition, "zn_mode": zn_mode,
        "anti_windup": anti_windup, "energy": energy, "weights": weights,
        "allocation": allocation, "ms": ms}.items() if v is not None}
    if zn_reference_model:
        kw["zn_reference_model"] = True
    if no_sensitivity:
        kw["sensitivity"] = False
    opt = ReproduceOptions(**kw)
    claims = reproduce(out, only=only, options=opt, progress=not quiet,
                       command="gpcpid " + " ".join(sys.argv[1:]))
    for c in claims:
        verdict = {True: "holds", False: "does NOT hold", None: "not checkable"}[c.holds]
        click.echo(f"{c.id}: {verdict}")
    click.echo(f"wrote {Path(out) / 'claims.json'}, report.html, report.md, figures/")
