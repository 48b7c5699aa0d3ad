"""Constrained MPC: the full-order GPC's model and cost with the actuator limits as hard
constraints, one QP per sample solved by OSQP.

Per sample ``k`` (the same order as every controller of the simulator)::

    x̂(k|k)  = x̂(k|k-1) + L (y(k) - Ca x̂(k|k-1))                  (steady-state Kalman filter)
    ΔU*     = argmin  ΔU' H ΔU + 2 ΔU' f,   f = Fx x̂(k|k) + Fu u(k-1) - Fr r(k)
              s.t.    lo <= u(k-1) + T ΔU <= hi                      (each of the m moves)
                      |ΔU| <= rate Ts                                (optional rate limits)
    u(k)    = u(k-1) + ΔU*(first moves)
    x̂(k+1|k) = Aa x̂(k|k) + Ba u(k)

``H, Fx, Fu, Fr, L`` and the model (8-state plant, exact delays as shift registers, the
disturbance moment) are those of :class:`gpcpid.controllers.full_gpc.FullGpc`, so the plant
delay is in the prediction and, with no constraint active, the MPC is the unconstrained
full-order GPC. The moves are held after ``m``, so the ``m`` level constraints per actuator
bound the whole predicted input sequence.

QP: ``n_u m`` variables (10 for two actuators and the default ``m = 5``), ``n_u m`` level
constraints (plus as many rate rows), in OSQP's sparse format (upper triangle of ``2H``; the
condensed Hessian is dense, so "sparse" is the storage, not a sparsity gain), set up once; per
sample only ``q``, ``l``, ``u`` change (``update``), warm-started from the previous solution
shifted by one move, on variables scaled to a unit-diagonal Hessian; tolerances :data:`EPS`
with OSQP's polishing, then the exact (double-precision, unregularised) KKT solution on the
active set OSQP found, kept when it is primal and dual feasible (:meth:`Mpc._refine`). Before
calling OSQP the unconstrained optimum ``-H^{-1} f`` is tested against the constraints: when
it is feasible it IS the QP's solution (the problem is convex) and OSQP is skipped
(``shortcut=True``, the default; the count of OSQP calls is kept). The applied command is
finally projected onto the limits (an OSQP solution may violate a bound by its tolerance), so
no command ever leaves them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from importlib.metadata import version
from typing import Any

import numpy as np

from gpcpid.controllers.full_gpc import FullGpc, design_full_gpc
from gpcpid.errors import InputError
from gpcpid.plant.roll import CHANNELS, RollPlant

__all__ = ["EPS", "Mpc", "MpcRun", "design_mpc"]

EPS = 1e-7  # OSQP's absolute and relative tolerances (then polished: the active set's KKT)


@dataclass
class MpcRun:
    """Per-run state of the MPC (estimate, last command, warm start) and its statistics:
    ``osqp_calls``, ``samples``, ``solve_s`` and ``cpu_s`` (wall and thread CPU time of each
    sample's controller: on a shared machine the wall time also counts the time the thread
    was preempted)."""

    xhat: np.ndarray
    u_prev: np.ndarray
    warm: np.ndarray | None = None
    osqp_calls: int = 0
    samples: int = 0
    solve_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    log: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None = None


def _osqp_major() -> int:
    try:
        return int(version("osqp").split(".")[0])
    except Exception:  # pragma: no cover - unknown version string
        return 1


_OSQP_MAJOR = _osqp_major()


def _polish_setting(osqp: Any) -> dict[str, bool]:
    """OSQP 0.6 calls it ``polish``, 1.x ``polishing``."""
    return {"polish": True} if _OSQP_MAJOR == 0 else {"polishing": True}


class Mpc:
    """The constrained MPC on a :class:`FullGpc` (module docstring).

    Parameters
    ----------
    gpc : FullGpc
    u_min, u_max : sequence of float, optional
        Command bounds per actuator in use (default: the design plant's actuator limits).
    rate_limits : sequence of float, optional
        Command rate bounds [deg/s] per actuator in use (None: none).
    shortcut : bool
        Skip OSQP when the unconstrained optimum is feasible.
    """

    def __init__(self, gpc: FullGpc, u_min: Any = None, u_max: Any = None,
                 rate_limits: Any = None, shortcut: bool = True) -> None:
        import osqp
        import scipy.sparse as sp

        self.gpc = gpc
        nu, m = gpc.nu, gpc.m
        lims = np.array([gpc.plant.actuator(ch).limit for ch in gpc.channels], dtype=float)
        self.lo = -lims if u_min is None else np.asarray(u_min, dtype=float).reshape(nu)
        self.hi = lims.copy() if u_max is None else np.asarray(u_max, dtype=float).reshape(nu)
        if not np.all(self.lo < self.hi):
            raise InputError("u_min/u_max", "must satisfy u_min < u_max per actuator")
        if rate_limits is None:
            self.rate = None
        else:
            self.rate = np.asarray(rate_limits, dtype=float).reshape(nu)
            if not np.all(self.rate > 0):
                raise InputError("rate_limits", "must be > 0 [deg/s] (None for none)")
        self.shortcut = bool(shortcut)
        T = np.zeros((nu * m, nu * m))
        for i in range(nu):
            T[i * m:(i + 1) * m, i * m:(i + 1) * m] = np.tril(np.ones((m, m)))
        self.T = T
        rows = [T]
        if self.rate is not None:
            rows.append(np.eye(nu * m))
        self.Acon = np.vstack(rows)
        self.Hinv = np.linalg.inv(gpc.H)
        self.first = [i * m for i in range(nu)]
        # OSQP works on z = ΔU / s (s = 1/sqrt(diag H): a unit-diagonal Hessian; the
        # condensed H spans decades between the actuators)
        self.scale = 1.0 / np.sqrt(np.diag(gpc.H))
        Hs = gpc.H * np.outer(self.scale, self.scale)
        self.P = sp.triu(sp.csc_matrix(2.0 * Hs), format="csc")
        self._osqp = osqp.OSQP()
        l0, u0 = self._bounds(np.zeros(nu))
        self._osqp.setup(P=self.P, q=np.zeros(nu * m),
                         A=sp.csc_matrix(self.Acon * self.scale[None, :]), l=l0, u=u0,
                         eps_abs=EPS, eps_rel=EPS, max_iter=4000, warm_starting=True,
                         verbose=False, **_polish_setting(osqp))
        self._solve_kw = {} if _OSQP_MAJOR == 0 else {"raise_error": False}

    @property
    def Ts(self) -> float:
        return self.gpc.Ts

    @property
    def channels(self) -> tuple[str, ...]:
        return self.gpc.channels

    @property
    def reference_model(self) -> Any:
        return self.gpc.reference_model

    def _bounds(self, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.gpc.m
        lo = np.repeat(self.lo - u_prev, m)
        hi = np.repeat(self.hi - u_prev, m)
        if self.rate is not None:
            dr = np.repeat(self.rate * self.Ts, m)
            lo, hi = np.concatenate([lo, -dr]), np.concatenate([hi, dr])
        return lo, hi

    def new_run(self, log: bool = False) -> MpcRun:
        g = self.gpc
        return MpcRun(xhat=np.zeros(g.model.n), u_prev=np.zeros(g.nu), log=[] if log else None)

    def solve(self, f: np.ndarray, u_prev: np.ndarray, warm: np.ndarray | None = None,
              shortcut: bool | None = None) -> tuple[np.ndarray, bool]:
        """``(ΔU*, osqp_used)`` of the QP with linear term ``f`` (module docstring)."""
        dU = -(self.Hinv @ f)
        lo, hi = self._bounds(u_prev)
        if (self.shortcut if shortcut is None else shortcut):
            c = self.Acon @ dU
            if np.all(c >= lo) and np.all(c <= hi):
                return dU, False
        self._osqp.update(q=2.0 * f * self.scale, l=lo, u=hi)
        if warm is not None:
            self._osqp.warm_start(x=warm / self.scale)
        res = self._osqp.solve(**self._solve_kw)
        self.last_info = res.info
        x = np.asarray(res.x, dtype=float) * self.scale
        if not np.all(np.isfinite(x)):  # pragma: no cover - OSQP failure: hold the command
            return np.zeros_like(dU), True
        return self._refine(x, f, lo, hi), True

    def _refine(self, x: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray
                ) -> np.ndarray:
        """The exact solution on the active set OSQP found: the KKT system of the equality
        constrained QP in double precision (OSQP's polishing regularises it); kept when it
        is primal and dual feasible, else OSQP's ``x``."""
        A = self.Acon
        c = A @ x
        span = np.maximum(hi - lo, 1e-12)
        at_lo = np.abs(c - lo) <= 1e-6 * span
        at_hi = np.abs(c - hi) <= 1e-6 * span
        act = at_lo | at_hi
        H = self.gpc.H
        n = x.size
        if not np.any(act):
            xe = -(self.Hinv @ f)
            lam = np.zeros(0)
        else:
            Aa = A[act]
            b = np.where(at_lo[act], lo[act], hi[act])
            k = Aa.shape[0]
            K = np.zeros((n + k, n + k))
            K[:n, :n] = 2.0 * H
            K[:n, n:] = Aa.T
            K[n:, :n] = Aa
            try:
                sol = np.linalg.solve(K, np.concatenate([-2.0 * f, b]))
            except np.linalg.LinAlgError:
                return x
            xe, lam = sol[:n], sol[n:]
            # multipliers: <= 0 on a lower bound, >= 0 on an upper one (grad J = -A' lam)
            sgn = np.where(at_lo[act], -1.0, 1.0)
            if np.any(sgn * lam < -1e-9 * max(1.0, float(np.max(np.abs(lam))))):
                return x
        ce = A @ xe
        tol = 1e-9 * span
        if np.all(ce >= lo - tol) and np.all(ce <= hi + tol):
            return xe
        return x

    def step(self, run: MpcRun, r: float, y: float) -> np.ndarray:
        """One sample (module docstring): the command ``u(k)`` of the actuators in use."""
        t0 = time.perf_counter()
        c0 = time.thread_time()
        g = self.gpc
        md = g.model
        xf = run.xhat + g.L * (y - float(md.Ca[0] @ run.xhat))
        f = g.Fx @ xf + g.Fu @ run.u_prev - g.Fr * r
        dU, used = self.solve(f, run.u_prev, run.warm)
        u = run.u_prev + dU[self.first]
        u = np.minimum(np.maximum(u, self.lo), self.hi)
        if run.log is not None:
            run.log.append((f.copy(), run.u_prev.copy(), dU.copy(), np.array([used])))
        m = g.m
        w = dU.reshape(g.nu, m)
        run.warm = np.concatenate([np.r_[w[i, 1:], 0.0] for i in range(g.nu)])
        run.osqp_calls += int(used)
        run.samples += 1
        run.xhat = md.Aa @ xf + md.Ba @ u
        run.u_prev = u
        run.cpu_s.append(time.thread_time() - c0)
        run.solve_s.append(time.perf_counter() - t0)
        return u

    def callback(self, run: MpcRun):
        """``(k, r, y) -> (u_fin, u_thruster)`` for
        :func:`gpcpid.sim.pyloop.simulate_callback`."""
        idx = [CHANNELS.index(ch) for ch in self.channels]

        def f(_k: int, r: float, y: float) -> tuple[float, float]:
            u = self.step(run, r, y)
            out = [0.0, 0.0]
            for j, i in enumerate(idx):
                out[i] = float(u[j])
            return out[0], out[1]

        return f

    def to_dict(self) -> dict[str, Any]:
        ss = self.gpc.state_space_controller()
        return {"kind": "mpc", "solver": "osqp", "variables": int(self.T.shape[1]),
                "constraints": int(self.Acon.shape[0]),
                "u_min": self.lo.tolist(), "u_max": self.hi.tolist(),
                "rate_limits": None if self.rate is None else self.rate.tolist(),
                "unconstrained": ss.to_dict(), **self.gpc.to_info()}


def design_mpc(plant: RollPlant, actuators: str = "both", *, rate_limits: Any = None,
               gpc: FullGpc | None = None, **kw: Any) -> Mpc:
    """The MPC on the full-order GPC of ``plant`` (``kw``: :func:`design_full_gpc`)."""
    g = gpc if gpc is not None else design_full_gpc(plant, actuators, **kw)
    if not math.isfinite(min(plant.actuator(ch).limit for ch in g.channels)):
        raise InputError("plant", "the MPC needs finite actuator limits")
    return Mpc(g, rate_limits=rate_limits)
