"""From a roll channel to PID gains: reduction, ZOH discretisation, GPC-based PID, margins.

:func:`design_channel` designs one actuator's PID; :func:`design_autopilot` designs the channels
in use and analyses the loop on the FULL-order plant (closed-loop eigenvalues, margins with the
exact delay).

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
from typing import TYPE_CHECKING, Any

import numpy as np

from gpcpid.control.pid import (
    DiscretePid,
    PidGains,
    discrete_to_continuous,
    loop_controller,
    pid_tf,
    pid_tf_coefficients,
)
from gpcpid.defaults import (
    DEFAULT_HORIZONS,
    DEFAULT_KAPPA,
    DEFAULT_MS,
    DEFAULT_Q_INTEGRAL,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError, check_finite, check_positive, check_psd
from gpcpid.gpc.law import MAX_HORIZON, GpcPid, check_gpc_settings, gpc_pid
from gpcpid.gpc.weights import TuningInfo, design_gains, search_gpc
from gpcpid.lti.reduction import REDUCTION_METHODS, ReducedModel, reduce
from gpcpid.plant.roll import CHANNELS, RollPlant

__all__ = [
    "ACTUATOR_SETS",
    "ALLOCATIONS",
    "DELAY_RULES",
    "INTEGRAL_MODES",
    "WEIGHT_MODES",
    "AutopilotDesign",
    "ChannelDesign",
    "DiscreteModel",
    "design_autopilot",
    "design_channel",
    "design_siso",
    "discretize_reduced",
]

ACTUATOR_SETS = {"both": ("fin", "thruster"), "fin": ("fin",), "thruster": ("thruster",)}
WEIGHT_MODES = ("auto", "manual")
ALLOCATIONS = ("joint", "independent")
INTEGRAL_MODES = ("fin", "thruster", "separate")
DELAY_RULES = ("round", "floor", "ceil")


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
    from gpcpid.lti.convert import c2d_zoh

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

    @property
    def Ts(self) -> float:
        return self.discrete.Ts

    @property
    def gains(self) -> PidGains:
        """The continuous parallel gains that run (``ki`` from ``Ki_run`` in pair mode)."""
        if self.Ki_run is None:
            return self.gpc.gains
        return discrete_to_continuous(self.gpc.Kp, self.Ki_run, self.gpc.Kd, self.Ts,
                                      self.gpc.tau_f)

    @property
    def post(self) -> float:
        return self.gpc.post

    def plant_tf(self):
        import control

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
        out["anti_windup"] = self.anti_windup
        if margins is not None:
            out["margins"] = margins
        return out


def _weights(Q: object, q_scale: str, q_integral: float, kappa: float, bd: float) -> np.ndarray:
    if q_scale not in ("normalized", "absolute"):
        raise InputError("q_scale", "must be 'normalized' or 'absolute'", q_scale)
    base = (np.diag([0.0, 1.0, check_finite("q_integral", q_integral)]) if Q is None
            else check_psd("Q", Q, 3))
    if q_integral < 0:
        raise InputError("q_integral", "must be >= 0", q_integral)
    if not np.any(base):
        raise InputError("Q", "must not be all zero")
    if q_scale == "normalized":
        if bd == 0:
            raise InputError("b1+b2", "zero discrete gain; cannot normalise Q")
        return base * check_positive("kappa", kappa) / bd**2
    return base


def _weight_mode(weights: str | None, given: dict[str, Any]) -> str:
    """``"manual"`` when asked, or when any weight is given; ``"auto"`` otherwise."""
    named = sorted(k for k, v in given.items() if v is not None)
    if weights is None:
        return "manual" if named else "auto"
    if weights not in WEIGHT_MODES:
        raise InputError("weights", f"must be one of {list(WEIGHT_MODES)}", weights)
    if weights == "auto" and named:
        raise InputError("weights", f"'auto' chooses the weights itself; {', '.join(named)} "
                         "need weights='manual'")
    return weights


def _horizons(p: int | None, m: int | None, mode: str) -> list[tuple[int, int]]:
    if p is None and m is None:
        return list(DEFAULT_HORIZONS) if mode == "auto" else [PAPER_HORIZONS]
    return [(30 if p is None else p, 6 if m is None else m)]


def _check_ms(ms: float) -> float:
    ms = check_finite("ms", ms)
    if not ms > 1.0:
        raise InputError("ms", "must be a number > 1 (maximum sensitivity target)", ms)
    return ms


def _runtime_integral(gpcs: list[GpcPid], models: list[DiscreteModel], integral: str,
                      names: list[str]) -> tuple[list[float | None], list[float]]:
    """``(Ki_run, overflow)`` per channel: the pair's integral moved onto the primary
    (``sum_i Ki_i bd_i / bd_primary``, same integral action on the rigid body), 0 on the
    other; ``overflow = bd_primary / bd_other``."""
    n = len(gpcs)
    if n < 2 or integral == "separate":
        return [None] * n, [0.0] * n
    if integral not in names:
        raise InputError("integral", f"must be one of {list(INTEGRAL_MODES)}", integral)
    ip = names.index(integral)
    bd = [dm.b1 + dm.b2 for dm in models]
    ki: list[float | None] = list(_pair_integral([g.Ki for g in gpcs], bd, ip))
    ovf = [0.0] * n
    other = 1 - ip
    ovf[ip] = abs(bd[ip] / bd[other])
    return ki, ovf


def _integral_on(Kis: list[Any], bd: list[float], ref: int) -> Any:
    """``sum_i Ki_i bd_i / bd_ref``: the channels' integral gains as one integral moment on
    the rigid body, in units of channel ``ref``'s command. ``Kis`` may be numbers or arrays
    (one candidate per element)."""
    return sum(k * b for k, b in zip(Kis, bd, strict=True)) / bd[ref]


def _pair_integral(Kis: list[Any], bd: list[float], ip: int) -> list[Any]:
    """Discrete integral gains with the pair's whole integral action on channel ``ip``:
    :func:`_integral_on` ``ip`` there (the same integral moment on the rigid body), 0 on the
    other channels."""
    total = _integral_on(Kis, bd, ip)
    return [total if i == ip else 0.0 for i in range(len(Kis))]


def _running_gains(gpcs: list[GpcPid], ki_run: list[float | None]) -> list[PidGains]:
    return [g.gains if k is None else discrete_to_continuous(g.Kp, k, g.Kd, g.Ts, g.tau_f)
            for g, k in zip(gpcs, ki_run, strict=True)]


def _loop_ki(gains: list[PidGains], models: list[DiscreteModel], ref: int) -> float:
    """Integral action of the loop in units of channel ``ref`` (rigid-body moment per unit
    of ``ref``'s command)."""
    return _integral_on([g.ki for g in gains], [dm.b1 + dm.b2 for dm in models], ref)


def _pid_cy(kp: float, ki: float, kd: float, tf: float, Ts: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """``Cy(z)`` of :func:`gpcpid.control.pid.pid_tf_coefficients` (no post filter) in closed form:
    ``kp + ki Ts/(z - 1) + kd (z - 1)/((tf + Ts) z - tf)``, monic denominator."""
    c = tf + Ts
    den = np.array([c, -(2.0 * tf + Ts), tf])
    num = kp * den + np.array([0.0, ki * Ts * c, -ki * Ts * tf]) + kd * np.array([1.0, -2.0, 1.0])
    return num / c, den / c


def _auto_search(model: Any, models: list[DiscreteModel], horizons: list[tuple[int, int]], *,
                 ms: float, joint: bool, integral: str, names: list[str], tau_f: float,
                 tail: str, numerator: str, limits: list[float] | None,
                 move_weights: list[float] | None, mt: float | None = None,
                 noise: tuple[float, list[float]] | None = None
                 ) -> tuple[np.ndarray, int, int, int]:
    """The automatic weights: :func:`gpcpid.gpc.weights.search_gpc` over the normalised
    weights, each candidate turned into the controllers that run (pair mode included) and
    checked on ``model`` (the full-order loop)."""
    from gpcpid.gpc.weights import GpcProblem

    if numerator != "lump":
        raise InputError("numerator", "automatic weights need numerator='lump' (use "
                         "weights='manual' for the paper's literal filter)", numerator)
    ref = names.index(integral) if integral in names else 0
    Ts = models[0].Ts
    bd = [dm.b1 + dm.b2 for dm in models]
    n = len(models)
    ip = names.index(integral) if (n == 2 and integral in names) else -1
    problems: dict[tuple[int, int], GpcProblem] = {}
    with np.errstate(all="ignore"):
        zi = Ts / (model.z - 1.0)
        zd = (model.z - 1.0) / ((tau_f + Ts) * model.z - tau_f)

    def objective_many(X: np.ndarray, p: int, m: int) -> list[tuple[bool, float, float]]:
        prob = problems.get((p, m))
        if prob is None:
            prob = problems[(p, m)] = GpcProblem(models, p=p, m=m, joint=joint, tail=tail,
                                                 limits=limits, move_weights=move_weights)
        K = prob.gains_many(X)  # (B, n, [Kp, Ki, Kd]) discrete
        Kis = K[:, :, 1]
        if ip >= 0:  # the pair's integral on the primary
            Kis = np.column_stack([np.broadcast_to(k, Kis.shape[:1]) for k in
                                   _pair_integral(list(Kis.T), bd, ip)])
        kp, ki, kd = K[:, :, 0], Kis / Ts, K[:, :, 2] * Ts
        ki_loop = _integral_on(list(ki.T), bd, ref)  # (_loop_ki, row by row)
        finite = np.all(np.isfinite(kp) & np.isfinite(ki) & np.isfinite(kd), axis=1)
        live = finite & (ki_loop > 0)
        out: list[tuple[bool, float, float]] = [(False, -math.inf, math.inf)] * len(X)
        for b in np.flatnonzero(finite & ~live):
            out[b] = (False, float(ki_loop[b]), math.inf)
        idx = np.flatnonzero(live)
        if idx.size == 0:
            return out
        # Cy_i = kp_i + ki_i Ts/(z - 1) + kd_i (z - 1)/((tf + Ts) z - tf) (_pid_cy) on the
        # grid, and L = sum_i Cy_i G_i: linear in the gains, so a few row operations each
        Cz = [kp[idx, i, None] + ki[idx, i, None] * zi + kd[idx, i, None] * zd
              for i in range(n)]
        L = sum(Cz[i] * model.G[i] for i in range(n))
        passes, ms_x = model.screen_response(L, ms, mt_target=mt, noise=noise,
                                             C=np.stack(Cz, axis=1) if noise else None)
        cand = idx[passes]
        ctrls = []
        for b in cand:
            gains = [PidGains(kp=float(kp[b, i]), ki=float(ki[b, i]), kd=float(kd[b, i]),
                              tf=tau_f) for i in range(n)]
            A, B, C, D = loop_controller({names[i]: (g, 0.0, "measurement")
                                          for i, g in enumerate(gains)}, Ts, tuple(names))
            ctrls.append((A, B[:, 1:], C, D[:, 1:]))
        rho = model.spectral_radii(ctrls) if ctrls else np.zeros(0)
        stable = dict(zip(cand.tolist(), rho.tolist(), strict=True))
        for b, msb in zip(idx.tolist(), ms_x.tolist(), strict=True):
            r = stable.get(b)
            if r is not None and math.isnan(r):  # eigenvalues failed: as an error
                out[b] = (False, -math.inf, math.inf)
            else:
                out[b] = (r is not None and r < 1.0, float(ki_loop[b]), float(msb))
        return out

    def objective(x: np.ndarray, p: int, m: int) -> tuple[bool, float, float]:
        return objective_many(np.asarray(x, dtype=float)[None, :], p, m)[0]

    return search_gpc(objective, horizons, ms, objective_many)


def _prepare(num: Any, den: Any, delay: float, Ts: float, reduction: str, w_max: float | None,
             delay_rule: str) -> tuple[ReducedModel, DiscreteModel]:
    if reduction not in REDUCTION_METHODS:
        raise InputError("reduction", f"must be one of {list(REDUCTION_METHODS)}", reduction)
    red = reduce(num, den, delay, method=reduction, w_max=w_max)
    return red, discretize_reduced(red, Ts, delay_rule)


def design_siso(num: Any, den: Any, delay: float = 0.0, *, name: str = "plant", Ts: float = 0.01,
                p: int | None = None, m: int | None = None, weights: str | None = None,
                ms: float = DEFAULT_MS, R: float | None = None, Q: object = None,
                q_scale: str | None = None, q_integral: float | None = None,
                kappa: float | None = None, reduction: str = "dominant",
                w_max: float | None = None, numerator: str = "lump", tail: str = "hold",
                tau_f: float = 0.01, delay_rule: str = "round",
                derivative_on: str = "measurement") -> ChannelDesign:
    """GPC-based PID for any proper continuous plant ``num/den e^{-delay s}``.

    With ``weights="auto"`` (the default unless ``R``, ``Q``, ``q_integral`` or ``kappa`` is
    given) the normalised weights (and the horizons unless given: ``(30, 6)``, ``(80, 4)`` and,
    for a plant slower than 80 samples, ``(round(0.75 (T_slow + L)/Ts), 4)`` with ``T_slow``
    the reduced model's slowest time constant and ``L`` its delay) are searched for the
    largest integral gain with the loop stable and ``Ms <= ms`` on the exact-delay plant;
    ``weights="manual"`` uses ``R`` (default 100), ``Q``/``q_integral``/``kappa`` as in the
    module docstring, with ``p = 30, m = 6`` unless given.

    Examples
    --------
    >>> cd = design_siso([1.0], [1.0, 1.0], 1.0, Ts=0.05)
    >>> cd.tuning.ms <= 1.6 * 1.02, cd.gains.ki > 0.2
    (True, True)
    """
    mode = _weight_mode(weights, {"R": R, "Q": Q, "q_integral": q_integral, "kappa": kappa,
                                  "q_scale": q_scale})
    q_scale = "normalized" if q_scale is None else q_scale
    horizons = _horizons(p, m, mode)
    R_ = 100.0 if R is None else R
    for hp, hm in horizons:  # fail before any work is done
        Ts, _, _, R_, tau_f = check_gpc_settings(Ts=Ts, p=hp, m=hm, R=R_, numerator=numerator,
                                                 tail=tail, tau_f=tau_f)
    red, dm = _prepare(num, den, delay, Ts, reduction, w_max, delay_rule)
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
        Qm = _weights(Q, q_scale, qi, kp_, bd)
        g = gpc_pid(dm.b1, dm.b2, dm.a1, dm.a2, dm.h, Ts=Ts, p=hp, m=hm, Q=Qm, R=R_,
                    numerator=numerator, tail=tail, tau_f=tau_f)
        Rm: float = R_
        x = None
        n_eval = 0
    else:
        from gpcpid.gpc.search import LoopModel

        ms = _check_ms(ms)
        model = LoopModel.from_siso(red.full_num, red.full_den, delay, Ts)
        x, hp, hm, n_eval = _auto_search(model, [dm], horizons, ms=ms, joint=False,
                                         integral="separate", names=[name], tau_f=tau_f,
                                         tail=tail, numerator=numerator, limits=None,
                                         move_weights=None)
        gs, Qs, Rs = design_gains([dm], x, p=hp, m=hm, joint=False, tau_f=tau_f, tail=tail,
                                  numerator=numerator)
        g, Qm, Rm = gs[0], Qs[0], Rs[0]
    cd = ChannelDesign(name=name, plant_num=tuple(red.full_num), plant_den=tuple(red.full_den),
                       plant_delay=float(delay), reduced=red, discrete=dm, Q=Qm, R=float(Rm),
                       gpc=g, p=hp, m=hm, derivative_on=derivative_on)
    return dataclasses.replace(cd, tuning=_siso_tuning(cd, mode, ms, x, n_eval))


def _siso_tuning(cd: ChannelDesign, mode: str, ms: float, x: np.ndarray | None,
                 n_eval: int) -> TuningInfo:
    from gpcpid.gpc.search import LoopModel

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


# the autopilot (both actuators on one loop) lives in its own module; re-exported here on
# first access (PEP 562), so that importing either module first works
if TYPE_CHECKING:  # pragma: no cover - for type checkers
    from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot


def __getattr__(name: str) -> Any:
    if name in ("AutopilotDesign", "design_autopilot"):
        import gpcpid.gpc.autopilot as autopilot

        return getattr(autopilot, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
