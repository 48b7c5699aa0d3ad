"""Compare GPC (automatic weights), ZN, SIMC, AMIGO and MIGO on the AMIGO test batch and write
the table into docs/tuning.md (between the ``tuning_batch`` markers).

Run from the repository root::

    python benchmarks/tuning_batch.py            # writes docs/tuning.md
    python benchmarks/tuning_batch.py --print    # prints the section, writes nothing

Every number comes from :mod:`gpcpid.tuning.batch` (plants, exact sampled-loop responses, the
load criterion); nothing is tuned per plant.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

from gpcpid.tuning.batch import BATCH, METHODS, compare_tuners, criterion, markdown_table

DOC = Path(__file__).resolve().parents[1] / "docs" / "tuning.md"
BEGIN, END = "<!-- tuning_batch:begin -->", "<!-- tuning_batch:end -->"


def _summary(rows: list[dict]) -> str:
    lines = ["| method | stable | median Ms | median ki/ki_MIGO | median load IAE / SIMC's | "
             "median overshoot % |", "|---|---|---|---|---|---|"]
    simc = {r["plant"]: r for r in rows if r["method"] == "simc" and r.get("stable")}
    for meth in METHODS:
        rs = [r for r in rows if r["method"] == meth]
        ok = [r for r in rs if r.get("stable")]
        rat = [r["ki_ratio_migo"] for r in ok if r.get("ki_ratio_migo") is not None]
        iae = [r["load_iae"] / simc[r["plant"]]["load_iae"] for r in ok if r["plant"] in simc]
        ms = [r["ms"] for r in ok]
        ov = [r["overshoot"] for r in ok]

        def med(v: list[float], fmt: str = ".3g") -> str:
            return format(statistics.median(v), fmt) if v else "-"

        lines.append(f"| {meth} | {len(ok)}/{len(rs)} | {med(ms)} | {med(rat, '.2f')} | "
                     f"{med(iae, '.2f')} | {med(ov, '.1f')} |")
    return "\n".join(lines)


ABLATION = (("e^{-0.3s}/(s(1+s))", [1.0], [1.0, 1.0, 0.0], 0.3, 0.02),
            ("e^{-s}/(s(1+0.1s))", [1.0], [0.1, 1.0, 0.0], 1.0, 0.05),
            ("e^{-s}/(1+s)", [1.0], [1.0, 1.0], 1.0, 0.05),
            ("1/(1+s)^3", [1.0], [1.0, 3.0, 3.0, 1.0], 0.0, 0.05))


def rate_ablation() -> str:
    """ki of the automatic GPC weights with the rate weight (the default 3-D search) and
    without it (the same search over (rho, q_integral) only), Ms <= 1.6."""
    from gpcpid.analysis.loop_model import LoopModel
    from gpcpid.control.pid import PidGains
    from gpcpid.defaults import DEFAULT_HORIZONS
    from gpcpid.gpc.channel import design_siso
    from gpcpid.gpc.search import maximize
    from gpcpid.gpc.weights import SEARCH_BOX, SEARCH_STEP, GpcProblem, pid_cy

    lines = ["| plant | Ts | ki with q_rate | ki without | ratio |", "|---|---|---|---|---|"]
    for name, num, den, L, Ts in ABLATION:
        cd = design_siso(num, den, L, Ts=Ts)
        model = LoopModel.from_siso(num, den, L, Ts)
        best = -math.inf
        for p, m in DEFAULT_HORIZONS:
            prob = GpcProblem([cd.discrete], p=p, m=m, joint=False)

            def f(x, prob=prob, Ts=Ts, model=model):
                kp, ki, kd = prob.gains(x)[0]
                g = PidGains(kp=kp, ki=ki / Ts, kd=kd * Ts, tf=0.01)
                if not g.ki > 0:
                    return False, g.ki, math.inf
                ok, ms = model.feasible([pid_cy(g.kp, g.ki, g.kd, 0.01, Ts)], 1.6)
                return ok, g.ki, ms

            r = maximize(f, [b[0] for b in SEARCH_BOX[:2]], [b[1] for b in SEARCH_BOX[:2]],
                         step=SEARCH_STEP)
            best = max(best, r.value)
        lines.append(f"| {name} | {Ts} | {cd.gains.ki:.4g} | {best:.4g} | "
                     f"{cd.gains.ki / best:.2f} |")
    return "\n".join(lines)


def section(rows: list[dict], seconds: float, ablation: str) -> str:
    crit = criterion(rows)
    ratios = ", ".join(f"{p}: {crit['ratios'][p]:.2f}" for p in crit["plants"])
    verdict = "holds" if crit["holds"] else "does NOT hold"
    return "\n".join([
        BEGIN,
        "",
        f"Written by `python benchmarks/tuning_batch.py` ({len(BATCH)} plants x "
        f"{len(METHODS)} methods, {seconds:.0f} s of CPU time on the machine that wrote it).",
        "",
        "**Criterion** (issue 8): over the plants where SIMC's own Ms <= 1.75 and both loops "
        "are stable, the median of GPC's load IAE divided by SIMC's is "
        f"**{crit['median_ratio']:.3f}** over {len(crit['plants'])} plants: the criterion "
        f"(<= 1.25) **{verdict}**. Per plant: {ratios}.",
        "",
        "Summary (medians over the stable loops of each method; IAE ratio over the plants where "
        "SIMC is stable):",
        "",
        _summary(rows),
        "",
        "Rate weight ablation (the automatic GPC search with and without `q_rate`, same box "
        "and horizons, Ms <= 1.6):",
        "",
        ablation,
        "",
        "All loops (Ms refined on the full-order exact-delay loop; `ki/ki_MIGO` against MIGO at "
        "Ms <= 1.6; load IAE for a unit step at the plant input; overshoot and 2 % settling of "
        "a unit set-point step; `-` where the loop is unstable):",
        "",
        markdown_table(rows),
        "",
        END,
    ])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", dest="only_print", action="store_true",
                    help="print the section instead of writing docs/tuning.md")
    args = ap.parse_args(argv)
    t0 = time.process_time()
    rows = compare_tuners(BATCH)
    abl = rate_ablation()
    sec = section(rows, time.process_time() - t0, abl)
    if args.only_print:
        print(sec)
        return 0
    text = DOC.read_text()
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < 0:
        print(f"{DOC}: markers {BEGIN} / {END} not found", file=sys.stderr)
        return 2
    DOC.write_text(text[:i] + sec + text[j + len(END):])
    crit = criterion(rows)
    print(f"wrote {DOC}; criterion median ratio {crit['median_ratio']:.3f} "
          f"({'holds' if crit['holds'] else 'fails'}); "
          f"unstable loops: {sum(1 for r in rows if r.get('stable') is False)}; "
          f"refused: {sum(1 for r in rows if r.get('error'))}")
    return 0 if not math.isnan(crit["median_ratio"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
