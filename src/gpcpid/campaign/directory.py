"""A gpcpid campaign on a directory: its definition, run (or resume) and summary.

:func:`run_campaign_dir` runs a :class:`~gpcpid.campaign.run.CampaignSpec` into ``DIR``
(layout: :mod:`gpcpid.campaign.store`) with the chunk function :data:`CHUNK_FN`, in this
process or on Dask (:func:`gpcpid.campaign.executor.execute`), and writes ``DIR/summary.json``.
The definition stored in ``DIR/campaign.json`` is the spec's JSON plus the package version and
the code fingerprint (:mod:`gpcpid.campaign.fingerprint`): a resume with other numbers is
refused. :func:`load_definition` reads a definition file for a worker-side driver
(``python -m gpcpid.cli.campaign_worker``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.campaign.arrow import read_column
from gpcpid.campaign.executor import execute
from gpcpid.campaign.fingerprint import code_fingerprint
from gpcpid.campaign.run import CampaignSpec, summarize_columns
from gpcpid.campaign.store import PARTS, definition_hash, part_files
from gpcpid.defaults import DEFAULT_CHUNK_SIZE
from gpcpid.errors import InputError
from gpcpid.files.jsonio import write_json
from gpcpid.files.outputs import OutputLock
from gpcpid.resources import MAX_SCENARIO_BYTES, check_nesting
from gpcpid.version import VERSION

__all__ = ["CHUNK_FN", "campaign_definition", "load_definition", "run_campaign_dir",
           "steps_per_run", "summarize_dir", "summary_line"]

CHUNK_FN = "gpcpid.campaign.run:run_chunk_columns"


def campaign_definition(spec: Any) -> dict[str, Any]:
    """The manifest definition of a :class:`~gpcpid.campaign.run.CampaignSpec`: its JSON
    definition plus the package version and :func:`code_fingerprint` (new code may change the
    numbers, so it is part of what a resumed directory must match)."""
    d = dict(spec.to_definition())
    d["gpcpid_version"] = VERSION
    d["gpcpid_code"] = code_fingerprint()
    return d


def summarize_dir(root: str | os.PathLike[str]) -> dict[str, Any]:
    """:func:`gpcpid.campaign.run.summarize` of a campaign directory, reading one column at a
    time (memory ~16 bytes per run instead of the whole table). Same numbers as
    ``summarize(load_runs(root))``."""
    files = part_files(Path(root) / PARTS)

    def col(name: str) -> np.ndarray:
        return read_column(files, name)

    return summarize_columns(col, lambda name: True)


def steps_per_run(spec: Any) -> int:
    """Samples simulated per run (``floor(duration / Ts) + 1``, as the simulator does)."""
    Ts = next(iter(spec.controllers.values())).Ts
    return math.floor(spec.duration / Ts + 1e-9) + 1


def run_campaign_dir(spec: Any, out: str | os.PathLike[str], *,
                     chunk_size: int = DEFAULT_CHUNK_SIZE, workers: int | None = None,
                     scheduler: str | None = None, client: Any = None, progress: bool = False,
                     summary_extra: dict[str, Any] | None = None,
                     on_repair: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run (or resume) the campaign ``spec`` into ``out`` and write ``out/summary.json``.

    In this process when ``workers``, ``scheduler`` and ``client`` are ``None``, else on Dask
    (see :func:`execute`). Returns the summary: :func:`summarize_dir` plus ``wall_s``,
    ``run_steps`` and ``run_steps_per_s`` (of the runs computed by this call), the chunk counts
    (``chunks_total``, ``chunks_computed``, ``chunks_skipped``), ``chunk_size``, ``workers``,
    ``scheduler`` and the definition ``hash``."""
    defn = campaign_definition(spec)
    with OutputLock(out, "campaign", field="out"):  # held until summary.json is written
        return _run_campaign_dir(spec, defn, out, chunk_size, workers, scheduler, client,
                                 progress, summary_extra, on_repair)


def _run_campaign_dir(spec: Any, defn: dict[str, Any], out: str | os.PathLike[str],
                      chunk_size: int, workers: int | None, scheduler: str | None,
                      client: Any, progress: bool, summary_extra: dict[str, Any] | None,
                      on_repair: Callable[[str], None] | None) -> dict[str, Any]:
    res = execute(out, defn, spec.runs, CHUNK_FN, chunk_size=chunk_size, workers=workers,
                  scheduler=scheduler, client=client, progress=progress, on_repair=on_repair)
    summ = summarize_dir(out)
    nk = steps_per_run(spec)
    summ.update({
        "hash": definition_hash(defn),
        "chunk_size": res.chunk_size, "chunks_total": res.chunks_total,
        "chunks_computed": res.chunks_computed, "chunks_skipped": res.chunks_skipped,
        "runs_computed": res.runs_computed, "steps_per_run": nk,
        "run_steps": res.runs_computed * nk, "wall_s": res.wall_s,
        "run_steps_per_s": (res.runs_computed * nk / res.wall_s) if res.wall_s > 0 else None,
        "workers": res.workers, "scheduler": res.scheduler,
    })
    if summary_extra:
        summ.update(summary_extra)
    write_json(Path(out) / "summary.json", summ)
    return summ


def summary_line(s: dict[str, Any]) -> str:
    """One line: runs, diverged, wall time, run-steps per second, chunks."""
    rate = s.get("run_steps_per_s")
    where = ("in-process" if not s.get("workers") and not s.get("scheduler")
             else s.get("scheduler") or f"{s['workers']} workers")
    return (f"campaign: {s['runs']} runs, {s['diverged']} diverged, {s['wall_s']:.1f} s, "
            f"{'-' if rate is None else f'{rate:.3g}'} run-steps/s ({where}; chunks "
            f"{s['chunks_computed']} computed, {s['chunks_skipped']} reused)")


def load_definition(path: str | os.PathLike[str]) -> Any:
    """Read and validate a campaign definition file (JSON of
    :meth:`~gpcpid.campaign.run.CampaignSpec.to_definition`); every problem is an
    :class:`InputError` naming ``--definition``."""
    p = Path(path)
    try:
        if not p.is_file():
            raise InputError("--definition", "file not found", str(path))
        if p.stat().st_size > 64 * MAX_SCENARIO_BYTES:
            raise InputError("--definition", f"at most {64 * MAX_SCENARIO_BYTES} bytes",
                             str(path))
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        if isinstance(e, InputError):
            raise
        raise InputError("--definition", f"must be a readable JSON file "
                         f"({e.__class__.__name__})", str(path)) from None
    check_nesting(d, "--definition", 8)
    if not isinstance(d, dict):
        raise InputError("--definition", "must be a JSON object")
    try:
        return CampaignSpec.from_definition(d)
    except InputError as e:
        raise InputError(f"--definition: {e.field}", e.allowed, e.got) from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
        what = f"missing key {e}" if isinstance(e, KeyError) else f"{e.__class__.__name__}"
        raise InputError("--definition", f"not a valid campaign definition ({what})") from None
