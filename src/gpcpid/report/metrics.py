"""The reproduction's figures of merit: the simulator's own metrics (:mod:`gpcpid.sim.metrics`,
computed while the loop runs) renamed with their units, plus a few windowed quantities
computed from the simulator's traces.

Conventions (those of :mod:`gpcpid.sim.metrics`): error ``e = r - phi`` on the TRUE roll angle (not
the noisy reading); commands are the saturated controller outputs, held between samples, so
``∫u² dt`` is exactly ``Ts Σ u(k)²`` (the simulator's ``energy_*``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpcpid.report.options import ReproduceOptions
from gpcpid.report.simulation import Run

__all__ = ["energies", "energy_from_integral", "error_variance", "saturation_fraction",
           "step_metrics", "window_iae"]

_RAD2 = (math.pi / 180.0) ** 2


def _inf_if_nan(x: float) -> float:
    return math.inf if (x is None or not math.isfinite(x)) else float(x)


def energy_from_integral(integral: float, opt: ReproduceOptions, definition: str) -> float:
    """Convert ``∫u² dt`` [deg²·s] (the simulator's ``energy_*``) to ``definition``:
    ``"integral"`` itself, ``"mean"`` divided by the duration [deg²], ``"sum"`` ``Σ u(k)²``
    [deg²], ``"integral_rad"`` with ``u`` in rad [rad²·s]."""
    return {"integral": integral, "mean": integral / opt.duration, "sum": integral / opt.Ts,
            "integral_rad": integral * _RAD2}[definition]


def energies(run: Run, opt: ReproduceOptions, channels: tuple[str, ...] = ("fin", "thruster")
             ) -> dict[str, float]:
    """``energy_<ch>`` under ``opt.energy`` and ``energy_<ch>_<definition>`` for all four."""
    out: dict[str, float] = {}
    for ch in channels:
        integral = float(run.metrics[f"energy_{ch}"])
        out[f"energy_{ch}"] = energy_from_integral(integral, opt, opt.energy)
        for d in ("integral", "mean", "sum", "integral_rad"):
            out[f"energy_{ch}_{d}"] = energy_from_integral(integral, opt, d)
    return out


def saturation_fraction(run: Run, ch: str) -> float:
    """Fraction of samples at which the command sits on its limit (simulator metric)."""
    v = run.metrics[f"saturated_{ch}"]
    return float(v) if math.isfinite(v) else math.nan


def error_variance(run: Run) -> float:
    """Variance of ``r - phi`` over the variance window (simulator metric)."""
    return _inf_if_nan(run.metrics["error_variance"]) if not run.diverged else math.inf


def window_iae(run: Run, t0: float, t1: float, Ts: float) -> float:
    """``∫|r - phi| dt`` over ``[t0, t1)`` from the traces (rectangle rule, as the simulator's
    ``iae``)."""
    t = run.t
    sel = (t >= t0 - 1e-9 * Ts) & (t < t1 - 1e-9 * Ts)
    e = run["reference"][sel] - run["roll"][sel]
    return float(np.sum(np.abs(e)) * Ts) if np.all(np.isfinite(e)) else math.inf


def step_metrics(run: Run, opt: ReproduceOptions) -> dict[str, Any]:
    """Step-response metrics of a run.

    From the simulator: ``iae`` [deg·s], ``ise`` [deg²·s], ``overshoot_pct`` (above the final
    reference, % of the step), ``rise_time_s`` (10-90 %), ``settling_time_s`` (``settle_band``;
    ``inf`` when not settled by the end), ``final_error_deg`` (mean error over the last 5 % of
    the run). From the traces: ``oscillation_last_quarter_deg``, the peak-to-peak of ``phi``
    minus its straight-line fit over the last quarter of the run (a sustained oscillation or
    limit cycle shows here, a slow monotone creep does not), and ``max_abs_roll_deg``.
    """
    m = run.metrics
    if run.diverged:
        return {"iae": math.inf, "ise": math.inf, "overshoot_pct": math.inf,
                "rise_time_s": math.inf, "settling_time_s": math.inf,
                "final_error_deg": math.inf, "oscillation_last_quarter_deg": math.inf,
                "max_abs_roll_deg": math.inf, "diverged": True}
    y, t = run["roll"], run.t
    nq = max(2, len(y) // 4)
    yq, tq = y[-nq:], t[-nq:] - t[-nq]
    trend = np.polyval(np.polyfit(tq, yq, 1), tq)
    return {"iae": float(m["iae"]), "ise": float(m["ise"]),
            "overshoot_pct": float(m["overshoot"]),
            "rise_time_s": _inf_if_nan(m["rise_time"]),
            "settling_time_s": _inf_if_nan(m["settling_time"]),
            "final_error_deg": float(m["steady_state_error"]),
            "oscillation_last_quarter_deg": float(np.ptp(yq - trend)),
            "max_abs_roll_deg": float(np.max(np.abs(y))), "diverged": False}
