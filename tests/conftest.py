"""Test-session set-up.

With pytest-xdist (``python -m pytest -n N``, the README's test command), the numba kernels
are compiled once, in parallel processes, before the workers start: the workers then load them
from numba's on-disk cache (``cache=True``) instead of each compiling the same kernels at the
same time on a cold machine (the lane kernel alone costs ~2 min of CPU: docs/performance.md,
"First run"). The warm-up runs nothing the tests check; a warm-up that fails is ignored (the
tests that need its kernel then compile it, and fail on their own if something is wrong).
Without ``-n`` nothing happens here.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numba

_PLANT = ("from gpcpid.plant import condition\n"
          "from gpcpid.gpc.autopilot import design_autopilot\n"
          "from gpcpid.sim.simulate import simulate\n"
          "p = condition('high')\n"
          "d = design_autopilot(p, weights='manual')\n")

WARM_UPS = {
    # the lane kernel (every simulate without traces)
    "lanes": _PLANT + "simulate(p, d, duration=0.5, record=False)\n",
    # the scalar kernel with traces, with the on/off valve, and the flight kernel
    "scalar": _PLANT + (
        "simulate(p, d, duration=0.5)\n"
        "simulate(p, d, duration=0.5, thruster='pwpf')\n"
        "import numpy as np\n"
        "from gpcpid.sim.flight import PlantPath, pid_parameters, simulate_flight\n"
        "n = 40\n"
        "path = PlantPath(p, np.full(n, p.A1), np.full(n, p.A2), np.full(n, p.KA3))\n"
        "simulate_flight(path, pid_parameters([d.pids()]), reference=np.ones(n))\n"
        "two = PlantPath(p, np.full((2, n), p.A1), np.full(n, p.A2), np.full(n, p.KA3))\n"
        "simulate_flight(two, pid_parameters([d.pids()]), noise_var=0.09, seed=[1, 2])\n"),
}


def pytest_configure(config) -> None:
    if getattr(config, "workerinput", None) is not None:  # an xdist worker
        # one thread per worker: the workers already fill the cores, and numba's parallel
        # kernels or BLAS threads on top of them only oversubscribe (tests that compare thread
        # counts set them themselves)
        numba.set_num_threads(1)
        return
    # BLAS reads its thread count when numpy is first imported: set before the workers start
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    if not getattr(config.option, "numprocesses", None):
        return
    env = {**os.environ, "MPLBACKEND": "Agg"}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for code in WARM_UPS.values()]
    for p in procs:
        try:
            p.wait(timeout=600)
        except subprocess.TimeoutExpired:
            p.kill()
