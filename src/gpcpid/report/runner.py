"""``reproduce``: run the experiments, write figures, ``claims.json``, ``report.md`` and
``report.html`` into a temporary directory beside ``out_dir`` and rename it at the end, so a
failure leaves nothing half-written."""

from __future__ import annotations

import contextlib
import datetime as _dt
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from gpcpid.control.pid import ANTI_WINDUP_MODES
from gpcpid.errors import InputError
from gpcpid.files.outputs import check_out, staged_dir
from gpcpid.report.claims import Claim, ExperimentResult, NotApplicable, ResultTable, write_claims
from gpcpid.report.experiments import EXPERIMENTS, figure_names
from gpcpid.report.figures import render
from gpcpid.report.options import ZN_MODES, ReproduceOptions
from gpcpid.report.writer import fmt, write_reports
from gpcpid.version import VERSION

__all__ = ["expected_files", "parse_only", "reproduce"]


def parse_only(only: str | Sequence[str] | None) -> list[str]:
    """Experiment ids to run, in E1..E8 order; ``None``/empty means all. Unknown ids raise
    :class:`InputError` (field ``only``)."""
    if only is None:
        return list(EXPERIMENTS)
    items = [s.strip().upper() for s in (only.split(",") if isinstance(only, str) else only)]
    items = [s for s in items if s]
    if not items:
        return list(EXPERIMENTS)
    bad = [s for s in items if s not in EXPERIMENTS]
    if bad:
        raise InputError("only", f"must be a comma-separated subset of {','.join(EXPERIMENTS)}",
                         ",".join(bad))
    return [e for e in EXPERIMENTS if e in items]


def _check_out(out: Path) -> None:
    check_out(out, "reproduce", "out")


class _Progress:
    """Progress on stderr (rich); silent when ``enabled`` is false."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.enabled = enabled
        self.total = total
        self._p: Any = None
        self._task: Any = None

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self._p = Progress(TextColumn("[bold]reproduce[/bold] {task.description}"),
                               BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                               console=Console(stderr=True), transient=False)
            self._p.__enter__()
            self._task = self._p.add_task("starting", total=self.total)
        return self

    def step(self, desc: str, advance: int = 0) -> None:
        if self._p is not None:
            self._p.update(self._task, description=desc, advance=advance)

    def __exit__(self, *exc: object) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)


@contextlib.contextmanager
def _staging(out: Path) -> Iterator[Path]:
    """The output rule, lock and atomic swap of :func:`gpcpid.files.outputs.staged_dir`."""
    with staged_dir(out, "reproduce", "out") as tmp:
        yield tmp


def _sensitivity_space(res: ExperimentResult, opt: ReproduceOptions
                       ) -> list[tuple[str, tuple[Any, ...], str]]:
    """``(option, values, what it means)`` of every other reading of the open points that
    bears on experiment ``res.id``."""
    space: list[tuple[str, tuple[Any, ...], str]] = [
        ("weights", ("auto", "manual"),
         "manual: the previous default weights (kappa = q_integral = 1e-5, R per condition) "
         "in the paper's literal loop (independent allocation, separate integrals, no "
         "reference model, set-point weight 1)")]
    if opt.weights == "auto":
        space.append(("specification", ("noise", "noise-free"),
                      "noise-free: issue 8's specification (Ms <= 1.6 only: no sensor noise, "
                      "no measurement filter, no margins, the reference model without the "
                      "feedforward)"))
    if res.id != "E1" and opt.weights == "auto":
        space.append(("allocation", ("joint", "independent"),
                      "independent: two SISO GPC designs summed (the paper's structure), "
                      "weights still automatic"))
    space.append(("anti_windup", tuple(sorted(ANTI_WINDUP_MODES)), "every PID's anti-windup"))
    if res.id in ("E5", "E6", "E7", "E8"):
        space.append(("zn_mode", ZN_MODES, "how ZN is applied to two actuators"))
        space.append(("zn_reference_model", (False, True),
                      "true: the ZN-PID sees the GPC-PID's reference model too"))
    return space


def _used(opt: ReproduceOptions, name: str) -> Any:
    v = getattr(opt, name)
    if name == "allocation" and v is None:
        return "joint" if opt.weights == "auto" else "independent"
    return v


def _key(v: Any) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def _ms_cells(measured: dict[str, Any]) -> tuple[str, str]:
    g = measured.get("ms_gpc", measured.get("ms"))
    z = measured.get("ms_zn")
    return (fmt(g) if g is not None else "-", fmt(z) if z is not None else "-")


def _sensitivity(res: ExperimentResult, fn: Any, opt: ReproduceOptions) -> None:
    """Re-run the experiment under every other value of the open points it depends on (manual
    weights, the independent allocation and anti-windup for all; the ZN application and the
    ZN-PID with the reference model for E5-E8); record whether the claim holds under each
    (``measured["holds_by_<option>"]``) and add a table with each run's Ms. Same designs
    otherwise."""
    space = _sensitivity_space(res, opt)
    used_txt = ", ".join(f"{name}={_key(_used(opt, name))}" for name, _, _ in space)
    rows = [(f"used: {used_txt}", _h(res.claim.holds), *_ms_cells(res.claim.measured),
             "the headline run (its note is in the claims table)")]
    for name, values, meaning in space:
        used = _used(opt, name)
        by: dict[str, bool | None] = {_key(used): res.claim.holds}
        for v in values:
            if v == used:
                continue
            change: dict[str, Any] = {name: v, "sensitivity": False}
            if name == "weights":
                change["allocation"] = None
            try:
                alt = fn(opt.replace(**change))
            except NotApplicable as e:
                by[_key(v)] = None
                rows.append((f"{name}={_key(v)}", "not applicable", "-", "-", str(e)))
                continue
            by[_key(v)] = alt.claim.holds
            rows.append((f"{name}={_key(v)}", _h(alt.claim.holds),
                         *_ms_cells(alt.claim.measured), f"({meaning}) {alt.claim.note}"))
        res.claim.measured[f"holds_by_{name}"] = by
    res.tables.append(ResultTable(f"{res.id}: does the claim hold under the other readings of the "
                            "open points (one changed at a time)? Each row with the Ms of the "
                            "loops it compared.",
                            ("option", "claim", "Ms GPC-PID", "Ms ZN-PID", "note"),
                            tuple(rows)))


def _h(v: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "not checkable"}[v]


def reproduce(out_dir: str | Path, only: str | Sequence[str] | None = None,
              options: ReproduceOptions | None = None, *, progress: bool = False,
              command: str = "") -> list[Claim]:
    """Run the paper's experiments and write the report.

    Parameters
    ----------
    out_dir : path
        Output directory (created; a previous reproduce output there is replaced).
    only : str or list of str, optional
        Subset of ``E1..E8`` (``"E1,E6"``); all by default.
    options : ReproduceOptions, optional
        Every open point of the paper (defaults documented there and in
        ``docs/reproduction.md``).
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    list of Claim
        One per experiment run, as written to ``claims.json``.

    Writes ``claims.json``, ``report.md``, ``report.html`` (self-contained) and
    ``figures/<name>.{png,svg,csv}``.
    """
    opt = options or ReproduceOptions()
    ids = parse_only(only)
    out = Path(out_dir)
    _check_out(out)
    t0 = time.perf_counter()
    results: list[ExperimentResult] = []
    with _staging(out) as tmp, _Progress(progress, 2 * len(ids) + 1) as pg:
        figdir = tmp / "figures"
        figdir.mkdir()
        for eid in ids:
            title, fn = EXPERIMENTS[eid]
            pg.step(f"{eid}: {title}")
            res = fn(opt)
            if opt.sensitivity:
                pg.step(f"{eid}: sensitivity to the open points")
                _sensitivity(res, fn, opt)
            pg.step(f"{eid}: figures", advance=1)
            for f in res.figures:
                render(f, figdir)
            pg.step(f"{eid}: done", advance=1)
            results.append(res)
        claims = [r.claim for r in results]
        write_claims(tmp / "claims.json", claims)
        pg.step("writing report")
        meta = {"command": command or f"reproduce(only={','.join(ids)})",
                "runtime_s": time.perf_counter() - t0, "version": VERSION,
                "when": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
        write_reports(tmp, claims, results, opt, meta)
        pg.step("done", advance=1)
    return claims


def expected_files(only: str | Sequence[str] | None = None) -> list[str]:
    """Relative paths ``reproduce`` writes for ``only`` (figures: png, svg and csv each)."""
    out = ["claims.json", "report.md", "report.html"]
    for eid in parse_only(only):
        for n in figure_names(eid):
            out += [f"figures/{n}.{ext}" for ext in ("png", "svg", "csv")]
    return out
