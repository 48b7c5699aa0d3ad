"""The page's two exports: the design's JSON and a scenario TOML that ``gpcpid simulate``
accepts."""

from __future__ import annotations

import inspect
import json
import math
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from gpcpid.control.pid import DiscretePid
from gpcpid.errors import InputError
from gpcpid.files.jsonio import insert_after, jsonable
from gpcpid.web.designs import anti_windup_kw, baseline_controller, design_of, gpc_controller
from gpcpid.web.inputs import BASELINES, FieldError, Inputs, design_params, field_errors

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["design_report", "export_design", "export_scenario"]


def design_report(inp: Inputs) -> dict[str, Any]:
    """The design's JSON.

    Parameters
    ----------
    inp : Inputs

    Returns
    -------
    dict
        :meth:`AutopilotDesign.to_dict` (the ``gpcpid design --json`` shape) with non-finite
        numbers as null (:func:`gpcpid.files.jsonio.jsonable`); with a vehicle, ``vehicle``
        (``file``, ``point``, ``qbar``, ``speed``, ``altitude``) after ``condition``, as
        ``gpcpid design --vehicle`` writes it.
    """
    d = design_of(inp)
    with field_errors("design"):
        out = jsonable(d.to_dict())
    if inp.vehicle is None:
        return out
    return insert_after(out, "condition", "vehicle", dict(inp.vehicle_record))


export_design = design_report


# ------------------------------------------------------------------ scenario TOML
def _plant_section(inp: Inputs) -> dict[str, Any]:
    """The scenario's ``[plant]``: the preset and the request's changes; with a vehicle the
    whole plant written out on the ``high`` preset (the scenario names no vehicle file)."""
    p = inp.plant
    if inp.vehicle is None:
        plant: dict[str, Any] = {"condition": inp.base}
        if inp.plant_mode != "preset":
            plant.update(A1=p.A1, A2=p.A2, KA3=p.KA3)
        plant["fin"] = {"limit": p.fin.limit, "delay": p.fin.delay}
        plant["thruster"] = {"limit": p.thruster.limit, "delay": p.thruster.delay}
        return plant
    plant = {"condition": "high", "A1": p.A1, "A2": p.A2, "KA3": p.KA3}
    for part in ("fin", "thruster"):
        a = getattr(p, part)
        plant[part] = {"w": a.w, "eta": a.eta, "limit": a.limit, "delay": a.delay}
    plant["sensor"] = {"k": p.sensor.k, "wn": p.sensor.wn, "xi": p.sensor.xi}
    return plant


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (JSON escapes are TOML escapes)
    raise TypeError(type(v).__name__)


def _toml(doc: dict[str, Any], comments: list[str]) -> str:
    lines = [f"# {c}" for c in comments]
    top = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in top.items():
        lines.append(f"{k} = {_toml_value(v)}")

    def table(prefix: str, d: dict[str, Any]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        lines.append("")
        lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}", v)

    for k, v in doc.items():
        if isinstance(v, dict):
            table(k, v)
    return "\n".join(lines) + "\n"


def _design_section(kw: dict[str, Any], actuators: str) -> dict[str, Any] | None:
    """The ``[design]`` table that makes ``gpcpid simulate`` design the same controller, or
    None when the scenario schema has no key for one of the settings in use. The schema's
    design passes ``R_fin``/``R_thruster`` when given (which, for the library, means manual
    weights) and nothing else beyond its own keys, so ``weights = "manual"`` is expressed by
    the R values and ``weights = "auto"`` by their absence."""
    from gpcpid.scenarios.schema import DesignSpec  # heavy: pydantic, only for an export

    schema_keys = set(DesignSpec.model_fields)
    params = design_params()
    design: dict[str, Any] = {"actuators": actuators}
    has_r = "R_fin" in kw or "R_thruster" in kw
    for k, v in kw.items():
        if k in schema_keys:
            design[k] = v
            continue
        if k == "weights" and ((v == "manual") == has_r):
            continue
        par = params.get(k)
        if par is not None and par.default is not inspect.Parameter.empty and \
                par.default == v:
            continue
        return None
    return design


def _gains_section(pids: Mapping[str, DiscretePid]) -> dict[str, Any]:
    from gpcpid.scenarios.schema import GainsSpec  # heavy: pydantic, only for an export

    keys = set(GainsSpec.model_fields)
    out: dict[str, Any] = {}
    for ch, pid in pids.items():
        g: dict[str, Any] = {"kp": pid.gains.kp, "ki": pid.gains.ki, "kd": pid.gains.kd,
                             "tf": pid.gains.tf, "post": pid.post}
        overflow = float(getattr(pid, "overflow", 0.0) or 0.0)
        if overflow:
            if "overflow" not in keys:
                raise FieldError("export", "export: this controller (a shared integral held "
                                 f"by the {ch}) has no scenario-gains form in this gpcpid; "
                                 "choose settings the scenario's [design] can express")
            g["overflow"] = overflow
        out[ch] = g
    return out


def export_scenario(inp: Inputs, which: str = "gpc") -> str:
    """A scenario TOML that ``gpcpid simulate`` accepts, running the page's nominal case.

    A GPC-PID is written as its ``[design]`` settings when the scenario schema can express
    every design setting in use (so ``gpcpid simulate`` designs the same controller), otherwise
    as its gains (``[controller.gains.*]``); a Ziegler–Nichols baseline as its gains. The text
    is validated with the scenario schema before it is returned.

    Parameters
    ----------
    inp : Inputs
    which : {"gpc", "baseline"}

    Returns
    -------
    str
        The TOML text.

    Raises
    ------
    FieldError
        ``which`` unknown, no baseline chosen, or a controller the schema cannot express.
    """
    from gpcpid.scenarios.schema import parse_scenario  # heavy: pydantic, only for an export

    if which not in ("gpc", "baseline"):
        raise FieldError("which", str(InputError("which", "must be 'gpc' or 'baseline'", which)))
    plant = _plant_section(inp)
    doc: dict[str, Any] = {}
    comments = ["scenario written by gpcpid serve; run it with: gpcpid simulate FILE --out DIR"]
    if inp.vehicle is not None:
        rec = dict(inp.vehicle_record)
        at = f"point {rec['point']}" if rec["point"] is not None else \
            f"qbar={rec['qbar']!r} Pa, speed={rec['speed']!r} m/s, altitude={rec['altitude']!r}"
        comments.append(f"plant: the vehicle {inp.vehicle.file} at {at} (its coefficients, "
                        "actuators and sensor written out)")
    kw = dict(inp.design_kw)
    # "design": no key, so that gpcpid simulate takes the design's own (explicit gains:
    # back-calculation), as the page does
    ctl: dict[str, Any] = dict(anti_windup_kw(inp.anti_windup))
    where = "custom plant" if inp.plant_mode != "preset" else f"{inp.base} altitude"
    if inp.vehicle is not None:
        where = f"vehicle {inp.vehicle.vehicle.name}, " + (
            f"point {inp.base}" if inp.plant_mode == "preset" else "custom plant")
    pids: Mapping[str, DiscretePid] | None
    if which == "gpc":
        doc["name"] = f"GPC-PID, {where}"
        design = _design_section(kw, inp.actuators)
        pids = None
        if design is None:
            gpc, _ = gpc_controller(inp)
            pids = gpc.pids
            design = {"actuators": inp.actuators, "Ts": kw["Ts"]}
            comments.append("gains of the GPC-PID designed by gpcpid serve with "
                            + ", ".join(f"{k}={v!r}" for k, v in kw.items()))
    else:
        bl = baseline_controller(inp)
        if bl is None:
            raise FieldError("baseline.method", "baseline: none is selected")
        doc["name"] = f"{bl.name}, {where}"
        comments.append(f"baseline: {BASELINES[inp.baseline]} (gpcpid serve)")
        pids = bl.pids
        bkw = bl.info.get("design_kw")
        design = _design_section(dict(bkw), inp.actuators) if bkw else None
        if design is not None:
            pids = None
        else:
            design = {"actuators": {frozenset(("fin", "thruster")): "both",
                                    frozenset(("fin",)): "fin",
                                    frozenset(("thruster",)): "thruster"}[frozenset(pids)],
                      "Ts": kw["Ts"]}
    if pids is not None:
        first = next(iter(pids.values()))
        ctl["derivative_on"] = first.derivative_on
        ctl["gains"] = _gains_section(pids)
    doc["plant"] = plant
    doc["design"] = design
    doc["controller"] = ctl
    doc["simulation"] = {"duration": inp.duration, "reference": f"step:{inp.step!r}",
                         "limits": inp.limits, "noise_var": inp.noise_var, "seed": inp.seed}
    doc["disturbance"] = {"paper": inp.disturbance}
    if inp.uncertainty:
        comments.append("nominal plant only: the page's ±30 % A1/A2 runs are not part of it")
    text = _toml(doc, comments)
    with field_errors("export"):
        parse_scenario(tomllib.loads(text))
    return text
