"""The set-point response of a tuned PID, designed (2-DOF): a set-point weight, else a
reference filter, so that a unit set-point step overshoots by at most a cap.

The feedback ``Cy`` (and so ``ki``, the load response, ``Ms``, the margins and the noise) is
left as designed; only the reference path changes. The controller that runs is

    u = Cr(b) Fr r - Cy y,   Cr(b) = b kp + ki Ts/(z - 1)   (derivative on the measurement)

(:func:`gpcpid.control.pid.pid_tf_coefficients` with ``setpoint_weight = b``; the measurement
filter, when there is one, acts on ``y`` only) with

* ``b``: the largest set-point weight in ``[0, 1]`` (the fastest response) whose linear
  unit-step overshoot is at most the cap: ``b = 1`` when the 1-DOF loop already meets it, else
  found by bisection (40 halvings) on the exact sampled loop. The response is affine in
  ``b`` (``y_b = y_0 + b (y_1 - y_0)``), so two simulations serve every bisection step;
* ``Fr``: only when even ``b = 0`` overshoots more than the cap, the first-order reference
  filter ``1/(1 + s Tr)`` discretised exactly for the sampled (held) reference, ZOH:
  ``Fr(z) = (1 - a)/(z - a)``, ``a = exp(-Ts/Tr)``, with the smallest ``Tr`` meeting the cap
  (doubling from ``Ts``, then 40 bisections on ``log Tr``; the filtered response is ``Fr``
  applied to the ``b = 0`` step response).

The step responses are simulated on the full-order plant with its exact delay
(:func:`gpcpid.gpc.verify.siso_step_responses`) until the slowest closed-loop mode has decayed
by ``1e-5``. In the JSON's ``controller`` the reference path is ``r_to_u = Cr(b) Fr`` over the
common denominator ``den(Cy) (z - a)`` and ``y_to_u`` is ``Cy (z - a)/(z - a)`` (the same
transfer function over that denominator; the cancelled pole ``a`` is stable): the two share one
denominator as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.control.pid import PidGains, pid_tf_coefficients
from gpcpid.errors import InputError
from gpcpid.gpc.verify import siso_step_horizon, siso_step_responses

__all__ = ["SetpointDesign", "design_setpoint", "reference_filter_tf", "setpoint_controller"]

_BISECTIONS = 40


@dataclass(frozen=True)
class SetpointDesign:
    """The 2-DOF part: set-point weight ``weight`` (``b``), reference filter time constant
    ``tr`` [s] (0: none), the ``overshoot`` it reaches and ``overshoot_1dof`` (``b = 1``, no
    filter), as fractions of the unit step, against ``cap`` (None: no cap, ``b = 1``)."""

    weight: float
    tr: float
    overshoot: float
    overshoot_1dof: float
    cap: float | None
    Ts: float

    def to_dict(self) -> dict[str, Any]:
        rf = None
        if self.tr > 0.0:
            num, den = reference_filter_tf(self.tr, self.Ts)
            rf = {"tr": self.tr, "form": "1/(1 + s Tr), ZOH", "num": num.tolist(),
                  "den": den.tolist()}
        return {"setpoint_weight": self.weight, "reference_filter": rf,
                "overshoot": self.overshoot, "overshoot_1dof": self.overshoot_1dof,
                "overshoot_cap": self.cap}


def reference_filter_tf(tr: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``Fr(z) = (1 - a)/(z - a)``, ``a = exp(-Ts/Tr)``: ``(num, den)`` in powers of z
    (``([1], [1])`` for ``tr = 0``)."""
    if tr == 0.0:
        return np.array([1.0]), np.array([1.0])
    a = math.exp(-Ts / tr)
    return np.array([1.0 - a]), np.array([1.0, -a])


def setpoint_controller(g: PidGains, Ts: float, weight: float, tr: float, *, post: float = 0.0,
                        derivative_on: str = "measurement"
                        ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``((Cr Fr num, den), (Cy num, den))`` of the controller that runs (module docstring)
    over one denominator, powers of z (``post``, ``derivative_on``: as in
    :func:`gpcpid.control.pid.pid_tf_coefficients`)."""
    (nr, d), (ny, _) = pid_tf_coefficients(g, Ts, setpoint_weight=weight, post=post,
                                           derivative_on=derivative_on)
    if tr > 0.0:
        fn, fd = reference_filter_tf(tr, Ts)
        nr, ny, d = np.polymul(nr, fn), np.polymul(ny, fd), np.polymul(d, fd)
    return (nr, d), (ny, d)


def _overshoot(y: np.ndarray) -> float:
    if not np.all(np.isfinite(y)):
        return math.inf
    return max(0.0, float(np.max(y)) - 1.0)


def _filtered(y0: np.ndarray, tr: float, Ts: float) -> np.ndarray:
    """``Fr`` applied to the step response ``y0`` (extended by its final value 1 long enough
    for the filter to settle)."""
    from scipy.signal import lfilter  # heavy: scipy.signal, only for the filter search

    extra = int(min(200000, math.ceil(12.0 * tr / Ts)))
    y = np.concatenate([y0, np.ones(extra)])
    a = math.exp(-Ts / tr)
    return lfilter([0.0, 1.0 - a], [1.0, -a], y)


def design_setpoint(model: LoopModel, g: PidGains, Ts: float, cap: float | None, *,
                    post: float = 0.0, derivative_on: str = "measurement") -> SetpointDesign:
    """The set-point weight and, if needed, the reference filter of the PID ``g`` on the loop
    ``model`` (:meth:`gpcpid.analysis.loop_model.LoopModel.from_siso`) for the overshoot cap
    ``cap`` (module docstring; ``post``, ``derivative_on`` as in
    :func:`setpoint_controller`)."""
    kw: dict[str, Any] = {"post": post, "derivative_on": derivative_on}
    (n0, _), cy = pid_tf_coefficients(g, Ts, setpoint_weight=0.0, **kw)
    (n1, _), _ = pid_tf_coefficients(g, Ts, setpoint_weight=1.0, **kw)
    n = siso_step_horizon(model, cy)
    Y = siso_step_responses(model, [n0, n1], cy, n)
    y0, y1 = Y[:, 0], Y[:, 1]
    ov1 = _overshoot(y1)
    if cap is None or ov1 <= cap:
        return SetpointDesign(1.0, 0.0, ov1, ov1, cap, Ts)
    target = cap
    cap = cap * (1.0 - 1e-6)  # designed a hair inside: the exact check re-simulates it
    if not math.isfinite(ov1):
        raise InputError("overshoot", "the loop is unstable: no set-point design")
    ov0 = _overshoot(y0)
    if ov0 <= cap:
        lo, hi = 0.0, 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if _overshoot(y0 + mid * (y1 - y0)) <= cap:
                lo = mid
            else:
                hi = mid
        return SetpointDesign(lo, 0.0, _overshoot(y0 + lo * (y1 - y0)), ov1, target, Ts)
    hi = Ts
    for _ in range(60):
        if _overshoot(_filtered(y0, hi, Ts)) <= cap:
            break
        hi *= 2.0
    else:
        raise InputError("overshoot", f"no reference filter meets the overshoot cap "
                         f"{target:g}")
    lo = hi / 2.0
    if _overshoot(_filtered(y0, lo, Ts)) <= cap:  # only when hi is the first try, Ts
        lo = 0.0
    llo, lhi = (math.log(lo) if lo > 0 else math.log(Ts) - 30.0), math.log(hi)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (llo + lhi)
        if _overshoot(_filtered(y0, math.exp(mid), Ts)) <= cap:
            lhi = mid
        else:
            llo = mid
    tr = math.exp(lhi)
    return SetpointDesign(0.0, tr, _overshoot(_filtered(y0, tr, Ts)), ov1, target, Ts)
