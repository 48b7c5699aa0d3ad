"""``python -m gpcpid.cli.campaign_worker``: run a campaign from its JSON definition file.

``python -m gpcpid.cli.campaign_worker --definition FILE --out DIR [--workers N |
--scheduler ADDR] [--chunk-size K] [--progress]`` runs the campaign whose definition
(:meth:`~gpcpid.campaign.run.CampaignSpec.to_definition`) is in ``FILE`` into ``DIR``, with the
same checks as ``gpcpid campaign`` (:func:`gpcpid.cli.validate.check_campaign`). For a driver
that has a definition but not the command's flags (a batch job, a cluster's head node).
Errors: one line on stderr (``gpcpid: error: ...``), exit code 2 (input) or 1 (fault).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gpcpid.campaign.directory import load_definition, run_campaign_dir, summary_line
from gpcpid.cli.validate import check_campaign
from gpcpid.defaults import DEFAULT_CHUNK_SIZE
from gpcpid.files.outputs import cli_guard

__all__ = ["main"]

PROG = "python -m gpcpid.cli.campaign_worker"


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the campaign, print the summary line on
    stderr; returns the exit code."""
    ap = argparse.ArgumentParser(prog=PROG)
    ap.add_argument("--definition", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)

    def run() -> dict[str, Any]:
        spec = load_definition(a.definition)
        check_campaign(spec, a.out)  # the same checks as `gpcpid campaign`
        return run_campaign_dir(spec, a.out, chunk_size=a.chunk_size, workers=a.workers,
                                scheduler=a.scheduler, progress=a.progress,
                                on_repair=lambda m: print(f"gpcpid: {m}", file=sys.stderr))

    s, code = cli_guard(run, lambda line: print(f"gpcpid: error: {line}", file=sys.stderr))
    if code is not None:
        return code
    print(summary_line(s), file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
