"""Every controller on one scenario set: ``gpcpid compare``.

Controllers (:data:`gpcpid.compare.registry.CONTROLLERS`) are designed for the nominal
plant of ``condition`` and run on (:data:`SCENARIOS`):

``step``          the 20 deg step with the actuators' limits (``gpcpid simulate``'s default run)
``disturbance``   the same with the paper's input disturbances (1 deg fin, 0.3 deg thruster at
                  100 s)
``noise``         the same with sensor noise of variance 0.09 deg^2 (seed 0)
``A1-30`` ...     the same on the plant with ``A1`` or ``A2`` changed by -30 % / +30 %
``monte-carlo``   ``runs`` plants with ``A1`` and ``A2`` dispersed uniformly by +-30 % (the
                  draws of ``gpcpid campaign --seed 0``); medians and 95th percentiles

Each row carries the controller's linear-loop robustness on its own plant (the nominal; the
``A1-30`` ... rows: the perturbed plant; the Monte Carlo row: the nominal) (``ms``,
``mt``, gain / phase / delay margins at the sensor and at each actuator, the upper and lower
gain margins by name (``gm_upper_db_*``, ``gm_lower_db_*``) and the disk margins, skew 0
(``disk_alpha_*``, ``disk_gm_db_*``: the disk gain margin, ``+-`` that many dB, ``disk_pm_deg_*``;
``*_both_inputs``: the multiloop disk margin at both actuator inputs at once); for the MPC those
of its unconstrained law), its cost per sample and the time-optimal bound of the 20 deg step
(:func:`gpcpid.analysis.time_optimal.time_optimal`, on that row's plant): ``settling_ratio =
settling_time / time_optimal_s``.

Cost per sample: kernel controllers (PIDs, incremental and full-order GPC) run in the numba
kernel; their cost is the wall time per sample of one more step run (one run on the scalar
kernel, as ``gpcpid simulate`` runs it) WITH the plant update and the Python set-up
(controller and plant together: an upper bound of the controller's own cost). The MPC
runs in a Python loop (:mod:`gpcpid.sim.pyloop`); its cost is the controller's own
wall time per sample (Kalman update, shortcut test, OSQP when a constraint is active), median
and 99th percentile over the step, disturbance and noise runs, and the same in thread CPU
time (``cost_cpu_*``: what the controller needs when the machine is not shared). The MPC's
Monte Carlo uses the first :data:`MPC_MC_RUNS` draws (a QP per sample in Python: ~1 s per
run); its row says how many (``runs``). ``stable``: the linear loop's closed-loop
eigenvalues inside the unit circle (a saturating loop can settle even when its linear loop is
unstable, and the reverse); where it is unstable the row reports no settling time
(``settling_time``, ``settling_ratio``: empty, with a ``note``). ``statistic``: ``value`` (one
run) or ``median`` (the Monte Carlo row; its ``*_p95`` columns the 95th percentiles). With
``thruster="pwpf"`` the MPC is not run (the Python loop has the continuous valve only); its
rows say so.

Outputs: ``compare.csv`` (one row per controller and scenario, first column
``controller``), ``compare.md``, a self-contained ``compare.html`` (figures inlined) and the
overlay figures ``compare_step``, ``compare_disturbance``, ``compare_noise`` (PNG + SVG).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.analysis.time_optimal import time_optimal
from gpcpid.campaign.run import CampaignSpec, sample_runs
from gpcpid.compare.html_page import compare_html
from gpcpid.compare.registry import CONTROLLERS, LABELS, build, parse_controllers
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.controllers.linear import analyse
from gpcpid.defaults import DEFAULT_COMPARE_RUNS, DEFAULT_DURATION, DEFAULT_STEP
from gpcpid.errors import InputError, check_int_range
from gpcpid.files.outputs import locked_out, staged_dir
from gpcpid.plant import condition as make_condition
from gpcpid.plant.roll import CONDITIONS
from gpcpid.sim.pyloop import simulate_mpc
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

__all__ = ["COMPARE_FILES", "MPC_MC_RUNS", "SCENARIOS", "CompareOptions", "compute_comparison",
           "run_compare"]

SCENARIOS = ("step", "disturbance", "noise", "A1-30", "A1+30", "A2-30", "A2+30",
             "monte-carlo")
MPC_MC_RUNS = 5
FIGURES = ("compare_step", "compare_disturbance", "compare_noise")
COMPARE_FILES = ("compare.csv", "compare.md", "compare.html",
                 *[f"{f}.{e}" for f in FIGURES for e in ("png", "svg")])
_THRUSTERS = ("continuous", "pwpf")
_MAX_RUNS = 100_000


@dataclass(frozen=True)
class CompareOptions:
    """What ``gpcpid compare`` runs (module docstring). ``duration``: length of every run [s];
    ``step``: the reference step [deg]."""

    controllers: tuple[str, ...] | None = None
    thruster: str = "continuous"
    condition: str = "high"
    runs: int = DEFAULT_COMPARE_RUNS
    duration: float = DEFAULT_DURATION
    step: float = DEFAULT_STEP
    seed: int = 0
    noise_var: float = 0.09
    #: the plant to compare on (``gpcpid compare --vehicle``) instead of ``condition``'s
    #: (``condition`` is then its name)
    plant: Any = None

    def checked(self) -> CompareOptions:
        names = (list(CONTROLLERS) if self.controllers is None else
                 parse_controllers(",".join(self.controllers)))
        if self.thruster not in _THRUSTERS:
            raise InputError("--thruster", f"must be one of {list(_THRUSTERS)}", self.thruster)
        if self.plant is None and self.condition not in CONDITIONS:
            raise InputError("--condition", f"must be one of {list(CONDITIONS)}",
                             self.condition)
        check_int_range("--runs", self.runs, 1, _MAX_RUNS)
        if not (isinstance(self.duration, (int, float)) and 1.0 <= self.duration <= 2000.0):
            raise InputError("--duration", "must be a number of seconds in [1, 2000]",
                             self.duration)
        return CompareOptions(tuple(names), self.thruster, self.condition, int(self.runs),
                              float(self.duration), float(self.step), int(self.seed),
                              float(self.noise_var), self.plant)


@dataclass
class _Case:
    rows: list[dict[str, Any]] = field(default_factory=list)
    traces: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


def _scenario_plants(plant: Any) -> dict[str, Any]:
    return {"step": plant, "disturbance": plant, "noise": plant,
            "A1-30": plant.replace(A1=plant.A1 * 0.7), "A1+30": plant.replace(A1=plant.A1 * 1.3),
            "A2-30": plant.replace(A2=plant.A2 * 0.7), "A2+30": plant.replace(A2=plant.A2 * 1.3)}


_KEEP = ("settling_time", "overshoot", "rise_time", "iae", "ise", "steady_state_error",
         "error_variance", "energy_fin", "energy_thruster", "propellant_thruster",
         "max_abs_fin", "max_abs_thruster", "saturated_fin", "saturated_thruster",
         "steady_state_thruster", "limit_cycle_deg", "thruster_firings", "thruster_on_time_s",
         "thruster_min_pulse_s", "diverged")


def run_compare(out: str | Path, options: CompareOptions | None = None, *,
                progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run the comparison and write ``out`` (module docstring); returns the rows."""
    opt = (options or CompareOptions()).checked()
    say = progress or (lambda _msg: None)
    # the output rule and the lock before the work: a second compare on ``out`` is refused
    # at once, not after its own work
    with locked_out(out, "compare"):
        rows, figs = compute_comparison(opt, say)
        with staged_dir(out, "compare") as tmp:
            _write(tmp, rows, figs, opt)
    say(f"compare: wrote {out}/{{{','.join(COMPARE_FILES[:3])}, figures}}")
    return rows


def compute_comparison(opt: CompareOptions, say: Callable[[str], None]
                       ) -> tuple[list[dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
    """The comparison's rows (one per controller and scenario) and the step, disturbance and
    noise traces of the figures; ``say`` reports progress."""
    plant = make_condition(opt.condition) if opt.plant is None else opt.plant
    chans = ("fin", "thruster")
    plants = _scenario_plants(plant)
    t_opt = {k: time_optimal(p, opt.step, chans).time_s for k, p in plants.items()}
    t_opt["monte-carlo"] = t_opt["step"]
    ref = f"step:{opt.step:g}"
    sim_kw: dict[str, Any] = {"duration": opt.duration, "reference": ref}
    if opt.thruster == "pwpf":
        sim_kw["thruster"] = "pwpf"
    cache: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    figs: dict[str, dict[str, np.ndarray]] = {f: {} for f in FIGURES}
    names = list(opt.controllers or ())
    for ic, name in enumerate(names):
        t0 = time.perf_counter()
        say(f"compare: [{ic + 1}/{len(names)}] {name}: design")
        b = build(name, plant, noise_var=opt.noise_var, cache=cache)
        lin = analyse(b.linear, plant)
        base = {"controller": name, "label": b.label, **_robustness(lin)}
        if b.mpc is not None and opt.thruster == "pwpf":
            for sc in SCENARIOS:
                rows.append({**base, "scenario": sc, "runs": 0,
                             "time_optimal_s": t_opt[sc],
                             "note": "not run: the MPC's Python loop has the continuous "
                                     "valve only"})
            continue
        say(f"compare: [{ic + 1}/{len(names)}] {name}: scenarios")
        single = ["step", "noise", "A1-30", "A1+30", "A2-30", "A2+30"]
        if b.kernel:
            res = simulate([plants[s] for s in single], b.runnable,
                           noise_var=[opt.noise_var if s == "noise" else 0.0 for s in single],
                           seed=opt.seed, **sim_kw, **b.sim_kwargs)
            met = {s: res.metrics.run(i) for i, s in enumerate(single)}
            tr = {s: res.traces[i] for i, s in enumerate(single)}
            resd = simulate(plant, b.runnable, disturbances=Disturbances.paper(), **sim_kw,
                            **b.sim_kwargs)
            met["disturbance"] = resd.metrics.run(0)
            tr["disturbance"] = resd.traces[0]
            t_axis = res.t
            # cost per sample: one more run of the step on the scalar kernel (one run on
            # this thread, traces kept: the path of `gpcpid simulate`), plant included
            c0 = time.perf_counter()
            simulate(plant, b.runnable, **sim_kw, **b.sim_kwargs)
            per = (time.perf_counter() - c0) / res.t.size
            cost = {"cost_basis": "kernel loop incl. plant (wall)",
                    "cost_median_us": 1e6 * per, "cost_p99_us": 1e6 * per}
        else:
            met, tr, wall, cpu = {}, {}, [], []
            for s in [*single, "disturbance"]:
                dist = Disturbances.paper() if s == "disturbance" else None
                r, run = simulate_mpc(b.mpc, plants[s], duration=opt.duration, reference=ref,
                                        disturbances=dist, reference_model=None,
                                        noise_var=opt.noise_var if s == "noise" else 0.0,
                                        seed=opt.seed)
                met[s], tr[s] = r.metrics, r.traces
                if s in ("step", "disturbance", "noise"):
                    wall += run.solve_s
                    cpu += run.cpu_s
                t_axis = r.t
                say(f"compare: [{ic + 1}/{len(names)}] {name}: {s} ({run.osqp_calls} QPs)")
            w, c = np.array(wall) * 1e6, np.array(cpu) * 1e6
            cost = {"cost_basis": "controller only (wall; cpu in cost_cpu_*)",
                    "cost_median_us": float(np.median(w)),
                    "cost_p99_us": float(np.percentile(w, 99)),
                    "cost_cpu_median_us": float(np.median(c)),
                    "cost_cpu_p99_us": float(np.percentile(c, 99))}
        for s in [*single[:1], "disturbance", *single[1:]]:
            m = met[s]
            own = base if plants[s] is plant else {  # a perturbed plant: its own loop
                "controller": name, "label": b.label, **_robustness(analyse(b.linear,
                                                                            plants[s]))}
            row = {**own, "scenario": s, "runs": 1, "statistic": "value",
                   **{k: m.get(k, math.nan) for k in _KEEP}, "time_optimal_s": t_opt[s],
                   **cost}
            row["settling_ratio"] = _ratio(m.get("settling_time", math.nan), t_opt[s])
            rows.append(_no_settling_if_unstable(row))
        for f, s in zip(FIGURES, ("step", "disturbance", "noise"), strict=True):
            figs[f][name] = tr[s]
            figs[f]["t"] = t_axis
        # Monte Carlo
        n = opt.runs if b.kernel else min(opt.runs, MPC_MC_RUNS)
        say(f"compare: [{ic + 1}/{len(names)}] {name}: Monte Carlo, {n} runs")
        spec = CampaignSpec(plant=plant, controllers=_any_pids(b, plant), runs=opt.runs,
                            seed=opt.seed, uncertainty=0.3)
        draws = sample_runs(spec, 0, n)
        mc_plants = [plant.replace(A1=float(a), A2=float(c))
                     for a, c in zip(draws["A1"], draws["A2"], strict=True)]
        if b.kernel:
            # (the scalar kernel on this thread, as the traced rows above: the lane kernel
            # would save a few seconds here and costs ~2 min of compile on a cold start, the
            # threaded scalar one ~2 s per controller kind; docs/performance.md)
            mres = simulate(mc_plants, b.runnable, record=False, kernel="scalar", **sim_kw,
                            **b.sim_kwargs)
            cols = mres.metrics.columns()
        else:
            ms_ = [simulate_mpc(b.mpc, p, duration=opt.duration, reference=ref,
                                  reference_model=None)[0].metrics for p in mc_plants]
            cols = {k: np.array([m.get(k, math.nan) for m in ms_], dtype=float)
                    for k in _KEEP}
        rows.append(_no_settling_if_unstable(
            {**base, "scenario": "monte-carlo", "runs": n, "statistic": "median",
             **_mc_summary(cols, t_opt["step"]), "time_optimal_s": t_opt["step"], **cost}))
        say(f"compare: [{ic + 1}/{len(names)}] {name}: done in "
            f"{time.perf_counter() - t0:.1f} s")
    return rows, figs


_UNSTABLE_NOTE = ("settling time not reported where the linear loop is unstable (stable = "
                  "no): what settles there is a saturated loop or a limit cycle")


def _no_settling_if_unstable(row: dict[str, Any]) -> dict[str, Any]:
    """An unstable linear loop has no settling time (null, with a note): a saturating loop
    may come near the reference, but it does not settle as the linear loop would."""
    if row.get("stable") is False:
        for k in ("settling_time", "settling_time_p95", "settling_ratio"):
            if k in row:
                row[k] = math.nan
        row["note"] = _UNSTABLE_NOTE
    return row


def _any_pids(b: Any, plant: Any) -> dict[str, Any]:
    """Some PIDs for :class:`CampaignSpec` (only its draws are used here)."""
    return b.pids or {"fin": DiscretePid(PidGains(1.0, 0.0, 0.0), 0.01)}


def _ratio(a: float, b: float) -> float:
    return a / b if (math.isfinite(a) and math.isfinite(b) and b > 0) else math.nan


def _robustness(lin: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"stable": lin.stable, "ms": lin.ms, "mt": lin.mt}
    for where, mg in lin.margins.items():
        out[f"gm_db_{where}"] = mg.get("gain_db")
        out[f"pm_deg_{where}"] = mg.get("phase_deg")
        out[f"dm_s_{where}"] = mg.get("delay_s")
        out[f"gm_upper_db_{where}"] = mg.get("gain_upper_db")
        out[f"gm_lower_db_{where}"] = mg.get("gain_lower_db")
        for key, tag in (("disk", where), ("multiloop_disk", "both_inputs")):
            dk = mg.get(key)
            if dk:
                out[f"disk_alpha_{tag}"] = dk.get("alpha")
                out[f"disk_gm_db_{tag}"] = dk.get("gain_upper_db")
                out[f"disk_pm_deg_{tag}"] = dk.get("phase_deg")
    return out


def _rank(v: np.ndarray, q: float) -> float:
    """Nearest-rank quantile (no interpolation: an unsettled run's inf stays inf)."""
    if v.size == 0:
        return math.nan
    return float(np.sort(v)[max(0, math.ceil(q * v.size) - 1)])


def _mc_summary(cols: dict[str, np.ndarray], t_opt: float) -> dict[str, Any]:
    div = np.asarray(cols["diverged"], dtype=bool)
    out: dict[str, Any] = {"diverged": float(np.mean(div))}
    for k in ("settling_time", "overshoot", "iae", "energy_fin", "energy_thruster",
              "propellant_thruster", "steady_state_error", "limit_cycle_deg",
              "thruster_firings", "thruster_on_time_s"):
        v = np.asarray(cols.get(k, np.full(div.size, np.nan)), dtype=float)[~div]
        fin = v[np.isfinite(v)]
        if k == "settling_time":  # a run that has not settled counts as the worst
            fin = np.where(np.isfinite(v), v, np.inf)
        out[k] = _rank(fin, 0.5)
        out[f"{k}_p95"] = _rank(fin, 0.95)
    st = out["settling_time"]
    out["settling_ratio"] = _ratio(st, t_opt)
    out["settled_fraction"] = float(np.mean(np.isfinite(np.asarray(cols["settling_time"],
                                                                    dtype=float))))
    return out


# ---------------------------------------------------------------------------------- output
_MD_COLS = (("controller", "controller"), ("scenario", "scenario"), ("runs", "runs"),
            ("statistic", "statistic"),
            ("settling_time", "settling [s]"), ("settling_ratio", "/ bound"),
            ("overshoot", "overshoot [%]"), ("iae", "IAE"), ("error_variance", "err var"),
            ("energy_fin", "E fin"), ("energy_thruster", "E thr"),
            ("stable", "stable"), ("ms", "Ms"), ("gm_db_loop", "GM [dB]"),
            ("pm_deg_loop", "PM [deg]"), ("gm_upper_db_loop", "GM up [dB]"),
            ("gm_lower_db_loop", "GM down [dB]"), ("disk_gm_db_loop", "disk GM +- [dB]"),
            ("disk_gm_db_both_inputs", "both-input disk GM +- [dB]"),
            ("cost_median_us", "cost med [us]"), ("cost_p99_us", "cost p99 [us]"))


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    return str(v)


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    cols = ["controller"]
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols


def _markdown(rows: list[dict[str, Any]], opt: CompareOptions) -> str:
    lines = [f"# gpcpid compare: condition {opt.condition}, thruster {opt.thruster}", "",
             f"20-deg step ({opt.step:g} deg), {opt.duration:g} s runs; Monte Carlo "
             f"{opt.runs} runs (A1, A2 +-30 %, MPC: first {MPC_MC_RUNS}). `/ bound`: "
             "settling time over the time-optimal bound (both actuators at their limits). "
             "Cost: kernel controllers = kernel wall time per sample with the plant; MPC = "
             "the controller's own wall time (see compare.csv for CPU time). `statistic`: "
             "`value` of one run, or the `median` over the Monte Carlo runs (95th "
             "percentiles in compare.csv, `*_p95`). Ms and margins: of each row's own plant "
             "(the +-30 % rows: the perturbed plant; Monte Carlo: the nominal).", "",
             "| " + " | ".join(h for _, h in _MD_COLS) + " |",
             "|" + "---|" * len(_MD_COLS)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)) for k, _ in _MD_COLS) + " |")
    notes = sorted({r["note"] for r in rows if r.get("note")})
    if notes:
        lines += ["", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def _plot(path: Path, traces: dict[str, np.ndarray], title: str) -> None:
    import matplotlib  # heavy: matplotlib, only to draw

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traces["t"]
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for j, (name, tr) in enumerate((k, v) for k, v in traces.items() if k != "t"):
        c = f"C{j % 10}"
        axs[0].plot(t, tr[:, 1], color=c, lw=1.1, label=LABELS.get(name, name))
        axs[1].plot(t, tr[:, 4], color=c, lw=0.8)
        axs[2].plot(t, tr[:, 5], color=c, lw=0.8)
    first = next((v for k, v in traces.items() if k != "t"), None)
    if first is not None:
        axs[0].plot(t, first[:, 0], "k--", lw=0.8, label="reference")
    axs[0].set_ylabel("roll [deg]")
    axs[1].set_ylabel("u_fin [deg]")
    axs[2].set_ylabel("u_thruster [deg]")
    axs[2].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=3, loc="best")
    axs[0].set_title(title)
    for a in axs:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path.with_suffix(".png"), dpi=110)
    fig.savefig(path.with_suffix(".svg"))
    plt.close(fig)


def _write(tmp: Path, rows: list[dict[str, Any]], figs: dict[str, dict[str, np.ndarray]],
           opt: CompareOptions) -> None:
    cols = _columns(rows)
    with open(tmp / "compare.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r.get(c) for c in cols])
    md = _markdown(rows, opt)
    (tmp / "compare.md").write_text(md)
    for f in FIGURES:
        _plot(tmp / f, figs[f], f"{f.removeprefix('compare_')} ({opt.condition} altitude)")
    page = compare_html(rows, _MD_COLS, {f: ((tmp / f"{f}.png").read_bytes(), figs[f])
                                         for f in FIGURES}, LABELS,
                        title=f"gpcpid compare: condition {opt.condition}, thruster "
                              f"{opt.thruster}", intro=md.splitlines()[2], fmt=_fmt)
    (tmp / "compare.html").write_text(page)
