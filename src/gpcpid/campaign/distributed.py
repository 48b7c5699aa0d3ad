"""Chunked, resumable, fault-tolerant execution of Monte Carlo campaigns (local or on Dask).

A campaign of ``n`` runs is a pure function of its *definition* (every parameter that affects a
result, plus the package version): run ``i`` draws everything random from its own stream
(seeded from the campaign seed and ``i``), so a run's row does not depend on which chunk, worker
or attempt computed it. This module only decides *where* and *in which pieces* the runs are
computed and how the pieces are stored; what a run is comes from a *chunk function*
``fn(definition, start, stop) -> pandas.DataFrame`` or a mapping of equal-length column arrays
(one row per run ``start <= run < stop``, a ``run`` column, a boolean ``diverged`` column),
importable by name so that Dask workers can run it. ``gpcpid campaign`` uses
:func:`gpcpid.campaign.run.run_chunk_columns` (columns: no pandas, whose import costs ~0.4 s
of the command's start-up); the files are the same.

Layout of an output directory ``DIR``::

    DIR/campaign.json                       definition (package version included) and its hash
    DIR/runs.parquet/part-SSSSSSSSSS-EEEEEEEEEE.parquet   runs [S, E), sorted by run
    DIR/summary.json                        written when the campaign is complete

The in-process mode writes the same layout. Until ``summary.json`` exists the dataset may be
partial (an interrupted campaign); rerun the command to complete it. One driver per ``DIR`` at a
time (two drivers with different chunk sizes on one ``DIR`` could write overlapping parts; the
final check would then refuse the result).

``pandas.read_parquet(DIR / "runs.parquet")`` reads the parts as one dataset (files are
discovered in name order, i.e. run order; :func:`load_runs` also sorts). A part is first written
to a hidden temporary file ``.part-...parquet.tmp-<uuid>`` (ignored by pyarrow, which skips
names starting with ``.``), flushed, fsync'ed and then renamed with :func:`os.replace`, so a part
is either complete or absent whatever kills the process.

Resume
    Re-running on the same ``DIR`` computes only the run ranges no part covers. The part names
    carry their run range, so the *chunk size is not part of the definition*: a resume with
    another ``chunk_size`` fills the gaps in chunks of the new size and the result is the same
    (it cannot change results; a test checks this).
Changed definition
    An existing ``DIR`` whose ``campaign.json`` hash differs is refused
    (:class:`~gpcpid.errors.InputError`) before anything is written.
Faults
    ``--workers N`` starts a :class:`distributed.LocalCluster` (scheduler + ``N`` nanny-managed
    worker processes, one thread each). A killed worker is restarted by its nanny and its
    tasks are rescheduled by the scheduler; tasks also get ``retries=2`` for exceptions. The
    driver writes the parts; if the driver itself dies, its cluster dies with it (children)
    and at most the chunks in flight are lost. At most ``2 * workers + 2`` chunks are in flight
    at any time, so the driver's and the workers' memory stays bounded for any campaign size.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import logging
import os
import re
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

from gpcpid.defaults import DEFAULT_CHUNK_SIZE
from gpcpid.errors import InputError
from gpcpid.files.jsonio import dumps
from gpcpid.version import VERSION

__all__ = [
    "CHUNK_FN",
    "MANIFEST",
    "PARTS",
    "CampaignStore",
    "ChunkError",
    "ChunkResult",
    "campaign_definition",
    "chunk_ranges",
    "code_fingerprint",
    "dask_client",
    "definition_hash",
    "execute",
    "load_definition",
    "load_runs",
    "missing_ranges",
    "run_campaign_dir",
    "summarize_dir",
    "summary_line",
]

MANIFEST = "campaign.json"
PARTS = "runs.parquet"
PART_TAG = b"gpcpid.campaign"  # Parquet key-value metadata: the definition hash
_PART_RE = re.compile(r"^part-(\d{10})-(\d{10})\.parquet$")
MAX_CHUNK_SIZE = 10_000_000

ChunkFn = Callable[[dict[str, Any], int, int], Any]  # -> DataFrame or {column: array}


# ---------------------------------------------------------------------------------------
# definition and store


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
    return f"part-{start:010d}-{stop:010d}.parquet"


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as indented strict JSON (non-finite numbers become ``null``),
    atomically (temporary file, fsync, rename)."""
    text = dumps(data) + "\n"
    _atomic_write_bytes(Path(path), text.encode())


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
        st._check()
        root.mkdir(parents=True, exist_ok=True)
        st.parts_dir.mkdir(exist_ok=True)
        if not st.manifest_path.exists():
            write_json_atomic(st.manifest_path, {"hash": st.digest, "n_runs": st.n_runs,
                                                 "definition": definition})
        st._clean_tmp()
        return st

    def _check(self) -> None:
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
            m = _PART_RE.match(p.name)
            if m:
                a, b = int(m.group(1)), int(m.group(2))
                if 0 <= a < b <= self.n_runs:
                    out.append((a, b))
        return sorted(out)

    def write_part(self, start: int, stop: int, df: Any) -> Path:
        """Write the rows of runs ``[start, stop)`` atomically as one part (``df``: a
        DataFrame or a mapping of column arrays)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if isinstance(df, dict):
            from gpcpid.campaign.arrow import table_from_columns

            table = table_from_columns(df)
            runs = np.asarray(df.get("run", np.zeros(0)))
        else:
            table = pa.Table.from_pandas(df, preserve_index=False)
            runs = df["run"].to_numpy() if "run" in df else np.zeros(0)
        if table.num_rows != stop - start or not np.array_equal(runs, np.arange(start, stop)):
            raise RuntimeError(f"chunk [{start}, {stop}) returned runs "
                               f"{runs[:3].tolist()}...; expected {stop - start} rows in order")
        path = self.parts_dir / part_name(start, stop)
        tmp = self.parts_dir / f".{path.name}.tmp-{uuid.uuid4().hex}"
        meta = dict(table.schema.metadata or {})
        meta[PART_TAG] = self.digest.encode()
        try:
            pq.write_table(table.replace_schema_metadata(meta), tmp)
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        return path

    def repair(self, report: Callable[[str], None] | None = None) -> list[str]:
        """Check every part before a resume: a part that cannot be read (truncated, not
        Parquet), has the wrong number of rows or runs, was written by another campaign
        (its ``gpcpid.campaign`` tag), or overlaps another part is deleted so that its runs
        are computed again. Returns (and passes to ``report``) one message per part."""
        import pyarrow.parquet as pq

        msgs: list[str] = []
        good: list[tuple[int, int, Path]] = []
        for p in sorted(self.parts_dir.iterdir()):
            m = _PART_RE.match(p.name)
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
    import pandas as pd

    df = pd.read_parquet(Path(root) / PARTS, columns=columns)
    if "run" in df.columns:
        df = df.sort_values("run", kind="stable")
    return df.reset_index(drop=True)


# ---------------------------------------------------------------------------------------
# execution


def resolve(fn: str | ChunkFn) -> ChunkFn:
    """A chunk function from ``"package.module:function"`` (or the function itself)."""
    if callable(fn):
        return fn
    mod, _, name = fn.partition(":")
    return getattr(importlib.import_module(mod), name)


def _run_chunk(fn_ref: str, definition: dict[str, Any], start: int,
               stop: int) -> tuple[int, int, pd.DataFrame]:
    df = resolve(fn_ref)(definition, start, stop)
    return start, stop, df


def _warm(fn_ref: str, definition: dict[str, Any]) -> int:
    """Run one tiny chunk (numba compile / cache load, design cache) in this process."""
    resolve(fn_ref)(definition, 0, 1)
    return os.getpid()


@dataclass
class ChunkResult:
    """Outcome of :func:`execute` (all counts cover the whole campaign, resumed or not)."""

    n_runs: int
    chunk_size: int
    chunks_total: int
    chunks_computed: int
    chunks_skipped: int
    runs_computed: int
    wall_s: float
    workers: int | None
    scheduler: str | None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        return d


class _Progress:
    """Rich progress bar on stderr (runs done / total, rate, elapsed, ETA)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.enabled = enabled
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            ProgressColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        from rich.text import Text

        class _Rate(ProgressColumn):
            def render(self, task: Any) -> Text:
                sp = task.finished_speed or task.speed
                return Text("-- runs/s" if sp is None else f"{sp:,.0f} runs/s")

        self.p = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(), _Rate(),
                          TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                          console=Console(stderr=True), transient=False,
                          speed_estimate_period=60.0)
        self.p.start()
        self.t = self.p.add_task("runs", total=total, completed=done)

    def advance(self, n: int) -> None:
        if self.enabled:
            self.p.advance(self.t, n)

    def close(self) -> None:
        if self.enabled:
            self.p.stop()


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client` on a new ``LocalCluster(n_workers=workers,
    threads_per_worker=1, processes=True)`` or on the existing ``scheduler``. Each local worker
    runs numba single-threaded (``NUMBA_NUM_THREADS=1``): parallelism comes from processes."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise InputError("--scheduler", f"cannot connect to {scheduler} ({e})") from None
        try:
            yield client
        finally:
            client.close()
        return
    env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}  # warnings are not output
    cluster = LocalCluster(n_workers=int(workers or 1), threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR, env=env,
                           memory_limit=0)
    client = Client(cluster)
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        with contextlib.suppress(Exception):
            cluster.close()


def execute(root: str | os.PathLike[str], definition: dict[str, Any], n_runs: int,
            fn: str, *, chunk_size: int = DEFAULT_CHUNK_SIZE, workers: int | None = None,
            scheduler: str | None = None, client: Any = None, progress: bool = False,
            retries: int = 2, on_part: Callable[[int, int], None] | None = None,
            on_repair: Callable[[str], None] | None = None) -> ChunkResult:
    """Compute the runs of ``[0, n_runs)`` that ``root`` does not hold yet.

    ``fn`` names the chunk function (``"module:function"``). Execution is in this process when
    ``workers``, ``scheduler`` and ``client`` are all ``None``; on a new ``LocalCluster`` with
    ``workers`` processes; on an existing cluster at ``scheduler``; or on ``client``. Returns a
    :class:`ChunkResult`; the dataset is then complete (exactly ``n_runs`` rows).

    ``root`` is locked (:class:`gpcpid.files.outputs.OutputLock`) while this runs: a second driver
    gets :class:`InputError` at once. Parts that are damaged, foreign or overlapping are
    reported to ``on_repair`` and recomputed (:meth:`CampaignStore.repair`). If ``root`` did
    not exist and the call fails before its first part, ``root`` is removed again."""
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
            or not 1 <= chunk_size <= MAX_CHUNK_SIZE:
        raise InputError("--chunk-size", f"must be an integer in [1, {MAX_CHUNK_SIZE}]",
                         chunk_size)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= 1024):
        raise InputError("--workers", "must be an integer in [1, 1024]", workers)
    if workers is not None and scheduler is not None:
        raise InputError("--workers", "give --workers or --scheduler, not both")
    if scheduler is not None and not re.match(r"^(tcp|tls|inproc|ws|wss)://\S+$", scheduler):
        raise InputError("--scheduler", "must be an address like tcp://HOST:PORT", scheduler)
    resolve(fn)  # fail early on a bad reference
    t0 = time.perf_counter()
    # refuse a different campaign before anything is written or started
    probe = CampaignStore(root=Path(root), definition=definition, n_runs=int(n_runs))
    probe._check()
    from gpcpid.files.outputs import OutputLock

    root_p = Path(root)
    created = not root_p.exists()
    lock = OutputLock(root_p, "campaign", field="out").acquire()
    try:
        try:
            return _execute_locked(root_p, definition, n_runs, fn, int(chunk_size), workers,
                                   scheduler, client, progress, retries, on_part, on_repair,
                                   t0)
        except BaseException:
            if created:
                _remove_if_unused(root_p)
            raise
    finally:
        lock.release()


def _remove_if_unused(root: Path) -> None:
    """Delete a campaign directory this call created when it holds no finished part."""
    import shutil

    parts = root / PARTS
    with contextlib.suppress(OSError):
        if not parts.is_dir() or not any(_PART_RE.match(p.name) for p in parts.iterdir()):
            shutil.rmtree(root, ignore_errors=True)


def _execute_locked(root: Path, definition: dict[str, Any], n_runs: int, fn: str,
                    chunk_size: int, workers: int | None, scheduler: str | None, client: Any,
                    progress: bool, retries: int,
                    on_part: Callable[[int, int], None] | None,
                    on_repair: Callable[[str], None] | None, t0: float) -> ChunkResult:
    probe = CampaignStore(root=root, definition=definition, n_runs=int(n_runs))
    probe._check()  # again, now that no other driver can change it
    done0 = probe.done_ranges() if probe.parts_dir.is_dir() else []
    local = client is None and workers is None and scheduler is None
    with contextlib.ExitStack() as stack:
        cl = client
        if cl is None and not local and missing_ranges(n_runs, done0):
            cl = stack.enter_context(dask_client(workers, scheduler))  # connect, then write
        store = CampaignStore.open(root, definition, n_runs)
        store.repair(on_repair)
        todo = chunk_ranges(missing_ranges(n_runs, store.done_ranges()), int(chunk_size))
        bar = _Progress(n_runs, n_runs - sum(b - a for a, b in todo), progress)

        def _write(a: int, b: int, df: pd.DataFrame) -> None:
            store.write_part(a, b, df)
            bar.advance(b - a)
            if on_part is not None:
                on_part(a, b)

        try:
            nw: int | None = workers
            if todo and cl is None:
                f = resolve(fn)
                for a, b in todo:
                    try:
                        df = f(definition, a, b)
                    except (InputError, OSError, MemoryError):
                        raise
                    except Exception as e:
                        raise ChunkError(a, b, e) from e
                    _write(a, b, df)
            elif todo:
                nw = _run_dask(cl, todo, fn, definition, retries, _write)
        finally:
            bar.close()
    final = store.done_ranges()
    covered = sum(b - a for a, b in final)
    if missing_ranges(n_runs, final) or covered != n_runs:
        raise RuntimeError(f"campaign incomplete or overlapping parts: {covered} of {n_runs} runs")
    return ChunkResult(n_runs=int(n_runs), chunk_size=int(chunk_size),
                       chunks_total=len(final), chunks_computed=len(todo),
                       chunks_skipped=len(final) - len(todo),
                       runs_computed=sum(b - a for a, b in todo),
                       wall_s=time.perf_counter() - t0, workers=nw, scheduler=scheduler)


def _run_dask(client: Any, todo: list[tuple[int, int]], fn: str, definition: dict[str, Any],
              retries: int, write: Callable[[int, int, pd.DataFrame], None]) -> int:
    from distributed import as_completed

    nw = max(1, sum(client.nthreads().values()))  # worker threads (1 per local worker)
    # warm every worker (numba cache / compile, design cache) before the clock of the chunks
    with contextlib.suppress(Exception):
        client.run(_warm, fn, definition)
    digest = definition_hash(definition)
    window = 2 * nw + 2
    pending = iter(todo)

    def submit(a: int, b: int) -> Any:
        return client.submit(_run_chunk, fn, definition, a, b, retries=retries, pure=False,
                             key=f"gpcpid-chunk-{digest}-{a}-{b}-{uuid.uuid4().hex[:8]}")

    ac = as_completed()
    ranges: dict[str, tuple[int, int]] = {}

    def add(a: int, b: int) -> None:
        fut = submit(a, b)
        ranges[fut.key] = (a, b)
        ac.add(fut)

    for _ in range(window):
        nxt = next(pending, None)
        if nxt is None:
            break
        add(*nxt)
    for fut in ac:
        try:
            a, b, df = fut.result()
        except (InputError, OSError, MemoryError):
            raise
        except Exception as e:
            a, b = ranges.get(fut.key, (-1, -1))
            raise ChunkError(a, b, e) from e
        ranges.pop(fut.key, None)
        fut.release()
        write(a, b, df)
        del df
        nxt = next(pending, None)
        if nxt is not None:
            add(*nxt)
    return nw


class ChunkError(RuntimeError):
    """A chunk function raised (in this process or on a worker, after its retries)."""

    def __init__(self, a: int, b: int, err: BaseException) -> None:
        text = str(err).strip().splitlines()
        detail = f"{err.__class__.__name__}: {text[0]}" if text else err.__class__.__name__
        super().__init__(f"runs [{a}, {b}) failed ({detail}); finished parts are kept, rerun "
                         "the command to resume")


# ---------------------------------------------------------------------------------------
# gpcpid campaigns on a directory

CHUNK_FN = "gpcpid.campaign.run:run_chunk_columns"


# the modules whose code decides a run's numbers (fingerprinted into the definition)
NUMERIC_MODULES = ("sim/kernel", "sim/lanes", "sim/simulate", "control/pid", "sim/metrics",
                   "lti/zoh", "sim/signals", "plant/roll", "campaign/run", "campaign/seeding",
                   "control/pwpf", "sim/subgrid")


def code_fingerprint() -> str:
    """SHA-256 (16 hex digits) of the source of :data:`NUMERIC_MODULES`: a resumed directory
    must have been computed by the same numerical code, not only the same version number (an
    editable install changes code without changing the version)."""
    pkg = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for m in NUMERIC_MODULES:
        f = pkg / f"{m}.py"
        h.update(m.encode() + b"\0" + (f.read_bytes() if f.exists() else b"") + b"\0")
    return h.hexdigest()[:16]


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
    from gpcpid.campaign.run import summarize_columns

    parts = Path(root) / PARTS

    from gpcpid.campaign.arrow import read_column

    # the parts in name (= run) order, as pandas.read_parquet(parts) reads them
    files = sorted(p for p in parts.iterdir() if _PART_RE.match(p.name))

    def col(name: str) -> np.ndarray:
        return read_column(files, name)

    return summarize_columns(col, lambda name: True)


def steps_per_run(spec: Any) -> int:
    """Samples simulated per run (``floor(duration / Ts) + 1``, as the simulator does)."""
    import math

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
    from gpcpid.files.outputs import OutputLock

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
    write_json_atomic(Path(out) / "summary.json", summ)
    return summ


def summary_line(s: dict[str, Any]) -> str:
    """One line: runs, diverged, wall time, run-steps per second, chunks."""
    rate = s.get("run_steps_per_s")
    where = ("in-process" if not s.get("workers") and not s.get("scheduler")
             else s.get("scheduler") or f"{s['workers']} workers")
    return (f"campaign: {s['runs']} runs, {s['diverged']} diverged, {s['wall_s']:.1f} s, "
            f"{'-' if rate is None else f'{rate:.3g}'} run-steps/s ({where}; chunks "
            f"{s['chunks_computed']} computed, {s['chunks_skipped']} reused)")


def _main(argv: list[str] | None = None) -> int:
    """``python -m gpcpid.campaign.distributed --definition FILE --out DIR [--workers N |
    --scheduler ADDR] [--chunk-size K] [--progress]``: run the campaign whose JSON definition
    (:meth:`CampaignSpec.to_definition`) is in ``FILE``. Errors: one line, exit code 2."""
    import argparse


    ap = argparse.ArgumentParser(prog="python -m gpcpid.campaign.distributed")
    ap.add_argument("--definition", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)

    def run() -> dict[str, Any]:
        from gpcpid.cli.validate import check_campaign

        spec = load_definition(a.definition)
        check_campaign(spec, a.out)  # the same checks as `gpcpid campaign`
        return run_campaign_dir(spec, a.out, chunk_size=a.chunk_size, workers=a.workers,
                                scheduler=a.scheduler, progress=a.progress,
                                on_repair=lambda m: print(f"gpcpid: {m}", file=sys.stderr))

    from gpcpid.files.outputs import cli_guard

    s, code = cli_guard(run, lambda line: print(f"gpcpid: error: {line}", file=sys.stderr))
    if code is not None:
        return code
    print(summary_line(s), file=sys.stderr)
    return 0


def load_definition(path: str | os.PathLike[str]) -> Any:
    """Read and validate a campaign definition file (JSON of
    :meth:`~gpcpid.campaign.run.CampaignSpec.to_definition`); every problem is an
    :class:`InputError` naming ``--definition``."""
    from gpcpid.campaign.run import CampaignSpec
    from gpcpid.resources import MAX_SCENARIO_BYTES, check_nesting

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_main())
