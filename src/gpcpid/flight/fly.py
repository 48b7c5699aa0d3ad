"""``gpcpid fly``: the autopilot flown along a trajectory, the plant and the gains changing in
flight.

What is flown (one flight, or a batch of dispersed flights):

* **The flight condition** ``(qbar, speed, altitude)`` of the trajectory
  (:class:`gpcpid.flight.trajectory.Trajectory`, linear between its rows) at every sample
  ``t_k = k Ts`` (``Ts`` the vehicle's).
* **The plant.** The vehicle's coefficients ``A1, A2, KA3``
  (:meth:`gpcpid.plant.vehicle.Vehicle.coefficients`) at the condition of the sample's
  midpoint ``t_k + Ts/2`` (held at the trajectory's last row), times the perturbation
  factors (``A1 x f1``, ``A2 x f2``; the +-30 % corners of the frozen-time analysis), frozen
  over the sample and discretised exactly for it (:mod:`gpcpid.sim.flight`; the midpoint makes
  the error of this frozen-per-sample model second order in ``Ts``, docs/flight.md).
* **The controllers**, per sample (:class:`FlightControllers`):
  ``schedule``: a gain schedule over ``(qbar, speed)`` (``gpcpid sweep --vehicle F
  --trajectory T``) interpolated at the sample's scheduling variables by the exported C's
  bilinear rule (:func:`gpcpid.sim.flight.scheduled_parameters`);
  ``frozen``: one point's design for the whole flight (what the schedule is measured
  against); ``nodes``: the reference answer, the library's default design at ``nodes`` points
  along the trajectory (spaced evenly in ``log qbar``), the gains linear in time between them.
  The PID states carry over when the gains move (bumpless: :mod:`gpcpid.sim.flight_kernel`).
* **The set-point path** (``setpoint``), the time-varying form of the design's 2-DOF part
  (:mod:`gpcpid.control.feedforward`), computed from the autopilot's model (the vehicle's
  unperturbed coefficients at the sample's scheduling variables ``t_k``, what air data and the
  aerodynamic model give a flight computer): ``feedforward`` (default): the reference model
  (:func:`gpcpid.control.reference_model.reference_step`) with the acceleration bound
  ``authority x sum_i |b_i(t_k)| lim_i`` at every sample, the model-following commands
  ``u_ff_i = (a + A2 v) lim_i sign(b_i) / sum_j |b_j| lim_j`` and the reference the PIDs see,
  ``r_seen = F y_model``: the model plant (time-varying, exact per sample) driven by ``u_ff``
  from rest, through the measurement filter of each sample; ``model``: the reference model's
  position only (``r_seen = x1``, no feedforward); ``raw``: the roll command itself (what
  the scheduled C of ``gpcpid export --schedule`` runs).
* **The roll commands** ``reference`` (a spec of :func:`gpcpid.sim.signals.parse_reference`,
  e.g. ``"steps:2=20,30=0"`` or ``csv:PATH``), sensor noise (default: the vehicle's
  ``sensor_noise``), the disturbances, the actuators' limits.

The result is judged command by command (:mod:`gpcpid.flight.phases`) and, frozen time,
along the flight (:mod:`gpcpid.flight.along`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.control.measurement_filter import mfilter_rest, mfilter_update
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.reference_model import reference_step
from gpcpid.control.schedule import Schedule
from gpcpid.defaults import DEFAULT_REFERENCE_AUTHORITY
from gpcpid.errors import InputError, check_finite, check_int_range
from gpcpid.flight.phases import PhaseMetrics, TrackingSpec, phase_metrics
from gpcpid.flight.trajectory import Trajectory
from gpcpid.plant.roll import CHANNELS, RollPlant
from gpcpid.plant.vehicle import Vehicle
from gpcpid.sim.flight import (
    FlightGains,
    FlightResult,
    PlantPath,
    pid_parameters,
    scheduled_parameters,
    simulate_flight,
)
from gpcpid.sim.signals import parse_reference

__all__ = ["SETPOINT_MODES", "Flight", "FlightConditions", "FlightControllers", "FrozenPlants",
           "flight_conditions", "flight_reference", "fly", "frozen_controllers",
           "node_controllers", "node_times", "schedule_controllers"]

SETPOINT_MODES = ("feedforward", "model", "raw")
#: P_LEN layout of DiscretePid.params: the gains a model run zeroes
_KP, _KI, _KD = 0, 1, 2


@dataclass(frozen=True, eq=False)
class FlightConditions:
    """The flight at its samples: ``t`` [s]; the scheduling variables ``qbar`` [Pa],
    ``speed`` [m/s], ``altitude`` [m] (None: not in the trajectory) at ``t_k``; the plant's
    coefficients ``A1, A2, KA3`` (at the midpoints, perturbed) and the autopilot's model of
    them ``model_a1, model_a2, model_ka3`` (at ``t_k``, unperturbed); ``perturbation`` the
    factors on ``A1`` and ``A2``."""

    t: np.ndarray
    qbar: np.ndarray
    speed: np.ndarray
    altitude: np.ndarray | None
    A1: np.ndarray
    A2: np.ndarray
    KA3: np.ndarray
    model_a1: np.ndarray
    model_a2: np.ndarray
    model_ka3: np.ndarray
    Ts: float
    vehicle: Vehicle
    perturbation: tuple[float, float] = (1.0, 1.0)

    @property
    def n(self) -> int:
        return int(self.t.size)

    def plant(self, k: int, *, model: bool = False) -> RollPlant:
        """The frozen plant at sample ``k`` (``model``: the autopilot's model of it)."""
        a = (self.model_a1, self.model_a2, self.model_ka3) if model else (self.A1, self.A2,
                                                                           self.KA3)
        v = self.vehicle
        return RollPlant(A1=float(a[0][k]), A2=float(a[1][k]), KA3=float(a[2][k]), fin=v.fin,
                         thruster=v.thruster, sensor=v.sensor, name=f"t={self.t[k]:g}")

    def base(self) -> RollPlant:
        return self.plant(0)


def flight_conditions(vehicle: Vehicle, trajectory: Trajectory, *,
                      duration: float | None = None,
                      perturbation: tuple[float, float] = (1.0, 1.0)) -> FlightConditions:
    """The samples of a flight of ``vehicle`` along ``trajectory`` (module docstring), from
    ``t = 0`` to ``duration`` (default: the trajectory's end)."""
    Ts = float(vehicle.Ts)
    end = trajectory.duration
    if duration is not None:
        d = check_finite("duration", duration)
        if not 0 < d <= end * (1 + 1e-12):
            raise InputError("duration", f"must be in (0, {end:g}] s (the trajectory's "
                                         "length)", duration)
        end = min(d, end)
    f1, f2 = (check_finite(f"perturbation.{n}", v) for n, v in zip(("A1", "A2"), perturbation,
                                                                     strict=True))
    nk = math.floor(end / Ts + 1e-9) + 1
    t = np.arange(nk) * Ts
    q, V, h = trajectory.at(t, hold=True)
    qm, Vm, hm = trajectory.at(t + 0.5 * Ts, hold=True)
    A1, A2, KA3 = vehicle.coefficients(qm, Vm, hm)
    M1, M2, M3 = vehicle.coefficients(q, V, h)
    return FlightConditions(t=t, qbar=q, speed=V, altitude=h, A1=A1 * f1, A2=A2 * f2,
                            KA3=np.array(KA3, dtype=float), model_a1=M1, model_a2=M2,
                            model_ka3=np.array(M3, dtype=float), Ts=Ts, vehicle=vehicle,
                            perturbation=(f1, f2))


@dataclass(frozen=True, eq=False)
class FlightControllers:
    """The controllers along a flight: ``gains`` (per sample, what the kernel runs), ``mode``
    (``schedule``, ``frozen`` or ``nodes``), ``source`` (what they came from, JSON-able) and
    ``at(k)``: the :class:`DiscretePid` of each channel at sample ``k`` (the frozen-time
    analysis's)."""

    gains: FlightGains
    mode: str
    source: Mapping[str, Any]
    at_sample: Any = field(repr=False)
    designs: tuple[Any, ...] = ()

    def at(self, k: int) -> dict[str, DiscretePid]:
        return self.at_sample(int(k))


def schedule_controllers(schedule: Schedule, cond: FlightConditions,
                         source: Mapping[str, Any] | None = None) -> FlightControllers:
    """The gain schedule ``schedule`` (axes ``qbar`` [Pa] and ``speed`` [m/s]) at the
    flight's scheduling variables."""
    if (schedule.x_name, schedule.y_name) != ("qbar", "speed"):
        raise InputError("schedule", "must be scheduled on (qbar, speed): make it with "
                         "`gpcpid sweep --vehicle F --trajectory T`",
                         f"{schedule.x_name}, {schedule.y_name}")
    if not math.isclose(schedule.Ts, cond.Ts, rel_tol=0, abs_tol=1e-15):
        raise InputError("schedule", f"its Ts = {schedule.Ts:g} s differs from the vehicle's "
                         f"{cond.Ts:g} s (sample-time mismatch)", schedule.Ts)
    gains = scheduled_parameters(schedule, cond.qbar, cond.speed)

    def at(k: int) -> dict[str, DiscretePid]:
        return schedule.controllers_at(float(cond.qbar[k]), float(cond.speed[k]))

    return FlightControllers(gains=gains, mode="schedule", source=dict(source or {}),
                             at_sample=at)


def frozen_controllers(design: Any, point: str) -> FlightControllers:
    """One design (an :class:`gpcpid.gpc.autopilot.AutopilotDesign`) for the whole flight."""
    pids = design.pids()
    gains = pid_parameters([pids])
    return FlightControllers(gains=gains, mode="frozen", source={"point": point},
                             at_sample=lambda _k: pids, designs=(design,))


def node_times(cond: FlightConditions, nodes: int) -> np.ndarray:
    """``nodes`` sample indices along the flight spaced evenly in the accumulated
    ``|d log qbar|`` (the first and the last sample included; a flight at constant ``qbar``:
    evenly in time)."""
    n = check_int_range("nodes", nodes, 1, 200)
    if n == 1 or cond.n == 1:
        return np.zeros(1, dtype=np.int64)
    lq = np.log(np.maximum(cond.qbar, 1e-300))
    s = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(lq)))])
    if s[-1] <= 0:
        s = cond.t - cond.t[0]
    target = np.linspace(0.0, s[-1], n)
    idx = np.searchsorted(s, target, side="left").clip(0, cond.n - 1)
    idx[-1] = cond.n - 1
    return np.unique(idx)


def _interpolated_pid(pids: Sequence[Mapping[str, DiscretePid]], tj: np.ndarray, t: float
                      ) -> dict[str, DiscretePid]:
    j = int(np.searchsorted(tj, t, side="right")) - 1
    j = min(max(j, 0), len(tj) - 1)
    if j == len(tj) - 1 or t <= tj[0]:
        return dict(pids[j] if t > tj[0] else pids[0])
    w = (t - tj[j]) / (tj[j + 1] - tj[j])
    out = {}
    for ch, a in pids[j].items():
        b = pids[j + 1][ch]
        g = a.gains
        h = b.gains

        def mix(x: float, y: float, w: float = w) -> float:
            return (1.0 - w) * x + w * y

        gains = PidGains(mix(g.kp, h.kp), mix(g.ki, h.ki), mix(g.kd, h.kd), mix(g.tf, h.tf),
                         filter_tf=mix(g.filter_tf, h.filter_tf))
        out[ch] = dataclasses.replace(a, gains=gains,
                                      setpoint_weight=mix(a.setpoint_weight, b.setpoint_weight))
    return out


def node_controllers(cond: FlightConditions, nodes: int, design: Any, **design_kw: Any
                     ) -> FlightControllers:
    """The reference answer: ``design(plant, **design_kw)`` (the library's default design,
    :func:`gpcpid.gpc.autopilot.design_autopilot`) at :func:`node_times`, the gains (and the
    measurement filter's ``Tf``, the set-point weight) linear in time between the nodes; the
    derived quantities (e.g. the anti-windup tracking time) follow the interpolated gains as
    :class:`DiscretePid` derives them."""
    idx = node_times(cond, nodes)
    designs = tuple(design(cond.plant(int(k), model=True), **design_kw) for k in idx)
    pids = [d.pids() for d in designs]
    tj = cond.t[idx]
    per_sample = [_interpolated_pid(pids, tj, float(tk)) for tk in cond.t]
    gains = pid_parameters(per_sample)
    src = {"nodes": [{"t": float(cond.t[k]), "qbar": float(cond.qbar[k]),
                      "speed": float(cond.speed[k])} for k in idx]}
    return FlightControllers(gains=gains, mode="nodes", source=src,
                             at_sample=lambda k: per_sample[k], designs=designs)


def _filtered(coeffs: np.ndarray | None, y: np.ndarray, y0: float) -> np.ndarray:
    """``y`` through the measurement filter with the coefficients of each sample
    (``(nk, 5)`` or ``(1, 5)``), at rest at ``y0``; None: ``y`` itself."""
    if coeffs is None:
        return y.copy()
    c = np.broadcast_to(coeffs, (y.size, coeffs.shape[-1]))
    out = np.empty_like(y)
    w1, w2 = mfilter_rest(c[0, 1], c[0, 2], c[0, 3], c[0, 4], y0)
    for k in range(y.size):
        out[k], w1, w2 = mfilter_update(c[k, 0], c[k, 1], c[k, 2], c[k, 3], c[k, 4], w1, w2,
                                        y[k])
    return out


def flight_reference(reference: np.ndarray, cond: FlightConditions, gains: FlightGains, *,
                     setpoint: str = "feedforward",
                     authority: float = DEFAULT_REFERENCE_AUTHORITY, start: float = 0.0
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """``(r_seen, u_ff)`` of the set-point path ``setpoint`` (module docstring) for the roll
    commands ``reference`` (``(nk,)``), starting at rest at the roll ``start``."""
    if setpoint not in SETPOINT_MODES:
        raise InputError("setpoint", f"must be one of {list(SETPOINT_MODES)}", setpoint)
    r = np.ascontiguousarray(reference, dtype=float)
    if setpoint == "raw":
        return r.copy(), None
    a = check_finite("authority", authority)
    if not 0 < a <= 1:
        raise InputError("authority", "must be a fraction in (0, 1]", authority)
    v = cond.vehicle
    lim = {"fin": v.fin.limit, "thruster": v.thruster.limit}
    b = {"fin": cond.model_a1, "thruster": cond.model_ka3}
    auth = sum(np.abs(b[ch]) * lim[ch] for ch in gains.channels)
    if np.any(~(auth > 0)) or not all(math.isfinite(lim[ch]) for ch in gains.channels):
        raise InputError("setpoint", "the reference model needs finite limits and actuator "
                         "authority at every sample (or setpoint='raw')")
    Ts = cond.Ts
    n = r.size
    x1, x2 = float(start), 0.0
    pos = np.empty(n)
    vel = np.empty(n)
    acc = np.empty(n)
    for k in range(n):
        n1, n2 = reference_step(x1, x2, r[k], float(a * auth[k]), Ts)
        pos[k], vel[k], acc[k] = x1, x2, (n2 - x2) / Ts
        x1, x2 = n1, n2
    if setpoint == "model":
        return pos, None
    m = acc + cond.model_a2 * vel
    uff = np.zeros((n, 2))
    for j, ch in enumerate(CHANNELS):
        if ch in gains.channels:
            uff[:, j] = m * lim[ch] * np.sign(b[ch]) / auth
    # the model plant driven by u_ff alone: the flight kernel with the PIDs' gains zeroed
    zero = gains.params.copy()
    zero[..., [_KP, _KI, _KD]] = 0.0
    model = simulate_flight(PlantPath(cond.base(), cond.model_a1, cond.model_a2,
                                      cond.model_ka3),
                            FlightGains(params=zero, channels=gains.channels, Ts=Ts),
                            reference=np.zeros(n), feedforward=uff, limits=False,
                            x0=_rest(start, cond.vehicle.sensor.k))
    y = np.asarray(model.signal("roll_measured")[0], dtype=float)
    filt = None if gains.filter is None else gains.filter[0]
    return _filtered(filt, y, start * cond.vehicle.sensor.k), uff


def _rest(roll: float, k_sensor: float) -> np.ndarray | None:
    if roll == 0.0:
        return None
    x = np.zeros(8)
    x[0] = roll
    x[6] = k_sensor * roll
    return x


@dataclass(frozen=True, eq=False)
class Flight:
    """One flight (or a batch): what was flown and how it went."""

    conditions: FlightConditions
    controllers: FlightControllers
    result: FlightResult
    setpoint: str
    phases: tuple[PhaseMetrics, ...]
    spec: TrackingSpec
    reference_spec: str

    @property
    def meets(self) -> bool:
        return all(p.meets for p in self.phases)

    def columns(self, flight: int = 0) -> dict[str, np.ndarray]:
        """``trace.csv``'s columns: ``t``, the scheduling variables ``qbar, speed`` (and
        ``altitude``), the simulator's signals, ``reference_seen``, the feedforward commands
        ``ff_fin, ff_thruster``, the plant's ``A1, A2, KA3`` and the gains in use
        ``{kp, ki, kd, tf, b}_{channel}`` with the measurement filter's ``filter_tf``."""
        c = self.conditions
        base = self.result.columns(flight)
        out: dict[str, np.ndarray] = {"t": base.pop("t"), "qbar": c.qbar, "speed": c.speed}
        if c.altitude is not None:
            out["altitude"] = c.altitude
        out.update(base)
        ff = self.result.feedforward
        zeros = np.zeros(c.n)
        for j, ch in enumerate(CHANNELS):
            out[f"ff_{ch}"] = zeros if ff is None else ff[0 if ff.shape[0] == 1 else flight,
                                                          :, j]
        out["filter_tf"] = _filter_tf(self.controllers.gains, c.Ts, c.n)
        return out

    def summary(self) -> dict[str, Any]:
        c = self.conditions
        m = self.result.metrics
        return {
            "meets": self.meets,
            "phases_meeting": int(sum(p.meets for p in self.phases)),
            "phases": len(self.phases),
            "controllers": self.controllers.mode, "source": dict(self.controllers.source),
            "setpoint": self.setpoint, "reference": self.reference_spec,
            "duration_s": float(c.t[-1]), "samples": c.n, "Ts": c.Ts,
            "perturbation": {"A1": c.perturbation[0], "A2": c.perturbation[1]},
            "diverged": bool(np.any(m.diverged)),
            "specification": dataclasses.asdict(self.spec),
        }


def _filter_tf(gains: FlightGains, Ts: float, n: int) -> np.ndarray:
    """The measurement filter's ``Tf`` per sample, recovered from the coefficients
    (``b0 = 1/(1 + c + c^2/2)``, ``c = 2 Tf / Ts``; 0: none)."""
    if gains.filter is None:
        return np.zeros(n)
    b0 = np.broadcast_to(gains.filter[0][..., 0], (n,))
    c = np.sqrt(np.maximum(2.0 / b0 - 1.0, 0.0)) - 1.0
    return np.where(b0 < 1.0, c * Ts / 2.0, 0.0)


def fly(cond: FlightConditions, controllers: FlightControllers, *,
        reference: Any = "step:20", setpoint: str = "feedforward",
        authority: float = DEFAULT_REFERENCE_AUTHORITY, noise_var: float | None = None,
        seed: int = 0, disturbances: Any = None, spec: TrackingSpec | None = None,
        record: bool = True) -> Flight:
    """Fly ``controllers`` along ``cond`` (module docstring). ``noise_var`` None: the
    vehicle's sensor noise."""
    ref_obj = parse_reference(reference) if isinstance(reference, str) else reference
    r = np.asarray(ref_obj.sample(cond.t) if hasattr(ref_obj, "sample") else ref_obj,
                   dtype=float)
    if r.shape != cond.t.shape or not np.all(np.isfinite(r)):
        raise InputError("reference", "must give a finite roll command at every sample",
                         list(r.shape))
    gains = controllers.gains
    r_seen, uff = flight_reference(r, cond, gains, setpoint=setpoint, authority=authority)
    nv = cond.vehicle.sensor_noise if noise_var is None else noise_var
    res = simulate_flight(PlantPath(cond.base(), cond.A1, cond.A2, cond.KA3), gains,
                          reference=r, reference_seen=r_seen, feedforward=uff, noise_var=nv,
                          seed=seed, disturbances=disturbances, record=True)
    sp = spec or TrackingSpec()
    roll = res.signal("roll")[0]
    v = cond.vehicle
    cmds = [(res.signal("u_fin")[0], v.fin.limit), (res.signal("u_thruster")[0],
                                                     v.thruster.limit)]
    plants = FrozenPlants(cond)
    ph = tuple(phase_metrics(cond.t, r, roll, cmds, plants, spec=sp,
                             actuators=gains.channels))
    return Flight(conditions=cond, controllers=controllers, result=res, setpoint=setpoint,
                  phases=ph, spec=sp, reference_spec=str(reference))


class FrozenPlants(Sequence):
    """The frozen plant at each sample of ``cond``, built when asked (the phase metrics read
    the few at the commands)."""

    def __init__(self, cond: FlightConditions) -> None:
        self._c = cond

    def __len__(self) -> int:
        return self._c.n

    def __getitem__(self, k: Any) -> RollPlant:
        return self._c.plant(int(k))
