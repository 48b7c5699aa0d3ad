"""The page's two controllers: the GPC-PID designed from the request (the library's
:func:`~gpcpid.gpc.autopilot.design_autopilot`, cached) and the chosen baseline
(:data:`gpcpid.web.inputs.BASELINES`), each as a :class:`PidSet`, the per-channel discrete PIDs
that run."""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from typing import Any

import numpy as np

from gpcpid.control.feedforward import reference_plan
from gpcpid.control.pid import DiscretePid, PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_R
from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot
from gpcpid.plant import RollPlant
from gpcpid.tuning.ziegler_nichols import zn_gains
from gpcpid.web.inputs import Inputs, capabilities, field_errors

__all__ = ["PidSet", "anti_windup_kw", "baseline_controller", "controller_info", "design_extras",
           "design_of", "gpc_controller"]

_DESIGN_FIELDS = {"p": "design.p", "m": "design.m", "Ts": "design.Ts", "R": "design.R_fin",
                  "q_integral": "design.q_integral", "kappa": "design.kappa", "ms": "design.ms",
                  "allocation": "design.allocation", "weights": "design.weights",
                  "actuators": "design.actuators"}


@lru_cache(maxsize=64)
def _design(plant: RollPlant, actuators: str, kw: tuple[tuple[str, Any], ...]
            ) -> AutopilotDesign:
    return design_autopilot(plant, actuators, **dict(kw))


def design_of(inp: Inputs) -> AutopilotDesign:
    """The GPC-PID design of the request (cached: same inputs, same object)."""
    names = dict(_DESIGN_FIELDS)
    names.update({k: f"design.options.{k}" for k, _ in inp.design_kw if k not in names})
    # an error the library cannot tie to a setting is the plant's when the request gave it
    with field_errors("plant" if inp.plant_mode != "preset" else "design", names):
        return _design(inp.plant, inp.actuators, inp.design_kw)


@dataclasses.dataclass(frozen=True)
class PidSet:
    """A named set of per-channel discrete PIDs (what runs) and where they come from."""

    name: str
    pids: dict[str, DiscretePid]
    info: dict[str, Any]
    reference_model: Any = None  # the design's reference plan (model, or (model, feedforward))

    def feedback(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``Cy(z)`` of each channel (``u = Cr r - Cy y``), descending powers of z."""
        return {ch: tuple(np.asarray(c, dtype=float) for c in pid_tf_coefficients(
            p.gains, p.Ts, derivative_on=p.derivative_on, post=p.post)[1])
            for ch, p in self.pids.items()}


def anti_windup_kw(anti_windup: str) -> dict[str, str]:
    """``{"anti_windup": ...}`` for the PIDs and the scenario's ``[controller]``, empty for
    ``"design"`` (the library's own default then applies)."""
    return {} if anti_windup == "design" else {"anti_windup": anti_windup}


def _design_pids(d: AutopilotDesign, anti_windup: str) -> dict[str, DiscretePid]:
    """The PIDs that run the design (``design.pids()`` where the library has it: it sets the
    pair's shared integral), with the page's anti-windup (``"design"``: the design's own)."""
    kw = anti_windup_kw(anti_windup)
    pids = getattr(d, "pids", None)
    if callable(pids):
        return dict(pids(**kw))
    return {ch: cd.pid(**kw) for ch, cd in d.channels.items()}


def gpc_controller(inp: Inputs) -> tuple[PidSet, AutopilotDesign]:
    """The GPC-PID as the library runs it: the design's PIDs and its reference model (the
    2-DOF autopilot of the automatic weights; none with manual weights)."""
    d = design_of(inp)
    plan = reference_plan(getattr(d, "reference_model", None), getattr(d, "feedforward", None))
    return PidSet("GPC-PID", _design_pids(d, inp.anti_windup), {"weights": inp.weights},
                  plan or None), d


@lru_cache(maxsize=64)
def _zn(plant: RollPlant, ch: str, kind: str) -> tuple[PidGains, float, float]:
    z = zn_gains(*plant.channel(ch), kind, tf=0.01, field=f"{ch} channel")
    return z.gains, z.ultimate.ku, z.ultimate.tu


def baseline_controller(inp: Inputs) -> PidSet | None:
    """The baseline of ``inp.baseline`` (:data:`BASELINES`), run like the GPC-PID (same anti-
    windup, the actuators' limits applied by the simulator)."""
    method = inp.baseline
    if method == "none":
        return None
    Ts = inp.Ts
    with field_errors("baseline.method"):
        if method == "gpc-paper":
            Rd = DEFAULT_R.get(inp.preset, DEFAULT_R["custom"])
            kw: dict[str, Any] = {"p": 30, "m": 6, "Ts": Ts, "R_fin": Rd["fin"],
                                  "R_thruster": Rd["thruster"]}
            if capabilities()["weights_keyword"]:
                kw["weights"] = "manual"
            d = _design(inp.plant, inp.actuators, tuple(sorted(kw.items())))
            plan = reference_plan(getattr(d, "reference_model", None),
                                  getattr(d, "feedforward", None))
            return PidSet("GPC-PID (paper weights)", _design_pids(d, inp.anti_windup),
                          {"R": Rd, "design_kw": kw}, plan or None)
        chans = ("fin",) if method == "zn-fin" else inp.channels
        kind = "pi" if method == "zn-pi" else "pid"
        scale = 0.5 if method == "zn-split" else 1.0
        pids, info = {}, {}
        for ch in chans:
            g, ku, tu = _zn(inp.plant, ch, kind)
            g = PidGains(kp=g.kp * scale, ki=g.ki * scale, kd=g.kd * scale, tf=g.tf)
            pids[ch] = DiscretePid(g, Ts, **anti_windup_kw(inp.anti_windup))
            info[ch] = {"ku": ku, "tu": tu}
        label = {"zn": "ZN-PID", "zn-pi": "ZN-PI", "zn-split": "ZN-PID (halved)",
                 "zn-fin": "ZN-PID (fin only)"}[method]
        return PidSet(label, pids, info)


def design_extras(d: AutopilotDesign, step: float) -> dict[str, Any]:
    """What the design reports beyond its gains, read from the design object when this
    library provides it: ``tuning`` (weights found, Ms, Mt, ki), ``allocation``, ``integral``
    and ``time_optimal_s``, the physical lower bound on the time of the page's step
    (``design.time_optimal(step)``)."""
    out: dict[str, Any] = {}
    for key in ("tuning", "allocation", "integral", "time_optimal_s"):
        v = getattr(d, key, None)
        if v is None or callable(v):
            continue
        if hasattr(v, "to_dict"):
            v = v.to_dict()
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            v = dataclasses.asdict(v)
        out[key] = v
    bound = getattr(d, "time_optimal", None)
    if callable(bound) and step != 0:
        try:
            r = bound(abs(step))
            out["time_optimal_s"] = float(getattr(r, "time_s", r))
        except (InputError, TypeError, ValueError):
            pass
    return out


def controller_info(ctl: PidSet) -> dict[str, Any]:
    return {"name": ctl.name, "info": ctl.info,
            "gains": {ch: p.gains.to_dict() for ch, p in ctl.pids.items()}}
