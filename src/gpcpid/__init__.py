"""gpcpid: GPC-based PID design and exact sampled-data simulation for dual-actuator roll
autopilots (aerodynamic fin + continuous cold-gas thruster).

The main entry points, re-exported here:

* models: :class:`RollPlant`, :func:`condition`, :func:`from_physical`
* design: :func:`design_autopilot`, :func:`design_siso`, :func:`tune` (any SISO plant, any
  method), :func:`reduce`, :func:`gpc_pid`, the tuning rules :func:`zn_gains`,
  :func:`simc_gains`, :func:`amigo_gains`, :func:`migo_gains`, :func:`loop_margins`,
  :func:`time_optimal` (the physical bound), :func:`parse_tf`
* the controller: :class:`PidGains`, :class:`DiscretePid`, :func:`pid_step`, :func:`pid_tf`,
  :class:`ReferenceModel`
* simulation: :func:`simulate`, :func:`perturb`, :class:`SimulationResult`, :class:`Metrics`,
  :class:`MetricOptions`, :class:`Disturbances`, :func:`parse_reference`, :func:`load_scenario`
* campaigns and the paper: :func:`run_campaign`, :class:`CampaignSpec`, :func:`reproduce`,
  :class:`ReproduceOptions`

Each name lives in the module of its concept (``docs/architecture.md``); this namespace only
re-exports, lazily, so that ``import gpcpid`` costs nothing until a name is used.
"""

import importlib
from typing import TYPE_CHECKING, Any

from gpcpid.version import VERSION

# Public names and the submodule that defines each. They are imported on first access
# (PEP 562 module __getattr__), so that ``import gpcpid`` -- and ``gpcpid --help`` -- does not
# pay for numba, scipy, pandas and python-control until a command needs them.
_EXPORTS = {
    "CampaignSpec": "campaign", "run_campaign": "campaign",
    "AutopilotDesign": "gpc.autopilot", "design_autopilot": "gpc.autopilot",
    "ChannelDesign": "gpc.channel", "design_siso": "gpc.channel",
    "InputError": "errors",
    "parse_tf": "lti.expr",
    "Margins": "analysis.margins", "loop_margins": "analysis.margins",
    "MetricOptions": "sim.metrics", "Metrics": "sim.metrics",
    "DiscretePid": "control.pid", "PidGains": "control.pid", "pid_step": "control.pid",
    "pid_tf": "control.pid",
    "CONDITIONS": "plant", "Actuator": "plant", "RollPlant": "plant", "Sensor": "plant",
    "condition": "plant", "from_physical": "plant",
    "ReducedModel": "lti.reduction", "reduce": "lti.reduction",
    "ReproduceOptions": "report", "reproduce": "report",
    "load_scenario": "scenarios",
    "Disturbances": "sim.signals", "parse_reference": "sim.signals",
    "SimulationResult": "sim.simulate", "perturb": "plant.perturb", "simulate": "sim.simulate",
    "gpc_pid": "gpc.law",
    "tune": "tuning.tune",
    "time_optimal": "analysis.time_optimal",
    "analyze_loop": "analyze.write",
    "ReferenceModel": "control.reference_model",
    "amigo_gains": "tuning.amigo",
    "migo_gains": "tuning.migo",
    "simc_gains": "tuning.simc",
    "zn_gains": "tuning.ziegler_nichols",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from gpcpid.analysis.margins import Margins, loop_margins
    from gpcpid.analysis.time_optimal import time_optimal
    from gpcpid.analyze.write import analyze_loop
    from gpcpid.campaign import CampaignSpec, run_campaign
    from gpcpid.control.pid import DiscretePid, PidGains, pid_step, pid_tf
    from gpcpid.control.reference_model import ReferenceModel
    from gpcpid.errors import InputError
    from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot
    from gpcpid.gpc.channel import ChannelDesign, design_siso
    from gpcpid.gpc.law import gpc_pid
    from gpcpid.lti.expr import parse_tf
    from gpcpid.lti.reduction import ReducedModel, reduce
    from gpcpid.plant import CONDITIONS, Actuator, RollPlant, Sensor, condition, from_physical
    from gpcpid.plant.perturb import perturb
    from gpcpid.report import ReproduceOptions, reproduce
    from gpcpid.scenarios import load_scenario
    from gpcpid.sim.metrics import MetricOptions, Metrics
    from gpcpid.sim.signals import Disturbances, parse_reference
    from gpcpid.sim.simulate import SimulationResult, simulate
    from gpcpid.tuning.amigo import amigo_gains
    from gpcpid.tuning.migo import migo_gains
    from gpcpid.tuning.simc import simc_gains
    from gpcpid.tuning.tune import tune
    from gpcpid.tuning.ziegler_nichols import zn_gains


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'gpcpid' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))




__all__ = [
    "CONDITIONS",
    "Actuator",
    "AutopilotDesign",
    "CampaignSpec",
    "ChannelDesign",
    "DiscretePid",
    "Disturbances",
    "InputError",
    "Margins",
    "MetricOptions",
    "Metrics",
    "PidGains",
    "ReducedModel",
    "ReferenceModel",
    "ReproduceOptions",
    "RollPlant",
    "Sensor",
    "SimulationResult",
    "amigo_gains",
    "analyze_loop",
    "condition",
    "design_autopilot",
    "design_siso",
    "from_physical",
    "gpc_pid",
    "load_scenario",
    "loop_margins",
    "migo_gains",
    "parse_reference",
    "parse_tf",
    "perturb",
    "pid_step",
    "pid_tf",
    "reduce",
    "reproduce",
    "run_campaign",
    "simc_gains",
    "simulate",
    "time_optimal",
    "tune",
    "zn_gains",
]

__version__ = VERSION
