"""The paper's experiments E1-E8 (section 4; ``../shared/paper/READING.md`` section 3).

Each experiment builds its controllers with the library (GPC-PID: :func:`gpcpid.gpc.channel.
design_autopilot` with its defaults, i.e. automatic weights from an ``Ms`` target, joint
allocation, shared integral on the fin and the reference model; ``weights="manual"`` gives the
previous default weights in the paper's literal loop. ZN-PID: :func:`gpcpid.tuning.
ziegler_nichols.zn_gains` on each actuator channel's exact full-order frequency response with its
delay), runs its cases through the simulator in one batch, measures, and returns an
:class:`ExperimentResult`: the claim (paper numbers beside ours under the same keys, whether it
holds and why), figures and tables. Every controller compared is shown with its ``Ms``, ``Mt``
and margins on the same full-order sampled-data loop (:class:`gpcpid.gpc.search.LoopModel`,
:func:`gpcpid.analysis.margins.loop_margins_multi`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from gpcpid.control.pid import DiscretePid, PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_R
from gpcpid.gpc.channel import AutopilotDesign, design_autopilot
from gpcpid.plant.roll import RollPlant, condition
from gpcpid.report.claims import Claim, ExperimentResult, NotApplicable, Table
from gpcpid.report.figures import Figure, HLine, Panel, Series
from gpcpid.report.metrics import (
    energies,
    error_variance,
    saturation_fraction,
    step_metrics,
    window_iae,
)
from gpcpid.report.options import ReproduceOptions
from gpcpid.report.simulation import Case, Run, run_cases
from gpcpid.sim.metrics import MetricOptions
from gpcpid.sim.signals import Disturbances, Step
from gpcpid.tuning.ziegler_nichols import zn_gains

__all__ = ["EXPERIMENTS", "FIGURES", "Controller", "figure_names", "gpc_controller",
           "robustness", "zn_controller"]

GPC_COLOR = "tab:blue"
ZN_COLOR = "tab:red"
REF_COLOR = "k"
RM_COLOR = "tab:gray"
FAMILY = {"-": "tab:green", "0": "tab:blue", "+": "tab:orange"}
T_LABEL = "time [s]"


# ---------------------------------------------------------------------------------------
# controllers


@dataclass(frozen=True)
class Controller:
    """A named set of per-channel discrete PIDs plus what the report says about it.

    ``tfs`` are the feedback parts ``Cy`` (num, den) of each channel's linear controller (the
    loop analysed), ``reference_model`` what the controllers see instead of the raw reference
    (None: the raw reference), ``design`` the GPC design behind it (None for ZN)."""

    name: str
    pids: dict[str, DiscretePid]
    info: dict[str, Any]
    tfs: tuple[tuple[str, tuple[tuple[float, ...], tuple[float, ...]]], ...] = ()
    reference_model: Any = None
    design: AutopilotDesign | None = None

    def linear_radius(self, plant: RollPlant) -> float:
        """Spectral radius of the linear (unsaturated) sampled-data loop on ``plant``."""
        return float(self.robustness(plant)["spectral_radius"])

    def robustness(self, plant: RollPlant) -> dict[str, Any]:
        """``Ms``, ``Mt``, stability and margins of this controller's linear loop on ``plant``
        (:func:`robustness`)."""
        return robustness(plant, self.tfs, next(iter(self.pids.values())).Ts)


def _tfs(pairs: dict[str, tuple[np.ndarray, np.ndarray]]
         ) -> tuple[tuple[str, tuple[tuple[float, ...], tuple[float, ...]]], ...]:
    return tuple((ch, (tuple(float(x) for x in n), tuple(float(x) for x in d)))
                 for ch, (n, d) in pairs.items())


@lru_cache(maxsize=64)
def _loop_model(plant: RollPlant, channels: tuple[str, ...], Ts: float) -> Any:
    from gpcpid.gpc.search import LoopModel

    return LoopModel.from_roll(plant, list(channels), Ts)


@lru_cache(maxsize=512)
def robustness(plant: RollPlant, tfs: tuple[tuple[str, tuple[tuple[float, ...],
                                                             tuple[float, ...]]], ...],
               Ts: float) -> dict[str, Any]:
    """Robustness of the linear loop ``u_i = -Cy_i y`` on the FULL-order ``plant`` with its
    exact delays, broken at the sensor (:class:`gpcpid.gpc.search.LoopModel`, the model
    the automatic weights are searched on): ``ms``, ``mt`` (refined peaks of ``|S|``,
    ``|T|``), ``stable`` and ``spectral_radius`` (closed-loop eigenvalues),
    ``gain_margin_db``, ``phase_margin_deg``, ``delay_margin_s``
    (:func:`gpcpid.analysis.margins.margins_from_function` on the same loop response, crossings
    refined
    on the exact response; ``nan`` on an unstable loop). GPC-PID and ZN-PID are measured by
    the same functions."""
    from gpcpid.analysis.margins import margins_from_function

    chans = tuple(ch for ch, _ in tfs)
    cy = [(np.array(n), np.array(d)) for _, (n, d) in tfs]
    model = _loop_model(plant, chans, float(Ts))
    ev = model.evaluate(cy, refine=True)
    stable = bool(ev.stable)
    mg = margins_from_function(lambda w: model.loop_response(cy, w), Ts,
                               stable=stable).to_dict()

    def num(x: Any) -> float:
        return math.nan if x is None else float(x)

    return {"ms": float(ev.ms) if stable else math.inf, "mt": float(ev.mt) if stable
            else math.inf, "stable": stable, "spectral_radius": float(ev.rho),
            "gain_margin_db": num(mg.get("gain_db")), "phase_margin_deg": num(mg.get("phase_deg")),
            "delay_margin_s": num(mg.get("delay_s"))}


def _limits(plant: RollPlant, ch: str) -> float:
    return float(plant.actuator(ch).limit)


_ACTS = {("fin",): "fin", ("thruster",): "thruster", ("fin", "thruster"): "both"}


@lru_cache(maxsize=128)
def _design(plant: RollPlant, channels: tuple[str, ...], p: int, m: int, Ts: float,
            weights: str, allocation: str | None, ms: float, R_fin: float | None,
            R_thruster: float | None, q_integral: float, kappa: float,
            move_weights: tuple[float, float] | None = None) -> AutopilotDesign:
    kw: dict[str, Any] = {"p": p, "m": m, "Ts": Ts, "allocation": allocation}
    if weights == "manual":
        Rd = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        kw.update(weights="manual", q_integral=q_integral, kappa=kappa,
                  R_fin=Rd["fin"] if R_fin is None else R_fin,
                  R_thruster=Rd["thruster"] if R_thruster is None else R_thruster)
    else:
        kw.update(weights="auto", ms=ms, move_weights=move_weights)
    return design_autopilot(plant, _ACTS[channels], **kw)


def design_for(plant: RollPlant, opt: ReproduceOptions, channels: tuple[str, ...], *, p: int,
               m: int, R: dict[str, float] | None = None,
               move_weights: tuple[float, float] | None = None) -> AutopilotDesign:
    """The library's design under ``opt`` (``R`` only with manual weights, ``move_weights``
    only with automatic ones; cached)."""
    R = R or {}
    alloc = opt.allocation if len(channels) == 2 else None
    mw = None if move_weights in (None, (1.0, 1.0)) else tuple(float(w) for w in move_weights)
    return _design(plant, tuple(channels), int(p), int(m), float(opt.Ts), opt.weights, alloc,
                   float(opt.ms), R.get("fin"), R.get("thruster"), float(opt.q_integral),
                   float(opt.kappa), mw)


def controller_from_design(d: AutopilotDesign, opt: ReproduceOptions, name: str = "GPC-PID"
                           ) -> Controller:
    """A :class:`Controller` running design ``d``: its PIDs saturated at the actuator limits
    with ``opt.anti_windup``, its reference model."""
    pids = {ch: cd.pid(u_min=-_limits(d.plant, ch), u_max=_limits(d.plant, ch),
                       anti_windup=opt.anti_windup) for ch, cd in d.channels.items()}
    tun = d.tuning
    info: dict[str, Any] = {"p": d.p, "m": d.m, "allocation": d.allocation,
                            "integral": d.integral,
                            "weights": None if tun is None else tun.weights}
    for ch, cd in d.channels.items():
        info[ch] = {"R": cd.R, "setpoint_weight": cd.setpoint_weight,
                    "overflow": cd.overflow, **cd.gains.to_dict()}
    return Controller(name, pids, info, _tfs(d.controllers()), d.reference_model, d)


def gpc_controller(plant: RollPlant, opt: ReproduceOptions, channels: tuple[str, ...], *,
                   p: int, m: int, R: dict[str, float] | None = None,
                   move_weights: tuple[float, float] | None = None) -> Controller:
    """The library's GPC-based PID (:func:`design_for`) saturated at the actuator limits with
    ``opt.anti_windup``."""
    return controller_from_design(design_for(plant, opt, channels, p=p, m=m, R=R,
                                             move_weights=move_weights), opt)


def zn_controller(plant: RollPlant, opt: ReproduceOptions, reference_model: Any = None
                  ) -> Controller:
    """Ziegler–Nichols ultimate-gain PID per ``opt.zn_mode`` (see :class:`ReproduceOptions`);
    ``reference_model`` is what its PIDs see (None: the raw reference, the textbook loop)."""
    chans = ("fin",) if opt.zn_mode == "fin" else ("fin", "thruster")
    scale = 0.5 if opt.zn_mode == "split" else 1.0
    pids, info, tfs = {}, {}, {}
    for ch in chans:
        G, L = plant.channel(ch)
        z = zn_gains(G, L, opt.zn_kind, tf=0.01, field=f"{ch} channel")
        g = PidGains(kp=z.gains.kp * scale, ki=z.gains.ki * scale, kd=z.gains.kd * scale,
                     tf=z.gains.tf)
        lim = _limits(plant, ch)
        pids[ch] = DiscretePid(g, opt.Ts, u_min=-lim, u_max=lim, anti_windup=opt.anti_windup)
        tfs[ch] = pid_tf_coefficients(g, opt.Ts, derivative_on=pids[ch].derivative_on,
                                      post=pids[ch].post)[1]
        info[ch] = {"ku": z.ultimate.ku, "tu": z.ultimate.tu, **g.to_dict()}
    name = "ZN-PID" if reference_model is None else "ZN-PID + reference model"
    return Controller(name, pids, {"mode": opt.zn_mode, "kind": opt.zn_kind, **info},
                      _tfs(tfs), reference_model)


# ---------------------------------------------------------------------------------------
# signals


def _disturbances(opt: ReproduceOptions) -> Disturbances:
    td = opt.at(opt.disturbance_time)
    return Disturbances(fin=opt.disturbance_fin, fin_start=td, thruster=opt.disturbance_thruster,
                        thruster_start=td)


def _case(plant: RollPlant, ctl: Controller, opt: ReproduceOptions, *, dist: bool = False,
          noise: bool = False, label: str = "") -> Case:
    return Case(plant=plant, controllers=ctl.pids,
                reference=Step(opt.reference_deg, opt.at(opt.reference_time)),
                disturbances=_disturbances(opt) if dist else Disturbances(),
                noise_var=opt.noise_variance if noise else 0.0,
                seed=opt.noise_seed, label=label or ctl.name,
                reference_model=ctl.reference_model)


def metric_options(opt: ReproduceOptions) -> MetricOptions:
    """The simulator's metric windows for these options: settling band, steady-state window
    (last 5 % of the run), variance window (from ``variance_from`` to the end)."""
    return MetricOptions(settling_band=opt.settle_band, steady_window=0.05 * opt.duration,
                         variance_window=(opt.at(opt.variance_from), None))


def _run(cases: list[Case], opt: ReproduceOptions) -> list[Run]:
    return run_cases(cases, opt.duration, metric_options(opt))


def _limit_lines(plant: RollPlant, ch: str) -> list[HLine]:
    lim = _limits(plant, ch)
    return [HLine(lim, f"{ch} limit ±{lim:g} deg"), HLine(-lim, f"{ch} limit ±{lim:g} deg")]


def _ref_series(run: Run) -> Series:
    return Series("reference", run.t, run["reference"], color=REF_COLOR, style="--", width=1.0)


def _roll_panel(title: str, runs: list[tuple[str, Run, str | None]],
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
        ser.append(Series("reference model (what the GPC-PID sees)", r0.t,
                          rm.shape(np.asarray(r0["reference"], dtype=float),
                                   float(r0.t[1] - r0.t[0]) if len(r0.t) > 1 else 0.01),
                          color=RM_COLOR, style=":", width=1.0))
    ser += [Series(f"roll, {lab}", r.t, r["roll"], color=c) for lab, r, c in runs]
    pn = Panel(title, T_LABEL, "roll angle φ [deg]", ser)
    if t_opt is not None and math.isfinite(t_opt):
        pn.vlines.append((t_opt, f"time-optimal bound {t_opt:.3g} s"))
    return pn


def _t_opt(plant: RollPlant, channels: tuple[str, ...], opt: ReproduceOptions) -> float:
    """Minimum time to move the roll by the step and stop, actuators at their limits
    (:func:`gpcpid.analysis.time_optimal.time_optimal`); ``nan`` where it does not exist."""
    from gpcpid.analysis.time_optimal import time_optimal
    from gpcpid.errors import InputError

    try:
        return float(time_optimal(plant, abs(opt.reference_deg), tuple(channels)).time_s)
    except InputError:
        return math.nan


def _cmd_panel(title: str, plant: RollPlant, ch: str, runs: list[tuple[str, Run, str | None]]
               ) -> Panel:
    ser = [Series(f"u_{ch}, {lab}", r.t, r[f"u_{ch}"], color=c) for lab, r, c in runs]
    unit = "fin command [deg]" if ch == "fin" else "valve command θ [deg]"
    return Panel(title, T_LABEL, unit, ser, _limit_lines(plant, ch))


def _stiff(ctl: Controller, plant: RollPlant) -> float:
    """Proportional stiffness ``sum kp_i gain_i`` [1/s²] of a controller on ``plant``."""
    return float(sum(p.gains.kp * plant.effectiveness(ch) for ch, p in ctl.pids.items()))


def _ti(ctl: Controller) -> str:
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


def _rob_measured(measured: dict[str, Any], rob: dict[str, Any], suffix: str = "") -> None:
    for k in ROBUSTNESS_KEYS:
        measured[f"{k}{suffix}"] = rob[k]


def _rob_rows(robs: list[dict[str, Any]], ctls: list[Controller]) -> list[tuple[Any, ...]]:
    """Rows ``(label, value per controller...)``: the robustness each one was compared at."""
    rows: list[tuple[Any, ...]] = [(_ROB_LABEL[k], *(r[k] for r in robs))
                                   for k in ROBUSTNESS_KEYS]
    rows.append(("reference model", *("on" if c.reference_model is not None else
                                      "off (raw reference)" for c in ctls)))
    return rows


def _holds_text(h: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "cannot be checked"}[h]


def _fmt(x: float, nd: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "inf" if x == math.inf else "n/a"
    return f"{x:.{nd}g}"


def _setting(c: Controller, ch: str) -> str:
    extra = c.info.get(ch, {})
    if "ku" in extra:
        return f"ZN point Ku={_fmt(extra['ku'])}, Tu={_fmt(extra['tu'])} s"
    d = c.design
    txt = f"R={_fmt(extra.get('R', math.nan))}, b={_fmt(extra.get('setpoint_weight', 1.0))}"
    if d is not None and d.integral not in ("separate",) and len(d.channels) == 2:
        txt += (", holds the shared integral (saturation overflow to the other)"
                if d.integral == ch else ", no integral of its own")
    return txt


def _design_words(d: AutopilotDesign | None) -> str:
    """One sentence on how a GPC design was made."""
    if d is None:
        return ""
    tun = d.tuning
    if tun is not None and tun.weights == "auto":
        w = (f"automatic weights (largest integral gain with Ms <= {_fmt(tun.ms_target)} on "
             f"the full-order loop; reached Ms {_fmt(tun.ms)})")
    else:
        w = "manual weights (the previous defaults, the paper's literal loop)"
    alloc = ("" if len(d.channels) < 2 else
             f", {d.allocation} allocation, integral: {d.integral}")
    rm = ("no reference model" if d.reference_model is None else
          f"reference model (acceleration {_fmt(d.reference_model.accel)} deg/s², smoothing "
          f"{_fmt(d.reference_model.omega or math.nan)} rad/s)")
    return f"GPC-PID: p={d.p}, m={d.m}, {w}{alloc}, {rm}"


def _gains_table(ctls: list[Controller], caption: str, plant: RollPlant | None = None
                 ) -> Table:
    rows = []
    for c in ctls:
        rob = c.robustness(plant) if plant is not None else None
        for ch, p in c.pids.items():
            g = p.gains
            rows.append((c.name, ch, _fmt(g.kp), _fmt(g.ki), _fmt(g.kd), _setting(c, ch),
                         "" if rob is None else _fmt(rob["ms"])))
    return Table(caption, ("controller", "channel", "kp", "ki [1/s]", "kd [s]", "setting",
                           "loop Ms"), tuple(rows))



# ---------------------------------------------------------------------------------------
# E1, E2

_CREEP = ("Why it creeps: while the command saturates (kp·e is many times the limit) the "
          "back-calculation anti-windup drives the PID's integral state far negative, and the "
          "design's weak integral gain (Ti = kp/ki = {ti}) takes minutes to bring it back; "
          "with ki = 0 the offset would stay.")


def _rob_words(rob: dict[str, Any]) -> str:
    return (f"Ms {_fmt(rob['ms'])}, Mt {_fmt(rob['mt'])}, gain margin "
            f"{_fmt(rob['gain_margin_db'])} dB, phase margin {_fmt(rob['phase_margin_deg'])} "
            f"deg, delay margin {_fmt(rob['delay_margin_s'])} s")


def _robustness_table(caption: str, ctls: list[Controller], robs: list[dict[str, Any]]
                      ) -> Table:
    return Table(caption, ("quantity", *(c.name for c in ctls)),
                 tuple(tuple(_fmt(x) if isinstance(x, float) else x for x in r)
                       for r in _rob_rows(robs, ctls)))


def _e1(opt: ReproduceOptions) -> ExperimentResult:
    plant = condition("high")
    ctl = gpc_controller(plant, opt, ("fin",), p=opt.p, m=opt.m)
    (run,) = _run([_case(plant, ctl, opt)], opt)
    sm = step_metrics(run, opt)
    rob = ctl.robustness(plant)
    rho = rob["spectral_radius"]
    sat = saturation_fraction(run, "fin")
    band = opt.settle_band * abs(opt.reference_deg)
    bounded = not sm["diverged"]
    oscill = sm["oscillation_last_quarter_deg"] > 2 * band
    stable = bounded and rho < 1 and not oscill
    tracks = math.isfinite(sm["settling_time_s"])
    t_opt = _t_opt(plant, ("fin",), opt)
    measured = {"stable": stable, "fin_saturates": sat > 0, "fin_saturation_fraction": sat,
                "linear_spectral_radius": rho, "diverged": sm["diverged"], "tracks": tracks,
                "time_optimal_s": t_opt,
                **{k: sm[k] for k in ("iae", "overshoot_pct", "settling_time_s",
                                      "final_error_deg", "oscillation_last_quarter_deg")}}
    _rob_measured(measured, rob)
    holds = (not stable) and sat > 0
    sat_words = " (the paper's saturation holds)" if sat > 0 else ""
    note = (f"Fin alone at high altitude (A1 = 0.02). {_design_words(ctl.design)}; its loop: "
            f"{_rob_words(rob)}. The fin command sits on its ±10 deg limit "
            f"{sat * 100:.1f} % of the time{sat_words}. "
            f"The linear loop is {'stable' if rho < 1 else 'UNSTABLE'} (spectral radius "
            f"{rho:.6f}); in the saturated simulation the roll "
            + ("diverges" if sm["diverged"] else
               ("keeps oscillating (peak-to-peak about its trend "
                f"{sm['oscillation_last_quarter_deg']:.3g} deg over the last quarter)") if oscill
               else
               ("settles in " f"{sm['settling_time_s']:.1f} s (time-optimal bound with the fin "
                f"alone {_fmt(t_opt)} s)") if tracks else
               ("stays bounded but does not reach the 2 % band by the end (final error "
                f"{sm['final_error_deg']:.3g} deg)"))
            + f". With this PID ({opt.anti_windup} anti-windup) the fin-only loop is "
            + ("unstable, as the paper says." if not stable else
               "not unstable: the paper's instability is not reproduced; the saturated fin only "
               "makes the loop slow (max roll acceleration A1·10 deg = 0.2 deg/s²). ")
            + (_CREEP.format(ti=_ti(ctl)) if (not tracks and opt.anti_windup
                                                == "back-calculation") else ""))
    figs = [
        Figure("fig03_e1_roll", f"E1: high altitude, fin only (p={opt.p}, m={opt.m}): roll angle",
               [_roll_panel("roll angle, GPC-PID fin only", [("GPC-PID", run, GPC_COLOR)],
                            [ctl], t_opt)],
               paper="Fig. 3", caption="Roll angle and the 20 deg reference (dotted: the "
               "reference model's trajectory the PID sees; vertical line: the time-optimal "
               "bound with the fin alone)."),
        Figure("fig04_e1_fin", "E1: high altitude, fin only: fin command",
               [_cmd_panel("fin command (saturated) and fin deflection", plant, "fin",
                           [("command", run, GPC_COLOR)])],
               paper="Fig. 4", caption="Saturated fin command with the ±10 deg limits."),
    ]
    figs[1].panels[0].series.append(Series("fin deflection δa (servo output)", run.t,
                                           run["act_fin"], color="tab:gray", width=0.8))
    return ExperimentResult(
        "E1", "High altitude, fin only", Claim(
            "E1", "High altitude, fin only (p=30, m=6): the loop is unstable and the fin "
            "command saturates.", {"stable": False, "fin_saturates": True}, measured, holds,
            note), figs, [_gains_table([ctl], "E1 controller", plant),
                          _robustness_table("E1: robustness of the loop", [ctl], [rob])])


def _e2(opt: ReproduceOptions) -> ExperimentResult:
    plant = condition("high")
    ctl = gpc_controller(plant, opt, ("fin", "thruster"), p=opt.p, m=opt.m)
    (run,) = _run([_case(plant, ctl, opt)], opt)
    sm = step_metrics(run, opt)
    en = energies(run, opt)
    rob = ctl.robustness(plant)
    rho = rob["spectral_radius"]
    t_opt = _t_opt(plant, ("fin", "thruster"), opt)
    tracks = not sm["diverged"] and math.isfinite(sm["settling_time_s"])
    th_gt = en["energy_thruster"] > en["energy_fin"]
    sat_f = saturation_fraction(run, "fin")
    sat_t = saturation_fraction(run, "thruster")
    paper = {"tracks": True, "energy_thruster": 1.0145, "energy_fin": 0.8171,
             "thruster_energy_exceeds_fin": True}
    measured = {"tracks": tracks, "energy_thruster": en["energy_thruster"],
                "energy_fin": en["energy_fin"], "thruster_energy_exceeds_fin": th_gt,
                "energy_definition": opt.energy, **en, "linear_spectral_radius": rho,
                "fin_saturation_fraction": sat_f, "thruster_saturation_fraction": sat_t,
                "time_optimal_s": t_opt,
                "settling_over_time_optimal": sm["settling_time_s"] / t_opt
                if t_opt > 0 else math.nan,
                "propellant_thruster": float(run.metrics["propellant_thruster"]),
                "steady_state_thruster": float(run.metrics["steady_state_thruster"]),
                **{k: sm[k] for k in ("iae", "overshoot_pct", "settling_time_s",
                                      "final_error_deg")}}
    _rob_measured(measured, rob)
    holds = tracks and th_gt
    ratio_p = 1.0145 / 0.8171
    ratio_m = en["energy_thruster"] / en["energy_fin"] if en["energy_fin"] else math.inf
    kp_f = ctl.pids["fin"].gains.kp * plant.A1
    kp_t = ctl.pids["thruster"].gains.kp * plant.KA3
    note = (f"{_design_words(ctl.design)}; its loop: {_rob_words(rob)}. "
            f"With both actuators the roll {'tracks' if tracks else 'does NOT settle on'} the "
            f"reference (settling {_fmt(sm['settling_time_s'])} s, "
            f"{_fmt(measured['settling_over_time_optimal'], 3)} times the time-optimal bound "
            f"{_fmt(t_opt)} s; overshoot {_fmt(sm['overshoot_pct'])} %, error at the end "
            f"{_fmt(sm['final_error_deg'])} deg). "
            + (_CREEP.format(ti=_ti(ctl)) + " " if (not tracks and opt.anti_windup
                                                      == "back-calculation") else "")
            + f"Energy = {_energy_words(opt)}: thruster "
            f"{_fmt(en['energy_thruster'])}, fin {_fmt(en['energy_fin'])} (ratio "
            f"{_fmt(ratio_m)}; paper 1.0145/0.8171 = {ratio_p:.3f}). "
            + ("The thruster carries more energy than the fin, as in the paper. " if th_gt else
               "The fin carries MORE energy than the thruster, the opposite of the paper: the "
               "fin's limit (±10 deg) is 3.3 times the valve's (±3 deg), so while both saturate "
               "its u² is 11 times larger. ")
            + f"Proportional loop gains kp·A1 = {kp_f:.3g}, kp·KA3 = {kp_t:.3g} /s² (the fin "
              f"needs {plant.KA3 / plant.A1:.3g} times the thruster's command for the same "
              "moment). "
            + f"Thruster propellant ∫|u| dt {_fmt(measured['propellant_thruster'])} deg·s, its "
              f"steady-state command {_fmt(measured['steady_state_thruster'])} deg. "
            + f"In rad²·s the fin's ∫u²dt is {_fmt(en['energy_fin_integral_rad'])} (paper 0.8171) "
              f"and the thruster's {_fmt(en['energy_thruster_integral_rad'])} (paper 1.0145). "
            + "No energy definition we tried (∫u²dt in deg² or rad², its mean, Σu²) gives both "
              "of the paper's absolute numbers; the paper does not define its energy, so only "
              "the comparison is checked.")
    figs = [
        Figure("fig05_e2_roll",
               f"E2: high altitude, fin + thruster (p={opt.p}, m={opt.m}): roll angle",
               [_roll_panel("roll angle, GPC-PID fin + thruster", [("GPC-PID", run,
                                                                    GPC_COLOR)], [ctl], t_opt)],
               paper="Fig. 5", caption="Roll angle and the 20 deg reference (dotted: the "
               "reference model's trajectory the PIDs see; vertical line: the time-optimal "
               "bound, both actuators at their limits)."),
        Figure("fig06_e2_commands", "E2: high altitude, fin + thruster: commands",
               [_cmd_panel("fin command", plant, "fin", [("GPC-PID", run, GPC_COLOR)]),
                _cmd_panel("thruster valve command", plant, "thruster",
                           [("GPC-PID", run, "tab:purple")])],
               paper="Fig. 6", caption="Saturated commands with the actuator limits."),
    ]
    tab = Table("E2 control energy beside the paper's (every definition)",
                ("quantity", "paper", "∫u² dt [deg²·s]", "∫u² dt / T [deg²]", "Σ u² [deg²]",
                 "∫u² dt [rad²·s]"),
                tuple((ch, pv, *(_fmt(en[f"energy_{ch}_{d}"]) for d in
                                 ("integral", "mean", "sum", "integral_rad")))
                      for ch, pv in (("thruster", "1.0145"), ("fin", "0.8171"))))
    return ExperimentResult(
        "E2", "High altitude, fin + thruster", Claim(
            "E2", "High altitude, fin + thruster (p=30, m=6): the roll tracks the reference; "
            "signal energy thruster 1.0145, fin 0.8171 (the thruster carries more).",
            paper, measured, holds, note), figs,
        [tab, _gains_table([ctl], "E2 controllers", plant),
         _robustness_table("E2: robustness of the loop", [ctl], [rob])])


def _energy_words(opt: ReproduceOptions) -> str:
    return {"integral": "∫u² dt of the saturated command over the run [deg²·s]",
            "mean": "∫u² dt / duration of the saturated command [deg²]",
            "sum": "Σu(k)² of the saturated command [deg²]",
            "integral_rad": "∫u² dt of the saturated command in rad [rad²·s]"}[opt.energy]


# ---------------------------------------------------------------------------------------
# E3, E4: R against energy



# ---------------------------------------------------------------------------------------
# E3, E4: R against energy


def _sweep(opt: ReproduceOptions, cond: str, eid: str, paper_R: dict[str, float],
           paper_E: dict[str, float], table: str) -> ExperimentResult:
    plant = condition(cond)
    chans = ("fin", "thruster")
    manual = opt.weights == "manual"
    defaults = DEFAULT_R[cond]
    if manual:
        xs = sorted(set(opt.r_sweep) | set(paper_R.values()))
        base_d = None
    else:
        xs = sorted(set(opt.move_weight_sweep) | {1.0})
        base_d = design_for(plant, opt, chans, p=opt.p_compare, m=opt.m_compare)
        if base_d.allocation != "joint":
            raise NotApplicable("the automatic design's move weights (move_weights) belong to "
                                "the joint cost")
    cases, meta, ctls = [], [], []
    for ch in ("thruster", "fin"):
        for x in xs:
            # automatic weights: only the ratio R_thruster/R_fin matters (the search rescales
            # both), so "R_fin x f" is the ratio 1/f
            mw = (1.0, float(x) if ch == "thruster" else 1.0 / float(x))
            ctl = gpc_controller(plant, opt, chans, p=opt.p_compare, m=opt.m_compare,
                                 **({"R": {ch: x}} if manual else {"move_weights": mw}))
            cases.append(_case(plant, ctl, opt, label=f"{ch} R={x:g}"))
            meta.append((ch, x))
            ctls.append(ctl)
    # the paper's R exist only in the paper's literal loop (manual weights)
    man = opt.replace(weights="manual", allocation=None)
    paper_ctl = {ch: gpc_controller(plant, man, chans, p=opt.p_compare, m=opt.m_compare,
                                    R={ch: paper_R[ch]}) for ch in ("thruster", "fin")}
    cases += [_case(plant, paper_ctl[ch], opt, label=f"paper R_{ch}") for ch in paper_ctl]
    runs = _run(cases, opt)
    paper_runs = dict(zip(paper_ctl, runs[len(meta):], strict=True))
    data: dict[str, dict[str, list[Any]]] = {ch: {"x": [], "fin": [], "thruster": [],
                                                  "iae": [], "ms": [], "stable": []}
                                             for ch in ("thruster", "fin")}
    for (ch, x), run, ctl in zip(meta, runs, ctls, strict=False):
        en = energies(run, opt)
        rob = ctl.robustness(plant)
        data[ch]["x"].append(x)
        data[ch]["fin"].append(en["energy_fin"])
        data[ch]["thruster"].append(en["energy_thruster"])
        data[ch]["iae"].append(step_metrics(run, opt)["iae"])
        data[ch]["ms"].append(rob["ms"])
        data[ch]["stable"].append(rob["stable"])

    def at_paper(ch: str) -> float:
        return energies(paper_runs[ch], opt)[f"energy_{ch}"]

    def mono(ch: str) -> bool:
        e = data[ch][ch]
        return all(math.isfinite(a) and math.isfinite(b) and b <= a * (1 + 1e-9) + 1e-12
                   for a, b in itertools.pairwise(e))

    paper = {f"energy_thruster_at_R_thruster_{paper_R['thruster']:g}": paper_E["thruster"],
             f"energy_fin_at_R_fin_{paper_R['fin']:g}": paper_E["fin"],
             "energy_decreases_with_R": True}
    mt, mf = mono("thruster"), mono("fin")
    xname = "R_swept" if manual else "move_weight_factor_swept"
    measured = {f"energy_thruster_at_R_thruster_{paper_R['thruster']:g}": at_paper("thruster"),
                f"energy_fin_at_R_fin_{paper_R['fin']:g}": at_paper("fin"),
                "energy_decreases_with_R": mt and mf,
                "thruster_energy_decreases_with_R_thruster": mt,
                "fin_energy_decreases_with_R_fin": mf, "energy_definition": opt.energy,
                "weights": opt.weights, xname: xs,
                "energy_thruster_vs_R_thruster": data["thruster"]["thruster"],
                "energy_fin_vs_R_fin": data["fin"]["fin"],
                "ms_vs_R_thruster": data["thruster"]["ms"], "ms_vs_R_fin": data["fin"]["ms"],
                "all_stable": all(all(data[ch]["stable"]) for ch in data)}
    if base_d is not None:
        measured["R_fin_auto"] = base_d.channels["fin"].R
        measured["R_thruster_auto"] = base_d.channels["thruster"].R
        _rob_measured(measured, controller_from_design(base_d, opt).robustness(plant))
    holds = mt and mf
    ms_txt = "; ".join(f"R_{ch}: Ms {_fmt(min(data[ch]['ms']), 3)}-{_fmt(max(data[ch]['ms']), 3)}"
                       for ch in ("thruster", "fin"))
    if manual:
        setup = (f"{cond.capitalize()} altitude, manual weights (the paper's literal loop), the "
                 f"other channel's R fixed at its default (fin {defaults['fin']:g}, thruster "
                 f"{defaults['thruster']:g})")
    else:
        setup = (f"{cond.capitalize()} altitude, the library's default design "
                 f"({_design_words(base_d)}); one actuator's relative move weight "
                 f"(`move_weights`) multiplied by {', '.join(f'{x:g}' for x in xs)} and the "
                 "weights searched again for the same Ms target, so every point is compared "
                 "at the same robustness (only the ratio R_thruster/R_fin matters: the search "
                 "rescales both, so the two sweeps are mirror images of one sweep of that "
                 "ratio)")
    note = (f"{setup}; energy = {_energy_words(opt)}. Thruster energy "
            f"{'falls monotonically' if mt else 'does NOT fall monotonically'} as R_thruster "
            f"grows; fin energy {'falls monotonically' if mf else 'does NOT fall monotonically'}"
            f" as R_fin grows ({ms_txt}). At the paper's R (in the paper's literal loop, manual "
            f"weights, the only loop where its R values mean something): thruster "
            f"{_fmt(at_paper('thruster'))} (paper {paper_E['thruster']}), fin "
            f"{_fmt(at_paper('fin'))} (paper {paper_E['fin']}). The absolute values differ: the "
            "paper's energy definition and Q are not given, and our Q is normalised by the "
            "channel gain, so the same R does not mean the same loop as in the paper.")
    xlab = "R_{ch} (move weight)" if manual else "factor on the relative move weight of {ch}"
    panels = []
    for ch in ("thruster", "fin"):
        d = data[ch]
        ser = [Series("thruster energy", d["x"], d["thruster"], color="tab:purple", style="o-"),
               Series("fin energy", d["x"], d["fin"], color=GPC_COLOR, style="s-")]
        if manual:
            ser.append(Series(f"paper ({table}), {ch}", [paper_R[ch]], [paper_E[ch]],
                              color="k", kind="marker"))
        panels.append(Panel(f"sweep R_{ch} (other weights fixed)", xlab.format(ch=ch),
                            f"energy [{_energy_unit(opt)}]", ser, logx=True, logy=True))
    fig = Figure(f"fig_{eid.lower()}_energy_{cond}", f"{eid}: move weight R against control "
                 f"energy, {cond} altitude", panels, paper=table,
                 caption=f"Energy ({_energy_words(opt)}) of each channel as one channel's R is "
                         "swept" + ("; the black dot is the paper's value (its own, undefined, "
                                    "energy measure)." if manual else
                                    " around the library's automatic design."))
    lab = "R_{ch}={x:g}" if manual else "R_{ch} x {x:g}"
    rows = []
    for ch in ("thruster", "fin"):
        d_ = data[ch]
        for x, fe, te, iae, ms, st in zip(d_["x"], d_["fin"], d_["thruster"], d_["iae"],
                                          d_["ms"], d_["stable"], strict=True):
            rows.append((lab.format(ch=ch, x=x), _fmt(fe), _fmt(te), _fmt(iae), _fmt(ms),
                         "yes" if st else "no"))
    tab = Table(f"{eid}: energy against R ({cond} altitude), with each loop's Ms",
                ("sweep", "fin energy", "thruster energy", "IAE [deg·s]", "Ms", "stable"),
                tuple(rows))
    tab2 = Table(f"{eid}: at the paper's R (paper's literal loop, manual weights), beside the "
                 f"paper ({table})", ("case", "paper", "measured"),
                 ((f"thruster energy at R_thruster={paper_R['thruster']:g}",
                   str(paper_E["thruster"]), _fmt(at_paper("thruster"))),
                  (f"fin energy at R_fin={paper_R['fin']:g}", str(paper_E["fin"]),
                   _fmt(at_paper("fin")))))
    return ExperimentResult(
        eid, f"R against control energy, {cond} altitude", Claim(
            eid, f"{cond.capitalize()} altitude: a larger move weight R of a channel gives less "
            f"energy in that channel ({table}: R_thruster={paper_R['thruster']:g} -> "
            f"{paper_E['thruster']}, R_fin={paper_R['fin']:g} -> {paper_E['fin']}).", paper,
            measured, holds, note), [fig], [tab2, tab])


def _energy_unit(opt: ReproduceOptions) -> str:
    return {"integral": "deg²·s", "mean": "deg²", "sum": "deg²",
            "integral_rad": "rad²·s"}[opt.energy]


def _e3(opt: ReproduceOptions) -> ExperimentResult:
    return _sweep(opt, "high", "E3", {"thruster": 250.0, "fin": 125.0},
                  {"thruster": 0.8315, "fin": 0.7702}, "Table 3")


def _e4(opt: ReproduceOptions) -> ExperimentResult:
    return _sweep(opt, "low", "E4", {"thruster": 10000.0, "fin": 1000.0},
                  {"thruster": 0.4231, "fin": 0.4693}, "Table 4")




# ---------------------------------------------------------------------------------------
# E5-E8: GPC-PID against Ziegler–Nichols PID


def _pair(opt: ReproduceOptions, plant: RollPlant | None = None
          ) -> tuple[RollPlant, Controller, Controller]:
    plant = plant or condition(opt.condition)
    gpc = gpc_controller(plant, opt, ("fin", "thruster"), p=opt.p_compare, m=opt.m_compare)
    zn = zn_controller(plant, opt, gpc.reference_model if opt.zn_reference_model else None)
    return plant, gpc, zn


def _zn_words(opt: ReproduceOptions, rho_zn: float) -> str:
    mode = {"both": "a ZN PID designed on each actuator channel alone (exact full-order "
                    "frequency response with its delay), both run together",
            "fin": "a ZN PID on the fin alone (thruster off)",
            "split": "each channel's ZN PID with its gains halved, both run together"}[opt.zn_mode]
    st = ("stable" if rho_zn < 1 else "UNSTABLE (the two loops each sit at 0.6 of their own "
          "ultimate gain, together above the joint ultimate gain)") if opt.zn_mode == "both" \
        else ("stable" if rho_zn < 1 else "UNSTABLE")
    rm = ("; it sees the GPC-PID's reference model (sensitivity reading)"
          if opt.zn_reference_model else "; it sees the raw reference (textbook ZN)")
    return f"ZN-PID = {mode}; its linear loop is {st} (spectral radius {rho_zn:.4f}){rm}"


def _compare_words(gpc: Controller, zn: Controller, rg: dict[str, Any], rz: dict[str, Any]
                   ) -> str:
    return (f"Compared at: {_design_words(gpc.design)}; GPC-PID {_rob_words(rg)}; ZN-PID "
            f"{_rob_words(rz)}")


def _compare_table(caption: str, rows: list[tuple[str, float, float]],
                   ctls: tuple[Controller, Controller], robs: tuple[dict[str, Any],
                                                                    dict[str, Any]]) -> Table:
    """The results of both controllers, and beneath them the robustness (Ms, Mt, margins on
    the same full-order loop) and reference model each was compared at."""
    out = [(name, _fmt(g), _fmt(z)) for name, g, z in rows]
    out += [tuple(_fmt(x) if isinstance(x, float) else x for x in r)
            for r in _rob_rows(list(robs), list(ctls))]
    return Table(caption, ("metric", ctls[0].name, ctls[1].name), tuple(out))


def _pair_robustness(measured: dict[str, Any], plant: RollPlant, gpc: Controller,
                     zn: Controller) -> tuple[dict[str, Any], dict[str, Any]]:
    rg, rz = gpc.robustness(plant), zn.robustness(plant)
    _rob_measured(measured, rg, "_gpc")
    _rob_measured(measured, rz, "_zn")
    measured["zn_reference_model"] = zn.reference_model is not None
    return rg, rz


def _e5(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz = _run([_case(plant, gpc, opt), _case(plant, zn, opt)], opt)
    mg, mz = step_metrics(rg, opt), step_metrics(rz, opt)
    better = mg["iae"] < mz["iae"]
    t_opt = _t_opt(plant, ("fin", "thruster"), opt)
    keys = ("iae", "ise", "overshoot_pct", "rise_time_s", "settling_time_s", "final_error_deg",
            "oscillation_last_quarter_deg")
    extra = ("propellant_thruster", "steady_state_thruster")
    for r, mm in ((rg, mg), (rz, mz)):
        mm["settling_over_time_optimal"] = (mm["settling_time_s"] / t_opt if t_opt > 0
                                            else math.nan)
        for k in extra:
            mm[k] = float(r.metrics[k]) if not r.diverged else math.inf
    keys_all = (*keys, "settling_over_time_optimal", *extra)
    measured: dict[str, Any] = {"gpc_tracks_better": better}
    for k in keys_all:
        measured[f"{k}_gpc"] = mg[k]
        measured[f"{k}_zn"] = mz[k]
    robg, robz = _pair_robustness(measured, plant, gpc, zn)
    measured.update({"linear_spectral_radius_gpc": robg["spectral_radius"],
                     "linear_spectral_radius_zn": robz["spectral_radius"],
                     "time_optimal_s": t_opt, "zn_mode": opt.zn_mode,
                     "condition": opt.condition})
    note = (f"{opt.condition} altitude, both actuators. Criterion fixed before running: lower "
            f"IAE of the 20 deg step (against the raw reference) over the run. IAE GPC "
            f"{_fmt(mg['iae'])} vs ZN {_fmt(mz['iae'])} deg·s; overshoot "
            f"{_fmt(mg['overshoot_pct'])} vs {_fmt(mz['overshoot_pct'])} %; settling "
            f"{_fmt(mg['settling_time_s'])} vs {_fmt(mz['settling_time_s'])} s (time-optimal "
            f"bound {_fmt(t_opt)} s: ratios {_fmt(mg['settling_over_time_optimal'], 3)} vs "
            f"{_fmt(mz['settling_over_time_optimal'], 3)}); thruster propellant "
            f"{_fmt(mg['propellant_thruster'])} vs {_fmt(mz['propellant_thruster'])} deg·s, its "
            f"steady-state command {_fmt(mg['steady_state_thruster'])} vs "
            f"{_fmt(mz['steady_state_thruster'])} deg. {_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, robz['spectral_radius'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    figs = [Figure("fig07_e5_tracking", f"E5: tracking, GPC-PID vs ZN-PID ({opt.condition} "
                   "altitude)",
                   [_roll_panel("roll angle", runs, [gpc, zn], t_opt),
                    _cmd_panel("fin command", plant, "fin", runs),
                    _cmd_panel("thruster valve command", plant, "thruster", runs)],
                   paper="Fig. 7", caption="Step tracking of both controllers with the "
                   "actuator limits (dotted: the reference model's trajectory the GPC-PID sees; "
                   "vertical line: the time-optimal bound, both actuators at their limits).")]
    tab = _compare_table("E5: tracking metrics, and the robustness each controller was "
                         "compared at", [(k, mg[k], mz[k]) for k in keys_all], (gpc, zn),
                         (robg, robz))
    return ExperimentResult("E5", "Tracking, GPC-PID against Ziegler–Nichols PID", Claim(
        "E5", "GPC-PID tracks the reference better than Ziegler–Nichols PID.",
        {"gpc_tracks_better": True}, measured, better, note), figs,
        [tab, _gains_table([gpc, zn], "E5-E8 controllers", plant)])


def _e6(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz, cg, cz = _run([_case(plant, gpc, opt, dist=True), _case(plant, zn, opt, dist=True),
                           _case(plant, gpc, opt), _case(plant, zn, opt)], opt)
    td = opt.at(opt.disturbance_time)
    t1 = min(opt.duration, td + opt.disturbance_window)

    def after(run: Run, clean: Run) -> dict[str, float]:
        sel = run.t >= td - 1e-9 * opt.Ts
        win = sel & (run.t < t1 - 1e-9 * opt.Ts)
        e = run["reference"][sel] - run["roll"][sel]
        dev = run["roll"] - clean["roll"]
        fin = bool(np.all(np.isfinite(e))) and not clean.diverged
        return {"iae_after_disturbance": window_iae(run, td, t1, opt.Ts),
                "disturbance_induced_iae": float(np.sum(np.abs(dev[win])) * opt.Ts) if fin
                else math.inf,
                "disturbance_induced_peak_deg": float(np.max(np.abs(dev[sel]))) if fin
                else math.inf,
                "peak_deviation_after_disturbance_deg": float(np.max(np.abs(e))) if fin
                else math.inf,
                "final_error_deg": float(np.mean(e[-max(1, len(e) // 10):])) if fin
                else math.inf,
                "iae_before_disturbance": window_iae(run, 0.0, td, opt.Ts)}

    ag, az = after(rg, cg), after(rz, cz)
    dist_moment = opt.disturbance_fin * plant.A1 + opt.disturbance_thruster * plant.KA3
    better = ag["iae_after_disturbance"] < az["iae_after_disturbance"]
    measured: dict[str, Any] = {"gpc_rejects_better": better}
    for k in ag:
        measured[f"{k}_gpc"] = ag[k]
        measured[f"{k}_zn"] = az[k]
    robg, robz = _pair_robustness(measured, plant, gpc, zn)
    measured.update({"disturbance_time_s": td, "window_s": t1 - td,
                     "linear_spectral_radius_zn": robz["spectral_radius"]})
    note = (f"Input disturbances {opt.disturbance_fin:g} deg on the fin and "
            f"{opt.disturbance_thruster:g} deg on the thruster command (added after "
            f"saturation) from t = {td:g} s. Criterion: lower IAE of r - φ over "
            f"[{td:g}, {t1:g}) s: GPC {_fmt(ag['iae_after_disturbance'])} vs ZN "
            f"{_fmt(az['iae_after_disturbance'])} deg·s; peak deviation "
            f"{_fmt(ag['peak_deviation_after_disturbance_deg'])} vs "
            f"{_fmt(az['peak_deviation_after_disturbance_deg'])} deg (both include what was left "
            "of the step response). The disturbance's own effect (roll with minus roll without "
            f"it): IAE {_fmt(ag['disturbance_induced_iae'])} vs "
            f"{_fmt(az['disturbance_induced_iae'])} deg·s, peak "
            f"{_fmt(ag['disturbance_induced_peak_deg'])} vs "
            f"{_fmt(az['disturbance_induced_peak_deg'])} deg. Integral times Ti = kp/ki: GPC "
            f"{_ti(gpc)}; ZN {_ti(zn)}. Until the integral removes a constant input "
            "disturbance, the proportional stiffness holds the roll about moment/stiffness off "
            "the reference: disturbance "
            f"moment {dist_moment:.3g} deg/s², stiffness kp·gain GPC {_stiff(gpc, plant):.3g} vs "
            f"ZN {_stiff(zn, plant):.3g} /s², i.e. {dist_moment / _stiff(gpc, plant):.3g} vs "
            f"{dist_moment / _stiff(zn, plant):.3g} deg. "
            f"{_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, measured['linear_spectral_radius_zn'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    panels = [_roll_panel("roll angle", runs, [gpc, zn]),
              _cmd_panel("fin command", plant, "fin", runs),
              _cmd_panel("thruster valve command", plant, "thruster", runs)]
    for pn in panels:
        pn.vlines.append((td, f"disturbance on at {td:g} s"))
    figs = [Figure("fig08_e6_disturbance", f"E6: input disturbances at {td:g} s "
                   f"({opt.condition} altitude)",
                   panels,
                   paper="Fig. 8", caption=f"Disturbance {opt.disturbance_fin:g} deg (fin) and "
                   f"{opt.disturbance_thruster:g} deg (thruster) from {td:g} s.")]
    tab = _compare_table("E6: disturbance rejection, and the robustness each controller was "
                         "compared at", [(k, ag[k], az[k]) for k in ag], (gpc, zn),
                         (robg, robz))
    return ExperimentResult("E6", "Input disturbances at 100 s", Claim(
        "E6", "GPC-PID rejects the input disturbances (1 deg fin, 0.3 deg thruster, at 100 s) "
        "better than Ziegler–Nichols PID.", {"gpc_rejects_better": True}, measured, better,
        note), figs, [tab, _gains_table([gpc, zn], "E6 controllers", plant)])


def _e7(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz, cg, cz = _run([_case(plant, gpc, opt, noise=True), _case(plant, zn, opt, noise=True),
                           _case(plant, gpc, opt), _case(plant, zn, opt)], opt)
    tv = opt.at(opt.variance_from)

    def var(run: Run, clean: Run) -> dict[str, float]:
        sel = run.t >= tv - 1e-9 * opt.Ts
        ok = not run.diverged and not clean.diverged
        return {"tracking_error_variance": error_variance(run),
                "noise_induced_roll_variance": float(np.var(run["roll"][sel]
                                                            - clean["roll"][sel])) if ok
                else math.inf,
                "noise_free_error_variance": error_variance(clean),
                "mean_tracking_error_deg": float(np.mean(run["reference"][sel]
                                                         - run["roll"][sel])) if ok
                else math.inf,
                "u_fin_mean": float(np.mean(run["u_fin"][sel])) if ok else math.inf,
                "u_thruster_mean": float(np.mean(run["u_thruster"][sel])) if ok else math.inf,
                "u_fin_std": float(np.std(run["u_fin"][sel])) if ok else math.inf,
                "u_thruster_std": float(np.std(run["u_thruster"][sel])) if ok else math.inf,
                "measured_noise_variance": float(np.var(run["roll_measured"][sel]
                                                        - run["roll"][sel])) if ok else math.inf}

    vg, vz = var(rg, cg), var(rz, cz)
    better = vg["tracking_error_variance"] < vz["tracking_error_variance"]
    measured: dict[str, Any] = {"gpc_lower_error_variance": better}
    for k in vg:
        measured[f"{k}_gpc"] = vg[k]
        measured[f"{k}_zn"] = vz[k]
    robg, robz = _pair_robustness(measured, plant, gpc, zn)
    measured.update({"noise_variance": opt.noise_variance, "window_start_s": tv,
                     "linear_spectral_radius_zn": robz["spectral_radius"],
                     "fin_saturation_fraction_gpc": saturation_fraction(rg, "fin"),
                     "fin_saturation_fraction_zn": saturation_fraction(rz, "fin"),
                     "thruster_saturation_fraction_gpc": saturation_fraction(rg, "thruster"),
                     "thruster_saturation_fraction_zn": saturation_fraction(rz, "thruster")})
    note = (f"White noise of variance {opt.noise_variance:g} deg² added to the sensor reading "
            f"at every sample (same noise for both). Variance of r - φ (true roll) over "
            f"[{tv:g}, {opt.duration:g}) s: GPC {_fmt(vg['tracking_error_variance'])} vs ZN "
            f"{_fmt(vz['tracking_error_variance'])} deg² (criterion, fixed before running). Part "
            "of it is the noise-free transient still in the window (noise-free variance "
            f"{_fmt(vg['noise_free_error_variance'])} vs {_fmt(vz['noise_free_error_variance'])}); "
            "the noise alone moves the roll by a variance of "
            f"{_fmt(vg['noise_induced_roll_variance'])} (GPC) vs "
            f"{_fmt(vz['noise_induced_roll_variance'])} (ZN) deg². Command noise (std): fin "
            f"{_fmt(vg['u_fin_std'])} vs {_fmt(vz['u_fin_std'])} deg, thruster "
            f"{_fmt(vg['u_thruster_std'])} vs {_fmt(vz['u_thruster_std'])} deg (share of "
            "samples on the valve limit "
            f"{_fmt(measured['thruster_saturation_fraction_gpc'], 3)} vs "
            f"{_fmt(measured['thruster_saturation_fraction_zn'], 3)}). The variance does not "
            "see a mean offset: mean of r - φ over the window "
            f"{_fmt(vg['mean_tracking_error_deg'])} (GPC) vs {_fmt(vz['mean_tracking_error_deg'])}"
            f" (ZN) deg; mean commands fin {_fmt(vg['u_fin_mean'])} vs {_fmt(vz['u_fin_mean'])}, "
            f"thruster {_fmt(vg['u_thruster_mean'])} vs {_fmt(vz['u_thruster_mean'])} deg. Both "
            "designs are the defaults, made without knowledge of the noise. "
            f"{_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, measured['linear_spectral_radius_zn'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    figs = [Figure("fig09_e7_noise", f"E7: measurement noise, variance {opt.noise_variance:g} "
                   f"deg² ({opt.condition} altitude)",
                   [_roll_panel("true roll angle", runs, [gpc, zn]),
                    _cmd_panel("fin command", plant, "fin", runs),
                    _cmd_panel("thruster valve command", plant, "thruster", runs)],
                   paper="Fig. 9", caption="Responses with sensor noise."),
            Figure("fig10_e7_error_variance", "E7: tracking-error variance",
                   [Panel(f"tracking error r - φ (from {tv:g} s)", T_LABEL, "error [deg]",
                          [Series(f"error, {lab}", r.t[r.t >= tv - 1e-12],
                                  (r["reference"] - r["roll"])[r.t >= tv - 1e-12], color=c,
                                  width=0.6) for lab, r, c in runs]),
                    Panel("variance of r - φ", "controller", "variance [deg²]",
                          [Series("tracking-error variance", ["GPC-PID", zn.name],
                                  [vg["tracking_error_variance"],
                                   vz["tracking_error_variance"]], color="tab:gray",
                                  kind="bar")], logy=False)],
                   paper="Fig. 10", caption="Tracking error under noise and its variance.")]
    tab = _compare_table("E7: noise, and the robustness each controller was compared at",
                         [(k, vg[k], vz[k]) for k in vg], (gpc, zn), (robg, robz))
    return ExperimentResult("E7", "Measurement noise, variance 0.09", Claim(
        "E7", "Under measurement noise of variance 0.09, GPC-PID has a lower tracking-error "
        "variance than Ziegler–Nichols PID.", {"gpc_lower_error_variance": True}, measured,
        better, note), figs, [tab, _gains_table([gpc, zn], "E7 controllers", plant)])


def _e8(opt: ReproduceOptions) -> ExperimentResult:
    nominal, gpc, zn = _pair(opt)
    u = opt.uncertainty
    variants = []
    for par in ("A1", "A2"):
        for tag, f in (("-", 1 - u), ("0", 1.0), ("+", 1 + u)):
            variants.append((par, tag, nominal.replace(**{par: getattr(nominal, par) * f})))
    cases = [_case(pl, c, opt, label=f"{c.name} {par}{tag}") for c in (gpc, zn)
             for par, tag, pl in variants]
    runs = _run(cases, opt)
    n = len(variants)
    res: dict[str, dict[str, list[tuple[str, Run, dict[str, float]]]]] = {
        "gpc": {"A1": [], "A2": []}, "zn": {"A1": [], "A2": []}}
    for j, (key, _c) in enumerate((("gpc", gpc), ("zn", zn))):
        for i, (par, tag, _pl) in enumerate(variants):
            r = runs[j * n + i]
            res[key][par].append((tag, r, step_metrics(r, opt)))

    def spread(key: str, par: str, metric: str) -> float:
        v = [m[metric] for _, _, m in res[key][par]]
        return math.inf if not all(math.isfinite(x) for x in v) else float(max(v) - min(v))

    measured: dict[str, Any] = {}
    for key in ("gpc", "zn"):
        for par in ("A1", "A2"):
            for met in ("overshoot_pct", "settling_time_s"):
                measured[f"{met}_spread_{par}_{key}"] = spread(key, par, met)
                for tag, _, m in res[key][par]:
                    measured[f"{met}_{par}{'' if tag == '0' else tag}_{key}".replace(
                        "+", "plus").replace("-", "minus")] = m[met]
    gpc_ok = all(math.isfinite(m["settling_time_s"]) and not m["diverged"]
                 for par in ("A1", "A2") for _, _, m in res["gpc"][par])
    zn_more = all(measured[f"{met}_spread_{par}_zn"] > measured[f"{met}_spread_{par}_gpc"]
                  for par in ("A1", "A2") for met in ("overshoot_pct", "settling_time_s"))
    measured["gpc_robust"] = gpc_ok
    measured["zn_degrades_more"] = zn_more
    rob_v = {key: {f"{par}{tag}": c.robustness(pl) for par, tag, pl in variants}
             for key, c in (("gpc", gpc), ("zn", zn))}
    rho_zn = {v: r["spectral_radius"] for v, r in rob_v["zn"].items()}
    rho_g = {v: r["spectral_radius"] for v, r in rob_v["gpc"].items()}
    measured["linear_spectral_radius_gpc"] = rho_g
    measured["linear_spectral_radius_zn"] = rho_zn
    measured["ms_by_variant_gpc"] = {v: r["ms"] for v, r in rob_v["gpc"].items()}
    measured["ms_by_variant_zn"] = {v: r["ms"] for v, r in rob_v["zn"].items()}
    robg, robz = _pair_robustness(measured, nominal, gpc, zn)
    holds = gpc_ok and zn_more
    ov_gpc_smaller = all(measured[f"overshoot_pct_spread_{par}_gpc"]
                         < measured[f"overshoot_pct_spread_{par}_zn"] for par in ("A1", "A2"))
    measured["overshoot_spread_smaller_gpc"] = ov_gpc_smaller
    note = (f"Controllers designed on the nominal {opt.condition}-altitude plant, run on A1 and "
            f"on A2 scaled by {1 - u:g}, 1, {1 + u:g}. GPC-PID "
            f"{'settles in every case' if gpc_ok else 'does NOT settle in every case'}; spread "
            "(max - min over the three runs) of overshoot [%] / settling time [s]: "
            + "; ".join(f"{par}: GPC {_fmt(measured[f'overshoot_pct_spread_{par}_gpc'])} / "
                        f"{_fmt(measured[f'settling_time_s_spread_{par}_gpc'])}, ZN "
                        f"{_fmt(measured[f'overshoot_pct_spread_{par}_zn'])} / "
                        f"{_fmt(measured[f'settling_time_s_spread_{par}_zn'])}"
                        for par in ("A1", "A2"))
            + f". Criterion: GPC settles everywhere and ZN's spread is larger in both metrics for "
              f"both parameters: {'met' if holds else 'not met'}. "
            + ("In overshoot alone the GPC-PID's spread is the smaller for both parameters. "
               if ov_gpc_smaller else "")
            + "Ms over the six plants: GPC "
            f"{_fmt(min(measured['ms_by_variant_gpc'].values()), 3)}-"
            f"{_fmt(max(measured['ms_by_variant_gpc'].values()), 3)}, ZN "
            f"{_fmt(min(measured['ms_by_variant_zn'].values()), 3)}-"
            f"{_fmt(max(measured['ms_by_variant_zn'].values()), 3)}. "
            + _compare_words(gpc, zn, robg, robz) + ". "
            + _zn_words(opt, rho_zn["A10"]) + ".")
    figs = []
    # the paper's numbering: Fig 11 GPC/A1, Fig 12 GPC/A2, Fig 13 ZN/A1, Fig 14 ZN/A2
    num = 11
    for key, ctl in (("gpc", gpc), ("zn", zn)):
        for par in ("A1", "A2"):
            fam = [(f"{ctl.name}, {par} x{1 + (u if t == '+' else -u if t == '-' else 0):g}", r,
                    FAMILY[t]) for t, r, _ in res[key][par]]
            figs.append(Figure(
                f"fig{num}_e8_{par}_{key}", f"E8: {ctl.name}, {par} ±{u * 100:g} % "
                f"({opt.condition} altitude)",
                [_roll_panel("roll angle", fam, [ctl]),
                 _cmd_panel("fin command", nominal, "fin", fam),
                 _cmd_panel("thruster valve command", nominal, "thruster", fam)],
                paper=f"Fig. {num}", caption=f"{ctl.name} designed on the nominal plant, run "
                f"with {par} scaled by {1 - u:g}, 1 and {1 + u:g}."))
            num += 1
    rows = []
    for par in ("A1", "A2"):
        for met in ("overshoot_pct", "settling_time_s"):
            for tag in ("-", "0", "+"):
                mg = next(m for t, _, m in res["gpc"][par] if t == tag)[met]
                mz = next(m for t, _, m in res["zn"][par] if t == tag)[met]
                rows.append((f"{met}, {par} {tag if tag != '0' else 'nominal'}", mg, mz))
            rows.append((f"{met} spread, {par}", measured[f"{met}_spread_{par}_gpc"],
                         measured[f"{met}_spread_{par}_zn"]))
    for par, tag, _pl in variants:
        v = f"{par}{tag}"
        rows.append((f"Ms on {par} {tag if tag != '0' else 'nominal'}", rob_v["gpc"][v]["ms"],
                     rob_v["zn"][v]["ms"]))
    tab = _compare_table(f"E8: robustness to ±{u * 100:g} % on A1 and A2 (beneath: each "
                         "controller's Ms on every plant and its nominal robustness)", rows,
                         (gpc, zn), (robg, robz))
    return ExperimentResult("E8", "±30 % on A1 and on A2", Claim(
        "E8", "Under ±30 % on A1 and on A2, GPC-PID stays robust and Ziegler–Nichols PID "
        "degrades more.", {"gpc_robust": True, "zn_degrades_more": True}, measured, holds,
        note), figs, [tab, _gains_table([gpc, zn], "E8 controllers", nominal)])


EXPERIMENTS: dict[str, tuple[str, Callable[[ReproduceOptions], ExperimentResult]]] = {
    "E1": ("high altitude, fin only", _e1),
    "E2": ("high altitude, fin + thruster", _e2),
    "E3": ("R vs energy, high altitude", _e3),
    "E4": ("R vs energy, low altitude", _e4),
    "E5": ("tracking vs ZN", _e5),
    "E6": ("input disturbance vs ZN", _e6),
    "E7": ("measurement noise vs ZN", _e7),
    "E8": ("±30 % A1, A2 vs ZN", _e8),
}

FIGURES: dict[str, tuple[str, ...]] = {
    "E1": ("fig03_e1_roll", "fig04_e1_fin"),
    "E2": ("fig05_e2_roll", "fig06_e2_commands"),
    "E3": ("fig_e3_energy_high",),
    "E4": ("fig_e4_energy_low",),
    "E5": ("fig07_e5_tracking",),
    "E6": ("fig08_e6_disturbance",),
    "E7": ("fig09_e7_noise", "fig10_e7_error_variance"),
    "E8": ("fig11_e8_A1_gpc", "fig12_e8_A2_gpc", "fig13_e8_A1_zn", "fig14_e8_A2_zn"),
}


def figure_names(eid: str) -> tuple[str, ...]:
    """File stems of the figures experiment ``eid`` writes."""
    return FIGURES[eid]
