"""MIGO: the PID with the largest integral gain at a robustness target, on the full-order
exact-delay sampled loop.

Åström, Panagopoulos and Hägglund's design (K. J. Åström, T. Hägglund, *Advanced PID Control*,
ISA, 2006, sec. 7.3: "M-constrained integral gain optimisation"): maximise ``ki`` (the
load-disturbance criterion: for a unit step load at the plant input, ``IE = 1/ki``) over all
``(kp, ki, kd)`` subject to a stable closed loop and ``Ms <= target``. Here the loop is the one
every tuner of this package is judged on: the controller of
:func:`gpcpid.control.pid.pid_tf_coefficients`
(``Cy(z) = kp + ki Ts/(z - 1) + kd (z - 1)/((tf + Ts) z - tf)``, derivative filter ``tf``) on
the FULL-order plant with its exact delay under ZOH (:class:`gpcpid.analysis.loop_model.LoopModel`).

How (deterministic):

1. ``Cy`` is linear in the gains, so on the frequency grid ``1 + L = A(w) + ki B(w)`` with
   ``A = 1 + (kp + kd D) G`` and ``B = G Ts/(z - 1)``. For fixed ``(kp, kd)`` the constraint
   ``|1 + L| >= 1/Ms`` at one frequency is a quadratic inequality in ``ki``; its forbidden
   set is an interval. The union of these intervals over the grid leaves the feasible
   components of ``ki > 0`` exactly (on the grid). The closed loop's stability cannot change
   inside a component (it changes only when the Nyquist curve crosses -1, which lies in the
   forbidden disc), so one eigenvalue check per component, from the top, gives
   ``ki_max(kp, kd)``.
2. ``ki_max`` is maximised over ``(log kp, log kd)`` by :func:`gpcpid.gpc.search.maximize`
   (a grid of half-decade steps, then a compass search) in units of the sampled loop's
   ultimate gain ``ku`` and frequency ``w180``; the PI case (``kd = 0``) is searched too.
3. The winner is checked with the refined ``Ms`` (:meth:`LoopModel.evaluate`, peak refined
   between grid points) and ``ki`` is reduced by bisection until that ``Ms`` meets the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.specification import LoopSpecification, grid_margins, noise_ratio
from gpcpid.control.pid import PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_MS, DEFAULT_TAU_F, DEFAULT_TS
from gpcpid.errors import InputError, check_finite, check_nonneg
from gpcpid.gpc.search import maximize
from gpcpid.gpc.weights import filter_response, lightest_filter

__all__ = ["MigoDesign", "migo", "migo_gains"]

#: search box in decades relative to ku (kp) and ku / w180 (kd)
_KP_BOX = (-3.0, 1.5)
_KD_BOX = (-4.0, 1.0)
_MAX_LIN = 20000


@dataclass(frozen=True)
class MigoDesign:
    """MIGO result: ``gains`` (continuous parallel, derivative filter ``tf``), the ``ms``
    and ``mt`` reached (refined), ``ms_target``, the reference scales ``ku`` [1/plant gain]
    and ``w180`` [rad/s], and the number of ``(kp, kd)`` points evaluated."""

    gains: PidGains
    ms_target: float
    ms: float
    mt: float
    ku: float
    w180: float
    evaluations: int
    specification: LoopSpecification | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"gains": self.gains.to_dict(), "ms_target": self.ms_target, "ms": self.ms,
                "mt": self.mt, "ku": self.ku, "w180": self.w180,
                "evaluations": self.evaluations,
                "filter_tf": float(self.gains.filter_tf),
                "specification": (None if self.specification is None else
                                  self.specification.to_dict())}


class _Grid:
    """MIGO's grid as :func:`gpcpid.gpc.weights.lightest_filter` reads a loop model."""

    def __init__(self, w: np.ndarray, z: np.ndarray, G: np.ndarray, Ts: float) -> None:
        self.w, self.z, self.G, self.Ts = w, z, G[None, :], Ts


class _Problem:
    def __init__(self, model: LoopModel, ms: float, tf: float,
                 spec: LoopSpecification | None = None, u_limit: float = 1.0,
                 filter_tf: float | None = 0.0) -> None:
        self.model = model
        self.r = 1.0 / ms
        self.tf = tf
        self.spec = LoopSpecification(ms=ms) if spec is None else spec
        self.limits = [u_limit]
        self.filter_tf = filter_tf  # None: designed per (kp, kd) (the lightest filter)
        self.last_tf: dict[tuple[float, float], float] = {}
        Ts = model.Ts
        # the model's log grid plus a linear one fine enough that no phase term of the sampled
        # loop (delay line, plant, controller) turns by more than ~0.02 rad between points:
        # high-gain candidates peak at high frequency, where a log grid is coarse
        n_states = model.Ap.shape[0] + 2
        n_lin = int(min(_MAX_LIN, max(2000, math.pi * n_states / 0.02)))
        w = np.union1d(model.w, np.linspace(math.pi / Ts / n_lin, math.pi / Ts, n_lin))
        self.w = w
        z = np.exp(1j * w * Ts)
        z[-1] = -1.0
        G = np.asarray(model.responses[0](w), dtype=complex)
        self.G = G
        with np.errstate(all="ignore"):
            self.Bi = G * Ts / (z - 1.0)
            self.Dd = G * (z - 1.0) / ((tf + Ts) * z - tf)
        self.Bi[~np.isfinite(self.Bi)] = 1e300
        self.z = z
        self.grid = _Grid(w, z, G, Ts)
        with np.errstate(all="ignore"):
            self.Iz = Ts / (z - 1.0)
            self.Dz = (z - 1.0) / ((tf + Ts) * z - tf)
        # scales: the sampled loop's first -180 deg crossing of the plant
        ph = np.unwrap(np.angle(G))
        idx = np.nonzero(ph <= -math.pi)[0]
        if idx.size:
            j = int(idx[0])
            self.w180 = float(w[j])
            self.ku = float(1.0 / abs(G[j]))
        else:
            self.w180 = float(w[-1])
            self.ku = float(1.0 / abs(G[-1]))
        self.kd_scale = self.ku / self.w180
        self.n_eval = 0
        self.last_low: dict[tuple[float, float], float] = {}

    def tfs(self, kp: float, ki: float, kd: float, ftf: float = 0.0
            ) -> list[tuple[np.ndarray, np.ndarray]]:
        Ts, tf = self.model.Ts, self.tf
        if ftf > 0.0:  # with the measurement filter (pid_tf_coefficients' Cy)
            g = PidGains(kp=kp, ki=ki, kd=kd, tf=tf, filter_tf=ftf)
            return [pid_tf_coefficients(g, Ts)[1]]
        c = tf + Ts
        den = np.array([c, -(2.0 * tf + Ts), tf])
        num = (kp * den + np.array([0.0, ki * Ts * c, -ki * Ts * tf])
               + kd * np.array([1.0, -2.0, 1.0]))
        return [(num / c, den / c)]

    def stable(self, kp: float, ki: float, kd: float, ftf: float = 0.0) -> bool:
        """Closed-loop eigenvalues of ``u = -Cy y`` (``Cy`` in controllable canonical form)."""
        if ftf > 0.0:
            with np.errstate(all="ignore"):
                p = self.model.closed_loop_poles(self.tfs(kp, ki, kd, ftf))
            return bool(np.all(np.isfinite(p)) and np.max(np.abs(p), initial=0.0) < 1.0)
        (num, den), = self.tfs(kp, ki, kd)
        Ap, Bp, Cp = self.model.Ap, self.model.Bp, self.model.Cp
        n = Ap.shape[0]
        Ac = np.array([[-den[1], -den[2]], [1.0, 0.0]])
        Cc = np.array([num[1] - num[0] * den[1], num[2] - num[0] * den[2]])
        Acl = np.zeros((n + 2, n + 2))
        Acl[:n, :n] = Ap - num[0] * (Bp @ Cp)
        Acl[:n, n:] = -Bp @ Cc[None, :]
        Acl[n, :n] = Cp[0]
        Acl[n:, n:] = Ac
        with np.errstate(all="ignore"):
            p = np.linalg.eigvals(Acl)
        return bool(np.all(np.isfinite(p)) and np.max(np.abs(p), initial=0.0) < 1.0)

    def _ki_top(self, kp: float, kd: float, ftf: float) -> tuple[float, float]:
        """``(ki, lower end of its component)``: the largest ``ki > 0`` with the loop stable and
        ``Ms <= target`` on the grid with the measurement filter ``ftf`` (``(0, 0)`` if none)."""
        F = 1.0 if ftf == 0.0 else filter_response(self.z, np.array([ftf]), self.model.Ts)[0]
        A = 1.0 + F * (kp * self.G + kd * self.Dd)
        B = F * self.Bi
        a = np.abs(B) ** 2
        b = 2.0 * np.real(A * np.conj(B))
        c = np.abs(A) ** 2 - self.r ** 2
        with np.errstate(all="ignore"):
            disc = b * b - 4.0 * a * c
            sq = np.sqrt(np.maximum(disc, 0.0))
            k1 = (-b - sq) / (2.0 * a)
            k2 = (-b + sq) / (2.0 * a)
        m = (disc > 0) & np.isfinite(k1) & np.isfinite(k2) & (k2 > 0)
        # frequencies where |A| < r whatever ki (a = 0 cannot happen on the grid) are in m
        lo, hi = k1[m], k2[m]
        order = np.argsort(lo)
        lo, hi = lo[order], hi[order]
        # merge the forbidden intervals; the feasible components are the gaps
        # (ki above every forbidden interval is unbounded: never a finite optimum, skipped)
        reach = np.concatenate([[0.0], np.maximum.accumulate(np.maximum(hi, 0.0))[:-1]])
        gap = lo > reach
        comps = list(zip(reach[gap].tolist(), lo[gap].tolist(), strict=True))
        for u, v in reversed(comps):
            k = v * (1.0 - 1e-9)
            if k <= u:
                continue
            if self.stable(kp, k, kd, ftf):
                return float(k), float(u)
        return 0.0, 0.0

    def _pid(self, kp: float, ki: float, kd: float) -> np.ndarray:
        """``(1, 1, N)``: the PID without its filter on the grid."""
        return (kp + ki * self.Iz + kd * self.Dz)[None, None, :]

    def _filter(self, kp: float, ki: float, kd: float) -> float:
        """The lightest measurement filter meeting the noise cap
        (:func:`gpcpid.gpc.weights.lightest_filter`)."""
        return float(lightest_filter(self._pid(kp, ki, kd), self.grid, self.spec,
                                     self.limits)[0])

    def _meets(self, kp: float, ki: float, kd: float, ftf: float) -> bool:
        """The noise cap and the margins on the grid."""
        F = 1.0 if ftf == 0.0 else filter_response(self.z, np.array([ftf]), self.model.Ts)[0]
        P = self._pid(kp, ki, kd) * F
        if self.spec.noise_active and not noise_ratio(
                P, self.grid.G, self.w, self.model.Ts, self.spec, self.limits)[0] <= 1.0:
            return False
        if self.spec.margins_active:
            g, p = grid_margins(P[0] * self.grid.G)
            return bool(g[0] >= self.spec.gain_margin_db and p[0] >= self.spec.phase_margin_deg)
        return True

    def ki_max(self, kp: float, kd: float) -> float:
        """Largest ``ki > 0`` with the loop stable and ``Ms <= target`` on the grid (0 if
        none), and with the specification's noise cap and margins when it has them: the
        measurement filter designed with ``ki`` (the lightest meeting the noise cap, found
        again at the new ``ki`` until it stops growing), then ``ki`` lowered by bisection
        within its component until the margins hold."""
        self.n_eval += 1
        designed = self.filter_tf is None and self.spec.noise_active
        ftf = 0.0 if self.filter_tf is None else float(self.filter_tf)
        if designed:
            ftf = self._filter(kp, 0.0, kd)
        k, u = self._ki_top(kp, kd, ftf)
        for _ in range(4):
            if not (designed and k > 0):
                break
            f2 = self._filter(kp, k, kd)
            if f2 <= ftf:
                break
            ftf = f2
            k, u = self._ki_top(kp, kd, ftf)
        if k > 0 and not self._meets(kp, k, kd, ftf):
            lo_k, hi_k = u, k
            if not self._meets(kp, u + 1e-6 * (k - u), kd, ftf):
                return 0.0
            for _ in range(20):
                mid = 0.5 * (lo_k + hi_k)
                if self._meets(kp, mid, kd, ftf):
                    lo_k = mid
                else:
                    hi_k = mid
            k = lo_k if lo_k > u else 0.0
        if k > 0:
            self.last_low[(kp, kd)] = u
            self.last_tf[(kp, kd)] = ftf
        return float(k)


def migo(model: LoopModel, ms: float = DEFAULT_MS, *, tf: float = DEFAULT_TAU_F,
         spec: LoopSpecification | None = None, u_limit: float = 1.0,
         filter_tf: float | None = 0.0) -> MigoDesign:
    """MIGO on a precomputed loop ``model`` (one plant input; module docstring).

    ``spec`` (a :class:`gpcpid.analysis.specification.LoopSpecification`; its ``ms`` replaces
    ``ms``) adds the noise cap (``u_limit``: the command's range, its scale) and the margins
    to the constraints on the grid; ``filter_tf=None`` designs the measurement filter with the
    gains (per ``(kp, kd)`` the lightest meeting the noise cap, as the GPC-PID's search does),
    a number fixes it (0: none)."""
    if spec is not None:
        ms = spec.ms
    ms = check_finite("ms", ms)
    if not ms > 1.0:
        raise InputError("ms", "must be a number > 1 (maximum sensitivity target)", ms)
    tf = check_nonneg("tf", tf)
    if model.Bp.shape[1] != 1:
        raise InputError("model", "MIGO here tunes one PID: the model must have one input")
    pr = _Problem(model, ms, tf, spec, u_limit, filter_tf)

    def kp_kd(x: np.ndarray) -> tuple[float, float]:
        return pr.ku * 10.0 ** float(x[0]), pr.kd_scale * 10.0 ** float(x[1])

    def f2(x: np.ndarray) -> tuple[bool, float, float]:
        kp, kd = kp_kd(x)
        k = pr.ki_max(kp, kd)
        return k > 0, k, 0.0 if k > 0 else math.inf

    def f1(x: np.ndarray) -> tuple[bool, float, float]:
        k = pr.ki_max(pr.ku * 10.0 ** float(x[0]), 0.0)
        return k > 0, k, 0.0 if k > 0 else math.inf

    pid = maximize(f2, [_KP_BOX[0], _KD_BOX[0]], [_KP_BOX[1], _KD_BOX[1]], step=0.5,
                   tol=1.0 / 256.0)
    pi = maximize(f1, [_KP_BOX[0]], [_KP_BOX[1]], step=0.25, tol=1.0 / 512.0)
    cands = []
    if pid.x is not None:
        cands.append((pid.value, *kp_kd(pid.x)))
    if pi.x is not None:
        cands.append((pi.value, pr.ku * 10.0 ** float(pi.x[0]), 0.0))
    if not cands:
        raise InputError("ms", f"no PID gives a stable loop with Ms <= {ms:g} on this plant; "
                         "raise the target")
    ki, kp, kd = max(cands)
    pr.ki_max(kp, kd)  # the winner's filter and component, recorded again
    ftf = pr.last_tf.get((kp, kd), 0.0)
    # refined Ms (peak refined between grid points): back ki off within its component until
    # the refined peak meets the target
    ev = model.evaluate(pr.tfs(kp, ki, kd, ftf), refine=True)
    if not (ev.stable and ev.ms <= ms):
        lo_k, hi_k = pr.last_low.get((kp, kd), 0.0), ki
        for _ in range(40):
            mid = 0.5 * (lo_k + hi_k)
            e = model.evaluate(pr.tfs(kp, mid, kd, ftf), refine=True)
            if e.stable and e.ms <= ms:
                lo_k = mid
            else:
                hi_k = mid
        ki = lo_k
        ev = model.evaluate(pr.tfs(kp, ki, kd, ftf), refine=True)
        if not (ev.stable and ev.ms <= ms * (1.0 + 1e-9)):
            raise InputError("ms", f"MIGO found no PID meeting Ms <= {ms:g} after "
                             "refinement; raise the target")
    return MigoDesign(gains=PidGains(kp=float(kp), ki=float(ki), kd=float(kd), tf=tf,
                                     filter_tf=float(ftf)),
                      ms_target=ms, ms=float(ev.ms), mt=float(ev.mt), ku=pr.ku, w180=pr.w180,
                      evaluations=pr.n_eval, specification=spec)


def migo_gains(num: Any, den: Any, delay: float = 0.0, *, Ts: float = DEFAULT_TS,
               ms: float = DEFAULT_MS, tf: float = DEFAULT_TAU_F,
               spec: LoopSpecification | None = None, u_limit: float = 1.0,
               filter_tf: float | None = 0.0) -> MigoDesign:
    """MIGO PID for the continuous plant ``num/den e^{-delay s}`` sampled at ``Ts`` (ZOH);
    ``spec``, ``u_limit``, ``filter_tf`` as in :func:`migo`.

    Examples
    --------
    >>> d = migo_gains([1.0], [1.0, 1.0], 1.0, Ts=0.05)
    >>> d.ms <= 1.6, 0.9 < d.gains.ki < 1.0
    (True, True)
    """
    model = LoopModel.from_siso(num, den, check_nonneg("delay", delay), Ts)
    return migo(model, ms, tf=tf, spec=spec, u_limit=u_limit, filter_tf=filter_tf)
