"""The simulated cases of the experiments: the reference step, the input disturbances, the
sensor noise, the metric windows, and the time-optimal bound the settling is compared with."""

from __future__ import annotations

import math

from gpcpid.analysis.time_optimal import time_optimal
from gpcpid.errors import InputError
from gpcpid.plant.roll import RollPlant
from gpcpid.report.experiments.controllers import Controller
from gpcpid.report.options import ReproduceOptions
from gpcpid.report.simulation import Case, Run, run_cases
from gpcpid.sim.metrics import MetricOptions
from gpcpid.sim.signals import Disturbances, Step

__all__ = ["make_case", "metric_options", "simulate_cases", "time_optimal_bound"]

def _disturbances(opt: ReproduceOptions) -> Disturbances:
    td = opt.at(opt.disturbance_time)
    return Disturbances(fin=opt.disturbance_fin, fin_start=td, thruster=opt.disturbance_thruster,
                        thruster_start=td)


def make_case(plant: RollPlant, ctl: Controller, opt: ReproduceOptions, *, dist: bool = False,
              noise: bool = False, label: str = "") -> Case:
    """The reference step on ``plant`` under ``ctl``, with the input disturbances (``dist``)
    and the sensor noise (``noise``) of ``opt``."""
    return Case(plant=plant, controllers=ctl.pids,
                reference=Step(opt.reference_deg, opt.at(opt.reference_time)),
                disturbances=_disturbances(opt) if dist else Disturbances(),
                noise_var=opt.noise_variance if noise else 0.0,
                seed=opt.noise_seed, label=label or ctl.name,
                reference_model=ctl.reference_model)


def metric_options(opt: ReproduceOptions) -> MetricOptions:
    """The simulator's metric windows for these options: settling band, steady-state window
    (last 5 % of the run), variance window (from ``variance_from`` to the end)."""
    return MetricOptions(settling_band=opt.settle_band, steady_window=0.05 * opt.duration,
                         variance_window=(opt.at(opt.variance_from), None))


def simulate_cases(cases: list[Case], opt: ReproduceOptions) -> list[Run]:
    """Run ``cases`` in one batch over ``opt.duration`` with the metric windows of ``opt``."""
    return run_cases(cases, opt.duration, metric_options(opt))


def time_optimal_bound(plant: RollPlant, channels: tuple[str, ...], opt: ReproduceOptions
                       ) -> float:
    """Minimum time to move the roll by the step and stop, actuators at their limits
    (:func:`gpcpid.analysis.time_optimal.time_optimal`); ``nan`` where it does not exist."""
    try:
        return float(time_optimal(plant, abs(opt.reference_deg), tuple(channels)).time_s)
    except InputError:
        return math.nan
