"""Figures of the loop analysis: each function draws the data of
:mod:`gpcpid.analyze.responses` (nothing is computed here) with matplotlib's object-oriented API
(:class:`matplotlib.figure.Figure`, no pyplot, no backend chosen: as :mod:`gpcpid.plotting`),
and returns the figure."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gpcpid.analyze.responses import (
    DiskMarginResponse,
    FrequencyResponse,
    NyquistResponse,
    SensitivityResponse,
    StepResponse,
)

__all__ = ["bode_figure", "disk_margin_figure", "nyquist_figure", "sensitivity_figure",
           "step_figure"]

#: the colour of each loop break, the same on every figure
COLORS = {"sensor": "C0", "fin": "C1", "thruster": "C2"}


def _label(where: str) -> str:
    return "broken at the sensor" if where == "sensor" else f"broken at the {where} input"


def _figure(figsize: tuple[float, float]) -> Any:
    # heavy: matplotlib (~0.3 s), only when a figure is drawn
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def bode_figure(responses: Sequence[FrequencyResponse], title: str = "") -> Any:
    """Magnitude [dB] and continuous phase [deg] of each loop break, one curve each."""
    fig = _figure((8, 6.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for fr in responses:
        c = COLORS.get(fr.where)
        ax1.semilogx(fr.w, fr.mag_db, color=c, lw=1.2, label=_label(fr.where))
        ax2.semilogx(fr.w, fr.phase_deg, color=c, lw=1.2)
    ax1.axhline(0.0, color="k", lw=0.6)
    lo = min(float(np.min(fr.phase_deg)) for fr in responses)
    for k in range(int(np.floor(lo / 180.0)), 1):
        if k % 2:  # the -180 deg lines (mod 360) that the margins refer to
            ax2.axhline(180.0 * k, color="k", lw=0.6, ls=":")
    ax1.set_ylabel("|L| [dB]")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("w [rad/s]")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(title or "Bode diagram of the loop")
    fig.tight_layout()
    return fig


def nyquist_figure(responses: Sequence[NyquistResponse], title: str = "") -> Any:
    """One panel per loop break: the curve (solid for ``w > 0``, dashed mirror), the critical
    point ``-1`` and the ``1/Ms`` circle about it, zoomed on the region that matters."""
    n = len(responses)
    fig = _figure((4.2 * n, 4.6))
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False)[0])
    th = np.linspace(0, 2 * np.pi, 361)
    for ax, ny in zip(axes, responses, strict=True):
        c = COLORS.get(ny.where)
        ax.plot(ny.response.real, ny.response.imag, color=c, lw=1.2, label="w > 0")
        ax.plot(ny.response.real, -ny.response.imag, color=c, lw=0.8, ls="--", label="w < 0")
        r = ny.circle_radius
        ax.plot(-1 + r * np.cos(th), r * np.sin(th), color="C3", lw=1.0,
                label=f"1/Ms circle (Ms = {ny.ms:.3g})")
        ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.6, ls=":", label="unit circle")
        ax.plot([-1], [0], "k+", ms=10, mew=1.5)
        ax.set_xlim(-4.0, 2.0)
        ax.set_ylim(-3.0, 3.0)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("Re L")
        ax.set_title(_label(ny.where), fontsize=10)
        ax.legend(loc="lower left", fontsize=7)
    axes[0].set_ylabel("Im L")
    fig.suptitle(title or "Nyquist diagram")
    fig.tight_layout()
    return fig


def sensitivity_figure(responses: Sequence[SensitivityResponse], ms_target: float | None = None,
                       title: str = "") -> Any:
    """One panel per loop break: ``|S|`` and ``|T|`` [dB] with their peaks (and the ``Ms``
    target of the design's search, if any)."""
    n = len(responses)
    fig = _figure((4.2 * n, 4.2))
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False, sharey=True)[0])
    for ax, sr in zip(axes, responses, strict=True):
        with np.errstate(divide="ignore"):
            ax.semilogx(sr.w, 20 * np.log10(np.abs(sr.S)), color="C0", lw=1.2,
                        label=f"|S| (Ms = {sr.ms:.3g})")
            ax.semilogx(sr.w, 20 * np.log10(np.abs(sr.T)), color="C1", lw=1.2,
                        label=f"|T| (Mt = {sr.mt:.3g})")
        if ms_target is not None:
            ax.axhline(20 * np.log10(ms_target), color="C3", lw=0.8, ls="--",
                       label=f"Ms target {ms_target:g}")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylim(-40, max(15.0, 20 * np.log10(max(sr.ms, sr.mt)) + 3))
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("w [rad/s]")
        ax.set_title(_label(sr.where), fontsize=10)
        ax.legend(loc="lower right", fontsize=7)
    axes[0].set_ylabel("[dB]")
    fig.suptitle(title or "Sensitivity |S| and complementary sensitivity |T|")
    fig.tight_layout()
    return fig


def disk_margin_figure(responses: Sequence[DiskMarginResponse], title: str = "") -> Any:
    """The balanced disk margin ``alpha`` against frequency (its minimum marked) and the gain
    [dB] and phase [deg] margins it guarantees, one curve per loop break."""
    fig = _figure((8, 8))
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for dm in responses:
        c = COLORS.get(dm.where)
        ax1.loglog(dm.w, dm.alpha, color=c, lw=1.2,
                   label=f"{_label(dm.where)}: alpha = {dm.disk_margin:.3g}")
        if dm.disk_margin > 0:
            ax1.plot([dm.w_min], [dm.disk_margin], "o", color=c, ms=4)
        ax2.semilogx(dm.w, np.minimum(dm.gain_db, 60.0), color=c, lw=1.2)
        ax3.semilogx(dm.w, dm.phase_deg, color=c, lw=1.2)
    ax1.set_ylabel("disk margin alpha")
    ax2.set_ylabel("disk gain margin [dB]\n(infinite drawn at 60)")
    ax3.set_ylabel("disk phase margin [deg]")
    ax3.set_xlabel("w [rad/s]")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(loc="best", fontsize=7)
    ax1.set_title(title or "Disk margins (balanced, skew 0) against frequency")
    fig.tight_layout()
    return fig


def step_figure(step: StepResponse, title: str = "") -> Any:
    """The linear loop's unit set-point step: sensor reading and roll (top), the actuators'
    commands (bottom)."""
    fig = _figure((8, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(step.t, np.ones_like(step.t), "k--", lw=0.8, label="set point")
    ax1.plot(step.t, step.roll, color="C0", lw=1.3, label="roll")
    ax1.plot(step.t, step.y, color="C4", lw=0.9, ls="-.", label="sensor reading")
    for ch, u in step.u.items():
        ax2.plot(step.t, u, color=COLORS.get(ch), lw=1.0, label=f"u_{ch}")
    ax1.set_ylabel("per unit step")
    ax2.set_ylabel("command per unit step")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax1.set_title(title or "Closed-loop unit step (linear loop, no limits, no reference model)")
    fig.tight_layout()
    return fig
