"""The output directory of one campaign: its manifest, its parts, and what a resume needs.

Layout of an output directory ``DIR``::

    DIR/campaign.json                       definition (package version included) and its hash
    DIR/runs.parquet/part-SSSSSSSSSS-EEEEEEEEEE.parquet   runs [S, E), sorted by run
    DIR/summary.json                        written when the campaign is complete

Until ``summary.json`` exists the dataset may be partial (an interrupted campaign); rerun the
command to complete it. One driver per ``DIR`` at a time (two drivers with different chunk
sizes on one ``DIR`` could write overlapping parts; the final check would then refuse the
result).

``pandas.read_parquet(DIR / "runs.parquet")`` reads the parts as one dataset (files are
discovered in name order, i.e. run order; :func:`load_runs` also sorts). A part is first written
to a hidden temporary file ``.part-...parquet.tmp-<uuid>`` (ignored by pyarrow, which skips
names starting with ``.``), flushed, fsync'ed and then renamed with :func:`os.replace`, so a part
is either complete or absent whatever kills the process.

Resume
    The part names carry their run range, so the *chunk size is not part of the definition*:
    :func:`missing_ranges` of the finished parts, split by :func:`chunk_ranges`, are the runs
    still to compute, whatever chunk size wrote the others.
Changed definition
    An existing ``DIR`` whose ``campaign.json`` hash differs is refused
    (:class:`~gpcpid.errors.InputError`) before anything is written (:meth:`CampaignStore.check`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpcpid.campaign.arrow import table_from_columns
from gpcpid.errors import InputError
from gpcpid.files.jsonio import replaced_atomically, write_json

if TYPE_CHECKING:  # pragma: no cover (types only)
    import pandas as pd

__all__ = [
    "MANIFEST",
    "PARTS",
    "PART_RE",
    "PART_TAG",
    "CampaignStore",
    "chunk_ranges",
    "definition_hash",
    "load_runs",
    "missing_ranges",
    "part_files",
    "part_name",
]

MANIFEST = "campaign.json"
PARTS = "runs.parquet"
PART_TAG = b"gpcpid.campaign"  # Parquet key-value metadata: the definition hash
PART_RE = re.compile(r"^part-(\d{10})-(\d{10})\.parquet$")


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def definition_hash(definition: dict[str, Any]) -> str:
    """SHA-256 (hex, first 16 digits) of the canonical JSON of ``definition``."""
    return hashlib.sha256(_canonical(definition).encode()).hexdigest()[:16]


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(prefix + str(k))
            else:
                out += _diff_keys(a[k], b[k], prefix + str(k) + ".")
        return out
    return [] if _canonical(a) == _canonical(b) else [prefix.rstrip(".") or "definition"]


def part_name(start: int, stop: int) -> str:
    """The file name of the part holding runs ``[start, stop)``."""
    return f"part-{start:010d}-{stop:010d}.parquet"


@dataclass
class CampaignStore:
    """The output directory of one campaign (see the module docstring for the layout)."""

    root: Path
    definition: dict[str, Any]
    n_runs: int

    @property
    def parts_dir(self) -> Path:
        return self.root / PARTS

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    @property
    def digest(self) -> str:
        return definition_hash(self.definition)

    @classmethod
    def open(cls, root: str | os.PathLike[str], definition: dict[str, Any],
             n_runs: int) -> CampaignStore:
        """Check ``root`` against ``definition`` and create it if needed.

        Raises :class:`InputError` (and writes nothing) if ``root`` holds another campaign, a
        non-dataset ``runs.parquet`` or is a file."""
        root = Path(root)
        st = cls(root=root, definition=definition, n_runs=int(n_runs))
        st.check()
        root.mkdir(parents=True, exist_ok=True)
        st.parts_dir.mkdir(exist_ok=True)
        if not st.manifest_path.exists():
            write_json(st.manifest_path, {"hash": st.digest, "n_runs": st.n_runs,
                                          "definition": definition})
        st._clean_tmp()
        return st

    def check(self) -> None:
        """Raise :class:`InputError` if ``root`` is a file, holds another campaign (a
        different definition hash, or parts without a manifest) or a non-dataset
        ``runs.parquet``; writes nothing."""
        root = self.root
        if root.exists() and not root.is_dir():
            raise InputError("out", f"{root} exists and is not a directory")
        if not root.exists():
            return
        if self.manifest_path.exists():
            try:
                old = json.loads(self.manifest_path.read_text())
                old_def, old_hash = old["definition"], old["hash"]
            except (OSError, ValueError, KeyError, TypeError):
                raise InputError("out", f"{root} holds an unreadable {MANIFEST}; use a new --out "
                                        "or delete it") from None
            if old_hash != self.digest:
                diff = _diff_keys(old_def, self.definition) or ["definition"]
                raise InputError("out", f"{root} holds a different campaign (differs in "
                                        f"{', '.join(diff[:6])}{', ...' if len(diff) > 6 else ''}"
                                        "); use a new --out or delete it")
        elif self.parts_dir.exists():
            raise InputError("out", f"{root} holds runs of an unknown campaign (no {MANIFEST}); "
                                    "use a new --out or delete it")
        if self.parts_dir.exists() and not self.parts_dir.is_dir():
            raise InputError("out", f"{self.parts_dir} is a file, not a dataset directory; use a "
                                    "new --out or delete it")

    def _clean_tmp(self) -> None:
        for p in self.parts_dir.glob(".part-*.tmp-*"):
            with contextlib.suppress(OSError):
                p.unlink()

    def done_ranges(self) -> list[tuple[int, int]]:
        """Run ranges ``[start, stop)`` of the finished parts, sorted."""
        out = []
        for p in self.parts_dir.iterdir():
            m = PART_RE.match(p.name)
            if m:
                a, b = int(m.group(1)), int(m.group(2))
                if 0 <= a < b <= self.n_runs:
                    out.append((a, b))
        return sorted(out)

    def write_part(self, start: int, stop: int, df: Any) -> Path:
        """Write the rows of runs ``[start, stop)`` atomically as one part (``df``: a
        DataFrame or a mapping of column arrays)."""
        # heavy: pyarrow (imports pandas' shim), only where parts are written
        import pyarrow as pa
        import pyarrow.parquet as pq

        if isinstance(df, dict):
            table = table_from_columns(df)
            runs = np.asarray(df.get("run", np.zeros(0)))
        else:
            table = pa.Table.from_pandas(df, preserve_index=False)
            runs = df["run"].to_numpy() if "run" in df else np.zeros(0)
        if table.num_rows != stop - start or not np.array_equal(runs, np.arange(start, stop)):
            raise RuntimeError(f"chunk [{start}, {stop}) returned runs "
                               f"{runs[:3].tolist()}...; expected {stop - start} rows in order")
        path = self.parts_dir / part_name(start, stop)
        meta = dict(table.schema.metadata or {})
        meta[PART_TAG] = self.digest.encode()
        with replaced_atomically(path) as tmp:
            pq.write_table(table.replace_schema_metadata(meta), tmp)
        return path

    def repair(self, report: Callable[[str], None] | None = None) -> list[str]:
        """Check every part before a resume: a part that cannot be read (truncated, not
        Parquet), has the wrong number of rows or runs, was written by another campaign
        (its ``gpcpid.campaign`` tag), or overlaps another part is deleted so that its runs
        are computed again. Returns (and passes to ``report``) one message per part."""
        import pyarrow.parquet as pq  # heavy: pyarrow, only on a resume's check

        msgs: list[str] = []
        good: list[tuple[int, int, Path]] = []
        for p in sorted(self.parts_dir.iterdir()):
            m = PART_RE.match(p.name)
            if not m:
                continue
            a, b = int(m.group(1)), int(m.group(2))
            why = None
            if not 0 <= a < b <= self.n_runs:
                why = f"run range [{a}, {b}) is outside [0, {self.n_runs})"
            else:
                try:
                    why = _part_problem(pq.read_metadata(p), a, b, self.digest)
                except Exception:
                    why = "unreadable (truncated or not a Parquet file)"
            if why is None:
                good.append((a, b, p))
                continue
            msgs.append(f"{PARTS}/{p.name}: {why}; deleted, its runs are computed again")
            with contextlib.suppress(OSError):
                p.unlink()
        pos = 0
        for a, b, p in sorted(good):
            if a < pos:
                msgs.append(f"{PARTS}/{p.name}: overlaps another part; deleted")
                with contextlib.suppress(OSError):
                    p.unlink()
                continue
            pos = b
        if report is not None:
            for msg in msgs:
                report(msg)
        return msgs


def _part_problem(md: Any, a: int, b: int, digest: str) -> str | None:
    """Why a part's Parquet footer does not fit runs ``[a, b)`` of campaign ``digest``."""
    tag = (md.metadata or {}).get(PART_TAG)
    if tag is not None and tag.decode(errors="replace") != digest:
        return "written by another campaign"
    if md.num_rows != b - a:
        return f"holds {md.num_rows} rows, expected {b - a}"
    names = md.schema.names
    if "run" not in names:
        return "has no run column"
    j = names.index("run")
    lo, hi = None, None
    for i in range(md.num_row_groups):
        st = md.row_group(i).column(j).statistics
        if st is None or not st.has_min_max:
            return None
        lo = st.min if lo is None else min(lo, st.min)
        hi = st.max if hi is None else max(hi, st.max)
    if lo is not None and (lo != a or hi != b - 1):
        return f"holds runs [{lo}, {hi}], expected [{a}, {b - 1}]"
    return None


def part_files(parts_dir: Path) -> list[Path]:
    """The finished parts of ``parts_dir`` in name (= run) order, as
    ``pandas.read_parquet(parts_dir)`` reads them."""
    return sorted(p for p in Path(parts_dir).iterdir() if PART_RE.match(p.name))


def missing_ranges(n_runs: int, done: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The complement of the union of ``done`` in ``[0, n_runs)``."""
    out, pos = [], 0
    for a, b in sorted(done):
        if a > pos:
            out.append((pos, a))
        pos = max(pos, b)
    if pos < n_runs:
        out.append((pos, n_runs))
    return out


def chunk_ranges(gaps: list[tuple[int, int]], chunk_size: int) -> list[tuple[int, int]]:
    """Split ``gaps`` at the multiples of ``chunk_size`` (aligned, so the chunks of a fresh
    campaign are ``[k c, (k+1) c)``)."""
    out = []
    for a, b in gaps:
        s = a
        while s < b:
            e = min(b, (s // chunk_size + 1) * chunk_size)
            out.append((s, e))
            s = e
    return out


def load_runs(root: str | os.PathLike[str], columns: list[str] | None = None) -> pd.DataFrame:
    """All runs of ``root``'s dataset, sorted by ``run`` (fresh index)."""
    import pandas as pd  # heavy: pandas, only for the DataFrame API

    df = pd.read_parquet(Path(root) / PARTS, columns=columns)
    if "run" in df.columns:
        df = df.sort_values("run", kind="stable")
    return df.reset_index(drop=True)
