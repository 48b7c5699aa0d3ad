"""`tune` at a specification on the AMIGO test batch (issue 19): the set-point overshoot of
every method's 2-DOF design within its cap, issue 8's load criterion with the new defaults, and
the baselines at one noisy flight-control specification; writes the tables into docs/tuning.md
(between the ``tuning_spec`` markers).

Run from the repository root::

    python benchmarks/tuning_spec.py            # writes docs/tuning.md
    python benchmarks/tuning_spec.py --print    # prints the section, writes nothing

The set-point overshoot is measured twice: by the design's exact check
(``specification_check``) and by :func:`gpcpid.tuning.batch.loop_response`, an independent
simulation of the JSON ``controller`` (the 2-DOF controller that runs) on the exact ZOH loop.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

from gpcpid.defaults import DEFAULT_OVERSHOOT
from gpcpid.errors import InputError
from gpcpid.lti.expr import parse_tf
from gpcpid.tuning.batch import BATCH, METHODS, criterion, loop_response
from gpcpid.tuning.tune import tune

DOC = Path(__file__).resolve().parents[1] / "docs" / "tuning.md"
BEGIN, END = "<!-- tuning_spec:begin -->", "<!-- tuning_spec:end -->"
#: the noisy specification of the baselines' table (unit-gain plants, command range 1)
NOISY = {"sensor_noise": 1e-4, "noise_cap": 0.1, "margins": "mil"}
NOISY_METHODS = ("gpc", "migo", "amigo")
#: the plants of the noisy table by default (one or two per family; ``--noisy-all``: the batch)
NOISY_PLANTS = ("P1 T=10", "P1 T=1", "P1 T=0.1", "P2 T=1", "P4 n=4", "P6 T1=1", "P8 a=0.5")


def _log(row: dict) -> None:
    print(json.dumps(row, default=str), file=sys.stderr, flush=True)  # progress, one row a line


def _f(x: object, fmt: str = ".3g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return "-" if math.isnan(x) else ("inf" if math.isinf(x) else format(x, fmt))
    return str(x)


def setpoint_rows() -> list[dict]:
    """Every plant, every method, defaults: the 2-DOF design and its overshoot both ways, and
    the load IAE (the rows :func:`gpcpid.tuning.batch.criterion` reads)."""
    rows = []
    for pl in BATCH:
        num, den = parse_tf(pl.expr)
        for meth in METHODS:
            row = {"plant": pl.name, "method": meth}
            try:
                r = tune(pl.expr, delay=pl.delay, Ts=pl.Ts, method=meth)
            except InputError as err:
                row.update(error=str(err), stable=None)
                rows.append(row)
                continue
            lr = loop_response(num, den, pl.delay, pl.Ts, r["controller"])
            sp = r["setpoint"]
            rf = sp["reference_filter"]
            row.update(stable=lr.stable and bool(r["margins"]["stable"]),
                       ms=r["tuning"]["ms"], load_iae=lr.load_iae,
                       b=sp["setpoint_weight"], tr=None if rf is None else rf["tr"],
                       ov=100.0 * r["specification_check"]["overshoot"],
                       ov_sim=lr.overshoot, ov_1dof=100.0 * sp["overshoot_1dof"],
                       settling=lr.settling, cap=sp["overshoot_cap"], error=None)
            rows.append(row)
            _log(row)
    return rows


def setpoint_table(rows: list[dict]) -> str:
    lines = ["| plant | method | b | Tr s | overshoot % (check) | overshoot % (loop_response) "
             "| 1-DOF overshoot % | settling s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['plant']} | {r['method']} | refused: {r['error']} | | | | | |")
            continue
        lines.append(f"| {r['plant']} | {r['method']} | {_f(r['b'])} | {_f(r['tr'])} | "
                     f"{_f(r['ov'], '.2f')} | {_f(r['ov_sim'], '.2f')} | "
                     f"{_f(r['ov_1dof'], '.1f')} | {_f(r['settling'])} |")
    return "\n".join(lines)


def noisy_rows(names: tuple[str, ...] | None = NOISY_PLANTS) -> list[dict]:
    rows = []
    for pl in BATCH:
        if names is not None and pl.name not in names:
            continue
        for meth in NOISY_METHODS:
            row = {"plant": pl.name, "method": meth}
            try:
                r = tune(pl.expr, delay=pl.delay, Ts=pl.Ts, method=meth, **NOISY)
            except InputError as err:
                row["error"] = str(err)
                rows.append(row)
                continue
            chk = r["specification_check"]
            mg = chk["margins"]["sensor"]
            row.update(ki=r["tuning"]["ki"], ratio=r["ki_ratio_migo"],
                       tf=r["measurement_filter"]["tf"], noise=chk["noise_share"],
                       gm=mg["gain_db"], pm=mg["phase_deg"], ms=chk["ms"],
                       met=chk["all_met"], error=None)
            rows.append(row)
            _log(row)
    return rows


def noisy_table(rows: list[dict]) -> str:
    lines = ["| plant | method | ki | ki/ki_MIGO (same spec) | Tf s | noise rms / cap | Ms | "
             "GM dB | PM deg | spec met |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['plant']} | {r['method']} | refused: {r['error']} "
                         "| | | | | | | |")
            continue
        lines.append(f"| {r['plant']} | {r['method']} | {_f(r['ki'])} | "
                     f"{_f(r['ratio'], '.2f')} | {_f(r['tf'])} | {_f(r['noise'], '.2f')} | "
                     f"{_f(r['ms'])} | {_f(r['gm'])} | {_f(r['pm'])} | "
                     f"{'yes' if r['met'] else '**no**'} |")
    return "\n".join(lines)


def section(crit: dict, sp_rows: list[dict], nz_rows: list[dict], seconds: float) -> str:
    gpc = [r for r in sp_rows if r["method"] == "gpc" and not r.get("error")]
    worst = max((max(r["ov"], r["ov_sim"]) for r in gpc), default=math.nan)
    capped = [r for r in sp_rows if not r.get("error") and r["cap"] is not None]
    within = sum(1 for r in capped if r["ov"] <= 100.0 * r["cap"])
    ratios = ", ".join(f"{p}: {crit['ratios'][p]:.2f}" for p in crit["plants"])
    med = {m: [r["ratio"] for r in nz_rows if r["method"] == m and not r.get("error")
               and r["ratio"] is not None] for m in NOISY_METHODS}
    met = {m: sum(1 for r in nz_rows if r["method"] == m and not r.get("error") and r["met"])
           for m in NOISY_METHODS}
    n_nz = len({r["plant"] for r in nz_rows})
    summ = "; ".join(f"{m}: median ki/ki_MIGO {statistics.median(v):.2f}, spec met on "
                     f"{met[m]}/{n_nz}" for m, v in med.items() if v)
    return "\n".join([
        BEGIN, "",
        f"Written by `python benchmarks/tuning_spec.py` ({len(BATCH)} plants, "
        f"{seconds:.0f} s of CPU time on the machine that wrote it).", "",
        f"**Set point** (defaults: overshoot cap {DEFAULT_OVERSHOOT:g}): the designed 2-DOF "
        f"part keeps every capped method within the cap on {within}/{len(capped)} loops (the "
        f"exact check); the GPC's largest overshoot over the batch is {worst:.2f} % (the larger "
        "of the check and the independent `loop_response` simulation of the JSON controller). "
        "ZN is textbook (b = 1, no filter, no cap).", "",
        "**Issue 8's load criterion with the new defaults** (over the plants where SIMC's own "
        "Ms <= 1.75 and both loops are stable, the median of GPC's load IAE over SIMC's): "
        f"**{crit['median_ratio']:.3f}** over {len(crit['plants'])} plants: "
        f"{'holds' if crit['holds'] else 'does NOT hold'} (<= 1.25). Per plant: {ratios}.", "",
        setpoint_table(sp_rows), "",
        f"**Baselines at one noisy specification** ({n_nz} plants; sensor noise "
        f"{NOISY['sensor_noise']:g} per sample, noise cap {NOISY['noise_cap']:g} x the "
        "command's range 1, MIL margins, "
        "Ms <= 1.6; `ki/ki_MIGO` against MIGO at the SAME specification with its filter "
        f"designed per candidate): {summ}.", "",
        noisy_table(nz_rows), "", END])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", dest="only_print", action="store_true",
                    help="print the section instead of writing docs/tuning.md")
    ap.add_argument("--noisy-all", action="store_true",
                    help="the noisy table over the whole batch (default: NOISY_PLANTS)")
    args = ap.parse_args(argv)
    t0 = time.process_time()
    sp_rows = setpoint_rows()
    crit = criterion(sp_rows)
    nz_rows = noisy_rows(None if args.noisy_all else NOISY_PLANTS)
    sec = section(crit, sp_rows, nz_rows, time.process_time() - t0)
    if args.only_print:
        print(sec)
        return 0
    text = DOC.read_text()
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < 0:
        print(f"{DOC}: markers {BEGIN} / {END} not found", file=sys.stderr)
        return 2
    DOC.write_text(text[:i] + sec + text[j + len(END):])
    print(f"wrote {DOC}; criterion median ratio {crit['median_ratio']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
