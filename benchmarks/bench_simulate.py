"""Speed and memory of the closed-loop simulator (prints its figures; not a timed test).

    python benchmarks/bench_simulate.py            # everything (~3-5 min on 2 cores)
    python benchmarks/bench_simulate.py --quick    # smaller sizes, no campaign / memory runs

Figures (the issue's targets in brackets):

1. kernel throughput of the full paper loop -- both actuators, second-order sensor, delays,
   limits, back-calculation anti-windup, noise (variance 0.09), the paper's input
   disturbances at 100 s, streaming metrics, no traces [>= 2e7 run-steps/s]; and the same
   without noise / disturbance (what a default campaign runs);
2. one 200-s run with full traces after warm-up [<= 50 ms];
3. ``gpcpid campaign --runs 20000 --duration 200`` wall time including start-up [<= 20 s];
4. peak memory (max RSS) of one ``simulate`` call on 1e5 runs without traces [<= 1 GB];
5. python-control's ``input_output_response`` on the same nonlinear loop (noise, limits,
   anti-windup, disturbances), its agreement with ours and the per-run time ratio.

A run-step is one controller sample of one run. Wall-clock figures depend on what else runs
on the machine: the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _load() -> str:
    try:
        a, b, c = os.getloadavg()
        return f"load {a:.2f} {b:.2f} {c:.2f}"
    except OSError:  # pragma: no cover
        return "load n/a"


def _paper_setup():
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.plant import condition

    plant = condition("high")
    design = design_autopilot(plant, "both", p=30, m=6)
    ctl = {ch: cd.pid(anti_windup="back-calculation") for ch, cd in design.channels.items()}
    return plant, ctl


def bench_kernel(runs: int, reps: int, noise: bool) -> dict[str, float]:
    import numba

    from gpcpid.plant.perturb import perturb
    from gpcpid.sim.signals import Disturbances
    from gpcpid.sim.simulate import simulate

    plant, ctl = _paper_setup()
    rng = np.random.default_rng(0)
    plants = [perturb(plant, A1=plant.A1 * f1, A2=plant.A2 * f2)
              for f1, f2 in rng.uniform(0.7, 1.3, size=(runs, 2))]
    kw = {"duration": 200.0, "record": False}
    if noise:
        kw.update(noise_var=0.09, seed=list(range(runs)), disturbances=Disturbances.paper())
    simulate(plants[:4], ctl, **kw | ({"seed": [0, 1, 2, 3]} if noise else {}))  # warm
    nk = 20001
    walls, cpus = [], []
    for _ in range(reps):
        c0, w0 = time.process_time(), time.perf_counter()
        simulate(plants, ctl, **kw)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    w = statistics.median(walls)
    return {"runs": runs, "run_steps": runs * nk, "wall_s": w,
            "run_steps_per_s": runs * nk / w, "best_run_steps_per_s": runs * nk / min(walls),
            "cpu_ns_per_run_step": statistics.median(cpus) / (runs * nk) * 1e9,
            "threads": numba.get_num_threads()}


def bench_single(reps: int) -> dict[str, float]:
    from gpcpid.sim.signals import Disturbances
    from gpcpid.sim.simulate import simulate

    plant, ctl = _paper_setup()
    kw = {"duration": 200.0, "record": True, "noise_var": 0.09, "seed": 1,
          "disturbances": Disturbances.paper()}
    for _ in range(3):
        simulate(plant, ctl, **kw)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        res = simulate(plant, ctl, **kw)
        ts.append(time.perf_counter() - t0)
    assert res.traces.shape == (1, 20001, 8)
    return {"median_ms": 1e3 * statistics.median(ts), "min_ms": 1e3 * min(ts),
            "p90_ms": 1e3 * float(np.percentile(ts, 90))}


def bench_campaign_cli(runs: int, duration: float) -> dict[str, float]:
    exe = [sys.executable, "-m", "gpcpid.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        # warm the on-disk numba cache (a fresh checkout compiles once, ~10-20 s)
        subprocess.run([*exe, "campaign", "--runs", "4", "--duration", "1", "--quiet",
                        "--out", f"{tmp}/warm"], check=True, capture_output=True)
        cmd = [*exe, "campaign", "--runs", str(runs), "--duration", str(duration), "--quiet",
               "--out", f"{tmp}/c"]
        load0 = _load()
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode:
            raise RuntimeError(p.stderr)
        summ = json.loads(Path(f"{tmp}/c/summary.json").read_text())
    return {"runs": runs, "duration": duration, "wall_s": wall,
            "diverged": summ["diverged"], "load_before": load0,
            "cmd": f"gpcpid campaign --runs {runs} --duration {duration:g} --out DIR"}


_MEM_CHILD = r"""
import resource, sys, time
import numpy as np
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.simulate import simulate
n, dur = int(sys.argv[1]), float(sys.argv[2])
plant = condition("high")
ctl = {ch: cd.pid() for ch, cd in design_autopilot(plant, "both").channels.items()}
rng = np.random.default_rng(0)
plants = [perturb(plant, A1=plant.A1 * a, A2=plant.A2 * b)
          for a, b in rng.uniform(0.7, 1.3, size=(n, 2))]
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
res = simulate(plants, ctl, duration=dur, record=False)
wall = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(base, peak, wall, int(res.metrics.diverged.sum()))
"""


def bench_memory(runs: int, duration: float) -> dict[str, float]:
    p = subprocess.run([sys.executable, "-c", _MEM_CHILD, str(runs), str(duration)],
                       capture_output=True, text=True, check=True)
    base, peak, wall, div = p.stdout.split()
    return {"runs": runs, "duration": duration, "rss_before_MB": int(base) / 1024,
            "peak_rss_MB": int(peak) / 1024, "wall_s": float(wall), "diverged": int(div)}


def _pc_loop(plant, ctl, Ts):
    """The same nonlinear loop in python-control: c2d plant, z^-d delays, the PIDs as
    discrete nonlinear systems stepping gpcpid.control.pid.pid_step, noise and disturbances as
    external inputs through summing junctions."""
    import control

    from gpcpid.control.measurement_filter import measurement_filter_tf
    from gpcpid.control.pid import pid_step

    A, B, C, D = plant.state_space()
    P = control.c2d(control.ss(A, B, C, D), Ts, "zoh")
    blocks = [control.ss(P.A, P.B, P.C, P.D, Ts, inputs=["v_fin", "v_thruster", "M"],
                         outputs=["ym", "phi"], name="plant")]
    for ch in ("fin", "thruster"):
        d = round(plant.actuator(ch).delay / Ts)
        z = control.tf([1.0], [1.0] + [0.0] * d, Ts)
        blocks.append(control.ss(z, inputs=f"w_{ch}", outputs=f"v_{ch}", name=f"delay_{ch}"))
        blocks.append(control.summing_junction([f"u_{ch}", f"d_{ch}"], f"w_{ch}", dt=Ts,
                                               name=f"dist_{ch}"))
        prm = ctl[ch].params()

        def upd(t, x, u, params, prm=prm):
            return pid_step(prm, x, u[0], u[1])[1]

        def out(t, x, u, params, prm=prm):
            return pid_step(prm, x, u[0], u[1])[0]

        yin = "ymf" if ctl[ch].gains.filter_tf > 0 else "ymn"
        blocks.append(control.nlsys(upd, out, states=5, inputs=["r", yin],
                                    outputs=[f"u_{ch}"], dt=Ts, name=f"pid_{ch}"))
    blocks.append(control.summing_junction(["ym", "n"], "ymn", dt=Ts, name="noise"))
    # the measurement filter the PIDs act on (one for the loop), when the design has one
    tf = ctl["fin"].gains.filter_tf
    if tf > 0:
        fn, fd = measurement_filter_tf(tf, Ts)
        blocks.append(control.ss(control.tf(fn, fd, Ts), inputs="ymn", outputs="ymf",
                                 name="mfilter"))
    return control.interconnect(blocks, inplist=["r", "M", "d_fin", "d_thruster", "n"],
                                outlist=["ymn", "phi", "u_fin", "u_thruster"], dt=Ts)


def bench_python_control(duration: float, ours_ms_per_200s: float,
                         batch_rate: float) -> dict[str, float]:
    import control

    from gpcpid.sim.pack import effective_pid
    from gpcpid.sim.rng import normal_samples, seed_to_state
    from gpcpid.sim.signals import Disturbances
    from gpcpid.sim.simulate import SIGNALS, simulate

    plant, ctl = _paper_setup()
    eff = {ch: effective_pid(p, plant, ch, True) for ch, p in ctl.items()}
    dist = Disturbances(fin=1.0, fin_start=duration / 2, thruster=0.3,
                        thruster_start=duration / 2)
    res = simulate(plant, eff, duration=duration, noise_var=0.09, seed=4, disturbances=dist)
    t = res.t
    noise = 0.3 * normal_samples(seed_to_state(4), t.size)
    sysc = _pc_loop(plant, eff, res.Ts)
    U = np.vstack([np.full(t.size, 20.0), res.inputs[:, 2], res.inputs[:, 0],
                   res.inputs[:, 1], noise])
    t0 = time.perf_counter()
    r = control.input_output_response(sysc, t, U, np.zeros(sysc.nstates))
    pc = time.perf_counter() - t0
    tr = res.traces[0]
    err = max(float(np.max(np.abs(tr[:, SIGNALS.index(n)] - r.outputs[i]))
                    / np.max(np.abs(r.outputs[i])))
              for i, n in enumerate(("roll_measured", "roll", "u_fin", "u_thruster")))
    pc_200 = pc * 20001 / t.size
    return {"duration": duration, "python_control_s": pc, "python_control_s_per_200s": pc_200,
            "max_rel_diff": err, "ours_ms_per_200s": ours_ms_per_200s,
            "ratio": pc_200 / (ours_ms_per_200s / 1e3),
            "ours_batch_ms_per_200s": 1e3 * 20001 / batch_rate,
            "ratio_batch": pc_200 * batch_rate / 20001}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, skip the slow parts")
    ap.add_argument("--kernel-runs", type=int, default=None)
    ap.add_argument("--campaign-runs", type=int, default=20000)
    ap.add_argument("--memory-runs", type=int, default=100000)
    ap.add_argument("--memory-duration", type=float, default=200.0)
    ap.add_argument("--pc-duration", type=float, default=20.0,
                    help="simulated seconds for python-control (scaled to 200 s per run)")
    ap.add_argument("--json", type=str, default=None, help="also write the figures here")
    a = ap.parse_args()
    import numba

    import gpcpid

    out: dict[str, object] = {
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                    "python": platform.python_version(), "numba": numba.__version__,
                    "gpcpid": gpcpid.__version__}}
    print(f"machine: {out['machine']}  {_load()}")
    kr = a.kernel_runs or (400 if a.quick else 4000)
    reps = 2 if a.quick else 3
    k = bench_kernel(kr, reps, noise=True)
    out["kernel_paper_loop"] = k
    print(f"[1] paper loop (noise, disturbance, limits, AW, metrics): "
          f"{k['run_steps_per_s']:.3g} run-steps/s median of {reps} (best "
          f"{k['best_run_steps_per_s']:.3g}; {k['runs']} runs x 200 s; "
          f"{k['cpu_ns_per_run_step']:.1f} CPU-ns per run-step; {k['threads']} threads)  "
          f"{_load()}   [target >= 2e7]")
    k0 = bench_kernel(kr, reps, noise=False)
    out["kernel_no_noise"] = k0
    print(f"[1b] same loop without noise/disturbance (campaign default): "
          f"{k0['run_steps_per_s']:.3g} run-steps/s (best {k0['best_run_steps_per_s']:.3g}; "
          f"{k0['cpu_ns_per_run_step']:.1f} CPU-ns per run-step)  {_load()}")
    s = bench_single(10 if a.quick else 30)
    out["single_run_traces"] = s
    print(f"[2] one 200-s run with full traces: median {s['median_ms']:.1f} ms (min "
          f"{s['min_ms']:.1f}, p90 {s['p90_ms']:.1f})  {_load()}   [target <= 50 ms]")
    if not a.quick:
        c = bench_campaign_cli(a.campaign_runs, 200.0)
        out["campaign_cli"] = c
        print(f"[3] {c['cmd']}: {c['wall_s']:.1f} s wall including start-up "
              f"({c['diverged']} diverged; before: {c['load_before']})  [target <= 20 s]")
        m = bench_memory(a.memory_runs, a.memory_duration)
        out["memory"] = m
        print(f"[4] simulate() on {m['runs']} runs x {m['duration']:g} s, no traces: peak RSS "
              f"{m['peak_rss_MB']:.0f} MB (interpreter + imports {m['rss_before_MB']:.0f} MB; "
              f"{m['wall_s']:.1f} s)  [target <= 1024 MB]")
    p = bench_python_control(2.0 if a.quick else a.pc_duration, s["median_ms"],
                             k["run_steps_per_s"])
    out["python_control"] = p
    print(f"[5] python-control input_output_response, same loop: {p['python_control_s']:.2f} s "
          f"for {p['duration']:g} s simulated -> {p['python_control_s_per_200s']:.1f} s per "
          f"200-s run; ours {p['ours_ms_per_200s']:.1f} ms alone (ratio {p['ratio']:.0f}x), "
          f"{p['ours_batch_ms_per_200s']:.2f} ms per run in a batch (ratio "
          f"{p['ratio_batch']:.0f}x); max relative difference of the traces "
          f"{p['max_rel_diff']:.1e}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
