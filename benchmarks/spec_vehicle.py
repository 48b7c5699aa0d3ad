"""Issue 19's "must show" for the vehicle: the default GPC-PID (sensor-noise-aware
specification, measurement filter, MIL margins, model-following 2-DOF) at high, middle and low
altitude, flown in the exact simulator.

Per condition:

* the design's specification check (exact loop): Ms, noise share of the cap, the smallest
  gain/phase margin at every break point, the multiloop disk margin when reported;
* with the paper's sensor noise (0.09 deg^2 per sample), 20 deg step, 200 s, 8 seeds: the share
  of samples after the transient (t >= 50 s) with a command on its limit, the variance of
  r - phi (true roll) over t >= 50 s, and the largest |phi - 20| over the last 50 s;
* noise-free: the 20 deg step's 2 % settling time against the time-optimal bound;
* +-30 % on A1 and A2 (the four corners and the nominal), noise-free: stable and settled (2 %
  band) within the 200-s run.

Usage: ``python benchmarks/spec_vehicle.py [--markdown]`` (the table docs/tuning.md quotes).
Prints the criteria of issue 19 with PASS/FAIL.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition
from gpcpid.sim.simulate import simulate

CONDITIONS = ("high", "middle", "low")
NOISE = 0.09
SEEDS = tuple(range(8))
T_TRANSIENT = 50.0
LAST = 50.0
STEP = 20.0


def _on_limit(res, i: int, plant) -> float:
    keep = res.t >= T_TRANSIENT
    share = 0.0
    for ch, sig in (("fin", "u_fin"), ("thruster", "u_thruster")):
        lim = plant.actuator(ch).limit
        u = res.signal(sig)[i, keep]
        share = max(share, float(np.mean(np.abs(u) >= lim * (1 - 1e-9))))
    return share


def run(cond: str) -> dict[str, object]:
    t0 = time.process_time()
    d = design_autopilot(condition(cond))
    t_design = time.process_time() - t0
    plant = d.plant
    chk = d.check
    mg = d.margins()
    multi = mg.get("loop", {}).get("multiloop_disk")
    # with the paper's noise, several seeds
    res = simulate([plant] * len(SEEDS), d, reference=f"step:{STEP:g}", noise_var=NOISE,
                   seed=list(SEEDS))
    t = res.t
    keep = t >= T_TRANSIENT
    last = t >= t[-1] - LAST
    sat, var, dev = [], [], []
    ref, roll = res.signal("reference"), res.signal("roll")
    for i in range(len(SEEDS)):
        sat.append(_on_limit(res, i, plant))
        var.append(float(np.var(ref[i, keep] - roll[i, keep])))
        dev.append(float(np.max(np.abs(roll[i, last] - STEP))))
    # noise-free step and the bound
    nf = simulate(plant, d, reference=f"step:{STEP:g}")
    ts = float(nf.metrics.settling_time[0])
    bound = d.time_optimal().time_s
    # +-30 % on A1 and A2
    corners = [(a, b) for a in (0.7, 1.0, 1.3) for b in (0.7, 1.0, 1.3)]
    plants = [dataclasses.replace(plant, A1=plant.A1 * a, A2=plant.A2 * b) for a, b in corners]
    un = simulate(plants, d, reference=f"step:{STEP:g}")
    settled = [bool(not un.metrics.diverged[i] and math.isfinite(un.metrics.settling_time[i]))
               for i in range(len(corners))]
    ts_un = [float(un.metrics.settling_time[i]) for i in range(len(corners))]
    worst_margin = min(min(g / chk.spec.gain_margin_db, p / chk.spec.phase_margin_deg)
                       for g, p in chk.margins.values())
    return {"condition": cond, "design_cpu_s": t_design, "ki": d.tuning.ki,
            "filter_tf": next(iter(d.channels.values())).filter_tf, "ms": chk.ms,
            "noise_share": chk.noise_share, "margins": chk.margins,
            "margins_ok": chk.met().get("margins", True), "worst_margin_ratio": worst_margin,
            "multiloop_disk": multi, "on_limit_max": max(sat), "error_var_max": max(var),
            "dev_last50_max": max(dev), "settle_s": ts, "bound_s": bound,
            "settle_ratio": ts / bound, "uncertain_all_settle": all(settled),
            "uncertain_settle_max_s": max(ts_un)}


def criteria(r: dict[str, object]) -> dict[str, bool]:
    return {"no command on its limit > 1 % after the transient": r["on_limit_max"] <= 0.01,
            "roll error variance <= 0.1 deg^2": r["error_var_max"] <= 0.1,
            "roll within +-1 deg over the last 50 s": r["dev_last50_max"] <= 1.0,
            "noise-free settling <= 2x the time-optimal bound": r["settle_ratio"] <= 2.0,
            "+-30 % A1, A2: stable and settled": r["uncertain_all_settle"],
            "MIL margins at every break point": bool(r["margins_ok"]),
            "design under 5 s of CPU": r["design_cpu_s"] <= 5.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true", help="print the docs' table")
    args = ap.parse_args()
    rows = [run(c) for c in CONDITIONS]
    if args.markdown:
        print("| condition | ki | Tf [s] | Ms | noise/cap | min margin (GM dB, PM deg) "
              "| on limit | var(r-φ) [deg²] | max\\|φ-20\\| last 50 s | settle / bound [s] "
              "| ±30 % settle (worst) [s] |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            g = min(v[0] for v in r["margins"].values())
            p = min(v[1] for v in r["margins"].values())
            print(f"| {r['condition']} | {r['ki']:.3g} | {r['filter_tf']:.3g} | {r['ms']:.3f} "
                  f"| {r['noise_share']:.3f} | {g:.2f}, {p:.1f} | {100 * r['on_limit_max']:.2f} %"
                  f" | {r['error_var_max']:.4f} | {r['dev_last50_max']:.3f} | "
                  f"{r['settle_s']:.2f} / {r['bound_s']:.2f} = {r['settle_ratio']:.2f}x | "
                  f"{r['uncertain_settle_max_s']:.1f} |")
        return
    ok = True
    for r in rows:
        print(f"== {r['condition']}: ki={r['ki']:.4g} Tf={r['filter_tf']:.4g} s "
              f"Ms={r['ms']:.4f} noise/cap={r['noise_share']:.3f} "
              f"multiloop disk={r['multiloop_disk']} design {r['design_cpu_s']:.2f} s CPU")
        print(f"   on limit {100 * r['on_limit_max']:.3f} %  var(r-phi) "
              f"{r['error_var_max']:.4g} deg^2  max|phi-20| last 50 s "
              f"{r['dev_last50_max']:.3f} deg  settle {r['settle_s']:.3f} s vs bound "
              f"{r['bound_s']:.3f} s ({r['settle_ratio']:.2f}x)  +-30 % worst settle "
              f"{r['uncertain_settle_max_s']:.2f} s")
        for name, passed in criteria(r).items():
            ok &= passed
            print(f"   {'PASS' if passed else 'FAIL'}  {name}")
    print("ALL PASS" if ok else "SOME FAIL")


if __name__ == "__main__":
    main()
