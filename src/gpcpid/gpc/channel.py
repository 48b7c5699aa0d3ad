"""From a roll channel to PID gains: reduction, ZOH discretisation, GPC-based PID, margins.

:func:`design_siso` designs the PID of any SISO plant, :func:`design_channel` that of one
actuator of a roll plant; :func:`gpcpid.gpc.autopilot.design_autopilot` designs the channels in
use together and analyses the loop on the FULL-order plant (closed-loop eigenvalues, margins with
the exact delay). The options are validated in :mod:`gpcpid.gpc.spec`, the weights built and
searched in :mod:`gpcpid.gpc.weights`.

Weights (``weights=``):

* ``"auto"`` (the default unless a weight is given): the normalised weights (and, unless
  given, the horizons among the paper's ``(30, 6)`` and ``(80, 4)``) that give the largest
  integral gain with the closed loop stable and ``Ms <= ms`` (default 1.6) on the FULL-order
  plant with its exact delay (:mod:`gpcpid.gpc.weights`); with two actuators the default
  is one joint cost over both inputs (``allocation="joint"``) and one shared integral held by
  the fin (``integral="fin"``: pair mode of :mod:`gpcpid.control.pid`).
* ``"manual"`` (implied by any of ``R``, ``R_fin``, ``R_thruster``, ``Q``, ``q_integral``,
  ``kappa``): the weights below, and by default the paper's literal structure
  (``allocation="independent"``: two SISO designs, each with its own integral).

Manual cost weights (the paper gives no ``Q``; see ``docs/assumptions.md``)::

    Q = q_scale * diag(0, 1, q_integral),  q_scale = kappa / (b1 + b2)^2  ("normalized")

The normalisation by the channel's discrete input effectiveness makes the design invariant to
the channel gain (``A1`` or ``K A3``): ``R`` alone sets the loop's speed, the same ``R`` means the
same loop bandwidth for the fin at any altitude and for the thruster. ``kappa = 1e-5`` and
``q_integral = 1e-5`` are the largest round values for which every loop of the grid
``{high, middle, low} x {fin, thruster, both} x {(p, m) = (30, 6), (80, 4)} x R in [1, 1e4]`` is
stable on the full-order plant (``tests/test_design_stability.py``). ``q_scale="absolute"`` uses
``Q`` as given.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.specification import LoopSpecification
from gpcpid.control.pid import (
    DiscretePid,
    PidGains,
    discrete_to_continuous,
    pid_tf,
    pid_tf_coefficients,
)
from gpcpid.defaults import (
    DEFAULT_KAPPA,
    DEFAULT_MS,
    DEFAULT_Q_INTEGRAL,
    DEFAULT_SISO_R,
    DEFAULT_TAU_F,
    DEFAULT_TS,
)
from gpcpid.errors import InputError, check_positive
from gpcpid.gpc.law import MAX_HORIZON, GpcPid, check_gpc_settings, gpc_pid
from gpcpid.gpc.spec import (
    DELAY_RULES,
    design_horizons,
    resolve_filter_tf,
    resolve_specification,
    weight_mode,
)
from gpcpid.gpc.verify import RETRY_FACTORS, SpecificationCheck, check_siso, tightened
from gpcpid.gpc.weights import TuningInfo, design_gains, manual_q, search_weights
from gpcpid.lti.convert import c2d_zoh
from gpcpid.lti.reduction import REDUCTION_METHODS, ReducedModel, reduce
from gpcpid.plant.roll import CHANNELS, RollPlant

__all__ = [
    "ChannelDesign",
    "DiscreteModel",
    "design_channel",
    "design_siso",
    "discretize_reduced",
    "reduce_and_discretize",
]


@dataclass(frozen=True)
class DiscreteModel:
    """``(b1 z + b2)/(z^2 + a1 z + a2) z^{-h}`` at ``Ts`` (eq. 16); ``delay_frac`` is the part of
    the reduced delay the integer ``h`` does not represent (``L/Ts - h``)."""

    b1: float
    b2: float
    a1: float
    a2: float
    h: int
    Ts: float
    delay_frac: float

    def to_dict(self) -> dict[str, float | int]:
        return {"b1": self.b1, "b2": self.b2, "a1": self.a1, "a2": self.a2, "h": self.h}


def discretize_reduced(red: ReducedModel, Ts: float, delay_rule: str = "round") -> DiscreteModel:
    """ZOH discretisation of the reduced model (:func:`gpcpid.lti.convert.c2d_zoh`, python-control's
    ``c2d`` algorithm); the delay becomes ``h = rule(L / Ts)`` samples."""
    Ts = check_positive("Ts", Ts)
    if delay_rule not in DELAY_RULES:
        raise InputError("delay_rule", f"must be one of {list(DELAY_RULES)}", delay_rule)
    num, den = c2d_zoh(red.num, red.den, Ts)
    num, den = num / den[0], den / den[0]
    num = np.concatenate([np.zeros(max(0, 3 - len(num))), num])[-3:]
    if abs(num[0]) > 1e-12 * max(1.0, np.max(np.abs(num))):
        raise InputError("reduced model", "discretisation is not strictly proper")
    den = np.concatenate([np.zeros(max(0, 3 - len(den))), den])[-3:]
    q = red.delay / Ts
    fn = {"round": lambda x: math.floor(x + 0.5), "floor": math.floor, "ceil": math.ceil}
    h = int(fn[delay_rule](q + 1e-9 if delay_rule != "ceil" else q - 1e-9))
    return DiscreteModel(b1=float(num[1]), b2=float(num[2]), a1=float(den[1]), a2=float(den[2]),
                         h=h, Ts=Ts, delay_frac=float(q - h))


@dataclass(frozen=True)
class ChannelDesign:
    """One actuator's design: reduced and discrete models, weights, GPC result, PID gains.

    ``gpc`` is the GPC's own result (its ``Kp, Ki, Kd`` from eq. 24). In pair mode the
    integral the loop runs differs from the GPC's: ``Ki_run`` is the discrete integral gain
    that runs (the pair's whole integral on the primary actuator, 0 on the secondary) and
    ``overflow`` is set on the primary (see :class:`gpcpid.control.pid.DiscretePid`). ``tuning``
    says
    how the weights were chosen (``None`` for a channel designed alone by hand).
    """

    name: str
    plant_num: tuple[float, ...]
    plant_den: tuple[float, ...]
    plant_delay: float
    reduced: ReducedModel
    discrete: DiscreteModel
    Q: np.ndarray
    R: float
    gpc: GpcPid
    p: int
    m: int
    derivative_on: str = "measurement"
    Ki_run: float | None = None
    overflow: float = 0.0
    tuning: TuningInfo | None = None
    setpoint_weight: float = 1.0
    anti_windup: str = "back-calculation"
    filter_tf: float = 0.0
    specification: LoopSpecification | None = None
    check: SpecificationCheck | None = None

    @property
    def Ts(self) -> float:
        return self.discrete.Ts

    @property
    def gains(self) -> PidGains:
        """The continuous parallel gains that run (``ki`` from ``Ki_run`` in pair mode), with
        the loop's measurement filter ``filter_tf`` (:mod:`gpcpid.control.measurement_filter`;
        0: none)."""
        if self.Ki_run is None:
            g = self.gpc.gains
        else:
            g = discrete_to_continuous(self.gpc.Kp, self.Ki_run, self.gpc.Kd, self.Ts,
                                       self.gpc.tau_f)
        return g if self.filter_tf == 0.0 else dataclasses.replace(g, filter_tf=self.filter_tf)

    @property
    def post(self) -> float:
        return self.gpc.post

    def plant_tf(self):
        import control  # heavy: python-control, only for its transfer-function object

        return control.tf(list(self.plant_num), list(self.plant_den))

    def pid(self, **kw: Any) -> DiscretePid:
        """The discrete PID that runs this channel (``kw`` forwarded to :class:`DiscretePid`,
        e.g. ``u_min``, ``u_max``, ``anti_windup``)."""
        kw.setdefault("derivative_on", self.derivative_on)
        kw.setdefault("overflow", self.overflow)
        kw.setdefault("setpoint_weight", self.setpoint_weight)
        kw.setdefault("anti_windup", self.anti_windup)
        return DiscretePid(self.gains, self.Ts, post=self.post, **kw)

    def controller_coefficients(self):
        """``((Cr num, den), (Cy num, den))`` in descending powers of z."""
        return pid_tf_coefficients(self.gains, self.Ts, derivative_on=self.derivative_on,
                                   post=self.post, setpoint_weight=self.setpoint_weight)

    def controller_tf(self):
        return pid_tf(self.gains, self.Ts, derivative_on=self.derivative_on, post=self.post,
                      setpoint_weight=self.setpoint_weight)

    def to_dict(self, margins: dict[str, float] | None = None) -> dict[str, Any]:
        (nr, dr), (ny, dy) = self.controller_coefficients()
        out: dict[str, Any] = {
            "reduced": self.reduced.to_dict(),
            "discrete": self.discrete.to_dict(),
            "weights": {"Q": [[float(x) for x in row] for row in self.Q], "R": float(self.R)},
            "gains": self.gains.to_dict(),
            "controller": {
                "Ts": float(self.Ts),
                "r_to_u": {"num": [float(x) for x in nr], "den": [float(x) for x in dr]},
                "y_to_u": {"num": [float(x) for x in ny], "den": [float(x) for x in dy]},
            },
            "discrete_gains": {"Kp": self.gpc.Kp, "Ki": self.gpc.Ki, "Kd": self.gpc.Kd,
                               "K": [float(x) for x in self.gpc.K], "post": self.gpc.post},
            "reduction_method": self.reduced.method,
        }
        if self.Ki_run is not None:
            out["discrete_gains"]["Ki_run"] = float(self.Ki_run)
            out["overflow"] = float(self.overflow)
        out["setpoint_weight"] = float(self.setpoint_weight)
        out["derivative_on"] = self.derivative_on
        out["anti_windup"] = self.anti_windup
        if margins is not None:
            out["margins"] = margins
        return out


def reduce_and_discretize(num: Any, den: Any, delay: float, Ts: float, reduction: str,
                          w_max: float | None, delay_rule: str
                          ) -> tuple[ReducedModel, DiscreteModel]:
    """The reduced model (:func:`gpcpid.lti.reduction.reduce`) of ``num/den e^{-delay s}``
    and its ZOH discretisation (:func:`discretize_reduced`)."""
    if reduction not in REDUCTION_METHODS:
        raise InputError("reduction", f"must be one of {list(REDUCTION_METHODS)}", reduction)
    red = reduce(num, den, delay, method=reduction, w_max=w_max)
    return red, discretize_reduced(red, Ts, delay_rule)


def design_siso(num: Any, den: Any, delay: float = 0.0, *, name: str = "plant",
                Ts: float = DEFAULT_TS,
                p: int | None = None, m: int | None = None, weights: str | None = None,
                ms: float = DEFAULT_MS, R: float | None = None, Q: object = None,
                q_scale: str | None = None, q_integral: float | None = None,
                kappa: float | None = None, reduction: str = "dominant",
                w_max: float | None = None, numerator: str = "lump", tail: str = "hold",
                tau_f: float = DEFAULT_TAU_F, delay_rule: str = "round",
                derivative_on: str = "measurement", sensor_noise: float | None = None,
                noise_cap: float | None = None, margins: str | None = None,
                filter_tf: float | str | None = None,
                u_limit: float = 1.0, **unknown: Any) -> ChannelDesign:
    """GPC-based PID for any proper continuous plant ``num/den e^{-delay s}``.

    With ``weights="auto"`` (the default unless ``R``, ``Q``, ``q_integral`` or ``kappa`` is
    given) the normalised weights (and the horizons unless given: ``(30, 6)``, ``(80, 4)`` and,
    for a plant slower than 80 samples, ``(round(0.75 (T_slow + L)/Ts), 4)`` with ``T_slow``
    the reduced model's slowest time constant and ``L`` its delay) are searched for the
    largest integral gain with the loop stable and ``Ms <= ms`` on the exact-delay plant;
    ``weights="manual"`` uses ``R`` (default 100), ``Q``/``q_integral``/``kappa`` as in the
    module docstring, with ``p = 30, m = 6`` unless given.

    The automatic search meets a :class:`gpcpid.analysis.specification.LoopSpecification`:
    ``ms``; ``sensor_noise`` [variance per sample of the measurement, default 0: none] with each
    command's noise RMS at most ``noise_cap`` (default
    :data:`gpcpid.defaults.DEFAULT_NOISE_CAP`) times ``u_limit`` (the command's range; 1 by
    default: the command normalised); ``margins`` (``"none"`` by default, ``"mil"``:
    6 dB / 45 deg). ``filter_tf``: the measurement filter (``"auto"``, the default with
    automatic weights, designs it; a number fixes it; 0 with manual weights).

    The automatic design is checked on the exact loop against that specification
    (:func:`gpcpid.gpc.verify.check_siso`; the result's ``check`` and ``specification``) and
    never returned when it misses it: searched again with the grid constraints tightened
    (:data:`gpcpid.gpc.verify.RETRY_FACTORS`), else a one-line :class:`InputError` naming the
    binding constraint.

    Examples
    --------
    >>> cd = design_siso([1.0], [1.0, 1.0], 1.0, Ts=0.05)
    >>> cd.tuning.ms <= 1.6 * 1.02, cd.gains.ki > 0.2
    (True, True)
    """
    if unknown:  # an InputError naming it, not Python's TypeError
        raise InputError(sorted(unknown)[0], "unknown keyword of design_siso; allowed: "
                         "name, Ts, p, m, weights, ms, R, Q, q_scale, q_integral, kappa, "
                         "reduction, w_max, numerator, tail, tau_f, delay_rule, derivative_on")
    mode = weight_mode(weights, {"R": R, "Q": Q, "q_integral": q_integral, "kappa": kappa,
                                  "q_scale": q_scale})
    q_scale = "normalized" if q_scale is None else q_scale
    horizons = design_horizons(p, m, mode)
    R_ = DEFAULT_SISO_R if R is None else R
    for hp, hm in horizons:  # fail before any work is done
        Ts, _, _, R_, tau_f = check_gpc_settings(Ts=Ts, p=hp, m=hm, R=R_, numerator=numerator,
                                                 tail=tail, tau_f=tau_f)
    red, dm = reduce_and_discretize(num, den, delay, Ts, reduction, w_max, delay_rule)
    bd = dm.b1 + dm.b2 if numerator == "lump" else dm.b1
    if mode == "auto" and p is None and m is None:
        # horizons are counted in samples: for a plant slower than 80 samples also try one
        # that looks ahead over about three quarters of its slowest time constant plus delay
        lags = [1.0 / abs(float(np.real(x))) for x in red.poles if abs(float(np.real(x))) > 1e-9]
        span = (max(lags) if lags else 0.0) + red.delay
        p_slow = min(MAX_HORIZON, round(0.75 * span / Ts))
        if p_slow > max(hp for hp, _ in horizons):
            horizons = [*horizons, (p_slow, 4)]
    if mode == "manual":
        hp, hm = horizons[0]
        qi = DEFAULT_Q_INTEGRAL if q_integral is None else q_integral
        kp_ = DEFAULT_KAPPA if kappa is None else kappa
        Qm = manual_q(Q, q_scale, qi, kp_, bd)
        g = gpc_pid(dm.b1, dm.b2, dm.a1, dm.a2, dm.h, Ts=Ts, p=hp, m=hm, Q=Qm, R=R_,
                    numerator=numerator, tail=tail, tau_f=tau_f)
        Rm: float = R_
        x = None
        n_eval = 0
        filt = resolve_filter_tf(filter_tf, mode) or 0.0
    else:
        spec = resolve_specification(ms=ms, mt=None, sensor_noise=sensor_noise,
                                     noise_cap=noise_cap, margins=margins, overshoot="none",
                                     default_noise=0.0, default_margins="none")
        ms = spec.ms
        ftf = resolve_filter_tf(filter_tf, mode)
        model = LoopModel.from_siso(red.full_num, red.full_den, delay, Ts)
        failure = ("ms", "")
        for f in RETRY_FACTORS:  # never returned when the exact check refuses it
            x, hp, hm, n_eval, filt = search_weights(
                model, [dm], horizons, spec=tightened(spec, f), joint=False,
                integral="separate", names=[name], tau_f=tau_f, tail=tail,
                numerator=numerator, limits=[u_limit], move_weights=None, filter_tf=ftf)
            gs, Qs, Rs = design_gains([dm], x, p=hp, m=hm, joint=False, tau_f=tau_f,
                                      tail=tail, numerator=numerator)
            cd = ChannelDesign(name=name, plant_num=tuple(red.full_num),
                               plant_den=tuple(red.full_den), plant_delay=float(delay),
                               reduced=red, discrete=dm, Q=Qs[0], R=float(Rs[0]), gpc=gs[0],
                               p=hp, m=hm, derivative_on=derivative_on, filter_tf=filt)
            cr, cy = cd.controller_coefficients()
            chk = check_siso(red.full_num, red.full_den, delay, Ts, cr, cy, spec,
                             u_limit=u_limit, name=name, model=model)
            miss = chk.failure()
            if miss is None:
                return dataclasses.replace(cd, tuning=_siso_tuning(cd, mode, ms, x, n_eval),
                                           specification=spec, check=chk)
            failure = miss
        raise InputError(failure[0], f"the design misses the specification on the exact loop "
                         f"({spec.describe()}): {failure[1]}")
    cd = ChannelDesign(name=name, plant_num=tuple(red.full_num), plant_den=tuple(red.full_den),
                       plant_delay=float(delay), reduced=red, discrete=dm, Q=Qm, R=float(Rm),
                       gpc=g, p=hp, m=hm, derivative_on=derivative_on, filter_tf=filt)
    return dataclasses.replace(cd, tuning=_siso_tuning(cd, mode, ms, x, n_eval))


def _siso_tuning(cd: ChannelDesign, mode: str, ms: float, x: np.ndarray | None,
                 n_eval: int) -> TuningInfo:
    model = LoopModel.from_siso(cd.plant_num, cd.plant_den, cd.plant_delay, cd.Ts)
    ev = model.evaluate([cd.controller_coefficients()[1]], refine=True)
    return TuningInfo(weights=mode, ms_target=ms if mode == "auto" else None, ms=ev.ms,
                      mt=ev.mt, ki=float(cd.gains.ki),
                      rho=None if x is None else float(10.0 ** x[0]),
                      q_integral=None if x is None else float(10.0 ** x[1]),
                      q_rate=None if x is None or len(x) < 3 else float(10.0 ** x[2]),
                      p=cd.p, m=cd.m, evaluations=n_eval)


def design_channel(plant: RollPlant, ch: str, **kw: Any) -> ChannelDesign:
    """Design the PID of one actuator channel of ``plant`` alone (see :func:`design_siso`)."""
    if ch not in CHANNELS:
        raise InputError("actuators", f"channel must be one of {list(CHANNELS)}", ch)
    num, den, L = plant.channel_coeffs(ch)
    return design_siso(num, den, L, name=ch, **kw)
