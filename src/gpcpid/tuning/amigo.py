"""AMIGO step-response PID rules (Åström & Hägglund), with the model fitted to the exact step
response of the full plant.

References
----------
* K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA, 2006, ch. 7 ("AMIGO" step response
  method), and ch. 2 (step-response models: tangent and 63 % points).
* K. J. Åström, T. Hägglund, "Revisiting the Ziegler-Nichols step response method for PID
  control", *J. Process Control* 14 (2004) 635-650.

Rules, controller ``u = Kc (e + 1/Ti ∫e dt + Td de/dt)`` (parallel ``kp = Kc``,
``ki = Kc/Ti``, ``kd = Kc Td``). First-order plus dead time ``K e^{-Ls}/(1 + sT)``::

    PI : Kc = (0.15 + (0.35 - L T/(L + T)^2) T/L) / K
         Ti = 0.35 L + 13 L T^2 / (T^2 + 12 L T + 7 L^2)
    PID: Kc = (0.2 + 0.45 T/L) / K
         Ti = (0.4 L + 0.8 T)/(L + 0.1 T) L
         Td = 0.5 L T/(0.3 L + T)

Integrating ``Kv e^{-Ls}/s``::

    PI : Kc = 0.35/(Kv L),  Ti = 13.4 L
    PID: Kc = 0.45/(Kv L),  Ti = 8 L,  Td = 0.5 L

Model fit (:func:`fit_step_model`), from the exact step response of the plant (matrix
exponentials, no simulation error):

* stable plant: ``K`` is the DC gain; ``L`` is where the tangent at the point of steepest
  slope meets the time axis; ``T = T63 - L`` with ``T63`` the time the response reaches
  ``1 - 1/e`` (63 %) of ``K`` (the "tangent and 63 %" method of Åström & Hägglund 2006,
  sec. 2.7, the way the AMIGO rules' FOTD models are obtained). A first-order plus dead time
  plant is recovered exactly.
* integrating plant (one pole at 0): the asymptote of the step response, ``y(t) -> Kv (t - L)``:
  ``Kv = lim s G(s)`` and ``L = delay + sum of the lag time constants - sum of the zero time
  constants`` (``d1/d0 - n1/n0`` of the ascending coefficients, the exact intercept).

Measurement filter (:func:`amigo_filter_tf`, used by ``tune``): the second-order filter
``1/(1 + s Tf + (s Tf)^2/2)`` with ``Tf = Ti/N`` for PI and ``Tf = Td/N`` for PID,
``N =`` :data:`gpcpid.defaults.AMIGO_FILTER_N` (Åström & Hägglund 2006's range N = 2..20; the
rule of Romero Segovia, Hägglund & Åström, J. Process Control 24 (2014), scales ``Tf`` with
``Ti`` or ``Td`` the same way; docs/tuning.md says which value is taken and why).

The set-point weights of the book (``b``) are not used: the controller acts on the error as
every other method of :func:`gpcpid.tuning.tune.tune` does, so load responses compare directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.control.pid import PidGains
from gpcpid.defaults import AMIGO_FILTER_N, DEFAULT_TAU_F
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.lti.zoh import zoh

__all__ = ["AMIGO_KINDS", "AmigoDesign", "StepModel", "amigo_filter_tf", "amigo_gains",
           "amigo_rule", "fit_step_model"]

AMIGO_KINDS = ("pi", "pid")
_P63 = 1.0 - math.exp(-1.0)  # the "63 %" point, exact for a first-order lag


@dataclass(frozen=True)
class StepModel:
    """A step-response model: ``form="fotd"``: ``gain e^{-L s}/(1 + T s)``; ``form="integrating"``:
    ``gain e^{-L s}/s`` (``T`` is ``inf``). ``tau = L/(L + T)`` is the normalised dead time."""

    form: str
    gain: float
    L: float
    T: float

    @property
    def tau(self) -> float:
        return 1.0 if self.form == "fotd" and self.T == 0 else (
            0.0 if self.form == "integrating" else self.L / (self.L + self.T))

    def to_dict(self) -> dict[str, Any]:
        return {"form": self.form, "gain": self.gain, "L": self.L,
                "T": None if math.isinf(self.T) else self.T, "tau": self.tau}


@dataclass(frozen=True)
class AmigoDesign:
    """Result of :func:`amigo_gains`: the fitted ``model``, the rule's ``kc``, ``ti``, ``td``
    (``td = 0`` for PI) and the parallel ``gains``."""

    model: StepModel
    kind: str
    kc: float
    ti: float
    td: float
    gains: PidGains


def amigo_rule(model: StepModel, kind: str = "pid") -> tuple[float, float, float]:
    """``(Kc, Ti, Td)`` of the AMIGO rule (module docstring) for a fitted ``model``."""
    if kind not in AMIGO_KINDS:
        raise InputError("kind", f"AMIGO has the rows {list(AMIGO_KINDS)}", kind)
    K = check_finite("gain", model.gain)
    L = check_positive("L", model.L)
    if K == 0:
        raise InputError("gain", "must be nonzero")
    if model.form == "integrating":
        if kind == "pi":
            return 0.35 / (K * L), 13.4 * L, 0.0
        return 0.45 / (K * L), 8.0 * L, 0.5 * L
    if model.form != "fotd":
        raise InputError("form", "must be 'fotd' or 'integrating'", model.form)
    T = check_nonneg("T", model.T)
    if kind == "pi":
        kc = (0.15 + (0.35 - L * T / (L + T) ** 2) * T / L) / K
        ti = 0.35 * L + 13.0 * L * T * T / (T * T + 12.0 * L * T + 7.0 * L * L)
        return kc, ti, 0.0
    kc = (0.2 + 0.45 * T / L) / K
    ti = (0.4 * L + 0.8 * T) / (L + 0.1 * T) * L
    td = 0.5 * L * T / (0.3 * L + T)
    return kc, ti, td


def _ascending(c: np.ndarray) -> np.ndarray:
    return np.asarray(c, dtype=float)[::-1]


def fit_step_model(num: Any, den: Any, delay: float = 0.0) -> StepModel:
    """Fit the AMIGO model to the exact step response of ``num/den e^{-delay s}`` (module
    docstring). Stable plants give ``"fotd"``, plants with one integrator ``"integrating"``;
    others (unstable, double integrator, zero DC gain) are refused."""
    delay = check_nonneg("delay", delay)
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if num.size == 0 or den.size < 2:
        raise InputError("tf", "AMIGO needs a plant with at least one pole and a nonzero gain")
    if len(num) >= len(den):
        raise InputError("tf", "AMIGO's step-response fit needs a strictly proper plant")
    poles = np.roots(den)
    n_int = int(np.sum(np.abs(poles) <= 1e-9 * max(1.0, float(np.max(np.abs(poles))))))
    if np.any(np.real(poles[np.abs(poles) > 1e-9 * max(1.0, float(np.max(np.abs(poles))))])
              >= 0):
        raise InputError("tf", "AMIGO's step-response rules need a stable or integrating "
                         "plant (it has a pole in the closed right half-plane)")
    na, da = _ascending(num), _ascending(den)
    if n_int > 1:
        raise InputError("tf", "AMIGO has no rule for more than one integrator")
    if n_int == 1:
        d = da[1:]  # den = s * d(s)
        if na[0] == 0:
            raise InputError("tf", "zero velocity gain")
        kv = na[0] / d[0]
        n1 = na[1] if na.size > 1 else 0.0
        d1 = d[1] if d.size > 1 else 0.0
        L = delay + d1 / d[0] - n1 / na[0]
        if not L > 0:
            raise InputError("tf", "the step response's asymptote has no positive apparent "
                             f"dead time (L = {L:.4g}); AMIGO needs L > 0")
        return StepModel("integrating", float(kv), float(L), math.inf)
    if na[0] == 0:
        raise InputError("tf", "zero DC gain; AMIGO needs a nonzero static gain")
    K = na[0] / da[0]
    return _fit_fotd(num / K, den, delay, float(K))


def _fit_fotd(num: np.ndarray, den: np.ndarray, delay: float, K: float) -> StepModel:
    """Tangent + 63 % fit of the unit-gain (``num/den`` normalised to DC gain 1) response."""
    import control  # heavy: python-control, for the state-space realisation
    from scipy.optimize import brentq, minimize_scalar  # heavy: scipy.optimize, only for the fit

    sys = control.ss(control.tf(num, den))
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    C = np.asarray(sys.C, dtype=float).reshape(-1)

    def y(t: float) -> float:  # exact step response, delay-free, DC gain 1
        return float(C @ zoh(A, B, max(t, 0.0))[1][:, 0])

    def g(t: float) -> float:  # its slope (impulse response)
        return float(C @ zoh(A, B, max(t, 0.0))[0] @ B[:, 0])

    # horizon: the response is settled after ~ 10 average residence times
    da, na = _ascending(den), _ascending(num)
    tar = abs(da[1] / da[0] - (na[1] / na[0] if na.size > 1 else 0.0))
    slow = 1.0 / float(np.min(np.abs(np.real(np.roots(den)))))
    H = 12.0 * max(tar, slow)
    n = 4000
    h = H / n
    Phi, Gam = zoh(A, B, h)
    x = np.zeros(A.shape[0])
    ys = np.empty(n + 1)
    gs = np.empty(n + 1)
    Pk = np.eye(A.shape[0])
    for k in range(n + 1):
        ys[k] = C @ x
        gs[k] = C @ Pk @ B[:, 0]
        x = Phi @ x + Gam[:, 0]
        Pk = Phi @ Pk
    k = int(np.argmax(gs))
    if 0 < k < n:
        r = minimize_scalar(lambda t: -g(t), bounds=((k - 1) * h, (k + 1) * h),
                            method="bounded", options={"xatol": 1e-10 * H})
        t_s = float(r.x) if -r.fun >= gs[k] else k * h
    else:
        t_s = k * h
    s_max, y_s = g(t_s), y(t_s)
    if not s_max > 0:
        raise InputError("tf", "the step response never rises; cannot fit AMIGO's model")
    L = delay + t_s - y_s / s_max
    j = int(np.argmax(ys >= _P63))
    if ys[j] < _P63:
        raise InputError("tf", "the step response does not reach 63 % of its final value")
    t63 = brentq(lambda t: y(t) - _P63, max(j - 1, 0) * h, j * h, xtol=1e-12 * H)
    T = delay + t63 - L
    if not L > 0:
        raise InputError("tf", "the fitted model has no positive apparent dead time "
                         f"(L = {L:.4g}); give the plant's delay (AMIGO needs L > 0)")
    return StepModel("fotd", K, float(L), float(max(T, 0.0)))


def amigo_filter_tf(kind: str, ti: float, td: float) -> float:
    """The measurement filter's ``Tf`` of the AMIGO rule (module docstring): ``Ti/N`` (PI,
    or a PID without derivative) or ``Td/N`` (PID)."""
    return (td if kind == "pid" and td > 0 else ti) / AMIGO_FILTER_N


def amigo_gains(num: Any, den: Any, delay: float = 0.0, *, kind: str = "pid",
                tf: float = DEFAULT_TAU_F, noise_filter: bool = False) -> AmigoDesign:
    """AMIGO PI or PID for ``num/den e^{-delay s}``: :func:`fit_step_model` then
    :func:`amigo_rule`; ``noise_filter`` adds the measurement filter of
    :func:`amigo_filter_tf` (``gains.filter_tf``).

    Examples
    --------
    >>> d = amigo_gains([1.0], [1.0, 1.0], 1.0)        # e^{-s}/(1+s): K = L = T = 1
    >>> round(d.kc, 6), round(d.ti, 6), round(d.td, 6)
    (0.65, 1.090909, 0.384615)
    """
    check_nonneg("tf", tf)
    model = fit_step_model(num, den, delay)
    kc, ti, td = amigo_rule(model, kind)
    gains = PidGains(kp=kc, ki=kc / ti, kd=kc * td, tf=tf,
                     filter_tf=amigo_filter_tf(kind, ti, td) if noise_filter else 0.0)
    return AmigoDesign(model=model, kind=kind, kc=kc, ti=ti, td=td, gains=gains)
