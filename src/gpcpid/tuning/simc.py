"""Skogestad's SIMC PID tuning rules for the paper's reduced model (eq. 15).

Reference: S. Skogestad, "Simple analytic rules for model reduction and PID controller
tuning", *J. Process Control* 13 (2003) 291-309 (Table 1 / eqs. 23-30).

The model is ``g(s) = (d s + c) / ((s + a)(s + b)) e^{-L s}`` with ``a, b >= 0``. SIMC
is applied to the time-constant form of it:

* stable, ``a, b > 0``: ``g = k e^{-θs} / ((τ1 s + 1)(τ2 s + 1))`` with ``k = c/(a b)``,
  ``τ1 = 1/min(a, b)`` (the larger time constant), ``τ2 = 1/max(a, b)``::

      Kc = τ1 / (k (τc + θ)),  τI = min(τ1, 4 (τc + θ)),  τD = τ2

* integrating with lag, one of ``a, b`` zero: ``g = k' e^{-θs} / (s (τ2 s + 1))`` with
  ``k' = c/b``, ``τ2 = 1/b`` (``b`` the nonzero pole)::

      Kc = 1 / (k' (τc + θ)),  τI = 4 (τc + θ),  τD = τ2

* double integrating, ``a = b = 0``: ``g = k'' e^{-θs} / s^2`` with ``k'' = c``::

      Kc = 1 / (4 k'' (τc + θ)^2),  τI = 4 (τc + θ),  τD = 4 (τc + θ)

with ``θ = L``. The default ``τc = θ`` is Skogestad's "tight control" choice. The
result is a series (cascade) PID ``Kc (1 + 1/(τI s)) (1 + τD s)``; it is returned as
the project's parallel gains (exact for the ideal, unfiltered controller)::

    kp = Kc (1 + τD/τI),  ki = Kc/τI,  kd = Kc τD

A zero, ``d != 0`` (this module's choice)
-----------------------------------------
SIMC has no rule for a numerator term as such; its model-reduction rules remove it
first. With ``T0 = d/c``:

* ``T0 < 0`` is a right-half-plane (inverse-response) zero. It is **refused** with an
  :class:`~gpcpid.errors.InputError`: the model should be reduced again with the zero
  folded into the delay (Skogestad's rule ``-T0 s + 1 ≈ e^{-T0 s}``) before calling this.
* ``T0 > 0`` is a left-half-plane zero (a lead), approximated by cancelling it against
  a denominator time constant ``τ0`` with Skogestad's rules T1-T3 (his eq. 10). ``τ0``
  is the closest larger denominator time constant (an integrator counts as
  ``τ0 = inf``), or the largest one when ``T0`` exceeds both::

      (T0 s + 1)/(τ0 s + 1) ≈ T0/τ0                     if T0 >= τ0 >= θ       (T1)
                            ≈ T0/θ                      if T0 >= θ >= τ0       (T1a)
                            ≈ 1                         if θ >= T0 >= τ0       (T1b)
                            ≈ T0/τ0                     if τ0 >= T0 >= 5θ      (T2)
                            ≈ (τ̃0/τ0)/((τ̃0 - T0) s + 1) with τ̃0 = min(τ0, 5θ) >= T0 (T3)

  The remaining first- or second-order model is tuned with the rules above (a
  first-order model gets a PI controller, ``τD = 0``). :attr:`SimcDesign.zero_rule`
  records which rule was used.

A negative ``c`` (negative gain) is allowed; ``Kc`` then has the sign of ``c``.

Examples
--------
>>> d = simc_gains(c=0.02, d=0.0, a=0.0, b=0.1, delay=0.05)
>>> d.form, round(d.kc, 3), round(d.tau_i, 3), round(d.tau_d, 3)
('integrating', 50.0, 0.4, 10.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gpcpid.control.pid import PidGains
from gpcpid.defaults import DEFAULT_TAU_F
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.lti.reduction import REAL_TOL, ReducedModel

__all__ = ["SimcDesign", "reduced_poles", "series_to_parallel", "simc_gains", "simc_reduced"]


@dataclass(frozen=True)
class SimcDesign:
    """Result of :func:`simc_gains`.

    Attributes
    ----------
    gains : PidGains
        Continuous parallel gains (``tf`` as requested).
    tau_c : float
        Closed-loop time constant used [s].
    kc, tau_i, tau_d : float
        Series (cascade) form ``Kc (1 + 1/(τI s)) (1 + τD s)``; ``tau_d = 0`` for PI.
    form : str
        Model form the rule was applied to: ``"stable"`` (``k/((τ1 s+1)(τ2 s+1))``, ``τ2``
        may be 0), ``"integrating"`` (``k'/(s (τ2 s+1))``, ``τ2`` may be 0) or
        ``"double-integrating"`` (``k''/s^2``).
    gain : float
        ``k``, ``k'`` or ``k''`` according to ``form``.
    tau1 : float
        Larger time constant [s] (``inf`` for the integrating forms).
    tau2 : float
        Smaller time constant [s] (``inf`` for the double integrator).
    theta : float
        Effective delay ``θ`` [s].
    zero_rule : str or None
        ``None`` when ``d = 0``, else the rule (``"T1"``, ``"T1a"``, ``"T1b"``, ``"T2"``,
        ``"T3"``) used to remove the left-half-plane zero.
    """

    gains: PidGains
    tau_c: float
    kc: float
    tau_i: float
    tau_d: float
    form: str
    gain: float
    tau1: float
    tau2: float
    theta: float
    zero_rule: str | None = None


def series_to_parallel(kc: float, tau_i: float, tau_d: float, tf: float = DEFAULT_TAU_F
                       ) -> PidGains:
    """``Kc (1 + 1/(τI s)) (1 + τD s)`` -> parallel ``kp + ki/s + kd s``.

    ``kp = Kc (1 + τD/τI)``, ``ki = Kc/τI``, ``kd = Kc τD``.
    """
    kc = check_finite("kc", kc)
    tau_i = check_positive("tau_i", tau_i)
    tau_d = check_nonneg("tau_d", tau_d)
    return PidGains(kp=kc * (1.0 + tau_d / tau_i), ki=kc / tau_i, kd=kc * tau_d, tf=tf)


def _remove_zero(T0: float, p_slow: float, p_fast: float, theta: float
                 ) -> tuple[str, float, float, float]:
    """Apply Skogestad's T1-T3 to ``(T0 s + 1)/((s + p_slow)(s + p_fast))``.

    Returns ``(rule, m, tau_new, p_other)`` meaning the approximation
    ``m / ((tau_new s + 1)(s + p_other))`` (``tau_new = 0`` for a static factor).
    """
    tau_slow = math.inf if p_slow == 0 else 1.0 / p_slow
    tau_fast = math.inf if p_fast == 0 else 1.0 / p_fast
    # closest larger denominator time constant; the largest one if T0 exceeds both
    if tau_fast >= T0:
        tau0, p_other = tau_fast, p_slow
    else:
        tau0, p_other = tau_slow, p_fast
    # (T0 s + 1)/(s + p0) = tau0 (T0 s + 1)/(tau0 s + 1)  (= (T0 s + 1)/s for p0 = 0)
    if tau0 <= T0:  # tau0 finite here
        if tau0 >= theta:
            return "T1", T0, 0.0, p_other  # tau0 * T0/tau0
        if theta <= T0:
            return "T1a", tau0 * T0 / theta, 0.0, p_other
        return "T1b", tau0, 0.0, p_other
    if 5.0 * theta <= T0:
        return "T2", T0, 0.0, p_other  # tau0 * T0/tau0, also for tau0 = inf
    tt0 = min(tau0, 5.0 * theta)
    return "T3", tt0, tt0 - T0, p_other  # tau0 * (tt0/tau0)/((tt0 - T0) s + 1)


def simc_gains(c: float, d: float, a: float, b: float, delay: float,
               tau_c: float | None = None, tf: float = DEFAULT_TAU_F) -> SimcDesign:
    """SIMC PID for ``g = (d s + c)/((s + a)(s + b)) e^{-delay s}``.

    Parameters
    ----------
    c, d : float
        Numerator ``d s + c``; ``c != 0``. ``d/c < 0`` (right-half-plane zero) is refused;
        ``d/c > 0`` is handled by Skogestad's T1-T3 rules (module docstring).
    a, b : float
        Poles at ``-a`` and ``-b``, both ``>= 0`` (0 = integrator).
    delay : float
        Effective delay ``θ >= 0`` [s].
    tau_c : float, optional
        Closed-loop time constant ``τc > 0``; default ``θ`` (tight control), which needs
        ``delay > 0``.
    tf : float
        Derivative filter time constant of the returned gains.

    Returns
    -------
    SimcDesign

    Raises
    ------
    InputError
        Non-finite inputs, ``c = 0``, negative ``a`` or ``b``, negative delay, a
        right-half-plane zero, ``tau_c <= 0``, or ``delay = 0`` with no ``tau_c``.
    """
    c = check_finite("c", c)
    d = check_finite("d", d)
    a = check_nonneg("a", a)
    b = check_nonneg("b", b)
    theta = check_nonneg("delay", delay)
    check_nonneg("tf", tf)
    if c == 0.0:
        raise InputError("c", "must be nonzero (the model's static gain term)", c)
    if tau_c is None:
        if theta == 0.0:
            raise InputError("tau_c", "must be given (> 0) when delay = 0; the SIMC "
                             "default tau_c = delay needs a delay > 0")
        tau_c = theta
    else:
        tau_c = check_positive("tau_c", tau_c)
    p_slow, p_fast = min(a, b), max(a, b)
    rule: str | None = None
    if d != 0.0:
        T0 = d / c
        if T0 < 0:
            raise InputError("d", "d/c < 0 puts a right-half-plane zero at s = "
                             f"{-c / d:.6g}; SIMC here needs d/c >= 0 (fold an inverse "
                             "response into the delay first)", d)
        rule, m, tau_new, p_other = _remove_zero(T0, p_slow, p_fast, theta)
        # c (T0 s + 1)/((s+p_slow)(s+p_fast)) ≈ c m / ((tau_new s + 1)(s + p_other))
        if p_other > 0:
            k, taus = c * m / p_other, sorted([tau_new, 1.0 / p_other], reverse=True)
            form, gain, tau1, tau2 = "stable", k, taus[0], taus[1]
        else:
            form, gain, tau1, tau2 = "integrating", c * m, math.inf, tau_new
    elif p_slow > 0:
        form, gain, tau1, tau2 = "stable", c / (a * b), 1.0 / p_slow, 1.0 / p_fast
    elif p_fast > 0:
        form, gain, tau1, tau2 = "integrating", c / p_fast, math.inf, 1.0 / p_fast
    else:
        form, gain, tau1, tau2 = "double-integrating", c, math.inf, math.inf

    return _rule(form, gain, tau1, tau2, theta, float(tau_c), tf, rule)


def _rule(form: str, gain: float, tau1: float, tau2: float, theta: float, tau_c: float,
          tf: float, rule: str | None = None) -> SimcDesign:
    """The SIMC table for the time-constant form ``form`` (module docstring)."""
    tc = tau_c + theta
    if form == "stable":
        kc = tau1 / (gain * tc)
        tau_i = min(tau1, 4.0 * tc)
        tau_d = tau2
    elif form == "integrating":
        kc = 1.0 / (gain * tc)
        tau_i = 4.0 * tc
        tau_d = tau2
    else:
        kc = 1.0 / (gain * 4.0 * tc * tc)
        tau_i = 4.0 * tc
        tau_d = 4.0 * tc
    gains = series_to_parallel(kc, tau_i, tau_d, tf)
    return SimcDesign(gains=gains, tau_c=float(tau_c), kc=kc, tau_i=tau_i, tau_d=tau_d,
                      form=form, gain=gain, tau1=tau1, tau2=tau2, theta=theta,
                      zero_rule=rule)


def reduced_poles(alpha1: float, alpha0: float) -> tuple[float, float]:
    """``(a, b)``, ``a <= b``: the negatives of the roots of ``s^2 + alpha1 s + alpha0`` as real
    numbers.

    A double real root that rounding split into a complex pair (``1/(1 + 5 s)^2``,
    ``1/(1 + s)^3`` reduced) has a discriminant ``alpha1^2 - 4 alpha0`` that is negative by a
    rounding error; a pair with ``|Im| <= REAL_TOL |root|`` (:data:`gpcpid.lti.reduction.REAL_TOL`,
    ``zeta >= 0.9987``) is read as the real double root ``alpha1 / 2``. A genuinely complex pair
    is refused (:class:`InputError`).
    """
    a1, a0 = check_finite("alpha1", alpha1), check_finite("alpha0", alpha0)
    disc = a1 * a1 - 4.0 * a0
    if disc >= 0.0:
        r = math.sqrt(disc)
        # numerically stable pair of roots of s^2 + a1 s + a0 (negated)
        big = 0.5 * (a1 + math.copysign(r, a1)) if a1 != 0.0 else 0.5 * r
        small = a0 / big if big != 0.0 else 0.0
        lo, hi = sorted((big, small))
        return float(lo), float(hi)
    im = 0.5 * math.sqrt(-disc)
    if im <= REAL_TOL * math.sqrt(abs(a0)):
        return 0.5 * a1, 0.5 * a1
    raise InputError("tf", "reduced model has complex poles (zeta = "
                     f"{a1 / (2.0 * math.sqrt(a0)):.3g}); SIMC needs real ones")


def simc_reduced(red: object, tau_c: float | None = None, tf: float = DEFAULT_TAU_F
                 ) -> SimcDesign:
    """SIMC PID for a :class:`gpcpid.lti.reduction.ReducedModel`.

    The reduced poles are read as real by :func:`reduced_poles` (split double roots), and a
    first-order plant is tuned as the first-order model it is: the reduction's placeholder
    fast pole (:data:`gpcpid.lti.reduction.FAST_POLE`) is dropped, so the result is a PI with
    ``kd = 0`` exactly (``k e^{-θs}/(τ1 s + 1)``: ``Kc = τ1/(k (τc + θ))``,
    ``τI = min(τ1, 4 (τc + θ))``; ``k' e^{-θs}/s``: ``Kc = 1/(k' (τc + θ))``,
    ``τI = 4 (τc + θ)``).

    Examples
    --------
    >>> from gpcpid.lti.reduction import reduce
    >>> d = simc_reduced(reduce([2.0], [3.0, 1.0], 0.5))
    >>> d.kc, d.tau_i, d.gains.kd
    (1.5, 3.0, 0.0)
    """
    if not isinstance(red, ReducedModel):
        raise InputError("red", "must be a ReducedModel")
    theta = check_nonneg("delay", red.delay)
    full_den = list(red.full_den)
    while full_den and full_den[0] == 0.0:
        full_den.pop(0)
    if len(full_den) == 2 and red.method != "frequency" and red.d == 0.0:
        if tau_c is None:
            if theta == 0.0:
                raise InputError("tau_c", "must be given (> 0) when delay = 0; the SIMC "
                                 "default tau_c = delay needs a delay > 0")
            tau_c = theta
        tau_c = check_positive("tau_c", tau_c)
        check_nonneg("tf", tf)
        d1, d0 = full_den
        n0 = red.full_num[-1]
        if d0 == 0.0:  # k'/s
            return _rule("integrating", n0 / d1, math.inf, 0.0, theta, tau_c, tf)
        pole = d0 / d1
        if pole < 0:
            raise InputError("tf", "has a right-half-plane pole; SIMC needs a stable or "
                             "integrating plant")
        return _rule("stable", n0 / d0, 1.0 / pole, 0.0, theta, tau_c, tf)
    a, b = reduced_poles(red.alpha1, red.alpha0)
    if a < 0 or b < 0:
        raise InputError("tf", "reduced model has a right-half-plane pole; SIMC needs a "
                         "stable or integrating plant")
    return simc_gains(red.c, red.d, a, b, red.delay, tau_c=tau_c, tf=tf)
