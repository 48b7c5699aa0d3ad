"""What numba compiles while one ``gpcpid`` command runs, and how long each took (numba's
``numba:compile`` events; a function's time includes the callees compiled inside it).

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compile_times.py times.json \
        compare --runs 20 --quiet --out DIR

An empty ``NUMBA_CACHE_DIR`` makes it a cold start. Prints the top-level compiles, CPU and
wall seconds, largest first; ``times.json`` holds every event
``[function, signature, cpu_s, wall_s, depth]``.
"""

from __future__ import annotations

import json
import sys
import time

from numba.core import event

from gpcpid.cli import main


class _Recorder(event.Listener):
    def __init__(self) -> None:
        self.stack: list[tuple[float, float]] = []
        self.times: list[tuple[str, str, float, float, int]] = []

    def on_start(self, ev: event.Event) -> None:
        self.stack.append((time.process_time(), time.perf_counter()))

    def on_end(self, ev: event.Event) -> None:
        c0, w0 = self.stack.pop()
        f = getattr(ev.data.get("dispatcher"), "py_func", None)
        name = f"{f.__module__}.{f.__qualname__}" if f is not None else "?"
        self.times.append((name, str(ev.data.get("args"))[:120], time.process_time() - c0,
                           time.perf_counter() - w0, len(self.stack)))


def run() -> None:
    out, args = sys.argv[1], sys.argv[2:]
    rec = _Recorder()
    event.register("numba:compile", rec)
    try:
        main(args, standalone_mode=False)
    finally:
        with open(out, "w") as fh:
            json.dump(rec.times, fh)
        top = sorted((t for t in rec.times if t[4] == 0), key=lambda t: -t[2])
        print(f"{len(top)} top-level compiles: {sum(t[2] for t in top):.1f} s CPU, "
              f"{sum(t[3] for t in top):.1f} s wall")
        for name, sig, cpu, wall, _ in top:
            print(f"{cpu:7.1f} s CPU {wall:7.1f} s wall  {name} {sig[:60]}")


if __name__ == "__main__":
    run()
