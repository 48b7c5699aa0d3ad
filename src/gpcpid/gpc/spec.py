"""The options of the GPC-PID design and their validation.

:func:`gpcpid.gpc.channel.design_siso` and :func:`gpcpid.gpc.autopilot.design_autopilot` take
their options as keywords (the library's and the command line's signature); this module holds
what both read: the choices (:data:`WEIGHT_MODES`, :data:`ALLOCATIONS`, :data:`INTEGRAL_MODES`,
:data:`DELAY_RULES`), the helpers that resolve the defaults that depend on the weight mode
(:func:`weight_mode`, :func:`design_horizons`, :func:`check_ms`), and :class:`AutopilotOptions`, the
autopilot's keywords validated and resolved once (:func:`resolve_autopilot_options`) so that
each step of the design reads one object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from gpcpid.analysis.specification import MAX_RESERVE, LoopSpecification
from gpcpid.control.measurement_filter import check_filter_tf
from gpcpid.defaults import (
    DEFAULT_FILTER_TF,
    DEFAULT_HORIZONS,
    DEFAULT_MARGINS,
    DEFAULT_NOISE_CAP,
    DEFAULT_OVERSHOOT,
    DEFAULT_REFERENCE_AUTHORITY,
    DEFAULT_SENSOR_NOISE,
    DEFAULT_TAU_F,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError, check_finite, check_positive
from gpcpid.gpc.law import check_gpc_settings
from gpcpid.plant.roll import ACTUATOR_SETS, RollPlant

__all__ = [
    "ALLOCATIONS",
    "CHANNEL_DEFAULTS",
    "CHANNEL_KEYWORDS",
    "DELAY_RULES",
    "INTEGRAL_MODES",
    "WEIGHT_MODES",
    "AutopilotOptions",
    "check_ms",
    "design_horizons",
    "resolve_autopilot_options",
    "resolve_filter_tf",
    "resolve_specification",
    "weight_mode",
]

WEIGHT_MODES = ("auto", "manual")
"""How the cost weights are chosen: searched for the ``Ms`` target, or given."""
ALLOCATIONS = ("joint", "independent")
"""Two actuators: one cost over both inputs, or two SISO designs summed (the paper's)."""
INTEGRAL_MODES = ("fin", "thruster", "separate")
"""Which actuator holds a pair's single integral, or one integral per channel."""
DELAY_RULES = ("round", "floor", "ceil")
"""How the reduced model's delay becomes an integer number of samples."""
CHANNEL_DEFAULTS: dict[str, Any] = {"tau_f": DEFAULT_TAU_F, "numerator": "lump", "tail": "hold",
                                    "derivative_on": "measurement", "reduction": "dominant",
                                    "delay_rule": "round"}
"""The defaults of the channel design's keywords that the autopilot reads too (the signature
of :func:`gpcpid.gpc.channel.design_siso` states the same values)."""
CHANNEL_KEYWORDS = ("Q", "q_scale", "q_integral", "kappa", "reduction", "numerator", "tail",
                    "tau_f", "delay_rule", "derivative_on", "w_max")
"""The keywords :func:`gpcpid.gpc.autopilot.design_autopilot` forwards to the channel designs
(any other unnamed keyword is an :class:`InputError`)."""


def weight_mode(weights: str | None, given: dict[str, Any]) -> str:
    """``"manual"`` when asked, or when any weight is given; ``"auto"`` otherwise."""
    named = sorted(k for k, v in given.items() if v is not None)
    if weights is None:
        return "manual" if named else "auto"
    if weights not in WEIGHT_MODES:
        raise InputError("weights", f"must be one of {list(WEIGHT_MODES)}", weights)
    if weights == "auto" and named:
        raise InputError("weights", f"'auto' chooses the weights itself; {', '.join(named)} "
                         "need weights='manual'")
    return weights


def design_horizons(p: int | None, m: int | None, mode: str) -> list[tuple[int, int]]:
    """The ``(p, m)`` pairs to design with: the search's :data:`gpcpid.defaults.DEFAULT_HORIZONS`
    (automatic weights) or the paper's (manual) unless given; a missing one of the pair takes
    the paper's value."""
    if p is None and m is None:
        return list(DEFAULT_HORIZONS) if mode == "auto" else [PAPER_HORIZONS]
    return [(PAPER_HORIZONS[0] if p is None else p, PAPER_HORIZONS[1] if m is None else m)]


def check_ms(ms: float) -> float:
    """The maximum-sensitivity target, a finite number > 1."""
    ms = check_finite("ms", ms)
    if not ms > 1.0:
        raise InputError("ms", "must be a number > 1 (maximum sensitivity target)", ms)
    return ms


@dataclass(frozen=True)
class AutopilotOptions:
    """The keywords of :func:`gpcpid.gpc.autopilot.design_autopilot`, validated, with the
    defaults that depend on the weight mode resolved (see its docstring for each).

    ``names`` are the channels in use; ``mode`` the weight mode; ``horizons`` the ``(p, m)``
    pairs to design with (one with manual weights); ``reference_authority`` a fraction or
    ``None`` (no reference model); ``setpoint_weights`` ``b`` per channel. ``Ts``, ``ms``,
    ``move_weights`` and the noise settings are kept as given (``ms`` is checked by the
    automatic search, where it is used). ``channel_kw`` are the keywords forwarded to the
    channel designs, of which ``tau_f``, ``numerator``, ``tail``, ``derivative_on``,
    ``reduction``, ``w_max`` and ``delay_rule`` are read here too.
    """

    names: tuple[str, ...]
    mode: str
    allocation: str
    integral: str
    horizons: tuple[tuple[int, int], ...]
    Ts: float
    ms: float
    R_fin: float | None
    R_thruster: float | None
    move_weights: tuple[float, float] | None
    mt: float | None
    noise_var: float
    noise_authority: float
    reference_authority: float | None
    setpoint_weights: dict[str, float]
    channel_kw: dict[str, Any] = field(default_factory=dict)
    spec: LoopSpecification | None = None
    filter_tf: float | None = 0.0
    feedforward: bool = False

    @property
    def tau_f(self) -> float:
        return self.channel_kw.get("tau_f", CHANNEL_DEFAULTS["tau_f"])

    @property
    def numerator(self) -> str:
        return self.channel_kw.get("numerator", CHANNEL_DEFAULTS["numerator"])

    @property
    def tail(self) -> str:
        return self.channel_kw.get("tail", CHANNEL_DEFAULTS["tail"])

    @property
    def derivative_on(self) -> str:
        return self.channel_kw.get("derivative_on", CHANNEL_DEFAULTS["derivative_on"])

    @property
    def reduction(self) -> str:
        return self.channel_kw.get("reduction", CHANNEL_DEFAULTS["reduction"])

    @property
    def w_max(self) -> float | None:
        return self.channel_kw.get("w_max")

    @property
    def delay_rule(self) -> str:
        return self.channel_kw.get("delay_rule", CHANNEL_DEFAULTS["delay_rule"])


def _channels(plant: Any, actuators: Any) -> list[str]:
    if not isinstance(plant, RollPlant):  # strict types: a string is not a plant
        raise InputError("plant", "must be a RollPlant (e.g. gpcpid.condition('high'))",
                         type(plant).__name__)
    if not isinstance(actuators, str) or actuators not in ACTUATOR_SETS:
        raise InputError("actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)
    names = list(ACTUATOR_SETS[actuators])
    for ch in names:
        if plant.effectiveness(ch) == 0:
            raise InputError("actuators", f"channel {ch!r} has zero effectiveness in this plant")
    return names


def _structure(mode: str, n: int, allocation: str | None, integral: str | None
               ) -> tuple[str, str]:
    if allocation is None:
        allocation = "joint" if (mode == "auto" and n == 2) else "independent"
    if allocation not in ALLOCATIONS:
        raise InputError("allocation", f"must be one of {list(ALLOCATIONS)}", allocation)
    if integral is None:
        integral = "fin" if (mode == "auto" and n == 2) else "separate"
    if integral not in INTEGRAL_MODES:
        raise InputError("integral", f"must be one of {list(INTEGRAL_MODES)}", integral)
    if n == 1:
        integral = "separate"
    return allocation, integral


def _reference_authority(value: float | str | None, mode: str) -> float | None:
    """The library's ``reference_authority``: a fraction in (0, 1], ``"auto"`` or None (the
    command line's and the scenario's text form is parsed by
    :func:`gpcpid.control.reference_model.parse_reference_authority` before it gets here)."""
    if isinstance(value, str):
        if value != "auto":
            raise InputError("reference_authority", "must be a number in (0, 1], 'auto' or "
                             "None", value)
        value = DEFAULT_REFERENCE_AUTHORITY if mode == "auto" else None
    if value is not None:
        ra = check_positive("reference_authority", value)
        if ra > 1.0:
            raise InputError("reference_authority", "must be in (0, 1] (a fraction of the "
                             "actuators' authority) or None", value)
    return value


def _feedforward(value: bool | str, mode: str, ra: float | None) -> bool:
    """The model-following feedforward (:mod:`gpcpid.control.feedforward`): ``"auto"`` uses it
    with automatic weights whenever there is a reference model."""
    if value == "auto":
        return mode == "auto" and ra is not None
    if not isinstance(value, bool):
        raise InputError("feedforward", "must be 'auto', True or False", value)
    if value and ra is None:
        raise InputError("feedforward", "needs a reference model (its trajectory is what it "
                         "follows): give reference_authority")
    return value


def _setpoint_weights(value: float | str, names: list[str], mode: str, integral: str,
                      feedforward: bool = False) -> dict[str, float]:
    if value == "auto" and feedforward:  # the PIDs act on the error from the model's output
        return dict.fromkeys(names, 1.0)
    if value == "auto":
        sp_w = dict.fromkeys(names, 1.0)
        if mode == "auto":  # 0 on the channel(s) holding an integral, 1 on a pair's secondary
            sp_w = {ch: (0.0 if integral in ("separate", ch) or len(names) == 1 else 1.0)
                    for ch in names}
        return sp_w
    b = check_finite("setpoint_weight", value)
    return dict.fromkeys(names, b)


def resolve_filter_tf(value: float | str | None, mode: str) -> float | None:
    """The measurement filter's ``Tf``: ``None`` (designed by the automatic search) for
    ``"auto"``, else a fixed number of seconds (0: no filter). ``None`` given: the mode's default
    (:data:`gpcpid.defaults.DEFAULT_FILTER_TF` with automatic weights, 0 with manual ones)."""
    if value is None:
        value = DEFAULT_FILTER_TF if mode == "auto" else 0.0
    if isinstance(value, str):
        if value != "auto":
            raise InputError("filter_tf", "must be 'auto' (designed) or a time constant >= 0 "
                             "[s] (0: no filter)", value)
        if mode != "auto":
            raise InputError("filter_tf", "'auto' designs the filter with the automatic "
                             "weights; give a number [s] with weights='manual'")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError("filter_tf", "must be 'auto' or a number >= 0 [s]", value)
    return check_filter_tf(float(value))


def resolve_specification(*, ms: float, mt: float | None, sensor_noise: float | None,
                          noise_cap: float | None, margins: str | None,
                          overshoot: float | str | None,
                          noise_var: float | None = None, noise_authority: float | None = None,
                          default_noise: float = DEFAULT_SENSOR_NOISE,
                          default_margins: str = DEFAULT_MARGINS) -> LoopSpecification:
    """The :class:`gpcpid.analysis.specification.LoopSpecification` of a design's keywords:
    ``None`` takes the default (``default_noise``, :data:`gpcpid.defaults.DEFAULT_NOISE_CAP`,
    ``default_margins``, :data:`gpcpid.defaults.DEFAULT_OVERSHOOT`; ``overshoot="none"``: no
    cap). ``noise_var`` and ``noise_authority`` are the older names of ``sensor_noise`` and
    ``noise_cap`` (give one of each pair)."""
    for new, old, a, b in (("sensor_noise", "noise_var", sensor_noise, noise_var),
                           ("noise_cap", "noise_authority", noise_cap, noise_authority)):
        if a is not None and b is not None:
            raise InputError(new, f"give {new} or its older name {old}, not both")
    sn = sensor_noise if sensor_noise is not None else noise_var
    nc = noise_cap if noise_cap is not None else noise_authority
    for name, v in (("noise_var", noise_var), ("noise_authority", noise_authority)):
        if v is not None:  # an older name is refused under its own name
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(name, "must be a finite number", v)
            if name == "noise_var" and v < 0:
                raise InputError(name, "must be a variance >= 0 [deg^2 per sample]", v)
            if name == "noise_authority" and not v > 0:
                raise InputError(name, "must be a fraction > 0 of each actuator's limit", v)
    if overshoot == "none":
        ov: float | None = None
    elif overshoot is None:
        ov = DEFAULT_OVERSHOOT
    elif isinstance(overshoot, str):
        raise InputError("overshoot", "must be a fraction >= 0 or 'none'", overshoot)
    else:
        ov = overshoot
    for name, v in (("ms", ms), ("mt", mt), ("sensor_noise", sn), ("noise_cap", nc),
                    ("overshoot", ov)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise InputError(name, "must be a number", v)
    return LoopSpecification(ms=check_ms(ms), mt=mt,
                             sensor_noise=default_noise if sn is None else float(sn),
                             noise_cap=DEFAULT_NOISE_CAP if nc is None else float(nc),
                             margins=default_margins if margins is None else margins,
                             overshoot=None if ov is None else float(ov))


def resolve_autopilot_options(plant: Any, actuators: Any, *, p: int | None, m: int | None,
                              Ts: float, weights: str | None, ms: float,
                              allocation: str | None, integral: str | None,
                              R_fin: float | None, R_thruster: float | None,
                              move_weights: tuple[float, float] | None, mt: float | None,
                              noise_var: float | None, noise_authority: float | None,
                              reference_authority: float | str | None,
                              setpoint_weight: float | str,
                              channel_kw: dict[str, Any], sensor_noise: float | None = None,
                              noise_cap: float | None = None, margins: str | None = None,
                              overshoot: float | str | None = None,
                              filter_tf: float | str | None = None,
                              feedforward: bool | str = "auto",
                              reserve: float = 1.0) -> AutopilotOptions:
    """Validate :func:`gpcpid.gpc.autopilot.design_autopilot`'s keywords (the first bad one
    raises its one-line :class:`InputError`) and resolve the mode-dependent defaults."""
    names = _channels(plant, actuators)
    kw = channel_kw
    mode = weight_mode(weights, {"R_fin": R_fin, "R_thruster": R_thruster,
                                 **{k: kw.get(k) for k in ("Q", "q_integral", "kappa", "R",
                                                           "q_scale")}})
    if "R" in kw:
        raise InputError("R", "use R_fin / R_thruster for the autopilot's move weights")
    unknown = sorted(k for k in kw if k not in CHANNEL_KEYWORDS)
    if unknown:
        raise InputError(unknown[0], "unknown keyword of design_autopilot; the channel "
                         f"keywords are {list(CHANNEL_KEYWORDS)} (besides its named "
                         "parameters: p, m, Ts, weights, ms, allocation, integral, R_fin, "
                         "R_thruster, ...)")
    allocation, integral = _structure(mode, len(names), allocation, integral)
    if move_weights is not None:
        if mode != "auto" or len(move_weights) != 2:
            raise InputError("move_weights", "a pair (w_fin, w_thruster) for automatic weights")
        mw = [float(x) for x in move_weights]
        if not all(math.isfinite(x) and x > 0 for x in mw):
            raise InputError("move_weights", "must be finite numbers > 0", move_weights)
    hz = design_horizons(p, m, mode)
    spec = resolve_specification(ms=ms, mt=mt, sensor_noise=sensor_noise, noise_cap=noise_cap,
                                 margins=margins, overshoot=overshoot, noise_var=noise_var,
                                 noise_authority=noise_authority) if mode == "auto" else None
    if isinstance(reserve, bool) or not isinstance(reserve, (int, float)):
        raise InputError("reserve", f"must be a number in [1, {MAX_RESERVE:g}] (1: the "
                         "specification itself)", reserve)
    if spec is None and reserve != 1.0:
        raise InputError("reserve", "applies to automatic weights only (a manual design has no "
                         "specification to tighten)", reserve)
    if spec is not None:
        spec = spec.tightened(float(reserve))
        ms = spec.ms
    nv = 0.0 if spec is None else spec.sensor_noise
    na = DEFAULT_NOISE_CAP if spec is None else spec.noise_cap
    ftf = resolve_filter_tf(filter_tf, mode)
    ra = _reference_authority(reference_authority, mode)
    ff = _feedforward(feedforward, mode, ra)
    if ff and "derivative_on" not in kw:  # the PIDs act on the error (gpcpid.control.feedforward)
        kw = {**kw, "derivative_on": "error"}
    for hp, hm in hz:
        check_gpc_settings(Ts=Ts, p=hp, m=hm, R=1.0,
                           **{k: kw.get(k, CHANNEL_DEFAULTS[k]) for k in ("numerator", "tail",
                                                                          "tau_f")})
    return AutopilotOptions(names=tuple(names), mode=mode, allocation=allocation,
                            integral=integral, horizons=tuple(hz), Ts=Ts, ms=ms, R_fin=R_fin,
                            R_thruster=R_thruster, move_weights=move_weights, mt=mt,
                            noise_var=nv, noise_authority=na, reference_authority=ra,
                            setpoint_weights=_setpoint_weights(setpoint_weight, names, mode,
                                                               integral, ff),
                            channel_kw=dict(kw), spec=spec, filter_tf=ftf, feedforward=ff)
