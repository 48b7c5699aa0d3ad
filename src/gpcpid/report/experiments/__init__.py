"""The paper's experiments E1-E8 (section 4; ``../shared/paper/READING.md`` section 3).

Each experiment builds its controllers with the library (GPC-PID: :func:`gpcpid.gpc.autopilot.
design_autopilot` with its defaults, i.e. automatic weights from an ``Ms`` target, joint
allocation, shared integral on the fin and the reference model; ``weights="manual"`` gives the
previous default weights in the paper's literal loop. ZN-PID: :func:`gpcpid.tuning.
ziegler_nichols.zn_gains` on each actuator channel's exact full-order frequency response with its
delay), runs its cases through the simulator in one batch, measures, and returns an
:class:`~gpcpid.report.claims.ExperimentResult`: the claim (paper numbers beside ours under the
same keys, whether it holds and why), figures and tables. Every controller compared is shown
with its ``Ms``, ``Mt`` and margins on the same full-order sampled-data loop
(:class:`gpcpid.analysis.loop_model.LoopModel`, :func:`gpcpid.analysis.margins.loop_margins_multi`).

* :mod:`~gpcpid.report.experiments.controllers`: the GPC-PID and ZN-PID controllers, robustness;
* :mod:`~gpcpid.report.experiments.cases`: the simulated cases and metric windows;
* :mod:`~gpcpid.report.experiments.presentation`: panels, formatting, sentences, tables;
* :mod:`~gpcpid.report.experiments.high_altitude` (E1, E2),
  :mod:`~gpcpid.report.experiments.energy` (E3, E4),
  :mod:`~gpcpid.report.experiments.versus_zn` (E5-E8).
"""

from __future__ import annotations

from collections.abc import Callable

from gpcpid.report.claims import ExperimentResult
from gpcpid.report.experiments.controllers import (
    Controller,
    design_for,
    gpc_controller,
    robustness,
    zn_controller,
)
from gpcpid.report.experiments.energy import experiment_e3, experiment_e4
from gpcpid.report.experiments.high_altitude import experiment_e1, experiment_e2
from gpcpid.report.experiments.versus_zn import (
    experiment_e5,
    experiment_e6,
    experiment_e7,
    experiment_e8,
)
from gpcpid.report.options import ReproduceOptions

__all__ = ["EXPERIMENTS", "FIGURES", "Controller", "design_for", "figure_names",
           "gpc_controller", "robustness", "zn_controller"]

EXPERIMENTS: dict[str, tuple[str, Callable[[ReproduceOptions], ExperimentResult]]] = {
    "E1": ("high altitude, fin only", experiment_e1),
    "E2": ("high altitude, fin + thruster", experiment_e2),
    "E3": ("R vs energy, high altitude", experiment_e3),
    "E4": ("R vs energy, low altitude", experiment_e4),
    "E5": ("tracking vs ZN", experiment_e5),
    "E6": ("input disturbance vs ZN", experiment_e6),
    "E7": ("measurement noise vs ZN", experiment_e7),
    "E8": ("±30 % A1, A2 vs ZN", experiment_e8),
}


FIGURES: dict[str, tuple[str, ...]] = {
    "E1": ("fig03_e1_roll", "fig04_e1_fin"),
    "E2": ("fig05_e2_roll", "fig06_e2_commands"),
    "E3": ("fig_e3_energy_high",),
    "E4": ("fig_e4_energy_low",),
    "E5": ("fig07_e5_tracking",),
    "E6": ("fig08_e6_disturbance",),
    "E7": ("fig09_e7_noise", "fig10_e7_error_variance"),
    "E8": ("fig11_e8_A1_gpc", "fig12_e8_A2_gpc", "fig13_e8_A1_zn", "fig14_e8_A2_zn"),
}


def figure_names(eid: str) -> tuple[str, ...]:
    """File stems of the figures experiment ``eid`` writes."""
    return FIGURES[eid]
