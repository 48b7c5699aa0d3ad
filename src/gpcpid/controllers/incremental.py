"""Incremental GPC: the CARIMA model of the reduced channel(s), a cost on the move ``Δu``,
integral action built in (no integral weight).

Model (each actuator ``i`` in use: its reduced, ZOH-discretised channel
``(b1 z + b2)/(z^2 + a1 z + a2) z^{-h}`` of :mod:`gpcpid.gpc.channel`; with two actuators the
channels share ``a1, a2``, one rigid body), in incremental (CARIMA, integrated-noise) form::

    Δy(k+1) = -a1 Δy(k) - a2 Δy(k-1) + sum_i b1_i Δu_i(k-h_i) + b2_i Δu_i(k-h_i-1)

``numerator="lump"`` (default, as the GPC-PID) uses ``(b1 + b2) z`` (same DC gain). Every
quantity the prediction needs is known at time ``k``: ``y(k), y(k-1), y(k-2)``, the past moves
still in the dead time and the last commands, so the "state" ``ζ(k)`` is made of measured
outputs and past inputs (no observer). Cost over ``p`` steps with ``m`` moves per actuator::

    J = sum_{l=1..p} ((y(k+l) - r)^2 + q_rate Δy(k+l)^2) / beta^2
        + lam sum_i w_i sum_{j<m} (Δu_i(k+j) / ulim_i)^2
        + lam hold sum_{l<p} (u_thruster(k+l) / ulim_thruster)^2        (two actuators)

``beta = sum_i |b1_i + b2_i| ulim_i`` (the joint GPC-PID's normalisation: the cost is
invariant to the channel gains); ``q_rate`` weighs the rate of the error (``Δe = -Δy``), the
GPC-PID's damping term: without it the law on the reduced model is near dead-beat and
destabilises the full-order plant for every ``lam``. A constant command costs nothing, so the
law is offset-free with no integral weight: at rest ``Δu = 0`` needs ``y = r``. ``hold`` (two
actuators) makes the fin hold the steady state, as the GPC-PID's shared integral on the fin
does.

The receding-horizon law is ``Δu(k) = -K ζ(k) + Kr r(k)``: a linear controller
(:meth:`IncrementalGpc.state_space_controller`; state: ``y(k-1), y(k-2)``, the past moves in
the dead time, ``u(k-1)``; anti-windup in the observer form: the move and command registers
hold the applied, saturated command, the classic anti-windup of velocity-form controllers).

PID form (:meth:`IncrementalGpc.pid_form`): one actuator, ``numerator="lump"`` and ``h = 0``
make ``ζ = [y(k), y(k-1), y(k-2)]`` and the law ``Δu = kr r - k0 y(k) - k1 y(k-1) - k2 y(k-2)``,
``kr = k0 + k1 + k2``, which IS the velocity-form PID ``Δu = Ki e(k) - Kp Δy(k) - Kd Δ²y(k)``
(``Kd = k2``, ``Kp = -k1 - 2 k2``, ``Ki = kr``), i.e. the project's
:class:`~gpcpid.control.pid.DiscretePid` with ``kp = Kp + Ki``, set-point weight ``Ki / (Kp + Ki)``,
``ki = Ki / Ts``, ``kd = Kd Ts``, ``tf = 0``, derivative on the measurement: exact. With a dead
time (``h > 0``), ``numerator="exact"`` or two actuators the law also feeds back past moves;
the PID form then drops those terms and is **truncated** (``exact: false``; reported, not
run): the controller that runs is the full linear law.

Weights (``weights="auto"``): ``(log10 lam, log10 q_rate)`` (and the horizons among the
paper's ``(30, 6)`` and ``(80, 4)``) maximising the loop's low-frequency gain subject to a
stable loop, ``Ms <= ms`` on the FULL-order plant and, when ``noise_var > 0`` (default 0, as
the GPC-PID's), each command's noise RMS under ``noise_var`` below ``noise_authority`` times
its limit (the GPC-PID's search, :func:`gpcpid.gpc.search.maximize`). The law differences
the raw measurement (``Δ²y`` terms, no observer polynomial ``T``): its noise gain is high, and
with the noise constraint at the scenario's variance 0.09 no weight is feasible on the roll
channel; a ``T`` filter (Clarke & Mohtadi 1989) is the known remedy, not implemented here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.statespace import StateSpaceController, embed_channels
from gpcpid.controllers.full_gpc import resolve_reference_model
from gpcpid.controllers.linear import low_frequency_gain
from gpcpid.defaults import (
    DEFAULT_MS,
    DEFAULT_TS,
    MAX_CONTROL_HORIZON,
    MAX_PREDICTION_HORIZON,
)
from gpcpid.errors import InputError, check_nonneg, check_positive, strict_int
from gpcpid.gpc.channel import DiscreteModel, reduce_and_discretize
from gpcpid.gpc.search import maximize
from gpcpid.plant.roll import ACTUATOR_SETS, RollPlant

__all__ = ["IncrementalGpc", "design_incremental", "incremental_gpc"]

_HORIZONS = ((30, 6), (80, 4))
_BOX = ((-10.0, 10.0), (-4.0, 8.0))  # log10 lam, log10 q_rate


@dataclass(frozen=True, eq=False)
class IncrementalGpc:
    """The incremental GPC of one or two channels (module docstring).

    ``Az, Bz, Cz``: the known-state model ``ζ(k+1) = Az ζ(k) + Bz Δu(k)``, ``y = Cz ζ`` with
    ``ζ = [y(k), y(k-1), y(k-2), moves in the dead time..., u(k-1) per channel]``; ``K``
    (``(n_u, nζ)``) and ``Kr`` (``(n_u,)``) the first move ``Δu = -K ζ + Kr r``; ``H, F, Fr``
    the cost ``ΔU' H ΔU + 2 ΔU' (F ζ - Fr r) + const``.
    """

    models: tuple[DiscreteModel, ...]
    channels: tuple[str, ...]
    p: int
    m: int
    lam: float
    q_rate: float
    hold: float
    numerator: str
    limits: tuple[float, ...]
    Az: np.ndarray
    Bz: np.ndarray
    Cz: np.ndarray
    H: np.ndarray
    F: np.ndarray
    Fr: np.ndarray
    K: np.ndarray
    Kr: np.ndarray
    regs: tuple[tuple[int, int], ...]
    info: dict[str, Any] = field(default_factory=dict)
    reference_model: Any = None

    @property
    def Ts(self) -> float:
        return self.models[0].Ts

    @property
    def nu(self) -> int:
        return len(self.channels)

    def cost(self, dU: np.ndarray, zeta: np.ndarray, r: float) -> float:
        """``J`` (module docstring) by direct simulation of the incremental model."""
        dUi = dU.reshape(self.nu, self.m)
        z = np.array(zeta, dtype=float)
        beta = self.beta
        J = 0.0
        for i in range(self.nu):
            J += self.lam * self.w[i] * float(np.sum((dUi[i] / self.limits[i]) ** 2))
        for l in range(self.p):
            du = np.array([dUi[i, l] if l < self.m else 0.0 for i in range(self.nu)])
            y0 = float(self.Cz @ z)
            z = self.Az @ z + self.Bz @ du
            y1 = float(self.Cz @ z)
            J += ((y1 - r) ** 2 + self.q_rate * (y1 - y0) ** 2) / beta**2
            if self.nu == 2 and self.hold > 0:
                J += self.lam * self.hold * (z[self.u_index(1)] / self.limits[1]) ** 2
        return J

    @property
    def beta(self) -> float:
        return float(sum(abs(dm.b1 + dm.b2) * u for dm, u in zip(self.models, self.limits,
                                                                 strict=True)))

    @property
    def w(self) -> tuple[float, ...]:
        return tuple(self.info.get("move_weights", [1.0] * self.nu))

    def u_index(self, i: int) -> int:
        """Index of ``u_i(k-1)`` in ``ζ``."""
        return self.Az.shape[0] - self.nu + i

    def moves(self, zeta: np.ndarray, r: float) -> np.ndarray:
        return -np.linalg.solve(self.H, self.F @ zeta - self.Fr * r)

    def state_space_controller(self) -> StateSpaceController:
        """The law from ``[r, y]`` to the commands (module docstring). State
        ``ξ = ζ[1:]`` (``y(k-1), y(k-2)``, move registers, ``u(k-1)``)."""
        nz, nu = self.Az.shape[0], self.nu
        n = nz - 1
        # ζ(k) = [y(k); ξ(k)];  Δu = -K ζ + Kr r;  u = u_prev + Δu
        Ky, Kxi = self.K[:, 0], self.K[:, 1:]
        Sel = np.zeros((nu, n))
        for i in range(nu):
            Sel[i, self.u_index(i) - 1] = 1.0
        Cc = Sel - Kxi
        Dc = np.column_stack([self.Kr, -Ky])
        # ξ(k+1): y(k-1)+ = y(k), y(k-2)+ = y(k-1), registers shift, Δu enters, u_prev+ = u
        Ac = np.zeros((n, n))
        Bc = np.zeros((n, 2))
        Bc[0, 1] = 1.0  # y(k-1) <- y(k)
        Ac[1, 0] = 1.0  # y(k-2) <- y(k-1)
        Kaw = np.zeros((n, nu))
        for i, (a, b) in enumerate(self.regs):
            if b > a:  # Δu_i(k-1) <- Δu_i(k) = u - u_prev, then shift
                Ac[a - 1] += Cc[i] - Sel[i]
                Bc[a - 1] += Dc[i]
                Kaw[a - 1, i] = 1.0
                for j in range(a + 1, b):
                    Ac[j - 1, j - 2] = 1.0
            j = self.u_index(i) - 1
            Ac[j] += Cc[i]
            Bc[j] += Dc[i]
            Kaw[j, i] = 1.0
        C2, D2, K2 = embed_channels(Cc, Dc, Kaw, self.channels)
        return StateSpaceController(self.Ts, Ac, Bc, C2, D2, K=K2, channels=self.channels,
                                    name="incremental", info=self.to_info(),
                                    reference_model=self.reference_model)

    def pid_form(self) -> dict[str, Any]:
        """The velocity-form PID read off the law (module docstring): ``{"exact", "dropped",
        "pid": {channel: DiscretePid}}``; ``dropped`` the largest gain of the terms a PID
        cannot hold (past moves, other commands), 0 when exact."""
        out: dict[str, Any] = {}
        dropped = 0.0
        for i, ch in enumerate(self.channels):
            k0, k1, k2 = (float(x) for x in self.K[i, :3])
            rest = np.delete(self.K[i], [0, 1, 2])
            dropped = max(dropped, float(np.max(np.abs(rest))) if rest.size else 0.0)
            # offset-free law: kr = k0 + k1 + k2 (what the PID's Ki must equal)
            dropped = max(dropped, abs(k0 + k1 + k2 - float(self.Kr[i])))
            Kd, Kp = k2, -k1 - 2.0 * k2
            Ki = float(self.Kr[i])
            Ts = self.Ts
            kp = Kp + Ki
            b = Ki / kp if kp != 0 else 1.0
            out[ch] = DiscretePid(PidGains(kp, Ki / Ts, Kd * Ts, 0.0), Ts, setpoint_weight=b)
        exact = self.nu == 1 and self.Az.shape[0] == 4 and dropped <= 1e-12 * float(
            np.max(np.abs(self.K)))
        return {"exact": bool(exact), "dropped": dropped, "pid": out}

    def to_info(self) -> dict[str, Any]:
        pf = self.pid_form()
        return {"p": self.p, "m": self.m, "lam": self.lam, "q_rate": self.q_rate,
                "hold": self.hold,
                "numerator": self.numerator,
                "models": {ch: dm.to_dict() for ch, dm in zip(self.channels, self.models,
                                                               strict=True)},
                "pid_form": {"exact": pf["exact"], "dropped_gain": pf["dropped"],
                             "gains": {ch: pid.gains.to_dict() for ch, pid in pf["pid"].items()},
                             "setpoint_weight": {ch: pid.setpoint_weight
                                                 for ch, pid in pf["pid"].items()}},
                **{k: v for k, v in self.info.items() if k != "move_weights"},
                "move_weights": list(self.w)}


def _model(models: list[DiscreteModel], numerator: str
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]]]:
    nu = len(models)
    a1, a2 = models[0].a1, models[0].a2
    taps = []  # per channel: {delay in samples: coefficient}
    for dm in models:
        if numerator == "lump":
            taps.append({dm.h: dm.b1 + dm.b2})
        else:
            taps.append({dm.h: dm.b1, dm.h + 1: dm.b2})
    regs = []
    n = 3
    for t in taps:
        depth = max(t)
        regs.append((n, n + depth))  # Δu_i(k-1) .. Δu_i(k-depth) at [n, n + depth)
        n += depth
    nz = n + nu
    Az = np.zeros((nz, nz))
    Bz = np.zeros((nz, nu))
    Az[0, 0], Az[0, 1], Az[0, 2] = 1.0 - a1, a1 - a2, a2
    Az[1, 0] = 1.0
    Az[2, 1] = 1.0
    for i, t in enumerate(taps):
        a, b = regs[i]
        for d, c in t.items():
            if d == 0:
                Bz[0, i] += c
            else:
                Az[0, a + d - 1] += c
        if b > a:
            Bz[a, i] = 1.0
            for j in range(a + 1, b):
                Az[j, j - 1] = 1.0
        ui = n + i
        Az[ui, ui] = 1.0
        Bz[ui, i] = 1.0
    Cz = np.zeros(nz)
    Cz[0] = 1.0
    return Az, Bz, Cz, regs


def incremental_gpc(models: list[DiscreteModel], channels: tuple[str, ...], *, p: int, m: int,
                    lam: float, q_rate: float = 0.0, hold: float = 0.01,
                    numerator: str = "lump",
                    limits: list[float] | None = None,
                    move_weights: list[float] | None = None) -> IncrementalGpc:
    """The incremental GPC for given models and weights (module docstring)."""
    nu = len(models)
    if nu != len(channels) or nu not in (1, 2):
        raise InputError("channels", "one or two channels, one model each")
    if numerator not in ("lump", "exact"):
        raise InputError("numerator", "must be 'lump' or 'exact'", numerator)
    if nu == 2 and not (math.isclose(models[0].a1, models[1].a1, rel_tol=1e-9)
                        and math.isclose(models[0].a2, models[1].a2, rel_tol=1e-9)):
        raise InputError("reduction", "two channels need shared reduced poles (one body)")
    lims = [1.0] * nu if limits is None else [u if math.isfinite(u) and u > 0 else 1.0
                                              for u in limits]
    w = [1.0] * nu if move_weights is None else [float(x) for x in move_weights]
    Az, Bz, Cz, regs = _model(models, numerator)
    nz = Az.shape[0]
    beta = float(sum(abs(dm.b1 + dm.b2) * u for dm, u in zip(models, lims, strict=True)))
    # predictions y(k+l) = Cz Az^l ζ + sum_j Cz Az^{l-1-j} Bz Δu(k+j), l = 1..p
    Pz = np.empty((p, nz))
    h = np.empty((p, nu))
    v = Cz.copy()
    for l in range(p):
        h[l] = v @ Bz
        v = v @ Az
        Pz[l] = v
    G = np.zeros((p, nu * m))
    for l in range(p):
        for j in range(min(l + 1, m)):
            G[l, [i * m + j for i in range(nu)]] = h[l - j]
    H = G.T @ G / beta**2
    F = G.T @ Pz / beta**2
    Fr = G.T @ np.ones(p) / beta**2
    if q_rate > 0:  # Δy(k+l) = y(k+l) - y(k+l-1), y(k) = Cz ζ
        Pd = Pz - np.vstack([Cz, Pz[:-1]])
        Gd = G - np.vstack([np.zeros((1, G.shape[1])), G[:-1]])
        H += q_rate * Gd.T @ Gd / beta**2
        F += q_rate * Gd.T @ Pd / beta**2
    H[np.diag_indices_from(H)] += np.repeat([lam * w[i] / lims[i] ** 2 for i in range(nu)], m)
    if nu == 2 and hold > 0:
        # u_t(k+l) = u_t(k-1) + sum_{j<=min(l, m-1)} Δu_t(k+j), l = 0..p-1
        St = np.zeros((p, nu * m))
        for l in range(p):
            St[l, m:m + min(l, m - 1) + 1] = 1.0
        e = np.zeros((p, nz))
        e[:, nz - nu + 1] = 1.0
        wt = lam * hold / lims[1] ** 2
        H += wt * St.T @ St
        F += wt * St.T @ e
    Hi = np.linalg.inv(H)
    rows = [i * m for i in range(nu)]
    K = Hi[rows] @ F
    Kr = Hi[rows] @ Fr
    return IncrementalGpc(models=tuple(models), channels=tuple(channels), p=p, m=m, lam=lam,
                          q_rate=q_rate, hold=hold, numerator=numerator, limits=tuple(lims),
                          Az=Az, Bz=Bz, Cz=Cz, H=H, F=F, Fr=Fr, K=K, Kr=Kr, regs=tuple(regs),
                          info={"move_weights": w})


def design_incremental(plant: RollPlant, actuators: str = "both", *, Ts: float = DEFAULT_TS,
                       p: int | None = None, m: int | None = None, weights: str = "auto",
                       ms: float = DEFAULT_MS, lam: float | None = None,
                       q_rate: float | None = None, hold: float = 0.01,
                       numerator: str = "lump", noise_var: float = 0.0,
                       noise_authority: float = 0.25, reduction: str = "dominant",
                       move_weights: tuple[float, float] | None = None,
                       reference_model: Any = "auto") -> IncrementalGpc:
    """Design the incremental GPC of the actuators in use (module docstring); ``lam`` and
    ``q_rate`` with ``weights="manual"`` (defaults 1 and 0)."""
    if actuators not in ACTUATOR_SETS:
        raise InputError("actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)
    chans = tuple(ACTUATOR_SETS[actuators])
    Ts = check_positive("Ts", Ts)
    if weights not in ("auto", "manual"):
        raise InputError("weights", "must be 'auto' or 'manual'", weights)
    if (p is None) != (m is None):
        raise InputError("p/m", "give both horizons or neither")
    horizons = list(_HORIZONS) if p is None else [
        (strict_int("p", p, 1, MAX_PREDICTION_HORIZON),
         strict_int("m", m, 1, MAX_CONTROL_HORIZON))]
    for hp, hm in horizons:
        if hm > hp:
            raise InputError("m", f"control horizon must be <= prediction horizon p={hp}", hm)
    nv = check_nonneg("noise_var", noise_var)
    models = []
    for ch in chans:
        G, L = plant.channel(ch)
        models.append(reduce_and_discretize(np.asarray(G.num[0][0]), np.asarray(G.den[0][0]),
                                            L, Ts, reduction, None, "round")[1])
    lims = [plant.actuator(ch).limit for ch in chans]
    mw = None if move_weights is None else list(move_weights)
    info: dict[str, Any]
    if weights == "manual":
        hp, hm = horizons[0]
        g = incremental_gpc(models, chans, p=hp, m=hm,
                            lam=check_positive("lam", 1.0 if lam is None else lam),
                            q_rate=check_nonneg("q_rate", 0.0 if q_rate is None else q_rate),
                            hold=hold, numerator=numerator, limits=lims, move_weights=mw)
        info = {"weights": "manual"}
    else:
        ms = check_positive("ms", ms)
        lm = LoopModel.from_roll(plant, list(chans), Ts)
        caps = check_positive("noise_authority", noise_authority) * np.array(
            [u if math.isfinite(u) else 1e300 for u in lims])
        best = None
        n_eval = 0
        best_ms = math.inf
        for hp, hm in horizons:
            def objective(x: np.ndarray, hp: int = hp, hm: int = hm
                          ) -> tuple[bool, float, float]:
                g = incremental_gpc(models, chans, p=hp, m=hm, lam=10.0 ** x[0],
                                    q_rate=10.0 ** x[1], hold=hold, numerator=numerator,
                                    limits=lims, move_weights=mw)
                ss = g.state_space_controller()
                ok, msv = lm.feasible_response(ss.feedback_response(lm.w), ms,
                                               ss=ss.feedback_ss(), noise=(nv, caps))
                if not ok:
                    return False, -math.inf, msv
                return True, low_frequency_gain(ss, lm), msv

            res = maximize(objective, [b[0] for b in _BOX], [b[1] for b in _BOX], step=2.0,
                           tol=1.0 / 16.0)
            n_eval += res.evaluations
            best_ms = min(best_ms, res.best_ms)
            if res.x is not None and (best is None or res.value > best[0]):
                best = (res.value, res.x, hp, hm)
        if best is None:
            raise InputError("ms", f"no incremental GPC weight gives a stable loop with Ms <= "
                             f"{ms:g} (best Ms reached {best_ms:.4g}); raise the target")
        _, x, hp, hm = best
        g = incremental_gpc(models, chans, p=hp, m=hm, lam=10.0 ** x[0], q_rate=10.0 ** x[1],
                            hold=hold, numerator=numerator, limits=lims, move_weights=mw)
        info = {"weights": "auto", "ms_target": ms, "evaluations": n_eval,
                "low_frequency_gain": best[0], "noise_var": nv}
    rm = resolve_reference_model(plant, chans, reference_model)
    return dataclasses.replace(g, info={**g.info, **info}, reference_model=rm)
