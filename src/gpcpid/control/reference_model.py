"""The autopilot's reference model: a time-optimal, acceleration-bounded command trajectory.

A large roll step asks for more than the actuators can give; a linear PID then saturates for
seconds, and whatever the anti-windup, it brakes too late (its switching line ``e = Td phi'``
is far from the time-optimal one). The autopilot therefore does not feed the raw reference to
its PIDs but the trajectory ``r_c`` of a second-order model driven towards the reference by
the discrete time-optimal control law with acceleration bound ``accel`` (Han's ``fhan``,
J. Han, "From PID to active disturbance rejection control", IEEE Trans. Ind. Electron. 56(3),
2009, eq. 16; the same synthesis function as his tracking differentiator)::

    d = accel Ts, d0 = Ts d, y = x1 - r + Ts x2, a0 = sqrt(d^2 + 8 accel |y|)
    a = x2 + (a0 - d)/2 sign(y)      if |y| > d0,     x2 + y/Ts  otherwise
    u = -accel sign(a)               if |a| > d,      -accel a/d otherwise
    r_c(k) = x1(k);  x1(k+1) = x1(k) + Ts x2(k);  x2(k+1) = x2(k) + Ts u(k)

``x1`` reaches a constant reference in minimum time for a double integrator bounded by
``accel`` and without overshoot; ``accel`` is a fraction (``reference_authority``, 0.5 by
default) of the rigid body's acceleration with both actuators at their limits, so the other
part of the authority stays with the feedback (disturbances, model error, +-30 % on A1/A2).
Where the actuators could move the roll faster than the loop can follow (low altitude), the
trajectory is then smoothed by a critically damped second-order filter
``omega^2/(s + omega)^2`` with ``omega`` half the loop's crossover frequency (exact ZOH of
its piecewise-constant input ``x1``): ``r_c = z1``, ``z(k+1) = Ad z(k) + Bd x1(k)``. The
metrics are always computed on the raw reference.

The model is open loop (it sees only the reference), so the simulator computes ``r_c`` before
the loop (:func:`shape_reference`); a flight computer runs :func:`reference_step` per sample.

Users name the reference model as ``auto | none | FRACTION`` (``--reference-model``, a
scenario's ``design.reference_model``): :func:`parse_reference_authority` reads that form into
``design_autopilot``'s ``reference_authority``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from gpcpid.errors import InputError, check_finite
from gpcpid.lti.zoh import zoh

__all__ = [
    "REFERENCE_MODEL_ALLOWED",
    "ReferenceModel",
    "parse_reference_authority",
    "reference_step",
    "shape_reference",
]

REFERENCE_MODEL_ALLOWED = "must be 'auto', 'none' or a number in (0, 1]"
"""What :func:`parse_reference_authority` says it accepts when it refuses a value."""


def parse_reference_authority(spec: str | float, field: str = "reference_model",
                              allowed: str = REFERENCE_MODEL_ALLOWED, *,
                              text: bool = True) -> float | str | None:
    """The reference model named as ``"auto" | "none" | FRACTION``: ``"auto"`` (the design
    decides: half the authority with automatic weights, none with manual ones), ``None`` for
    ``"none"`` (the raw reference), or the fraction in (0, 1] of the actuators' authority as a
    float: a number, or with ``text=True`` (a command-line value) a string that reads as one;
    ``text=False`` for a typed value (a scenario's TOML, where ``"0.5"`` is a string, not a
    number). Anything else raises ``InputError(field, allowed, spec)``."""
    if spec in ("auto", "none"):
        return None if spec == "none" else "auto"
    if isinstance(spec, bool) or not isinstance(spec, (str, int, float)) or \
            (isinstance(spec, str) and not text):
        raise InputError(field, allowed, spec)
    try:
        x = float(spec)
    except ValueError:
        raise InputError(field, allowed, spec) from None
    if not (x > 0 and x <= 1):
        raise InputError(field, allowed, spec)
    return x


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def reference_step(x1: float, x2: float, r: float, accel: float, Ts: float
                   ) -> tuple[float, float]:
    """One sample of the reference model (module docstring): returns ``(x1', x2')``; the
    command the controllers see at this sample is the input ``x1``."""
    d = accel * Ts
    d0 = Ts * d
    y = (x1 - r) + Ts * x2
    a0 = math.sqrt(d * d + 8.0 * accel * abs(y))
    sy = 1.0 if y > 0.0 else -1.0
    a = x2 + 0.5 * (a0 - d) * sy if abs(y) > d0 else x2 + y / Ts
    sa = 1.0 if a > 0.0 else -1.0
    u = -accel * sa if abs(a) > d else -accel * a / d
    return x1 + Ts * x2, x2 + Ts * u


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _shape(r: np.ndarray, accel: float, Ts: float, x1: float, ad: np.ndarray, bd: np.ndarray,
           smooth: bool) -> np.ndarray:
    out = np.empty_like(r)
    x2 = 0.0
    z1 = x1
    z2 = 0.0
    for k in range(r.shape[0]):
        out[k] = z1 if smooth else x1
        n1 = ad[0, 0] * z1 + ad[0, 1] * z2 + bd[0] * x1
        n2 = ad[1, 0] * z1 + ad[1, 1] * z2 + bd[1] * x1
        z1 = n1
        z2 = n2
        x1, x2 = reference_step(x1, x2, r[k], accel, Ts)
    return out


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _trajectory(r: np.ndarray, accel: float, Ts: float, x1: float, ad: np.ndarray,
                bd: np.ndarray, omega: float, smooth: bool) -> np.ndarray:
    out = np.empty((r.shape[0], 3))
    x2 = 0.0
    z1 = x1
    z2 = 0.0
    for k in range(r.shape[0]):
        n1, n2 = reference_step(x1, x2, r[k], accel, Ts)
        if smooth:
            out[k, 0] = z1
            out[k, 1] = z2
            out[k, 2] = omega * omega * (x1 - z1) - 2.0 * omega * z2
            m1 = ad[0, 0] * z1 + ad[0, 1] * z2 + bd[0] * x1
            m2 = ad[1, 0] * z1 + ad[1, 1] * z2 + bd[1] * x1
            z1 = m1
            z2 = m2
        else:
            out[k, 0] = x1
            out[k, 1] = x2
            out[k, 2] = (n2 - x2) / Ts
        x1 = n1
        x2 = n2
    return out


def smoothing_filter(omega: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)``: exact ZOH of ``omega^2/(s + omega)^2`` in the states ``(z1, z1')``."""
    A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * omega]])
    B = np.array([[0.0], [omega * omega]])
    Ad, Bd = zoh(A, B, Ts)
    return np.ascontiguousarray(Ad), np.ascontiguousarray(Bd[:, 0])


def shape_reference(r: np.ndarray, accel: float, Ts: float, start: float = 0.0,
                    omega: float | None = None) -> np.ndarray:
    """The trajectory ``r_c`` the controllers see for the reference samples ``r``, starting at
    rest at ``start`` (the initial roll); ``omega`` the smoothing filter's frequency (None:
    no filter)."""
    if omega is None:
        ad, bd, smooth = np.eye(2), np.zeros(2), False
    else:
        (ad, bd), smooth = smoothing_filter(float(omega), float(Ts)), True
    return _shape(np.ascontiguousarray(r, dtype=float), float(accel), float(Ts), float(start),
                  ad, bd, smooth)


@dataclass(frozen=True)
class ReferenceModel:
    """Acceleration bound ``accel`` [deg/s^2] and smoothing frequency ``omega`` [rad/s] (None:
    no smoothing) of the reference model (module docstring)."""

    accel: float
    omega: float | None = None

    def __post_init__(self) -> None:
        a = check_finite("reference_accel", self.accel)
        if a <= 0:
            raise InputError("reference_accel", "must be a finite number > 0", self.accel)
        if self.omega is not None and not check_finite("reference_omega", self.omega) > 0:
            raise InputError("reference_omega", "must be a finite number > 0 or None",
                             self.omega)

    def shape(self, r: np.ndarray, Ts: float, start: float = 0.0) -> np.ndarray:
        return shape_reference(r, self.accel, Ts, start, self.omega)

    def trajectory(self, r: np.ndarray, Ts: float, start: float = 0.0) -> np.ndarray:
        """``(nk, 3)``: the trajectory's position (what :meth:`shape` returns), velocity
        [deg/s] and acceleration [deg/s^2] at each sample: without smoothing the model's own
        ``x1, x2`` and the acceleration ``u(k)`` held over the sample; with it the filter's
        ``z1, z1'`` and ``z1''`` at the sample (what the feedforward,
        :mod:`gpcpid.control.feedforward`, reads)."""
        if self.omega is None:
            ad, bd, smooth, om = np.eye(2), np.zeros(2), False, 0.0
        else:
            (ad, bd), smooth, om = smoothing_filter(float(self.omega), float(Ts)), True, \
                float(self.omega)
        return _trajectory(np.ascontiguousarray(r, dtype=float), float(self.accel), float(Ts),
                           float(start), ad, bd, om, smooth)

    def to_dict(self) -> dict[str, float | str | None]:
        return {"kind": "time-optimal", "accel": float(self.accel),
                "omega": None if self.omega is None else float(self.omega)}
