"""Order reduction of a channel to second order plus dead time (paper eq. 15).

``g = (d s + c) / (s^2 + alpha1 s + alpha0) e^{-L s}``, i.e. ``(d s + c)/((s + a)(s + b))`` with
``a, b`` the roots' negatives. Methods:

``"dominant"`` (default)
    Keep the two slowest poles (the rigid body's 0 and ``-A2`` for a roll channel) and fold
    every faster lag into the delay by its first-order (Taylor) match: a real pole ``1/(tau s+1)``
    adds ``tau``; a pair ``w^2/(s^2 + 2 eta w s + w^2)`` adds ``2 eta / w``; a LHP zero
    ``(tau_z s + 1)`` subtracts ``tau_z``; a right-half-plane (inverse-response) zero
    ``(-T0 s + 1) ~ e^{-T0 s}`` adds ``T0`` (Skogestad 2003). The gain keeps the low-frequency
    behaviour exactly (DC gain, or the velocity constant for an integrating channel). When the
    slowest pole is real and the next is one of a complex pair, the pair becomes one real lag of
    time constant ``2 eta / w``. Right-half-plane poles are refused (use ``"frequency"``).
    Roots that rounding split off a repeated real root (``|Im| <= 0.05 |root|``) are real. A
    first-order plant gets a placeholder second pole at ``-FAST_POLE``.
``"half_rule"``
    Skogestad's half rule: as ``"dominant"``, but half of the largest neglected time constant
    is added to the second dominant time constant (so only the other half goes to the delay).
``"frequency"``
    Least-squares fit of the complex frequency response (relative error, log-spaced grid) up to
    a stated bandwidth ``w_max``, with the low-frequency behaviour constrained as above.
    Started from ``"dominant"``.

Every result carries its fit error (:meth:`ReducedModel.fit_errors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.lti.convert import tf2ss
from gpcpid.lti.zoh import zoh

__all__ = ["FAST_POLE", "REAL_TOL", "REDUCTION_METHODS", "FitErrors", "ReducedModel",
           "freqresp_delay", "reduce"]

REDUCTION_METHODS = ("dominant", "half_rule", "frequency")
#: placeholder second pole [rad/s] that keeps a first-order plant in the second-order form
FAST_POLE = 1e6
#: roots with ``|Im| <= REAL_TOL |root|`` are treated as real (split repeated roots)
REAL_TOL = 0.05


def freqresp_delay(num: np.ndarray, den: np.ndarray, delay: float, w: np.ndarray) -> np.ndarray:
    """Exact ``G(jw) e^{-jwL}`` of a rational ``num/den`` (descending powers of s)."""
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * delay)


@dataclass(frozen=True)
class FitErrors:
    """Fit quality of a reduction.

    ``freq_max_rel``: max over ``w`` in ``[w_min, w_max]`` of ``|G - Gr| / |G|`` (exact delays).
    ``step_max_rel``: max over the horizon of ``|y - yr|`` divided by ``max|y|``, step responses
    computed exactly at ``Ts_step`` (ZOH of a step is exact).
    """

    freq_max_rel: float
    w_max: float
    step_max_rel: float
    step_horizon: float

    def to_dict(self) -> dict[str, float]:
        return {"freq_max_rel": self.freq_max_rel, "w_max": self.w_max,
                "step_max_rel": self.step_max_rel, "step_horizon": self.step_horizon}


@dataclass(frozen=True)
class ReducedModel:
    """``(d s + c)/(s^2 + alpha1 s + alpha0) e^{-delay s}`` plus the full model it came from."""

    c: float
    d: float
    alpha1: float
    alpha0: float
    delay: float
    method: str
    full_num: tuple[float, ...]
    full_den: tuple[float, ...]
    full_delay: float

    @property
    def num(self) -> np.ndarray:
        return np.array([self.d, self.c]) if self.d != 0 else np.array([self.c])

    @property
    def den(self) -> np.ndarray:
        return np.array([1.0, self.alpha1, self.alpha0])

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def a(self) -> float:
        """Smaller-magnitude pole's negative (``a`` in eq. 15; complex pairs give the real part)."""
        r = sorted(-self.poles, key=abs)
        return float(np.real(r[0]))

    @property
    def b(self) -> float:
        r = sorted(-self.poles, key=abs)
        return float(np.real(r[1]))

    def tf(self):
        """python-control continuous transfer function (without the delay)."""
        import control

        return control.tf(self.num, self.den)

    def frequency_response(self, w: np.ndarray) -> np.ndarray:
        return freqresp_delay(self.num, self.den, self.delay, w)

    def fit_errors(self, w_max: float, *, w_min: float = 1e-3, n: int = 2000,
                   step_horizon: float | None = None, n_step: int = 4000) -> FitErrors:
        """Fit errors up to ``w_max`` [rad/s] and over a step horizon [s] (default
        ``max(20 L, 5/|slowest non-zero pole|)`` capped at 100 s), the step responses sampled
        exactly at ``n_step`` points."""
        w_max = check_positive("w_max", w_max)
        w = np.logspace(np.log10(min(w_min, w_max / 10)), np.log10(w_max), n)
        G = freqresp_delay(np.array(self.full_num), np.array(self.full_den), self.full_delay, w)
        Gr = self.frequency_response(w)
        fe = float(np.max(np.abs(G - Gr) / np.abs(G)))
        if step_horizon is None:
            nz = [abs(p) for p in self.poles if abs(p) > 1e-9]
            step_horizon = max(20 * self.full_delay, 5.0 / min(nz) if nz else 1.0, 0.5)
            step_horizon = min(step_horizon, 100.0)
        Ts_step = step_horizon / n_step
        y = _step(np.array(self.full_num), np.array(self.full_den), self.full_delay,
                  step_horizon, Ts_step)
        yr = _step(self.num, self.den, self.delay, step_horizon, Ts_step)
        se = float(np.max(np.abs(y - yr)) / max(np.max(np.abs(y)), 1e-300))
        return FitErrors(fe, float(w_max), se, float(step_horizon))

    def to_dict(self) -> dict[str, list[float] | float]:
        return {"num": [float(x) for x in self.num], "den": [float(x) for x in self.den],
                "delay": float(self.delay)}


def _step(num: np.ndarray, den: np.ndarray, delay: float, horizon: float, Ts: float
          ) -> np.ndarray:
    """Exact unit-step response of ``num/den e^{-delay s}`` at ``t_k = k Ts``, ``k <= horizon/Ts``.

    ``y(t) = y0(t - delay)`` with ``y0`` the delay-free response; ``y0`` is propagated exactly
    from the first non-negative shifted time ``tau_j = j Ts - delay`` with the ZOH matrices
    (a step is constant, so the recursion is exact).
    """
    A, B, Cm, Dm = tf2ss(num, den)
    C, D = Cm[0], float(Dm[0, 0])
    n = round(horizon / Ts) + 1
    y = np.zeros(n)
    j = math.ceil(delay / Ts - 1e-12)
    if j >= n:
        return y
    delta = j * Ts - delay
    if A.shape[0] == 0:
        y[j:] = D
        return y
    _, x = zoh(A, B, max(delta, 0.0))
    x = x[:, 0]
    Phi, Gam = zoh(A, B, Ts)
    g = Gam[:, 0]
    for k in range(j, n):
        y[k] = C @ x + D
        x = Phi @ x + g
    return y


def _snap_real(r: np.ndarray) -> np.ndarray:
    """Roots whose imaginary part is at most :data:`REAL_TOL` of their magnitude made real.

    Rounding splits an ``n``-fold real root into a ring of radius about ``eps^(1/n)`` times its
    magnitude (``(s + 1)^3``: 6e-6, ``(s + 1)^8``: 2e-2); a pair with ``|Im| <= 0.05 |p|`` has
    ``zeta >= 0.9987`` and differs from the real double root at its real part by at most
    0.25 % in the quadratic's constant term.
    """
    r = np.asarray(r, dtype=complex).copy()
    small = np.abs(np.imag(r)) <= REAL_TOL * np.abs(r)
    r[small] = np.real(r[small])
    return r


def _lowfreq(num: np.ndarray, den: np.ndarray) -> tuple[int, float]:
    """Number of integrators and the low-frequency gain ``lim s^k G(s)``."""
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    k = 0
    while len(den) > 1 and abs(den[-1]) <= 1e-14 * np.max(np.abs(den)):
        den = den[:-1]
        k += 1
    if abs(num[-1]) == 0:
        raise InputError("tf", "numerator has a zero at s = 0; cannot reduce (zero DC behaviour)")
    return k, float(num[-1] / den[-1])


def reduce(num: np.ndarray | list[float], den: np.ndarray | list[float], delay: float = 0.0, *,
           method: str = "dominant", w_max: float | None = None) -> ReducedModel:
    """Reduce ``num/den e^{-delay s}`` (continuous, proper) to second order plus dead time.

    Parameters
    ----------
    num, den : array_like
        Coefficients, descending powers of ``s``.
    delay : float
        Transport delay [s], >= 0.
    method : {"dominant", "half_rule", "frequency"}
    w_max : float, optional
        Fit bandwidth for ``"frequency"`` [rad/s]; default ``1 / (2 delay_reduced)`` of the
        dominant reduction (about the achievable crossover).

    Examples
    --------
    Fin channel at high altitude (A1 = 0.02, A2 = 0.1, fin servo 60 rad/s / 0.6, sensor
    2 pi 100 rad/s / 0.7, 10 ms delay):

    >>> from gpcpid.plant import condition
    >>> G, L = condition("high").channel("fin")
    >>> r = reduce(G.num[0][0], G.den[0][0], L)
    >>> round(r.c, 4), round(r.alpha1, 4), round(r.alpha0, 4), round(r.delay, 5)
    (0.02, 0.1, 0.0, 0.03223)
    """
    if method not in REDUCTION_METHODS:
        raise InputError("method", f"must be one of {list(REDUCTION_METHODS)}", method)
    delay = check_nonneg("delay", delay)
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if num.size == 0 or not np.any(num):
        raise InputError("tf", "numerator is zero; a zero transfer function cannot be reduced")
    if den.size == 0 or not np.any(den):
        raise InputError("tf", "denominator is zero")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError("tf", "coefficients must be finite")
    if len(num) > len(den):
        raise InputError("tf", "improper transfer function; only proper ones are allowed")
    k, K0 = _lowfreq(num, den)
    if k > 2:
        raise InputError("tf", f"has {k} integrators; at most 2 fit the second-order form")
    poles = _snap_real(np.roots(den))
    zeros = _snap_real(np.roots(num)) if len(num) > 1 else np.array([])
    if np.any(np.real(poles) > 1e-12) and method != "frequency":
        # an unstable pole cannot be folded into a delay; a RHP zero can (below)
        raise InputError("tf", "has right-half-plane poles; the 'dominant' and 'half_rule' "
                         "reductions cannot fold them, use reduction 'frequency'")
    # sort poles by magnitude; integrators first
    order = np.argsort(np.abs(poles), kind="stable")
    poles = poles[order]
    dom = list(poles[:2])
    extra = 0.0
    if len(dom) == 2 and abs(np.imag(dom[0])) > 0:
        # slowest is one of a complex pair: keep the pair
        dom = [dom[0], np.conj(dom[0])]
    elif len(dom) == 2 and abs(np.imag(dom[1])) > 0:
        # slowest real, next one of a complex pair: the pair becomes one real lag of its
        # first-order (Taylor) time constant 2 zeta/wn (the same match that folds a pair
        # into the delay), so the pair is never split
        wn = abs(dom[1])
        dom = [dom[0], -wn / (2.0 * (-np.real(dom[1]) / wn))]
        for q in (poles[1], np.conj(poles[1])):
            poles = np.delete(poles, int(np.argmin(np.abs(poles - q))))
        poles = np.concatenate([[dom[0], dom[1]], poles[1:]])
    rest = list(poles)
    for p_ in dom:
        idx = int(np.argmin(np.abs(np.array(rest) - p_)))
        rest.pop(idx)
    neglected_tc: list[float] = []
    i = 0
    rest_arr = np.array(rest)
    used = np.zeros(len(rest_arr), dtype=bool)
    while i < len(rest_arr):
        if used[i]:
            i += 1
            continue
        pr = rest_arr[i]
        used[i] = True
        if abs(np.imag(pr)) > 1e-12:
            j = int(np.argmin(np.abs(rest_arr - np.conj(pr)) + used * 1e300))
            used[j] = True
            wn = abs(pr)
            zeta = -np.real(pr) / wn
            extra += 2 * zeta / wn
        else:
            tau = 1.0 / abs(np.real(pr))
            extra += tau
            neglected_tc.append(tau)
        i += 1
    for z in zeros:
        # LHP zero (tau_z s + 1) subtracts tau_z; a LHP pair subtracts 2 zeta/wn (= -2 Re z/|z|^2).
        # A RHP (inverse-response) zero (-T0 s + 1) ~ e^{-T0 s} ADDS T0 to the delay (Skogestad
        # 2003, sec. 3: "inverse response time constants" go to the effective delay); the same
        # first-order term -Re z/|z|^2 has that sign for Re z > 0.
        if abs(z) > 1e-12:
            extra -= float(-np.real(z) / abs(z) ** 2)
    if len(poles) < 2:
        # first-order plant: a pole far beyond any bandwidth keeps the second-order form
        dom = [*list(poles), -FAST_POLE]
    dom_den = np.real(np.poly(dom))
    if method == "half_rule" and neglected_tc:
        tmax = max(neglected_tc)
        extra -= tmax / 2
        # second dominant pole: time constant + tmax/2
        pa, pb = sorted(dom, key=abs)
        if abs(pb) > 1e-12 and abs(np.imag(pb)) < 1e-12:
            tau2 = 1.0 / abs(np.real(pb)) + tmax / 2
            pb = -1.0 / tau2
            dom_den = np.real(np.poly([pa, pb]))
    L = delay + max(extra, 0.0)
    alpha1, alpha0 = float(dom_den[1]), float(dom_den[2])
    # low-frequency match: s^k G -> K0
    if k == 0:
        c = K0 * alpha0
    elif k == 1:
        c = K0 * alpha1
    else:
        c = K0
    red = ReducedModel(c=float(c), d=0.0, alpha1=alpha1, alpha0=alpha0, delay=float(L),
                       method="dominant" if method == "dominant" else method,
                       full_num=tuple(float(x) for x in num),
                       full_den=tuple(float(x) for x in den), full_delay=float(delay))
    if method == "frequency":
        red = _fit_frequency(red, k, K0, w_max if w_max is not None else 1.0 / (2 * max(L, 1e-3)))
    return red


def _fit_frequency(start: ReducedModel, k: int, K0: float, w_max: float) -> ReducedModel:
    w_max = check_positive("w_max", w_max)
    w = np.logspace(np.log10(w_max) - 3, np.log10(w_max), 400)
    G = freqresp_delay(np.array(start.full_num), np.array(start.full_den), start.full_delay, w)

    def build(x: np.ndarray) -> tuple[float, float, float, float, float]:
        # parameters: log pole(s) and zero-time and delay, low-frequency gain fixed
        if k == 0:
            pa, pb, tz, L = np.exp(x[0]), np.exp(x[1]), x[2], abs(x[3])
            alpha1, alpha0 = pa + pb, pa * pb
            c = K0 * alpha0
        elif k == 1:
            pa, tz, L = np.exp(x[0]), x[1], abs(x[2])
            alpha1, alpha0 = pa, 0.0
            c = K0 * alpha1
        else:
            tz, L = x[0], abs(x[1])
            alpha1, alpha0, c = 0.0, 0.0, K0
        return c, c * tz, alpha1, alpha0, L

    def resid(x: np.ndarray) -> np.ndarray:
        c, d, a1, a0, L = build(x)
        Gr = freqresp_delay(np.array([d, c]), np.array([1.0, a1, a0]), L, w)
        r = (Gr - G) / G
        return np.concatenate([r.real, r.imag])

    poles = sorted(-np.real(start.poles), key=abs)
    if k == 0:
        x0 = np.array([np.log(max(poles[0], 1e-9)), np.log(max(poles[1], 1e-9)), 0.0,
                       start.delay])
    elif k == 1:
        x0 = np.array([np.log(max(start.alpha1, 1e-9)), 0.0, start.delay])
    else:
        x0 = np.array([0.0, start.delay])
    from scipy.optimize import least_squares  # only this method needs scipy.optimize

    sol = least_squares(resid, x0, method="lm", max_nfev=2000)
    c, d, a1, a0, L = build(sol.x)
    return ReducedModel(c=float(c), d=float(d), alpha1=float(a1), alpha0=float(a0),
                        delay=float(L), method="frequency", full_num=start.full_num,
                        full_den=start.full_den, full_delay=start.full_delay)
