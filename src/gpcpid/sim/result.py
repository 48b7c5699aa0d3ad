"""The result of a simulation: :class:`SimulationResult`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid import plotting
from gpcpid.control.pid import DiscretePid
from gpcpid.errors import InputError
from gpcpid.files import tables
from gpcpid.plant.roll import RollPlant
from gpcpid.sim.layout import SIGNALS
from gpcpid.sim.metrics import Metrics
from gpcpid.sim.signals import Disturbances, Reference

__all__ = ["SimulationResult"]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Immutable result of :func:`gpcpid.sim.simulate.simulate` (arrays are read-only).

    Attributes
    ----------
    t : (time,) sample times [s]
    traces : (batch, time, signal) or None
        Signals :data:`SIGNALS` at the samples: ``reference, roll, roll_rate, roll_measured``
        (sensor reading + noise, what the controllers see), ``u_fin, u_thruster`` (commands
        after saturation, what the actuators receive before any input disturbance),
        ``act_fin, act_thruster`` (actuator outputs delta_a and F). ``None`` unless recorded.
        After a divergence the remaining samples are NaN (and ``metrics.diverged`` is True).
    inputs : (time, 3) the disturbance inputs ``d_fin, d_thruster, m_dis`` at the samples
    metrics : :class:`gpcpid.sim.metrics.Metrics`, one entry per run
    integrators : (batch, 2) the PID integrator states (fin, thruster) after the last sample
    integrator_max : (batch, 2) the largest magnitude each integrator reached
    thruster : ``"continuous"`` or ``"pwpf"`` (on/off valve; ``u_thruster`` is then the valve
        command applied at each sample, ``-limit``, 0 or ``+limit``)
    pwpf : the modulator settings of each run (``thruster="pwpf"``), else None
    thruster_command : (batch, time) or None
        With the on/off valve and ``record``: the autopilot's thruster command at the samples
        (what the continuous valve would receive; the modulator's input before the input
        disturbance).
    reference_seen : (batch, time), (1, time) or None
        What the controllers see as their reference at the samples: the reference model's
        trajectory when the design has one (a feedforward's model response), else the
        reference itself; one row shared by every run when they all see the same.
    """

    t: np.ndarray
    traces: np.ndarray | None
    inputs: np.ndarray
    metrics: Metrics
    Ts: float
    plants: tuple[RollPlant, ...]
    controllers: tuple[dict[str, DiscretePid], ...]
    noise_var: np.ndarray
    seed: np.ndarray
    reference: Reference
    disturbances: Disturbances
    limits: bool = True
    integrators: np.ndarray | None = None
    integrator_max: np.ndarray | None = None
    signals: tuple[str, ...] = SIGNALS
    thruster: str = "continuous"
    pwpf: tuple[Any, ...] | None = None
    thruster_command: np.ndarray | None = None
    reference_seen: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("t", "traces", "inputs", "noise_var", "seed", "integrators",
                     "integrator_max", "thruster_command", "reference_seen"):
            a = getattr(self, name)
            if a is not None:
                a.setflags(write=False)

    @property
    def batch(self) -> int:
        return len(self.plants)

    @property
    def diverged(self) -> np.ndarray:
        return self.metrics.diverged

    def signal(self, name: str) -> np.ndarray:
        """``(batch, time)`` view of one recorded signal."""
        if self.traces is None:
            raise InputError("record", "traces were not recorded (simulate(..., record=True))")
        if name not in self.signals:
            raise InputError("signal", f"must be one of {list(self.signals)}", name)
        return self.traces[:, :, self.signals.index(name)]

    def to_dataframe(self, run: int | None = 0):
        """One run's trace as a pandas DataFrame (``run=None``: all runs, long format with a
        ``run`` column). See :func:`gpcpid.files.tables.to_dataframe`."""
        return tables.to_dataframe(self, run)

    def to_csv(self, path: Any, run: int | None = 0) -> None:
        tables.to_csv(self, path, run)

    def plot(self, run: int = 0, path: Any = None, **kw: Any):
        """Roll, reference and commands of one run (matplotlib; see :mod:`gpcpid.plotting`)."""
        return plotting.plot_result(self, run=run, path=path, **kw)
