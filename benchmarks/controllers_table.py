"""Write docs/controllers.md: every controller at each flight condition (issue 10).

Run: ``python benchmarks/controllers_table.py [--out docs/controllers.md] [--runs 20]``
(about 5 minutes on a 2-core machine). The numbers come from :mod:`gpcpid.compare` (the
same runs as ``gpcpid compare --condition C``), one condition after the other.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

HEADER = (Path(__file__).with_name("controllers_header.md")).read_text()


def _f(x, nd=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not math.isfinite(x):
        return "not settled" if x == math.inf or math.isnan(x) else str(x)
    return f"{x:.{nd}g}"


def _settle(x):
    return "not settled" if (x is None or not math.isfinite(x)) else f"{x:.3g}"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/controllers.md")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--conditions", default="high,middle,low")
    a = ap.parse_args()
    from gpcpid.compare.registry import LABELS
    from gpcpid.compare.runner import CompareOptions, compute_comparison

    t0 = time.time()
    parts = [HEADER]
    parts.append(
        "Each condition's controllers are designed for that condition's nominal plant and run "
        "for 200 s: the 20 deg step with the actuators' limits (`step`: settling time to 2 %, "
        "overshoot, settling time over the time-optimal bound of "
        "`gpcpid.analysis.time_optimal` with both "
        "actuators at their limits); the paper's input disturbances (1 deg fin, 0.3 deg "
        "thruster at 100 s; `dist IAE`: the IAE the disturbance adds to the step's); sensor "
        "noise of variance 0.09 deg^2 (`noise var`: the error variance after 20 s); the step "
        "on the plant with A1 or A2 at -30 % / +30 % (settling time; `ns`: not settled in "
        "200 s); energies `Ts sum u^2` (deg^2 s) of the step; Ms of the linear loop on the "
        "nominal plant (the MPC: its unconstrained law); cost per sample: kernel controllers "
        "= the kernel's wall time per sample WITH the plant update (one run), the MPC = the "
        "controller's own time per sample (wall, and thread CPU time in brackets) over the "
        f"step, disturbance and noise runs. Monte Carlo: {a.runs} runs with A1, A2 "
        "dispersed by +-30 % (MPC: the first 5), median settling time and fraction settled. "
        "Every controller sees the raw reference except `gpc-pid-joint`, which runs exactly "
        "as `gpcpid simulate` runs it.\n\n")
    summary = []
    for cond in a.conditions.split(","):
        print(f"[{time.time() - t0:6.1f} s] {cond}", file=sys.stderr)
        opt = CompareOptions(condition=cond, runs=a.runs).checked()
        rows, _ = compute_comparison(opt, lambda m: print("   ", m, file=sys.stderr))
        by = {}
        for r in rows:
            by.setdefault(r["controller"], {})[r["scenario"]] = r
        parts.append(f"### {cond} altitude\n\n")
        parts.append("| controller | settling [s] | overshoot [%] | / bound | dist IAE | "
                     "noise var | A1-30 | A1+30 | A2-30 | A2+30 | E fin | E thr | Ms | "
                     "MC settling (settled) | cost/sample [us] median, p99 |\n")
        parts.append("|" + "---|" * 15 + "\n")
        bound = None
        for name, sc in by.items():
            st = sc["step"]
            bound = st["time_optimal_s"]
            mc = sc["monte-carlo"]
            cost = f"{_f(st['cost_median_us'])}, {_f(st['cost_p99_us'])}"
            if "cost_cpu_median_us" in st:
                cost += (f" (cpu {_f(st['cost_cpu_median_us'])}, "
                         f"{_f(st['cost_cpu_p99_us'])})")
            dist = sc["disturbance"]["iae"] - st["iae"]
            parts.append(
                f"| {LABELS[name]} | {_settle(st['settling_time'])} | {_f(st['overshoot'])} | "
                f"{_f(st['settling_ratio'])} | {_f(dist)} | {_f(sc['noise']['error_variance'])}"
                f" | {_settle(sc['A1-30']['settling_time'])} | "
                f"{_settle(sc['A1+30']['settling_time'])} | "
                f"{_settle(sc['A2-30']['settling_time'])} | "
                f"{_settle(sc['A2+30']['settling_time'])} | {_f(st['energy_fin'])} | "
                f"{_f(st['energy_thruster'])} | {_f(st['ms'])} | "
                f"{_settle(mc['settling_time'])} ({_f(mc['settled_fraction'])}) | {cost} |\n")
        parts.append(f"\nTime-optimal bound of the 20 deg step: {_f(bound)} s.\n\n")
        summary.append((cond, by, bound))
    parts.append("## What the numbers say\n\n")
    for cond, by, bound in summary:
        st = {n: sc["step"] for n, sc in by.items()}
        fin = {n: r["settling_time"] for n, r in st.items()
               if r.get("settling_time") is not None and math.isfinite(r["settling_time"])}
        if not fin:
            parts.append(f"- {cond}: no controller settles the step within 200 s.\n")
            continue
        best = min(fin, key=fin.get)
        pid_names = [n for n in ("gpc-pid-joint", "gpc-pid-independent", "zn", "simc",
                                 "amigo") if n in fin]
        line = (f"- {cond}: fastest settling {LABELS[best]} ({fin[best]:.3g} s, "
                f"{fin[best] / bound:.2f} x the time-optimal bound)")
        if "mpc" in fin and pid_names:
            bp = min(pid_names, key=fin.get)
            line += (f"; best PID {LABELS[bp]} {fin[bp]:.3g} s, the MPC {fin['mpc']:.3g} s "
                     f"(PID / MPC = {fin[bp] / fin['mpc']:.2f})")
        unsettled = [LABELS[n] for n in st if n not in fin]
        if unsettled:
            line += f"; not settled in 200 s: {', '.join(unsettled)}"
        nv = {n: sc["noise"]["error_variance"] for n, sc in by.items()}
        nv = {n: v for n, v in nv.items() if v is not None and math.isfinite(v)}
        if nv:
            lo, hi = min(nv, key=nv.get), max(nv, key=nv.get)
            line += (f"; under noise the error variance ranges from {nv[lo]:.3g} deg^2 "
                     f"({LABELS[lo]}) to {nv[hi]:.3g} deg^2 ({LABELS[hi]})")
        lin_unst = [LABELS[n] for n, r in st.items() if r.get("stable") is False]
        if lin_unst:
            line += (f"; linear loop unstable (closed-loop eigenvalues, Ms meaningless) "
                     f"although the saturated loop may settle: {', '.join(lin_unst)}")
        if "mpc" in st and st["mpc"].get("cost_cpu_p99_us") is not None:
            line += (f"; MPC cost per sample p99 {st['mpc']['cost_cpu_p99_us']:.0f} us CPU, "
                     f"{st['mpc']['cost_p99_us']:.0f} us wall (budget 10000 us)")
        parts.append(line + ".\n")
    parts.append(
        "\nReading it: the MPC uses the actuators' limits in its prediction, so it brakes in "
        "time where every linear controller, designed without the limits, overshoots once "
        "saturated; it is the upper bound of what a linear-model controller achieves with "
        "these actuators. The incremental GPC differences the raw measurement (no T "
        "filter): fast and offset-free, but its noise amplification is the largest; the "
        "full-order GPC's Kalman filter is what makes the noise rows small for it and the "
        "MPC. The GPC-PID rows are the autopilot as `gpcpid simulate` runs it, whatever its "
        "current defaults; the PID baselines see the raw reference.\n")
    parts.append(f"\nGenerated by `python benchmarks/controllers_table.py --runs {a.runs}` "
                 f"in {time.time() - t0:.0f} s on {platform.processor() or platform.machine()}"
                 f" ({platform.python_version()}); the machine was shared (2 cores), so wall "
                 "times include preemption: the CPU times are the controller's own cost.\n")
    Path(a.out).write_text("".join(parts))
    print(f"wrote {a.out} in {time.time() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
