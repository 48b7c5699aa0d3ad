"""The controllers the experiments compare: the library's GPC-PID design (cached) and the
Ziegler–Nichols PID, each a :class:`Controller` with its robustness on the full-order
sampled-data loop (:class:`gpcpid.analysis.loop_model.LoopModel`,
:func:`gpcpid.analysis.margins.margins_from_function`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.margins import margins_from_function
from gpcpid.control.feedforward import reference_plan
from gpcpid.control.pid import DiscretePid, PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_R
from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot
from gpcpid.plant.roll import RollPlant
from gpcpid.report.options import ReproduceOptions
from gpcpid.tuning.ziegler_nichols import zn_gains

__all__ = ["Controller", "actuator_limit", "controller_from_design", "design_for",
           "gpc_controller", "robustness", "zn_controller"]

@dataclass(frozen=True)
class Controller:
    """A named set of per-channel discrete PIDs plus what the report says about it.

    ``tfs`` are the feedback parts ``Cy`` (num, den) of each channel's linear controller (the
    loop analysed), ``reference_model`` what the controllers see instead of the raw reference
    (None: the raw reference), ``design`` the GPC design behind it (None for ZN)."""

    name: str
    pids: dict[str, DiscretePid]
    info: dict[str, Any]
    tfs: tuple[tuple[str, tuple[tuple[float, ...], tuple[float, ...]]], ...] = ()
    reference_model: Any = None
    design: AutopilotDesign | None = None

    def linear_radius(self, plant: RollPlant) -> float:
        """Spectral radius of the linear (unsaturated) sampled-data loop on ``plant``."""
        return float(self.robustness(plant)["spectral_radius"])

    def robustness(self, plant: RollPlant) -> dict[str, Any]:
        """``Ms``, ``Mt``, stability and margins of this controller's linear loop on ``plant``
        (:func:`robustness`)."""
        return robustness(plant, self.tfs, next(iter(self.pids.values())).Ts)


def _tfs(pairs: dict[str, tuple[np.ndarray, np.ndarray]]
         ) -> tuple[tuple[str, tuple[tuple[float, ...], tuple[float, ...]]], ...]:
    return tuple((ch, (tuple(float(x) for x in n), tuple(float(x) for x in d)))
                 for ch, (n, d) in pairs.items())


@lru_cache(maxsize=64)
def _loop_model(plant: RollPlant, channels: tuple[str, ...], Ts: float) -> Any:
    return LoopModel.from_roll(plant, list(channels), Ts)


@lru_cache(maxsize=512)
def robustness(plant: RollPlant, tfs: tuple[tuple[str, tuple[tuple[float, ...],
                                                             tuple[float, ...]]], ...],
               Ts: float) -> dict[str, Any]:
    """Robustness of the linear loop ``u_i = -Cy_i y`` on the FULL-order ``plant`` with its
    exact delays, broken at the sensor (:class:`gpcpid.analysis.loop_model.LoopModel`, the model
    the automatic weights are searched on): ``ms``, ``mt`` (refined peaks of ``|S|``,
    ``|T|``), ``stable`` and ``spectral_radius`` (closed-loop eigenvalues),
    ``gain_margin_db``, ``phase_margin_deg``, ``delay_margin_s``
    (:func:`gpcpid.analysis.margins.margins_from_function` on the same loop response, crossings
    refined
    on the exact response; ``nan`` on an unstable loop). GPC-PID and ZN-PID are measured by
    the same functions."""
    chans = tuple(ch for ch, _ in tfs)
    cy = [(np.array(n), np.array(d)) for _, (n, d) in tfs]
    model = _loop_model(plant, chans, float(Ts))
    ev = model.evaluate(cy, refine=True)
    stable = bool(ev.stable)
    mg = margins_from_function(lambda w: model.loop_response(cy, w), Ts,
                               stable=stable).to_dict()

    def num(x: Any) -> float:
        return math.nan if x is None else float(x)

    return {"ms": float(ev.ms) if stable else math.inf, "mt": float(ev.mt) if stable
            else math.inf, "stable": stable, "spectral_radius": float(ev.rho),
            "gain_margin_db": num(mg.get("gain_db")), "phase_margin_deg": num(mg.get("phase_deg")),
            "delay_margin_s": num(mg.get("delay_s"))}


def actuator_limit(plant: RollPlant, ch: str) -> float:
    """The command limit of actuator ``ch`` of ``plant`` [deg]."""
    return float(plant.actuator(ch).limit)


_ACTS = {("fin",): "fin", ("thruster",): "thruster", ("fin", "thruster"): "both"}


@lru_cache(maxsize=128)
def _design(plant: RollPlant, channels: tuple[str, ...], p: int, m: int, Ts: float,
            weights: str, allocation: str | None, ms: float, R_fin: float | None,
            R_thruster: float | None, q_integral: float, kappa: float,
            move_weights: tuple[float, float] | None = None,
            specification: str = "noise") -> AutopilotDesign:
    kw: dict[str, Any] = {"p": p, "m": m, "Ts": Ts, "allocation": allocation}
    if weights == "manual":
        Rd = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        kw.update(weights="manual", q_integral=q_integral, kappa=kappa,
                  R_fin=Rd["fin"] if R_fin is None else R_fin,
                  R_thruster=Rd["thruster"] if R_thruster is None else R_thruster)
    else:
        kw.update(weights="auto", ms=ms, move_weights=move_weights)
        if specification == "noise-free":  # issue 8's: Ms only, no filter, no feedforward
            kw.update(sensor_noise=0.0, margins="none", overshoot="none", filter_tf=0.0,
                      feedforward=False)
    return design_autopilot(plant, _ACTS[channels], **kw)


def design_for(plant: RollPlant, opt: ReproduceOptions, channels: tuple[str, ...], *, p: int,
               m: int, R: dict[str, float] | None = None,
               move_weights: tuple[float, float] | None = None) -> AutopilotDesign:
    """The library's design under ``opt`` (``R`` only with manual weights, ``move_weights``
    only with automatic ones; cached)."""
    R = R or {}
    alloc = opt.allocation if len(channels) == 2 else None
    mw = None if move_weights in (None, (1.0, 1.0)) else tuple(float(w) for w in move_weights)
    return _design(plant, tuple(channels), int(p), int(m), float(opt.Ts), opt.weights, alloc,
                   float(opt.ms), R.get("fin"), R.get("thruster"), float(opt.q_integral),
                   float(opt.kappa), mw, opt.specification)


def controller_from_design(d: AutopilotDesign, opt: ReproduceOptions, name: str = "GPC-PID"
                           ) -> Controller:
    """A :class:`Controller` running design ``d``: its PIDs saturated at the actuator limits
    with ``opt.anti_windup``, its reference model."""
    pids = {ch: cd.pid(u_min=-actuator_limit(d.plant, ch), u_max=actuator_limit(d.plant, ch),
                       anti_windup=opt.anti_windup) for ch, cd in d.channels.items()}
    tun = d.tuning
    info: dict[str, Any] = {"p": d.p, "m": d.m, "allocation": d.allocation,
                            "integral": d.integral,
                            "weights": None if tun is None else tun.weights}
    for ch, cd in d.channels.items():
        info[ch] = {"R": cd.R, "setpoint_weight": cd.setpoint_weight,
                    "overflow": cd.overflow, **cd.gains.to_dict()}
    return Controller(name, pids, info, _tfs(d.controllers()),
                      reference_plan(d.reference_model, d.feedforward) or None, d)


def gpc_controller(plant: RollPlant, opt: ReproduceOptions, channels: tuple[str, ...], *,
                   p: int, m: int, R: dict[str, float] | None = None,
                   move_weights: tuple[float, float] | None = None) -> Controller:
    """The library's GPC-based PID (:func:`design_for`) saturated at the actuator limits with
    ``opt.anti_windup``."""
    return controller_from_design(design_for(plant, opt, channels, p=p, m=m, R=R,
                                             move_weights=move_weights), opt)


def zn_controller(plant: RollPlant, opt: ReproduceOptions, reference_model: Any = None
                  ) -> Controller:
    """Ziegler–Nichols ultimate-gain PID per ``opt.zn_mode`` (see :class:`ReproduceOptions`);
    ``reference_model`` is what its PIDs see (None: the raw reference, the textbook loop)."""
    chans = ("fin",) if opt.zn_mode == "fin" else ("fin", "thruster")
    scale = 0.5 if opt.zn_mode == "split" else 1.0
    pids, info, tfs = {}, {}, {}
    for ch in chans:
        G, L = plant.channel(ch)
        z = zn_gains(G, L, opt.zn_kind, tf=0.01, field=f"{ch} channel")
        g = PidGains(kp=z.gains.kp * scale, ki=z.gains.ki * scale, kd=z.gains.kd * scale,
                     tf=z.gains.tf)
        lim = actuator_limit(plant, ch)
        pids[ch] = DiscretePid(g, opt.Ts, u_min=-lim, u_max=lim, anti_windup=opt.anti_windup)
        tfs[ch] = pid_tf_coefficients(g, opt.Ts, derivative_on=pids[ch].derivative_on,
                                      post=pids[ch].post)[1]
        info[ch] = {"ku": z.ultimate.ku, "tu": z.ultimate.tu, **g.to_dict()}
    name = "ZN-PID" if reference_model is None else "ZN-PID + reference model"
    return Controller(name, pids, {"mode": opt.zn_mode, "kind": opt.zn_kind, **info},
                      _tfs(tfs), reference_model)
