"""Sweep over the PWPF modulator's settings: roll error against valve firings and propellant.

The autopilot is designed once for the continuous valve at one flight condition
(:func:`~gpcpid.gpc.autopilot.design_autopilot`, as everywhere in the package) and the same loop is
simulated with the on/off valve for every combination of ``Km x Tm x Uon x Uoff`` on the grid
(one batch), plus once with the continuous valve as the reference. Combinations the modulator
does not accept (``Uoff >= Uon`` or ``Uon >= Km``) are kept as rows with ``valid = False`` and
no metrics.

Per setting (``pwpf_sweep.csv``, one row each): the settings, the modulator's dead zone
``Uon/Km`` and static gain (:meth:`~gpcpid.control.pwpf.PwpfSettings.describe`), the roll
error (``iae``, ``ise``, ``overshoot``, ``settling_time``, ``steady_state_error``,
``limit_cycle_deg``), the valve (``thruster_firings``, ``thruster_on_time_s``,
``thruster_min_pulse_s``), the propellant (``propellant_thruster`` = full opening x on-time,
deg s), ``diverged``, and ``pareto``: the setting is not dominated in (``iae``,
``thruster_firings``, ``propellant_thruster``) by another valid, non-diverged one (lower or
equal in all three, lower in one). ``pwpf_tradeoff.png`` draws IAE against firings coloured by
propellant, and the limit cycle against propellant coloured by firings, the Pareto set
ringed, the continuous valve as a reference line; ``pwpf_sweep.json`` holds the definition,
the continuous valve's metrics and the Pareto settings.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gpcpid.control.pwpf import PwpfSettings
from gpcpid.defaults import DEFAULT_STEP, DEFAULT_TS
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.files.jsonio import write_json
from gpcpid.files.outputs import staged_dir
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition
from gpcpid.sim.signals import Step
from gpcpid.sim.simulate import simulate
from gpcpid.sweeps.envelope import Axis, parse_axis

__all__ = ["PwpfSweepConfig", "pareto_mask", "parse_setting_axis", "plot_pwpf_sweep",
           "run_pwpf_sweep"]

MAX_SETTINGS = 20_000
TRADE_COLUMNS = ("iae", "ise", "overshoot", "settling_time", "steady_state_error",
                 "limit_cycle_deg", "thruster_firings", "thruster_on_time_s",
                 "thruster_min_pulse_s", "propellant_thruster", "energy_thruster",
                 "energy_fin", "diverged")
PARETO_OBJECTIVES = ("iae", "thruster_firings", "propellant_thruster")


def parse_setting_axis(name: str, text: str | float) -> Axis:
    """A modulator setting's values: a single number or ``LO:HI:N[:log]``."""
    s = str(text).strip()
    if ":" not in s:
        try:
            v = float(s)
        except ValueError:
            raise InputError(name, "must be a number or LO:HI:N[:log]", text) from None
        if not math.isfinite(v):
            raise InputError(name, "must be a finite number or LO:HI:N[:log]", text)
        return Axis(name=name, lo=v, hi=v, n=1)
    return parse_axis(name, s, positive=False)


def _default_axis(name: str, spec: str) -> Axis:
    return parse_setting_axis(name, spec)


@dataclass(frozen=True)
class PwpfSweepConfig:
    """The sweep's definition (settings axes, the loop and the run)."""

    km: Axis = field(default_factory=lambda: _default_axis("--km", "2:7:6"))
    tm: Axis = field(default_factory=lambda: _default_axis("--tm", "0.2:1:5"))
    u_on: Axis = field(default_factory=lambda: _default_axis("--u-on", "0.3:0.6:4"))
    u_off: Axis = field(default_factory=lambda: _default_axis("--u-off", "0.05:0.25:3"))
    min_on: float = 0.01
    substeps: int = 10
    condition: str = "high"
    actuators: str = "both"
    p: int = 30
    m: int = 6
    Ts: float = DEFAULT_TS
    duration: float = 100.0
    step: float = DEFAULT_STEP
    noise_var: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_nonneg("--min-on", self.min_on)
        if self.min_on > check_positive("--duration", self.duration):
            raise InputError("--min-on", f"valve minimum on-time must be <= the run's "
                             f"duration ({self.duration:g} s)", self.min_on)
        try:
            PwpfSettings(min_on=self.min_on, substeps=self.substeps)  # validates both
        except InputError as err:
            flag = {"pwpf.min_on": "--min-on", "pwpf.substeps": "--substeps"}.get(err.field)
            raise InputError(flag or err.field, err.allowed, err.got) from None
        check_positive("--ts", self.Ts)
        check_positive("--duration", self.duration)
        if self.duration / self.Ts > 1e6:
            raise InputError("--duration", "at most 1e6 samples per run", self.duration)
        if check_finite("--step", self.step) == 0:
            raise InputError("--step", "must be non-zero", self.step)
        check_nonneg("--noise", self.noise_var)
        n = self.km.n * self.tm.n * self.u_on.n * self.u_off.n
        if n > MAX_SETTINGS:
            raise InputError("grid", f"at most {MAX_SETTINGS} settings", n)

    def settings(self) -> list[dict[str, float]]:
        """Every combination, ``km``-major."""
        return [{"km": float(a), "tm": float(b), "u_on": float(c), "u_off": float(d)}
                for a, b, c, d in itertools.product(self.km.values(), self.tm.values(),
                                                    self.u_on.values(), self.u_off.values())]

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in ("min_on", "substeps", "condition", "actuators", "p",
                                           "m", "Ts", "duration", "step", "noise_var", "seed")}
        for k in ("km", "tm", "u_on", "u_off"):
            d[k] = getattr(self, k).spec()
        return d


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Rows of ``values`` (``(n, k)``, lower is better, non-finite rows excluded) that no other
    row dominates (lower or equal everywhere and lower somewhere)."""
    v = np.asarray(values, dtype=float)
    ok = np.all(np.isfinite(v), axis=1)
    out = np.zeros(v.shape[0], dtype=bool)
    idx = np.nonzero(ok)[0]
    w = v[idx]
    for j, i in enumerate(idx):
        le = np.all(w <= w[j], axis=1)
        lt = np.any(w < w[j], axis=1)
        out[i] = not np.any(le & lt)
    return out


def run_pwpf_sweep(out: str | os.PathLike[str], cfg: PwpfSweepConfig, *, plot: bool = True,
                   progress: Any = None) -> pd.DataFrame:
    """Run the sweep and write ``DIR/pwpf_sweep.csv``, ``DIR/pwpf_tradeoff.png`` and
    ``DIR/pwpf_sweep.json`` (module docstring); return the table. ``progress(text)`` is called
    with a one-line status before and after the batch.

    ``DIR`` follows the output rule of :mod:`gpcpid.files.outputs` (as ``gpcpid sweep``): the
    files are written into a temporary directory beside it and swapped in together (all of
    them or, on an error, none); ``DIR`` is locked meanwhile."""
    with staged_dir(out, "sweep", "out") as tmp:  # output rule, lock, all-or-nothing
        return _run_pwpf_sweep(tmp, cfg, plot, progress)


def _run_pwpf_sweep(outp: Path, cfg: PwpfSweepConfig, plot: bool,
                    progress: Any) -> pd.DataFrame:
    t0 = time.perf_counter()
    try:
        plant = condition(cfg.condition)
    except InputError as err:
        raise InputError("--condition", err.allowed, err.got) from None
    design = design_autopilot(plant, cfg.actuators, p=cfg.p, m=cfg.m, Ts=cfg.Ts)
    rows = cfg.settings()
    sets: list[PwpfSettings] = []
    valid_idx = []
    for i, r in enumerate(rows):
        try:
            s = PwpfSettings(min_on=cfg.min_on, substeps=cfg.substeps, **r)
        except InputError as err:
            r["valid"] = False
            r["invalid_reason"] = str(err)
            continue
        r["valid"] = True
        r["invalid_reason"] = ""
        d = s.describe(cfg.Ts)
        r["dead_zone"] = d["dead_zone"]
        r["static_gain"] = d["static_gain"]
        r["min_pulse_analytic_s"] = d["min_pulse_s"]
        sets.append(s)
        valid_idx.append(i)
    kw: dict[str, Any] = {"duration": cfg.duration, "reference": Step(cfg.step),
                          "noise_var": cfg.noise_var, "seed": cfg.seed, "record": False}
    if progress is not None:
        progress(f"pwpf sweep: {len(sets)} settings ({len(rows) - len(sets)} invalid) at "
                 f"{cfg.condition} altitude, {cfg.duration:g} s each")
    ref = simulate(plant, design, **kw).metrics.run(0)
    if sets:
        met = simulate([plant] * len(sets), design, thruster="pwpf", pwpf=sets,
                       **kw).metrics
        cols = met.columns()
        for j, i in enumerate(valid_idx):
            for k in TRADE_COLUMNS:
                v = cols[k][j]
                rows[i][k] = bool(v) if k == "diverged" else float(v)
    df = pd.DataFrame(rows)
    for k in TRADE_COLUMNS:
        if k not in df:
            df[k] = np.nan
    ok = df["valid"].astype(bool) & ~df["diverged"].fillna(True).astype(bool)
    obj = df[list(PARETO_OBJECTIVES)].to_numpy(dtype=float, copy=True)
    obj[~ok.to_numpy()] = np.nan
    df["pareto"] = pareto_mask(obj)
    if progress is not None:
        progress(f"pwpf sweep: done in {time.perf_counter() - t0:.1f} s; "
                 f"{int(df['pareto'].sum())} Pareto settings")
    par = df[df["pareto"]].sort_values("iae")
    summary = {"definition": cfg.to_dict(), "settings": len(df),
               "valid": int(df["valid"].sum()), "diverged": int((df["valid"] & df["diverged"]
                                                                 .fillna(False)).sum()),
               "continuous_valve": {k: ref[k] for k in TRADE_COLUMNS},
               "pareto_objectives": list(PARETO_OBJECTIVES),
               "pareto": [{k: (float(r[k]) if k != "diverged" else bool(r[k]))
                           for k in ("km", "tm", "u_on", "u_off", *PARETO_OBJECTIVES,
                                     "limit_cycle_deg")} for _, r in par.iterrows()],
               "wall_s": time.perf_counter() - t0}
    df.to_csv(outp / "pwpf_sweep.csv", index=False)
    if plot:
        plot_pwpf_sweep(df, ref, cfg, outp / "pwpf_tradeoff.png")
    write_json(outp / "pwpf_sweep.json", summary)
    return df


def plot_pwpf_sweep(df: pd.DataFrame, ref: dict[str, Any], cfg: PwpfSweepConfig,
                    path: str | os.PathLike[str]) -> None:
    """The trade-off figure (module docstring)."""
    import matplotlib  # heavy: matplotlib, only for the figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df["valid"].astype(bool) & ~df["diverged"].fillna(True).astype(bool)
    d = df[ok]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5.2), constrained_layout=True)
    if len(d):
        sc = a1.scatter(d["thruster_firings"], d["iae"], c=d["propellant_thruster"], s=18,
                        cmap="viridis")
        fig.colorbar(sc, ax=a1, label="propellant [deg s] (full opening x on-time)")
        sc2 = a2.scatter(d["propellant_thruster"], d["limit_cycle_deg"],
                         c=d["thruster_firings"], s=18, cmap="plasma")
        fig.colorbar(sc2, ax=a2, label="valve firings")
        p = d[d["pareto"]]
        a1.scatter(p["thruster_firings"], p["iae"], s=70, facecolors="none", edgecolors="r",
                   label="Pareto (IAE, firings, propellant)")
        a2.scatter(p["propellant_thruster"], p["limit_cycle_deg"], s=70, facecolors="none",
                   edgecolors="r")
    if math.isfinite(ref.get("iae", math.nan)):
        a1.axhline(ref["iae"], color="k", ls="--", lw=1, label="continuous valve IAE")
        a2.axvline(ref["propellant_thruster"], color="k", ls="--", lw=1,
                   label="continuous valve propellant")
    a1.set_xlabel("valve firings")
    a1.set_ylabel("IAE [deg s]")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8, loc="best")
    a2.set_xlabel("propellant [deg s]")
    a2.set_ylabel("limit cycle after settling [deg]")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8, loc="best")
    fig.suptitle(f"PWPF settings ({len(d)} of {len(df)}): {cfg.condition} altitude, "
                 f"{cfg.actuators}, {cfg.step:g} deg step, {cfg.duration:g} s; Km {cfg.km.spec()}"
                 f", Tm {cfg.tm.spec()}, Uon {cfg.u_on.spec()}, Uoff {cfg.u_off.spec()}",
                 fontsize=10)
    fig.savefig(Path(path), dpi=110)
    plt.close(fig)
