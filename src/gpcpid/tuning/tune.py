"""One entry point for tuning any SISO plant with any method (used by ``gpcpid tune``).

Methods: ``gpc`` (the GPC-based PID, weights searched for an ``Ms`` target by default:
:func:`gpcpid.gpc.channel.design_siso`), ``zn`` (Ziegler-Nichols ultimate gain, exact frequency
response), ``simc`` (Skogestad's SIMC on the reduced model), ``amigo`` (Åström-Hägglund
step-response rules on a model fitted to the exact step response) and ``migo`` (the PID with
the largest ``ki`` at the ``Ms`` target on the full-order exact-delay loop).

Every result is analysed on the same loop: the full-order plant with its exact delay under
ZOH, controller ``u = Cr r - Cy y`` (proportional and integral on the error, derivative on
the measurement). ``"tuning"`` reports the refined ``Ms``/``Mt`` and ``ki`` of that loop;
``"ki_migo"`` is MIGO's integral gain at ``ms`` (the gpc design's target, default 1.6) and
``"ki_ratio_migo" = ki / ki_migo``: what the method gives up in load rejection against the best
PID at that robustness.

The specification (:class:`gpcpid.analysis.specification.LoopSpecification`, docs/tuning.md):
``ms``, ``sensor_noise`` (default 0: none, unlike the vehicle's), ``noise_cap`` times
``u_limit`` (the command's range, default 1), ``margins`` (default ``"none"``; ``"mil"``: 6 dB
up and down, 45 deg at every crossover at the sensor) and ``overshoot`` (default
:data:`gpcpid.defaults.DEFAULT_OVERSHOOT`). ``gpc`` and ``migo`` are designed to it (the
measurement filter designed with the gains) and never returned when they miss it on the exact
loop (:func:`gpcpid.gpc.verify.check_siso`); ``amigo`` takes its published filter rule
(:func:`gpcpid.tuning.amigo.amigo_filter_tf`), ``zn`` and ``simc`` none: their
``specification_check`` reports what they reach. ``ki_migo`` is MIGO at the SAME
specification (noise cap, margins, designed filter; ``migo_specification``). The set-point
response is designed for every method but ZN (textbook: ``b = 1``, no filter) by
:mod:`gpcpid.tuning.setpoint` (``setpoint``; the ``controller``'s ``r_to_u`` includes it).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from typing import Any

from gpcpid.analysis.disk_margins import disk_margin_from_function
from gpcpid.analysis.freqresp import LoopResponse
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.margins import loop_margins
from gpcpid.analysis.specification import LoopSpecification
from gpcpid.control.measurement_filter import measurement_filter_coefficients
from gpcpid.control.pid import PidGains
from gpcpid.defaults import DEFAULT_MS, DEFAULT_TAU_F, DEFAULT_TS, DEFAULT_U_LIMIT
from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.gpc.channel import design_siso, discretize_reduced
from gpcpid.gpc.spec import check_ms, resolve_specification
from gpcpid.gpc.verify import RETRY_FACTORS, SpecificationCheck, check_siso, tightened
from gpcpid.lti.expr import parse_tf
from gpcpid.lti.reduction import REDUCTION_METHODS, reduce
from gpcpid.tuning.amigo import amigo_gains
from gpcpid.tuning.migo import MigoDesign, migo_gains
from gpcpid.tuning.setpoint import (
    SetpointDesign,
    design_setpoint,
    reference_filter_tf,
    setpoint_controller,
)
from gpcpid.tuning.simc import simc_reduced
from gpcpid.tuning.ziegler_nichols import zn_gains

__all__ = ["TUNE_METHODS", "tune"]

TUNE_METHODS = ("gpc", "zn", "simc", "amigo", "migo")

#: which method reads which optional argument (anything else given is refused)
_OWNERS: dict[str, tuple[str, ...]] = {
    "p": ("gpc",), "m": ("gpc",), "R": ("gpc",), "weights": ("gpc",),
    "q_integral": ("gpc",), "kappa": ("gpc",), "q_scale": ("gpc",),
    "kind": ("zn", "amigo"), "tau_c": ("simc",), "reduction": ("gpc", "simc"),
    "filter_tf": ("gpc", "migo", "amigo"),
}


def _controller_dict(g: PidGains, Ts: float, sp: SetpointDesign | None = None,
                     post: float = 0.0) -> dict[str, Any]:
    """The controller that runs: ``r_to_u`` with the set-point weight and reference filter of
    ``sp`` (None: ``b = 1``, none), ``y_to_u`` with the measurement filter, one denominator."""
    b, tr = (1.0, 0.0) if sp is None else (sp.weight, sp.tr)
    (nr, dr), (ny, dy) = setpoint_controller(g, Ts, b, tr, post=post)
    return {"Ts": Ts, "r_to_u": {"num": list(map(float, nr)), "den": list(map(float, dr))},
            "y_to_u": {"num": list(map(float, ny)), "den": list(map(float, dy))}}


def _filter_dict(tf: float, Ts: float) -> dict[str, Any]:
    """The measurement filter as the design JSON states it."""
    return {"tf": float(tf), "form": "1/(1 + s Tf + (s Tf)^2/2), Tustin",
            "coefficients": measurement_filter_coefficients(tf, Ts).tolist()}


@functools.lru_cache(maxsize=64)
def _migo_reference(num: tuple[float, ...], den: tuple[float, ...], delay: float, Ts: float,
                    spec: LoopSpecification, u_limit: float, tf: float,
                    filter_tf: float | None = None) -> tuple[MigoDesign, SpecificationCheck]:
    """MIGO for one plant at ``spec`` (its overshoot aside: the set-point part is designed
    apart), checked on the exact loop (:func:`gpcpid.gpc.verify.check_siso`) and searched
    again on a tightened grid when it misses (never returned then: one-line error).
    Deterministic, so cached: comparing the methods on one plant computes it once."""
    spec = dataclasses.replace(spec, overshoot=None)
    failure = ("ms", "")
    for f in RETRY_FACTORS:
        d = migo_gains(list(num), list(den), delay, Ts=Ts, tf=tf, spec=tightened(spec, f),
                       u_limit=u_limit, filter_tf=filter_tf)
        cr, cy = setpoint_controller(d.gains, Ts, 1.0, 0.0)
        chk = check_siso(list(num), list(den), delay, Ts, cr, cy, spec, u_limit=u_limit)
        miss = chk.failure()
        if miss is None:
            return dataclasses.replace(d, specification=spec), chk
        failure = miss
    raise InputError(failure[0], f"MIGO misses the specification on the exact loop "
                     f"({spec.describe()}): {failure[1]}")


def _refuse_foreign(method: str, given: dict[str, Any]) -> None:
    for name, value in given.items():
        if value is None:
            continue
        owners = _OWNERS[name]
        if method not in owners:
            raise InputError(name, f"applies to method {' or '.join(owners)} only, not "
                             f"{method}", value)


def tune(expr: str, *, delay: float = 0.0, Ts: float = DEFAULT_TS, method: str = "gpc",
         p: int | None = None, m: int | None = None, R: float | None = None,
         weights: str | None = None, ms: float = DEFAULT_MS, q_integral: float | None = None,
         kappa: float | None = None, q_scale: str | None = None, kind: str | None = None,
         tau_c: float | None = None, reduction: str | None = None,
         tau_f: float = DEFAULT_TAU_F, migo_reference: bool = True,
         sensor_noise: float | None = None, noise_cap: float | None = None,
         margins: str | None = None, overshoot: float | str | None = None,
         filter_tf: float | str | None = None,
         u_limit: float = DEFAULT_U_LIMIT) -> dict[str, Any]:
    """Tune a PID for the plant ``expr`` (a rational function of ``s``) with ``delay``.

    Parameters
    ----------
    expr : str
        Plant, e.g. ``"2/((s+1)*(s+3))"`` (safe parser, never evaluated).
    delay, Ts : float
        Dead time [s] (>= 0) and sample time [s] (> 0).
    method : {"gpc", "zn", "simc", "amigo", "migo"}
    p, m, R, weights, q_integral, kappa, q_scale
        GPC only (:func:`gpcpid.gpc.channel.design_siso`): horizons and manual weights; any weight
        given implies ``weights="manual"``, none gives the automatic weights.
    ms : float
        Maximum-sensitivity target (> 1): the gpc design's target and MIGO's (``migo`` and the
        ``ki_migo`` reference of every method).
    kind : {"p", "pi", "pid"}
        ZN table row (default ``"pid"``); AMIGO rule ``"pi"`` or ``"pid"``.
    tau_c : float
        SIMC closed-loop time constant [s] (default: the effective delay).
    reduction : {"dominant", "half_rule", "frequency"}
        Order reduction (gpc, simc; default ``"dominant"``). Right-half-plane zeros are folded
        into the delay; right-half-plane poles need ``"frequency"``.
    tau_f : float
        Derivative filter time constant [s].
    migo_reference : bool
        Compute ``ki_migo`` (MIGO at the same specification); ``False`` reports ``None``.
    sensor_noise, noise_cap, margins, overshoot
        The specification (module docstring): sensor noise variance per sample (default 0),
        cap on the command's noise rms as a fraction of ``u_limit``, ``"mil"`` or ``"none"``
        (default), set-point overshoot cap (a fraction, ``"none"``: ``b = 1``, no filter).
    filter_tf : float or "auto"
        The measurement filter's ``Tf`` [s] (gpc, migo, amigo): ``"auto"`` designs it (gpc with
        automatic weights, migo; amigo: its rule), a number fixes it.
    u_limit : float
        The command's range (> 0): the noise cap's scale.

    Returns
    -------
    dict
        What ``gpcpid tune --json`` prints: ``method``, ``Ts``, ``plant`` (``num``, ``den``,
        ``delay``), the channel keys ``reduced``, ``discrete``, ``weights``, ``gains``,
        ``controller`` (the 2-DOF controller that runs), ``margins`` (with the closed loop's
        ``stable`` verdict), ``tuning`` (``weights``, ``ms_target``, ``ms``, ``mt``, ``ki``),
        ``ki_migo``, ``ki_ratio_migo``, ``ms_migo``, ``migo_specification``,
        ``specification``, ``specification_check``, ``measurement_filter``, ``setpoint``; per
        method ``p``/``m`` (gpc), ``ultimate`` (zn), ``simc``, ``amigo``, ``migo``.
    """
    if method not in TUNE_METHODS:
        raise InputError("method", f"must be one of {list(TUNE_METHODS)}", method)
    _refuse_foreign(method, {"p": p, "m": m, "R": R, "weights": weights,
                             "q_integral": q_integral, "kappa": kappa, "q_scale": q_scale,
                             "kind": kind, "tau_c": tau_c, "reduction": reduction,
                             "filter_tf": filter_tf})
    delay = check_nonneg("delay", delay)
    Ts = check_positive("Ts", Ts)
    ms = check_ms(ms)
    u_limit = check_positive("u_limit", u_limit)
    if not math.isfinite(u_limit):
        raise InputError("u_limit", "must be a finite range > 0 of the command", u_limit)
    spec = resolve_specification(ms=ms, mt=None, sensor_noise=sensor_noise,
                                 noise_cap=noise_cap, margins=margins, overshoot=overshoot,
                                 default_noise=0.0, default_margins="none")
    red_method = "dominant" if reduction is None else reduction
    if red_method not in REDUCTION_METHODS:
        raise InputError("reduction", f"must be one of {list(REDUCTION_METHODS)}", reduction)
    num, den = parse_tf(expr, field="tf")
    out: dict[str, Any] = {"method": method, "Ts": Ts,
                           "plant": {"num": list(map(float, num)), "den": list(map(float, den)),
                                     "delay": delay}}
    model = LoopModel.from_siso(num, den, delay, Ts)
    key = (tuple(map(float, num)), tuple(map(float, den)), delay, Ts)
    ref = None  # MIGO at the specification, computed once
    ms_target: float | None = None
    wmode = method
    post = 0.0
    if method == "gpc":
        gains, wmode, ms_target, gpc_tuning, post = _tune_gpc(
            out, num, den, delay, Ts=Ts, p=p, m=m, R=R, weights=weights, spec=spec,
            q_integral=q_integral, kappa=kappa, q_scale=q_scale, red_method=red_method,
            tau_f=tau_f, filter_tf=filter_tf, u_limit=u_limit)
    else:
        gpc_tuning = None
        gains, ref = _tune_rule(out, method, num, den, delay, Ts=Ts, spec=spec, kind=kind,
                                tau_c=tau_c, red_method=red_method, tau_f=tau_f,
                                filter_tf=filter_tf, u_limit=u_limit, key=key)
        if method == "migo":
            ms_target = ms
    _setpoint_and_check(out, model, gains, method, wmode, ms_target, gpc_tuning, spec=spec,
                        u_limit=u_limit, post=post)
    if ref is None and migo_reference:
        try:
            ref = _migo_reference(*key, spec, u_limit, tau_f)
        except InputError:
            ref = None
    out["ms_migo"] = ms
    out["migo_specification"] = {**dataclasses.replace(spec, overshoot=None).to_dict(),
                                 "u_limit": u_limit, "filter": "designed (lightest meeting "
                                 "the noise cap)"}
    ki_ref = None if ref is None else float(ref[0].gains.ki)
    out["ki_migo"] = ki_ref
    out["ki_ratio_migo"] = (None if ki_ref is None or not ki_ref > 0
                            else float(gains.ki) / ki_ref)
    return out


def _setpoint_and_check(out: dict[str, Any], model: LoopModel, gains: PidGains, method: str,
                        wmode: str, ms_target: float | None,
                        gpc_tuning: dict[str, Any] | None, *, spec: LoopSpecification,
                        u_limit: float, post: float) -> None:
    """The 2-DOF set-point design (not for ZN: textbook), the controller that runs, the exact
    margins and the check against ``spec`` (``gpc`` with automatic weights and ``migo`` are
    refused when they miss it), and the ``tuning`` record, into ``out``."""
    import control  # heavy: python-control, for the exact margins

    num, den, delay = out["plant"]["num"], out["plant"]["den"], out["plant"]["delay"]
    Ts = model.Ts
    sp = design_setpoint(model, gains, Ts, None if method == "zn" else spec.overshoot,
                         post=post)
    out["controller"] = _controller_dict(gains, Ts, sp, post)
    if "setpoint_weight" in out:
        out["setpoint_weight"] = sp.weight
    (nr, dr), (ny, dy) = setpoint_controller(gains, Ts, sp.weight, 0.0, post=post)
    with warnings.catch_warnings():  # scipy's tf2ss rounding notice on the round trip
        warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")
        mg = loop_margins(control.tf(ny, dy, Ts), control.tf(num, den), delay, Ts)
    out["margins"] = mg.to_dict()
    out["margins"]["disk"] = disk_margin_from_function(  # skew 0, same exact-delay loop
        LoopResponse.from_coeffs((ny, dy), (num, den), delay, Ts), Ts, stable=mg.stable).to_dict()
    chk = check_siso(num, den, delay, Ts, (nr, dr), (ny, dy), spec, u_limit=u_limit,
                     model=model,
                     reference_filter=reference_filter_tf(sp.tr, Ts) if sp.tr > 0 else None)
    if method in ("gpc", "migo") and wmode != "manual" and chk.failure() is not None:
        field, why = chk.failure()  # type: ignore[misc]
        raise InputError(field, f"the {method} design misses the specification on the exact "
                         f"loop ({spec.describe()}): {why}")
    out["specification"] = spec.to_dict()
    out["specification_check"] = chk.to_dict()
    out["measurement_filter"] = _filter_dict(gains.filter_tf, Ts)
    out["setpoint"] = sp.to_dict()
    ev = model.evaluate([(ny, dy)], refine=True)
    tuning = {"weights": wmode, "ms_target": ms_target, "ms": float(ev.ms),
              "mt": float(ev.mt), "ki": float(gains.ki), "overshoot": sp.overshoot}
    if gpc_tuning is not None:  # the search's own record (rho, q_integral, q_rate, p, m, ...)
        tuning = {**gpc_tuning, **tuning}
    out["tuning"] = tuning


def _tune_gpc(out: dict[str, Any], num: Any, den: Any, delay: float, *, Ts: float,
              p: int | None, m: int | None, R: float | None, weights: str | None,
              spec: LoopSpecification, q_integral: float | None, kappa: float | None,
              q_scale: str | None, red_method: str, tau_f: float,
              filter_tf: float | str | None, u_limit: float
              ) -> tuple[PidGains, str, float | None, dict[str, Any], float]:
    """The GPC-based PID (:func:`design_siso`, at ``spec``): its channel keys into ``out``;
    returns ``(gains, weight mode, Ms target, the search's tuning record, post)``."""
    if q_scale is not None:  # a weight flag: implies manual weights, as in design_siso
        if q_scale not in ("normalized", "absolute"):
            raise InputError("q_scale", "must be 'normalized' or 'absolute'", q_scale)
        if weights == "auto":
            raise InputError("weights", "'auto' chooses the weights itself; q_scale "
                             "needs weights='manual'")
        weights = "manual" if weights is None else weights
    wkw = {k: v for k, v in {"R": R, "q_integral": q_integral, "kappa": kappa,
                             "q_scale": q_scale}.items() if v is not None}
    cd = design_siso(num, den, delay, Ts=Ts, p=p, m=m, weights=weights, ms=spec.ms,
                     reduction=red_method, tau_f=tau_f, sensor_noise=spec.sensor_noise,
                     noise_cap=spec.noise_cap, margins=spec.margins, filter_tf=filter_tf,
                     u_limit=u_limit, **wkw)
    ch = cd.to_dict()
    ch.pop("reduction_method", None)
    out.update(ch)
    out["p"], out["m"] = cd.p, cd.m
    out["reduction"] = red_method
    assert cd.tuning is not None
    return cd.gains, cd.tuning.weights, cd.tuning.ms_target, cd.tuning.to_dict(), cd.post


def _tune_rule(out: dict[str, Any], method: str, num: Any, den: Any, delay: float, *,
               Ts: float, spec: LoopSpecification, kind: str | None, tau_c: float | None,
               red_method: str, tau_f: float, filter_tf: float | str | None, u_limit: float,
               key: tuple[Any, ...]) -> tuple[PidGains, Any]:
    """ZN, SIMC, AMIGO or MIGO: the method's keys and the channel keys into ``out``; returns
    ``(gains, the MIGO reference if computed)``."""
    import control  # heavy: python-control, ZN's plant object

    ref = None
    red = None
    if method != "simc":  # the reduced model is reported for every method
        try:
            red = reduce(num, den, delay, method=red_method)
        except InputError:
            red = None  # e.g. a RHP pole: zn/amigo/migo work on the full plant
    if method == "zn":
        zn = zn_gains(control.tf(num, den), delay, kind="pid" if kind is None else kind,
                      tf=tau_f)
        gains = zn.gains
        out["ultimate"] = {"ku": zn.ultimate.ku, "tu": zn.ultimate.tu}
    elif method == "simc":
        red = reduce(num, den, delay, method=red_method)
        sd = simc_reduced(red, tau_c=tau_c, tf=tau_f)
        gains = sd.gains
        out["simc"] = {"tau_c": sd.tau_c, "kc": sd.kc, "tau_i": sd.tau_i,
                       "tau_d": sd.tau_d, "form": sd.form}
        out["reduction"] = red_method
    elif method == "amigo":
        ad = amigo_gains(num, den, delay, kind="pid" if kind is None else kind, tf=tau_f,
                         noise_filter=True)
        gains = ad.gains
        if filter_tf is not None and filter_tf != "auto":  # a fixed filter replaces the rule
            gains = dataclasses.replace(gains, filter_tf=_fixed_filter(filter_tf))
        out["amigo"] = {"model": ad.model.to_dict(), "kind": ad.kind, "kc": ad.kc,
                        "ti": ad.ti, "td": ad.td}
    else:
        fixed = None if filter_tf is None or filter_tf == "auto" else _fixed_filter(filter_tf)
        ref = _migo_reference(*key, spec, u_limit, tau_f, fixed)
        gains = ref[0].gains
        out["migo"] = ref[0].to_dict()
        if fixed is not None:  # not the reference: that one designs its filter
            ref = None
    with warnings.catch_warnings():  # a first-order plant's placeholder pole is stiff
        warnings.simplefilter("ignore")
        dm = None if red is None else discretize_reduced(red, Ts).to_dict()
    out.update({"reduced": None if red is None else red.to_dict(), "discrete": dm,
                "weights": {"Q": None, "R": None}, "gains": gains.to_dict(),
                "controller": _controller_dict(gains, Ts)})
    return gains, ref


def _fixed_filter(value: float | str) -> float:
    if isinstance(value, (str, bool)) or not value >= 0:
        raise InputError("filter_tf", "must be 'auto' or a time constant >= 0 [s]", value)
    return float(value)
