"""Perturbed copies of a roll plant (robustness runs, dispersed campaigns)."""

from __future__ import annotations

import dataclasses
from typing import Any

from gpcpid.errors import InputError
from gpcpid.plant.roll import RollPlant

__all__ = ["perturb"]


def perturb(plant: RollPlant, **changes: float) -> RollPlant:
    """A copy of ``plant`` with parameters changed. Keys: ``A1, A2, KA3``, ``fin_w, fin_eta,
    fin_delay, fin_limit``, ``thruster_w, thruster_eta, thruster_delay, thruster_limit``,
    ``sensor_k, sensor_wn, sensor_xi``.

    >>> from gpcpid.plant import condition
    >>> perturb(condition("high"), A1=0.026, fin_delay=0.015).fin.delay
    0.015
    """
    top: dict[str, Any] = {}
    sub: dict[str, dict[str, float]] = {"fin": {}, "thruster": {}, "sensor": {}}
    for key, val in changes.items():
        if key in ("A1", "A2", "KA3"):
            top[key] = float(val)
            continue
        part, _, name = key.partition("_")
        allowed = {"fin": ("w", "eta", "delay", "limit"), "thruster": ("w", "eta", "delay",
                                                                      "limit"),
                   "sensor": ("k", "wn", "xi")}
        if part not in allowed or name not in allowed[part]:
            raise InputError(key, "unknown plant parameter; allowed: A1, A2, KA3, "
                             "fin_/thruster_{w,eta,delay,limit}, sensor_{k,wn,xi}")
        sub[part][name] = float(val)
    for part, ch in sub.items():
        if ch:
            top[part] = dataclasses.replace(getattr(plant, part), **ch)
    return plant.replace(**top) if top else plant
