"""Every open point of the paper's experiments as one frozen, documented parameter set.

The paper (section 4) does not state the reference signal, the energy definition, the GPC
weight ``Q``, where the measurement noise enters, or how Ziegler–Nichols is applied to two
actuators. The GPC-PID is the library's default design (:func:`gpcpid.design_autopilot`:
automatic weights from an ``Ms`` target, joint allocation, shared integral on the fin, reference
model); the previous default weights and the paper's literal structure are
``weights="manual"``. :class:`ReproduceOptions` names each choice; the defaults are listed in
``docs/reproduction.md`` and printed in every report.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from gpcpid.control.pid import ANTI_WINDUP_MODES
from gpcpid.defaults import DEFAULT_DURATION, DEFAULT_MS, DEFAULT_TS, DEFAULT_UNCERTAINTY
from gpcpid.errors import InputError, check_finite, check_int_range, check_nonneg, check_positive

__all__ = ["ALLOCATION_CHOICES", "CONDITION_CHOICES", "ENERGY_DEFINITIONS", "NOISE_ENTRIES",
           "SPECIFICATIONS", "WEIGHT_CHOICES", "ZN_MODES", "ReproduceOptions"]

ENERGY_DEFINITIONS = ("integral", "mean", "sum", "integral_rad")
NOISE_ENTRIES = ("sensor",)
ZN_MODES = ("both", "fin", "split")
CONDITION_CHOICES = ("high", "middle", "low")
WEIGHT_CHOICES = ("auto", "manual")
ALLOCATION_CHOICES = ("joint", "independent")
SPECIFICATIONS = ("noise", "noise-free")
"""The GPC-PID's specification with automatic weights: ``"noise"``, the library's default (the
paper's sensor noise, the noise cap, MIL margins, the designed measurement filter, the
model-following feedforward: docs/specification.md), or ``"noise-free"``, issue 8's (``Ms``
only, no measurement filter, the reference model without feedforward)."""


@dataclass(frozen=True)
class ReproduceOptions:
    """The choices behind every experiment (the paper leaves each of them open).

    Attributes
    ----------
    duration : float
        Length of every run [s]. The paper's figures span 0-200 s.
    Ts : float
        Controller sample time [s] (paper Table 1: 0.01 s).
    reference_deg : float
        Step reference [deg] applied at ``reference_time`` (the paper's "desired 20 deg").
    reference_time : float
        Time of the reference step [s].
    p, m : int
        Prediction and control horizons for E1-E2 (paper Figs 3-6: 30 and 6).
    p_compare, m_compare : int
        Horizons for E3-E8 (paper silent; Table 1 says 80/4, the figures 30/6; default 30/6,
        the same design as E2 throughout).
    energy : {"integral", "mean", "sum"}
        Energy of a command ``u`` (the saturated controller output, deg): ``"integral"`` is
        ``∫u² dt`` over the run [deg²·s]; ``"mean"`` is that divided by the duration [deg²];
        ``"sum"`` is ``Σ u(k)²`` over the samples [deg²]; ``"integral_rad"`` is ``∫u² dt`` with
        ``u`` in radians [rad²·s]. All four are reported; this one is the headline number in
        the claims.
    weights : {"auto", "manual"}
        How the GPC-PID's weights are chosen. ``"auto"`` (the library's default design): the
        weights with the largest integral gain subject to a stable loop and ``Ms <= ms`` on the
        full-order plant with its exact delay; with two actuators one joint cost
        (``allocation``), one shared integral held by the fin, set-point weight 0 on it and the
        reference model (time-optimal trajectory at half the actuators' authority). ``"manual"``:
        the previous default weights (``q_integral``, ``kappa``, R per condition from the
        paper's Tables 3-4) in the paper's literal loop (independent allocation, separate
        integrals, no reference model, set-point weight 1).
    allocation : {"joint", "independent"} or None
        Two actuators: one GPC cost over both inputs, or two SISO designs summed (the
        paper's). None: the design's default (joint with automatic weights, independent with
        manual ones).
    ms : float
        Maximum-sensitivity target of the automatic weights (loop broken at the sensor).
    q_integral, kappa : float
        The manual weights' ``Q`` (``docs/assumptions.md``):
        ``Q = kappa/(b1+b2)² diag(0, 1, q_integral)``; used with ``weights="manual"`` only.
    move_weight_sweep : tuple of float
        E3-E4 with automatic weights: factors applied to one actuator's relative move weight
        (``design_autopilot(move_weights=...)``), the weights searched again for the same
        ``Ms`` target at each point.
    noise_variance : float
        Variance of the white measurement noise [deg²] (paper: "variant 0.09").
    noise_entry : {"sensor"}
        Where the noise enters: added to the sensor reading at each sample, before the PID.
    noise_seed : int
        Seed of the noise stream (same noise for both controllers).
    variance_from : float
        Start of the window over which the tracking-error variance is computed [s]
        (after the step transient).
    disturbance_time : float
        Time at which the input disturbances start [s] (paper: 100 s).
    disturbance_fin, disturbance_thruster : float
        Constant input disturbances added to the fin and thruster commands after saturation
        [deg] (paper: 1 and 0.3).
    disturbance_window : float
        Length of the window after the disturbance over which its IAE is integrated [s].
    uncertainty : float
        Relative change of ``A1`` and of ``A2`` for E8 (runs at ``-uncertainty``, 0,
        ``+uncertainty``; paper: 0.3).
    condition : str
        Flight condition of E5-E8 (paper silent; default ``"high"``, the condition of E1-E2,
        where both actuators matter).
    zn_mode : {"both", "fin", "split"}
        How Ziegler–Nichols is applied to two actuators: ``"both"`` designs a ZN ultimate-gain
        PID for each actuator channel alone (its exact full-order frequency response with its
        delay) and runs both together; ``"fin"`` uses the fin alone with its ZN PID;
        ``"split"`` runs both with each channel's ZN gains halved (so the sum of the two loops
        sits at the ZN fraction of the joint ultimate gain).
    zn_kind : {"p", "pi", "pid"}
        Row of the ZN table.
    specification : {"noise", "noise-free"}
        The GPC-PID's specification with automatic weights (:data:`SPECIFICATIONS`); the
        noise-free one is a sensitivity reading.
    zn_reference_model : bool
        Feed the ZN-PID the GPC design's reference model too (what its controllers see; the
        metrics use the raw reference). Default off: the textbook ZN loop on the raw step.
    anti_windup : str
        Anti-windup of every PID (both controllers), see :class:`gpcpid.control.pid.DiscretePid`;
        ``"conditional"`` (integration held while the command is cut in the direction the
        integral pushes), the automatic designs' own choice: measured on the default designs it
        gives the same saturated step as back-calculation and, unlike back-calculation, no
        noise-driven bias of the integral (docs/assumptions.md). The paper does not say.
    sensitivity : bool
        Also run every experiment under the other readings (one option changed at a time):
        manual weights (the previous default), the independent allocation, the other
        anti-windup modes and, for E5-E8, the other ZN applications and the ZN-PID with the
        reference model; report whether each claim holds under each (no figures).
    settle_band : float
        Settling band, fraction of the step (0.02 = 2 %).
    r_sweep : tuple of float
        Move weights swept in E3-E4.
    """

    duration: float = DEFAULT_DURATION
    Ts: float = DEFAULT_TS
    reference_deg: float = 20.0
    reference_time: float = 0.0
    p: int = 30
    m: int = 6
    p_compare: int = 30
    m_compare: int = 6
    energy: str = "integral"
    weights: str = "auto"
    allocation: str | None = None
    ms: float = DEFAULT_MS
    q_integral: float = 1e-5
    kappa: float = 1e-5
    move_weight_sweep: tuple[float, ...] = (0.25, 1.0, 4.0)
    noise_variance: float = 0.09
    noise_entry: str = "sensor"
    noise_seed: int = 2024
    variance_from: float = 50.0
    disturbance_time: float = 100.0
    disturbance_fin: float = 1.0
    disturbance_thruster: float = 0.3
    disturbance_window: float = 100.0
    uncertainty: float = DEFAULT_UNCERTAINTY
    condition: str = "high"
    zn_mode: str = "both"
    zn_kind: str = "pid"
    zn_reference_model: bool = False
    specification: str = "noise"
    anti_windup: str = "conditional"
    sensitivity: bool = True
    settle_band: float = 0.02
    r_sweep: tuple[float, ...] = (10.0, 30.0, 60.0, 125.0, 250.0, 500.0, 1000.0, 3000.0,
                                  10000.0, 30000.0)

    def __post_init__(self) -> None:
        check_positive("duration", self.duration)
        check_positive("Ts", self.Ts)
        if self.duration < 10 * self.Ts:
            raise InputError("duration", f"must be at least 10 samples ({10 * self.Ts} s)",
                             self.duration)
        check_finite("reference_deg", self.reference_deg)
        check_nonneg("reference_time", self.reference_time)
        for f in ("p", "m", "p_compare", "m_compare"):
            check_int_range(f, getattr(self, f), 1, 400)
        if self.m > self.p or self.m_compare > self.p_compare:
            raise InputError("m", "control horizon must be <= prediction horizon")
        if self.energy not in ENERGY_DEFINITIONS:
            raise InputError("energy", f"must be one of {list(ENERGY_DEFINITIONS)}", self.energy)
        if self.weights not in WEIGHT_CHOICES:
            raise InputError("weights", f"must be one of {list(WEIGHT_CHOICES)}", self.weights)
        if self.allocation is not None and self.allocation not in ALLOCATION_CHOICES:
            raise InputError("allocation", f"must be one of {list(ALLOCATION_CHOICES)}",
                             self.allocation)
        ms = check_finite("ms", self.ms)
        if not ms > 1.0:
            raise InputError("ms", "must be a number > 1 (maximum sensitivity target)", self.ms)
        if not self.move_weight_sweep or any(not (math.isfinite(w) and w > 0)
                                             for w in self.move_weight_sweep):
            raise InputError("move_weight_sweep", "must be a non-empty list of finite numbers "
                             "> 0", self.move_weight_sweep)
        if self.specification not in SPECIFICATIONS:
            raise InputError("specification", f"must be one of {list(SPECIFICATIONS)}",
                             self.specification)
        if not isinstance(self.zn_reference_model, bool):
            raise InputError("zn_reference_model", "must be true or false",
                             self.zn_reference_model)
        check_nonneg("q_integral", self.q_integral)
        check_positive("kappa", self.kappa)
        check_nonneg("noise_variance", self.noise_variance)
        if self.noise_entry not in NOISE_ENTRIES:
            raise InputError("noise_entry", f"must be one of {list(NOISE_ENTRIES)}",
                             self.noise_entry)
        check_nonneg("variance_from", self.variance_from)
        check_nonneg("disturbance_time", self.disturbance_time)
        check_finite("disturbance_fin", self.disturbance_fin)
        check_finite("disturbance_thruster", self.disturbance_thruster)
        check_positive("disturbance_window", self.disturbance_window)
        u = check_nonneg("uncertainty", self.uncertainty)
        if u >= 1:
            raise InputError("uncertainty", "must be in [0, 1)", self.uncertainty)
        if self.condition not in CONDITION_CHOICES:
            raise InputError("condition", f"must be one of {list(CONDITION_CHOICES)}",
                             self.condition)
        if self.zn_mode not in ZN_MODES:
            raise InputError("zn_mode", f"must be one of {list(ZN_MODES)}", self.zn_mode)
        if self.zn_kind not in ("p", "pi", "pid"):
            raise InputError("zn_kind", "must be one of ['p', 'pi', 'pid']", self.zn_kind)
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise InputError("anti_windup", f"must be one of {sorted(ANTI_WINDUP_MODES)}",
                             self.anti_windup)
        b = check_positive("settle_band", self.settle_band)
        if b >= 1:
            raise InputError("settle_band", "must be in (0, 1)", self.settle_band)
        if not self.r_sweep or any(not (math.isfinite(r) and r > 0) for r in self.r_sweep):
            raise InputError("r_sweep", "must be a non-empty list of finite numbers > 0",
                             self.r_sweep)

    def replace(self, **changes: Any) -> ReproduceOptions:
        return dataclasses.replace(self, **changes)

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.Ts)

    def at(self, t: float) -> float:
        """An event time of the 200-s frame as used in this run: ``t`` itself when it falls
        inside the run, else scaled by ``duration/200`` (reduced runs keep the experiment's
        shape: the disturbance stays in the middle of the run)."""
        return float(t) if t < self.duration else float(t) * self.duration / 200.0

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["r_sweep"] = list(self.r_sweep)
        d["move_weight_sweep"] = list(self.move_weight_sweep)
        return d
