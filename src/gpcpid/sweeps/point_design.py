"""The design of one grid point of the envelope sweep, checked against the specification.

Every point is :func:`gpcpid.gpc.autopilot.design_autopilot` with its default automatic
weights and the specification of ``gpcpid design`` (sensor noise, noise cap, MIL-F-9490D
margins, overshoot cap, measurement filter designed with the weights; the sweep's own flags
change them for every point): the design is returned only when its exact check
(:func:`gpcpid.gpc.verify.check_specification`) meets the specification, so such a point
meets it (``weights = "auto"``).

With a reserve (``cfg.reserve > 1``, ``gpcpid sweep --spec-reserve``) every point is designed
to the specification tightened by it (:meth:`gpcpid.analysis.specification.LoopSpecification.
tightened`), so that the gains interpolated between the nodes still meet the specification
itself; a point where no such design exists takes the design to the specification itself
(``"auto-nominal"``). Every verdict is against the specification itself.

A point whose automatic design misses the specification (``design_autopilot`` raises its
one-line :class:`~gpcpid.errors.InputError`) is kept, flagged ``meets_spec = False`` with the
reason, with the best design the sweep can give it, tried in this order:

1. ``"auto-relaxed"``: the automatic design with the margins and the overshoot cap dropped
   (``Ms`` and the noise cap kept): same structure (pair mode, filter, set-point weights,
   derivative on the error, conditional anti-windup) as its neighbours, so the schedule
   interpolates between like controllers;
2. ``"manual-fallback"``: the paper's manual weights (``R_fin``, ``R_thruster``: 125, 250
   unless given) in the automatic design's structure (one joint cost, the fin holding the
   shared integral, derivative on the error, conditional anti-windup, no filter).

The kept design's reason is the first constraint its exact check misses
(:meth:`gpcpid.gpc.verify.SpecificationCheck.failure`). With ``weights = "manual"`` (asked for)
every point is the paper's manual design, as before issue 20, checked against the same
specification and flagged the same way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.defaults import DEFAULT_STEP
from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot
from gpcpid.gpc.spec import resolve_autopilot_options, resolve_specification
from gpcpid.gpc.verify import check_specification
from gpcpid.plant.roll import RollPlant

__all__ = ["DESIGN_KINDS", "PointDesign", "design_point"]

DESIGN_KINDS = ("auto", "auto-nominal", "auto-relaxed", "manual", "manual-fallback")
"""How a point's design was made (column ``{design}_weights``; module docstring)."""

_ERRORS = (InputError, np.linalg.LinAlgError, ValueError)


@dataclass(frozen=True)
class PointDesign:
    """A grid point's kept design: ``kind`` one of :data:`DESIGN_KINDS`, ``meets_spec`` its
    exact check's verdict, ``reason`` the first constraint it misses (``""`` when met)."""

    design: AutopilotDesign
    kind: str
    meets_spec: bool
    reason: str


def _spec_kwargs(cfg: Any) -> dict[str, Any]:
    return {"sensor_noise": cfg.sensor_noise, "noise_cap": cfg.noise_cap,
            "margins": cfg.margins, "overshoot": cfg.overshoot}


def _verdict(d: AutopilotDesign, cfg: Any) -> tuple[bool, str]:
    """The design against the sweep's specification, exactly (as ``design_autopilot``)."""
    spec = resolve_specification(ms=cfg.ms, mt=None, **_spec_kwargs(cfg))
    limits = {ch: d.plant.actuator(ch).limit for ch in d.channels}
    step = DEFAULT_STEP if d.reference_model is not None else 1.0
    miss = check_specification(d, spec, limits, step).failure()
    return (True, "") if miss is None else (False, f"{miss[0]}: {miss[1]}")


def _auto(plant: RollPlant, acts: str, cfg: Any, **spec: Any) -> AutopilotDesign:
    kw = {**_spec_kwargs(cfg), **spec}
    return design_autopilot(plant, acts, p=cfg.p, m=cfg.m, Ts=cfg.Ts, ms=cfg.ms,
                            filter_tf=cfg.filter_tf, reserve=cfg.reserve, **kw)


def _manual(plant: RollPlant, acts: str, cfg: Any, fallback: bool) -> AutopilotDesign:
    kw: dict[str, Any] = {}
    if fallback:  # the automatic design's structure (one controller structure on the grid)
        opts = resolve_autopilot_options(
            plant, acts, p=cfg.p, m=cfg.m, Ts=cfg.Ts, weights="auto", ms=cfg.ms,
            allocation=None, integral=None, R_fin=None, R_thruster=None, move_weights=None,
            mt=None, noise_var=None, noise_authority=None, reference_authority="auto",
            setpoint_weight="auto", channel_kw={}, filter_tf=cfg.filter_tf,
            **_spec_kwargs(cfg))
        kw = {"derivative_on": opts.derivative_on}
        if len(opts.names) == 2:
            kw.update(allocation=opts.allocation, integral=opts.integral)
    d = design_autopilot(plant, acts, p=cfg.p, m=cfg.m, Ts=cfg.Ts, weights="manual",
                         R_fin=cfg.R_fin, R_thruster=cfg.R_thruster,
                         filter_tf=cfg.filter_tf if not fallback else None, **kw)
    if fallback:
        chans = {ch: dataclasses.replace(cd, anti_windup="conditional")
                 for ch, cd in d.channels.items()}
        d = dataclasses.replace(d, channels=chans)
    return d


def design_point(plant: RollPlant, acts: str, cfg: Any) -> PointDesign:
    """The kept design of one point (module docstring); ``cfg`` a
    :class:`gpcpid.sweeps.envelope.SweepConfig`. Raises the first design's error when no
    design can be made at all."""
    if cfg.weights == "manual":
        d = _manual(plant, acts, cfg, fallback=False)
        ok, why = _verdict(d, cfg)
        return PointDesign(d, "manual", ok, why)
    try:
        return PointDesign(_auto(plant, acts, cfg), "auto", True, "")
    except _ERRORS as err:
        first = err
    if cfg.reserve != 1.0:  # no design with the reserve: the specification itself
        try:
            nominal = dataclasses.replace(cfg, reserve=1.0)
            return PointDesign(_auto(plant, acts, nominal), "auto-nominal", True, "")
        except _ERRORS:
            pass
    for kind in ("auto-relaxed", "manual-fallback"):
        try:
            d = (_auto(plant, acts, cfg, margins="none", overshoot="none")
                 if kind == "auto-relaxed" else _manual(plant, acts, cfg, fallback=True))
        except _ERRORS:
            continue
        ok, why = _verdict(d, cfg)
        # (a relaxed design that met the whole specification would have been found first)
        return PointDesign(d, kind, ok, why or " ".join(str(first).split()))
    raise first
