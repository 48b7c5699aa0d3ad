"""Figures of the along-flight analysis (:mod:`gpcpid.flight.along` computes, this module only
draws; matplotlib's object-oriented API, no pyplot, no backend chosen)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.defaults import SCHEDULING_RATE_RULE
from gpcpid.flight.along import AlongFlight

__all__ = ["along_figure", "flight_figure", "gains_figure", "scheduling_rate_figure"]

COLORS = {"sensor": "C0", "fin": "C1", "thruster": "C2"}


def _figure(figsize: tuple[float, float]) -> Any:
    # heavy: matplotlib (~0.3 s), only when a figure is drawn
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _log_limits(ax: Any, y: np.ndarray, line: float | None = None) -> None:
    """Limits of a log axis (set before it turns logarithmic): the positive finite data and the
    limit ``line``, widened by 3x (a frozen flight's constant is no singular range)."""
    f = y[np.isfinite(y) & (y > 0)]
    if line is not None:
        f = np.append(f, line)
    if f.size:
        ax.set_ylim(float(f.min()) / 3.0 if f.min() == f.max() else float(f.min()) / 1.2,
                    float(f.max()) * 3.0 if f.min() == f.max() else float(f.max()) * 1.2)


def _label(where: str) -> str:
    return "at the sensor" if where == "sensor" else f"at the {where} input"


def _mark_failures(ax: Any, a: AlongFlight) -> None:
    bad = ~a.passes
    if np.any(bad):
        ax.plot(a.t[bad], np.zeros(int(bad.sum())), "|", color="red", ms=8,
                transform=ax.get_xaxis_transform(), label="misses the specification")


def _shade_unstable(ax: Any, a: AlongFlight) -> None:
    """Grey spans over the analysed samples whose frozen loop is unstable."""
    bad = ~a.stable
    if not np.any(bad) or a.t.size < 2:
        return
    edges = np.concatenate([[a.t[0]], 0.5 * (a.t[1:] + a.t[:-1]), [a.t[-1]]])
    k = 0
    while k < bad.size:
        if bad[k]:
            j = k
            while j + 1 < bad.size and bad[j + 1]:
                j += 1
            ax.axvspan(edges[k], edges[j + 1], color="0.85", lw=0, zorder=0)
            k = j + 1
        else:
            k += 1


def along_figure(a: AlongFlight, path: str | Path | None = None, *, title: str = "",
                 dpi: int = 110) -> Any:
    """Frozen-time ``Ms``, the gain and phase margins at each break point and the disk margins
    against time, with the specification's limits drawn (``Ms`` target, MIL gain and phase
    margins) and the samples that miss it marked; the scheduling rate below. Writes ``path``
    if given; returns the figure."""
    fig = _figure((8, 10))
    ax_ms, ax_gm, ax_pm, ax_dm, ax_r = fig.subplots(5, 1, sharex=True)
    spec = a.spec
    ax_ms.plot(a.t, np.where(np.isfinite(a.ms), a.ms, np.nan), color="C0", lw=1.3,
               label="Ms (sensor; grey: unstable)")
    if spec is not None:
        ax_ms.axhline(spec.ms, color="k", ls="--", lw=0.9, label=f"Ms <= {spec.ms:g}")
    _log_limits(ax_ms, a.ms, None if spec is None else spec.ms)
    ax_ms.set_yscale("log")
    ax_ms.set_ylabel("Ms")
    _mark_failures(ax_ms, a)
    for where in a.breaks:
        c = COLORS.get(where)
        ax_gm.plot(a.t, np.where(np.isfinite(a.gm_db[where]), a.gm_db[where], np.nan),
                   color=c, lw=1.2, label=_label(where))
        ax_pm.plot(a.t, np.where(np.isfinite(a.pm_deg[where]), a.pm_deg[where], np.nan),
                   color=c, lw=1.2, label=_label(where))
        ax_dm.plot(a.t, a.disk[where], color=c, lw=1.2, label=_label(where))
    if spec is not None and spec.margins_active:
        ax_gm.axhline(spec.gain_margin_db, color="k", ls="--", lw=0.9,
                      label=f">= {spec.gain_margin_db:g} dB")
        ax_pm.axhline(spec.phase_margin_deg, color="k", ls="--", lw=0.9,
                      label=f">= {spec.phase_margin_deg:g} deg")
    ax_gm.set_ylabel("gain margin [dB]")
    ax_pm.set_ylabel("phase margin [deg]")
    ax_dm.set_ylabel("disk margin alpha")
    _rate_axis(ax_r, a)
    for ax in (ax_ms, ax_gm, ax_pm, ax_dm, ax_r):
        _shade_unstable(ax, a)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    ax_r.set_xlabel("t [s]")
    ax_ms.set_title(title or "Frozen-time loop along the flight")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def _rate_axis(ax: Any, a: AlongFlight) -> None:
    with np.errstate(all="ignore"):
        ok = np.isfinite(a.ratio) & (a.ratio > 0)
    if np.any(ok):
        ax.plot(a.t[ok], a.ratio[ok], color="C3", lw=1.2, label="|d ln G(j wc)/dt| / wc")
    ax.axhline(SCHEDULING_RATE_RULE, color="k", ls="--", lw=0.9,
               label=f"slowly varying: <= {SCHEDULING_RATE_RULE:g}")
    y = np.append(a.ratio[ok], SCHEDULING_RATE_RULE)
    lo, hi = float(y.min()), float(y.max())
    ax.set_ylim(min(lo, SCHEDULING_RATE_RULE / 10.0) / 2.0, max(hi, SCHEDULING_RATE_RULE) * 2.0)
    ax.set_yscale("log")
    ax.set_ylabel("scheduling rate")


def scheduling_rate_figure(a: AlongFlight, path: str | Path | None = None, *,
                           title: str = "", dpi: int = 110) -> Any:
    """The plant's rates of change at every sample (``|d ln A1/dt|``, ``|dA2/dt|``,
    ``|d ln KA3/dt|``, top) and, at the analysed samples, the plant's rate at the crossover
    against the crossover frequency (bottom, with the rule of thumb's 0.1). Writes ``path``
    if given; returns the figure."""
    fig = _figure((8, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    r = a.rate
    for name, y, c in (("|d ln A1/dt| [1/s]", r.rate_A1, "C1"),
                       ("|dA2/dt| [1/s^2]", r.rate_A2, "C0"),
                       ("|d ln KA3/dt| [1/s]", r.rate_KA3, "C2")):
        pos = y > 0
        if np.any(pos):
            ax1.semilogy(r.t[pos], y[pos], color=c, lw=1.1, label=name)
    if not ax1.get_lines():
        ax1.text(0.5, 0.5, "the plant does not change", ha="center", va="center",
                 transform=ax1.transAxes)
    ax1.set_ylabel("rate of change")
    _rate_axis(ax2, a)
    ax2b = ax2.twinx()
    ax2b.plot(a.t, a.wc, color="0.5", lw=0.9, ls=":")
    ax2b.set_ylabel("wc [rad/s] (dotted)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_lines():
            ax.legend(loc="best", fontsize=7)
    ax2.set_xlabel("t [s]")
    ax1.set_title(title or "Scheduling rate along the flight")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def _save(fig: Any, path: str | Path | None, dpi: int) -> Any:
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def flight_figure(columns: dict[str, np.ndarray], limits: dict[str, float],
                  path: str | Path | None = None, *, title: str = "", dpi: int = 110) -> Any:
    """A flight's roll (command, what the PIDs saw, the roll), its commands against their
    limits and the dynamic pressure, against time (``columns``: a flight's ``trace.csv``
    columns, :meth:`gpcpid.flight.fly.Flight.columns`). Writes ``path`` if given."""
    fig = _figure((9, 8))
    ax_r, ax_u, ax_q = fig.subplots(3, 1, sharex=True)
    t = columns["t"]
    ax_r.plot(t, columns["reference"], color="k", lw=0.9, ls="--", label="roll command")
    ax_r.plot(t, columns["reference_seen"], color="0.5", lw=0.9, label="reference seen")
    ax_r.plot(t, columns["roll"], color="C0", lw=1.2, label="roll")
    ax_r.set_ylabel("roll [deg]")
    ax_r.legend(loc="best", fontsize=8)
    if title:
        ax_r.set_title(title)
    for ch, col in (("fin", "C1"), ("thruster", "C2")):
        u = columns[f"u_{ch}"]
        lim = limits.get(ch)
        if lim is None or not np.isfinite(lim) or not np.any(u != 0):
            continue
        ax_u.plot(t, u / lim, color=col, lw=0.9, label=f"u_{ch} / {lim:g}")
    ax_u.axhline(1.0, color="k", lw=0.7, ls=":")
    ax_u.axhline(-1.0, color="k", lw=0.7, ls=":")
    ax_u.set_ylabel("command / limit")
    ax_u.legend(loc="best", fontsize=8)
    ax_q.semilogy(t, columns["qbar"], color="C3", lw=1.2)
    ax_q.set_ylabel("qbar [Pa]")
    ax_q.set_xlabel("t [s]")
    return _save(fig, path, dpi)


def gains_figure(columns: dict[str, np.ndarray], path: str | Path | None = None, *,
                 title: str = "", dpi: int = 110) -> Any:
    """The gains in use against time (``kp, ki, kd`` per channel, the measurement filter's
    ``Tf``), from a flight's ``trace.csv`` columns."""
    fig = _figure((9, 8))
    axes = fig.subplots(4, 1, sharex=True)
    t = columns["t"]
    for ax, g in zip(axes[:3], ("kp", "ki", "kd"), strict=True):
        for ch, col in (("fin", "C1"), ("thruster", "C2")):
            if f"{g}_{ch}" in columns:
                ax.plot(t, columns[f"{g}_{ch}"], color=col, lw=1.1, label=ch)
        ax.set_ylabel(g)
        ax.legend(loc="best", fontsize=8)
    axes[3].plot(t, columns["filter_tf"], color="C4", lw=1.1)
    axes[3].set_ylabel("filter Tf [s]")
    axes[3].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    return _save(fig, path, dpi)
