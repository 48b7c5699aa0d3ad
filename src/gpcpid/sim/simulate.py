"""Exact, batched closed-loop simulation of the sampled-data MISO roll loop.

One rigid body driven by the fin servo and the thruster valve (each second order with its own
transport delay), read by a second-order sensor; one discrete PID per actuator in use, both on
the same error ``e = r - y_m``, each with its own state, limits and anti-windup. The plant is
discretised exactly under zero-order hold with the per-input fractional-delay split of
:func:`gpcpid.lti.zoh.zoh_input_delays`, so the samples are exact for any delay; no ODE
solver is involved. The loop itself runs in the numba kernel :mod:`gpcpid.sim.kernel` (the one
implementation of its equations, used for single runs and batches alike).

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

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import gpcpid.sim.kernel as kern
import gpcpid.sim.lanes as _lanes
from gpcpid.control.pid import P_LEN, DiscretePid
from gpcpid.errors import InputError, check_int_range, check_nonneg, check_positive
from gpcpid.lti.zoh import split_delay
from gpcpid.plant.roll import CHANNELS, RollPlant
from gpcpid.sim.metrics import MetricOptions, Metrics, _finalize
from gpcpid.sim.signals import Disturbances, Reference, parse_reference

__all__ = [
    "SIGNALS",
    "SimulationResult",
    "discretize_plants",
    "perturb",
    "resolve_controllers",
    "simulate",
]

SIGNALS = kern.SIGNALS

# sparsity the kernel relies on (structure of RollPlant.state_space): W[j, q] may be non-zero
# only where _PATTERN[j, q]; the rest is zero in exact arithmetic and is checked numerically
_PATTERN = np.zeros((kern.NZ, kern.NX), dtype=bool)
for _q in (0, 1):
    _PATTERN[[0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12], _q] = True
for _q in (2, 3):
    _PATTERN[[2, 3, 8, 9], _q] = True
for _q in (4, 5):
    _PATTERN[[4, 5, 10, 11], _q] = True
for _q in (6, 7):
    _PATTERN[:, _q] = True


def perturb(plant: RollPlant, **changes: float) -> RollPlant:
    """A copy of ``plant`` with parameters changed. Keys: ``A1, A2, KA3``, ``fin_w, fin_eta,
    fin_delay, fin_limit``, ``thruster_w, thruster_eta, thruster_delay, thruster_limit``,
    ``sensor_k, sensor_wn, sensor_xi``.

    >>> from gpcpid.plant import condition
    >>> perturb(condition("high"), A1=0.026, fin_delay=0.015).fin.delay
    0.015
    """
    top: dict[str, Any] = {}
    sub: dict[str, dict[str, float]] = {"fin": {}, "thruster": {}, "sensor": {}}
    for key, val in changes.items():
        if key in ("A1", "A2", "KA3"):
            top[key] = float(val)
            continue
        part, _, name = key.partition("_")
        allowed = {"fin": ("w", "eta", "delay", "limit"), "thruster": ("w", "eta", "delay",
                                                                      "limit"),
                   "sensor": ("k", "wn", "xi")}
        if part not in allowed or name not in allowed[part]:
            raise InputError(key, "unknown plant parameter; allowed: A1, A2, KA3, "
                             "fin_/thruster_{w,eta,delay,limit}, sensor_{k,wn,xi}")
        sub[part][name] = float(val)
    for part, ch in sub.items():
        if ch:
            top[part] = dataclasses.replace(getattr(plant, part), **ch)
    return plant.replace(**top) if top else plant


def discretize_plants(plants: Sequence[RollPlant], Ts: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of many plants at once, packed for the kernel.

    Returns ``W`` (``(n, NZ, NX)``, see :mod:`gpcpid.sim.kernel`) and the integer delays ``d``
    (``(n, 2)``, fin and thruster). The equations are those of
    :func:`gpcpid.lti.zoh.zoh_input_delays` (``Phi = e^{AT}``; per delayed input
    ``L = dT + eps``: ``Gamma0 = int_0^{T-eps} e^{As} ds B``,
    ``Gamma1 = e^{A(T-eps)} int_0^{eps} e^{As} ds B``), evaluated for the whole batch at once
    by :func:`gpcpid.sim.kernel.expm_batch` (one ``11 x 11`` block exponential per plant, plus two
    per input with a fractional delay; the Al-Mohy-Higham scaling-and-squaring Padé algorithm
    of ``scipy.linalg.expm``, compiled and parallel: the per-plant function costs ~0.7 ms and
    scipy's OpenBLAS threads crawl on tiny matrices when the machine is busy). Agreement with
    ``zoh_input_delays`` (to ~1e-14) is a test. Each plant's result depends on that plant
    only, so it is the same whatever the batch.
    """
    Ts = check_positive("Ts", Ts)
    plants = list(plants)
    uniq: dict[RollPlant, int] = {}
    inv = np.empty(len(plants), dtype=np.int64)
    for i, p in enumerate(plants):
        inv[i] = uniq.setdefault(p, len(uniq))
    up = list(uniq)
    nu = len(up)
    A = np.empty((nu, kern.NX, kern.NX))
    B = np.empty((nu, kern.NX, 3))
    dint = np.empty((nu, 2), dtype=np.int64)
    eps = np.empty((nu, 2))
    splits: dict[float, tuple[int, float]] = {}
    for j, p in enumerate(up):
        a, b, c, _ = p.state_space()
        if (a.shape != (kern.NX, kern.NX) or c[0, kern.IX_MEAS] != 1.0
                or c[1, kern.IX_ROLL] != 1.0):
            raise InputError("plant", "simulator needs the 8-state RollPlant.state_space layout")
        A[j], B[j] = a, b
        dl = p.input_delays
        if dl[2] != 0.0:
            raise InputError("plant", "the disturbance moment cannot have a delay", dl[2])
        for ch in range(2):
            sp = splits.get(dl[ch])
            if sp is None:
                sp = splits[dl[ch]] = split_delay(dl[ch], Ts)
            dint[j, ch], eps[j, ch] = sp

    def block_expm(Am: np.ndarray, Bm: np.ndarray, t: np.ndarray) -> tuple[np.ndarray,
                                                                           np.ndarray]:
        n, m = Am.shape[1], Bm.shape[2]
        M = np.zeros((Am.shape[0], n + m, n + m))
        M[:, :n, :n] = Am
        M[:, :n, n:] = Bm
        Mt = M * t[:, None, None]
        E = kern.expm_serial(Mt) if Mt.shape[0] < 16 else kern.expm_batch(Mt)
        return E[:, :n, :n], E[:, :n, n:]

    Phi, Gfull = block_expm(A, B, np.full(nu, Ts))
    G0 = Gfull.copy()
    G1 = np.zeros_like(G0)
    for ch in range(2):
        frac = np.nonzero(eps[:, ch] > 0)[0]
        if frac.size:
            Bi = B[frac][:, :, ch:ch + 1]
            e = eps[frac, ch]
            Ptm, g0 = block_expm(A[frac], Bi, Ts - e)
            _, ge = block_expm(A[frac], Bi, e)
            G0[frac, :, ch] = g0[:, :, 0]
            G1[frac, :, ch] = (Ptm @ ge)[:, :, 0]
    W = np.empty((nu, kern.NZ, kern.NX))
    W[:, :kern.NX, :] = np.transpose(Phi, (0, 2, 1))
    W[:, kern.NX + 0] = G0[:, :, 0]
    W[:, kern.NX + 1] = G1[:, :, 0]
    W[:, kern.NX + 2] = G0[:, :, 1]
    W[:, kern.NX + 3] = G1[:, :, 1]
    W[:, kern.NX + 4] = G0[:, :, 2]
    off = W[:, ~_PATTERN]
    scale = np.max(np.abs(W), axis=(1, 2))
    if np.any(np.abs(off) > 1e-14 * scale[:, None]):  # pragma: no cover - structural
        raise RuntimeError("discretised plant lost its block structure")
    W[:, ~_PATTERN] = 0.0
    return W[inv], dint[inv]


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


def _effective_pid(pid: DiscretePid, plant: RollPlant, ch: str, limits: bool) -> DiscretePid:
    if not limits:
        return pid.replace(u_min=-math.inf, u_max=math.inf, rate_limit=math.inf)
    lim = plant.actuator(ch).limit
    return pid.replace(u_min=max(pid.u_min, -lim), u_max=min(pid.u_max, lim))


def _broadcast(name: str, val: Any, n: int) -> list[Any]:
    if isinstance(val, (list, tuple, np.ndarray)):
        vals = list(val)
        if len(vals) == 1:
            return vals * n
        if len(vals) != n:
            raise InputError(name, f"must be a scalar or have one entry per run ({n})",
                             len(vals))
        return vals
    return [val] * n


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Immutable result of :func:`simulate` (arrays are read-only).

    Attributes
    ----------
    t : (time,) sample times [s]
    traces : (batch, time, signal) or None
        Signals :data:`SIGNALS` at the samples: ``reference, roll, roll_rate, roll_measured``
        (sensor reading + noise, what the controllers see), ``u_fin, u_thruster`` (commands
        after saturation, what the actuators receive before any input disturbance),
        ``act_fin, act_thruster`` (actuator outputs delta_a and F). ``None`` unless recorded.
        After a divergence the remaining samples are NaN (and ``metrics.diverged`` is True).
    inputs : (time, 3) the disturbance inputs ``d_fin, d_thruster, m_dis`` at the samples
    metrics : :class:`gpcpid.sim.metrics.Metrics`, one entry per run
    integrators : (batch, 2) the PID integrator states (fin, thruster) after the last sample
    integrator_max : (batch, 2) the largest magnitude each integrator reached
    thruster : ``"continuous"`` or ``"pwpf"`` (on/off valve; ``u_thruster`` is then the valve
        command applied at each sample, ``-limit``, 0 or ``+limit``)
    pwpf : the modulator settings of each run (``thruster="pwpf"``), else None
    thruster_command : (batch, time) or None
        With the on/off valve and ``record``: the autopilot's thruster command at the samples
        (what the continuous valve would receive; the modulator's input before the input
        disturbance).
    """

    t: np.ndarray
    traces: np.ndarray | None
    inputs: np.ndarray
    metrics: Metrics
    Ts: float
    plants: tuple[RollPlant, ...]
    controllers: tuple[dict[str, DiscretePid], ...]
    noise_var: np.ndarray
    seed: np.ndarray
    reference: Reference
    disturbances: Disturbances
    limits: bool = True
    integrators: np.ndarray | None = None
    integrator_max: np.ndarray | None = None
    signals: tuple[str, ...] = SIGNALS
    thruster: str = "continuous"
    pwpf: tuple[Any, ...] | None = None
    thruster_command: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("t", "traces", "inputs", "noise_var", "seed", "integrators",
                     "integrator_max", "thruster_command"):
            a = getattr(self, name)
            if a is not None:
                a.setflags(write=False)

    @property
    def batch(self) -> int:
        return len(self.plants)

    @property
    def diverged(self) -> np.ndarray:
        return self.metrics.diverged

    def signal(self, name: str) -> np.ndarray:
        """``(batch, time)`` view of one recorded signal."""
        if self.traces is None:
            raise InputError("record", "traces were not recorded (simulate(..., record=True))")
        if name not in self.signals:
            raise InputError("signal", f"must be one of {list(self.signals)}", name)
        return self.traces[:, :, self.signals.index(name)]

    def to_dataframe(self, run: int | None = 0):
        """One run's trace as a pandas DataFrame (``run=None``: all runs, long format with a
        ``run`` column). See :func:`gpcpid.files.tables.to_dataframe`."""
        from gpcpid.files.tables import to_dataframe

        return to_dataframe(self, run)

    def to_csv(self, path: Any, run: int | None = 0) -> None:
        from gpcpid.files.tables import to_csv

        to_csv(self, path, run)

    def plot(self, run: int = 0, path: Any = None, **kw: Any):
        """Roll, reference and commands of one run (matplotlib; see :mod:`gpcpid.plotting`)."""
        from gpcpid.plotting import plot_result

        return plot_result(self, run=run, path=path, **kw)


def simulate(plant: RollPlant | Sequence[RollPlant], controllers: Any, *,
             duration: float = 200.0, reference: Any = "step:20",
             disturbances: Disturbances | None = None,
             noise_var: float | Sequence[float] = 0.0, seed: int | Sequence[int] = 0,
             limits: bool = True, record: bool = True,
             metric_options: MetricOptions | None = None,
             divergence_bound: float = 1e4, x0: Any = None, thruster: str = "continuous",
             pwpf: Any = None, reference_model: Any = None) -> SimulationResult:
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
    """
    plants = list(plant) if isinstance(plant, (list, tuple)) else [plant]
    if not plants:
        raise InputError("plant", "need at least one plant")
    for p in plants:
        if not isinstance(p, RollPlant):
            raise InputError("plant", "must be a RollPlant", type(p).__name__)
    ctl_list = (list(controllers) if isinstance(controllers, (list, tuple))
                else [controllers])
    sss = [_as_statespace(c) for c in ctl_list]  # state-space controllers (None: PIDs)
    ctls = [resolve_controllers(c) if ss is None else {} for c, ss in zip(ctl_list, sss,
                                                                          strict=True)]
    rms = _reference_models(reference_model, ctl_list)
    n = max(len(plants), len(ctls),
            len(noise_var) if isinstance(noise_var, (list, tuple, np.ndarray)) else 1,
            len(seed) if isinstance(seed, (list, tuple, np.ndarray)) else 1)
    plants = _broadcast("plant", plants, n)
    ctls = _broadcast("controllers", ctls, n)
    sss = _broadcast("controllers", sss, n)
    rms = _broadcast("reference_model", rms, n)
    nv = np.array([check_nonneg("noise_var", v) for v in _broadcast("noise_var", noise_var, n)])
    seeds = [_check_seed(s) for s in _broadcast("seed", seed, n)]
    Ts_set = {pid.Ts for c in ctls for pid in c.values()} | {float(ss.Ts) for ss in sss
                                                              if ss is not None}
    if len(Ts_set) != 1:
        raise InputError("controllers", "all controllers must share one Ts", sorted(Ts_set))
    Ts = Ts_set.pop()
    duration = check_positive("duration", duration)
    if duration < Ts:
        raise InputError("duration", f"must be >= Ts ({Ts})", duration)
    nk = math.floor(duration / Ts + 1e-9) + 1
    if nk > 100_000_000:
        raise InputError("duration", "too many samples (limit 1e8)", duration)
    if record and n * nk * kern.NSIG * 8 > _MAX_TRACE_BYTES:
        raise InputError("duration", f"traces of {n} run(s) x {nk} samples exceed "
                         f"{_MAX_TRACE_BYTES // 2**30} GiB; shorten the run or use "
                         "record=False (metrics stream without traces)", duration)
    pw_set = _pwpf_settings(thruster, pwpf, n)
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
    W, dint = discretize_plants(plants, Ts)

    eff: list[dict[str, DiscretePid]] = []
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
                from gpcpid.control.statespace import ChannelLimits, pack

                lo, hi = sss[i].limits_for(plants[i], limits)
                ssm.append(pack(sss[i], lo, hi))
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
            e = {ch: _effective_pid(pid, plants[i], ch, limits) for ch, pid in ctls[i].items()}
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

    xinit = np.zeros((n, kern.NX))
    if x0 is not None:
        x0a = np.asarray(x0, dtype=float)
        if x0a.shape not in ((kern.NX,), (n, kern.NX)) or not np.all(np.isfinite(x0a)):
            raise InputError("x0", f"must be finite, shape ({kern.NX},) or ({n}, {kern.NX})",
                             list(x0a.shape))
        xinit[:] = x0a
    sigma = np.sqrt(nv)
    kseed = np.zeros(n, dtype=np.uint64)
    memo: dict[int, np.uint64] = {}
    for i in range(n):
        if sigma[i] > 0:
            s = seeds[i]
            if s not in memo:
                memo[s] = kern.seed_to_state(s)
            kseed[i] = memo[s]
    k_ss0, k_v0, k_v1 = opts.windows(nk, Ts)
    cfg = np.array([Ts, bound, ref[-1], opts.rise_low, opts.rise_high, opts.settling_band,
                    k_ss0, k_v0, k_v1], dtype=float)
    acc = np.zeros((n, len(kern.ACC)))
    traces = np.empty((n, nk, kern.NSIG)) if record else np.zeros((0, 0, kern.NSIG))
    zx, zr = _zig()
    extra: tuple[np.ndarray, ...] = ()
    ctr = None
    if pw_set is not None:  # on/off valve: modulator parameters and sub-grid taps
        from gpcpid.control.pwpf import PW_LEN
        from gpcpid.sim.subgrid import thruster_subgrid

        pmemo: dict[tuple[int, float], np.ndarray] = {}
        pwp = np.empty((n, PW_LEN))
        for i in range(n):
            key = (id(pw_set[i]), plants[i].thruster.limit)
            if key not in pmemo:
                pmemo[key] = pw_set[i].params(Ts, plants[i].thruster.limit)
            pwp[i] = pmemo[key]
        G, dsub = thruster_subgrid(plants, Ts, pw_set[0].substeps)
        ctr = np.empty((n, nk)) if record else np.zeros((1, 1))
        extra = (pwp, G, dsub, ctr)
    if not extra:
        extra = kern.no_pwpf()
    rctl = _controller_reference(rms, ref, Ts, xinit)
    # without traces: the lane kernel (it hands what it does not implement to _kernel); with
    # traces: _kernel, one run on this thread (no thread wake-up). See docs/performance.md
    run = _lanes.run_batch if not record else kern.run_serial if n == 1 else kern.run_batch
    ss_args: tuple[np.ndarray, ...] = ()
    if ssm:  # state-space controllers: the kernel's appended arguments (not the lane kernel)
        ss_args = (ssk, np.ascontiguousarray(np.array(ssm)))
        run = kern.run_serial if n == 1 else kern.run_batch
    run(W, dint, pidp, active, xinit, ref, np.ascontiguousarray(inp[:, 0]),
                np.ascontiguousarray(inp[:, 1]), np.ascontiguousarray(inp[:, 2]), sigma, kseed,
                zx, zr, cfg, record, traces, acc, *extra, rctl, *ss_args)
    met = _finalize(acc, Ts=Ts, options=opts, n_samples=nk)
    return SimulationResult(t=t, traces=traces if record else None, inputs=inp, metrics=met,
                            Ts=float(Ts), plants=tuple(plants), controllers=tuple(eff),
                            noise_var=nv, seed=np.array(seeds, dtype=np.uint64),
                            reference=ref_obj, disturbances=dist, limits=limits,
                            integrators=acc[:, [kern.ACC.index("int_fin"),
                                                kern.ACC.index("int_thr")]],
                            integrator_max=acc[:, [kern.ACC.index("intmax_fin"),
                                                   kern.ACC.index("intmax_thr")]],
                            thruster=thruster, pwpf=None if pw_set is None else tuple(pw_set),
                            thruster_command=ctr if (record and ctr is not None) else None)


def _as_statespace(c: Any) -> Any:
    """The :class:`gpcpid.control.statespace.StateSpaceController` of a controller entry
    (itself, or what its ``state_space_controller()`` returns), None for PIDs."""
    from gpcpid.control.statespace import StateSpaceController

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


def _pwpf_settings(thruster: str, pwpf: Any, n: int) -> list[Any] | None:
    """Per-run modulator settings for ``thruster="pwpf"`` (None for the continuous valve)."""
    from gpcpid.control.pwpf import THRUSTER_MODELS, PwpfSettings

    if thruster not in THRUSTER_MODELS:
        raise InputError("thruster", f"must be one of {list(THRUSTER_MODELS)}", thruster)
    if thruster == "continuous":
        if pwpf is not None:
            raise InputError("pwpf", "modulator settings need thruster='pwpf'")
        return None
    sets = _broadcast("pwpf", PwpfSettings() if pwpf is None else pwpf, n)
    for s in sets:
        if not isinstance(s, PwpfSettings):
            raise InputError("pwpf", "must be PwpfSettings (or one per run)", type(s).__name__)
    if len({s.substeps for s in sets}) != 1:
        raise InputError("pwpf.substeps", "must be the same for every run of a batch")
    return sets


def _reference_models(spec: Any, ctl_list: list[Any]) -> list[Any]:
    """One reference model (or None) per controller entry."""
    from gpcpid.control.reference_model import ReferenceModel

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


def _controller_reference(rms: list[Any], ref: np.ndarray, Ts: float, xinit: np.ndarray
                          ) -> np.ndarray:
    """``(1, nk)`` or ``(n, nk)``: what the controllers see (the reference model's trajectory
    from rest at the initial sensor reading, or the reference itself)."""
    if all(rm is None for rm in rms):
        return ref[None, :]
    start = xinit[:, kern.IX_MEAS]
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


def _check_seed(s: Any) -> int:
    if isinstance(s, (np.integer,)):
        s = int(s)
    return check_int_range("seed", s, 0, 2**64 - 1)


_ZIG: tuple[np.ndarray, np.ndarray] | None = None
_MAX_TRACE_BYTES = 4 * 2**30


def _zig() -> tuple[np.ndarray, np.ndarray]:
    global _ZIG
    if _ZIG is None:
        _ZIG = kern.ziggurat_tables()
    return _ZIG
