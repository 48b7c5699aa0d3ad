"""Proof that the lane kernel runs the scalar kernel's equations: compiled *without* FMA
contraction (strict IEEE, uncached copies of both), ``gpcpid.sim.kernel.run_one`` and
``gpcpid.sim.lanes.run_group`` give the same accumulators bit for bit, on the campaign's loop
with noise and the paper's disturbances over 200 s. (With contraction, as shipped, they
differ by rounding, which loops that sit on their limits amplify; docs/performance.md.)

    python benchmarks/check_no_contraction.py [--runs 64] [--duration 200]

Compiles two large kernels from scratch: a few minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--duration", type=float, default=200.0)
    a = ap.parse_args()
    import bench_kernels

    import gpcpid.sim.kernel as _kernel
    import gpcpid.sim.lanes as _kernel_lanes
    from gpcpid.sim.layout import ACC

    b = bench_kernels.capture(a.runs, a.duration, noise=True)
    t0 = time.perf_counter()
    one = nb.njit(error_model="numpy")(_kernel.run_one.py_func)
    grp = nb.njit(error_model="numpy")(_kernel_lanes.run_group.py_func)
    old = np.zeros_like(b.acc)
    args = b.replace(acc=old).arrays()
    for i in range(b.n):
        one(i, *args, None, None)  # (no state-space controller)
    new = np.zeros_like(b.acc)
    groups, modes = _kernel_lanes.make_groups(b.dint, b.pidp, b.active)
    for g in range(groups.shape[0]):
        grp(groups[g], modes[g], b.W, b.dint, b.pidp, b.active, b.x0, b.ref, b.dfin, b.dthr,
            b.mdis, b.sigma, b.seed, b.zx, b.zr, b.cfg, new, float(b.pwp[0, 9]), b.rctl)
    same = np.array_equal(old, new, equal_nan=True)
    bad = [n for j, n in enumerate(ACC)
           if not np.array_equal(old[:, j], new[:, j], equal_nan=True)]
    print(f"{a.runs} runs x {a.duration:g} s, noise + disturbances, pair modes "
          f"{sorted(set(modes.tolist()))}, no contraction: bit-identical {same}"
          + (f" (differ: {bad})" if bad else "") + f"  [{time.perf_counter() - t0:.0f} s]")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
