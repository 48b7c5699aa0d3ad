"""E3 and E4: the move weight R of a channel against the control energy, at high and at low
altitude (the paper's Tables 3 and 4)."""

from __future__ import annotations

import itertools
import math
from typing import Any

from gpcpid.defaults import DEFAULT_R
from gpcpid.plant.roll import RollPlant, condition
from gpcpid.report.claims import Claim, ExperimentResult, NotApplicable, ResultTable
from gpcpid.report.experiments.cases import make_case, simulate_cases
from gpcpid.report.experiments.controllers import (
    controller_from_design,
    design_for,
    gpc_controller,
)
from gpcpid.report.experiments.presentation import (
    GPC_COLOR,
    design_words,
    energy_words,
    fmt,
    record_robustness,
)
from gpcpid.report.figures import Figure, Panel, Series
from gpcpid.report.metrics import energies, step_metrics
from gpcpid.report.options import ReproduceOptions

__all__ = ["experiment_e3", "experiment_e4"]

_CHANNELS = ("thruster", "fin")


def _sweep_data(opt: ReproduceOptions, plant: RollPlant, manual: bool, xs: list[float],
                paper_R: dict[str, float]) -> tuple[dict[str, dict[str, list[Any]]],
                                                    dict[str, float]]:
    """Run the sweep of each channel's R (manual weights) or move-weight factor (automatic
    ones) and the paper's R: per channel the swept values and, at each, both energies, IAE, Ms
    and stability; and each channel's energy at the paper's R."""
    chans = ("fin", "thruster")
    cases, meta, ctls = [], [], []
    for ch in _CHANNELS:
        for x in xs:
            # automatic weights: only the ratio R_thruster/R_fin matters (the search rescales
            # both), so "R_fin x f" is the ratio 1/f
            mw = (1.0, float(x) if ch == "thruster" else 1.0 / float(x))
            ctl = gpc_controller(plant, opt, chans, p=opt.p_compare, m=opt.m_compare,
                                 **({"R": {ch: x}} if manual else {"move_weights": mw}))
            cases.append(make_case(plant, ctl, opt, label=f"{ch} R={x:g}"))
            meta.append((ch, x))
            ctls.append(ctl)
    # the paper's R exist only in the paper's literal loop (manual weights)
    man = opt.replace(weights="manual", allocation=None)
    paper_ctl = {ch: gpc_controller(plant, man, chans, p=opt.p_compare, m=opt.m_compare,
                                    R={ch: paper_R[ch]}) for ch in _CHANNELS}
    cases += [make_case(plant, paper_ctl[ch], opt, label=f"paper R_{ch}") for ch in paper_ctl]
    runs = simulate_cases(cases, opt)
    paper_runs = dict(zip(paper_ctl, runs[len(meta):], strict=True))
    data: dict[str, dict[str, list[Any]]] = {ch: {"x": [], "fin": [], "thruster": [],
                                                  "iae": [], "ms": [], "stable": []}
                                             for ch in _CHANNELS}
    for (ch, x), run, ctl in zip(meta, runs, ctls, strict=False):
        en = energies(run, opt)
        rob = ctl.robustness(plant)
        data[ch]["x"].append(x)
        data[ch]["fin"].append(en["energy_fin"])
        data[ch]["thruster"].append(en["energy_thruster"])
        data[ch]["iae"].append(step_metrics(run, opt)["iae"])
        data[ch]["ms"].append(rob["ms"])
        data[ch]["stable"].append(rob["stable"])
    at_paper = {ch: energies(paper_runs[ch], opt)[f"energy_{ch}"] for ch in _CHANNELS}
    return data, at_paper


def _falls(e: list[float]) -> bool:
    """Whether the energies ``e`` fall monotonically (all finite)."""
    return all(math.isfinite(a) and math.isfinite(b) and b <= a * (1 + 1e-9) + 1e-12
               for a, b in itertools.pairwise(e))


def _sweep_figure(opt: ReproduceOptions, eid: str, cond: str, table: str, manual: bool,
                  data: dict[str, dict[str, list[Any]]], paper_R: dict[str, float],
                  paper_E: dict[str, float]) -> Figure:
    xlab = "R_{ch} (move weight)" if manual else "factor on the relative move weight of {ch}"
    panels = []
    for ch in _CHANNELS:
        d = data[ch]
        ser = [Series("thruster energy", d["x"], d["thruster"], color="tab:purple", style="o-"),
               Series("fin energy", d["x"], d["fin"], color=GPC_COLOR, style="s-")]
        if manual:
            ser.append(Series(f"paper ({table}), {ch}", [paper_R[ch]], [paper_E[ch]],
                              color="k", kind="marker"))
        panels.append(Panel(f"sweep R_{ch} (other weights fixed)", xlab.format(ch=ch),
                            f"energy [{_energy_unit(opt)}]", ser, logx=True, logy=True))
    return Figure(f"fig_{eid.lower()}_energy_{cond}", f"{eid}: move weight R against control "
                  f"energy, {cond} altitude", panels, paper=table,
                  caption=f"Energy ({energy_words(opt)}) of each channel as one channel's R is "
                          "swept" + ("; the black dot is the paper's value (its own, undefined, "
                                     "energy measure)." if manual else
                                     " around the library's automatic design."))


def _sweep_tables(eid: str, cond: str, table: str, manual: bool,
                  data: dict[str, dict[str, list[Any]]], at_paper: dict[str, float],
                  paper_R: dict[str, float], paper_E: dict[str, float]) -> list[ResultTable]:
    lab = "R_{ch}={x:g}" if manual else "R_{ch} x {x:g}"
    rows = []
    for ch in _CHANNELS:
        d_ = data[ch]
        for x, fe, te, iae, ms, st in zip(d_["x"], d_["fin"], d_["thruster"], d_["iae"],
                                          d_["ms"], d_["stable"], strict=True):
            rows.append((lab.format(ch=ch, x=x), fmt(fe), fmt(te), fmt(iae), fmt(ms),
                         "yes" if st else "no"))
    tab = ResultTable(f"{eid}: energy against R ({cond} altitude), with each loop's Ms",
                ("sweep", "fin energy", "thruster energy", "IAE [deg·s]", "Ms", "stable"),
                tuple(rows))
    tab2 = ResultTable(f"{eid}: at the paper's R (paper's literal loop, manual weights), "
                       "beside the "
                 f"paper ({table})", ("case", "paper", "measured"),
                 ((f"thruster energy at R_thruster={paper_R['thruster']:g}",
                   str(paper_E["thruster"]), fmt(at_paper["thruster"])),
                  (f"fin energy at R_fin={paper_R['fin']:g}", str(paper_E["fin"]),
                   fmt(at_paper["fin"]))))
    return [tab2, tab]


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
    data, at_paper = _sweep_data(opt, plant, manual, xs, paper_R)
    paper = {f"energy_thruster_at_R_thruster_{paper_R['thruster']:g}": paper_E["thruster"],
             f"energy_fin_at_R_fin_{paper_R['fin']:g}": paper_E["fin"],
             "energy_decreases_with_R": True}
    mt, mf = _falls(data["thruster"]["thruster"]), _falls(data["fin"]["fin"])
    xname = "R_swept" if manual else "move_weight_factor_swept"
    measured = {f"energy_thruster_at_R_thruster_{paper_R['thruster']:g}": at_paper["thruster"],
                f"energy_fin_at_R_fin_{paper_R['fin']:g}": at_paper["fin"],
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
        record_robustness(measured, controller_from_design(base_d, opt).robustness(plant))
    holds = mt and mf
    ms_txt = "; ".join(f"R_{ch}: Ms {fmt(min(data[ch]['ms']), 3)}-{fmt(max(data[ch]['ms']), 3)}"
                       for ch in _CHANNELS)
    if manual:
        setup = (f"{cond.capitalize()} altitude, manual weights (the paper's literal loop), the "
                 f"other channel's R fixed at its default (fin {defaults['fin']:g}, thruster "
                 f"{defaults['thruster']:g})")
    else:
        setup = (f"{cond.capitalize()} altitude, the library's default design "
                 f"({design_words(base_d)}); one actuator's relative move weight "
                 f"(`move_weights`) multiplied by {', '.join(f'{x:g}' for x in xs)} and the "
                 "weights searched again for the same Ms target, so every point is compared "
                 "at the same robustness (only the ratio R_thruster/R_fin matters: the search "
                 "rescales both, so the two sweeps are mirror images of one sweep of that "
                 "ratio)")
    note = (f"{setup}; energy = {energy_words(opt)}. Thruster energy "
            f"{'falls monotonically' if mt else 'does NOT fall monotonically'} as R_thruster "
            f"grows; fin energy {'falls monotonically' if mf else 'does NOT fall monotonically'}"
            f" as R_fin grows ({ms_txt}). At the paper's R (in the paper's literal loop, manual "
            f"weights, the only loop where its R values mean something): thruster "
            f"{fmt(at_paper['thruster'])} (paper {paper_E['thruster']}), fin "
            f"{fmt(at_paper['fin'])} (paper {paper_E['fin']}). The absolute values differ: the "
            "paper's energy definition and Q are not given, and our Q is normalised by the "
            "channel gain, so the same R does not mean the same loop as in the paper.")
    reason = (f"energy {'falls' if mt else 'does NOT fall'} with R_thruster and "
              f"{'falls' if mf else 'does NOT fall'} with R_fin; at the paper's R: thruster "
              f"{fmt(at_paper['thruster'])} (paper {paper_E['thruster']}), fin "
              f"{fmt(at_paper['fin'])} (paper {paper_E['fin']})")
    fig = _sweep_figure(opt, eid, cond, table, manual, data, paper_R, paper_E)
    return ExperimentResult(
        eid, f"R against control energy, {cond} altitude", Claim(
            eid, f"{cond.capitalize()} altitude: a larger move weight R of a channel gives less "
            f"energy in that channel ({table}: R_thruster={paper_R['thruster']:g} -> "
            f"{paper_E['thruster']}, R_fin={paper_R['fin']:g} -> {paper_E['fin']}).", paper,
            measured, holds, note, reason), [fig],
        _sweep_tables(eid, cond, table, manual, data, at_paper, paper_R, paper_E))


def _energy_unit(opt: ReproduceOptions) -> str:
    return {"integral": "deg²·s", "mean": "deg²", "sum": "deg²",
            "integral_rad": "rad²·s"}[opt.energy]


def experiment_e3(opt: ReproduceOptions) -> ExperimentResult:
    return _sweep(opt, "high", "E3", {"thruster": 250.0, "fin": 125.0},
                  {"thruster": 0.8315, "fin": 0.7702}, "Table 3")


def experiment_e4(opt: ReproduceOptions) -> ExperimentResult:
    return _sweep(opt, "low", "E4", {"thruster": 10000.0, "fin": 1000.0},
                  {"thruster": 0.4231, "fin": 0.4693}, "Table 4")
