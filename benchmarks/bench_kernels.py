"""The scalar loop kernel (``gpcpid.sim.kernel.run``) against the lane-group SIMD kernel
(``gpcpid.sim.lanes.run``) on the same batch, in the same process, best of N.

    python benchmarks/bench_kernels.py                  # 4000 runs x 200 s, best of 3
    python benchmarks/bench_kernels.py --runs 2000 --repeat 5 --json out.json

Both kernels get identical batches (the ``KernelBatch`` captured from one ``simulate(...,
record=False)`` call of the campaign's loop: the high-altitude design of ``gpcpid campaign``,
both actuators, A1/A2 dispersed +-30 %, limits, anti-windup, streaming metrics), once without
noise or disturbance (what ``gpcpid campaign`` runs by default) and once with noise variance
0.09 and the paper's disturbances at 100 s. The timings alternate between the kernels (old,
new, old, new, ...) so that the load of a shared machine hits both alike; the best of
``--repeat`` is kept and the median printed beside it. ``--threads`` sets numba's thread count
(default: all cores).

A run-step is one controller sample of one run. The floating-point operations per run-step
are counted in the lane kernel's source (:func:`count_flops`; ``--flops`` prints only them).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def _load() -> str:
    try:
        return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:  # pragma: no cover
        return "load n/a"


def capture(runs: int, duration: float, noise: bool, filter_tf: float = 0.0,
            feedforward: bool = False):
    """The ``KernelBatch`` of ``simulate(plants, ctl, record=False, reference_model=...)``
    (the campaign's loop); ``filter_tf > 0``: the PIDs with that measurement filter;
    ``feedforward``: the default design itself (its measurement filter, reference model and
    model-following feedforward: a batch with feedforward commands)."""
    import dataclasses

    import gpcpid.sim.lanes as lanes
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.plant import condition
    from gpcpid.plant.perturb import perturb
    from gpcpid.sim.signals import Disturbances
    from gpcpid.sim.simulate import simulate

    plant = condition("high")
    design = design_autopilot(plant, "both", p=30, m=6)
    ctl = {ch: cd.pid() for ch, cd in design.channels.items()}
    if filter_tf > 0:
        ctl = {ch: pid.replace(gains=dataclasses.replace(pid.gains, filter_tf=filter_tf))
               for ch, pid in ctl.items()}
    rng = np.random.default_rng(0)
    plants = [perturb(plant, A1=plant.A1 * f1, A2=plant.A2 * f2)
              for f1, f2 in rng.uniform(0.7, 1.3, size=(runs, 2))]
    # what gpcpid campaign runs: the design's PIDs and its reference model
    kw: dict = {"duration": duration, "record": False,
                "reference_model": design.reference_model or False}
    if feedforward:
        design = design_autopilot(plant, "both")
        ctl = design
        del kw["reference_model"]
    if noise:
        kw.update(noise_var=0.09, seed=list(range(runs)), disturbances=Disturbances.paper())
    got: dict = {}
    orig = lanes.run
    lanes.run = lambda b: got.setdefault("batch", b)
    try:
        simulate(plants, ctl, **kw)
    finally:
        lanes.run = orig
    return got["batch"]


def bench(batch, repeat: int) -> dict:
    import gpcpid.sim.kernel as _kernel
    import gpcpid.sim.lanes as _kernel_lanes

    acc_old = np.zeros_like(batch.acc)
    acc_new = np.zeros_like(batch.acc)
    b_old = batch.replace(acc=acc_old)
    b_new = batch.replace(acc=acc_new)
    assert _kernel_lanes.supports(b_new)
    nrs = batch.n * batch.n_samples
    fns = {"old": lambda: _kernel.run(b_old), "new": lambda: _kernel_lanes.run(b_new)}
    for f in fns.values():  # compile / load the cache, warm the threads
        f()
    wall: dict = {"old": [], "new": []}
    cpu: dict = {"old": [], "new": []}
    for _ in range(repeat):
        for name, f in fns.items():
            c0, w0 = time.process_time(), time.perf_counter()
            f()
            wall[name].append(time.perf_counter() - w0)
            cpu[name].append(time.process_time() - c0)
    # difference of the two kernels' cost sums (|e|, e^2, u^2 of both actuators, |u| of the
    # thruster), relative per run; a run that sits on its limits amplifies the rounding
    # differences (which samples saturate can change), so the largest is given beside the
    # median and 99th percentile over the runs
    from gpcpid.sim.layout import ACC

    cols = [ACC.index(c) for c in ("sum_abs_e", "sum_sq_e", "u2_fin", "u2_thr", "uabs_thr")]
    o, w = acc_old[:, cols], acc_new[:, cols]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(np.isfinite(o) & (o != 0), np.abs(w - o) / np.abs(o), 0.0).max(axis=1)
    rel = float(r.max())
    med = float(np.median(r))
    p99 = float(np.percentile(r, 99))
    same_nonfinite = bool(np.array_equal(np.isfinite(acc_old), np.isfinite(acc_new)))
    out = {"run_steps": nrs, "load_after": _load(), "max_rel_diff_cost": rel,
           "median_rel_diff_cost": med, "p99_rel_diff_cost": p99,
           "same_nonfinite": same_nonfinite}
    for name in fns:
        out[name] = {"best_run_steps_per_s": nrs / min(wall[name]),
                     "median_run_steps_per_s": nrs / statistics.median(wall[name]),
                     "best_cpu_ns_per_run_step": 1e9 * min(cpu[name]) / nrs,
                     "walls_s": [round(w, 4) for w in wall[name]]}
    out["ratio_best"] = out["new"]["best_run_steps_per_s"] / out["old"]["best_run_steps_per_s"]
    out["ratio_median"] = (out["new"]["median_run_steps_per_s"]
                           / out["old"]["median_run_steps_per_s"])
    return out


_FLOP_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div)
# gpcpid.sim.step's loads and stores of the lane block: integer index arithmetic only
_INDEX_ONLY = ("acc_read", "acc_write", "plant_coeffs")


def _flops_in(node: ast.AST, mode: int, funcs: dict[str, ast.FunctionDef]) -> int:
    """Floating-point operations of ``node`` (arithmetic ``+ - * /`` and augmented assignments
    outside subscripts; the ``PAIR == m`` branches other than ``mode`` skipped; calls of the
    inlined PID functions counted through their own source)."""
    if isinstance(node, ast.Subscript):  # index arithmetic (integers) is not floating point
        return _flops_in(node.value, mode, funcs) if not isinstance(node.value, ast.Name) else 0
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in _INDEX_ONLY):
        return 0
    if isinstance(node, ast.If):
        t = node.test
        if (isinstance(t, ast.Compare) and isinstance(t.left, ast.Name) and t.left.id == "PAIR"
                and isinstance(t.comparators[0], ast.Constant)):
            taken = node.body if t.comparators[0].value == mode else node.orelse
            return sum(_flops_in(n, mode, funcs) for n in taken)
    n = 0
    if isinstance(node, ast.BinOp) and isinstance(node.op, _FLOP_OPS):
        n += 1
    if isinstance(node, ast.AugAssign) and isinstance(node.op, _FLOP_OPS):
        n += 1
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in funcs:
        n += sum(_flops_in(x, mode, funcs) for x in funcs[node.func.id].body)
    return n + sum(_flops_in(c, mode, funcs) for c in ast.iter_child_nodes(node))


def count_flops() -> dict:
    """Floating-point operations per run-step of the lane kernel, counted in its source: the
    lane loops (``for ln in range(G)``) of ``_kernel_lanes.lane_steps`` with the PID functions it
    inlines (``pid_update``, ``pair_update``, ``pid_core``, ``pid_integrate`` of
    ``gpcpid.control.pid``; ``plant_rows``, ``accumulate`` of ``gpcpid.sim.step``), per pair
    mode. An FMA counts 2 (a multiply and an add); compares,
    selects,
    ``abs``, min/max and integer index arithmetic are not counted; every operation of a
    branch-free lane is executed whatever the run's options (the vector code computes both
    sides of a select)."""
    import inspect
    import textwrap

    import gpcpid.control.pid as pid
    import gpcpid.sim.lanes as _kernel_lanes
    import gpcpid.sim.step as step

    funcs = {}
    for f in (pid.pid_update, pid.pair_update, pid.pid_core, pid.pid_integrate,
              step.plant_rows, step.accumulate):
        funcs[f.__name__] = ast.parse(textwrap.dedent(inspect.getsource(f.py_func))).body[0]
    steps = ast.parse(textwrap.dedent(inspect.getsource(_kernel_lanes.lane_steps.py_func))).body[0]
    lane_loops = [n for n in ast.walk(steps) if isinstance(n, ast.For)
                  and isinstance(n.target, ast.Name) and n.target.id == "ln"]
    out: dict = {}
    for mode, name in ((0, "independent"), (1, "pair_fin_primary"), (2, "pair_thr_primary")):
        per_loop = [sum(_flops_in(x, mode, funcs) for x in lp.body) for lp in lane_loops]
        out[name] = {"flops_per_run_step": sum(per_loop), "per_lane_loop": per_loop}
    pid_only = {"pid_update": sum(_flops_in(x, 0, funcs) for x in funcs["pid_update"].body),
                "pair_update": sum(_flops_in(x, 0, funcs) for x in funcs["pair_update"].body)}
    out["pid"] = pid_only
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=4000)
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--flops", action="store_true",
                    help="only count the flops per run-step in the kernel's source")
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--feedforward", action="store_true",
                    help="the default design's batch (feedforward commands, filter, reference "
                         "model) instead of the campaign's PIDs")
    ap.add_argument("--filter-tf", type=float, default=0.0,
                    help="run the PIDs with this measurement filter Tf [s] (0: none)")
    a = ap.parse_args()
    import numba

    if a.threads:
        numba.set_num_threads(a.threads)
    res: dict = {"machine": {"cpu": platform.processor() or platform.machine(),
                             "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                             "numba": numba.__version__, "python": platform.python_version()},
                 "runs": a.runs, "duration": a.duration, "repeat": a.repeat,
                 "filter_tf": a.filter_tf}
    print(f"machine: {res['machine']}  {_load()}", flush=True)
    res["flops"] = count_flops()
    print(f"flops per run-step (kernel source): {res['flops']}", flush=True)
    if a.flops:
        return
    for noise in (False, True):
        args = capture(a.runs, a.duration, noise, a.filter_tf, a.feedforward)
        r = bench(args, a.repeat)
        res["noise" if noise else "no_noise"] = r
        tag = "noise 0.09 + disturbance" if noise else "no noise (campaign default)"
        o, w = r["old"], r["new"]
        print(f"{tag}: old {o['best_run_steps_per_s']:.3g} run-steps/s (median "
              f"{o['median_run_steps_per_s']:.3g}, {o['best_cpu_ns_per_run_step']:.1f} CPU-ns), "
              f"new {w['best_run_steps_per_s']:.3g} (median {w['median_run_steps_per_s']:.3g}, "
              f"{w['best_cpu_ns_per_run_step']:.1f} CPU-ns): x{r['ratio_best']:.2f} best, "
              f"x{r['ratio_median']:.2f} median; relative difference of the cost sums: median "
              f"{r['median_rel_diff_cost']:.1e}, 99th percentile {r['p99_rel_diff_cost']:.1e}, "
              f"largest {r['max_rel_diff_cost']:.1e}  {r['load_after']}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
