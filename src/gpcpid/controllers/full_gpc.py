"""GPC on the full-order plant for both actuators, with a steady-state Kalman filter.

Model (exact, discrete, ``Ts``): the unreduced 8-state roll plant (rigid body, both actuators,
sensor) under zero-order hold with each actuator's exact transport delay as a shift register
(:func:`gpcpid.lti.zoh.delayed_ss_mimo`), augmented with a constant **input disturbance**:
a roll moment ``d`` on the body (the plant's ``M_dis`` input, ``d(k+1) = d(k)``). A constant
input disturbance on either actuator (the paper's) is, in steady state, such a moment; the
disturbance state is what makes the controller offset-free. ``xa = [x_plant, registers, d]``::

    xa(k+1) = Aa xa(k) + Ba u(k),   y(k) = Ca xa(k)    (y: the sensor reading)

Cost over ``p`` steps, ``m`` moves per actuator (held after ``m``), ``Δu`` the move::

    J = sum_{l=1..p} (y(k+l) - r)^2 + rho sum_i w_i sum_{j<m} (Δu_i(k+j) / ulim_i)^2
        + rho hold sum_{l<p} (u_thruster(k+l) / ulim_thruster)^2      (both actuators only)

The move cost on ``Δu`` leaves every constant command free; the small ``hold`` term on the
thruster's level makes the fin take the steady state (no propellant at rest), as the
GPC-PID's shared integral on the fin does. ``r`` is held over the horizon.

State from the current-form steady-state Kalman filter on the sensor reading: measurement
noise variance ``noise_var`` (the scenario's; a floor of ``1e-4`` deg^2 keeps it regular),
process noise ``q_dist`` on ``d`` and ``1e-6`` on the plant inputs. Unconstrained the law
is linear; :meth:`FullGpc.state_space_controller` gives it as a
:class:`~gpcpid.control.statespace.StateSpaceController` with state ``[x̂(k|k-1), u(k-1)]``
and observer-form anti-windup (the filter and the ``u(k-1)`` register see the applied,
saturated command). Weights (``weights="auto"``): ``(log10 rho, log10 q_dist)`` maximising the
loop's low-frequency gain (:func:`gpcpid.controllers.linear.low_frequency_gain`) subject to a
stable loop with ``Ms <= ms`` on the full-order plant and a bounded noise RMS of each command
(``noise_authority``), by the GPC-PID's deterministic search
(:func:`gpcpid.gpc.search.maximize`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.time_optimal import time_optimal
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.control.statespace import StateSpaceController, embed_channels
from gpcpid.controllers.linear import low_frequency_gain
from gpcpid.defaults import (
    DEFAULT_FULL_HORIZONS,
    DEFAULT_MS,
    DEFAULT_TS,
    MAX_CONTROL_HORIZON,
    MAX_FULL_ORDER_STATES,
    MAX_PREDICTION_HORIZON,
)
from gpcpid.errors import InputError, check_nonneg, check_positive, strict_int
from gpcpid.gpc.search import maximize
from gpcpid.lti.zoh import delayed_ss_mimo, zoh
from gpcpid.plant.roll import ACTUATOR_SETS, CHANNELS, RollPlant
from gpcpid.resources import check_full_order_size

__all__ = ["DEFAULT_FULL_HORIZONS", "FullGpc", "PredictionModel", "design_full_gpc",
           "prediction_model", "resolve_reference_model"]

_SEARCH_BOX = ((-10.0, 8.0), (-10.0, 0.0))
_NOISE_FLOOR = 1e-4
_Q_INPUT = 1e-6


@dataclass(frozen=True, eq=False)
class PredictionModel:
    """The augmented model ``(Aa, Ba, Ca)`` of the channels in use (module docstring), its
    disturbance state index ``nd`` and the plant-only part ``n_plant`` (states before ``d``)."""

    Aa: np.ndarray
    Ba: np.ndarray
    Ca: np.ndarray
    channels: tuple[str, ...]
    Ts: float

    @property
    def n(self) -> int:
        return int(self.Aa.shape[0])

    def predict(self, xa: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``y(k+1..k+p)`` from ``xa(k)`` and the inputs ``u`` (``(p, n_u)``, ``u(k+j)``)."""
        out = np.empty(u.shape[0])
        x = np.array(xa, dtype=float)
        for j in range(u.shape[0]):
            x = self.Aa @ x + self.Ba @ u[j]
            out[j] = float((self.Ca @ x)[0])
        return out


def prediction_model(plant: RollPlant, channels: tuple[str, ...], Ts: float
                     ) -> PredictionModel:
    """Exact augmented model of the full-order plant (module docstring)."""
    A, B, C, _ = plant.state_space()
    Ap, Bp, Cp = delayed_ss_mimo(A, B[:, :2], C[:1], Ts, plant.input_delays[:2])
    _, gd = zoh(A, B[:, 2:3], Ts)  # the moment has no delay
    n = Ap.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = Ap
    Aa[:8, n] = gd[:, 0]
    Aa[n, n] = 1.0
    cols = [CHANNELS.index(ch) for ch in channels]
    Ba = np.zeros((n + 1, len(cols)))
    Ba[:n] = Bp[:, cols]
    Ca = np.zeros((1, n + 1))
    Ca[0, :n] = Cp[0]
    return PredictionModel(Aa, Ba, Ca, tuple(channels), float(Ts))


def _kalman(model: PredictionModel, noise_var: float, q_dist: float) -> np.ndarray:
    from scipy.linalg import solve_discrete_are  # heavy: scipy.linalg, only for the filter

    n = model.n
    Qw = _Q_INPUT * (model.Ba @ model.Ba.T)
    Qw[n - 1, n - 1] += q_dist
    Qw += 1e-14 * np.eye(n)
    Rv = np.array([[max(noise_var, _NOISE_FLOOR)]])
    P = solve_discrete_are(model.Aa.T, model.Ca.T, Qw, Rv)
    return (P @ model.Ca.T / float((model.Ca @ P @ model.Ca.T)[0, 0] + Rv[0, 0]))[:, 0]


@dataclass(frozen=True, eq=False)
class FullGpc:
    """The full-order GPC: model, weights, prediction matrices, Kalman gain, gains.

    ``Psi`` (``(p, n)``), ``Gam`` (``(p, n_u p)`` from the inputs ``u(k..k+p-1)``, input-major)
    and ``S`` (``(n_u p, n_u m)``: inputs from the moves, hold after ``m``) give
    ``Y = Psi xa + Gam (1 u(k-1) + S ΔU)``; ``H``, ``Fx``, ``Fu``, ``Fr`` the QP
    ``J = ΔU' H ΔU + 2 ΔU' (Fx xa + Fu u(k-1) - Fr r) + const`` (:mod:`gpcpid.controllers.mpc`
    adds the constraints). ``L`` is the filter gain.
    """

    plant: RollPlant
    model: PredictionModel
    p: int
    m: int
    rho: float
    q_dist: float
    hold: float
    noise_var: float
    limits: tuple[float, ...]
    move_weights: tuple[float, ...]
    Psi: np.ndarray
    Gam: np.ndarray
    S: np.ndarray
    H: np.ndarray
    Fx: np.ndarray
    Fu: np.ndarray
    Fr: np.ndarray
    L: np.ndarray
    ms_target: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    reference_model: Any = None

    @property
    def channels(self) -> tuple[str, ...]:
        return self.model.channels

    @property
    def Ts(self) -> float:
        return self.model.Ts

    @property
    def nu(self) -> int:
        return len(self.channels)

    def moves(self, xa: np.ndarray, u_prev: np.ndarray, r: float) -> np.ndarray:
        """Unconstrained optimal ``ΔU`` (``(n_u m,)``, input-major)."""
        return -np.linalg.solve(self.H, self.Fx @ xa + self.Fu @ u_prev - self.Fr * r)

    def cost(self, dU: np.ndarray, xa: np.ndarray, u_prev: np.ndarray, r: float) -> float:
        """``J`` of the moves ``dU`` (module docstring), evaluated directly."""
        U = np.repeat(u_prev, self.p) + self.S @ dU
        Y = self.Psi @ xa + self.Gam @ U
        J = float(np.sum((Y - r) ** 2))
        dUi = dU.reshape(self.nu, self.m)
        for i in range(self.nu):
            J += self.rho * self.move_weights[i] * float(np.sum((dUi[i] / self.limits[i]) ** 2))
        if self.nu == 2:
            ut = U[self.p:]
            J += self.rho * self.hold * float(np.sum((ut / self.limits[1]) ** 2))
        return J

    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Kx, Ku, Kr)``: the first move ``Δu(k) = -Kx x̂(k|k) - Ku u(k-1) + Kr r``."""
        Hi = np.linalg.inv(self.H)
        rows = [i * self.m for i in range(self.nu)]
        M1 = Hi[rows]
        return M1 @ self.Fx, M1 @ self.Fu, M1 @ self.Fr

    def state_space_controller(self) -> StateSpaceController:
        """The unconstrained law as the simulator runs it (module docstring)."""
        md = self.model
        n, nu = md.n, self.nu
        Kx, Ku, Kr = self.gains()
        Lk = self.L.reshape(n, 1)
        IL = np.eye(n) - Lk @ md.Ca
        Cc = np.hstack([-Kx @ IL, np.eye(nu) - Ku])
        Dc = np.hstack([Kr.reshape(nu, 1), -(Kx @ Lk)])
        Bu = np.vstack([md.Ba, np.eye(nu)])
        Ac = np.zeros((n + nu, n + nu))
        Ac[:n, :n] = md.Aa @ IL
        Ac += Bu @ Cc
        Bc = np.zeros((n + nu, 2))
        Bc[:n, 1] = (md.Aa @ Lk)[:, 0]
        Bc += Bu @ Dc
        C2, D2, K2 = embed_channels(Cc, Dc, Bu, self.channels)
        return StateSpaceController(self.Ts, Ac, Bc, C2, D2, K=K2, channels=self.channels,
                                    name="full-gpc", info=self.to_info(),
                                    reference_model=self.reference_model)

    def to_info(self) -> dict[str, Any]:
        return {"p": self.p, "m": self.m, "rho": self.rho, "q_dist": self.q_dist,
                "hold": self.hold, "noise_var": self.noise_var,
                "move_weights": list(self.move_weights), "ms_target": self.ms_target,
                "disturbance_model": "constant roll moment on the body (input disturbance)",
                "estimator": "current-form steady-state Kalman filter", **self.info}


def _build(plant: RollPlant, model: PredictionModel, p: int, m: int, rho: float, q_dist: float,
           hold: float, noise_var: float, limits: list[float], mw: list[float],
           pre: tuple[np.ndarray, ...] | None = None) -> FullGpc:
    nu = len(model.channels)
    if pre is None:
        pre = _prediction(model, p, m)
    Psi, Gam, S, G = pre
    Rd = np.zeros(nu * m)
    for i in range(nu):
        Rd[i * m:(i + 1) * m] = rho * mw[i] / limits[i] ** 2
    H = G.T @ G + np.diag(Rd)
    Fx = G.T @ Psi
    ones = np.zeros((nu * p, nu))
    for i in range(nu):
        ones[i * p:(i + 1) * p, i] = 1.0
    Fu = G.T @ Gam @ ones
    Fr = G.T @ np.ones(p)
    if nu == 2 and hold > 0:
        St = S[p:]
        wt = rho * hold / limits[1] ** 2
        H = H + wt * St.T @ St
        Fu = Fu + wt * St.T @ ones[p:]
    L = _kalman(model, noise_var, q_dist)
    return FullGpc(plant=plant, model=model, p=p, m=m, rho=rho, q_dist=q_dist, hold=hold,
                   noise_var=noise_var, limits=tuple(limits), move_weights=tuple(mw),
                   Psi=Psi, Gam=Gam, S=S, H=H, Fx=Fx, Fu=Fu, Fr=Fr, L=L)


def _prediction(model: PredictionModel, p: int, m: int) -> tuple[np.ndarray, ...]:
    n, nu = model.n, model.Ba.shape[1]
    Psi = np.empty((p, n))
    CA = [model.Ca[0]]  # Ca Aa^j
    for _ in range(p):
        CA.append(CA[-1] @ model.Aa)
    for l in range(p):
        Psi[l] = CA[l + 1]
    h = np.array([[CA[j] @ model.Ba[:, i] for i in range(nu)] for j in range(p)])  # (p, nu)
    Gam = np.zeros((p, nu * p))
    for l in range(p):  # y(k+l+1) = ... + sum_{j<=l} Ca Aa^{l-j} Ba u(k+j)
        for j in range(l + 1):
            Gam[l, [i * p + j for i in range(nu)]] = h[l - j]
    S = np.zeros((nu * p, nu * m))
    for i in range(nu):
        for j in range(p):
            S[i * p + j, i * m:i * m + min(j, m - 1) + 1] = 1.0
    return Psi, Gam, S, Gam @ S


def design_full_gpc(plant: RollPlant, actuators: str = "both", *, Ts: float = DEFAULT_TS,
                    p: int | None = None, m: int | None = None, weights: str = "auto",
                    ms: float = DEFAULT_MS, rho: float | None = None, q_dist: float | None = None,
                    hold: float = 0.01, noise_var: float = 0.09,
                    move_weights: tuple[float, float] | None = None,
                    noise_authority: float = 0.25,
                    reference_model: Any = "auto") -> FullGpc:
    """Design the full-order GPC (module docstring).

    Parameters
    ----------
    plant : RollPlant
    actuators : {"both", "fin", "thruster"}
    Ts : float
    p, m : int, optional
        Horizons (default :data:`DEFAULT_FULL_HORIZONS`).
    weights : {"auto", "manual"}
        ``"auto"``: ``rho`` and ``q_dist`` from the ``Ms``-constrained search; ``"manual"``:
        the given ``rho`` (default 1) and ``q_dist`` (default 1e-6).
    ms : float
        ``Ms`` target of the automatic weights.
    hold : float
        Relative weight of the thruster's level (both actuators).
    noise_var : float
        Sensor-noise variance [deg^2] the Kalman filter assumes; the automatic weights also
        require each command's closed-loop noise RMS under that noise to stay below
        ``noise_authority`` times the actuator's limit (as the GPC-PID's noise constraint:
        noise must not hold the actuators in saturation; without it the search drives the
        move weight to zero, a loop that is linear-robust but chatters between the limits).
    move_weights : (float, float), optional
        Relative move weights ``w_i`` (default 1 each).
    reference_model : "auto", ReferenceModel or None
        ``"auto"``: the one the GPC-PID autopilot would use on this plant (half the
        actuators' authority); the controller then sees its trajectory.
    """
    if actuators not in ACTUATOR_SETS:
        raise InputError("actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)
    chans = tuple(ACTUATOR_SETS[actuators])
    Ts = check_positive("Ts", Ts)
    check_full_order_size(plant, actuators, Ts, "Ts", MAX_FULL_ORDER_STATES)  # before any work
    p0, m0 = DEFAULT_FULL_HORIZONS
    p = strict_int("p", p0 if p is None else p, 1, MAX_PREDICTION_HORIZON)
    m = strict_int("m", m0 if m is None else m, 1, MAX_CONTROL_HORIZON)
    if m > p:
        raise InputError("m", f"control horizon must be <= prediction horizon p={p}", m)
    if weights not in ("auto", "manual"):
        raise InputError("weights", "must be 'auto' or 'manual'", weights)
    nv = check_nonneg("noise_var", noise_var)
    hold = check_nonneg("hold", hold)
    lims = [plant.actuator(ch).limit for ch in chans]
    lims = [u if math.isfinite(u) and u > 0 else 1.0 for u in lims]
    mw = [1.0] * len(chans) if move_weights is None else [float(w) for w in move_weights]
    if len(mw) != len(chans) or not all(math.isfinite(w) and w > 0 for w in mw):
        raise InputError("move_weights", f"need {len(chans)} finite numbers > 0", move_weights)
    model = prediction_model(plant, chans, Ts)
    pre = _prediction(model, p, m)
    info: dict[str, Any] = {}
    if weights == "manual":
        rho_ = check_positive("rho", 1.0 if rho is None else rho)
        qd = check_positive("q_dist", 1e-6 if q_dist is None else q_dist)
        g = _build(plant, model, p, m, rho_, qd, hold, nv, lims, mw, pre)
    else:
        ms = check_positive("ms", ms)
        lm = LoopModel.from_roll(plant, list(chans), Ts)
        caps = check_positive("noise_authority", noise_authority) * np.array(lims)

        def objective(x: np.ndarray) -> tuple[bool, float, float]:
            g = _build(plant, model, p, m, 10.0 ** x[0], 10.0 ** x[1], hold, nv, lims, mw,
                       pre)
            ss = g.state_space_controller()
            ok, msv = lm.feasible_response(ss.feedback_response(lm.w), ms,
                                           ss=ss.feedback_ss(),
                                           noise=(max(nv, _NOISE_FLOOR), caps))
            if not ok:
                return False, -math.inf, msv
            return True, low_frequency_gain(ss, lm), msv

        res = maximize(objective, [b[0] for b in _SEARCH_BOX], [b[1] for b in _SEARCH_BOX],
                       step=2.0, tol=1.0 / 16.0)
        if res.x is None:
            raise InputError("ms", f"no full-order GPC weights give a stable loop with Ms <= "
                             f"{ms:g} (best Ms reached {res.best_ms:.4g}); raise the target")
        g = _build(plant, model, p, m, 10.0 ** res.x[0], 10.0 ** res.x[1], hold, nv, lims, mw,
                   pre)
        info = {"weights": "auto", "evaluations": res.evaluations,
                "low_frequency_gain": res.value}
    rm = resolve_reference_model(plant, chans, reference_model)
    return dataclasses.replace(g, ms_target=ms if weights == "auto" else None, info=info,
                               reference_model=rm)


def resolve_reference_model(plant: RollPlant, chans: tuple[str, ...], spec: Any) -> Any:
    """``spec`` (a :class:`~gpcpid.control.reference_model.ReferenceModel` or None) or, for
    ``"auto"``, the reference model of the autopilot (half the actuators' authority; None when
    the plant has no time-optimal bound)."""
    if spec is None or isinstance(spec, ReferenceModel):
        return spec
    if spec != "auto":
        raise InputError("reference_model", "must be 'auto', a ReferenceModel or None", spec)
    try:
        m_max = time_optimal(plant, 20.0, chans).m_max
    except InputError:
        return None
    return ReferenceModel(0.5 * m_max, None)
