"""E5-E8: the GPC-PID against the Ziegler–Nichols PID: tracking, input disturbances,
measurement noise, and ±30 % on A1 and on A2."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpcpid.plant.roll import RollPlant, condition
from gpcpid.report.claims import Claim, ExperimentResult, ResultTable
from gpcpid.report.experiments.cases import make_case, simulate_cases, time_optimal_bound
from gpcpid.report.experiments.controllers import Controller, gpc_controller, zn_controller
from gpcpid.report.experiments.presentation import (
    FAMILY,
    GPC_COLOR,
    T_LABEL,
    ZN_COLOR,
    command_panel,
    design_words,
    fmt,
    gains_table,
    integral_times,
    record_robustness,
    robustness_rows,
    robustness_words,
    roll_panel,
    stiffness,
)
from gpcpid.report.figures import Figure, Panel, Series
from gpcpid.report.metrics import error_variance, saturation_fraction, step_metrics, window_iae
from gpcpid.report.options import ReproduceOptions
from gpcpid.report.simulation import Run

__all__ = ["experiment_e5", "experiment_e6", "experiment_e7", "experiment_e8"]

def _pair(opt: ReproduceOptions, plant: RollPlant | None = None
          ) -> tuple[RollPlant, Controller, Controller]:
    plant = plant or condition(opt.condition)
    gpc = gpc_controller(plant, opt, ("fin", "thruster"), p=opt.p_compare, m=opt.m_compare)
    # (the variant with the reference model gives ZN the GPC-PID's trajectory, not its
    # feedforward: that is part of the GPC-PID's design, built on its measurement filter)
    zn = zn_controller(plant, opt, (gpc.design.reference_model if gpc.design is not None
                                    else None) if opt.zn_reference_model else None)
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
    return (f"Compared at: {design_words(gpc.design)}; GPC-PID {robustness_words(rg)}; ZN-PID "
            f"{robustness_words(rz)}")


def _compare_table(caption: str, rows: list[tuple[str, float, float]],
                   ctls: tuple[Controller, Controller], robs: tuple[dict[str, Any],
                                                                    dict[str, Any]]) -> ResultTable:
    """The results of both controllers, and beneath them the robustness (Ms, Mt, margins on
    the same full-order loop) and reference model each was compared at."""
    out = [(name, fmt(g), fmt(z)) for name, g, z in rows]
    out += [tuple(fmt(x) if isinstance(x, float) else x for x in r)
            for r in robustness_rows(list(robs), list(ctls))]
    return ResultTable(caption, ("metric", ctls[0].name, ctls[1].name), tuple(out))


def _pair_robustness(measured: dict[str, Any], plant: RollPlant, gpc: Controller,
                     zn: Controller) -> tuple[dict[str, Any], dict[str, Any]]:
    rg, rz = gpc.robustness(plant), zn.robustness(plant)
    record_robustness(measured, rg, "_gpc")
    record_robustness(measured, rz, "_zn")
    measured["zn_reference_model"] = zn.reference_model is not None
    return rg, rz


def experiment_e5(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz = simulate_cases([make_case(plant, gpc, opt), make_case(plant, zn, opt)], opt)
    mg, mz = step_metrics(rg, opt), step_metrics(rz, opt)
    better = mg["iae"] < mz["iae"]
    t_opt = time_optimal_bound(plant, ("fin", "thruster"), opt)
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
            f"{fmt(mg['iae'])} vs ZN {fmt(mz['iae'])} deg·s; overshoot "
            f"{fmt(mg['overshoot_pct'])} vs {fmt(mz['overshoot_pct'])} %; settling "
            f"{fmt(mg['settling_time_s'])} vs {fmt(mz['settling_time_s'])} s (time-optimal "
            f"bound {fmt(t_opt)} s: ratios {fmt(mg['settling_over_time_optimal'], 3)} vs "
            f"{fmt(mz['settling_over_time_optimal'], 3)}); thruster propellant "
            f"{fmt(mg['propellant_thruster'])} vs {fmt(mz['propellant_thruster'])} deg·s, its "
            f"steady-state command {fmt(mg['steady_state_thruster'])} vs "
            f"{fmt(mz['steady_state_thruster'])} deg. {_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, robz['spectral_radius'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    figs = [Figure("fig07_e5_tracking", f"E5: tracking, GPC-PID vs ZN-PID ({opt.condition} "
                   "altitude)",
                   [roll_panel("roll angle", runs, [gpc, zn], t_opt),
                    command_panel("fin command", plant, "fin", runs),
                    command_panel("thruster valve command", plant, "thruster", runs)],
                   paper="Fig. 7", caption="Step tracking of both controllers with the "
                   "actuator limits (dotted: the reference model's trajectory the GPC-PID sees; "
                   "vertical line: the time-optimal bound, both actuators at their limits).")]
    tab = _compare_table("E5: tracking metrics, and the robustness each controller was "
                         "compared at", [(k, mg[k], mz[k]) for k in keys_all], (gpc, zn),
                         (robg, robz))
    return ExperimentResult("E5", "Tracking, GPC-PID against Ziegler–Nichols PID", Claim(
        "E5", "GPC-PID tracks the reference better than Ziegler–Nichols PID.",
        {"gpc_tracks_better": True}, measured, better, note,
        f"IAE of the step GPC {fmt(mg['iae'])} vs ZN {fmt(mz['iae'])} deg·s; Ms "
        f"{fmt(robg['ms'], 3)} vs {fmt(robz['ms'], 3)}"), figs,
        [tab, gains_table([gpc, zn], "E5-E8 controllers", plant)])


def experiment_e6(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz, cg, cz = simulate_cases([make_case(plant, gpc, opt, dist=True),
                                     make_case(plant, zn, opt, dist=True),
                                     make_case(plant, gpc, opt), make_case(plant, zn, opt)], opt)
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
            f"[{td:g}, {t1:g}) s: GPC {fmt(ag['iae_after_disturbance'])} vs ZN "
            f"{fmt(az['iae_after_disturbance'])} deg·s; peak deviation "
            f"{fmt(ag['peak_deviation_after_disturbance_deg'])} vs "
            f"{fmt(az['peak_deviation_after_disturbance_deg'])} deg (both include what was left "
            "of the step response). The disturbance's own effect (roll with minus roll without "
            f"it): IAE {fmt(ag['disturbance_induced_iae'])} vs "
            f"{fmt(az['disturbance_induced_iae'])} deg·s, peak "
            f"{fmt(ag['disturbance_induced_peak_deg'])} vs "
            f"{fmt(az['disturbance_induced_peak_deg'])} deg. Integral times Ti = kp/ki: GPC "
            f"{integral_times(gpc)}; ZN {integral_times(zn)}. Until the integral removes a "
            "constant input disturbance, the proportional stiffness holds the roll about "
            "moment/stiffness off the reference: disturbance "
            f"moment {dist_moment:.3g} deg/s², stiffness kp·gain GPC "
            f"{stiffness(gpc, plant):.3g} vs "
            f"ZN {stiffness(zn, plant):.3g} /s², i.e. {dist_moment / stiffness(gpc, plant):.3g} vs "
            f"{dist_moment / stiffness(zn, plant):.3g} deg. "
            f"{_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, measured['linear_spectral_radius_zn'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    panels = [roll_panel("roll angle", runs, [gpc, zn]),
              command_panel("fin command", plant, "fin", runs),
              command_panel("thruster valve command", plant, "thruster", runs)]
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
        note, f"IAE over [{td:g}, {t1:g}) s GPC {fmt(ag['iae_after_disturbance'])} vs ZN "
        f"{fmt(az['iae_after_disturbance'])} deg·s; peak deviation "
        f"{fmt(ag['peak_deviation_after_disturbance_deg'])} vs "
        f"{fmt(az['peak_deviation_after_disturbance_deg'])} deg"), figs,
        [tab, gains_table([gpc, zn], "E6 controllers", plant)])


def experiment_e7(opt: ReproduceOptions) -> ExperimentResult:
    plant, gpc, zn = _pair(opt)
    rg, rz, cg, cz = simulate_cases([make_case(plant, gpc, opt, noise=True),
                                     make_case(plant, zn, opt, noise=True),
                                     make_case(plant, gpc, opt), make_case(plant, zn, opt)], opt)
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
            f"[{tv:g}, {opt.duration:g}) s: GPC {fmt(vg['tracking_error_variance'])} vs ZN "
            f"{fmt(vz['tracking_error_variance'])} deg² (criterion, fixed before running). Part "
            "of it is the noise-free transient still in the window (noise-free variance "
            f"{fmt(vg['noise_free_error_variance'])} vs {fmt(vz['noise_free_error_variance'])}); "
            "the noise alone moves the roll by a variance of "
            f"{fmt(vg['noise_induced_roll_variance'])} (GPC) vs "
            f"{fmt(vz['noise_induced_roll_variance'])} (ZN) deg². Command noise (std): fin "
            f"{fmt(vg['u_fin_std'])} vs {fmt(vz['u_fin_std'])} deg, thruster "
            f"{fmt(vg['u_thruster_std'])} vs {fmt(vz['u_thruster_std'])} deg (share of "
            "samples on the valve limit "
            f"{fmt(measured['thruster_saturation_fraction_gpc'], 3)} vs "
            f"{fmt(measured['thruster_saturation_fraction_zn'], 3)}). The variance does not "
            "see a mean offset: mean of r - φ over the window "
            f"{fmt(vg['mean_tracking_error_deg'])} (GPC) vs {fmt(vz['mean_tracking_error_deg'])}"
            f" (ZN) deg; mean commands fin {fmt(vg['u_fin_mean'])} vs {fmt(vz['u_fin_mean'])}, "
            f"thruster {fmt(vg['u_thruster_mean'])} vs {fmt(vz['u_thruster_mean'])} deg. "
            + ("The GPC-PID is the library's default design, specified for this sensor noise "
               "(noise cap, measurement filter: docs/specification.md); ZN is textbook. "
               if opt.specification == "noise" else
               "Both designs are made without knowledge of the noise (the noise-free "
               "specification). ")
            + f"{_compare_words(gpc, zn, robg, robz)}. "
            f"{_zn_words(opt, measured['linear_spectral_radius_zn'])}.")
    runs = [("GPC-PID", rg, GPC_COLOR), (zn.name, rz, ZN_COLOR)]
    figs = [Figure("fig09_e7_noise", f"E7: measurement noise, variance {opt.noise_variance:g} "
                   f"deg² ({opt.condition} altitude)",
                   [roll_panel("true roll angle", runs, [gpc, zn]),
                    command_panel("fin command", plant, "fin", runs),
                    command_panel("thruster valve command", plant, "thruster", runs)],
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
        better, note, f"variance of r - roll from {tv:g} s GPC "
        f"{fmt(vg['tracking_error_variance'])} vs ZN {fmt(vz['tracking_error_variance'])} deg²"),
        figs, [tab, gains_table([gpc, zn], "E7 controllers", plant)])


def experiment_e8(opt: ReproduceOptions) -> ExperimentResult:
    nominal, gpc, zn = _pair(opt)
    u = opt.uncertainty
    variants = []
    for par in ("A1", "A2"):
        for tag, f in (("-", 1 - u), ("0", 1.0), ("+", 1 + u)):
            variants.append((par, tag, nominal.replace(**{par: getattr(nominal, par) * f})))
    cases = [make_case(pl, c, opt, label=f"{c.name} {par}{tag}") for c in (gpc, zn)
             for par, tag, pl in variants]
    runs = simulate_cases(cases, opt)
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
            + "; ".join(f"{par}: GPC {fmt(measured[f'overshoot_pct_spread_{par}_gpc'])} / "
                        f"{fmt(measured[f'settling_time_s_spread_{par}_gpc'])}, ZN "
                        f"{fmt(measured[f'overshoot_pct_spread_{par}_zn'])} / "
                        f"{fmt(measured[f'settling_time_s_spread_{par}_zn'])}"
                        for par in ("A1", "A2"))
            + f". Criterion: GPC settles everywhere and ZN's spread is larger in both metrics for "
              f"both parameters: {'met' if holds else 'not met'}. "
            + ("In overshoot alone the GPC-PID's spread is the smaller for both parameters. "
               if ov_gpc_smaller else "")
            + "Ms over the six plants: GPC "
            f"{fmt(min(measured['ms_by_variant_gpc'].values()), 3)}-"
            f"{fmt(max(measured['ms_by_variant_gpc'].values()), 3)}, ZN "
            f"{fmt(min(measured['ms_by_variant_zn'].values()), 3)}-"
            f"{fmt(max(measured['ms_by_variant_zn'].values()), 3)}. "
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
                [roll_panel("roll angle", fam, [ctl]),
                 command_panel("fin command", nominal, "fin", fam),
                 command_panel("thruster valve command", nominal, "thruster", fam)],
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
        note, f"GPC-PID {'settles' if gpc_ok else 'does NOT settle'} on all six plants; ZN's "
        f"spread of overshoot and settling {'is' if zn_more else 'is NOT'} larger for A1 and "
        f"A2 (GPC Ms {fmt(min(measured['ms_by_variant_gpc'].values()), 3)}-"
        f"{fmt(max(measured['ms_by_variant_gpc'].values()), 3)})"), figs,
        [tab, gains_table([gpc, zn], "E8 controllers", nominal)])
