"""``gpcpid tune``: a PID for any plant given as an expression in s (GPC, Ziegler-Nichols,
SIMC, AMIGO or MIGO)."""

from __future__ import annotations

from typing import Any

import click

from gpcpid.cli.options import JSON, TS, channel_table, emit, fmt, spec_kwargs, spec_options
from gpcpid.cli.root import guarded
from gpcpid.cli.validate import TUNE_FLAGS, check_tune, flag_errors, flag_names
from gpcpid.defaults import DEFAULT_HORIZONS, DEFAULT_MS, DEFAULT_U_LIMIT, PAPER_HORIZONS

# (the tuning rules compile numba code: imported inside the command, so that gpcpid --help
# stays fast)

__all__ = ["tune_cmd", "tune_table"]

#: the prediction horizons the automatic weight search tries
_SEARCHED_P = " and ".join(str(p) for p, _m in DEFAULT_HORIZONS)


def tune_table(d: dict[str, Any]) -> str:
    """The text table of ``gpcpid tune``."""
    pl = d["plant"]
    lines = [f"gpcpid tune: method={d['method']} Ts={d['Ts']}  plant num={pl['num']}"
             f" den={pl['den']} delay={pl['delay']} s"]
    if "ultimate" in d:
        lines.append(f"  ultimate  ku={fmt(d['ultimate']['ku'])} tu={fmt(d['ultimate']['tu'])} s")
    if d.get("reduced") is not None and d.get("discrete") is not None:
        lines += channel_table("controller", d)
    else:
        g = d["gains"]
        lines += ["[controller]", f"  gains     kp={fmt(g['kp'])} ki={fmt(g['ki'])}"
                  f" kd={fmt(g['kd'])} tf={fmt(g['tf'])}"]
    tu, mg = d.get("tuning"), d.get("margins", {})
    if tu:
        ratio = d.get("ki_ratio_migo")
        lines.append(f"  loop      {'stable' if mg.get('stable') else 'UNSTABLE'}"
                     f"  Ms={fmt(tu['ms'])} (target {fmt(tu['ms_target'])})"
                     f"  Mt={fmt(tu['mt'])}  weights={tu['weights']}")
        lines.append(f"  ki/ki_migo={fmt(ratio)} (MIGO ki={fmt(d.get('ki_migo'))} at "
                     f"Ms <= {fmt(d.get('ms_migo'))}, the same specification)")
    lines += _spec_lines(d)
    return "\n".join(lines)


def _spec_lines(d: dict[str, Any]) -> list[str]:
    """The specification, the measurement filter, the set-point design and the check."""
    out: list[str] = []
    spec, chk, sp = d.get("specification"), d.get("specification_check"), d.get("setpoint")
    if spec:
        out.append(f"  spec      Ms <= {fmt(spec['ms'])}  sensor noise {fmt(spec['sensor_noise'])}"
                   f"  noise cap {fmt(spec['noise_cap'])} x limit  margins {spec['margins']}"
                   f"  overshoot <= {fmt(spec['overshoot'])}")
    mf = d.get("measurement_filter")
    if mf:
        out.append(f"  filter    Tf={fmt(mf['tf'])} s  {mf['form']}")
    if sp:
        rf = sp.get("reference_filter")
        ref = "none" if rf is None else f"Tr={fmt(rf['tr'])} s ({rf['form']})"
        out.append(f"  setpoint  b={fmt(sp['setpoint_weight'])}  reference filter {ref}"
                   f"  overshoot {100.0 * sp['overshoot']:.3g} % (1-DOF "
                   f"{100.0 * sp['overshoot_1dof']:.3g} %)")
    if chk:
        (gm, pm) = (chk["margins"]["sensor"]["gain_db"], chk["margins"]["sensor"]["phase_deg"])
        bad = [k for k, v in chk["met"].items() if not v]
        out.append(f"  check     {'met' if chk['all_met'] else 'MISSED: ' + ', '.join(bad)}"
                   f"  noise rms {fmt(next(iter(chk['noise_rms'].values())))}"
                   f"  GM {fmt(gm)} dB  PM {fmt(pm)} deg (every crossover, sensor)")
    return out


@click.command("tune")
@click.option("--tf", "tf_expr", type=str, required=True,
              help='Plant as a rational function of s, e.g. "2*(s+0.5)/(s*(s+1)^2)".')
@click.option("--delay", type=float, default=0.0, show_default=True, help="Dead time [s].")
@TS
@click.option("--method", type=str, required=True, help="gpc, zn, simc, amigo or migo.")
@click.option("--ms", "ms", type=float, default=DEFAULT_MS, show_default=True,
              help="Maximum sensitivity target: the gpc design's (automatic weights), migo's, "
                   "and the ki_migo reference of every method.")
@click.option("--weights", type=str, default=None,
              help="gpc weights: auto (searched for --ms; the default) or manual (implied by "
                   "any weight flag).")
@click.option("--p", "p", type=int, default=None,
              help=f"Prediction horizon (gpc; default: searched among {_SEARCHED_P} with auto "
                   f"weights, {PAPER_HORIZONS[0]} with manual).")
@click.option("--m", "m", type=int, default=None, help="Control horizon (gpc), 1 <= m <= p.")
@click.option("--r", "r", type=float, default=None, help="Move weight R (gpc, manual).")
@click.option("--q-integral", "q_integral", type=float, default=None,
              help="Integral weight of the normalised Q (gpc, manual).")
@click.option("--kappa", "kappa", type=float, default=None,
              help="Error weight of the normalised Q (gpc, manual).")
@click.option("--q-scale", "q_scale", type=str, default=None,
              help="normalized or absolute Q (gpc, manual).")
@click.option("--reduction", "reduction", type=str, default=None,
              help="Order reduction for gpc and simc: dominant (default), half_rule or "
                   "frequency (needed for right-half-plane poles).")
@click.option("--kind", type=str, default=None,
              help="Table row: p, pi or pid for zn; pi or pid for amigo (default pid).")
@click.option("--tau-c", "tau_c", type=float, default=None,
              help="SIMC closed-loop time constant [s] (default: the effective delay).")
@click.option("--u-limit", "u_limit", type=float, default=DEFAULT_U_LIMIT, show_default=True,
              help="The command's range: the scale of --noise-cap.")
@spec_options
@JSON
@guarded
@flag_errors(TUNE_FLAGS)
def tune_cmd(tf_expr: str, delay: float, ts: float, method: str, ms: float,
             weights: str | None, p: int | None, m: int | None, r: float | None,
             q_integral: float | None, kappa: float | None, q_scale: str | None,
             reduction: str | None, kind: str | None, tau_c: float | None,
             u_limit: float, as_json: bool, sensor_noise: float | None = None,
             noise_cap: float | None = None, margins: str | None = None,
             overshoot: str | None = None, filter_tf: str | None = None) -> None:
    """Tune a PID for any plant given as an expression in s.

    The specification: for tune --sensor-noise is 0 and --margins none unless given (the
    vehicle's defaults do not apply); --overshoot caps the set-point overshoot, met by a
    set-point weight or a reference filter (every method but zn).
    """
    from gpcpid.tuning.tune import tune

    check_tune(click.get_current_context(), tf_expr, method, delay, ts)
    with flag_names({"ms": "--ms", "weights": "--weights", "q_integral": "--q-integral",
                     "kappa": "--kappa", "q_scale": "--q-scale", "reduction": "--reduction",
                     "R": "--r", "p": "--p", "m": "--m", "kind": "--kind",
                     "tau_c": "--tau-c", "u_limit": "--u-limit",
                     "sensor_noise": "--sensor-noise", "noise_cap": "--noise-cap",
                     "margins": "--margins", "overshoot": "--overshoot",
                     "filter_tf": "--filter-tf"}):
        spec = spec_kwargs(sensor_noise, noise_cap, margins, overshoot, filter_tf)
        res = tune(tf_expr, delay=delay, Ts=ts, method=method, ms=ms, weights=weights, p=p,
                   m=m, R=r, q_integral=q_integral, kappa=kappa, q_scale=q_scale,
                   reduction=reduction, kind=kind, tau_c=tau_c, u_limit=u_limit, **spec)
    emit(res, as_json, tune_table)
