"""The autopilot's model-following feedforward: tracking speed from the 2-DOF part.

A PID whose bandwidth is limited by sensor noise (its measurement filter, its noise cap)
follows a set point slowly, however fast the actuators could move the roll. The autopilot
therefore drives the rigid body along the reference model's trajectory
(:mod:`gpcpid.control.reference_model`) open loop and leaves the feedback only the error
from that trajectory (disturbances, model error, ±30 % on A1/A2):

* **feedforward command.** The trajectory's acceleration ``a`` and velocity ``v`` ask for the
  roll moment ``m = a + A2 v`` (the rigid body ``phi'' = -A2 phi' + A1 delta + K A3 F``); each
  actuator in use delivers the same fraction of its authority, ``u_ff_i = m lim_i sign(b_i) /
  sum_j |b_j| lim_j`` (``b_i`` its effectiveness: ``A1`` for the fin, ``K A3`` for the
  thruster), so that a trajectory bounded to a fraction of the pair's authority
  (``reference_authority``) asks each actuator for that fraction of its limit.
* **the reference the feedback sees.** The nominal full-order plant (actuators, delays,
  sensor; exact ZOH, the simulator's) driven by ``u_ff`` from rest gives the measurement the
  trajectory should produce, ``y_m``; the controllers see ``r_seen = F y_m``, with ``F`` the
  loop's measurement filter (:mod:`gpcpid.control.measurement_filter`), so that on the nominal
  plant without noise the PIDs' error ``r_seen - F y`` is zero along the whole manoeuvre. The
  PIDs then act on the error in all their terms (set-point weight 1, derivative on the error):
  ``u_i = u_ff_i + PID_i(r_seen - F y)``.

Everything here is open loop (it sees only the reference), so the simulator computes
``r_seen`` and ``u_ff`` before the loop (:meth:`Feedforward.signals`) and a flight computer runs
the same model per sample (the exported C restates it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from gpcpid.control.measurement_filter import (
    measurement_filter_coefficients,
    mfilter_rest,
    mfilter_update,
)
from gpcpid.errors import InputError
from gpcpid.lti.zoh import delayed_ss_mimo
from gpcpid.plant.roll import RollPlant

__all__ = ["Feedforward", "build_feedforward", "model_output", "reference_plan"]


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def model_output(Ad: np.ndarray, Bd: np.ndarray, c: np.ndarray, x0: np.ndarray,
                 u: np.ndarray) -> np.ndarray:
    """``y(k) = c x(k)``, ``x(k+1) = Ad x(k) + Bd u(k)`` from ``x(0) = x0`` (``u``: ``(nk,
    n_u)``)."""
    n = Ad.shape[0]
    x = x0.copy()
    xn = np.empty(n)
    y = np.empty(u.shape[0])
    for k in range(u.shape[0]):
        acc = 0.0
        for i in range(n):
            acc += c[i] * x[i]
        y[k] = acc
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += Ad[i, j] * x[j]
            for j in range(u.shape[1]):
                s += Bd[i, j] * u[k, j]
            xn[i] = s
        for i in range(n):
            x[i] = xn[i]
    return y


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _filtered(c: np.ndarray, y: np.ndarray, y0: float) -> np.ndarray:
    """``y`` through the measurement filter of coefficients ``c`` at rest at ``y0``, step by
    step as the kernels and the exported C run it (:func:`gpcpid.control.measurement_filter.
    mfilter_update`)."""
    w1, w2 = mfilter_rest(c[1], c[2], c[3], c[4], y0)
    out = np.empty_like(y)
    for k in range(y.shape[0]):
        out[k], w1, w2 = mfilter_update(c[0], c[1], c[2], c[3], c[4], w1, w2, y[k])
    return out


@dataclass(frozen=True, eq=False)
class Feedforward:
    """The model-following feedforward of one autopilot (module docstring).

    ``shares`` [command units per deg/s^2] of the fin and the thruster (0 for one not in use),
    ``damping`` the rigid body's ``A2`` [1/s], ``(Ad, Bd, Cd)`` the nominal discrete plant
    (inputs: the fin's and the thruster's commands before their delays; output: the sensor
    reading), ``rest`` the plant state at rest per unit of sensor reading, ``filter_tf`` the
    loop's measurement filter and ``Ts`` the sample time.
    """

    shares: tuple[float, float]
    damping: float
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    rest: np.ndarray
    filter_tf: float
    Ts: float

    def commands(self, trajectory: np.ndarray) -> np.ndarray:
        """``(nk, 2)``: ``u_ff`` of the fin and the thruster along ``trajectory`` (``(nk, 3)``:
        position, velocity, acceleration, :meth:`gpcpid.control.reference_model.ReferenceModel.
        trajectory`)."""
        m = trajectory[:, 2] + self.damping * trajectory[:, 1]
        return m[:, None] * np.asarray(self.shares)[None, :]

    def signals(self, trajectory: np.ndarray, start: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
        """``(r_seen, u_ff)``: the reference the controllers see (``(nk,)``) and the
        feedforward commands (``(nk, 2)``) along ``trajectory``, the plant and the filter at
        rest at the sensor reading ``start``."""
        uff = np.ascontiguousarray(self.commands(trajectory))
        y = model_output(self.Ad, self.Bd, np.ascontiguousarray(self.Cd[0]),
                         np.ascontiguousarray(self.rest * start), uff)
        if self.filter_tf > 0.0:  # the loop's filter step (the kernels' and the C's)
            y = _filtered(measurement_filter_coefficients(self.filter_tf, self.Ts), y,
                          float(start))
        return y, uff

    def to_dict(self) -> dict[str, object]:
        return {"kind": "model-following", "shares": {"fin": self.shares[0],
                                                      "thruster": self.shares[1]},
                "damping": self.damping, "filter_tf": self.filter_tf}


def build_feedforward(plant: RollPlant, channels: Sequence[str], Ts: float,
                      filter_tf: float = 0.0) -> Feedforward:
    """The :class:`Feedforward` of ``plant`` (a :class:`gpcpid.plant.roll.RollPlant`) with the
    actuators ``channels`` (each with a finite limit) at the sample time ``Ts``."""
    shares = [0.0, 0.0]
    authority = 0.0
    for ch in channels:
        act = plant.actuator(ch)
        if not math.isfinite(act.limit):
            raise InputError(f"{ch}.limit", "must be finite for the feedforward's allocation",
                             act.limit)
        authority += abs(plant.effectiveness(ch)) * act.limit
    if authority <= 0:
        raise InputError("actuators", "no actuator authority for a feedforward")
    for ch in channels:
        b = plant.effectiveness(ch)
        i = 0 if ch == "fin" else 1
        shares[i] = math.copysign(plant.actuator(ch).limit, b) / authority
    A, B, C, _ = plant.state_space()
    Ad, Bd, Cd = delayed_ss_mimo(A, B[:, :2], C[:1], Ts, plant.input_delays[:2])
    rest = np.zeros(Ad.shape[0])
    k = plant.sensor.k
    rest[0] = 1.0 / k  # roll (the reading is k roll at rest)
    rest[6] = 1.0  # the sensor's reading
    return Feedforward(shares=(float(shares[0]), float(shares[1])),
                       damping=float(plant.A2),
                       Ad=np.ascontiguousarray(Ad), Bd=np.ascontiguousarray(Bd),
                       Cd=np.ascontiguousarray(Cd), rest=rest, filter_tf=float(filter_tf),
                       Ts=float(Ts))


def reference_plan(reference_model: object, feedforward: Feedforward | None) -> object:
    """What :func:`gpcpid.sim.simulate.simulate`'s ``reference_model`` takes for a design with
    this reference model and feedforward: ``False`` (none: the raw reference), the model, or
    ``(model, feedforward)``."""
    if reference_model is None:
        return False
    return reference_model if feedforward is None else (reference_model, feedforward)
