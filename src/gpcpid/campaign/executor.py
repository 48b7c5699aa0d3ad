"""Where and in which pieces a campaign's runs are computed: in this process or on Dask.

A campaign of ``n`` runs is a pure function of its *definition* (every parameter that affects a
result, plus the package version): run ``i`` draws everything random from its own stream
(seeded from the campaign seed and ``i``), so a run's row does not depend on which chunk, worker
or attempt computed it. This module only decides *where* and *in which pieces* the runs are
computed (:func:`execute`); how the pieces are stored is :mod:`gpcpid.campaign.store`. What a
run is comes from a *chunk function* ``fn(definition, start, stop) -> pandas.DataFrame`` or a
mapping of equal-length column arrays (one row per run ``start <= run < stop``, a ``run``
column, a boolean ``diverged`` column), importable by name so that Dask workers can run it.
``gpcpid campaign`` uses :func:`gpcpid.campaign.run.run_chunk_columns` (columns: no pandas,
whose import costs ~0.4 s of the command's start-up); the files are the same.

The in-process mode writes the same layout as the Dask mode.

Resume
    Re-running on the same ``DIR`` computes only the run ranges no part covers; a resume with
    another ``chunk_size`` fills the gaps in chunks of the new size and the result is the same
    (it cannot change results; a test checks this).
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
import importlib
import logging
import os
import re
import shutil
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpcpid.campaign.store import (
    PART_RE,
    PARTS,
    CampaignStore,
    chunk_ranges,
    definition_hash,
    missing_ranges,
)
from gpcpid.defaults import DEFAULT_CHUNK_SIZE
from gpcpid.errors import InputError
from gpcpid.files.outputs import OutputLock

if TYPE_CHECKING:  # pragma: no cover (types only)
    import pandas as pd

__all__ = [
    "MAX_CHUNK_SIZE",
    "ChunkError",
    "ChunkFn",
    "ChunkResult",
    "dask_client",
    "execute",
    "resolve",
    "run_chunk_task",
    "warm_worker",
]

MAX_CHUNK_SIZE = 10_000_000

ChunkFn = Callable[[dict[str, Any], int, int], Any]  # -> DataFrame or {column: array}


def resolve(fn: str | ChunkFn) -> ChunkFn:
    """A chunk function from ``"package.module:function"`` (or the function itself)."""
    if callable(fn):
        return fn
    mod, _, name = fn.partition(":")
    return getattr(importlib.import_module(mod), name)


def run_chunk_task(fn_ref: str, definition: dict[str, Any], start: int,
               stop: int) -> tuple[int, int, pd.DataFrame]:
    df = resolve(fn_ref)(definition, start, stop)
    return start, stop, df


def warm_worker(fn_ref: str, definition: dict[str, Any]) -> int:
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
        # deferred: rich's progress machinery, only when a bar is shown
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
    from distributed import Client, LocalCluster  # heavy: Dask, only for cluster runs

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
    probe.check()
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
    parts = root / PARTS
    with contextlib.suppress(OSError):
        if not parts.is_dir() or not any(PART_RE.match(p.name) for p in parts.iterdir()):
            shutil.rmtree(root, ignore_errors=True)


def _execute_locked(root: Path, definition: dict[str, Any], n_runs: int, fn: str,
                    chunk_size: int, workers: int | None, scheduler: str | None, client: Any,
                    progress: bool, retries: int,
                    on_part: Callable[[int, int], None] | None,
                    on_repair: Callable[[str], None] | None, t0: float) -> ChunkResult:
    probe = CampaignStore(root=root, definition=definition, n_runs=int(n_runs))
    probe.check()  # again, now that no other driver can change it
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
    from distributed import as_completed  # heavy: Dask, only for cluster runs

    nw = max(1, sum(client.nthreads().values()))  # worker threads (1 per local worker)
    # warm every worker (numba cache / compile, design cache) before the clock of the chunks
    with contextlib.suppress(Exception):
        client.run(warm_worker, fn, definition)
    digest = definition_hash(definition)
    window = 2 * nw + 2
    pending = iter(todo)

    def submit(a: int, b: int) -> Any:
        return client.submit(run_chunk_task, fn, definition, a, b, retries=retries, pure=False,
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
