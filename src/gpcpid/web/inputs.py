"""The ``gpcpid serve`` page's request, checked with the library's own checks.

The request (what the page sends, every key optional, unknown keys refused)::

    {"plant": {"mode": "preset" | "custom" | "physical", "condition": "high",
               "A1": .., "A2": .., "KA3": ..,                  # mode "custom"
               "physical": {"qbar": .., "S": .., "d": .., "V": .., "Ixx": .., "Cl_omega": ..,
                            "Cl_delta_a": .., "arm": .., "force_gain": ..},   # mode "physical"
               "fin": {"limit": 10, "delay": 0.01}, "thruster": {"limit": 3, "delay": 0.01}},
     "design": {"actuators": "both", "p": 30, "m": 6, "Ts": 0.01,
                "weights": "auto" | "manual", "ms": 1.6,
                "R_fin": 125, "R_thruster": 250, "q_integral": 1e-5, "kappa": 1e-5,
                "allocation": null, "options": {}},
     "controller": {"anti_windup": "design"},
     "baseline": {"method": "zn"},
     "scenario": {"step": 20, "duration": 200, "limits": true, "disturbance": false,
                  "noise_var": 0, "seed": 0, "uncertainty": false}}

Numbers may be sent as JSON numbers or as the text typed in a field (``design.options``
values: as their library keyword is typed). The request's structure and types are checked
first (:func:`gpcpid.web.schema.check_request`), then every value by the library's own checks
(:mod:`gpcpid.errors`, the plant's and the design's validation, the command line's size rule
:func:`gpcpid.resources.check_design_size` before any work), and a bad one raises
:class:`FieldError`: the page field it belongs to and the library's one-line message.
``design.weights = "auto"``, ``design.allocation`` and the keys of ``design.options`` are
passed to :func:`gpcpid.gpc.autopilot.design_autopilot` only when its signature (or that of
:func:`gpcpid.gpc.channel.design_siso`, which receives its extra keywords) accepts them; the
design's extra report keys (``tuning``, ``allocation``, ``time_optimal_s``, ``loop.ms``) are
shown whenever the library provides them.

No request can name a file: the reference is always a step built from numbers, and nothing
here reads or writes files.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from gpcpid.defaults import (
    DEFAULT_DURATION,
    DEFAULT_MS,
    DEFAULT_R,
    DEFAULT_SENSOR_NOISE,
    DEFAULT_STEP,
    DEFAULT_TS,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError, check_finite, check_int_range, check_nonneg, check_positive
from gpcpid.gpc.law import MAX_HORIZON
from gpcpid.plant import ACTUATOR_SETS, CONDITIONS, RollPlant, condition, from_physical
from gpcpid.resources import check_design_size, check_samples
from gpcpid.sim.pack import check_seed
from gpcpid.web.schema import (
    ANTI_WINDUP,
    BASELINES,
    OWN_KEYWORDS,
    FieldError,
    check_request,
    design_params,
    option_types,
    option_value,
)
from gpcpid.web.vehicle import PageVehicle

__all__ = [
    "ANTI_WINDUP",
    "BASELINES",
    "DEFAULTS",
    "MAX_DURATION",
    "MAX_SAMPLES",
    "OWN_KEYWORDS",
    "PHYSICAL_DEFAULTS",
    "FieldError",
    "Inputs",
    "capabilities",
    "design_params",
    "field_errors",
    "parse_inputs",
]

MAX_DURATION = 1000.0
"""Longest simulated time [s] the page accepts (bounds the work of one request)."""
MAX_SAMPLES = 200_000
"""Most samples ``duration / Ts`` of one run the page accepts."""

PHYSICAL_DEFAULTS = {"qbar": 1000.0, "S": 0.05, "d": 0.25, "V": 300.0, "Ixx": 10.0,
                     "Cl_omega": -2.0, "Cl_delta_a": 0.004, "arm": 0.35, "force_gain": 10.0}

_P0 = condition("high")  # the actuators' defaults (gpcpid.plant)

DEFAULTS: dict[str, Any] = {
    "plant": {"mode": "preset", "condition": "high", "A1": None, "A2": None, "KA3": None,
              "physical": dict(PHYSICAL_DEFAULTS) | {"altitude": None},
              "fin": {"limit": _P0.fin.limit, "delay": _P0.fin.delay},
              "thruster": {"limit": _P0.thruster.limit, "delay": _P0.thruster.delay}},
    "design": {"actuators": "both", "p": PAPER_HORIZONS[0], "m": PAPER_HORIZONS[1],
               "Ts": DEFAULT_TS, "weights": None,
               "ms": DEFAULT_MS,
               "R_fin": None, "R_thruster": None, "q_integral": None, "kappa": None,
               "allocation": None, "options": {}},
    "controller": {"anti_windup": "design"},
    "baseline": {"method": "zn"},
    "scenario": {"step": DEFAULT_STEP, "duration": DEFAULT_DURATION, "limits": True,
                 "disturbance": False, "noise_var": 0.0, "seed": 0, "uncertainty": False},
}

@contextmanager
def field_errors(field: str, names: Mapping[str, str] | None = None) -> Iterator[None]:
    """Turn an :class:`InputError` raised inside into a :class:`FieldError` at ``field`` (or at
    ``names[err.field]`` when the library names one of a section's fields)."""
    try:
        yield
    except InputError as err:
        where = field
        if names:
            where = names.get(err.field, names.get(err.field.split(".")[-1], field))
        last = where.rsplit(".", 1)[-1]
        msg = str(err)
        if err.field.rsplit(".", 1)[-1] != last and "/" not in err.field:
            msg = f"{where}: {msg}"  # the library's name is not the field's: both are shown
        raise FieldError(where, msg) from None


# ------------------------------------------------------------------ library capabilities
def capabilities() -> dict[str, Any]:
    """What this library's design accepts: ``auto_weights`` (an ``ms`` keyword),
    ``allocation``, the scalar ``options`` the page may pass through (with their defaults) and
    the defaults of the manual weights ``q_integral`` and ``kappa``."""
    params = design_params()
    opts = {}
    for name, par in params.items():
        if name in OWN_KEYWORDS:
            continue
        d = par.default
        if d is inspect.Parameter.empty or isinstance(d, (str, bool, int, float)) or d is None:
            opts[name] = None if d is inspect.Parameter.empty else d
    manual = {k: params[k].default for k in ("q_integral", "kappa")
              if k in params and isinstance(params[k].default, (int, float))}
    return {"auto_weights": "ms" in params, "weights_keyword": "weights" in params,
            "allocation": "allocation" in params, "options": opts,
            "ms_default": _default("ms", DEFAULT_MS), "manual_defaults": manual}


def _default(name: str, fallback: Any) -> Any:
    par = design_params().get(name)
    if par is None or par.default is inspect.Parameter.empty or par.default is None:
        return fallback
    return par.default


# ------------------------------------------------------------------ inputs
def _merge(defaults: dict[str, Any], given: Any, path: str) -> dict[str, Any]:
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise FieldError(path or "request", f"{path or 'request'}: must be a JSON object")
    out = {}
    for key, dv in defaults.items():
        v = given.get(key, dv)
        sub = f"{path}.{key}" if path else key
        if isinstance(dv, dict) and key != "options":
            out[key] = _merge(dv, v, sub)
        else:
            out[key] = v
    extra = sorted(set(given) - set(defaults) - ({"client", "seq"} if not path else set()))
    if extra:
        f = f"{path}.{extra[0]}" if path else extra[0]
        raise FieldError(f, f"{f}: unknown key; allowed: {sorted(defaults)}")
    return out


_INT = re.compile(r"^\s*[+-]?\d+\s*$")


def _num(field: str, v: Any, check: Callable[[str, Any], float] = check_finite) -> float:
    """``v`` checked by the library's ``check``; text typed in a field is read as a decimal
    number first (``float``, never evaluated), and a refusal names what was typed."""
    name = field.split(".")[-1]
    if isinstance(v, str):
        text = v
        try:
            x = float(text.strip())
        except ValueError:
            with field_errors(field):
                raise InputError(name, "must be a finite number", text) from None
        try:
            return check(name, x)
        except InputError as err:
            raise FieldError(field, str(InputError(err.field, err.allowed, text))) from None
    with field_errors(field):
        return check(name, v)


def _int(field: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, str) and _INT.match(v):
        v = int(v)
    with field_errors(field):
        return check_int_range(field.split(".")[-1], v, lo, hi)


def _choice(field: str, v: Any, allowed: Any) -> str:
    if v not in allowed:
        raise FieldError(field, str(InputError(field.split(".")[-1],
                                               f"must be one of {list(allowed)}", v)))
    return str(v)


def _bool(field: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise FieldError(field, str(InputError(field.split(".")[-1], "must be true or false",
                                               v)))
    return v


@dataclasses.dataclass(frozen=True)
class Inputs:
    """A checked request: the plant, the design keywords, the scenario."""

    plant: RollPlant
    base: str
    plant_mode: str
    actuators: str
    design_kw: tuple[tuple[str, Any], ...]
    weights: str
    ms_target: float
    anti_windup: str
    baseline: str
    step: float
    duration: float
    limits: bool
    disturbance: bool
    noise_var: float
    seed: int
    uncertainty: bool
    vehicle: PageVehicle | None = None
    """The vehicle of ``gpcpid serve --vehicle`` (None: the paper's conditions)."""
    vehicle_record: tuple[tuple[str, Any], ...] = ()
    """The design report's ``vehicle`` (:meth:`PageVehicle.record`), with a vehicle."""

    @property
    def preset(self) -> str:
        """The paper condition whose defaults (manual weights) apply: ``base``, or with a
        vehicle :meth:`PageVehicle.preset` of the point."""
        return self.base if self.vehicle is None else self.vehicle.preset(self.base)

    @property
    def Ts(self) -> float:
        return float(dict(self.design_kw)["Ts"])

    @property
    def channels(self) -> tuple[str, ...]:
        return ACTUATOR_SETS[self.actuators]


def _blank(v: Any) -> bool:
    return v is None or (isinstance(v, str) and not v.strip())


def _vehicle_physical(ph: dict[str, Any], veh: PageVehicle
                      ) -> tuple[RollPlant, tuple[tuple[str, Any], ...]]:
    """The physical mode with a vehicle: its plant at ``qbar``, ``V`` and (optional)
    ``altitude`` (:meth:`PageVehicle.physical_plant`), and the report's record."""
    q = _num("plant.physical.qbar", ph["qbar"])
    V = _num("plant.physical.V", ph["V"])
    alt = None if _blank(ph["altitude"]) else _num("plant.physical.altitude", ph["altitude"])
    with field_errors("plant.physical", {"qbar": "plant.physical.qbar",
                                         "speed": "plant.physical.V",
                                         "altitude": "plant.physical.altitude"}):
        plant = veh.physical_plant(q, V, alt)
    return plant, veh.record(None, q, V, alt)


def _plant(pl: dict[str, Any], veh: PageVehicle | None = None
           ) -> tuple[RollPlant, str, str, RollPlant, tuple[tuple[str, Any], ...]]:
    """``(plant, base, mode, p0, record)``: the request's plant, its preset (``p0``: the
    preset's own plant) and, with a vehicle, the report's record."""
    base = _choice("plant.condition", pl["condition"], CONDITIONS if veh is None else veh.names)
    mode = _choice("plant.mode", pl["mode"], ("preset", "custom", "physical"))
    p0 = condition(base) if veh is None else veh.plant_at(base)
    rec = () if veh is None else veh.record(base)
    top: dict[str, Any] = {}
    if mode == "custom":
        for k in ("A1", "A2", "KA3"):
            v = pl[k] if pl[k] is not None else getattr(p0, k)
            top[k] = _num(f"plant.{k}", v)
    elif mode == "physical" and veh is not None:
        q, rec = _vehicle_physical(pl["physical"], veh)
        p0 = p0.replace(name=q.name)
        top.update(A1=q.A1, A2=q.A2, KA3=q.KA3)
    elif mode == "physical":
        ph = pl["physical"]
        if not _blank(ph["altitude"]):
            raise FieldError("plant.physical.altitude", str(InputError(
                "altitude", "is taken only with gpcpid serve --vehicle FILE (the vehicle's "
                "derivative tables); leave it empty", ph["altitude"])))
        vals = {k: _num(f"plant.physical.{k}", ph[k]) for k in PHYSICAL_DEFAULTS}
        with field_errors("plant.physical",
                          {k: f"plant.physical.{k}" for k in PHYSICAL_DEFAULTS}):
            q = from_physical(**vals)
        top.update(A1=q.A1, A2=q.A2, KA3=q.KA3)
    for part in ("fin", "thruster"):
        spec = pl[part]
        lim = _num(f"plant.{part}.limit", spec["limit"], check_positive) \
            if not (isinstance(spec["limit"], str) and spec["limit"].strip().lower() == "inf") \
            else math.inf
        dl = _num(f"plant.{part}.delay", spec["delay"], check_nonneg)
        with field_errors(f"plant.{part}", {f"{part}.limit": f"plant.{part}.limit",
                                    f"{part}.delay": f"plant.{part}.delay"}):
            top[part] = dataclasses.replace(getattr(p0, part), limit=lim, delay=dl)
    with field_errors("plant.A1", {"A1": "plant.A1", "A2": "plant.A2", "KA3": "plant.KA3",
                          "A1/KA3": "plant.A1"}):
        return p0.replace(**top), base, mode, p0, rec


def _check_size(plant: RollPlant, p0: RollPlant, actuators: str, Ts: float) -> None:
    """The command line's size rule (:func:`gpcpid.resources.check_design_size`: the
    closed-loop order and the delay buffers at this ``Ts``), before any work. It names the
    delay when the preset's delays would pass at this ``Ts`` (the delay is what is too
    large), else ``design.Ts``."""
    try:
        check_design_size(plant, actuators, Ts, "Ts")
    except InputError as err:
        usual = plant.replace(fin=dataclasses.replace(plant.fin, delay=p0.fin.delay),
                              thruster=dataclasses.replace(plant.thruster,
                                                           delay=p0.thruster.delay))
        try:
            check_design_size(usual, actuators, Ts, "Ts")
        except InputError:
            raise FieldError("design.Ts", str(err)) from None
        ch = max(ACTUATOR_SETS[actuators], key=lambda c: getattr(plant, c).delay)
        delay = getattr(plant, ch).delay
        raise FieldError(f"plant.{ch}.delay", str(InputError(
            "delay", err.allowed.replace("; use a larger sample time", "; use a shorter "
                                         "delay or a larger sample time"), delay))) from None


def parse_inputs(req: Any, vehicle: PageVehicle | None = None) -> Inputs:
    """Check a request with the library's checks.

    Parameters
    ----------
    req : dict
        The page's form (module docstring); missing keys take :data:`DEFAULTS`, ``client``
        and ``seq`` are ignored here.
    vehicle : PageVehicle, optional
        The vehicle of ``gpcpid serve --vehicle``: ``plant.condition`` is one of its points,
        the defaults are its own (:meth:`PageVehicle.defaults`), the physical mode takes
        ``qbar``, ``V`` and ``altitude`` only, and the design's ``sensor_noise`` is the file's
        unless ``design.options`` gives it.

    Returns
    -------
    Inputs

    Raises
    ------
    FieldError
        The first bad value: its page field and the library's one-line message.
    """
    if not isinstance(req, dict):
        raise FieldError("request", "request: must be a JSON object")
    # structure and types (gpcpid.web.schema); the ranges follow
    check_request(req, None if vehicle is None else vehicle.names)
    r = _merge(DEFAULTS if vehicle is None else vehicle.defaults(DEFAULTS), req, "")
    plant, base, mode, p0, rec = _plant(r["plant"], vehicle)
    d = r["design"]
    caps = capabilities()
    actuators = _choice("design.actuators", d["actuators"], ACTUATOR_SETS)
    p = _int("design.p", d["p"], 1, MAX_HORIZON)
    m = _int("design.m", d["m"], 1, MAX_HORIZON)
    if m > p:
        raise FieldError("design.m", str(InputError(
            "m", f"control horizon must be <= prediction horizon p={p}", m)))
    Ts = _num("design.Ts", d["Ts"], check_positive)
    _check_size(plant, p0, actuators, Ts)
    kw: dict[str, Any] = {"p": p, "m": m, "Ts": Ts}
    if d["weights"] is not None:
        weights = _choice("design.weights", d["weights"], ("auto", "manual"))
    else:  # as the library: giving a weight implies manual weights
        given = any(d[k] is not None for k in ("R_fin", "R_thruster", "q_integral", "kappa"))
        weights = "manual" if given or not caps["auto_weights"] else "auto"
    # the Ms target: the Nyquist plot's circle, and the design's target in auto mode (where the
    # library checks it)
    ms = _num("design.ms", d["ms"] if d["ms"] is not None else caps["ms_default"],
              check_positive)
    names = design_params()
    if weights == "manual":
        Rd = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        for ch in ("fin", "thruster"):
            v = d[f"R_{ch}"] if d[f"R_{ch}"] is not None else Rd[ch]
            kw[f"R_{ch}"] = _num(f"design.R_{ch}", v, check_positive)
        for k in ("q_integral", "kappa"):  # optional: empty means the library's default
            v = d[k]
            if isinstance(v, str) and not v.strip():
                v = None
            if v is not None and k in names:
                kw[k] = _num(f"design.{k}", v, check_nonneg if k == "q_integral"
                             else check_positive)
        if caps["weights_keyword"]:
            kw["weights"] = "manual"
    else:
        if not caps["auto_weights"]:
            raise FieldError("design.weights", "weights: automatic weights (Ms target) need a "
                             "gpcpid whose design takes ms; this one does not: use manual")
        kw["ms"] = ms
        if caps["weights_keyword"]:
            kw["weights"] = "auto"
    if d["allocation"] is not None:
        if not caps["allocation"]:
            raise FieldError("design.allocation", "allocation: this gpcpid's design has no "
                             "allocation option")
        if not isinstance(d["allocation"], str):
            raise FieldError("design.allocation", "allocation: must be a string")
        kw["allocation"] = d["allocation"]
    opts = d["options"]
    if not isinstance(opts, dict):
        raise FieldError("design.options", "options: must be a JSON object")
    for k, v in opts.items():
        f = f"design.options.{k}"
        if k not in caps["options"] or k not in option_types():
            raise FieldError(f, f"{k}: unknown design option; allowed: "
                             f"{sorted(caps['options'])}")
        with field_errors(f):
            kw[k] = option_value(k, v)
    if vehicle is not None and weights == "auto" and "sensor_noise" in names \
            and "sensor_noise" not in kw and vehicle.vehicle.sensor_noise != DEFAULT_SENSOR_NOISE:
        # the file's, as gpcpid design --vehicle's (only the automatic weights read it; not
        # passed when it is the library's default: the same design, and a scenario export
        # that needs no explicit gains)
        kw["sensor_noise"] = vehicle.vehicle.sensor_noise
    aw = _choice("controller.anti_windup", r["controller"]["anti_windup"], ANTI_WINDUP)
    bl = _choice("baseline.method", r["baseline"]["method"], BASELINES)
    s = r["scenario"]
    step = _num("scenario.step", s["step"])
    duration = _num("scenario.duration", s["duration"], check_positive)
    if duration > MAX_DURATION:
        raise FieldError("scenario.duration", str(InputError(
            "duration", f"must be at most {MAX_DURATION:g} s in the web app", duration)))
    with field_errors("scenario.duration"):  # the command line's rule, the page's bound
        check_samples(duration, Ts, MAX_SAMPLES, "duration")
    noise = _num("scenario.noise_var", s["noise_var"], check_nonneg)
    seed_v = s["seed"]
    if isinstance(seed_v, str) and _INT.match(seed_v):
        seed_v = int(seed_v)
    with field_errors("scenario.seed"):
        seed = check_seed(seed_v)
    return Inputs(plant=plant, base=base, plant_mode=mode, actuators=actuators,
                  design_kw=tuple(sorted(kw.items())), weights=weights, ms_target=ms,
                  anti_windup=aw, baseline=bl, step=step, duration=duration,
                  limits=_bool("scenario.limits", s["limits"]),
                  disturbance=_bool("scenario.disturbance", s["disturbance"]),
                  noise_var=noise, seed=seed,
                  uncertainty=_bool("scenario.uncertainty", s["uncertainty"]),
                  vehicle=vehicle, vehicle_record=rec)
