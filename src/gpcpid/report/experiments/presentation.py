"""How the experiments show their results: colours, the roll and command panels, number
formatting, the sentences on designs, robustness and energy, the gains and robustness tables."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpcpid.gpc.autopilot import AutopilotDesign
from gpcpid.plant.roll import RollPlant
from gpcpid.report.claims import ResultTable
from gpcpid.report.experiments.controllers import Controller, actuator_limit
from gpcpid.report.figures import HLine, Panel, Series
from gpcpid.report.options import ReproduceOptions
from gpcpid.report.simulation import Run

__all__ = ["FAMILY", "GPC_COLOR", "REF_COLOR", "RM_COLOR", "ROBUSTNESS_KEYS", "T_LABEL",
           "ZN_COLOR", "command_panel", "design_words", "energy_words", "fmt", "gains_table",
           "integral_times", "record_robustness", "robustness_rows", "robustness_table",
           "robustness_words", "roll_panel", "stiffness"]

GPC_COLOR = "tab:blue"


ZN_COLOR = "tab:red"


REF_COLOR = "k"


RM_COLOR = "tab:gray"


FAMILY = {"-": "tab:green", "0": "tab:blue", "+": "tab:orange"}


T_LABEL = "time [s]"


def _limit_lines(plant: RollPlant, ch: str) -> list[HLine]:
    lim = actuator_limit(plant, ch)
    return [HLine(lim, f"{ch} limit ±{lim:g} deg"), HLine(-lim, f"{ch} limit ±{lim:g} deg")]


def _ref_series(run: Run) -> Series:
    return Series("reference", run.t, run["reference"], color=REF_COLOR, style="--", width=1.0)


def roll_panel(title: str, runs: list[tuple[str, Run, str | None]],
                ctls: list[Controller] | None = None, t_opt: float | None = None) -> Panel:
    """Roll angles of ``runs`` with the reference; the reference-model trajectory of each
    controller in ``ctls`` that has one (what its PIDs see), and the time-optimal bound
    ``t_opt`` as a vertical line."""
    r0 = runs[0][1]
    ser = [_ref_series(r0)]
    seen = set()
    for c in ctls or []:
        rm = c.reference_model
        if rm is None or rm in seen:
            continue
        seen.add(rm)
        raw = np.asarray(r0["reference"], dtype=float)
        Ts = float(r0.t[1] - r0.t[0]) if len(r0.t) > 1 else 0.01
        if isinstance(rm, tuple):  # with the feedforward: the nominal plant's response to it
            model, ff = rm
            seen_ref = ff.signals(model.trajectory(raw, Ts))[0]
            label = "reference model through the feedforward's plant model"
        else:
            seen_ref, label = rm.shape(raw, Ts), "reference model"
        ser.append(Series(f"{label} (what the GPC-PID sees)", r0.t, seen_ref,
                          color=RM_COLOR, style=":", width=1.0))
    ser += [Series(f"roll, {lab}", r.t, r["roll"], color=c) for lab, r, c in runs]
    pn = Panel(title, T_LABEL, "roll angle φ [deg]", ser)
    if t_opt is not None and math.isfinite(t_opt):
        pn.vlines.append((t_opt, f"time-optimal bound {t_opt:.3g} s"))
    return pn


def command_panel(title: str, plant: RollPlant, ch: str, runs: list[tuple[str, Run, str | None]]
                  ) -> Panel:
    """The commands of actuator ``ch`` in ``runs``, with its limits."""
    ser = [Series(f"u_{ch}, {lab}", r.t, r[f"u_{ch}"], color=c) for lab, r, c in runs]
    unit = "fin command [deg]" if ch == "fin" else "valve command θ [deg]"
    return Panel(title, T_LABEL, unit, ser, _limit_lines(plant, ch))


def stiffness(ctl: Controller, plant: RollPlant) -> float:
    """Proportional stiffness ``sum kp_i gain_i`` [1/s²] of a controller on ``plant``."""
    return float(sum(p.gains.kp * plant.effectiveness(ch) for ch, p in ctl.pids.items()))


def integral_times(ctl: Controller) -> str:
    """Integral times ``kp/ki`` of a controller's channels, as text."""
    parts = [f"{ch} {p.gains.kp / p.gains.ki:.3g} s" for ch, p in ctl.pids.items()
             if p.gains.ki]
    return ", ".join(parts) or "no integral action"


ROBUSTNESS_KEYS = ("ms", "mt", "gain_margin_db", "phase_margin_deg", "delay_margin_s",
                   "spectral_radius")


_ROB_LABEL = {"ms": "Ms (loop broken at the sensor)", "mt": "Mt",
              "gain_margin_db": "gain margin [dB]", "phase_margin_deg": "phase margin [deg]",
              "delay_margin_s": "delay margin [s]",
              "spectral_radius": "closed-loop spectral radius"}


def record_robustness(measured: dict[str, Any], rob: dict[str, Any], suffix: str = "") -> None:
    """Put the :data:`ROBUSTNESS_KEYS` of ``rob`` into ``measured`` (keys + ``suffix``)."""
    for k in ROBUSTNESS_KEYS:
        measured[f"{k}{suffix}"] = rob[k]


def robustness_rows(robs: list[dict[str, Any]], ctls: list[Controller]
                    ) -> list[tuple[Any, ...]]:
    """Rows ``(label, value per controller...)``: the robustness each one was compared at."""
    rows: list[tuple[Any, ...]] = [(_ROB_LABEL[k], *(r[k] for r in robs))
                                   for k in ROBUSTNESS_KEYS]
    rows.append(("reference model", *("on" if c.reference_model is not None else
                                      "off (raw reference)" for c in ctls)))
    return rows


def fmt(x: float, nd: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "inf" if x == math.inf else "n/a"
    return f"{x:.{nd}g}"


def _setting(c: Controller, ch: str) -> str:
    extra = c.info.get(ch, {})
    if "ku" in extra:
        return f"ZN point Ku={fmt(extra['ku'])}, Tu={fmt(extra['tu'])} s"
    d = c.design
    txt = f"R={fmt(extra.get('R', math.nan))}, b={fmt(extra.get('setpoint_weight', 1.0))}"
    if d is not None and d.integral not in ("separate",) and len(d.channels) == 2:
        txt += (", holds the shared integral (saturation overflow to the other)"
                if d.integral == ch else ", no integral of its own")
    return txt


def design_words(d: AutopilotDesign | None) -> str:
    """One sentence on how a GPC design was made."""
    if d is None:
        return ""
    tun = d.tuning
    if tun is not None and tun.weights == "auto":
        w = (f"automatic weights (largest integral gain with Ms <= {fmt(tun.ms_target)} on "
             f"the full-order loop; reached Ms {fmt(tun.ms)})")
    else:
        w = "manual weights (the previous defaults, the paper's literal loop)"
    alloc = ("" if len(d.channels) < 2 else
             f", {d.allocation} allocation, integral: {d.integral}")
    rm = ("no reference model" if d.reference_model is None else
          f"reference model (acceleration {fmt(d.reference_model.accel)} deg/s², smoothing "
          f"{fmt(d.reference_model.omega or math.nan)} rad/s)")
    return f"GPC-PID: p={d.p}, m={d.m}, {w}{alloc}, {rm}"


def gains_table(ctls: list[Controller], caption: str, plant: RollPlant | None = None
                ) -> ResultTable:
    """The gains and setting of every channel of ``ctls``, with each loop's Ms on ``plant``."""
    rows = []
    for c in ctls:
        rob = c.robustness(plant) if plant is not None else None
        for ch, p in c.pids.items():
            g = p.gains
            rows.append((c.name, ch, fmt(g.kp), fmt(g.ki), fmt(g.kd), _setting(c, ch),
                         "" if rob is None else fmt(rob["ms"])))
    return ResultTable(caption, ("controller", "channel", "kp", "ki [1/s]", "kd [s]", "setting",
                           "loop Ms"), tuple(rows))


def robustness_words(rob: dict[str, Any]) -> str:
    return (f"Ms {fmt(rob['ms'])}, Mt {fmt(rob['mt'])}, gain margin "
            f"{fmt(rob['gain_margin_db'])} dB, phase margin {fmt(rob['phase_margin_deg'])} "
            f"deg, delay margin {fmt(rob['delay_margin_s'])} s")


def robustness_table(caption: str, ctls: list[Controller], robs: list[dict[str, Any]]
                     ) -> ResultTable:
    """The robustness ``robs`` of ``ctls`` side by side."""
    return ResultTable(caption, ("quantity", *(c.name for c in ctls)),
                 tuple(tuple(fmt(x) if isinstance(x, float) else x for x in r)
                       for r in robustness_rows(robs, ctls)))


def energy_words(opt: ReproduceOptions) -> str:
    return {"integral": "∫u² dt of the saturated command over the run [deg²·s]",
            "mean": "∫u² dt / duration of the saturated command [deg²]",
            "sum": "Σu(k)² of the saturated command [deg²]",
            "integral_rad": "∫u² dt of the saturated command in rad [rad²·s]"}[opt.energy]
