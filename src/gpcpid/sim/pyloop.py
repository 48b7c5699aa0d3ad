"""The closed roll loop with a controller called back from Python at every sample.

For controllers the numba kernel cannot run (the constrained MPC solves a QP per sample) the
loop is a plain Python loop around the SAME exact discrete plant as the kernel:
:func:`gpcpid.sim.discretize.discretize_plants` (``W``, integer delays), the same per-sample order
(measurement, controller, input disturbance added after saturation, ring-buffered delayed
inputs, ``x[k+1] = sum_j W[j] z[j]``), the same measurement-noise stream
(:func:`gpcpid.sim.rng.normal_samples` of the run's seed) and the same reference model. Only
the summation order of the plant update differs from the kernel's (rounding, ~1e-15
relative). Metrics come from :func:`gpcpid.sim.metrics.metrics_from_trace` (the same definitions
as the kernel's streaming metrics). Continuous thruster valve only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.defaults import DEFAULT_DURATION, DEFAULT_REFERENCE
from gpcpid.errors import InputError
from gpcpid.plant.roll import RollPlant
from gpcpid.sim.discretize import discretize_plants
from gpcpid.sim.layout import NSIG, NX, NZ, SIGNALS
from gpcpid.sim.metrics import MetricOptions, metrics_from_trace
from gpcpid.sim.pack import check_seed
from gpcpid.sim.rng import normal_samples, seed_to_state
from gpcpid.sim.signals import Disturbances, parse_reference

__all__ = ["CallbackResult", "simulate_callback"]


@dataclass(frozen=True, eq=False)
class CallbackResult:
    """One run of :func:`simulate_callback`: sample times, traces ``(time, signal)`` with the
    kernel's :data:`gpcpid.sim.layout.SIGNALS`, the metrics dict, the controller's wall time
    per sample [s] (``step_s``), the disturbance inputs ``(time, 3)`` and the reference the
    controller sees ``(time,)`` (``reference_seen``: the reference model's trajectory, or the
    reference itself)."""

    t: np.ndarray
    traces: np.ndarray
    metrics: dict[str, Any]
    step_s: np.ndarray
    Ts: float
    inputs: np.ndarray | None = None
    reference_seen: np.ndarray | None = None

    def signal(self, name: str) -> np.ndarray:
        return self.traces[:, SIGNALS.index(name)]


def simulate_callback(plant: RollPlant, controller: Callable[[int, float, float],
                                                                  tuple[float, float]],
                      Ts: float, *, duration: float = DEFAULT_DURATION,
                      reference: Any = DEFAULT_REFERENCE,
                      disturbances: Disturbances | None = None, noise_var: float = 0.0,
                      seed: int = 0, limits: bool = True, reference_model: Any = None,
                      metric_options: MetricOptions | None = None,
                      divergence_bound: float = 1e4) -> CallbackResult:
    """Run ``controller(k, r_ctl, y_m) -> (u_fin, u_thruster)`` in the loop (module docstring).

    The commands are clipped to the actuators' limits when ``limits`` (a controller that
    honours them, like the MPC, is unaffected; :func:`simulate_callback` never applies more).
    """
    if not isinstance(plant, RollPlant):
        raise InputError("plant", "must be a RollPlant", type(plant).__name__)
    nk = math.floor(float(duration) / Ts + 1e-9) + 1
    t = np.arange(nk) * Ts
    ref = parse_reference(reference).sample(t).astype(float)
    dist = disturbances or Disturbances()
    inp = dist.sample(t)
    rctl = ref if reference_model is None else reference_model.shape(ref, Ts, 0.0)
    W, dint = discretize_plants([plant], Ts)
    Wt = W[0].T.copy()  # (NX, NZ)
    d1, d2 = int(dint[0, 0]), int(dint[0, 1])
    sig = math.sqrt(float(noise_var))
    noise = (normal_samples(seed_to_state(check_seed(seed)), nk) * sig
             if sig > 0 else np.zeros(nk))
    lo = np.array([-plant.fin.limit, -plant.thruster.limit]) if limits else np.full(2, -np.inf)
    hi = -lo
    x = np.zeros(NX)
    z = np.zeros(NZ)
    L = max(d1, d2) + 2
    buf = np.zeros((L, 2))
    tr = np.full((nk, NSIG), np.nan)
    steps = np.zeros(nk)
    diverged = False
    for k in range(nk):
        if not (abs(x[0]) <= divergence_bound) or not math.isfinite(x[6]):
            diverged = True
            break
        ym = x[6] + noise[k]
        t0 = time.perf_counter()
        u1, u2 = controller(k, float(rctl[k]), float(ym))
        steps[k] = time.perf_counter() - t0
        u1 = min(max(u1, lo[0]), hi[0])
        u2 = min(max(u2, lo[1]), hi[1])
        tr[k] = (ref[k], x[0], x[1], ym, u1, u2, x[2], x[4])
        buf[k % L] = (u1 + inp[k, 0], u2 + inp[k, 1])
        z[:NX] = x
        z[NX + 0] = buf[(k - d1) % L, 0] if k - d1 >= 0 else 0.0
        z[NX + 1] = buf[(k - d1 - 1) % L, 0] if k - d1 - 1 >= 0 else 0.0
        z[NX + 2] = buf[(k - d2) % L, 1] if k - d2 >= 0 else 0.0
        z[NX + 3] = buf[(k - d2 - 1) % L, 1] if k - d2 - 1 >= 0 else 0.0
        z[NX + 4] = inp[k, 2]
        x = Wt @ z
    if diverged:
        met: dict[str, Any] = {"diverged": True}
    else:
        met = metrics_from_trace(t, tr[:, 0], tr[:, 1], tr[:, 4], tr[:, 5],
                                 limits_fin=(lo[0], hi[0]), limits_thruster=(lo[1], hi[1]),
                                 options=metric_options)
    return CallbackResult(t=t, traces=tr, metrics=met, step_s=steps, Ts=float(Ts), inputs=inp,
                          reference_seen=rctl)


def simulate_mpc(mpc: Any, plant: RollPlant | None = None, *, log: bool = False, **kw: Any
                 ) -> tuple[CallbackResult, Any]:
    """One closed-loop run of a :class:`gpcpid.controllers.mpc.Mpc` (:func:`simulate_callback`;
    ``kw`` as there, the MPC's reference model by default): ``(CallbackResult, MpcRun)``."""
    run = mpc.new_run(log)
    kw.setdefault("reference_model", mpc.reference_model)
    res = simulate_callback(plant or mpc.gpc.plant, mpc.callback(run), mpc.Ts, **kw)
    return res, run
