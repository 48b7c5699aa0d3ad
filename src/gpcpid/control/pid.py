"""The project's discrete PID: gains, exact discrete transfer functions and a pure step.

Continuous parallel form (the paper's eq. 25, derivative on the measurement)::

    u = kp (b r - y) + ki ∫(r - y) dt - kd s/(tf s + 1) y

Discrete form run at ``Ts`` (this is what the simulator executes and what
``controller`` in ``gpcpid design --json`` describes):

* integral: forward Euler, ``I(k+1) = I(k) + ki Ts e(k)``; ``u(k)`` uses ``I(k)``, i.e.
  ``ki Ts / (z - 1)``. This matches the GPC state ``theta(k) = sum_{j<k} e(j)``.
* derivative: backward Euler of the filtered derivative,
  ``kd (z - 1) / ((tf + Ts) z - tf)``. With ``tf = 0`` it is ``kd/Ts (1 - z^-1)``,
  the GPC's ``Kd (e(k) - e(k-1))`` exactly.
* optional post-filter ``u(k) = v(k) - post * u(k-1)``: the paper's literal
  ``u = u~ - (b2/b1) u(k-1)`` (see ``docs/assumptions.md``, trap 1). ``post = 0`` by default.
* optional pair mode (two actuators on one error, :func:`pair_update`): one channel (the
  *primary*, ``overflow > 0``) holds the pair's only integral state; the part of its command
  that its saturation cuts off, ``(w - u) * overflow``, is added to the other (*secondary*)
  channel's command, and the primary's anti-windup acts on what the secondary could not
  deliver, ``(u2 - w2) / overflow``. The secondary has no integral of its own. The linear
  loop then has one integrator (no mode at ``z = 1`` between two integrators), and the
  secondary's steady-state command is zero unless the primary saturates.

So ``u(z) = Cr(z) r(z) - Cy(z) y(z)`` with

    Cy = P(z) (kp + ki Ts/(z-1) + kd (z-1)/((tf+Ts) z - tf)),  P(z) = z / (z + post)
    Cr = P(z) (b kp + ki Ts/(z-1) [+ derivative term if on error])

The step function is numba-compiled and is the single source of truth for the
controller's equations: single runs and batches call the same code.

Examples
--------
>>> g = PidGains(kp=2.0, ki=0.5, kd=0.1, tf=0.01)
>>> Cr, Cy = pid_tf(g, Ts=0.01)
>>> [round(float(c), 4) for c in Cy.num[0][0]]
[7.0, -12.995, 5.9975]
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from gpcpid.control.measurement_filter import (
    check_filter_tf,
    measurement_filter_ss,
    measurement_filter_tf,
)
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive

__all__ = [
    "ANTI_WINDUP_MODES",
    "AW_BACK_CALCULATION",
    "AW_CONDITIONAL",
    "AW_NONE",
    "P_LEN",
    "S_LEN",
    "DiscretePid",
    "PidGains",
    "continuous_to_discrete",
    "discrete_to_continuous",
    "loop_controller",
    "pair_step",
    "pair_update",
    "pid_core",
    "pid_init_state",
    "pid_integrate",
    "pid_loop_controller",
    "pid_step",
    "pid_step_inplace",
    "pid_tf",
    "pid_tf_coefficients",
    "pid_update",
]

AW_NONE = 0
AW_BACK_CALCULATION = 1
AW_CONDITIONAL = 2
ANTI_WINDUP_MODES = {"none": AW_NONE, "back-calculation": AW_BACK_CALCULATION,
                     "conditional": AW_CONDITIONAL}

# parameter vector layout (float64)
_KP, _KI, _KD, _TF, _TS, _B, _UMIN, _UMAX, _AW, _TT, _RATE, _DERR, _POST, _OVF = range(14)
P_LEN = 14
# state vector layout: integral, derivative filter, previous measurement (or error),
# previous (limited) output, previous unlimited post-filter output
_SI, _SD, _SYP, _SUP, _SVP = range(5)
S_LEN = 5


@dataclass(frozen=True)
class PidGains:
    """Continuous parallel PID gains: ``u = kp e + ki ∫e dt + kd de/dt``, derivative filtered by
    ``1/(tf s + 1)``; ``filter_tf`` [s] the measurement filter's time constant
    (:mod:`gpcpid.control.measurement_filter`: the PID acts on ``F y`` with
    ``F(s) = 1/(1 + s Tf + (s Tf)^2/2)``; 0, the default, is no filter). The channels of one
    loop share one sensor and so one filter: their ``filter_tf`` must be equal."""

    kp: float
    ki: float
    kd: float
    tf: float = 0.01
    filter_tf: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            check_finite(name, getattr(self, name))
        check_nonneg("tf", self.tf)
        check_filter_tf(self.filter_tf)

    def to_dict(self) -> dict[str, float]:
        return {"kp": float(self.kp), "ki": float(self.ki), "kd": float(self.kd),
                "tf": float(self.tf), "filter_tf": float(self.filter_tf)}


def continuous_to_discrete(g: PidGains, Ts: float) -> tuple[float, float, float]:
    """Continuous parallel gains -> discrete (Kp, Ki, Kd) on (e, sum e, difference e)."""
    Ts = check_positive("Ts", Ts)
    return g.kp, g.ki * Ts, g.kd / Ts


def discrete_to_continuous(Kp: float, Ki: float, Kd: float, Ts: float,
                           tf: float = 0.01) -> PidGains:
    """Discrete (Kp, Ki, Kd) on (e, sum e, difference e) -> continuous parallel gains."""
    Ts = check_positive("Ts", Ts)
    return PidGains(kp=Kp, ki=Ki / Ts, kd=Kd * Ts, tf=tf)


@dataclass(frozen=True)
class DiscretePid:
    """A discrete PID as it runs: gains, sample time, limits and anti-windup.

    Parameters
    ----------
    gains : PidGains
    Ts : float
        Sample time [s].
    setpoint_weight : float
        ``b`` in ``kp (b r - y)``; 1 by default.
    u_min, u_max : float
        Command saturation (``-inf``/``inf`` for none).
    anti_windup : {"back-calculation", "conditional", "none"}
    tracking_time : float or None
        Back-calculation time constant ``Tt`` [s]; ``None`` uses ``sqrt(Ti Td)`` when there is a
        derivative and ``Ti/2`` otherwise (Åström-Hägglund), and at least ``Ts``.
    rate_limit : float
        Maximum command rate [units/s]; ``inf`` for none.
    derivative_on : {"measurement", "error"}
    post : float
        Post-filter coefficient: ``u(k) = v(k) - post u(k-1)`` (0 = none).
    overflow : float
        Pair mode (0 = off): this channel is the primary of a two-actuator pair and holds its
        only integral; its saturation excess times ``overflow`` (the other actuator's units
        per unit of this one, e.g. ``A1 / (K A3)`` for the fin) goes to the other channel,
        which must have ``ki = 0``. Ignored when the other channel is not in use.
    """

    gains: PidGains
    Ts: float
    setpoint_weight: float = 1.0
    u_min: float = -math.inf
    u_max: float = math.inf
    anti_windup: str = "back-calculation"
    tracking_time: float | None = None
    rate_limit: float = math.inf
    derivative_on: str = "measurement"
    post: float = 0.0
    overflow: float = 0.0

    def __post_init__(self) -> None:
        check_positive("Ts", self.Ts)
        check_finite("setpoint_weight", self.setpoint_weight)
        if math.isnan(self.u_min) or math.isnan(self.u_max) or not self.u_min < self.u_max:
            raise InputError("u_min/u_max", "must satisfy u_min < u_max",
                             (self.u_min, self.u_max))
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise InputError("anti_windup", f"must be one of {sorted(ANTI_WINDUP_MODES)}",
                             self.anti_windup)
        if self.tracking_time is not None:
            check_positive("tracking_time", self.tracking_time)
        if math.isnan(self.rate_limit) or self.rate_limit <= 0:
            raise InputError("rate_limit", "must be > 0 (inf for none)", self.rate_limit)
        if self.derivative_on not in ("measurement", "error"):
            raise InputError("derivative_on", "must be 'measurement' or 'error'",
                             self.derivative_on)
        check_finite("post", self.post)
        if check_finite("overflow", self.overflow) < 0:
            raise InputError("overflow", "must be >= 0 (0 = no pair mode)", self.overflow)

    @property
    def effective_tracking_time(self) -> float:
        if self.tracking_time is not None:
            return float(self.tracking_time)
        g = self.gains
        if g.ki == 0 or g.kp == 0:
            return max(self.Ts, 1.0)
        Ti = abs(g.kp / g.ki)
        Td = abs(g.kd / g.kp)
        Tt = math.sqrt(Ti * Td) if Td > 0 else 0.5 * Ti
        return max(self.Ts, Tt)

    def params(self) -> np.ndarray:
        """The float64 parameter vector consumed by :func:`pid_step_inplace`."""
        p = np.zeros(P_LEN)
        g = self.gains
        p[_KP], p[_KI], p[_KD], p[_TF], p[_TS] = g.kp, g.ki, g.kd, g.tf, self.Ts
        p[_B] = self.setpoint_weight
        p[_UMIN], p[_UMAX] = self.u_min, self.u_max
        p[_AW] = ANTI_WINDUP_MODES[self.anti_windup]
        p[_TT] = self.effective_tracking_time
        p[_RATE] = self.rate_limit
        p[_DERR] = 1.0 if self.derivative_on == "error" else 0.0
        p[_POST] = self.post
        p[_OVF] = self.overflow
        return p

    def replace(self, **changes: object) -> DiscretePid:
        return dataclasses.replace(self, **changes)


def pid_init_state(r0: float = 0.0, y0: float = 0.0, derivative_on: str = "measurement",
                   u0: float = 0.0) -> np.ndarray:
    """Initial state: integral ``u0``, derivative filter 0, previous sample = first sample
    (no derivative kick)."""
    s = np.zeros(S_LEN)
    s[_SI] = u0
    s[_SYP] = (r0 - y0) if derivative_on == "error" else y0
    s[_SUP] = u0
    s[_SVP] = u0
    return s


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def pid_core(p: tuple, s0: float, s1: float, s2: float, s3: float, s4: float, r: float,
             y: float, ff: float) -> tuple[float, float, float, float, float]:
    """The controller's output part on scalars (no integrator update): ``p`` is the tuple
    :meth:`DiscretePid.params`, ``s0..s4`` the state (integral, derivative filter, previous
    measurement or error, previous output, previous unlimited post-filter output), ``ff`` a
    term added to the command before the post filter (the pair mode's overflow; 0 otherwise).
    Returns ``(u, w, d, x, e)``: the command after rate limit and saturation, the unlimited
    command, the new derivative-filter state, the sample the derivative acts on, the error.
    """
    kp, _ki, kd, tf, Ts, b, umin, umax, _aw, _tt, rate, derr, post, _ovf = p
    e = r - y
    # derivative (backward Euler, filtered)
    if derr > 0.5:
        x = e
        dsign = 1.0
    else:
        x = y
        dsign = -1.0
    d = (tf * s1 + dsign * kd * (x - s2)) / (tf + Ts)
    if abs(d) < 1e-290:
        # flush the decaying filter state to zero before it turns subnormal: subnormal
        # arithmetic is ~100x slower and a converged loop would otherwise sit there
        d = 0.0
    v = kp * (b * r - y) + s0 + d + ff
    # optional post-filter u = v - post * u_prev (unlimited)
    w = v - post * s4
    # rate limit then saturation
    # (written as selects, not branches: a noisy loop toggles them at random)
    u = w
    if rate < 1e300:
        du_max = rate * Ts
        hi = s3 + du_max
        lo = s3 - du_max
        u = hi if u > hi else u
        u = lo if u < lo else u
    u = umax if u > umax else u
    u = umin if u < umin else u
    return u, w, d, x, e


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def pid_integrate(p: tuple, s0: float, e: float, du: float, sat_hi: bool, sat_lo: bool
                  ) -> float:
    """Integrator update with anti-windup: ``du`` is the unmet command (``u - w``, < 0 when
    the output is cut from above), ``sat_hi``/``sat_lo`` whether the unlimited command lies
    above / below the limits (conditional integration holds the integral then)."""
    ki = p[1]
    Ts = p[4]
    aw = p[8]
    tt = p[9]
    inc = ki * Ts * e
    if aw == 1.0:
        inc += (Ts / tt) * du
    elif aw == 2.0:
        hold = (sat_hi and inc > 0.0) or (sat_lo and inc < 0.0)
        inc = 0.0 if hold else inc
    return s0 + inc


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def pid_update(p: tuple, s0: float, s1: float, s2: float, s3: float, s4: float, r: float,
               y: float, ff: float) -> tuple[float, float, float, float, float, float]:
    """One controller sample on scalars: ``p`` is the tuple :meth:`DiscretePid.params`,
    ``s0..s4`` the state (integral, derivative filter, previous measurement or error,
    previous output, previous unlimited post-filter output), ``ff`` a feedforward command added
    before the limits (:mod:`gpcpid.control.feedforward`; 0 for none). Returns
    ``(u, s0', s1', s2', s3', s4')`` with ``u`` the command after rate limit and saturation.

    With :func:`pid_core`, :func:`pid_integrate` and :func:`pair_update` this is the single
    source of truth for the PID equations. :func:`pid_step_inplace` is its array wrapper;
    the simulator kernel calls it on values held in registers (numba array arguments cost
    atomic reference counting on every call).
    """
    u, w, d, x, e = pid_core(p, s0, s1, s2, s3, s4, r, y, ff)
    umin = p[6]
    umax = p[7]
    s0n = pid_integrate(p, s0, e, u - w, w > umax, w < umin)
    return u, s0n, d, x, u, w


@nb.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def pair_update(pa: tuple, a0: float, a1: float, a2: float, a3: float, a4: float,
                pb: tuple, b0: float, b1: float, b2: float, b3: float, b4: float,
                r: float, y: float, ffa: float, ffb: float
                ) -> tuple[float, float, float, float, float, float,
                           float, float, float, float, float, float]:
    """One sample of a primary/secondary pair (see the module docstring): ``pa`` the
    primary (``overflow = pa[13] > 0``, holds the integral), ``pb`` the secondary (its
    integral state ``b0`` is left as it is), ``ffa``/``ffb`` their feedforward commands (0 for
    none: ``(wa - ua) ovf + 0.0`` is the overflow's own value, bit for bit). Returns
    ``(ua, a0'..a4', ub, b0'..b4')``."""
    ua, wa, da, xa, e = pid_core(pa, a0, a1, a2, a3, a4, r, y, ffa)
    ovf = pa[13]
    ub, wb, db, xb, _ = pid_core(pb, b0, b1, b2, b3, b4, r, y, (wa - ua) * ovf + ffb)
    umin = pb[6]
    umax = pb[7]
    a0n = pid_integrate(pa, a0, e, (ub - wb) / ovf, wb > umax, wb < umin)
    return ua, a0n, da, xa, ua, wa, ub, b0, db, xb, ub, wb


@nb.njit(cache=True, fastmath=False)
def pid_step_inplace(p: np.ndarray, s: np.ndarray, r: float, y: float) -> float:
    """One controller sample. Reads state ``s`` (length ``S_LEN``), overwrites it with the
    next state, returns the command after saturation and rate limiting.

    Array wrapper of :func:`pid_update` (the single source of truth for the PID equations,
    shared with the simulator kernel).
    """
    pt = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12],
          p[13])
    u, s[0], s[1], s[2], s[3], s[4] = pid_update(pt, s[0], s[1], s[2], s[3], s[4], r, y,
                                                 0.0)
    return u


def pid_step(params: np.ndarray, state: np.ndarray, r: float, y: float
             ) -> tuple[float, np.ndarray]:
    """Pure step: ``(u, new_state) = pid_step(params, state, r, y)``; ``state`` is not changed."""
    s = np.array(state, dtype=float, copy=True)
    u = pid_step_inplace(np.asarray(params, dtype=float), s, float(r), float(y))
    return u, s


def pid_tf_coefficients(g: PidGains, Ts: float, *, setpoint_weight: float = 1.0,
                        derivative_on: str = "measurement", post: float = 0.0
                        ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Coefficients (descending powers of z) of ``Cr`` and ``Cy`` for the linear controller
    (``u = Cr r - Cy y``); a measurement filter (``g.filter_tf > 0``) multiplies ``Cy`` by
    ``F(z)`` (:func:`gpcpid.control.measurement_filter.measurement_filter_tf`) and leaves the
    reference path as it is (``Cr`` over the common denominator)."""
    Ts = check_positive("Ts", Ts)
    P = np.poly1d([g.kp])
    I_num, I_den = np.poly1d([g.ki * Ts]), np.poly1d([1.0, -1.0])
    D_num, D_den = np.poly1d([g.kd, -g.kd]), np.poly1d([g.tf + Ts, -g.tf])
    den = I_den * D_den
    cy = P * den + I_num * D_den + D_num * I_den
    pr = np.poly1d([g.kp * setpoint_weight])
    cr = pr * den + I_num * D_den
    if derivative_on == "error":
        cr = cr + D_num * I_den
    post_num, post_den = np.poly1d([1.0, 0.0]), np.poly1d([1.0, post])
    if post != 0.0:
        cy, cr, den = cy * post_num, cr * post_num, den * post_den
    if g.filter_tf > 0.0:
        fn, fd = measurement_filter_tf(g.filter_tf, Ts)
        cy, cr, den = cy * np.poly1d(fn), cr * np.poly1d(fd), den * np.poly1d(fd)
    # normalise to a monic denominator
    lead = den.coeffs[0]
    return ((np.atleast_1d(cr.coeffs / lead), den.coeffs / lead),
            (np.atleast_1d(cy.coeffs / lead), den.coeffs / lead))


def pid_tf(g: PidGains, Ts: float, **kw: object):
    """``(Cr, Cy)`` as python-control discrete transfer functions with ``dt = Ts``."""
    import control

    (nr, dr), (ny, dy) = pid_tf_coefficients(g, Ts, **kw)  # type: ignore[arg-type]
    return control.tf(nr, dr, Ts), control.tf(ny, dy, Ts)


@nb.njit(cache=True, fastmath=False)
def _pair_step_inplace(pa: np.ndarray, sa: np.ndarray, pb: np.ndarray, sb: np.ndarray, r: float,
                       y: float) -> tuple[float, float]:
    ta = (pa[0], pa[1], pa[2], pa[3], pa[4], pa[5], pa[6], pa[7], pa[8], pa[9], pa[10], pa[11],
          pa[12], pa[13])
    tb = (pb[0], pb[1], pb[2], pb[3], pb[4], pb[5], pb[6], pb[7], pb[8], pb[9], pb[10], pb[11],
          pb[12], pb[13])
    (ua, sa[0], sa[1], sa[2], sa[3], sa[4], ub, sb[0], sb[1], sb[2], sb[3],
     sb[4]) = pair_update(ta, sa[0], sa[1], sa[2], sa[3], sa[4], tb, sb[0], sb[1], sb[2], sb[3],
                          sb[4], r, y, 0.0, 0.0)
    return ua, ub


def pair_step(params_a: np.ndarray, state_a: np.ndarray, params_b: np.ndarray,
              state_b: np.ndarray, r: float, y: float
              ) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Pure step of a primary/secondary pair (:func:`pair_update`): returns
    ``(u_a, u_b, new_state_a, new_state_b)``; the inputs are not changed."""
    sa = np.array(state_a, dtype=float, copy=True)
    sb = np.array(state_b, dtype=float, copy=True)
    ua, ub = _pair_step_inplace(np.asarray(params_a, dtype=float), sa,
                                np.asarray(params_b, dtype=float), sb, float(r), float(y))
    return ua, ub, sa, sb


def loop_controller(channels: dict[str, tuple], Ts: float,
                    names: tuple[str, ...] = ("fin", "thruster")
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimal state space ``(A, B, C, D)`` of the linear loop controller from ``[r, y]`` to
    ``[u_fin, u_thruster]`` (limits off), for ``channels[ch] = (gains, post, derivative_on[,
    setpoint_weight])``: :func:`pid_loop_controller`'s PIDs acting on the filtered measurement
    when the gains carry a measurement filter (``filter_tf > 0``, one filter shared by the
    channels: one sensor), whose two states (:func:`gpcpid.control.measurement_filter.
    measurement_filter_ss`) come last."""
    tfs = {float(v[0].filter_tf) for v in channels.values()}
    if len(tfs) > 1:
        raise InputError("filter_tf", "the channels of one loop share one measurement filter "
                         "(one sensor): give them the same filter_tf", sorted(tfs))
    A, B, C, D = pid_loop_controller(channels, Ts, names)
    ftf = tfs.pop() if tfs else 0.0
    if ftf == 0.0:
        return A, B, C, D
    Af, Bf, Cf, Df = measurement_filter_ss(ftf, Ts)
    n, nf = A.shape[0], Af.shape[0]
    Br, By = B[:, :1], B[:, 1:]
    Dr, Dy = D[:, :1], D[:, 1:]
    An = np.block([[A, By @ Cf], [np.zeros((nf, n)), Af]])
    Bn = np.block([[Br, By @ Df], [np.zeros((nf, 1)), Bf]])
    Cn = np.hstack([C, Dy @ Cf])
    Dn = np.hstack([Dr, Dy @ Df])
    return An, Bn, Cn, Dn


def pid_loop_controller(channels: dict[str, tuple], Ts: float,
                        names: tuple[str, ...] = ("fin", "thruster")
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimal state space ``(A, B, C, D)`` of the linear loop controller from ``[r, y]`` to
    ``[u_fin, u_thruster]`` (limits off), for ``channels[ch] = (gains, post, derivative_on[,
    setpoint_weight])``.

    States: one integral of the error ``I(k+1) = I(k) + Ts e(k)`` (every channel's integral
    action is ``ki_i I``: the PIDs integrate the same error, so one state serves them all, and
    the pair mode's shared integral is exactly this), one state per channel with a derivative
    (``q(k+1) = a q(k) + s g (a - 1) x(k)``, ``d(k) = q(k) + s g x(k)`` with ``a = tf/(tf+Ts)``,
    ``g = kd/(tf+Ts)``, ``x`` the measurement (``s = -1``) or the error (``s = +1``)), and one
    per channel with a post filter. A channel not in ``channels`` has a zero output row.
    """
    has_int = any(v[0].ki != 0.0 for v in channels.values())
    idx: dict[str, int] = {}
    n = 1 if has_int else 0
    for ch, v in channels.items():
        if v[0].kd != 0.0:
            idx[f"d_{ch}"] = n
            n += 1
    for ch, v in channels.items():
        if v[1] != 0.0:
            idx[f"p_{ch}"] = n
            n += 1
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    C = np.zeros((len(names), n))
    D = np.zeros((len(names), 2))
    if has_int:
        A[0, 0] = 1.0
        B[0] = [Ts, -Ts]
    for ch, v in channels.items():
        g, post, don = v[0], v[1], v[2]
        b = v[3] if len(v) > 3 else 1.0
        o = names.index(ch)
        cv = np.zeros(n)
        dv = np.array([g.kp * b, -g.kp])
        if has_int:
            cv[0] = g.ki
        if g.kd != 0.0:
            j = idx[f"d_{ch}"]
            a = g.tf / (g.tf + Ts)
            gg = g.kd / (g.tf + Ts)
            s, xrow = (1.0, np.array([1.0, -1.0])) if don == "error" else (-1.0,
                                                                          np.array([0.0, 1.0]))
            A[j, j] = a
            B[j] = s * gg * (a - 1.0) * xrow
            cv[j] += 1.0
            dv = dv + s * gg * xrow
        if post != 0.0:
            j = idx[f"p_{ch}"]
            # u = v - post * u_prev, state u_prev
            A[j] += cv
            A[j, j] -= post
            B[j] = dv
            cv = cv.copy()
            cv[j] -= post
        C[o] = cv
        D[o] = dv
    return A, B, C, D
