"""What the ``gpcpid serve`` page redraws for one request: :func:`update` (design, baseline,
loop analyses and simulations, each result of a controller on a scenario kept for the next
request). No web framework here: :mod:`gpcpid.web.app` only moves JSON."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from gpcpid.files.jsonio import jsonable
from gpcpid.plant import RollPlant
from gpcpid.web.designs import (
    PidSet,
    baseline_controller,
    controller_info,
    design_extras,
    gpc_controller,
)
from gpcpid.web.inputs import Inputs, field_errors
from gpcpid.web.loop import loop_analysis
from gpcpid.web.simulation import simulate_controller

__all__ = ["SupersededError", "update"]


class SupersededError(Exception):
    """A newer request from the same page arrived; this one's result would not be shown."""


def _pids_key(ctl: PidSet) -> tuple[Any, ...]:
    return (*sorted(ctl.pids.items()), ("reference_model", ctl.reference_model))


def _scenario_key(inp: Inputs) -> tuple[Any, ...]:
    return (inp.plant, inp.step, inp.duration, inp.limits, inp.disturbance, inp.noise_var,
            inp.seed, inp.uncertainty)


_RESULTS_LOCK = threading.Lock()
_RESULTS: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()


def _memo(key: tuple[Any, ...], make: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Results of a controller on a scenario, kept for the last 64 (the baseline does not
    change while a GPC-PID slider moves, and moving back reuses the earlier answer)."""
    with _RESULTS_LOCK:
        hit = _RESULTS.get(key)
        if hit is not None:
            _RESULTS.move_to_end(key)
            return hit
    out = make()
    with _RESULTS_LOCK:
        _RESULTS[key] = out
        while len(_RESULTS) > 64:
            _RESULTS.popitem(last=False)
    return out


def _cached_loop(plant: RollPlant, pk: tuple[Any, ...], Ts: float, ms_target: float,
                 ctl: PidSet) -> dict[str, Any]:
    return _memo(("loop", plant, pk, Ts, ms_target),
                 lambda: loop_analysis(plant, ctl, Ts, ms_target))


def _cached_sim(sk: tuple[Any, ...], pk: tuple[Any, ...], inp: Inputs, ctl: PidSet
                ) -> dict[str, Any]:
    return _memo(("sim", sk, pk), lambda: simulate_controller(inp, ctl))


def update(inp: Inputs, check: Callable[[], None] = lambda: None) -> dict[str, Any]:
    """Everything the page redraws for ``inp``.

    Parameters
    ----------
    inp : Inputs
    check : callable
        Called between the stages (design, baseline, each loop analysis, each simulation);
        raises :class:`SupersededError` to stop.

    Returns
    -------
    dict
        JSON-ready: ``controllers.gpc`` and ``controllers.baseline`` (when one is chosen), each
        with ``gains``, :func:`loop_analysis`'s keys and :func:`simulate_controller`'s
        ``runs``; ``design_extras`` (:func:`_design_extras`), the plant, limits, step and
        duration. Non-finite numbers are null; arrays are base64 float32
        (:func:`decode_array`).
    """
    gpc, d = gpc_controller(inp)
    check()
    bl = baseline_controller(inp)
    out: dict[str, Any] = {"Ts": inp.Ts, "ms_target": inp.ms_target,
                           "channels": list(inp.channels),
                           "plant": inp.plant.to_dict() | {"condition": inp.base},
                           "limits": {"fin": inp.plant.fin.limit,
                                      "thruster": inp.plant.thruster.limit,
                                      "on": inp.limits},
                           "step": inp.step, "duration": inp.duration,
                           "disturbance": inp.disturbance,
                           "design_extras": design_extras(d, inp.step), "controllers": {}}
    for key, ctl in (("gpc", gpc), ("baseline", bl)):
        if ctl is None:
            continue
        check()
        with field_errors("baseline.method" if key == "baseline" else "design"):
            la = _cached_loop(inp.plant, _pids_key(ctl), inp.Ts, inp.ms_target, ctl)
        check()
        sim = _cached_sim(_scenario_key(inp), _pids_key(ctl), inp, ctl)
        out["controllers"][key] = controller_info(ctl) | la | sim
    return jsonable(out)
