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
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

from gpcpid.analysis.disk_margins import disk_margin_from_function
from gpcpid.analysis.freqresp import LoopResponse
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.margins import loop_margins
from gpcpid.control.pid import PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_MS, DEFAULT_TAU_F, DEFAULT_TS
from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.gpc.channel import design_siso, discretize_reduced
from gpcpid.gpc.spec import check_ms
from gpcpid.lti.expr import parse_tf
from gpcpid.lti.reduction import REDUCTION_METHODS, reduce
from gpcpid.tuning.amigo import amigo_gains
from gpcpid.tuning.migo import migo_gains
from gpcpid.tuning.simc import simc_reduced
from gpcpid.tuning.ziegler_nichols import zn_gains

__all__ = ["TUNE_METHODS", "tune"]

TUNE_METHODS = ("gpc", "zn", "simc", "amigo", "migo")

#: which method reads which optional argument (anything else given is refused)
_OWNERS: dict[str, tuple[str, ...]] = {
    "p": ("gpc",), "m": ("gpc",), "R": ("gpc",), "weights": ("gpc",),
    "q_integral": ("gpc",), "kappa": ("gpc",), "q_scale": ("gpc",),
    "kind": ("zn", "amigo"), "tau_c": ("simc",), "reduction": ("gpc", "simc"),
}


def _controller_dict(g: PidGains, Ts: float) -> dict[str, Any]:
    (nr, dr), (ny, dy) = pid_tf_coefficients(g, Ts)
    return {"Ts": Ts, "r_to_u": {"num": list(map(float, nr)), "den": list(map(float, dr))},
            "y_to_u": {"num": list(map(float, ny)), "den": list(map(float, dy))}}


@functools.lru_cache(maxsize=64)
def _migo_reference(num: tuple[float, ...], den: tuple[float, ...], delay: float, Ts: float,
                    ms: float, tf: float) -> Any:
    """MIGO for one plant and target (deterministic, so cached: comparing the methods on
    one plant computes it once)."""
    return migo_gains(list(num), list(den), delay, Ts=Ts, ms=ms, tf=tf)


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
         tau_f: float = DEFAULT_TAU_F, migo_reference: bool = True) -> dict[str, Any]:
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
        Compute ``ki_migo`` (MIGO at ``ms``; about half a second); ``False`` reports ``None``.

    Returns
    -------
    dict
        What ``gpcpid tune --json`` prints: ``method``, ``Ts``, ``plant`` (``num``, ``den``,
        ``delay``), the channel keys ``reduced``, ``discrete``, ``weights``, ``gains``,
        ``controller``, ``margins`` (with the closed loop's ``stable`` verdict), ``tuning``
        (``weights``, ``ms_target``, ``ms``, ``mt``, ``ki``), ``ki_migo``,
        ``ki_ratio_migo``, ``ms_migo``; per method ``p``/``m`` (gpc), ``ultimate`` (zn),
        ``simc``, ``amigo``, ``migo``.
    """
    import control  # heavy: python-control, for the exact margins and ZN's plant object

    if method not in TUNE_METHODS:
        raise InputError("method", f"must be one of {list(TUNE_METHODS)}", method)
    _refuse_foreign(method, {"p": p, "m": m, "R": R, "weights": weights,
                             "q_integral": q_integral, "kappa": kappa, "q_scale": q_scale,
                             "kind": kind, "tau_c": tau_c, "reduction": reduction})
    delay = check_nonneg("delay", delay)
    Ts = check_positive("Ts", Ts)
    ms = check_ms(ms)
    red_method = "dominant" if reduction is None else reduction
    if red_method not in REDUCTION_METHODS:
        raise InputError("reduction", f"must be one of {list(REDUCTION_METHODS)}", reduction)
    num, den = parse_tf(expr, field="tf")
    out: dict[str, Any] = {"method": method, "Ts": Ts,
                           "plant": {"num": list(map(float, num)), "den": list(map(float, den)),
                                     "delay": delay}}
    model = LoopModel.from_siso(num, den, delay, Ts)
    ref = None  # MIGO at ms, computed once
    ms_target: float | None = None
    wmode = method
    if method == "gpc":
        gains, wmode, ms_target, gpc_tuning = _tune_gpc(
            out, num, den, delay, Ts=Ts, p=p, m=m, R=R, weights=weights, ms=ms,
            q_integral=q_integral, kappa=kappa, q_scale=q_scale, red_method=red_method,
            tau_f=tau_f)
    else:
        gpc_tuning = None
        gains, ref = _tune_rule(out, method, num, den, delay, Ts=Ts, ms=ms, kind=kind,
                                tau_c=tau_c, red_method=red_method, tau_f=tau_f)
        if method == "migo":
            ms_target = ms
    (_, _), (ny, dy) = pid_tf_coefficients(gains, Ts)
    with warnings.catch_warnings():  # scipy's tf2ss rounding notice on the round trip
        warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")
        mg = loop_margins(control.tf(ny, dy, Ts), control.tf(num, den), delay, Ts)
    out["margins"] = mg.to_dict()
    out["margins"]["disk"] = disk_margin_from_function(  # skew 0, same exact-delay loop
        LoopResponse.from_coeffs((ny, dy), (num, den), delay, Ts), Ts, stable=mg.stable).to_dict()
    ev = model.evaluate([(ny, dy)], refine=True)
    tuning = {"weights": wmode, "ms_target": ms_target, "ms": float(ev.ms),
              "mt": float(ev.mt), "ki": float(gains.ki)}
    if gpc_tuning is not None:  # the search's own record (rho, q_integral, q_rate, p, m, ...)
        tuning = {**gpc_tuning, **tuning}
    out["tuning"] = tuning
    if ref is None and migo_reference:
        try:
            ref = _migo_reference(tuple(map(float, num)), tuple(map(float, den)), delay, Ts,
                                  ms, tau_f)
        except InputError:
            ref = None
    out["ms_migo"] = ms
    out["ki_migo"] = None if ref is None else float(ref.gains.ki)
    out["ki_ratio_migo"] = (None if ref is None or not ref.gains.ki > 0
                            else float(gains.ki) / float(ref.gains.ki))
    return out


def _tune_gpc(out: dict[str, Any], num: Any, den: Any, delay: float, *, Ts: float,
              p: int | None, m: int | None, R: float | None, weights: str | None, ms: float,
              q_integral: float | None, kappa: float | None, q_scale: str | None,
              red_method: str, tau_f: float
              ) -> tuple[PidGains, str, float | None, dict[str, Any]]:
    """The GPC-based PID (:func:`design_siso`): its channel keys into ``out``; returns
    ``(gains, weight mode, Ms target, the search's tuning record)``."""
    if q_scale is not None:  # a weight flag: implies manual weights, as in design_siso
        if q_scale not in ("normalized", "absolute"):
            raise InputError("q_scale", "must be 'normalized' or 'absolute'", q_scale)
        if weights == "auto":
            raise InputError("weights", "'auto' chooses the weights itself; q_scale "
                             "needs weights='manual'")
        weights = "manual" if weights is None else weights
    wkw = {k: v for k, v in {"R": R, "q_integral": q_integral, "kappa": kappa,
                             "q_scale": q_scale}.items() if v is not None}
    cd = design_siso(num, den, delay, Ts=Ts, p=p, m=m, weights=weights, ms=ms,
                     reduction=red_method, tau_f=tau_f, **wkw)
    ch = cd.to_dict()
    ch.pop("reduction_method", None)
    out.update(ch)
    out["p"], out["m"] = cd.p, cd.m
    out["reduction"] = red_method
    assert cd.tuning is not None
    return cd.gains, cd.tuning.weights, cd.tuning.ms_target, cd.tuning.to_dict()


def _tune_rule(out: dict[str, Any], method: str, num: Any, den: Any, delay: float, *,
               Ts: float, ms: float, kind: str | None, tau_c: float | None, red_method: str,
               tau_f: float) -> tuple[PidGains, Any]:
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
        ad = amigo_gains(num, den, delay, kind="pid" if kind is None else kind, tf=tau_f)
        gains = ad.gains
        out["amigo"] = {"model": ad.model.to_dict(), "kind": ad.kind, "kc": ad.kc,
                        "ti": ad.ti, "td": ad.td}
    else:
        ref = _migo_reference(tuple(map(float, num)), tuple(map(float, den)), delay, Ts,
                              ms, tau_f)
        gains = ref.gains
        out["migo"] = ref.to_dict()
    with warnings.catch_warnings():  # a first-order plant's placeholder pole is stiff
        warnings.simplefilter("ignore")
        dm = None if red is None else discretize_reduced(red, Ts).to_dict()
    out.update({"reduced": None if red is None else red.to_dict(), "discrete": dm,
                "weights": {"Q": None, "R": None}, "gains": gains.to_dict(),
                "controller": _controller_dict(gains, Ts)})
    return gains, ref
