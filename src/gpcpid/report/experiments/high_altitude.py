"""E1 and E2: the high-altitude step with the fin alone (the paper: unstable, the fin
saturates) and with both actuators (the roll tracks; the thruster carries more energy)."""

from __future__ import annotations

import math

from gpcpid.plant.roll import condition
from gpcpid.report.claims import Claim, ExperimentResult, ResultTable
from gpcpid.report.experiments.cases import make_case, simulate_cases, time_optimal_bound
from gpcpid.report.experiments.controllers import gpc_controller
from gpcpid.report.experiments.presentation import (
    GPC_COLOR,
    command_panel,
    design_words,
    energy_words,
    fmt,
    gains_table,
    integral_times,
    record_robustness,
    robustness_table,
    robustness_words,
    roll_panel,
)
from gpcpid.report.figures import Figure, Series
from gpcpid.report.metrics import energies, saturation_fraction, step_metrics
from gpcpid.report.options import ReproduceOptions

__all__ = ["experiment_e1", "experiment_e2"]

_CREEP = ("Why it creeps: while the command saturates (kp·e is many times the limit) the "
          "back-calculation anti-windup drives the PID's integral state far negative, and the "
          "design's weak integral gain (Ti = kp/ki = {ti}) takes minutes to bring it back; "
          "with ki = 0 the offset would stay.")


def experiment_e1(opt: ReproduceOptions) -> ExperimentResult:
    plant = condition("high")
    ctl = gpc_controller(plant, opt, ("fin",), p=opt.p, m=opt.m)
    (run,) = simulate_cases([make_case(plant, ctl, opt)], opt)
    sm = step_metrics(run, opt)
    rob = ctl.robustness(plant)
    rho = rob["spectral_radius"]
    sat = saturation_fraction(run, "fin")
    band = opt.settle_band * abs(opt.reference_deg)
    bounded = not sm["diverged"]
    oscill = sm["oscillation_last_quarter_deg"] > 2 * band
    stable = bounded and rho < 1 and not oscill
    tracks = math.isfinite(sm["settling_time_s"])
    t_opt = time_optimal_bound(plant, ("fin",), opt)
    measured = {"stable": stable, "fin_saturates": sat > 0, "fin_saturation_fraction": sat,
                "linear_spectral_radius": rho, "diverged": sm["diverged"], "tracks": tracks,
                "time_optimal_s": t_opt,
                **{k: sm[k] for k in ("iae", "overshoot_pct", "settling_time_s",
                                      "final_error_deg", "oscillation_last_quarter_deg")}}
    record_robustness(measured, rob)
    holds = (not stable) and sat > 0
    sat_words = " (the paper's saturation holds)" if sat > 0 else ""
    note = (f"Fin alone at high altitude (A1 = 0.02). {design_words(ctl.design)}; its loop: "
            f"{robustness_words(rob)}. The fin command sits on its ±10 deg limit "
            f"{sat * 100:.1f} % of the time{sat_words}. "
            f"The linear loop is {'stable' if rho < 1 else 'UNSTABLE'} (spectral radius "
            f"{rho:.6f}); in the saturated simulation the roll "
            + ("diverges" if sm["diverged"] else
               ("keeps oscillating (peak-to-peak about its trend "
                f"{sm['oscillation_last_quarter_deg']:.3g} deg over the last quarter)") if oscill
               else
               ("settles in " f"{sm['settling_time_s']:.1f} s (time-optimal bound with the fin "
                f"alone {fmt(t_opt)} s)") if tracks else
               ("stays bounded but does not reach the 2 % band by the end (final error "
                f"{sm['final_error_deg']:.3g} deg)"))
            + f". With this PID ({opt.anti_windup} anti-windup) the fin-only loop is "
            + ("unstable, as the paper says." if not stable else
               "not unstable: the paper's instability is not reproduced; the saturated fin only "
               "makes the loop slow (max roll acceleration A1·10 deg = 0.2 deg/s²). ")
            + (_CREEP.format(ti=integral_times(ctl)) if (not tracks and opt.anti_windup
                                                == "back-calculation") else ""))
    figs = [
        Figure("fig03_e1_roll", f"E1: high altitude, fin only (p={opt.p}, m={opt.m}): roll angle",
               [roll_panel("roll angle, GPC-PID fin only", [("GPC-PID", run, GPC_COLOR)],
                            [ctl], t_opt)],
               paper="Fig. 3", caption="Roll angle and the 20 deg reference (dotted: the "
               "reference model's trajectory the PID sees; vertical line: the time-optimal "
               "bound with the fin alone)."),
        Figure("fig04_e1_fin", "E1: high altitude, fin only: fin command",
               [command_panel("fin command (saturated) and fin deflection", plant, "fin",
                           [("command", run, GPC_COLOR)])],
               paper="Fig. 4", caption="Saturated fin command with the ±10 deg limits."),
    ]
    outcome = ("diverges" if sm["diverged"] else "keeps oscillating" if oscill else
               f"settles in {sm['settling_time_s']:.3g} s" if tracks else "does not settle")
    reason = (f"linear loop {'stable' if rho < 1 else 'UNSTABLE'} (spectral radius "
              f"{rho:.4f}); fin saturated {sat * 100:.3g} % of the time; the roll {outcome}")
    figs[1].panels[0].series.append(Series("fin deflection δa (servo output)", run.t,
                                           run["act_fin"], color="tab:gray", width=0.8))
    return ExperimentResult(
        "E1", "High altitude, fin only", Claim(
            "E1", "High altitude, fin only (p=30, m=6): the loop is unstable and the fin "
            "command saturates.", {"stable": False, "fin_saturates": True}, measured, holds,
            note, reason), figs, [gains_table([ctl], "E1 controller", plant),
                          robustness_table("E1: robustness of the loop", [ctl], [rob])])


def experiment_e2(opt: ReproduceOptions) -> ExperimentResult:
    plant = condition("high")
    ctl = gpc_controller(plant, opt, ("fin", "thruster"), p=opt.p, m=opt.m)
    (run,) = simulate_cases([make_case(plant, ctl, opt)], opt)
    sm = step_metrics(run, opt)
    en = energies(run, opt)
    rob = ctl.robustness(plant)
    rho = rob["spectral_radius"]
    t_opt = time_optimal_bound(plant, ("fin", "thruster"), opt)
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
    record_robustness(measured, rob)
    holds = tracks and th_gt
    ratio_p = 1.0145 / 0.8171
    ratio_m = en["energy_thruster"] / en["energy_fin"] if en["energy_fin"] else math.inf
    kp_f = ctl.pids["fin"].gains.kp * plant.A1
    kp_t = ctl.pids["thruster"].gains.kp * plant.KA3
    note = (f"{design_words(ctl.design)}; its loop: {robustness_words(rob)}. "
            f"With both actuators the roll {'tracks' if tracks else 'does NOT settle on'} the "
            f"reference (settling {fmt(sm['settling_time_s'])} s, "
            f"{fmt(measured['settling_over_time_optimal'], 3)} times the time-optimal bound "
            f"{fmt(t_opt)} s; overshoot {fmt(sm['overshoot_pct'])} %, error at the end "
            f"{fmt(sm['final_error_deg'])} deg). "
            + (_CREEP.format(ti=integral_times(ctl)) + " " if (not tracks and opt.anti_windup
                                                      == "back-calculation") else "")
            + f"Energy = {energy_words(opt)}: thruster "
            f"{fmt(en['energy_thruster'])}, fin {fmt(en['energy_fin'])} (ratio "
            f"{fmt(ratio_m)}; paper 1.0145/0.8171 = {ratio_p:.3f}). "
            + ("The thruster carries more energy than the fin, as in the paper. " if th_gt else
               "The fin carries MORE energy than the thruster, the opposite of the paper: the "
               "fin's limit (±10 deg) is 3.3 times the valve's (±3 deg), so while both saturate "
               "its u² is 11 times larger. ")
            + f"Proportional loop gains kp·A1 = {kp_f:.3g}, kp·KA3 = {kp_t:.3g} /s² (the fin "
              f"needs {plant.KA3 / plant.A1:.3g} times the thruster's command for the same "
              "moment). "
            + f"Thruster propellant ∫|u| dt {fmt(measured['propellant_thruster'])} deg·s, its "
              f"steady-state command {fmt(measured['steady_state_thruster'])} deg. "
            + f"In rad²·s the fin's ∫u²dt is {fmt(en['energy_fin_integral_rad'])} (paper 0.8171) "
              f"and the thruster's {fmt(en['energy_thruster_integral_rad'])} (paper 1.0145). "
            + "No energy definition we tried (∫u²dt in deg² or rad², its mean, Σu²) gives both "
              "of the paper's absolute numbers; the paper does not define its energy, so only "
              "the comparison is checked.")
    figs = [
        Figure("fig05_e2_roll",
               f"E2: high altitude, fin + thruster (p={opt.p}, m={opt.m}): roll angle",
               [roll_panel("roll angle, GPC-PID fin + thruster", [("GPC-PID", run,
                                                                    GPC_COLOR)], [ctl], t_opt)],
               paper="Fig. 5", caption="Roll angle and the 20 deg reference (dotted: the "
               "reference model's trajectory the PIDs see; vertical line: the time-optimal "
               "bound, both actuators at their limits)."),
        Figure("fig06_e2_commands", "E2: high altitude, fin + thruster: commands",
               [command_panel("fin command", plant, "fin", [("GPC-PID", run, GPC_COLOR)]),
                command_panel("thruster valve command", plant, "thruster",
                           [("GPC-PID", run, "tab:purple")])],
               paper="Fig. 6", caption="Saturated commands with the actuator limits."),
    ]
    tab = ResultTable("E2 control energy beside the paper's (every definition)",
                ("quantity", "paper", "∫u² dt [deg²·s]", "∫u² dt / T [deg²]", "Σ u² [deg²]",
                 "∫u² dt [rad²·s]"),
                tuple((ch, pv, *(fmt(en[f"energy_{ch}_{d}"]) for d in
                                 ("integral", "mean", "sum", "integral_rad")))
                      for ch, pv in (("thruster", "1.0145"), ("fin", "0.8171"))))
    reason = ((f"the roll settles in {fmt(sm['settling_time_s'])} s" if tracks else
               "the roll does not settle")
              + f"; energy thruster {fmt(en['energy_thruster'])} vs fin {fmt(en['energy_fin'])}"
              f" ({'the thruster' if th_gt else 'the fin'} carries more)")
    return ExperimentResult(
        "E2", "High altitude, fin + thruster", Claim(
            "E2", "High altitude, fin + thruster (p=30, m=6): the roll tracks the reference; "
            "signal energy thruster 1.0145, fin 0.8171 (the thruster carries more).",
            paper, measured, holds, note, reason), figs,
        [tab, gains_table([ctl], "E2 controllers", plant),
         robustness_table("E2: robustness of the loop", [ctl], [rob])])
