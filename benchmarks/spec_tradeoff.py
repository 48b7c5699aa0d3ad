"""The noise trade-off of the vehicle's default GPC-PID (issue 19, docs/specification.md):
ki, the 20-deg step's settling time over the time-optimal bound and the roll-error variance
under noise, against the noise cap (paper's sensor noise 0.09 deg^2) and against the sensor
noise (cap 0.1), at high, middle and low altitude.

Each point is a full design (``design_autopilot(condition(c), noise_cap=.., sensor_noise=..)``)
flown in the exact simulator: the settling time noise-free, the variance of r - phi over
t >= 50 s of a 200-s run with that sensor noise (seed 1). A specification that cannot be met
is shown as missing.

Usage: ``python benchmarks/spec_tradeoff.py [--figure PATH] [--markdown]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition
from gpcpid.sim.simulate import simulate

CONDITIONS = ("high", "middle", "low")
CAPS = (0.05, 0.1, 0.2, 0.4)
NOISES = (0.01, 0.09, 0.36, 1.0)


def point(cond: str, cap: float, noise: float) -> dict[str, float]:
    try:
        d = design_autopilot(condition(cond), noise_cap=cap, sensor_noise=noise)
    except InputError:
        return {"ki": math.nan, "ratio": math.nan, "var": math.nan}
    nf = simulate(d.plant, d, reference="step:20")
    ratio = float(nf.metrics.settling_time[0]) / d.time_optimal().time_s
    rn = simulate(d.plant, d, reference="step:20", noise_var=noise, seed=1)
    keep = rn.t >= 50.0
    var = float(np.var(rn.signal("reference")[0, keep] - rn.signal("roll")[0, keep]))
    return {"ki": float(d.tuning.ki), "ratio": ratio, "var": var,
            "tf": float(next(iter(d.channels.values())).filter_tf)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", default=None, help="write the figure (PNG) here")
    ap.add_argument("--markdown", action="store_true", help="print the docs' tables")
    a = ap.parse_args()
    by_cap = {c: [point(c, cap, 0.09) for cap in CAPS] for c in CONDITIONS}
    by_noise = {c: [point(c, 0.1, nv) for nv in NOISES] for c in CONDITIONS}
    for title, xs, data, xl in (("noise cap (sensor noise 0.09 deg^2)", CAPS, by_cap, "cap"),
                                ("sensor noise [deg^2] (cap 0.1)", NOISES, by_noise, "noise")):
        print(f"\n### against the {title}\n")
        print(f"| condition | {xl} | ki | Tf [s] | settling / bound | var(r - φ) [deg²] |")
        print("|---|---|---|---|---|---|")
        for c in CONDITIONS:
            for x, p in zip(xs, data[c], strict=True):
                print(f"| {c} | {x:g} | {p['ki']:.4g} | {p.get('tf', math.nan):.3g} | "
                      f"{p['ratio']:.2f} | {p['var']:.3g} |")
    if a.figure:
        import matplotlib  # heavy: matplotlib, only for the figure

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
        for row, (xs, data, xl) in enumerate(((CAPS, by_cap, "noise cap (fraction of limit)"),
                                              (NOISES, by_noise, "sensor noise [deg²]"))):
            for c in CONDITIONS:
                ax[row, 0].loglog(xs, [p["ki"] for p in data[c]], "o-", label=c)
                ax[row, 1].semilogx(xs, [p["ratio"] for p in data[c]], "o-", label=c)
                ax[row, 2].loglog(xs, [p["var"] for p in data[c]], "o-", label=c)
            ax[row, 0].set_ylabel("ki (fin units per deg s)")
            ax[row, 1].set_ylabel("settling / time-optimal bound")
            ax[row, 1].axhline(2.0, color="k", ls=":", lw=0.8, label="2x (specification)")
            ax[row, 2].set_ylabel("var(r - φ) [deg²], t ≥ 50 s")
            ax[row, 2].axhline(0.1, color="k", ls=":", lw=0.8, label="0.1 deg²")
            for k in range(3):
                ax[row, k].set_xlabel(xl)
                ax[row, k].grid(True, which="both", alpha=0.3)
        ax[0, 1].legend()
        fig.suptitle("GPC-PID default design: the noise trade-off (benchmarks/spec_tradeoff.py)")
        fig.savefig(a.figure, dpi=110)
        print(f"\nwrote {a.figure}")


if __name__ == "__main__":
    main()
