"""The C of the model-following feedforward (:mod:`gpcpid.control.feedforward`) and its Python
reference: the reference model's velocity and acceleration, the feedforward commands, the
nominal plant model and the filter on its reading, per sample (templates ``feedforward*``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gpcpid.control.feedforward import Feedforward, model_output
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.errors import InputError
from gpcpid.export.literals import c_real
from gpcpid.export.replay import filtered_measurement
from gpcpid.export.templates import render, template

__all__ = ["check_feedforward", "feedforward_lines", "feedforward_parts", "feedforward_record",
           "feedforward_signals"]

_STATES = ("roll, roll rate, fin deflection and rate, thruster force and rate, sensor "
           "reading, then the input delays' shift registers (gpcpid.lti.zoh.delayed_ss_mimo)")


def check_feedforward(ff: Any, reference_model: Any, Ts: float, filter_tf: float) -> None:
    """The feedforward is exported only as the simulator runs it: with the design's reference
    model without smoothing, at the loop's sample time and measurement filter."""
    if not isinstance(ff, Feedforward):
        raise InputError("feedforward", "must be a Feedforward or None", type(ff).__name__)
    if not isinstance(reference_model, ReferenceModel) or reference_model.omega is not None:
        raise InputError("feedforward", "needs the design's reference model, without "
                         "smoothing (omega None)", None)
    if ff.Ts != Ts:
        raise InputError("feedforward.Ts", "must be the controllers' sample time", ff.Ts)
    if ff.filter_tf != filter_tf:
        raise InputError("feedforward.filter_tf", "must be the loop's measurement filter "
                         f"(Tf = {filter_tf!r})", ff.filter_tf)


def feedforward_record(ff: Feedforward) -> dict[str, Any]:
    """The canonical record (everything the C runs)."""
    return {"kind": "model-following", "shares": [float(v) for v in ff.shares],
            "damping": float(ff.damping), "filter_tf": float(ff.filter_tf),
            "Ad": [[float(v) for v in row] for row in ff.Ad],
            "Bd": [[float(v) for v in row] for row in ff.Bd],
            "Cd": [float(v) for v in ff.Cd[0]], "rest": [float(v) for v in ff.rest]}


def _vector(name: str, v: np.ndarray) -> str:
    return (f"static const gpcpid_real {name}[GPCPID_FF_N] = {{\n    "
            + ", ".join(c_real(x) for x in v) + "\n};")


def _matrix(name: str, m: np.ndarray, cols: str) -> str:
    rows = []
    for row in m:
        vals = [c_real(x) for x in row]
        lines, cur = [], "    {"
        for i, x in enumerate(vals):
            piece = x + ("," if i < len(vals) - 1 else "}")
            if len(cur) + len(piece) + 1 > 96:
                lines.append(cur.rstrip())
                cur = "     "
            cur += piece + " "
        lines.append(cur.rstrip())
        rows.append("\n".join(lines))
    return (f"static const gpcpid_real {name}[GPCPID_FF_N][{cols}] = {{\n"
            + ",\n".join(rows) + "\n};")


def feedforward_parts(ff: Feedforward | None, filtered: bool) -> dict[str, str]:
    """The template values of the feedforward (all empty without one: the C of before it
    existed); ``filtered``: the loop has a measurement filter (then ``r_seen = F(y_m)``)."""
    keys = ("feedforward_macro", "feedforward_state", "feedforward", "feedforward_start")
    if ff is None:
        return dict.fromkeys(keys, "")
    n = ff.Ad.shape[0]
    text = render(
        "feedforward.c", r_seen_text="F(y_m)" if filtered else "y_m (no measurement filter)",
        damping=c_real(ff.damping), share_fin=c_real(ff.shares[0]),
        share_thruster=c_real(ff.shares[1]), states=_STATES,
        model_a=_matrix("ffm_a", ff.Ad, "GPCPID_FF_N"), model_b=_matrix("ffm_b", ff.Bd, "2"),
        model_c=_vector("ffm_c", ff.Cd[0]), model_rest=_vector("ffm_rest", ff.rest),
        model_filter="\n" + template("feedforward_filter.c") if filtered else "",
        model_filter_start=template("feedforward_filter_start.c") if filtered else "",
        r_seen="model_filter(s, ym)" if filtered else "ym")
    state = template("feedforward_state.h")
    if filtered:
        state += template("feedforward_filter_state.h")
    return {"feedforward_macro": render("feedforward_macro.h", n=str(n)),
            "feedforward_state": state, "feedforward": "\n\n" + text,
            "feedforward_start": template("feedforward_start.c")}


def feedforward_lines(rec: Mapping[str, Any], accel: float) -> list[str]:
    """The header comment's paragraph on the feedforward."""
    sh = rec["shares"]
    return ["Feedforward (gpcpid.control.feedforward, model-following): per sample the "
            f"reference model (accel = {accel!r} deg/s^2, no smoothing) gives the trajectory's "
            "velocity vel = x2(k) and acceleration acc = (x2(k+1) - x2(k))/Ts; the commands "
            f"u_ff = (acc + {rec['damping']!r} vel) * share (fin {sh[0]!r}, thruster {sh[1]!r}) "
            "are added to the PIDs' commands before the limits; the nominal plant model "
            f"({len(rec['rest'])} states, exact ZOH, literal matrices) driven by u_ff gives "
            "y_m, and the PIDs see r_seen = "
            + ("F(y_m) (the measurement filter on its own state)"
               if rec["filter_tf"] > 0 else "y_m")
            + " instead of r_c; the model starts at rest at the sensor reading y0.", ""]


def feedforward_signals(ff: Feedforward, reference_model: ReferenceModel, r: np.ndarray,
                        Ts: float, y0: float) -> tuple[np.ndarray, np.ndarray]:
    """``(r_seen, u_ff)`` along the raw reference ``r`` as the C computes them (strict IEEE:
    the trajectory and the model as :mod:`gpcpid.control.feedforward`, the filter step of
    :func:`gpcpid.export.replay.filtered_measurement`, the C's filter step)."""
    traj = reference_model.trajectory(np.asarray(r, dtype=float), Ts, y0)
    uff = np.ascontiguousarray(ff.commands(traj))
    ym = model_output(ff.Ad, ff.Bd, np.ascontiguousarray(ff.Cd[0]),
                      np.ascontiguousarray(ff.rest * y0), uff)
    return filtered_measurement(ff.filter_tf, Ts, ym, y0), uff
