"""The output directory of ``gpcpid analyze``: every response of
:mod:`gpcpid.analyze.responses` at every loop break, as a figure (PNG and SVG,
:mod:`gpcpid.analyze.plots`) with the CSV of its data, the design's margins (``margins.json``,
:meth:`AutopilotDesign.margins <gpcpid.gpc.autopilot.AutopilotDesign.margins>`) and a summary
(``analysis.json``: ``Ms``, ``Mt`` and the disk margin of each loop break).

CSV columns (one row per frequency, full float precision): ``bode.csv`` ``w`` then
``mag_db_X, phase_deg_X`` for each loop break ``X`` (``sensor``, ``fin``, ``thruster``);
``nyquist.csv`` ``w, re_X, im_X``; ``sensitivity.csv`` ``w, S_db_X, T_db_X``;
``disk_margins.csv`` ``w, alpha_X, gain_db_X, phase_deg_X``; ``step.csv`` ``t, roll, y,
u_fin, u_thruster`` (the actuators in use).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.analyze.plots import (
    bode_figure,
    disk_margin_figure,
    nyquist_figure,
    sensitivity_figure,
    step_figure,
)
from gpcpid.analyze.responses import (
    DiskMarginResponse,
    FrequencyResponse,
    NyquistResponse,
    SensitivityResponse,
    StepResponse,
    analysis_grid,
    disk_margin_response,
    loop_breaks,
    loop_frequency_response,
    nyquist_response,
    sensitivity_response,
    step_response,
)
from gpcpid.files.jsonio import dumps
from gpcpid.gpc.autopilot import AutopilotDesign

__all__ = ["FIGURES", "LoopAnalysis", "analyze_loop", "write_analysis"]

#: the figures (each written as NAME.png, NAME.svg and NAME.csv)
FIGURES = ("bode", "nyquist", "sensitivity", "disk_margins", "step")


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """Every response of a design, each loop break in :func:`loop_breaks` order."""

    design: AutopilotDesign
    bode: tuple[FrequencyResponse, ...]
    nyquist: tuple[NyquistResponse, ...]
    sensitivity: tuple[SensitivityResponse, ...]
    disk_margins: tuple[DiskMarginResponse, ...]
    step: StepResponse

    def summary(self) -> dict[str, Any]:
        """``analysis.json``: per loop break its ``Ms``, ``Mt`` (with their frequencies) and
        disk margin; the closed loop's stability."""
        out: dict[str, Any] = {"Ts": float(self.design.Ts), "stable": bool(self.design.stable),
                               "disk_margin_skew": 0.0, "breaks": {}}
        for sr, dm in zip(self.sensitivity, self.disk_margins, strict=True):
            out["breaks"][sr.where] = {"ms": sr.ms, "w_ms": sr.w_ms, "mt": sr.mt,
                                       "w_mt": sr.w_mt, "disk_margin": dm.summary()}
        return out


def analyze_loop(design: AutopilotDesign, w: np.ndarray | None = None) -> LoopAnalysis:
    """Every response of ``design`` on ``w`` (default
    :func:`~gpcpid.analyze.responses.analysis_grid`)."""
    w = analysis_grid(design) if w is None else w
    br = loop_breaks(design)
    return LoopAnalysis(design,
                        tuple(loop_frequency_response(design, b, w) for b in br),
                        tuple(nyquist_response(design, b, w) for b in br),
                        tuple(sensitivity_response(design, b, w) for b in br),
                        tuple(disk_margin_response(design, b, w) for b in br),
                        step_response(design))


def _csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    data = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(x))


def _columns(a: LoopAnalysis) -> dict[str, dict[str, np.ndarray]]:
    w = a.bode[0].w
    bode: dict[str, np.ndarray] = {"w": w}
    ny: dict[str, np.ndarray] = {"w": w}
    sens: dict[str, np.ndarray] = {"w": w}
    disk: dict[str, np.ndarray] = {"w": w}
    for fr, nq, sr, dm in zip(a.bode, a.nyquist, a.sensitivity, a.disk_margins, strict=True):
        x = fr.where
        bode.update({f"mag_db_{x}": fr.mag_db, f"phase_deg_{x}": fr.phase_deg})
        ny.update({f"re_{x}": nq.response.real, f"im_{x}": nq.response.imag})
        sens.update({f"S_db_{x}": _db(sr.S), f"T_db_{x}": _db(sr.T)})
        disk.update({f"alpha_{x}": dm.alpha, f"gain_db_{x}": dm.gain_db,
                     f"phase_deg_{x}": dm.phase_deg})
    st = a.step
    step = {"t": st.t, "roll": st.roll, "y": st.y, **{f"u_{ch}": u for ch, u in st.u.items()}}
    return {"bode": bode, "nyquist": ny, "sensitivity": sens, "disk_margins": disk,
            "step": step}


def write_analysis(a: LoopAnalysis, out: str | Path, title: str = "") -> list[str]:
    """Write every figure (PNG, SVG), its CSV, ``margins.json`` and ``analysis.json`` into the
    directory ``out`` (which exists); returns the names written."""
    out = Path(out)
    d = a.design
    tun = getattr(d, "tuning", None)
    ms_target = getattr(tun, "ms_target", None)
    if ms_target is not None and not math.isfinite(ms_target):
        ms_target = None
    figs = {"bode": bode_figure(a.bode, title=f"Bode diagram of the loop{title}"),
            "nyquist": nyquist_figure(a.nyquist, title=f"Nyquist diagram{title}"),
            "sensitivity": sensitivity_figure(a.sensitivity, ms_target,
                                              title=f"|S| and |T|{title}"),
            "disk_margins": disk_margin_figure(a.disk_margins,
                                               title=f"Disk margins (skew 0){title}"),
            "step": step_figure(a.step, title=f"Closed-loop unit step (linear){title}")}
    names = []
    for name, cols in _columns(a).items():
        _csv(out / f"{name}.csv", cols)
        for ext in ("png", "svg"):
            figs[name].savefig(out / f"{name}.{ext}", dpi=110)
        names += [f"{name}.png", f"{name}.svg", f"{name}.csv"]
    (out / "margins.json").write_text(dumps(d.margins()) + "\n")
    (out / "analysis.json").write_text(dumps(a.summary()) + "\n")
    return [*names, "margins.json", "analysis.json"]
