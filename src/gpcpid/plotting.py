"""Figures of simulation results (the data functions, ``*_response`` and the simulator, live
apart; this module only draws). Figures are built with matplotlib's object-oriented API
(:class:`matplotlib.figure.Figure`, no pyplot): no backend is chosen and no environment read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gpcpid.errors import InputError

__all__ = ["plot_result"]


def plot_result(result: Any, run: int = 0, path: Any = None, *, title: str | None = None,
                dpi: int = 110):
    """Roll angle, measured roll and reference (top) and the commands each actuator receives
    (bottom) of one run. Writes ``path`` (PNG etc.) if given; returns the figure."""
    if result.traces is None:
        raise InputError("record", "traces were not recorded (simulate(..., record=True))")
    if not (isinstance(run, int) and 0 <= run < result.batch):
        raise InputError("run", f"must be an integer in [0, {result.batch - 1}]", run)
    # heavy: matplotlib (~0.3 s), only when a figure is drawn
    from matplotlib.figure import Figure

    t = result.t
    sig = {name: result.traces[run, :, j] for j, name in enumerate(result.signals)}
    fig = Figure(figsize=(8, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    if result.noise_var[run] > 0:
        ax1.plot(t, sig["roll_measured"], color="0.75", lw=0.6, label="roll measured")
    ax1.plot(t, sig["reference"], "k--", lw=1.0, label="reference")
    ax1.plot(t, sig["roll"], color="C0", lw=1.4, label="roll")
    ax1.set_ylabel("roll [deg]")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ctl = result.controllers[run]
    cmd = getattr(result, "thruster_command", None)
    for ch, color in (("fin", "C1"), ("thruster", "C2")):
        if ch in ctl:
            valve = ch == "thruster" and cmd is not None
            if valve:  # on/off valve: the autopilot's command and the valve it drives
                ax2.plot(t, cmd[run], color="C3", lw=0.8, label="u_thruster (command)")
            ax2.plot(t, sig[f"u_{ch}"], color=color, lw=0.9,
                     label="valve (PWPF)" if valve else f"u_{ch} (command)")
    ax2.set_ylabel("command [deg]")
    ax2.set_xlabel("t [s]")
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="best", fontsize=8)
    if bool(result.metrics.diverged[run]):
        ax1.set_title(f"DIVERGED at t = {result.metrics.divergence_time[run]:.3g} s",
                      color="red")
    elif title:
        ax1.set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(Path(path), dpi=dpi)
    return fig
