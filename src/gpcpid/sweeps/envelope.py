"""Flight-envelope sweep: a gain schedule over a grid of flight conditions, simulated.

At every point of a 2-D grid the GPC-based PID is designed anew (:func:`~gpcpid.gpc.autopilot.
design_autopilot`), once with both actuators and once with the fin alone, the loop is analysed
on the full-order plant (closed-loop spectral radius, margins at the sensor with the exact
delay) and both designs are simulated on the nonlinear loop (saturations, delays, sensor) with
the project's simulator.

Every point is the library's default design: automatic weights with the specification of
``gpcpid design`` (sensor noise, noise cap, MIL-F-9490D margins, overshoot cap, the measurement
filter designed with the weights; ``SweepConfig``'s ``ms``, ``sensor_noise``, ``noise_cap``,
``margins``, ``overshoot`` and ``filter_tf`` change it for every point).
``weights="manual"`` (only when asked) designs every point with the paper's manual weights
(``R_fin``, ``R_thruster``: 125, 250 unless given; horizons 30, 6), as before issue 20. A
point whose design misses the specification is kept with its best design and flagged
(:mod:`gpcpid.sweeps.point_design`): columns ``{design}_weights`` (``auto``,
``auto-nominal``, ``auto-relaxed``, ``manual``, ``manual-fallback``), ``{design}_meets_spec`` and
``{design}_spec_reason`` in ``sweep.csv`` and ``schedule.csv``, an X on the heat maps, the
counts in ``sweep.json`` (``spec_misses``, ``design_kinds``); ``gpcpid export --schedule``
refuses such a schedule unless told otherwise. The simulations run each point's whole design
(its reference model and feedforward included); the exported schedule runs the PIDs and the
measurement filter only (docs/flight-code.md).

Grids
    ``aero``: ``A1 x A2`` (``KA3`` fixed).
    ``physical``: dynamic pressure ``qbar`` [Pa] x speed ``V`` [m/s] through
    :func:`~gpcpid.plant.roll.from_physical` with the fixed airframe :data:`PHYSICAL_DEFAULTS`
    (``S = 0.05 m^2``, ``d = 0.25 m``, ``Ixx = 10 kg m^2``, ``Cl_omega = -20``,
    ``Cl_delta_a = 0.16``, thruster arm 0.35 m, force gain 10): ``A1 = 2e-4 qbar``,
    ``A2 = 0.003125 qbar / V``, ``KA3 = 0.35``. These coefficients are not data of a particular
    vehicle; they were chosen so that the default grid (``qbar`` 100 Pa .. 100 kPa, ``V``
    150 .. 900 m/s) spans the paper's high- and low-altitude values of ``A1`` (0.02 .. 20).
    With ``vehicle`` (a :class:`gpcpid.plant.vehicle.Vehicle`), the vehicle's plant at every
    ``(qbar, speed)`` point instead (:mod:`gpcpid.sweeps.flight_envelope`; ``gpcpid sweep
    --vehicle F --trajectory T`` spans a trajectory's envelope).

Axes are written ``LO:HI:N`` (linear) or ``LO:HI:N:log`` (geometric).

``thruster = "pwpf"`` simulates every design with the on/off valve and its PWPF modulator
(``pwpf`` settings; the designs stay those of the continuous valve); the columns
``*_limit_cycle_deg``, ``*_thruster_firings``, ``*_thruster_on_time_s``,
``*_propellant_thruster`` are in ``sweep.csv`` either way (the valve ones NaN for the
continuous valve). The sweep over the modulator's own settings is :mod:`gpcpid.sweeps.pwpf`.

What "the fin alone cannot hold the loop" means here (column ``fin_fails``): the fin-only design
is unstable on the full-order linear plant (closed-loop spectral radius >= 1), or its
nonlinear simulation (step of ``step`` degrees, saturations on, ``duration`` seconds) diverges
(the simulator stopped it), or it tracks markedly worse than the two-actuator loop designed for
the same point: ``IAE_fin > 2 IAE_both`` (:data:`IAE_RATIO`). The relative test is used because
the designs' own integral tails are slow (an absolute end-of-run error bound would flag the
two-actuator loop as well and say nothing about the fin). ``both_fails`` flags the two-actuator
design by the first two tests.

Margins are those of :mod:`gpcpid.analysis.margins` for the loop broken at the sensor: the gain
margin
is taken at the lowest phase crossover, so at very low roll damping (``A2`` near 0, reached by
the physical grid at low ``qbar`` and high ``V``) it is negative for a loop that is stable but
conditionally so (a gain *reduction* of that many dB destabilises it); ``*_stable`` (the
closed-loop spectral radius on the full-order plant) is the stability verdict.

Outputs in ``DIR``: ``sweep.csv`` (every number, one row per point), ``schedule.csv`` (the gain
schedule: the grid coordinates, ``A1, A2, KA3`` and the PID gains ``kp, ki, kd, tf`` of every
channel of both designs with the set-point weight ``b``, the post-filter coefficient ``post``,
the pair mode's ``overflow``, ``derivative_on``, ``anti_windup`` and the measurement filter's
``filter_tf`` of the controller that runs, and the specification columns above; ``gpcpid
export --schedule`` turns it into C), ``heatmaps.png`` (margins, IAE, fin share of the
actuation energy, fin-alone region; an X where the design misses the specification) and
``sweep.json`` (the sweep's definition and a summary).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import multiprocessing as mp
import os
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gpcpid.analysis.margins import loop_margins_multi
from gpcpid.control.pwpf import THRUSTER_MODELS, PwpfSettings
from gpcpid.defaults import DEFAULT_DURATION, DEFAULT_MS, DEFAULT_STEP, DEFAULT_TS
from gpcpid.errors import InputError, check_finite, check_positive
from gpcpid.files.jsonio import write_json
from gpcpid.files.outputs import staged_dir
from gpcpid.gpc.spec import WEIGHT_MODES, check_ms, resolve_filter_tf, resolve_specification
from gpcpid.plant.roll import RollPlant, from_physical
from gpcpid.sim.simulate import resolve_controllers
from gpcpid.sim.simulate import simulate as run_simulation
from gpcpid.sweeps.flight_envelope import schedule_along, vehicle_plant
from gpcpid.sweeps.point_design import DESIGN_KINDS, design_point

__all__ = [
    "PHYSICAL_DEFAULTS",
    "Axis",
    "SweepConfig",
    "design_failures",
    "parse_axis",
    "plot_sweep",
    "run_sweep",
    "spec_misses",
    "sweep_point",
]

PHYSICAL_DEFAULTS: dict[str, float] = {"S": 0.05, "d": 0.25, "Ixx": 10.0, "Cl_omega": -20.0,
                                       "Cl_delta_a": 0.16, "arm": 0.35, "force_gain": 10.0}
ACTUATORS = {"both": ("fin", "thruster"), "fin": ("fin",)}
IAE_RATIO = 2.0  # fin alone fails when IAE_fin > IAE_RATIO * IAE_both
MAX_POINTS = 10_000


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``n`` values from ``lo`` to ``hi``, linear or geometric."""

    name: str
    lo: float
    hi: float
    n: int
    log: bool = False

    def values(self) -> np.ndarray:
        if self.n == 1:
            return np.array([self.lo])
        if self.log:
            return np.geomspace(self.lo, self.hi, self.n)
        return np.linspace(self.lo, self.hi, self.n)

    def spec(self) -> str:
        return f"{self.lo:g}:{self.hi:g}:{self.n}" + (":log" if self.log else "")


def parse_axis(name: str, text: str, *, positive: bool = True) -> Axis:
    """``"LO:HI:N"`` or ``"LO:HI:N:log"`` -> :class:`Axis` (raises :class:`InputError`)."""
    allowed = "must be LO:HI:N or LO:HI:N:log with LO <= HI, 1 <= N <= 100"
    parts = str(text).split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
        raise InputError(name, allowed, text)
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise InputError(name, allowed, text) from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or not 1 <= n <= 100:
        raise InputError(name, allowed, text)
    log = len(parts) == 4
    if (positive or log) and lo <= 0:
        raise InputError(name, "values must be > 0" + (" for a log axis" if log else ""), text)
    return Axis(name=name, lo=lo, hi=hi, n=n, log=log)


@dataclass(frozen=True)
class SweepConfig:
    """Everything that defines a sweep (see the module docstring)."""

    grid: str  # "aero" or "physical"
    x: Axis  # A1 or qbar
    y: Axis  # A2 or speed
    KA3: float = 0.35
    p: int | None = None
    m: int | None = None
    Ts: float = DEFAULT_TS
    R_fin: float | None = None
    R_thruster: float | None = None
    duration: float = DEFAULT_DURATION
    step: float = DEFAULT_STEP
    physical: tuple[tuple[str, float], ...] = tuple(sorted(PHYSICAL_DEFAULTS.items()))
    thruster: str = "continuous"
    pwpf: Any = None
    weights: str = "auto"
    ms: float = DEFAULT_MS
    sensor_noise: float | None = None
    noise_cap: float | None = None
    margins: str | None = None
    overshoot: float | str | None = None
    filter_tf: float | str | None = None
    vehicle: Any = None
    vehicle_file: str | None = None
    trajectory_file: str | None = None
    reserve: float = 1.0  # each node designed to specification().tightened(reserve)

    def __post_init__(self) -> None:
        if self.grid not in ("aero", "physical"):
            raise InputError("grid", "must be 'aero' or 'physical'", self.grid)
        if self.vehicle is not None and self.grid != "physical":
            raise InputError("grid", "a vehicle's sweep is over (qbar, speed): the physical "
                             "grid")
        check_positive("Ts", self.Ts)
        check_positive("duration", self.duration)
        if self.weights not in WEIGHT_MODES:
            raise InputError("weights", f"must be one of {list(WEIGHT_MODES)}", self.weights)
        for name in ("R_fin", "R_thruster"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
                if self.weights == "auto":
                    raise InputError("weights", f"'auto' chooses the weights itself; {name} "
                                     "needs weights='manual'")
        check_ms(self.ms)
        # the specification every point is designed (auto) or checked (manual) against
        self.specification()
        resolve_filter_tf(self.filter_tf, self.weights)
        if check_finite("step", self.step) == 0:
            raise InputError("step", "must be non-zero", self.step)
        if self.duration / self.Ts > 1e6:
            raise InputError("duration", "at most 1e6 samples per run", self.duration)
        if self.x.n * self.y.n > MAX_POINTS:
            raise InputError("grid", f"at most {MAX_POINTS} points", self.x.n * self.y.n)
        if self.thruster not in THRUSTER_MODELS:
            raise InputError("--thruster", f"must be one of {list(THRUSTER_MODELS)}",
                             self.thruster)
        if self.thruster == "pwpf" and self.pwpf is None:
            object.__setattr__(self, "pwpf", PwpfSettings())
        if self.thruster == "continuous" and self.pwpf is not None:
            raise InputError("--thruster", "modulator settings need --thruster pwpf")
        if self.weights == "manual" and self.reserve != 1.0:
            raise InputError("--spec-reserve", "applies to automatic weights only (manual "
                             "designs have no specification to tighten)", self.reserve)
        self.specification().tightened(self.reserve)  # (checks the factor)

    def specification(self) -> Any:
        """The :class:`gpcpid.analysis.specification.LoopSpecification` of every point."""
        return resolve_specification(ms=self.ms, mt=None, sensor_noise=self.sensor_noise,
                                     noise_cap=self.noise_cap, margins=self.margins,
                                     overshoot=self.overshoot)

    def plant_at(self, point: dict[str, Any]) -> RollPlant:
        """The plant the point is designed for: the vehicle's at ``(qbar, speed)``
        (:mod:`gpcpid.sweeps.flight_envelope`), else ``RollPlant(A1, A2, KA3)`` with the
        default actuators and sensor."""
        if self.vehicle is not None:
            return vehicle_plant(self.vehicle, point["qbar"], point["speed"])
        return RollPlant(A1=point["A1"], A2=point["A2"], KA3=point["KA3"], name="custom")

    def to_dict(self) -> dict[str, Any]:
        veh = self.vehicle
        d = asdict(dataclasses.replace(self, vehicle=None))
        d["vehicle"] = None if veh is None else veh.name
        d["x"], d["y"] = self.x.spec(), self.y.spec()
        d["physical"] = dict(self.physical) if veh is None else None  # (the vehicle's instead)
        if self.pwpf is not None:
            d["pwpf"] = self.pwpf.to_dict()
        return d

    def points(self) -> list[dict[str, Any]]:
        """Grid points with their plant coefficients, row-major in ``(iy, ix)``."""
        phys = dict(self.physical)
        out = []
        for iy, yv in enumerate(self.y.values()):
            for ix, xv in enumerate(self.x.values()):
                if self.grid == "aero":
                    A1, A2, KA3 = float(xv), float(yv), float(self.KA3)
                elif self.vehicle is not None:
                    pl = vehicle_plant(self.vehicle, float(xv), float(yv))
                    A1, A2, KA3 = pl.A1, pl.A2, pl.KA3
                else:
                    pl = from_physical(qbar=float(xv), V=float(yv), **phys)
                    A1, A2, KA3 = pl.A1, pl.A2, pl.KA3
                out.append({"ix": ix, "iy": iy, self.x.name: float(xv), self.y.name: float(yv),
                            "A1": A1, "A2": A2, "KA3": KA3})
        return out


def _loop_margins(design: Any) -> dict[str, float]:
    """Margins of the loop broken at the sensor (exact delay), coarse grid of 4000 points."""
    import control  # heavy: python-control, only for the exact margins

    branches = []
    for ch, cd in design.channels.items():
        _, (ny, dy) = cd.controller_coefficients()
        G, L = design.plant.channel(ch)
        branches.append((control.tf(ny, dy, design.Ts), G, L))
    return loop_margins_multi(branches, design.Ts, n=4000).to_dict()


def _nan_margins() -> dict[str, float]:
    return {"gain_db": math.nan, "phase_deg": math.nan, "delay_s": math.nan}


# simulation adapter: (plant, [designs], cfg) -> one metrics dict per design with at least
# iae, energy_fin, energy_thruster, diverged, steady_state_error, overshoot
Simulator = Callable[[Any, list[Any], SweepConfig], list[dict[str, Any]]]


def _simulate_default(plant: Any, designs: list[Any], cfg: SweepConfig) -> list[dict[str, Any]]:
    """The project's simulator, one batch per point: a step of ``cfg.step`` degrees for
    ``cfg.duration`` seconds, saturations on, no noise, no disturbance."""
    kw: dict[str, Any] = ({"thruster": "pwpf", "pwpf": cfg.pwpf} if cfg.thruster == "pwpf"
                          else {})
    res = run_simulation([plant] * len(designs), list(designs), duration=cfg.duration,
                   reference=f"step:{cfg.step:g}", record=False, **kw)
    return [res.metrics.run(i) for i in range(len(designs))]


def sweep_point(point: dict[str, Any], cfg: SweepConfig,
                simulate: Simulator | None = None) -> dict[str, Any]:
    """Design (both actuators, fin alone), analyse and simulate one grid point."""
    sim = simulate or _simulate_default
    plant = cfg.plant_at(point)
    row = dict(point)
    designs: dict[str, Any] = {}
    for tag, acts in (("both", "both"), ("fin", "fin")):
        row[f"{tag}_design_error"] = ""
        try:
            kept = design_point(plant, acts, cfg)
            d = kept.design
            sr = float(d.spectral_radius)
        except (InputError, np.linalg.LinAlgError, ValueError) as e:
            row[f"{tag}_design_error"] = str(e)
            row[f"{tag}_spectral_radius"] = math.nan
            row[f"{tag}_stable"] = False
            row.update({f"{tag}_weights": "", f"{tag}_meets_spec": False,
                        f"{tag}_spec_reason": "no design: " + " ".join(str(e).split())})
            row.update({f"{tag}_{k}": v for k, v in _nan_margins().items()})
            continue
        designs[tag] = d
        row[f"{tag}_spectral_radius"] = sr
        row[f"{tag}_stable"] = bool(sr < 1.0)
        row[f"{tag}_weights"] = kept.kind
        row[f"{tag}_meets_spec"] = bool(kept.meets_spec)
        row[f"{tag}_spec_reason"] = kept.reason
        try:
            mg = _loop_margins(d)
        except (InputError, ValueError, np.linalg.LinAlgError):
            mg = _nan_margins()
        for k in ("gain_db", "phase_deg", "delay_s"):
            row[f"{tag}_{k}"] = float(mg[k])
        for ch in ACTUATORS[tag]:
            row.update(_channel_columns(tag, ch, d))
            # the command's limits (the plant's actuator; the vehicle's rate limit or none)
            row[f"{tag}_{ch}_u_limit"] = float(plant.actuator(ch).limit)
            rates = {} if cfg.vehicle is None else cfg.vehicle.rate_limits
            row[f"{tag}_{ch}_rate_limit"] = float(rates.get(ch, math.inf))
    tags = list(designs)
    mets = sim(plant, [designs[t] for t in tags], cfg) if tags else []
    for tag in ("both", "fin"):
        if tag not in designs:
            row[f"{tag}_diverged"] = True
            row[f"{tag}_fin_share"] = math.nan
            row[f"{tag}_fails"] = True
            continue
        m = mets[tags.index(tag)]
        for k in SIM_COLUMNS:
            v = m.get(k, math.nan)  # (a custom simulator may leave out the valve metrics)
            row[f"{tag}_{k}"] = bool(v) if k == "diverged" else float(v)
        ef, et = float(m["energy_fin"]), float(m["energy_thruster"])
        row[f"{tag}_fin_share"] = (ef / (ef + et) if math.isfinite(ef + et) and ef + et > 0
                                   else math.nan)
        row[f"{tag}_fails"] = bool(not row[f"{tag}_stable"] or bool(m["diverged"]))
    if "both" in designs and "fin" in designs and not row["fin_fails"]:
        ratio = row["fin_iae"] / row["both_iae"] if row["both_iae"] > 0 else math.inf
        row["fin_fails"] = bool(ratio > IAE_RATIO)
    row["iae_ratio_fin_both"] = (row.get("fin_iae", math.inf) / row["both_iae"]
                                 if row.get("both_iae", 0) > 0 else math.nan)
    return row


def _channel_columns(tag: str, ch: str, d: Any) -> dict[str, Any]:
    """The schedule's columns of one channel of a point's design: the PID gains, and of the
    controller the simulator runs the set-point weight ``b``, the post filter, the pair
    mode's overflow, the derivative's input and the anti-windup (``gpcpid export
    --schedule`` needs them to reproduce it), and the measurement filter's ``Tf`` (a column
    only where a design has a filter: a sweep of designs without one writes the files of
    before the filter existed)."""
    out: dict[str, Any] = {}
    for gk in ("kp", "ki", "kd", "tf"):
        out[f"{tag}_{ch}_{gk}"] = (float(getattr(d.channels[ch].gains, gk))
                                   if ch in d.channels else math.nan)
    run_pid = resolve_controllers(d).get(ch)
    out[f"{tag}_{ch}_b"] = float(run_pid.setpoint_weight) if run_pid else math.nan
    out[f"{tag}_{ch}_post"] = float(run_pid.post) if run_pid else math.nan
    out[f"{tag}_{ch}_overflow"] = float(run_pid.overflow) if run_pid else math.nan
    out[f"{tag}_{ch}_derivative_on"] = run_pid.derivative_on if run_pid else ""
    out[f"{tag}_{ch}_anti_windup"] = run_pid.anti_windup if run_pid else ""
    if run_pid is not None and run_pid.gains.filter_tf > 0:
        out[f"{tag}_{ch}_filter_tf"] = float(run_pid.gains.filter_tf)
    return out


SPEC_COLUMNS = ("weights", "meets_spec", "spec_reason")
"""Per design (``both_``, ``fin_``): how it was made (:data:`gpcpid.sweeps.point_design.
DESIGN_KINDS`), whether it meets the specification and the first constraint it misses."""

SIM_COLUMNS = ("iae", "ise", "overshoot", "rise_time", "settling_time", "steady_state_error",
               "energy_fin", "energy_thruster", "max_abs_fin", "max_abs_thruster",
               "saturated_fin", "saturated_thruster", "diverged", "limit_cycle_deg",
               "thruster_firings", "thruster_on_time_s", "propellant_thruster")


def _task(args: tuple[dict[str, Any], SweepConfig]) -> dict[str, Any]:
    warnings.simplefilter("ignore")  # numerical warnings of a worker are not output
    with np.errstate(all="ignore"):
        return sweep_point(*args)


def run_sweep(out: str | os.PathLike[str], cfg: SweepConfig, *, workers: int = 1,
              progress: bool = False, plot: bool = True,
              simulate: Simulator | None = None) -> pd.DataFrame:
    """Run the sweep, write ``DIR/sweep.csv``, ``DIR/schedule.csv``, ``DIR/heatmaps.png`` and
    ``DIR/sweep.json``; return the sweep table (one row per point, ``iy``-major).

    ``DIR`` follows the output rule of :mod:`gpcpid.files.outputs`: the files are written into a
    temporary directory beside it and swapped in together; ``DIR`` is locked meanwhile."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise InputError("workers", "must be an integer in [1, 256]", workers)
    with staged_dir(out, "sweep", "out") as tmp:  # output rule, lock, all-or-nothing
        return _run_sweep(tmp, cfg, workers, progress, plot, simulate)


def _run_sweep(outp: Path, cfg: SweepConfig, workers: int, progress: bool, plot: bool,
               simulate: Simulator | None) -> pd.DataFrame:
    pts = cfg.points()
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    bar = None
    if progress:
        from rich.console import Console  # deferred: rich, only when a bar is shown
        from rich.progress import Progress

        bar = Progress(console=Console(stderr=True))
        bar.start()
        task = bar.add_task("sweep", total=len(pts))
    try:
        if workers == 1 or len(pts) == 1:
            for pt in pts:
                rows.append(sweep_point(pt, cfg, simulate))
                if bar is not None:
                    bar.advance(task)
        else:
            if simulate is not None:
                raise InputError("workers", "a custom simulate function needs workers=1")
            ex = ProcessPoolExecutor(max_workers=min(workers, len(pts)),
                                     mp_context=mp.get_context("spawn"))
            try:
                for r in ex.map(_task, [(pt, cfg) for pt in pts], chunksize=1):
                    rows.append(r)
                    if bar is not None:
                        bar.advance(task)
            except BaseException:  # signal, worker failure: stop the workers now
                procs = list((getattr(ex, "_processes", None) or {}).values())
                ex.shutdown(wait=False, cancel_futures=True)
                for pr in procs:
                    with contextlib.suppress(Exception):
                        pr.terminate()
                raise
            ex.shutdown(wait=True)
    finally:
        if bar is not None:
            bar.stop()
    fails = design_failures(rows)
    if rows and len({f[0] for f in fails if f[1] == "both, fin"}) == len(rows):
        where, _, why = fails[0]
        raise InputError("grid", f"no point of the {len(rows)} could be designed, nothing "
                         f"written (first: {where}: {why})")
    df = pd.DataFrame(rows)
    for c in [c for c in df.columns if c.endswith("_filter_tf")]:
        # a design without a filter beside ones with it (a fallback point): Tf = 0 (none)
        has = np.isfinite(df[c[: -len("filter_tf")] + "kp"].astype(float))
        df.loc[has & df[c].isna(), c] = 0.0
    df.to_csv(outp / "sweep.csv", index=False)
    gcols = [c for c in df.columns
             if c.endswith(("_kp", "_ki", "_kd", "_tf", "_b", "_post", "_overflow",
                            "_derivative_on", "_anti_windup", "_u_limit", "_rate_limit"))
             and not c.startswith("fin_thruster_")]
    keys = list(dict.fromkeys(["ix", "iy", cfg.x.name, cfg.y.name, "A1", "A2", "KA3"]))
    spec_cols = [f"{t}_{k}" for k in SPEC_COLUMNS for t in ("both", "fin")]
    sched = df[[*keys, "both_stable", "fin_stable", *gcols, *spec_cols]]
    sched.to_csv(outp / "schedule.csv", index=False)
    if plot:
        plot_sweep(df, cfg, outp / "heatmaps.png")
    summary = {"definition": cfg.to_dict(), "points": len(df),
               "both_fails": int(df["both_fails"].sum()),
               "fin_fails": int(df["fin_fails"].sum()),
               "weights": cfg.weights,
               "specification": cfg.specification().to_dict(),
               "spec_misses": dict(zip(("both", "fin"), spec_misses(df), strict=True)),
               "design_kinds": {t: {k: int((df[f"{t}_weights"] == k).sum())
                                    for k in DESIGN_KINDS if (df[f"{t}_weights"] == k).any()}
                                for t in ("both", "fin")},
               "wall_s": time.perf_counter() - t0, "workers": workers}
    if cfg.vehicle is not None and cfg.trajectory_file is not None:
        summary["along_trajectory"] = schedule_along(
            outp / "schedule.csv", cfg.vehicle, cfg.trajectory_file, cfg.specification(),
            outp / "schedule_along.csv")
        df.attrs["along_trajectory"] = summary["along_trajectory"]
    write_json(outp / "sweep.json", json.loads(json.dumps(summary, default=float)))
    return df


def spec_misses(df: pd.DataFrame) -> tuple[int, int]:
    """How many points' two-actuator and fin-alone designs miss the specification (points
    whose design failed altogether are :func:`design_failures`, not counted here)."""
    out = []
    for tag in ("both", "fin"):
        designed = df[f"{tag}_design_error"].fillna("").astype(str) == ""
        out.append(int((designed & ~df[f"{tag}_meets_spec"].astype(bool)).sum()))
    return out[0], out[1]


def design_failures(rows: Any) -> list[tuple[str, str, str]]:
    """``(point, designs, error)`` for each grid point where a design failed (its columns are
    NaN): ``point`` like ``"ix=0 iy=1 (A1=0.02, A2=0.1)"``, ``designs`` ``"both"``, ``"fin"``
    or ``"both, fin"``, ``error`` the first failure's message on one line. ``rows``: the
    sweep's rows (dicts) or its DataFrame."""
    recs = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    out = []
    for r in recs:
        errs = {tag: str(r.get(f"{tag}_design_error") or "") for tag in ("both", "fin")}
        bad = [tag for tag, e in errs.items() if e and e != "nan"]
        if bad:
            where = (f"ix={int(r['ix'])} iy={int(r['iy'])} (A1={float(r['A1']):.4g}, "
                     f"A2={float(r['A2']):.4g})")
            out.append((where, ", ".join(bad), " ".join(errs[bad[0]].split())))
    return out


def _grid_of(df: pd.DataFrame, col: str, cfg: SweepConfig) -> np.ndarray:
    Z = np.full((cfg.y.n, cfg.x.n), np.nan)
    if col in df:
        Z[df["iy"].to_numpy(), df["ix"].to_numpy()] = df[col].astype(float).to_numpy()
    return Z


def plot_sweep(df: pd.DataFrame, cfg: SweepConfig, path: str | os.PathLike[str]) -> None:
    """Heat maps: phase and gain margins (both actuators), IAE of both designs, the fin share
    ``E_fin / (E_fin + E_thruster)`` of the actuation energy, and the fin-alone region."""
    import matplotlib  # heavy: matplotlib, only for the figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    xs, ys = cfg.x.values(), cfg.y.values()
    panels = [("both_phase_deg", "phase margin [deg] (fin + thruster)", None),
              ("both_gain_db", "gain margin [dB] (fin + thruster)", None),
              ("both_iae", "IAE [deg s] (fin + thruster)", "log"),
              ("fin_iae", "IAE [deg s] (fin alone)", "log"),
              ("both_fin_share", "fin share of energy E_fin/(E_fin+E_thr)", None),
              ("fin_fails", "fin alone cannot hold the loop (1 = fails)", None)]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    for ax, (col, title, scale) in zip(axes.flat, panels, strict=True):
        Z = _grid_of(df, col, cfg)
        norm = None
        if scale == "log":
            pos = Z[np.isfinite(Z) & (Z > 0)]
            if pos.size:
                norm = LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.0001))
            Z = np.where(Z > 0, Z, np.nan)
        kw: dict[str, Any] = {"shading": "nearest"}
        if col == "fin_fails":
            kw.update(cmap="RdYlGn_r", vmin=0, vmax=1)
        elif col == "both_fin_share":
            kw.update(cmap="coolwarm", vmin=0, vmax=1)
        im = ax.pcolormesh(xs, ys, np.ma.masked_invalid(Z), norm=norm, **kw)
        fig.colorbar(im, ax=ax)
        if col != "fin_fails" and "fin_fails" in df:
            F = _grid_of(df, "fin_fails", cfg)
            if np.nanmax(F) > 0 and np.nanmin(F) < 1 and min(cfg.x.n, cfg.y.n) > 1:
                ax.contour(xs, ys, F, levels=[0.5], colors="k", linewidths=1.2)
        _mark_misses(ax, df, "fin" if col.startswith("fin_") else "both", xs, ys)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(_label(cfg.x.name))
        ax.set_ylabel(_label(cfg.y.name))
        if cfg.x.log:
            ax.set_xscale("log")
        if cfg.y.log:
            ax.set_yscale("log")
    hz = "" if cfg.p is None and cfg.m is None else f", p={cfg.p} m={cfg.m}"
    fig.suptitle(f"gpcpid sweep ({cfg.grid} grid, {cfg.weights} weights{hz}, "
                 f"{cfg.duration:g} s step of {cfg.step:g} deg; black line: edge of the "
                 "fin-alone region; x: the design misses the specification)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mark_misses(ax: Any, df: pd.DataFrame, tag: str, xs: np.ndarray, ys: np.ndarray
                 ) -> None:
    """An X on every point whose ``tag`` design misses the specification."""
    col = f"{tag}_meets_spec"
    if col not in df:
        return
    bad = ~df[col].astype(bool).to_numpy()
    if bad.any():
        ax.plot(xs[df["ix"].to_numpy()[bad]], ys[df["iy"].to_numpy()[bad]], "x", color="k",
                markersize=9, markeredgewidth=2, linestyle="none")


def _label(name: str) -> str:
    return {"A1": "A1 (fin effectiveness)", "A2": "A2 (roll damping) [1/s]",
            "qbar": "dynamic pressure qbar [Pa]", "speed": "speed V [m/s]"}.get(name, name)
