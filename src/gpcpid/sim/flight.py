"""Flights: the closed roll loop with the plant and the controller changing sample by sample.

:func:`simulate_flight` runs one flight or a batch of flights on the time-varying kernel
:mod:`gpcpid.sim.flight_kernel` (the loop of :func:`gpcpid.sim.simulate.simulate`, same
equations, same noise stream). At each sample ``k`` (``t_k = k Ts``):

* the plant is frozen over ``[t_k, t_k + Ts)`` at the coefficients given for sample ``k``
  and discretised exactly for it (zero-order hold with the fractional input delays,
  :func:`gpcpid.sim.discretize.discretize_matrices`); the actuators, the sensor and the delays
  are those of the whole flight (refused if they change: only ``A1, A2, KA3`` move);
* the PIDs run with the parameters of sample ``k`` (:class:`FlightGains`, e.g. a gain
  schedule interpolated at the scheduling variables of that sample,
  :func:`scheduled_parameters`), their states carried over (bumpless: see
  :mod:`gpcpid.sim.flight_kernel`), on the reference they see and with the feedforward of
  that sample.

The error of the frozen-per-sample plant against the continuously varying one (``A(t)``
continuous, inputs held per sample behind their delays): over a sample the frozen model's
state ``z`` and the exact ``x`` differ by ``e = z - x`` with ``e' = A_k e - (A(t) - A_k) x``.
The actuators do not depend on the flight condition (their error is 0) and ``A(t) - A_k``
is non-zero only in the rate row, so ``e_p' = -A2_k e_p - g``, ``g = dA1(t) delta_a + dKA3(t)
F - dA2(t) p`` and ``e_phi' = e_p``; with ``A2 >= 0`` the body's damping only shrinks it,
``|e_p(t)| <= int_0^t |g|`` (the sensor follows the roll: its error is the roll's, filtered).

* Coefficients taken at ``t_k`` (the sample's left end): ``|dA(t)| <= max|A'| (t - t_k)``,
  per sample ``int |g| <= c1 Ts^2 / 2`` with ``c1 = max|A1'| max|delta_a| + max|KA3'| max|F|
  + max|A2'| max|p|``; after a flight of duration ``T``: ``|e_p| <= c1 T Ts / 2`` and
  ``|e_phi| <= c1 T^2 Ts / 4``: first order in ``Ts`` (and in the rate of change).
* Coefficients taken at the midpoint ``t_k + Ts/2``: the first-order part of ``dA`` is odd
  about the midpoint and cancels to leading order, leaving per sample ``|int g| <= c2 Ts^3``
  with ``c2 = (|A1'| (|delta_a'| + A2 |delta_a|) + |A2'| (|p'| + A2 |p|)) / 12 + (|A1''|
  |delta_a| + |A2''| |p|) / 24`` (maxima over the flight; ``KA3`` terms alike):
  ``|e_p| <= c2 T Ts^2``, ``|e_phi| <= c2 T^2 Ts^2 / 2``: second order.

Both bounds and both orders are tested against an ODE integration (solve_ivp, rtol 1e-10)
of the continuous system with ``A1`` changing by 16 and ``A2`` by 1.6 within half a second
(tests/test_flight_kernel.py; measured at ``Ts = 0.01``: roll error 0.060 deg at the left end,
5.1e-4 deg at the midpoint, halving ``Ts`` halves / quarters them). The midpoint is the
better sampling of a trajectory for the plant; the controller's scheduling variables are
whatever the flight computer measures at ``t_k``.

Cost: the discretisation dominates, one ``11 x 11`` matrix exponential per distinct
``(A1, A2, KA3)`` (two more per actuator with a fractional delay; compiled, ~20-80 us each,
parallel over a batch). Measured on a busy 2-core machine: a 100-s flight at ``Ts = 0.01``
(10 001 distinct plants) 0.65-0.8 s, almost all of it the discretisation; a piecewise-constant
trajectory (100 distinct conditions) 0.07 s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import check_filter_tf
from gpcpid.control.pid import ANTI_WINDUP_MODES, P_LEN, DiscretePid
from gpcpid.control.schedule import SCHEDULE_PARAMS, Schedule, constant_value
from gpcpid.defaults import DEFAULT_REFERENCE
from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.lti.zoh import split_delay
from gpcpid.plant.roll import CHANNELS, RollPlant
from gpcpid.sim.discretize import discretize_matrices
from gpcpid.sim.flight_kernel import fly
from gpcpid.sim.layout import ACC, MF_COLS, NSIG, NX, SIGNALS, WJ, WQ
from gpcpid.sim.metrics import MetricOptions, Metrics, finalize
from gpcpid.sim.pack import as_statespace, broadcast, check_seed, resolve_controllers
from gpcpid.sim.rng import seed_to_state, zig
from gpcpid.sim.signals import Disturbances, parse_reference

__all__ = ["FLIGHT_CHUNK_BYTES", "FlightGains", "FlightResult", "PlantPath", "pid_parameters",
           "scheduled_parameters", "simulate_flight"]

FLIGHT_CHUNK_BYTES = 64 * 2**20
"""The plant coefficients of one kernel call (``flights x samples x NW`` floats) stay under
this many bytes: a batch runs in chunks of flights."""

# DiscretePid.params' layout (gpcpid.control.pid): the entries a flight reads or sets
_KP, _KI, _KD, _TF, _TS, _B, _UMIN, _UMAX, _AW, _TT, _RATE, _DERR, _POST, _OVF = range(P_LEN)


@dataclass(frozen=True, eq=False)
class PlantPath:
    """The plant along one flight or a batch of flights: the actuators, sensor and delays of
    ``base`` with the coefficients ``A1, A2, KA3`` per sample (arrays ``(nk,)`` for one flight
    or ``(n, nk)`` for ``n`` flights; a scalar is constant)."""

    base: RollPlant
    A1: Any
    A2: Any
    KA3: Any

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A1, A2, KA3)`` as ``(n, nk)`` float arrays (checked finite, one shape)."""
        vals = [np.asarray(getattr(self, k), dtype=float) for k in ("A1", "A2", "KA3")]
        shape = np.broadcast_shapes(*(v.shape for v in vals))
        if len(shape) not in (1, 2) or 0 in shape:
            raise InputError("plants", "A1, A2, KA3 must be (samples,) or (flights, samples)",
                             list(shape))
        out = [np.broadcast_to(v, shape).reshape(-1 if len(shape) == 2 else 1, shape[-1])
               for v in vals]
        for name, v in zip(("A1", "A2", "KA3"), out, strict=True):
            if not np.all(np.isfinite(v)):
                raise InputError(f"plants.{name}", "must be finite at every sample")
        if np.any((out[0] == 0.0) & (out[2] == 0.0)):
            raise InputError("plants.A1/KA3", "at least one actuator must have non-zero "
                             "effectiveness at every sample")
        return out[0], out[1], out[2]


@dataclass(frozen=True, eq=False)
class FlightGains:
    """The controllers of a flight, per sample.

    params : ``(nk, 2, P_LEN)`` or ``(n, nk, 2, P_LEN)``: per sample and channel (fin,
        thruster) :meth:`gpcpid.control.pid.DiscretePid.params` (zeros for a channel not in
        use), the PIDs' own limits (the actuators' are applied by :func:`simulate_flight`)
    channels : the channels in use
    Ts : the sample time [s]
    filter : None (no measurement filter) or ``(nk, 5)`` / ``(n, nk, 5)``: the filter's
        coefficients ``(b0, b1, b2, a1, a2)`` per sample
        (:func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`)
    """

    params: np.ndarray
    channels: tuple[str, ...]
    Ts: float
    filter: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.params, dtype=float)
        if p.ndim == 3:
            p = p[None]
        if p.ndim != 4 or p.shape[2:] != (2, P_LEN) or p.shape[1] == 0:
            raise InputError("controllers.params", f"must be (samples, 2, {P_LEN}) or "
                             f"(flights, samples, 2, {P_LEN})", list(np.shape(self.params)))
        object.__setattr__(self, "params", np.ascontiguousarray(p))
        if not self.channels or any(ch not in CHANNELS for ch in self.channels):
            raise InputError("controllers.channels", f"must be among {list(CHANNELS)}",
                             self.channels)
        check_positive("Ts", self.Ts)
        if self.filter is not None:
            f = np.asarray(self.filter, dtype=float)
            if f.ndim == 2:
                f = f[None]
            if f.ndim != 3 or f.shape[2] != MF_COLS - 1 or f.shape[1] != p.shape[1]:
                raise InputError("controllers.filter", "must be (samples, 5) or (flights, "
                                 "samples, 5), the samples of params", list(np.shape(f)))
            object.__setattr__(self, "filter", np.ascontiguousarray(f))

    @property
    def n_samples(self) -> int:
        return int(self.params.shape[1])

    def gain(self, name: str, channel: str) -> np.ndarray:
        """``(n | 1, nk)``: one parameter (``kp, ki, kd, tf, b, post, overflow, u_min, u_max,
        tracking_time, rate_limit``) of one channel per sample."""
        cols = {"kp": _KP, "ki": _KI, "kd": _KD, "tf": _TF, "b": _B, "post": _POST,
                "overflow": _OVF, "u_min": _UMIN, "u_max": _UMAX, "tracking_time": _TT,
                "rate_limit": _RATE}
        if name not in cols:
            raise InputError("gain", f"must be one of {list(cols)}", name)
        if channel not in CHANNELS:
            raise InputError("channel", f"must be one of {list(CHANNELS)}", channel)
        return self.params[:, :, CHANNELS.index(channel), cols[name]]


def _filter_coefficients(tf: np.ndarray, Ts: float) -> np.ndarray:
    """``(..., 5)``: :func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`
    of the time constants ``tf``, the same operations element by element. ``Tf = 0`` (no
    filter at that sample, in a flight whose filter is on elsewhere) gives ``(1, 0, 0, 0,
    0)``, as the scheduled C does: the output is the input plus the states, which flush to 0
    within two samples (``w1 <- w2``, ``w2 <- 0``), so the filter is off from then on."""
    c = 2.0 * tf / Ts
    a0 = 1.0 + c + 0.5 * c * c
    out = np.stack([1.0 / a0, 2.0 / a0, 1.0 / a0, (2.0 - c * c) / a0,
                    (1.0 - c + 0.5 * c * c) / a0], axis=-1)
    off = np.asarray(tf) <= 0.0
    if np.any(off):
        out[off] = (1.0, 0.0, 0.0, 0.0, 0.0)
    return out


def _cells(g: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`gpcpid.control.schedule.cell` for every value of ``v``."""
    n = len(g)
    if n < 2:
        z = np.zeros(v.shape, dtype=np.int64)
        return z, z, np.zeros(v.shape)
    i = np.clip(np.searchsorted(g, v, side="right") - 1, 0, n - 2)
    lo = v <= g[0]
    hi = v >= g[n - 1]
    i = np.where(hi, n - 2, np.where(lo, 0, i))
    with np.errstate(invalid="ignore"):
        t = (v - g[i]) / (g[i + 1] - g[i])
    t = np.where(hi, 1.0, np.where(lo, 0.0, t))
    return i, i + 1, t


def _hold_nan(v: np.ndarray, first: float) -> np.ndarray:
    """``v`` with each NaN replaced by the last valid value before it (``first`` before any)."""
    ok = ~np.isnan(v)
    if np.all(ok):
        return v
    idx = np.where(ok, np.arange(v.size), -1)
    np.maximum.accumulate(idx, out=idx)
    return np.where(idx >= 0, v[np.maximum(idx, 0)], first)


def scheduled_parameters(schedule: Schedule, sx: Any, sy: Any) -> FlightGains:
    """The controllers of ``schedule`` at the scheduling variables ``(sx[k], sy[k])`` of every
    sample (arrays ``(nk,)`` or ``(n, nk)``), vectorised: the operations of
    :meth:`Schedule.values_at` and :meth:`DiscretePid.params` element by element (bit-equal to
    ``schedule.controllers_at(sx[k], sy[k])[ch].params()``, tested), including the hold of a
    NaN scheduling variable at the last valid value (:func:`gpcpid.export.replay.
    replay_schedule`). A schedule whose tables carry ``filter_tf`` gets a measurement filter
    per sample (its coefficients from the interpolated ``Tf``), else ``schedule.filter_tf``."""
    x = np.asarray(sx, dtype=float)
    y = np.asarray(sy, dtype=float)
    if x.shape != y.shape or x.ndim not in (1, 2) or x.size == 0:
        raise InputError("scheduling", "sx and sy must have one shape, (samples,) or "
                         "(flights, samples)", [list(x.shape), list(y.shape)])
    if np.any(np.isinf(x)) or np.any(np.isinf(y)):
        raise InputError("scheduling", "the scheduling variables must be finite (NaN holds "
                         "the last valid value)")
    x2 = np.atleast_2d(x)
    y2 = np.atleast_2d(y)
    x2 = np.stack([_hold_nan(r, float(schedule.x[0])) for r in x2])
    y2 = np.stack([_hold_nan(r, float(schedule.y[0])) for r in y2])
    i, i1, tx = _cells(schedule.x, x2)
    j, j1, ty = _cells(schedule.y, y2)

    def value(tab: np.ndarray) -> np.ndarray:
        const = constant_value(tab)
        if const is not None:
            return np.full(x2.shape, const)
        a = (1.0 - tx) * tab[j, i] + tx * tab[j, i1]
        b = (1.0 - tx) * tab[j1, i] + tx * tab[j1, i1]
        return (1.0 - ty) * a + ty * b

    Ts = float(schedule.Ts)
    params = np.zeros((*x2.shape, 2, P_LEN))
    ftf = None
    for ch in schedule.channels:
        v = {k: value(schedule.tables[ch][k]) for k in SCHEDULE_PARAMS}
        kw = schedule.pid_kwargs(ch)
        p = params[:, :, CHANNELS.index(ch)]
        p[..., _KP], p[..., _KI], p[..., _KD], p[..., _TF] = v["kp"], v["ki"], v["kd"], v["tf"]
        p[..., _TS] = Ts
        p[..., _B] = v["b"]
        p[..., _UMIN], p[..., _UMAX] = float(kw["u_min"]), float(kw["u_max"])
        p[..., _AW] = ANTI_WINDUP_MODES[kw["anti_windup"]]
        p[..., _TT] = _tracking_time(kw["tracking_time"], v["kp"], v["ki"], v["kd"], Ts)
        p[..., _RATE] = float(kw["rate_limit"])
        p[..., _DERR] = 1.0 if kw["derivative_on"] == "error" else 0.0
        p[..., _POST] = v["post"]
        p[..., _OVF] = v["overflow"]
        if "filter_tf" in schedule.tables[ch]:  # a scheduled measurement filter
            f = value(schedule.tables[ch]["filter_tf"])
            if ftf is not None and np.any(f != ftf):
                raise InputError("schedule.filter_tf", "the channels share one measurement "
                                 "filter (one sensor): their filter_tf must agree")
            ftf = f
    if ftf is None:
        ftf = np.full(x2.shape, check_filter_tf(schedule.filter_tf))
    filt = None
    if np.any(ftf > 0.0):  # (a sample with Tf = 0 gets the identity: see _filter_coefficients)
        filt = _filter_coefficients(ftf, Ts)
    return FlightGains(params=params, channels=tuple(schedule.channels), Ts=Ts, filter=filt)


def _tracking_time(tt: float | None, kp: np.ndarray, ki: np.ndarray, kd: np.ndarray,
                   Ts: float) -> np.ndarray:
    """:attr:`DiscretePid.effective_tracking_time` element by element."""
    if tt is not None:
        return np.full(kp.shape, float(tt))
    with np.errstate(divide="ignore", invalid="ignore"):
        Ti = np.abs(kp / ki)
        Td = np.abs(kd / kp)
        Tt = np.where(Td > 0, np.sqrt(Ti * Td), 0.5 * Ti)
    out = np.where(Tt > Ts, Tt, Ts)  # max(Ts, Tt): Ts unless Tt is larger
    return np.where((ki == 0) | (kp == 0), max(Ts, 1.0), out)


def pid_parameters(controllers: Sequence[Any] | Mapping[str, DiscretePid]) -> FlightGains:
    """:class:`FlightGains` of one flight from its controllers per sample (a sequence of
    mappings ``channel -> DiscretePid``, or designs; one mapping: the same at every sample,
    a flight of one sample unless the plants say otherwise: see :func:`simulate_flight`)."""
    seq = [controllers] if isinstance(controllers, Mapping) else list(controllers)
    if not seq:
        raise InputError("controllers", "need the controllers of at least one sample")
    memo: dict[int, tuple[np.ndarray, float]] = {}
    chans: tuple[str, ...] | None = None
    Ts_set: set[float] = set()
    params = np.zeros((len(seq), 2, P_LEN))
    ftf = np.zeros(len(seq))
    for k, c in enumerate(seq):
        key = id(c)
        if key not in memo:
            if as_statespace(c) is not None:
                raise InputError("controllers", "a flight runs PIDs only (no state-space "
                                 "controller: its state has no bumpless transfer here)",
                                 type(c).__name__)
            pids = resolve_controllers(c)
            ch_k = tuple(ch for ch in CHANNELS if ch in pids)
            if chans is None:
                chans = ch_k
            elif ch_k != chans:
                raise InputError("controllers", "the channels in use must be the same at every "
                                 "sample", [list(chans), list(ch_k)])
            row = np.zeros((2, P_LEN))
            tfs = set()
            for ch, pid in pids.items():
                row[CHANNELS.index(ch)] = pid.params()
                Ts_set.add(float(pid.Ts))
                tfs.add(float(pid.gains.filter_tf))
            if len(tfs) != 1:
                raise InputError("filter_tf", "the channels of one loop share one measurement "
                                 "filter (one sensor): give them the same filter_tf",
                                 sorted(tfs))
            memo[key] = (row, tfs.pop())
        params[k], ftf[k] = memo[key]
    if len(Ts_set) != 1:
        raise InputError("controllers", "all controllers must share one Ts", sorted(Ts_set))
    Ts = Ts_set.pop()
    filt = None
    if np.any(ftf > 0):  # (a sample with Tf = 0 gets the identity: see _filter_coefficients)
        filt = _filter_coefficients(ftf, Ts)
    assert chans is not None
    return FlightGains(params=params, channels=chans, Ts=Ts, filter=filt)


@dataclass(frozen=True, eq=False)
class FlightResult:
    """Immutable result of :func:`simulate_flight` (arrays read-only; a leading axis of 1 is
    shared by every flight).

    t : ``(nk,)`` sample times [s]
    traces : ``(n, nk, NSIG)`` (signals :data:`gpcpid.sim.layout.SIGNALS`, as
        :class:`gpcpid.sim.result.SimulationResult`'s) or None unless recorded
    gains : the controllers that ran (:class:`FlightGains`, the actuators' limits applied):
        ``gains.gain("kp", "fin")`` etc. are the gains in use per sample
    A1, A2, KA3 : ``(n | 1, nk)`` the plant's coefficients per sample
    reference, reference_seen : ``(n | 1, nk)`` the reference (metrics) and what the
        controllers saw; feedforward ``(n | 1, nk, 2)`` or None
    inputs : ``(n | 1, nk, 3)`` the input disturbances (fin, thruster) and the moment
    metrics : :class:`gpcpid.sim.metrics.Metrics` of each flight (the whole flight)
    integrators, integrator_max : ``(n, 2)`` the PID integrals after the last sample and the
        largest magnitude they reached
    """

    t: np.ndarray
    traces: np.ndarray | None
    gains: FlightGains
    A1: np.ndarray
    A2: np.ndarray
    KA3: np.ndarray
    reference: np.ndarray
    reference_seen: np.ndarray
    feedforward: np.ndarray | None
    inputs: np.ndarray
    metrics: Metrics
    integrators: np.ndarray
    integrator_max: np.ndarray
    Ts: float
    noise_var: np.ndarray
    seed: np.ndarray
    limits: bool
    signals: tuple[str, ...] = SIGNALS

    def __post_init__(self) -> None:
        for name in ("t", "traces", "A1", "A2", "KA3", "reference", "reference_seen",
                     "feedforward", "inputs", "integrators", "integrator_max", "noise_var",
                     "seed"):
            a = getattr(self, name)
            if a is not None:
                a.setflags(write=False)
        self.gains.params.setflags(write=False)
        if self.gains.filter is not None:
            self.gains.filter.setflags(write=False)

    @property
    def n_flights(self) -> int:
        return int(self.integrators.shape[0])

    def signal(self, name: str) -> np.ndarray:
        """``(n, nk)`` view of one recorded signal."""
        if self.traces is None:
            raise InputError("record", "traces were not recorded (record=True)")
        if name not in self.signals:
            raise InputError("signal", f"must be one of {list(self.signals)}", name)
        return self.traces[:, :, self.signals.index(name)]

    def columns(self, flight: int = 0) -> dict[str, np.ndarray]:
        """One flight's trace as named columns (a ``trace.csv``'s): ``t``, the signals
        (:data:`gpcpid.sim.layout.SIGNALS`), ``reference_seen``, the plant's ``A1, A2, KA3``
        and the gains in use ``{kp, ki, kd, tf, b}_{channel}`` of each channel in use."""
        if not 0 <= flight < self.n_flights:
            raise InputError("flight", f"must be in [0, {self.n_flights})", flight)

        def row(a: np.ndarray) -> np.ndarray:
            return a[0 if a.shape[0] == 1 else flight]

        out = {"t": self.t}
        for name in self.signals:
            out[name] = self.signal(name)[flight]
        out["reference_seen"] = row(self.reference_seen)
        out.update({"A1": row(self.A1), "A2": row(self.A2), "KA3": row(self.KA3)})
        for ch in self.gains.channels:
            for g in ("kp", "ki", "kd", "tf", "b"):
                out[f"{g}_{ch}"] = row(self.gains.gain(g, ch))
        return out


def _flight_plants(plants: Any, Ts: float) -> tuple[RollPlant, Any]:
    """The flight's fixed plant parts and what gives its coefficients: a :class:`PlantPath`
    or ``(nk,)`` packed coefficients of a sequence of RollPlant (one flight)."""
    if isinstance(plants, PlantPath):
        if not isinstance(plants.base, RollPlant):
            raise InputError("plants.base", "must be a RollPlant", type(plants.base).__name__)
        return plants.base, plants
    seq = [plants] if isinstance(plants, RollPlant) else list(plants)
    if not seq or not all(isinstance(p, RollPlant) for p in seq):
        raise InputError("plants", "must be a PlantPath or a sequence of RollPlant (one per "
                         "sample)")
    base = seq[0]
    for p in seq:
        if (p.fin, p.thruster, p.sensor) != (base.fin, base.thruster, base.sensor):
            raise InputError("plants", "the actuators, the sensor and their delays must be the "
                             "same at every sample of a flight (only A1, A2, KA3 change)")
    return base, PlantPath(base, np.array([p.A1 for p in seq]), np.array([p.A2 for p in seq]),
                           np.array([p.KA3 for p in seq]))


def _coefficients(base: RollPlant, A1: np.ndarray, A2: np.ndarray, KA3: np.ndarray, Ts: float
                  ) -> np.ndarray:
    """``(m, nk, NW)`` packed plant coefficients per sample: one exact discretisation per
    distinct ``(A1, A2, KA3)`` (the matrices of ``RollPlant.state_space`` of each, built as it
    builds them)."""
    m, nk = A1.shape
    trip = np.stack([A1.ravel(), A2.ravel(), KA3.ravel()], axis=1)
    uq, inv = np.unique(trip, axis=0, return_inverse=True)
    A0, B0, _, _ = base.state_space()
    nu = uq.shape[0]
    A = np.broadcast_to(A0, (nu, NX, NX)).copy()
    A[:, 1, 1] = -uq[:, 1]
    A[:, 1, 2] = uq[:, 0]
    A[:, 1, 4] = uq[:, 2]
    B = np.broadcast_to(B0, (nu, NX, 3)).copy()
    eps = np.array([split_delay(d, Ts)[1] for d in base.input_delays[:2]])
    W = discretize_matrices(A, B, np.broadcast_to(eps, (nu, 2)).copy(), Ts)
    return np.ascontiguousarray(W[:, WJ, WQ][inv.ravel()].reshape(m, nk, -1))


def _per_flight(name: str, val: Any, nk: int, tail: tuple[int, ...]) -> np.ndarray:
    """``val`` as ``(n | 1, nk, *tail)`` float (a ``(nk, *tail)`` array is one row shared)."""
    a = np.asarray(val, dtype=float)
    if a.shape == (nk, *tail):
        a = a[None]
    if a.ndim != 2 + len(tail) or a.shape[1:] != (nk, *tail) or a.shape[0] == 0:
        want = ", ".join(str(v) for v in (nk, *tail))
        raise InputError(name, f"must be ({want}) or (flights, {want})", list(a.shape))
    if not np.all(np.isfinite(a)):
        raise InputError(name, "must be finite at every sample")
    return np.ascontiguousarray(a)


def _flights(name: str, a: np.ndarray, n: int) -> None:
    if a.shape[0] not in (1, n):
        raise InputError(name, f"must have one row per flight ({n}) or one for all",
                         a.shape[0])


def _effective(g: FlightGains, base: RollPlant, limits: bool) -> np.ndarray:
    """The parameters the kernel runs: the PIDs' limits intersected with the actuators'
    (:func:`gpcpid.sim.pack.effective_pid`), or no limits at all; checked for what must not
    change within a flight (pair mode, derivative on error or measurement)."""
    p = g.params.copy()
    for ch in g.channels:
        c = CHANNELS.index(ch)
        if limits:
            lim = base.actuator(ch).limit
            p[..., c, _UMIN] = np.maximum(p[..., c, _UMIN], -lim)
            p[..., c, _UMAX] = np.minimum(p[..., c, _UMAX], lim)
        else:
            p[..., c, _UMIN] = -math.inf
            p[..., c, _UMAX] = math.inf
            p[..., c, _RATE] = math.inf
        for col, what in ((_DERR, "derivative_on"), (_AW, "anti_windup")):
            if np.any(p[:, :, c, col] != p[:, :1, c, col]):
                raise InputError(f"controllers.{ch}.{what}", "must be the same at every sample "
                                 "of a flight")
        if not np.all(p[..., c, _UMIN] < p[..., c, _UMAX]):
            raise InputError(f"controllers.{ch}.u_min/u_max", "must satisfy u_min < u_max")
    if len(g.channels) == 2:
        on = p[..., _OVF] > 0
        if np.any(on != on[:, :1]):
            raise InputError("controllers.overflow", "pair mode (overflow > 0) must be on at "
                             "every sample of a flight or at none")
        if np.any(on[..., 0] & on[..., 1]):
            raise InputError("controllers", "only one channel of a pair may have overflow > 0")
    return p


def _reference(reference: Any, t: np.ndarray) -> np.ndarray:
    if isinstance(reference, (str, int, float)) or hasattr(reference, "sample"):
        with np.errstate(all="ignore"):
            r = np.asarray(parse_reference(reference).sample(t), dtype=float)
        return _per_flight("reference", r, t.size, ())
    return _per_flight("reference", reference, t.size, ())


def simulate_flight(plants: Any, controllers: Any, *, Ts: float | None = None,
                    reference: Any = DEFAULT_REFERENCE,
                    reference_seen: Any = None, feedforward: Any = None,
                    noise_var: float | Sequence[float] = 0.0, seed: int | Sequence[int] = 0,
                    disturbances: Any = None, limits: bool = True, record: bool = True,
                    x0: Any = None, metric_options: MetricOptions | None = None,
                    divergence_bound: float = 1e4) -> FlightResult:
    """Fly one flight or a batch of flights (module docstring).

    Parameters
    ----------
    plants : :class:`PlantPath` (``A1, A2, KA3`` per sample, ``(nk,)`` or ``(n, nk)``: the
        fast form) or a sequence of :class:`RollPlant`, one per sample (one flight; the
        actuators, sensor and delays the same at every sample)
    controllers : :class:`FlightGains` (:func:`scheduled_parameters`), or the controllers per
        sample (a sequence of mappings ``channel -> DiscretePid``; one mapping: the same at
        every sample); ``nk`` samples or 1 (the same at every sample)
    Ts : the sample time [s]; None: the controllers' (a given one must agree with theirs)
    reference : what the metrics compare the roll with: a reference spec (``"step:20"``, a
        number, a reference object of :mod:`gpcpid.sim.signals`, sampled at ``t_k = k Ts``) or
        the samples ``(nk,)`` / ``(n, nk)``
    reference_seen : what the controllers see (``(nk,)`` / ``(n, nk)``: a reference model's
        trajectory); None: ``reference``
    feedforward : ``(nk, 2)`` / ``(n, nk, 2)`` the fin's and thruster's feedforward commands
        (added before the limits); None: none
    noise_var, seed : sensor noise variance [deg^2] and seed, per flight or one for all (the
        noise stream of :func:`gpcpid.sim.simulate.simulate`)
    disturbances : :class:`gpcpid.sim.signals.Disturbances`, or the samples ``(nk, 3)`` /
        ``(n, nk, 3)`` of the fin and thruster input disturbances and the moment; None: none
    limits, record, x0, metric_options, divergence_bound : as
        :func:`gpcpid.sim.simulate.simulate`'s
    """
    gains = controllers if isinstance(controllers, FlightGains) else pid_parameters(controllers)
    if Ts is not None and check_positive("Ts", Ts) != float(gains.Ts):
        raise InputError("Ts", f"must be the controllers' sample time ({gains.Ts})", Ts)
    Ts = float(gains.Ts)
    base, path = _flight_plants(plants, Ts)
    A1, A2, KA3 = path.arrays()
    nk = max(A1.shape[1], gains.n_samples)
    for name, m in (("plants", A1.shape[1]), ("controllers", gains.n_samples)):
        if m not in (1, nk):
            raise InputError(name, f"must have one entry per sample ({nk}) or one", m)
    if not isinstance(limits, bool):
        raise InputError("limits", "must be true or false", limits)
    bound = check_positive("divergence_bound", divergence_bound)
    opts = metric_options or MetricOptions()
    t = np.arange(nk) * Ts
    ref = _reference(reference, t)
    rctl = ref if reference_seen is None else _per_flight("reference_seen", reference_seen, nk,
                                                          ())
    uff = (np.zeros((1, 1, 2)) if feedforward is None
           else _per_flight("feedforward", feedforward, nk, (2,)))
    if disturbances is None:
        dis = np.zeros((1, nk, 3))
    elif isinstance(disturbances, Disturbances):
        dis = disturbances.sample(t)[None]
    else:
        dis = _per_flight("disturbances", disturbances, nk, (3,))
    pidp = _effective(gains, base, limits)
    mf = np.zeros((1, 1, MF_COLS))
    if gains.filter is not None:
        mf = np.concatenate([np.ones((*gains.filter.shape[:2], 1)), gains.filter], axis=2)
    if nk > 1 and pidp.shape[1] == 1:
        pidp = np.ascontiguousarray(np.repeat(pidp, nk, axis=1))
        mf = mf if gains.filter is None else np.ascontiguousarray(np.repeat(mf, nk, axis=1))
    if nk > 1 and A1.shape[1] == 1:
        A1, A2, KA3 = (np.repeat(v, nk, axis=1) for v in (A1, A2, KA3))
    nv_in = noise_var if isinstance(noise_var, (list, tuple, np.ndarray)) else [noise_var]
    sd_in = seed if isinstance(seed, (list, tuple, np.ndarray)) else [seed]
    n = max(A1.shape[0], pidp.shape[0], ref.shape[0], rctl.shape[0], uff.shape[0],
            dis.shape[0], len(nv_in), len(sd_in))
    for name, a in (("plants", A1), ("controllers", pidp), ("reference", ref),
                    ("reference_seen", rctl), ("feedforward", uff), ("disturbances", dis),
                    ("controllers.filter", mf)):
        _flights(name, a, n)
    nv = np.array([check_nonneg("noise_var", v) for v in broadcast("noise_var", nv_in, n)])
    seeds = [check_seed(s) for s in broadcast("seed", sd_in, n)]
    xinit = np.zeros((n, NX))
    if x0 is not None:
        x0a = np.asarray(x0, dtype=float)
        if x0a.shape not in ((NX,), (n, NX)) or not np.all(np.isfinite(x0a)):
            raise InputError("x0", f"must be finite, shape ({NX},) or ({n}, {NX})",
                             list(x0a.shape))
        xinit[:] = x0a
    dint = np.array([split_delay(d, Ts)[0] for d in base.input_delays[:2]], dtype=np.int64)
    active = np.zeros((n, 2), dtype=np.bool_)
    for ch in gains.channels:
        active[:, CHANNELS.index(ch)] = True
    sigma = np.sqrt(nv)
    kseed = np.array([seed_to_state(s) if sg > 0 else np.uint64(0)
                      for s, sg in zip(seeds, sigma, strict=True)], dtype=np.uint64)
    k_ss0, k_v0, k_v1 = opts.windows(nk, Ts)
    cfg = np.array([Ts, bound, ref[0, -1], opts.rise_low, opts.rise_high, opts.settling_band,
                    k_ss0, k_v0, k_v1], dtype=float)
    acc = np.zeros((n, len(ACC)))
    traces = np.empty((n, nk, NSIG)) if record else np.zeros((0, 0, NSIG))
    zx, zr = zig()
    per = max(1, FLIGHT_CHUNK_BYTES // (nk * len(WJ) * 8))
    W1 = _coefficients(base, A1, A2, KA3, Ts) if A1.shape[0] == 1 else None  # shared
    for s in range(0, n, per):
        e = min(n, s + per)

        def rows(a: np.ndarray, s: int = s, e: int = e) -> np.ndarray:
            return a if a.shape[0] == 1 else a[s:e]

        W = W1 if W1 is not None else _coefficients(base, A1[s:e], A2[s:e], KA3[s:e], Ts)
        fly(W, np.ascontiguousarray(np.broadcast_to(dint, (e - s, 2))), rows(pidp),
            active[s:e], xinit[s:e], rows(ref), rows(rctl), rows(uff), rows(dis), rows(mf),
            sigma[s:e], kseed[s:e], zx, zr, cfg, record, traces[s:e] if record else traces,
            acc[s:e])
    met = finalize(acc, Ts=Ts, options=opts, n_samples=nk)
    used = FlightGains(params=pidp, channels=gains.channels, Ts=Ts,
                       filter=None if gains.filter is None else mf[:, :, 1:].copy())
    return FlightResult(
        t=t, traces=traces if record else None, gains=used, A1=A1, A2=A2, KA3=KA3,
        reference=ref, reference_seen=rctl, feedforward=None if feedforward is None else uff,
        inputs=dis, metrics=met,
        integrators=acc[:, [ACC.index("int_fin"), ACC.index("int_thr")]],
        integrator_max=acc[:, [ACC.index("intmax_fin"), ACC.index("intmax_thr")]],
        Ts=Ts, noise_var=nv, seed=np.array(seeds, dtype=np.uint64), limits=limits)
