"""First run against later runs: ``gpcpid reproduce`` and ``gpcpid compare`` with an empty
numba cache (cold: every kernel the command uses is compiled) and then again with the cache
that run wrote (warm), each in a fresh subprocess; prints wall and CPU time and their ratios.

    python benchmarks/bench_cold_start.py                       # every command
    python benchmarks/bench_cold_start.py --only compare --json cold.json

The cold run points ``NUMBA_CACHE_DIR`` at a new empty directory (numba then writes every
``cache=True`` function's ``.nbi``/``.nbc`` there instead of beside the sources); the warm run
reuses it. CPU time is user + system of the child (``resource.getrusage``): on a machine shared
with other jobs it is the figure to compare, since lost time slices inflate only the wall time.
``--debug-cache`` keeps numba's ``[cache] data saved`` lines, i.e. the list of what compiled.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = {
    "reproduce": ["reproduce", "--quiet"],
    "compare": ["compare", "--runs", "20", "--quiet"],
    # the default Monte Carlo (1000 runs per controller)
    "compare-default": ["compare", "--quiet"],
}


def _run(args: list[str], env: dict[str, str], log: Path) -> dict[str, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        rc = subprocess.run([sys.executable, "-m", "gpcpid.cli", *args], env=env, stdout=fh,
                            stderr=subprocess.STDOUT, check=False).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if rc != 0:
        raise SystemExit(f"{' '.join(args)} exited {rc}; see {log}")
    return {"wall_s": wall, "cpu_s": cpu, "load_avg_1min_end": os.getloadavg()[0]}


def _compiled(log: Path) -> list[str]:
    pat = re.compile(r"\[cache\] data saved to '.*/([^/]+?)-\d+\.py\d+\.\d+\.nbc'")
    return [m.group(1) for m in pat.finditer(log.read_text(errors="replace"))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(COMMANDS), action="append",
                    help="run only this command (repeatable)")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    ap.add_argument("--debug-cache", action="store_true",
                    help="list the functions numba compiled on the cold run")
    a = ap.parse_args(argv)
    out: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory(prefix="gpcpid-cold-") as tmp:
        root = Path(tmp)
        for name in a.only or list(COMMANDS):
            cache = root / f"numba-{name}"
            cache.mkdir()
            env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "MPLBACKEND": "Agg"}
            if a.debug_cache:
                env["NUMBA_DEBUG_CACHE"] = "1"
            times: dict[str, dict[str, float]] = {}
            load0 = os.getloadavg()[0]  # (a shared machine: CPU time grows with the load)
            compiled: list[str] = []
            for phase in ("cold", "warm"):
                log = root / f"{name}-{phase}.log"
                times[phase] = _run([*COMMANDS[name], "--out", str(root / f"{name}-{phase}")],
                                    env, log)
                if phase == "cold" and a.debug_cache:
                    compiled = _compiled(log)
                env.pop("NUMBA_DEBUG_CACHE", None)
            cold, warm = times["cold"], times["warm"]
            res = {"command": "gpcpid " + " ".join(COMMANDS[name]) + " --out DIR", **times,
                   "load_avg_1min_start": load0,
                   "ratio_wall": cold["wall_s"] / warm["wall_s"],
                   "ratio_cpu": cold["cpu_s"] / warm["cpu_s"], "compiled": compiled}
            out[name] = res
            print(f"{res['command']}: cold {cold['wall_s']:.1f} s wall / {cold['cpu_s']:.1f} s "
                  f"CPU, warm {warm['wall_s']:.1f} s / {warm['cpu_s']:.1f} s; cold/warm "
                  f"{res['ratio_wall']:.2f} (wall), {res['ratio_cpu']:.2f} (CPU); load average "
                  f"{load0:.1f} -> {cold['load_avg_1min_end']:.1f} -> "
                  f"{warm['load_avg_1min_end']:.1f}", flush=True)
            if compiled:
                print("  compiled:", ", ".join(compiled), flush=True)
    if a.json:
        a.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
