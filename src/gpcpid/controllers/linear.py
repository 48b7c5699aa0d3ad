"""Loop analysis of any linear state-space controller on the full-order roll plant.

The same tools as the GPC-PID's (:class:`gpcpid.analysis.loop_model.LoopModel`,
:mod:`gpcpid.analysis.freqresp`, :mod:`gpcpid.analysis.margins`): the
exact zero-order-hold frequency response of each actuator branch (full-order plant, exact
delay), closed-loop eigenvalues of the discrete loop (delays as shift registers), ``Ms`` and
``Mt`` with the loop broken at the sensor, gain / phase / delay margins and disk margins
(:mod:`gpcpid.analysis.disk_margins`) at each actuator (the other loop closed) and at the
sensor, and with two actuators the multiloop disk margin at both inputs at once.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpcpid.analysis.disk_margins import break_point_disk_margins
from gpcpid.analysis.freqresp import input_loop, sensor_loop
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.margins import margins_from_function
from gpcpid.control.statespace import StateSpaceController
from gpcpid.plant.roll import RollPlant

__all__ = ["LinearAnalysis", "analyse", "low_frequency_gain"]


class LinearAnalysis:
    """``stable``, ``rho`` (spectral radius), ``ms``, ``mt`` and ``margins`` (dict of
    :meth:`gpcpid.analysis.margins.Margins.to_dict` per actuator and ``"loop"``, each with its
    ``"disk"`` margin; ``"loop"`` with ``"multiloop_disk"`` for two actuators) of a controller."""

    def __init__(self, ctl: StateSpaceController, plant: RollPlant,
                 margins: bool = True) -> None:
        self.model = LoopModel.from_roll(plant, list(ctl.channels), ctl.Ts)
        self.ctl = ctl
        self.poles = self.model.closed_loop_poles(ss=ctl.feedback_ss())
        self.rho = float(np.max(np.abs(self.poles))) if self.poles.size else 0.0
        self.stable = bool(self.rho < 1.0)
        C = ctl.feedback_response(self.model.w)
        L = np.sum(C * self.model.G, axis=0)
        with np.errstate(all="ignore"):
            S = np.abs(1.0 / (1.0 + L))
            T = np.abs(L / (1.0 + L))
        self.ms = float(np.max(S)) if np.all(np.isfinite(S)) else math.inf
        self.mt = float(np.max(T)) if np.all(np.isfinite(T)) else math.inf
        self.margins: dict[str, Any] = self._margins() if margins else {}

    def _margins(self) -> dict[str, Any]:
        ctl, model = self.ctl, self.model
        Ts = ctl.Ts

        def cg(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            w = np.atleast_1d(np.asarray(w, dtype=float))
            return ctl.feedback_response(w), np.array([f(w) for f in model.responses])

        def parts(w: np.ndarray) -> np.ndarray:
            c, g = cg(w)
            return c * g

        out: dict[str, Any] = {}
        for i, ch in enumerate(ctl.channels):
            def at_input(w: np.ndarray, i: int = i) -> np.ndarray:
                return input_loop(parts(w), i)

            out[ch] = margins_from_function(at_input, Ts, stable=self.stable).to_dict()
        out["loop"] = margins_from_function(lambda w: sensor_loop(parts(w)), Ts,
                                            stable=self.stable).to_dict()
        disks = break_point_disk_margins(cg, Ts, stable=self.stable)
        for i, ch in enumerate(ctl.channels):
            out[ch]["disk"] = disks.inputs[i].to_dict()
        out["loop"]["disk"] = disks.sensor.to_dict()
        if disks.multiloop is not None:
            out["loop"]["multiloop_disk"] = disks.multiloop.to_dict()
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"stable": self.stable, "spectral_radius": self.rho, "ms": self.ms,
                "mt": self.mt, "margins": self.margins}


def analyse(ctl: StateSpaceController, plant: RollPlant, margins: bool = True
            ) -> LinearAnalysis:
    """:class:`LinearAnalysis` of ``ctl`` on ``plant``."""
    return LinearAnalysis(ctl, plant, margins)


def low_frequency_gain(ctl: StateSpaceController, model: Any, w0: float | None = None
                       ) -> float:
    """``w0^2 |L(e^{j w0 Ts})|`` at the lowest grid frequency of ``model`` (a
    :class:`gpcpid.analysis.loop_model.LoopModel`): the loop's low-frequency double-integrator
    coefficient. For a PID on the roll channel it is ``ki`` times the channel's static
    rigid-body gain; the incremental and full-order GPC's weight searches maximise it (the
    analogue of the GPC-PID's largest integral gain)."""
    w = model.w[:1] if w0 is None else np.array([float(w0)])
    G = np.array([f(w) for f in model.responses])
    L = np.sum(ctl.feedback_response(w) * G, axis=0)
    return float(w[0] ** 2 * abs(L[0]))
