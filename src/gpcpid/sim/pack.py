"""Packing a simulation for the kernels: the controllers per run (PIDs with their effective
limits, state-space blocks), seeds, reference models and on/off-valve arrays, gathered into
one :class:`gpcpid.sim.layout.KernelBatch` by :func:`pack_batch`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import measurement_filter_coefficients, shared_filter_tf
from gpcpid.control.pid import P_LEN, DiscretePid
from gpcpid.control.pwpf import PW_LEN, THRUSTER_MODELS, PwpfSettings
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.control.statespace import ChannelLimits, StateSpaceController
from gpcpid.control.statespace import pack as pack_statespace
from gpcpid.errors import InputError, check_int_range
from gpcpid.plant.roll import CHANNELS, RollPlant
from gpcpid.sim.discretize import discretize_plants
from gpcpid.sim.layout import ACC, IX_MEAS, MF_COLS, NSIG, NX, KernelBatch
from gpcpid.sim.metrics import MetricOptions
from gpcpid.sim.rng import seed_to_state, zig
from gpcpid.sim.subgrid import thruster_subgrid

__all__ = [
    "as_statespace",
    "broadcast",
    "check_seed",
    "controller_reference",
    "effective_pid",
    "filter_tf_of",
    "no_filter",
    "no_pwpf",
    "pack_batch",
    "pwpf_settings",
    "reference_models",
    "resolve_controllers",
]


def resolve_controllers(controllers: Any) -> dict[str, DiscretePid]:
    """``{"fin": DiscretePid, "thruster": DiscretePid}`` (either may be missing) from a mapping
    of DiscretePid or from an ``AutopilotDesign`` (its channels' ``pid()``)."""
    chans = getattr(controllers, "channels", None)
    if chans is not None and not isinstance(controllers, Mapping):
        pids = getattr(controllers, "pids", None)
        controllers = pids() if callable(pids) else {ch: cd.pid() for ch, cd in chans.items()}
    if not isinstance(controllers, Mapping) or not controllers:
        raise InputError("controllers", "must map 'fin'/'thruster' to DiscretePid (or be a "
                         "design)", type(controllers).__name__)
    out = {}
    for ch, pid in controllers.items():
        if ch not in CHANNELS:
            raise InputError("controllers", f"keys must be among {list(CHANNELS)}", ch)
        if not isinstance(pid, DiscretePid):
            raise InputError(f"controllers.{ch}", "must be a DiscretePid",
                             type(pid).__name__)
        out[ch] = pid
    if len(out) == 2:
        prim = [ch for ch, pid in out.items() if pid.overflow > 0]
        if len(prim) == 2:
            raise InputError("controllers", "only one channel of a pair may have overflow > 0 "
                             "(the one that holds the shared integral)")
        if prim:
            other = "thruster" if prim[0] == "fin" else "fin"
            if out[other].gains.ki != 0.0:
                raise InputError(f"controllers.{other}.ki", "must be 0 when the "
                                 f"{prim[0]} holds the pair's shared integral (overflow > 0)",
                                 out[other].gains.ki)
    return out


def effective_pid(pid: DiscretePid, plant: RollPlant, ch: str, limits: bool) -> DiscretePid:
    """The PID the kernel runs on channel ``ch``: its limits intersected with the actuator's
    (``limits``), or no saturation and no rate limit at all (``limits=False``)."""
    if not limits:
        return pid.replace(u_min=-math.inf, u_max=math.inf, rate_limit=math.inf)
    lim = plant.actuator(ch).limit
    return pid.replace(u_min=max(pid.u_min, -lim), u_max=min(pid.u_max, lim))


def broadcast(name: str, val: Any, n: int) -> list[Any]:
    """``val`` as one entry per run (a scalar or a length-1 sequence repeated)."""
    if isinstance(val, (list, tuple, np.ndarray)):
        vals = list(val)
        if len(vals) == 1:
            return vals * n
        if len(vals) != n:
            raise InputError(name, f"must be a scalar or have one entry per run ({n})",
                             len(vals))
        return vals
    return [val] * n


def as_statespace(c: Any) -> Any:
    """The :class:`gpcpid.control.statespace.StateSpaceController` of a controller entry
    (itself, or what its ``state_space_controller()`` returns), None for PIDs."""
    if isinstance(c, StateSpaceController):
        return c
    f = getattr(c, "state_space_controller", None)
    if callable(f):
        ss = f()
        if not isinstance(ss, StateSpaceController):
            raise InputError("controllers", "state_space_controller() must return a "
                             "StateSpaceController", type(ss).__name__)
        return ss
    return None


def pwpf_settings(thruster: str, pwpf: Any, n: int) -> list[Any] | None:
    """Per-run modulator settings for ``thruster="pwpf"`` (None for the continuous valve)."""
    if thruster not in THRUSTER_MODELS:
        raise InputError("thruster", f"must be one of {list(THRUSTER_MODELS)}", thruster)
    if thruster == "continuous":
        if pwpf is not None:
            raise InputError("pwpf", "modulator settings need thruster='pwpf'")
        return None
    sets = broadcast("pwpf", PwpfSettings() if pwpf is None else pwpf, n)
    for s in sets:
        if not isinstance(s, PwpfSettings):
            raise InputError("pwpf", "must be PwpfSettings (or one per run)", type(s).__name__)
    if len({s.substeps for s in sets}) != 1:
        raise InputError("pwpf.substeps", "must be the same for every run of a batch")
    return sets


def reference_models(spec: Any, ctl_list: list[Any]) -> list[Any]:
    """One reference model (or None) per controller entry."""
    if spec is False:
        return [None] * len(ctl_list)
    if spec is None:
        out = []
        for c in ctl_list:
            rm = getattr(c, "reference_model", None)
            out.append(rm if isinstance(rm, ReferenceModel) else None)
        return out
    if isinstance(spec, ReferenceModel):
        return [spec] * len(ctl_list)
    raise InputError("reference_model", "must be a ReferenceModel, False or None",
                     type(spec).__name__)


def controller_reference(rms: list[Any], ref: np.ndarray, Ts: float, xinit: np.ndarray
                         ) -> np.ndarray:
    """``(1, nk)`` or ``(n, nk)``: what the controllers see (the reference model's trajectory
    from rest at the initial sensor reading, or the reference itself)."""
    if all(rm is None for rm in rms):
        return ref[None, :]
    start = xinit[:, IX_MEAS]
    keys = {(id(rm), float(s)) for rm, s in zip(rms, start, strict=True)}
    if len(keys) == 1:
        rm = rms[0]
        return (ref if rm is None else rm.shape(ref, Ts, float(start[0])))[None, :]
    out = np.empty((len(rms), ref.size))
    memo: dict[tuple[int, float], np.ndarray] = {}
    for i, (rm, s0) in enumerate(zip(rms, start, strict=True)):
        key = (id(rm), float(s0))
        if key not in memo:
            memo[key] = ref if rm is None else rm.shape(ref, Ts, float(s0))
        out[i] = memo[key]
    return out


def check_seed(s: Any) -> int:
    """A run's noise seed: an integer in ``[0, 2**64)``."""
    if isinstance(s, (np.integer,)):
        s = int(s)
    return check_int_range("seed", s, 0, 2**64 - 1)


def no_pwpf() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``pwp, G, dsub, ctrace`` arrays of a continuous-valve batch."""
    return (np.zeros((1, PW_LEN)), np.zeros((1, 1, NX)), np.zeros(1, dtype=np.int64),
            np.zeros((1, 1)))


def no_filter() -> np.ndarray:
    """The ``mf`` array of a batch in which no run has a measurement filter."""
    return np.zeros((1, MF_COLS))


def filter_tf_of(pids: Mapping[str, DiscretePid]) -> float:
    """The measurement filter's ``Tf`` [s] of one loop's PIDs (their ``gains.filter_tf``; 0:
    none, also for no PID): one sensor, one filter, so the channels must agree."""
    return shared_filter_tf(pid.gains.filter_tf for pid in pids.values())


def _pack_filters(ctls: list[dict[str, DiscretePid]]) -> np.ndarray:
    """``mf`` (:class:`KernelBatch`): per run the flag and the filter's coefficients at the
    PIDs' sample time, or :func:`no_filter` when no run has a filter."""
    n = len(ctls)
    memo: dict[int, np.ndarray | None] = {}
    rows: list[np.ndarray | None] = []
    for i in range(n):
        key = id(ctls[i])
        if key not in memo:
            tf = filter_tf_of(ctls[i])
            if tf > 0.0:
                Ts = next(iter(ctls[i].values())).Ts
                memo[key] = np.concatenate([[1.0], measurement_filter_coefficients(tf, Ts)])
            else:
                memo[key] = None
        rows.append(memo[key])
    if all(r is None for r in rows):
        return no_filter()
    mf = np.zeros((n, MF_COLS))
    for i, r in enumerate(rows):
        if r is not None:
            mf[i] = r
    return mf


def pack_batch(plants: list[RollPlant], ctls: list[dict[str, DiscretePid]], sss: list[Any],
               rms: list[Any], *, Ts: float, ref: np.ndarray, inputs: np.ndarray,
               noise_var: np.ndarray, seeds: list[int], limits: bool, bound: float,
               options: MetricOptions, x0: Any, pwpf: list[Any] | None, record: bool
               ) -> tuple[KernelBatch, list[dict[str, Any]]]:
    """Pack one (validated) batch of ``n`` runs for the kernels: per run its plant, its PIDs
    ``ctls[i]`` or state-space controller ``sss[i]`` (then ``ctls[i]`` is empty), its
    reference model ``rms[i]`` (or None), noise variance and seed; the batch's reference
    ``ref`` and disturbance inputs ``inputs`` (``(nk, 3)``) at the samples, the metric
    options, the initial state ``x0`` (None: zeros), the modulator settings ``pwpf`` (None:
    continuous valve) and whether to ``record`` traces.

    Returns the batch (accumulators and traces allocated) and, per run, the controllers the
    kernel runs (``effective_pid`` per channel, or the state-space controller's limits)."""
    n = len(plants)
    nk = ref.shape[0]
    W, dint = discretize_plants(plants, Ts)
    eff, pidp, active, ssk, ssm = _pack_controllers(plants, ctls, sss, limits)
    xinit = np.zeros((n, NX))
    if x0 is not None:
        x0a = np.asarray(x0, dtype=float)
        if x0a.shape not in ((NX,), (n, NX)) or not np.all(np.isfinite(x0a)):
            raise InputError("x0", f"must be finite, shape ({NX},) or ({n}, {NX})",
                             list(x0a.shape))
        xinit[:] = x0a
    sigma = np.sqrt(noise_var)
    kseed = np.zeros(n, dtype=np.uint64)
    memo: dict[int, np.uint64] = {}
    for i in range(n):
        if sigma[i] > 0:
            s = seeds[i]
            if s not in memo:
                memo[s] = seed_to_state(s)
            kseed[i] = memo[s]
    k_ss0, k_v0, k_v1 = options.windows(nk, Ts)
    cfg = np.array([Ts, bound, ref[-1], options.rise_low, options.rise_high,
                    options.settling_band, k_ss0, k_v0, k_v1], dtype=float)
    acc = np.zeros((n, len(ACC)))
    traces = np.empty((n, nk, NSIG)) if record else np.zeros((0, 0, NSIG))
    zx, zr = zig()
    if pwpf is not None:  # on/off valve: modulator parameters and sub-grid taps
        pmemo: dict[tuple[int, float], np.ndarray] = {}
        pwp = np.empty((n, PW_LEN))
        for i in range(n):
            key = (id(pwpf[i]), plants[i].thruster.limit)
            if key not in pmemo:
                pmemo[key] = pwpf[i].params(Ts, plants[i].thruster.limit)
            pwp[i] = pmemo[key]
        G, dsub = thruster_subgrid(plants, Ts, pwpf[0].substeps)
        ctr = np.empty((n, nk)) if record else np.zeros((1, 1))
    else:
        pwp, G, dsub, ctr = no_pwpf()
    rctl = controller_reference(rms, ref, Ts, xinit)
    mf = _pack_filters(ctls)
    batch = KernelBatch(
        W=W, dint=dint, pidp=pidp, active=active, x0=xinit, ref=ref,
        dfin=np.ascontiguousarray(inputs[:, 0]), dthr=np.ascontiguousarray(inputs[:, 1]),
        mdis=np.ascontiguousarray(inputs[:, 2]), sigma=sigma, seed=kseed, zx=zx, zr=zr,
        cfg=cfg, record=record, traces=traces, acc=acc, pwp=pwp, G=G, dsub=dsub, ctrace=ctr,
        rctl=rctl, mf=mf,
        # state-space controllers: the scalar kernel's optional arrays (None: PIDs only)
        ssk=ssk if ssm else None, ssm=np.ascontiguousarray(np.array(ssm)) if ssm else None)
    return batch, eff


def _pack_controllers(plants: list[RollPlant], ctls: list[dict[str, DiscretePid]],
                      sss: list[Any], limits: bool
                      ) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray, np.ndarray,
                                 list[np.ndarray]]:
    """Per run: the effective controllers, PID parameters ``(n, 2, P_LEN)``, active channels
    ``(n, 2)``, state-space block index ``(n,)`` (-1: PIDs) and the packed blocks."""
    n = len(plants)
    eff: list[dict[str, Any]] = []
    pidp = np.zeros((n, 2, P_LEN))
    active = np.zeros((n, 2), dtype=np.bool_)
    # the effective controllers depend on the plant only through its actuator limits
    cache: dict[tuple[int, float, float], tuple[dict[str, DiscretePid], np.ndarray,
                                                np.ndarray]] = {}
    ssk = np.full(n, -1, dtype=np.int64)
    ssm: list[np.ndarray] = []
    sscache: dict[tuple[int, float, float], tuple[dict[str, Any], int]] = {}
    for i in range(n):
        if sss[i] is not None:  # state-space controller: a packed block, kernel index ssk[i]
            skey = (id(sss[i]), plants[i].fin.limit, plants[i].thruster.limit)
            if skey not in sscache:
                lo, hi = sss[i].limits_for(plants[i], limits)
                ssm.append(pack_statespace(sss[i], lo, hi))
                sscache[skey] = ({ch: ChannelLimits(float(lo[j]), float(hi[j]))
                                  for j, ch in enumerate(CHANNELS) if ch in sss[i].channels},
                                 len(ssm) - 1)
            e_ss, ssk[i] = sscache[skey]
            eff.append(e_ss)
            active[i] = [ch in sss[i].channels for ch in CHANNELS]
            continue
        key = (id(ctls[i]), plants[i].fin.limit, plants[i].thruster.limit)
        hit = cache.get(key)
        if hit is None:
            e = {ch: effective_pid(pid, plants[i], ch, limits) for ch, pid in ctls[i].items()}
            prm = np.zeros((2, P_LEN))
            act = np.zeros(2, dtype=np.bool_)
            for j, ch in enumerate(CHANNELS):
                if ch in e:  # an unused actuator keeps zero parameters and a zero command
                    prm[j] = e[ch].params()
                    act[j] = True
            hit = cache[key] = (e, prm, act)
        eff.append(hit[0])
        pidp[i] = hit[1]
        active[i] = hit[2]
    return eff, pidp, active, ssk, ssm
