"""The experiments' single door to the simulator (:func:`gpcpid.sim.simulate.simulate`).

Every run of every experiment goes through :func:`run_cases`; this module only groups an
experiment's :class:`Case` list into batches (one :func:`~gpcpid.sim.simulate.simulate` call per
reference, disturbances and reference model), and hands back each run's traces and the
simulator's own metrics (:mod:`gpcpid.sim.metrics`). No loop equations live here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.control.pid import DiscretePid
from gpcpid.plant.roll import RollPlant
from gpcpid.sim.metrics import MetricOptions
from gpcpid.sim.signals import Disturbances, Step

__all__ = ["Case", "Run", "run_cases"]


@dataclass(frozen=True)
class Case:
    """One closed-loop run: plant, the PID of each active channel (limits and anti-windup
    set), reference, input disturbances (added to the commands after saturation), variance of
    the white noise on the sensor reading [deg²], its seed, and the reference model whose
    trajectory the controllers see (None: the raw reference; the metrics always use the raw
    reference)."""

    plant: RollPlant
    controllers: dict[str, DiscretePid]
    reference: Step
    disturbances: Disturbances
    noise_var: float = 0.0
    seed: int = 0
    label: str = ""
    reference_model: Any = None


@dataclass
class Run:
    """One run: sample times, traces (``reference``, ``roll`` (true), ``roll_measured`` (what
    the PIDs saw, noise included), ``u_fin``/``u_thruster`` (saturated commands),
    ``act_fin``/``act_thruster`` (actuator outputs), ``roll_rate``), the simulator's metrics
    (:meth:`gpcpid.sim.metrics.Metrics.run`) and ``diverged``."""

    t: np.ndarray
    traces: dict[str, np.ndarray]
    metrics: dict[str, Any]
    diverged: bool
    extra: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, k: str) -> np.ndarray:
        return self.traces[k]


def run_cases(cases: Sequence[Case], duration: float, metric_options: MetricOptions
              ) -> list[Run]:
    """Simulate every case; cases sharing a reference, disturbances and reference model run as
    one batch."""
    # deferred: the simulator loads numba and scipy (seconds); the report's options do not
    from gpcpid.sim.simulate import SIGNALS, simulate

    out: list[Run | None] = [None] * len(cases)
    groups: dict[tuple[Step, Disturbances, Any], list[int]] = {}
    for i, c in enumerate(cases):
        groups.setdefault((c.reference, c.disturbances, c.reference_model), []).append(i)
    for (ref, dist, rm), idx in groups.items():
        res = simulate([cases[i].plant for i in idx], [cases[i].controllers for i in idx],
                       duration=duration, reference=ref, disturbances=dist,
                       noise_var=[cases[i].noise_var for i in idx],
                       seed=[cases[i].seed for i in idx], limits=True, record=True,
                       metric_options=metric_options,
                       reference_model=False if rm is None else rm)
        for j, i in enumerate(idx):
            tr = {name: np.array(res.traces[j, :, q]) for q, name in enumerate(SIGNALS)}
            m = res.metrics.run(j)
            out[i] = Run(t=np.array(res.t), traces=tr, metrics=m, diverged=bool(m["diverged"]))
    return [r for r in out if r is not None]
