"""The page's scenario run with one controller: metrics and decimated traces."""

from __future__ import annotations

from typing import Any

import numpy as np

from gpcpid.plant import RollPlant
from gpcpid.sim.metrics import MetricOptions
from gpcpid.sim.signals import Disturbances, Step
from gpcpid.sim.simulate import simulate
from gpcpid.web.arrays import encode_array
from gpcpid.web.designs import PidSet
from gpcpid.web.inputs import Inputs, field_errors

__all__ = ["TRACE_BUCKETS", "UNCERTAINTY", "envelope", "simulate_controller"]

TRACE_BUCKETS = 400
"""Traces are sent as the min and max of each of this many time buckets (an envelope that
keeps every peak) when they have more samples than ``2 * TRACE_BUCKETS``."""
UNCERTAINTY = 0.3
"""Relative change of ``A1`` and ``A2`` in the uncertainty runs (the four corners)."""


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = TRACE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """A trace reduced for plotting, every peak kept.

    Parameters
    ----------
    t, y : numpy.ndarray
        Sample times and values (NaN after a divergence is allowed).
    buckets : int
        Number of equal buckets of samples.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The samples at the min and the max of each bucket, in time order; ``(t, y)``
        unchanged when there are at most ``2 * buckets`` samples.
    """
    n = y.size
    if n <= 2 * buckets:
        return t, y
    k = -(-n // buckets)
    nb = -(-n // k)
    pad = np.full(nb * k, np.nan)
    pad[:n] = y
    Y = pad.reshape(nb, k)
    bad = ~np.isfinite(Y)
    lo = np.where(bad, np.inf, Y).argmin(axis=1)
    hi = np.where(bad, -np.inf, Y).argmax(axis=1)
    base = np.arange(nb) * k
    idx = np.stack([base + np.minimum(lo, hi), base + np.maximum(lo, hi)], axis=1).ravel()
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _disturbances(inp: Inputs):
    return Disturbances.paper() if inp.disturbance else Disturbances()


def _family(inp: Inputs) -> list[tuple[str, RollPlant]]:
    out = [("nominal", inp.plant)]
    if inp.uncertainty:
        u = UNCERTAINTY
        for f1 in (1 - u, 1 + u):
            for f2 in (1 - u, 1 + u):
                out.append((f"A1×{f1:g}, A2×{f2:g}",
                            inp.plant.replace(A1=inp.plant.A1 * f1, A2=inp.plant.A2 * f2)))
    return out


def simulate_controller(inp: Inputs, ctl: PidSet) -> dict[str, Any]:
    """The scenario run with ``ctl`` on the nominal plant (and the ±30 % corners of A1, A2
    when asked): metrics of every run, decimated traces."""
    fam = _family(inp)
    with field_errors("scenario"):
        res = simulate([p for _, p in fam], [ctl.pids] * len(fam), duration=inp.duration,
                       reference=Step(inp.step), disturbances=_disturbances(inp),
                       noise_var=inp.noise_var, seed=inp.seed, limits=inp.limits,
                       metric_options=MetricOptions(),
                       reference_model=(False if ctl.reference_model is None
                                        else ctl.reference_model))
    t = res.t
    runs = []
    for i, (label, _) in enumerate(fam):
        tr: dict[str, Any] = {}
        for sig in ("roll", "u_fin", "u_thruster"):
            if i > 0 and sig != "roll":
                continue
            te, ye = envelope(t, res.signal(sig)[i])
            tr[sig] = {"t": encode_array(te), "y": encode_array(ye)}
        runs.append({"label": label, "metrics": res.metrics.run(i), "trace": tr})
    return {"runs": runs}
