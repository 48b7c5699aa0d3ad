"""Exact, batched closed-loop simulation of the sampled-data MISO roll loop.

One rigid body driven by the fin servo and the thruster valve (each second order with its own
transport delay), read by a second-order sensor; one discrete PID per actuator in use, both on
the same error ``e = r - y_m``, each with its own state, limits and anti-windup. The plant is
discretised exactly under zero-order hold with the per-input fractional-delay split of
:func:`gpcpid.lti.zoh.zoh_input_delays`, so the samples are exact for any delay; no ODE
solver is involved. The loop itself runs in the numba kernels :mod:`gpcpid.sim.kernel` and
:mod:`gpcpid.sim.lanes` (one implementation of its equations, :mod:`gpcpid.sim.step`);
:func:`gpcpid.sim.pack.pack_batch` packs a batch for them.

Convention: the sensor reading at ``t_k = k Ts`` produces the command held over
``[t_k, t_k + Ts)``. Units: degrees and seconds.

>>> from gpcpid.control.pid import DiscretePid, PidGains
>>> from gpcpid.plant import condition
>>> ctl = {"fin": DiscretePid(PidGains(1.0, 0.05, 0.5), 0.01),
...        "thruster": DiscretePid(PidGains(2.0, 0.1, 1.0), 0.01)}
>>> res = simulate(condition("middle"), ctl, duration=20.0)
>>> res.traces.shape
(1, 2001, 8)
>>> bool(res.metrics.diverged[0])
False
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gpcpid.control.pid import DiscretePid
from gpcpid.defaults import DEFAULT_DURATION, DEFAULT_KERNEL, DEFAULT_REFERENCE
from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.plant.roll import RollPlant
from gpcpid.sim import kernel as scalar
from gpcpid.sim import lanes
from gpcpid.sim.discretize import discretize_plants
from gpcpid.sim.layout import ACC, NSIG, SIGNALS
from gpcpid.sim.metrics import MetricOptions, finalize
from gpcpid.sim.pack import (
    as_statespace,
    broadcast,
    check_seed,
    pack_batch,
    pwpf_settings,
    reference_models,
    resolve_controllers,
)
from gpcpid.sim.result import SimulationResult
from gpcpid.sim.signals import Disturbances, parse_reference

# (SIGNALS, SimulationResult, discretize_plants and resolve_controllers live in layout,
# result, discretize and pack; re-exported here, where the simulator's users look for them)
__all__ = [
    "SIGNALS",
    "SimulationResult",
    "discretize_plants",
    "resolve_controllers",
    "simulate",
]

_MAX_TRACE_BYTES = 4 * 2**30
KERNELS = ("auto", "scalar")


def simulate(plant: RollPlant | Sequence[RollPlant], controllers: Any, *,
             duration: float = DEFAULT_DURATION, reference: Any = DEFAULT_REFERENCE,
             disturbances: Disturbances | None = None,
             noise_var: float | Sequence[float] = 0.0, seed: int | Sequence[int] = 0,
             limits: bool = True, record: bool = True,
             metric_options: MetricOptions | None = None,
             divergence_bound: float = 1e4, x0: Any = None, thruster: str = "continuous",
             pwpf: Any = None, reference_model: Any = None,
             kernel: str = DEFAULT_KERNEL) -> SimulationResult:
    """Simulate one run or a batch of runs of the closed roll loop.

    Parameters
    ----------
    plant : RollPlant or sequence of RollPlant (one per run)
    controllers : mapping ``{"fin": DiscretePid, "thruster": DiscretePid}`` (an actuator left
        out is not used: its command is 0), an ``AutopilotDesign``, a
        :class:`gpcpid.control.statespace.StateSpaceController` (or an object whose
        ``state_space_controller()`` returns one: the full-order GPC, the incremental GPC),
        or a sequence of those (one per run). All must share one ``Ts``.
    duration : float
        Simulated time [s]; samples ``t_k = k Ts`` for ``k = 0 .. floor(duration/Ts)``.
    reference : str, number or reference object (:mod:`gpcpid.sim.signals`), e.g. ``"step:20"``
    disturbances : :class:`gpcpid.sim.signals.Disturbances` or None
    noise_var : float or per-run sequence
        Variance [deg^2] of the Gaussian noise added to the sensor reading at each sample.
    seed : int or per-run sequence
        Noise seed of each run (run ``i`` draws from ``SeedSequence(seed_i)``); a scalar is used
        for every run. Same seed, same numbers, whatever the batch or thread count.
    limits : bool
        True: each command saturates at its actuator's limit (``plant.fin.limit``,
        ``plant.thruster.limit``; 10 and 3 deg by default) intersected with the PID's own
        ``u_min/u_max``, with the PID's anti-windup and rate limit. False: no saturation and
        no rate limit (linear loop).
    record : bool
        Keep the full traces (``(batch, time, signal)``); metrics are always computed while
        streaming, so memory does not grow with duration when False.
    metric_options : :class:`gpcpid.sim.metrics.MetricOptions`
    divergence_bound : float
        A run stops, flagged ``diverged``, when ``|roll| > bound`` or a state is non-finite.
    x0 : initial plant state, ``(8,)`` or ``(batch, 8)``; zeros by default.
    thruster : {"continuous", "pwpf"}
        The thruster valve: continuous (the paper's, default) or on/off, driven by the PWPF
        modulator of :mod:`gpcpid.control.pwpf` (valve command ``-limit``, 0 or ``+limit``
        with ``limit = plant.thruster.limit``, which must be finite; the thruster's input
        disturbance adds to the modulator's input). The controllers are the same.
    pwpf : :class:`gpcpid.control.pwpf.PwpfSettings` or per-run sequence (one ``substeps``
        for the whole batch); default ``PwpfSettings()``. Only with ``thruster="pwpf"``.
    reference_model : :class:`gpcpid.control.reference_model.ReferenceModel`, False or None
        The autopilot's reference model (the controllers see its trajectory, the metrics the
        raw reference). ``None`` (default): the model of each design given as ``controllers``
        (``AutopilotDesign.reference_model``), none for plain PIDs; ``False``: none.
    kernel : {"auto", "scalar"}
        Which numba kernel runs the loop (the same equations, :mod:`gpcpid.sim.step`).
        ``"auto"`` (default): the scalar kernel (:mod:`gpcpid.sim.kernel`, threads over the
        runs of a large batch) with traces, the SIMD lane kernel (:mod:`gpcpid.sim.lanes`)
        without, whatever the batch's size, so that a run's metrics never depend on its
        batch. ``"scalar"``: the scalar kernel's loop, one run after the other on the calling
        thread, with or without traces: the numbers of the same runs with ``record=True``,
        bit for bit (equal to ``"auto"``'s without traces to rounding: FMA contraction
        differs between scalar and packed code, docs/performance.md); about a quarter of the
        lane kernel's throughput on two cores, and nothing to compile on a cold start beyond
        the traced runs' loop (what a command running a few batches without traces next to
        traced runs uses: ``gpcpid compare``).
    """
    if kernel not in KERNELS:
        raise InputError("kernel", f"must be one of {list(KERNELS)}", kernel)
    plants, ctls, sss, rms, nv, seeds = _runs(plant, controllers, reference_model, noise_var,
                                              seed)
    n = len(plants)
    Ts = _common_ts(ctls, sss)
    nk = _n_samples(duration, Ts, n, record)
    pw_set = pwpf_settings(thruster, pwpf, n)
    bound = check_positive("divergence_bound", divergence_bound)
    if not isinstance(limits, bool):
        raise InputError("limits", "must be true or false", limits)
    opts = metric_options or MetricOptions()
    ref_obj = parse_reference(reference)
    dist = disturbances or Disturbances()
    if not isinstance(dist, Disturbances):
        raise InputError("disturbances", "must be a Disturbances object", type(dist).__name__)

    t = np.arange(nk) * Ts
    with np.errstate(all="ignore"):
        ref = np.ascontiguousarray(ref_obj.sample(t), dtype=float)
    if not np.all(np.isfinite(ref)):  # e.g. ramp:1e308 overflows: an input error, not a run
        k = int(np.argmin(np.isfinite(ref)))
        raise InputError("reference", f"every sample must be a finite number (sample {k}, "
                         f"t = {t[k]:g} s, is {ref[k]})", ref_obj.spec)
    inp = dist.sample(t)
    batch, eff = pack_batch(plants, ctls, sss, rms, Ts=Ts, ref=ref, inputs=inp, noise_var=nv,
                            seeds=seeds, limits=limits, bound=bound, options=opts, x0=x0,
                            pwpf=pw_set, record=record)
    # without traces: the lane kernel (it hands what it does not implement to the scalar
    # kernel), unless the scalar one is asked for; with traces: the scalar kernel.
    # docs/performance.md
    if record or kernel == "scalar":
        scalar.run(batch, serial=kernel == "scalar")
    else:
        lanes.run(batch)
    acc = batch.acc
    met = finalize(acc, Ts=Ts, options=opts, n_samples=nk)
    return SimulationResult(t=t, traces=batch.traces if record else None, inputs=inp,
                            metrics=met, Ts=float(Ts), plants=tuple(plants),
                            controllers=tuple(eff), noise_var=nv,
                            seed=np.array(seeds, dtype=np.uint64), reference=ref_obj,
                            disturbances=dist, limits=limits,
                            integrators=acc[:, [ACC.index("int_fin"), ACC.index("int_thr")]],
                            integrator_max=acc[:, [ACC.index("intmax_fin"),
                                                   ACC.index("intmax_thr")]],
                            thruster=thruster, pwpf=None if pw_set is None else tuple(pw_set),
                            thruster_command=(batch.ctrace if (record and pw_set is not None)
                                              else None),
                            reference_seen=batch.rctl)


def _runs(plant: Any, controllers: Any, reference_model: Any, noise_var: Any, seed: Any
          ) -> tuple[list[RollPlant], list[dict[str, DiscretePid]], list[Any], list[Any],
                     np.ndarray, list[int]]:
    """Per run: plant, PIDs (empty for a state-space controller), state-space controller (or
    None), reference model (or None), noise variance and seed, broadcast to one batch."""
    plants = list(plant) if isinstance(plant, (list, tuple)) else [plant]
    if not plants:
        raise InputError("plant", "need at least one plant")
    for p in plants:
        if not isinstance(p, RollPlant):
            raise InputError("plant", "must be a RollPlant", type(p).__name__)
    ctl_list = (list(controllers) if isinstance(controllers, (list, tuple))
                else [controllers])
    sss = [as_statespace(c) for c in ctl_list]  # state-space controllers (None: PIDs)
    ctls = [resolve_controllers(c) if ss is None else {} for c, ss in zip(ctl_list, sss,
                                                                          strict=True)]
    rms = reference_models(reference_model, ctl_list)
    n = max(len(plants), len(ctls),
            len(noise_var) if isinstance(noise_var, (list, tuple, np.ndarray)) else 1,
            len(seed) if isinstance(seed, (list, tuple, np.ndarray)) else 1)
    plants = broadcast("plant", plants, n)
    ctls = broadcast("controllers", ctls, n)
    sss = broadcast("controllers", sss, n)
    rms = broadcast("reference_model", rms, n)
    nv = np.array([check_nonneg("noise_var", v) for v in broadcast("noise_var", noise_var, n)])
    seeds = [check_seed(s) for s in broadcast("seed", seed, n)]
    return plants, ctls, sss, rms, nv, seeds


def _common_ts(ctls: list[dict[str, DiscretePid]], sss: list[Any]) -> float:
    Ts_set = {pid.Ts for c in ctls for pid in c.values()} | {float(ss.Ts) for ss in sss
                                                              if ss is not None}
    if len(Ts_set) != 1:
        raise InputError("controllers", "all controllers must share one Ts", sorted(Ts_set))
    return Ts_set.pop()


def _n_samples(duration: float, Ts: float, n: int, record: bool) -> int:
    """Samples ``k = 0 .. floor(duration / Ts)``, within the limits of a run and its traces."""
    duration = check_positive("duration", duration)
    if duration < Ts:
        raise InputError("duration", f"must be >= Ts ({Ts})", duration)
    nk = math.floor(duration / Ts + 1e-9) + 1
    if nk > 100_000_000:
        raise InputError("duration", "too many samples (limit 1e8)", duration)
    if record and n * nk * NSIG * 8 > _MAX_TRACE_BYTES:
        raise InputError("duration", f"traces of {n} run(s) x {nk} samples exceed "
                         f"{_MAX_TRACE_BYTES // 2**30} GiB; shorten the run or use "
                         "record=False (metrics stream without traces)", duration)
    return nk
