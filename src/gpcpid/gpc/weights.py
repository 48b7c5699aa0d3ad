"""GPC weights from a robustness specification, and the joint design of two actuators.

Normalised weights (the search's coordinates ``x = (log10 rho, log10 q_integral,
log10 q_rate)``)::

    Q = (diag(0, 1, q_integral) + q_rate [[1, -1, 0], [-1, 1, 0], [0, 0, 0]]) / beta^2
    R_i = rho * w_i / ulim_i^2

i.e. the cost weighs the error ``e(k)``, its sum ``theta(k)`` (the integral) and its change
``e(k) - e(k-1)`` (a damping term: the rate of the error), each relative to the move cost.

* one channel: ``beta = b1 + b2`` (the discrete input effectiveness), ``ulim = 1``: the
  manual weights ``q_scale="normalized"`` with ``kappa = 1`` and ``R = rho``;
* joint (both actuators in one cost): ``beta = sum_i (b1 + b2)_i ulim_i`` and each move is
  counted in units of that actuator's limit ``ulim_i``, i.e. of its own authority (limit times
  effectiveness): the cost of delivering a roll moment with actuator ``i`` falls with the
  square of its authority, so the split follows what each actuator can do. ``w_i`` are
  relative move weights (1 by default).

For a candidate ``x`` the gains are computed by the GPC (:func:`gpcpid.gpc.law.gpc_pid` or
:func:`gpcpid.gpc.law.gpc_gain_multi`), turned into the controllers that run (pair mode:
the integral moved onto the primary actuator), and the loop is checked on the full-order plant
(:class:`gpcpid.analysis.loop_model.LoopModel`). :func:`search_gpc` returns the ``x`` with the
largest integral gain subject to ``stable`` and ``Ms <= ms_target``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.analysis.specification import (
    LoopSpecification,
    ScreenResult,
    noise_ratio,
    screen_specification,
)
from gpcpid.control.pid import PidGains, loop_controller
from gpcpid.defaults import FILTER_TF_BOX
from gpcpid.errors import InputError, check_finite, check_positive, check_psd
from gpcpid.gpc.integral import integral_on, pair_integral
from gpcpid.gpc.law import GpcPid, gpc_gain_multi, gpc_multi_matrices, gpc_pid
from gpcpid.gpc.search import maximize

__all__ = [
    "SEARCH_BOX",
    "GpcProblem",
    "TuningInfo",
    "design_gains",
    "filter_response",
    "joint_gpc",
    "lightest_filter",
    "manual_q",
    "normalised_weights",
    "pid_cy",
    "search_gpc",
    "search_weights",
]

# search box in decades: log10 rho, log10 q_integral, log10 q_rate
SEARCH_BOX = ((-4.0, 12.0), (-9.0, 4.0), (-4.0, 8.0))
SEARCH_STEP = 2.0
SEARCH_STARTS = 4
"""Compass searches per horizon pair, from the best feasible grid points
(:func:`gpcpid.gpc.search.maximize`'s ``starts``): with one, some flight conditions of the
paper's envelope ended at a feasible but poor local optimum (ki 0.024 against 2.43 at qbar
1416 Pa, 571 m/s; docs/assumptions.md)."""
FILTER_BISECTIONS = 10
"""Bisections of ``log10 Tf`` over :data:`gpcpid.defaults.FILTER_TF_BOX` when the measurement
filter is designed (to 1/300 of a decade)."""
_RATE = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class TuningInfo:
    """How the weights were chosen and the robustness reached (``"tuning"`` in the JSON).

    ``ki`` is the loop's integral gain [command units/(deg s)] in units of the actuator that
    holds the integral (the only channel for one actuator); ``rho`` and ``q_integral`` the
    normalised weights (module docstring); ``ms``/``mt`` on the full-order loop broken at the
    sensor.
    """

    weights: str
    ms_target: float | None
    ms: float
    mt: float
    ki: float
    rho: float | None = None
    q_integral: float | None = None
    q_rate: float | None = None
    p: int | None = None
    m: int | None = None
    evaluations: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"weights": self.weights, "ms_target": self.ms_target, "ms": self.ms,
                "mt": self.mt, "ki": self.ki, "rho": self.rho, "q_integral": self.q_integral,
                "q_rate": self.q_rate, "p": self.p, "m": self.m, "evaluations": self.evaluations}


def _F(a1: float, a2: float) -> np.ndarray:
    return np.array([[0.0, 1.0, 0.0], [-a2, -a1, 0.0], [0.0, 1.0, 1.0]])


def joint_gpc(models: Sequence[Any], *, p: int, m: int, Q: np.ndarray, Rs: Sequence[float],
              tau_f: float, tail: str = "hold") -> list[GpcPid]:
    """GPC-based PIDs of several actuators from ONE cost on the shared error model.

    ``models`` are the channels' :class:`gpcpid.gpc.channel.DiscreteModel` (same ``a1, a2``: one
    rigid body); the numerators are lumped (``b1 + b2``). Row ``i`` of the joint gain ``D``
    (:func:`gpcpid.gpc.law.gpc_gain_multi`) is shifted by that channel's own dead time,
    ``K_i = D_i F^{h_i}``, and read as a PID by eq. 24.
    """
    a1, a2 = models[0].a1, models[0].a2
    for dm in models[1:]:
        if not (math.isclose(dm.a1, a1, rel_tol=1e-9, abs_tol=1e-12)
                and math.isclose(dm.a2, a2, rel_tol=1e-9, abs_tol=1e-12)):
            raise InputError("allocation", "'joint' needs channels that share their reduced "
                             "poles (one rigid body); use reduction='dominant' or "
                             "allocation='independent'")
    bs = [dm.b1 + dm.b2 for dm in models]
    if any(b == 0 for b in bs):
        raise InputError("b1+b2", "a channel's discrete model has zero gain; cannot design")
    D = gpc_gain_multi(a1, a2, bs, p, m, Q, Rs, tail)
    F = _F(a1, a2)
    out = []
    for i, dm in enumerate(models):
        K = D[i] @ np.linalg.matrix_power(F, dm.h)
        K1, K2, K3 = (float(x) for x in K)
        out.append(GpcPid(D=D[i].copy(), K=K, Kp=-(K1 + K2), Ki=-K3, Kd=K1, Ts=dm.Ts,
                          tau_f=float(tau_f), post=0.0, b1_design=bs[i]))
    return out


def normalised_weights(models: Sequence[Any], x: Sequence[float], *, joint: bool,
                       limits: Sequence[float] | None = None,
                       move_weights: Sequence[float] | None = None
                       ) -> tuple[list[np.ndarray], list[float]]:
    """``(Q per channel, R per channel)`` for the normalised coordinates ``x`` (module
    docstring); for a joint design every channel gets the same ``Q``."""
    rho, qi = 10.0 ** float(x[0]), 10.0 ** float(x[1])
    qd = 10.0 ** float(x[2]) if len(x) > 2 else 0.0
    base = np.diag([0.0, 1.0, qi]) + qd * _RATE
    n = len(models)
    lims = [1.0] * n if limits is None else [(u if math.isfinite(u) and u > 0 else 1.0)
                                             for u in limits]
    wts = [1.0] * n if move_weights is None else list(move_weights)
    bs = [dm.b1 + dm.b2 for dm in models]
    if joint:
        beta = sum(abs(b) * u for b, u in zip(bs, lims, strict=True))
        Q = base / beta**2
        return [Q] * n, [rho * w / u**2 for w, u in zip(wts, lims, strict=True)]
    return [base / b**2 for b in bs], [rho * w for w in wts]


def design_gains(models: Sequence[Any], x: Sequence[float], *, p: int, m: int, joint: bool,
                 tau_f: float, tail: str = "hold", numerator: str = "lump",
                 limits: Sequence[float] | None = None,
                 move_weights: Sequence[float] | None = None
                 ) -> tuple[list[GpcPid], list[np.ndarray], list[float]]:
    """GPC results of every channel for the normalised weights ``x``."""
    Qs, Rs = normalised_weights(models, x, joint=joint, limits=limits,
                                move_weights=move_weights)
    if joint and len(models) > 1:
        if numerator != "lump":
            raise InputError("numerator", "allocation='joint' needs numerator='lump'",
                             numerator)
        return joint_gpc(models, p=p, m=m, Q=Qs[0], Rs=Rs, tau_f=tau_f, tail=tail), Qs, Rs
    res = [gpc_pid(dm.b1, dm.b2, dm.a1, dm.a2, dm.h, Ts=dm.Ts, p=p, m=m, Q=Q, R=R,
                   numerator=numerator, tail=tail, tau_f=tau_f)
           for dm, Q, R in zip(models, Qs, Rs, strict=True)]
    return res, Qs, Rs


class GpcProblem:
    """The GPC's prediction matrices for fixed models and horizons, so that the gains for a
    new normalised weight ``x`` cost one small linear solve (the search's inner loop).

    ``gains(x)`` returns ``[(Kp, Ki, Kd)]`` per channel, the same numbers as
    :func:`design_gains` (up to rounding: the cost's matrices are summed in another order).
    """

    def __init__(self, models: Sequence[Any], *, p: int, m: int, joint: bool,
                 tail: str = "hold", limits: Sequence[float] | None = None,
                 move_weights: Sequence[float] | None = None) -> None:
        self.models = list(models)
        n = len(self.models)
        lims = [1.0] * n if limits is None else [(u if math.isfinite(u) and u > 0 else 1.0)
                                                 for u in limits]
        wts = [1.0] * n if move_weights is None else [float(w) for w in move_weights]
        bs = [dm.b1 + dm.b2 for dm in self.models]
        self.m = m
        groups = [list(range(n))] if (joint and n > 1) else [[i] for i in range(n)]
        self.groups = []
        for g in groups:
            dm0 = self.models[g[0]]
            F, G, A = gpc_multi_matrices(dm0.a1, dm0.a2, [bs[i] for i in g], p, m, tail)
            A3 = A.reshape(p, 3, m * len(g))
            GF = (G @ F).reshape(p, 3, 3)
            if len(g) > 1:
                beta = sum(abs(bs[i]) * lims[i] for i in g)
                rw = [wts[i] / lims[i] ** 2 for i in g]
            else:
                beta = abs(bs[g[0]])
                rw = [wts[g[0]]]
            mats = []
            for X in (np.diag([0.0, 1.0, 0.0]), np.diag([0.0, 0.0, 1.0]), _RATE):
                XA = np.einsum("ij,pjc->pic", X, A3)
                mats.append((np.einsum("pic,pid->cd", A3, XA) / beta**2,
                             np.einsum("pic,pik->ck", XA, GF) / beta**2))
            Fh = [np.linalg.matrix_power(F, self.models[i].h) for i in g]
            self.groups.append((g, mats, np.repeat(rw, m), Fh))

    def gains(self, x: Sequence[float]) -> list[tuple[float, float, float]]:
        """``[(Kp, Ki, Kd)]`` per channel (discrete gains of eq. 24) for the weights ``x``."""
        K = self.gains_many(np.asarray(x, dtype=float)[None, :])[0]
        if np.any(np.isnan(K)):
            raise np.linalg.LinAlgError("Singular matrix")
        return [(float(a), float(b), float(c)) for a, b, c in K]

    def gains_many(self, X: np.ndarray) -> np.ndarray:
        """:meth:`gains` of every row of ``X`` (``(B, 2)`` or ``(B, 3)``): ``(B, n_channels,
        3)`` with ``[..., :] = (Kp, Ki, Kd)``. Each row gets the same operations as alone, so
        a row's gains do not depend on the other rows."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        B = X.shape[0]
        rho = 10.0 ** X[:, 0]
        qi = 10.0 ** X[:, 1]
        qd = 10.0 ** X[:, 2] if X.shape[1] > 2 else np.zeros(B)
        out = np.zeros((B, len(self.models), 3))
        for g, mats, rw, Fh in self.groups:
            (Me, re), (Mi, ri), (Md, rd) = mats
            M = Me + qi[:, None, None] * Mi + qd[:, None, None] * Md
            k = M.shape[-1]
            M[:, np.arange(k), np.arange(k)] += rho[:, None] * rw
            rhs = re + qi[:, None, None] * ri + qd[:, None, None] * rd
            try:
                D = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:  # a singular row: nan there, the others solved
                D = np.full(rhs.shape, math.nan)
                for b in range(B):
                    with contextlib.suppress(np.linalg.LinAlgError):
                        D[b] = np.linalg.solve(M[b], rhs[b])
            for j, i in enumerate(g):
                d, F = D[:, j * self.m, :], Fh[j]
                # K = d F, spelled out so that every row sees the same operations
                K1, K2, K3 = (d[:, 0] * F[0, c] + d[:, 1] * F[1, c] + d[:, 2] * F[2, c]
                              for c in range(3))
                out[:, i, 0] = -(K1 + K2)
                out[:, i, 1] = -K3
                out[:, i, 2] = K1
        return out


def search_gpc(objective: Callable[[np.ndarray, int, int], tuple[bool, float, float]],
               horizons: Sequence[tuple[int, int]], ms_target: float,
               objective_many: Callable[[np.ndarray, int, int],
                                        Sequence[tuple[bool, float, float]]] | None = None,
               *, box: Sequence[tuple[float, float]] = SEARCH_BOX,
               steps: Sequence[float] | float = SEARCH_STEP,
               failure: Callable[[], InputError] | None = None
               ) -> tuple[np.ndarray, int, int, int]:
    """Best normalised weights and horizons: ``objective(x, p, m) -> (feasible, ki, ms)``.

    Every horizon pair is searched (:func:`gpcpid.gpc.search.maximize` over
    ``box``, by default :data:`SEARCH_BOX`); the pair with the largest feasible ``ki`` wins
    (the first on a tie). ``objective_many(X, p, m)``, the same for every row of ``X``, lets
    the search evaluate candidates in batches (same result). Raises a one-line
    :class:`InputError` when no weights meet the target: ``failure()``'s, else one naming
    ``ms``.
    """
    best: tuple[float, np.ndarray, int, int] | None = None
    best_ms = math.inf
    n_eval = 0
    lo = [b[0] for b in box]
    hi = [b[1] for b in box]
    for p, m in horizons:
        many = (None if objective_many is None
                else (lambda X, p=p, m=m: objective_many(X, p, m)))
        res = maximize(lambda x, p=p, m=m: objective(x, p, m), lo, hi, step=steps,
                       batch=many, starts=SEARCH_STARTS)
        n_eval += res.evaluations
        best_ms = min(best_ms, res.best_ms)
        if res.x is not None and (best is None or res.value > best[0]):
            best = (res.value, res.x, p, m)
    if best is None:
        if failure is not None:
            raise failure()
        raise InputError("ms", f"no GPC weights give a stable loop with Ms <= {ms_target:g} "
                         f"(best Ms reached {best_ms:.4g}); raise the target or change the "
                         "horizons")
    return best[1], best[2], best[3], n_eval


def manual_q(Q: object, q_scale: str, q_integral: float, kappa: float, bd: float) -> np.ndarray:
    """The manual cost weights ``Q`` of a channel (:mod:`gpcpid.gpc.channel`'s docstring):
    ``q_scale * diag(0, 1, q_integral)`` or the given ``Q``, normalised by ``bd^2`` (``bd``
    the discrete input effectiveness) when ``q_scale="normalized"``."""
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


def pid_cy(kp: float, ki: float, kd: float, tf: float, Ts: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """``Cy(z)`` of :func:`gpcpid.control.pid.pid_tf_coefficients` (no post filter) in closed form:
    ``kp + ki Ts/(z - 1) + kd (z - 1)/((tf + Ts) z - tf)``, monic denominator (what
    :func:`search_weights` evaluates on its grid, row by row)."""
    c = tf + Ts
    den = np.array([c, -(2.0 * tf + Ts), tf])
    num = kp * den + np.array([0.0, ki * Ts * c, -ki * Ts * tf]) + kd * np.array([1.0, -2.0, 1.0])
    return num / c, den / c


def filter_response(z: np.ndarray, filter_tf: np.ndarray, Ts: float) -> np.ndarray:
    """``F(z)`` of :mod:`gpcpid.control.measurement_filter` for each ``filter_tf`` (``(B,)``) on
    the grid ``z`` (``(N,)``): ``(B, N)``, 1 where ``filter_tf = 0`` (the same coefficients as
    :func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`)."""
    tfv = np.asarray(filter_tf, dtype=float)[:, None]
    c = 2.0 * tfv / Ts
    with np.errstate(all="ignore"):
        F = (z + 1.0) ** 2 / ((1.0 + c + 0.5 * c * c) * z * z + (2.0 - c * c) * z
                              + (1.0 - c + 0.5 * c * c))
    return np.where(tfv > 0.0, F, 1.0)


def lightest_filter(P: np.ndarray, model: Any, spec: LoopSpecification,
                    limits: Sequence[float]) -> np.ndarray:
    """The designed measurement filter of each candidate PID (``P``: their responses ``(B, n,
    N)`` on ``model``'s grid, without a filter): the smallest ``Tf`` whose loop meets the noise
    cap (``spec``), i.e. the filter that costs the least phase; 0 when the PID meets it without
    a filter (or there is no sensor noise), the box's largest when no filter in the box does
    (the screen then refuses it). Bisection on ``log10 Tf`` (the noise RMS falls as ``Tf``
    grows), :data:`FILTER_BISECTIONS` steps, row by row the same operations."""
    B = P.shape[0]
    out = np.zeros(B)
    if not spec.noise_active:
        return out
    Ts = model.Ts

    def ratio(tf: np.ndarray, rows: np.ndarray) -> np.ndarray:
        F = filter_response(model.z, tf, Ts)
        return noise_ratio(P[rows] * F[:, None, :], model.G, model.w, Ts, spec, limits)

    need = ratio(np.zeros(B), np.arange(B)) > 1.0
    rows = np.flatnonzero(need)
    if rows.size == 0:
        return out
    lo = np.full(rows.size, FILTER_TF_BOX[0])
    hi = np.full(rows.size, FILTER_TF_BOX[1])
    for _ in range(FILTER_BISECTIONS):
        mid = 0.5 * (lo + hi)
        ok = ratio(10.0 ** mid, rows) <= 1.0
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    out[rows] = 10.0 ** hi
    return out


class _Record:
    """What the search saw, for the error when nothing meets the specification: per
    constraint, the best value reached by a candidate that met every other constraint."""

    def __init__(self) -> None:
        self.ms = math.inf
        self.noise = math.inf
        self.margins = (-math.inf, -math.inf)  # (gm_db, pm_deg) of the candidate closest
        self.margin_score = -math.inf
        self.unstable = 0
        self.met = 0

    def add(self, sr: ScreenResult, spec: LoopSpecification) -> None:
        others_ms = sr.mt_ok & sr.noise_ok & sr.margins_ok
        if np.any(others_ms):
            self.ms = min(self.ms, float(np.min(sr.ms[others_ms])))
        others_n = sr.ms_ok & sr.mt_ok & sr.margins_ok
        if np.any(others_n):
            self.noise = min(self.noise, float(np.min(sr.noise[others_n])))
        others_m = sr.ms_ok & sr.mt_ok & sr.noise_ok
        if np.any(others_m) and spec.margins_active:
            score = np.minimum(sr.gm_db[others_m] / spec.gain_margin_db,
                               sr.pm_deg[others_m] / spec.phase_margin_deg)
            j = int(np.argmax(score))
            if score[j] > self.margin_score:
                self.margin_score = float(score[j])
                idx = np.flatnonzero(others_m)[j]
                self.margins = (float(sr.gm_db[idx]), float(sr.pm_deg[idx]))

    def error(self, spec: LoopSpecification) -> InputError:
        """The one-line error naming the binding constraint and the best value reached."""
        what = f"no GPC-PID meets the specification ({spec.describe()})"
        if self.met > 0:
            return InputError("ms", f"{what}: the {self.met} candidate(s) meeting it on the "
                              "grid are unstable; relax the specification")
        cands = []
        if math.isfinite(self.ms):
            cands.append((self.ms / spec.ms, "ms", f"best Ms reached {self.ms:.4g} with the "
                          "other constraints met; raise --ms"))
        if spec.noise_active and math.isfinite(self.noise):
            cands.append((self.noise, "noise_cap", f"best noise rms reached "
                          f"{self.noise * spec.noise_cap:.3g} x limit with the other "
                          "constraints met; raise --noise-cap or lower --sensor-noise"))
        if spec.margins_active and math.isfinite(self.margin_score):
            gm, pm = self.margins
            cands.append((1.0 / max(self.margin_score, 1e-12), "margins",
                          f"best margins reached GM {gm:.3g} dB, PM {pm:.3g} deg with the "
                          "other constraints met; use --margins none or relax --ms"))
        if not cands:
            return InputError("ms", f"{what}: no candidate meets two of its constraints at "
                              "once; relax the specification")
        _, field, msg = min(cands)
        return InputError(field, f"{what}; {msg}")


def search_weights(model: Any, models: list[Any], horizons: list[tuple[int, int]], *,
                   spec: LoopSpecification, joint: bool, integral: str, names: list[str],
                   tau_f: float, tail: str, numerator: str, limits: list[float] | None,
                   move_weights: list[float] | None, filter_tf: float | None = 0.0
                   ) -> tuple[np.ndarray, int, int, int, float]:
    """The automatic weights: :func:`gpcpid.gpc.weights.search_gpc` over the normalised
    weights (and, when ``filter_tf`` is None, the measurement filter's ``log10 Tf`` in
    :data:`gpcpid.defaults.FILTER_TF_BOX` as a fourth coordinate), each candidate turned into
    the controllers that run (pair mode and the filter included) and checked against ``spec``
    on ``model`` (the full-order loop, a :class:`gpcpid.analysis.loop_model.LoopModel`:
    :func:`gpcpid.analysis.specification.screen_specification`, then the closed-loop
    eigenvalues); returns ``(x, p, m, evaluations)``. With no feasible candidate the one-line
    error names the binding constraint (:class:`_Record`)."""
    if numerator != "lump":
        raise InputError("numerator", "automatic weights need numerator='lump' (use "
                         "weights='manual' for the paper's literal filter)", numerator)
    ref = names.index(integral) if integral in names else 0
    Ts = models[0].Ts
    bd = [dm.b1 + dm.b2 for dm in models]
    n = len(models)
    ip = names.index(integral) if (n == 2 and integral in names) else -1
    lims = [math.inf] * n if limits is None else list(limits)
    problems: dict[tuple[int, int], GpcProblem] = {}
    record = _Record()
    chosen: dict[tuple[Any, ...], float] = {}  # the filter kept per (p, m, x)
    with np.errstate(all="ignore"):
        zi = Ts / (model.z - 1.0)
        zd = (model.z - 1.0) / ((tau_f + Ts) * model.z - tau_f)

    def objective_many(X: np.ndarray, p: int, m: int) -> list[tuple[bool, float, float]]:
        prob = problems.get((p, m))
        if prob is None:
            prob = problems[(p, m)] = GpcProblem(models, p=p, m=m, joint=joint, tail=tail,
                                                 limits=limits, move_weights=move_weights)
        K = prob.gains_many(X)  # (B, n, [Kp, Ki, Kd]) discrete
        ftf = np.full(len(X), 0.0 if filter_tf is None else float(filter_tf))
        Kis = K[:, :, 1]
        if ip >= 0:  # the pair's integral on the primary
            Kis = np.column_stack([np.broadcast_to(k, Kis.shape[:1]) for k in
                                   pair_integral(list(Kis.T), bd, ip)])
        kp, ki, kd = K[:, :, 0], Kis / Ts, K[:, :, 2] * Ts
        ki_loop = integral_on(list(ki.T), bd, ref)  # (loop_ki, row by row)
        finite = np.all(np.isfinite(kp) & np.isfinite(ki) & np.isfinite(kd), axis=1)
        live = finite & (ki_loop > 0)
        out: list[tuple[bool, float, float]] = [(False, -math.inf, math.inf)] * len(X)
        for b in np.flatnonzero(finite & ~live):
            out[b] = (False, float(ki_loop[b]), math.inf)
        idx = np.flatnonzero(live)
        if idx.size == 0:
            return out
        # Cy_i = F (kp_i + ki_i Ts/(z - 1) + kd_i (z - 1)/((tf + Ts) z - tf)) (pid_cy and the
        # measurement filter) on the grid: linear in the gains, so a few row operations each
        P = np.stack([kp[idx, i, None] + ki[idx, i, None] * zi + kd[idx, i, None] * zd
                      for i in range(n)], axis=1)  # (b, n, N)
        if filter_tf is None:  # designed: the lightest filter that meets the noise cap
            ftf[idx] = lightest_filter(P, model, spec, lims)
        F = filter_response(model.z, ftf[idx], Ts)  # (b, N)
        sr = screen_specification(P * F[:, None, :], model.G, model.w, Ts, spec, lims)
        record.add(sr, spec)
        passes = sr.passes
        for b in idx:
            chosen[(p, m, tuple(np.round(X[b], 12)))] = float(ftf[b])
        cand = idx[passes]
        ctrls = []
        for b in cand:
            gains = [PidGains(kp=float(kp[b, i]), ki=float(ki[b, i]), kd=float(kd[b, i]),
                              tf=tau_f, filter_tf=float(ftf[b])) for i in range(n)]
            A, B, C, D = loop_controller({names[i]: (g, 0.0, "measurement")
                                          for i, g in enumerate(gains)}, Ts, tuple(names))
            ctrls.append((A, B[:, 1:], C, D[:, 1:]))
        rho = model.spectral_radii(ctrls) if ctrls else np.zeros(0)
        stable = dict(zip(cand.tolist(), rho.tolist(), strict=True))
        for b, msb in zip(idx.tolist(), sr.ms.tolist(), strict=True):
            r = stable.get(b)
            if r is not None and math.isnan(r):  # eigenvalues failed: as an error
                out[b] = (False, -math.inf, math.inf)
            else:
                if r is not None and r >= 1.0:
                    record.unstable += 1
                out[b] = (r is not None and r < 1.0, float(ki_loop[b]), float(msb))
        return out

    def objective(x: np.ndarray, p: int, m: int) -> tuple[bool, float, float]:
        return objective_many(np.asarray(x, dtype=float)[None, :], p, m)[0]

    x, hp, hm, n_eval = search_gpc(objective, horizons, spec.ms, objective_many,
                                   failure=lambda: record.error(spec))
    return x, hp, hm, n_eval, chosen[(hp, hm, tuple(np.round(x, 12)))]
