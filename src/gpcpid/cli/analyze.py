"""``gpcpid analyze``: the designed loop's Bode, Nyquist (with the ``1/Ms`` circle), ``|S|`` and
``|T|``, disk margins against frequency and the linear closed-loop step, each as PNG and SVG
with the CSV of its data, and the design's margins (``margins.json``); takes ``gpcpid
design``'s options (all but ``--json`` and ``--controller``). See docs/analyze.md."""

from __future__ import annotations

import copy
from typing import Any

import click

from gpcpid.cli.design import build_design, design_cmd
from gpcpid.cli.options import fmt
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import DESIGN_FLAGS, flag_names
from gpcpid.files.outputs import check_out, staged_dir

# (the design (numba) and the analysis are imported inside the command, so that gpcpid --help
# stays fast)

__all__ = ["analyze_cmd"]


def _design_options() -> list[click.Parameter]:
    """Copies of ``gpcpid design``'s options (all but ``--json`` and ``--controller``)."""
    return [copy.copy(p) for p in design_cmd.params if p.name not in ("as_json", "controller")]


@click.command("analyze")
@click.option("--out", "out", type=str, required=True,
              help="Output directory: {bode,nyquist,sensitivity,disk_margins,step}.{png,svg,csv}, "
                   "margins.json, analysis.json.")
@guarded
def analyze_cmd(out: str, **design_opts: Any) -> None:
    """Loop plots of the design of `gpcpid design`: Bode (at the sensor and at each actuator
    input), Nyquist with the 1/Ms circle, |S| and |T|, disk margins, the closed-loop step.

    Give --condition C [design flags]. See docs/analyze.md."""
    from gpcpid.analyze.write import analyze_loop, write_analysis

    check_out(out, "analyze")  # the output rule, before any work
    with staged_dir(out, "analyze") as tmp:  # the lock, held from here on
        with flag_names(DESIGN_FLAGS):
            design = build_design(**design_opts)
        a = analyze_loop(design)
        write_analysis(a, tmp, title=f" ({design.plant.name}, "
                                     f"{'+'.join(design.channels)})")
    s = a.summary()["breaks"]["sensor"]
    dm = s["disk_margin"]
    disk = (f"disk margin {fmt(dm['alpha'])} (gain {fmt(dm['gain_db'])} dB, phase "
            f"{fmt(dm['phase_deg'])} deg)" if dm["gain_db"] is not None
            else "UNSTABLE: no disk margin")
    click.echo(f"gpcpid analyze: wrote {out}/{{bode,nyquist,sensitivity,disk_margins,step}}"
               f".{{png,svg,csv}},{{margins,analysis}}.json  Ms={fmt(s['ms'])}  "
               f"Mt={fmt(s['mt'])}  {disk}")


analyze_cmd.params.extend(_design_options())
