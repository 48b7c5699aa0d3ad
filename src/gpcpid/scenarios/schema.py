"""TOML schema of a ``gpcpid simulate`` scenario (every section and key optional; unknown keys
are errors; units degrees and seconds).

.. code-block:: toml

    name = "E2 high altitude, both actuators"

    [plant]                 # the plant the autopilot is designed for
    condition = "high"      # high | middle | low (paper eq. 26-28)
    # A1 = 0.02             # overrides of the condition's coefficients
    # A2 = 0.1
    # KA3 = 0.35
    [plant.fin]             # w [rad/s], eta, delay [s], limit [deg]
    limit = 10.0
    [plant.thruster]
    limit = 3.0
    # [plant.sensor]        # k, wn [rad/s], xi

    [perturb]               # the simulated plant differs from the design plant (robustness)
    A1_factor = 1.3         # A1, A2, KA3 as factors ..._factor or absolute values,
    # fin_delay = 0.015     # fin_/thruster_{w,eta,delay,limit}, sensor_{k,wn,xi}

    [design]                # gpcpid.gpc.autopilot.design_autopilot
    actuators = "both"      # both | fin | thruster
    p = 30
    m = 6
    Ts = 0.01
    # R_fin = 125.0         # default per condition (paper Tables 3-4)
    # R_thruster = 250.0
    # reduction = "dominant"
    # numerator = "lump"

    [controller]            # how the PIDs run
    anti_windup = "back-calculation"   # back-calculation | conditional | none
    # tracking_time = 1.0   # back-calculation Tt [s]; default from the gains
    # rate_limit_fin = 200.0          # deg/s; default none
    # rate_limit_thruster = 200.0
    # [controller.gains.fin]          # explicit gains instead of the design
    # kp = 1.0
    # ki = 0.1
    # kd = 0.5
    # tf = 0.01

    [simulation]
    duration = 200.0
    reference = "step:20"   # step:A[:T0] | ramp:S[:T0] | square:A:P[:T0] | csv:PATH
    limits = true
    noise_var = 0.0         # deg^2, Gaussian, added to the sensor reading
    seed = 0
    divergence_bound = 1e4  # deg

    [disturbance]           # steps; paper = true gives 1 deg fin + 0.3 deg thruster at 100 s
    paper = false
    # fin = 1.0
    # fin_start = 100.0
    # thruster = 0.3
    # thruster_start = 100.0
    # moment = 0.0
    # moment_start = 0.0

    [thruster]              # the thruster valve the autopilot runs with
    model = "continuous"    # continuous (paper) | pwpf (on/off valve + PWPF modulator)
    # km = 4.5              # PWPF settings (model = "pwpf"; defaults Krovel 2005):
    # tm = 0.85             #   prefilter gain, time constant [s],
    # u_on = 0.45           #   trigger thresholds relative to the full opening,
    # u_off = 0.15
    # min_on = 0.01         #   valve minimum on-time [s],
    # substeps = 10         #   modulator samples per control sample

    [metrics]
    rise_low = 0.1
    rise_high = 0.9
    settling_band = 0.02
    steady_window = 10.0
    variance_window = [20.0]    # [t0] or [t0, t1]
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gpcpid.defaults import (
    DEFAULT_DURATION,
    DEFAULT_MS,
    DEFAULT_REFERENCE,
    DEFAULT_TS,
    MAX_CONTROL_HORIZON,
    MAX_PREDICTION_HORIZON,
    PAPER_HORIZONS,
)
from gpcpid.errors import InputError
from gpcpid.files.tomlfile import read_toml
from gpcpid.plant import condition as make_condition
from gpcpid.plant.perturb import perturb
from gpcpid.resources import MAX_NAME_CHARS, check_nesting
from gpcpid.sim.metrics import MetricOptions, unavailable_metrics
from gpcpid.sim.signals import Disturbances, parse_reference

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

# (the design, the PID, the PWPF modulator and the simulator compile numba code: they are
# imported inside the functions that build a run, so that validating a scenario stays light)

__all__ = ["Scenario", "build_simulation", "design_plant", "disturbances_and_metrics",
           "load_scenario", "parse_scenario", "perturbed_plant", "scenario_warnings"]

# strict: a boolean is not an integer, "0.5" is not a number (an integer is a valid float)
_CFG = ConfigDict(extra="forbid", frozen=True, strict=True)


class _Base(BaseModel):
    model_config = _CFG


class ActuatorSpec(_Base):
    w: float | None = Field(None, gt=0, allow_inf_nan=False)
    eta: float | None = Field(None, gt=0, allow_inf_nan=False)
    delay: float | None = Field(None, ge=0, allow_inf_nan=False)
    limit: float | None = Field(None, gt=0)


class SensorSpec(_Base):
    k: float | None = Field(None, allow_inf_nan=False)
    wn: float | None = Field(None, gt=0, allow_inf_nan=False)
    xi: float | None = Field(None, gt=0, allow_inf_nan=False)


class PlantSpec(_Base):
    condition: Literal["high", "middle", "low"] = "high"
    A1: float | None = Field(None, allow_inf_nan=False)
    A2: float | None = Field(None, allow_inf_nan=False)
    KA3: float | None = Field(None, allow_inf_nan=False)
    fin: ActuatorSpec = ActuatorSpec()
    thruster: ActuatorSpec = ActuatorSpec()
    sensor: SensorSpec = SensorSpec()


class PerturbSpec(_Base):
    A1: float | None = Field(None, allow_inf_nan=False)
    A2: float | None = Field(None, allow_inf_nan=False)
    KA3: float | None = Field(None, allow_inf_nan=False)
    A1_factor: float | None = Field(None, allow_inf_nan=False)
    A2_factor: float | None = Field(None, allow_inf_nan=False)
    KA3_factor: float | None = Field(None, allow_inf_nan=False)
    fin_w: float | None = Field(None, gt=0, allow_inf_nan=False)
    fin_eta: float | None = Field(None, gt=0, allow_inf_nan=False)
    fin_delay: float | None = Field(None, ge=0, allow_inf_nan=False)
    fin_limit: float | None = Field(None, gt=0)
    thruster_w: float | None = Field(None, gt=0, allow_inf_nan=False)
    thruster_eta: float | None = Field(None, gt=0, allow_inf_nan=False)
    thruster_delay: float | None = Field(None, ge=0, allow_inf_nan=False)
    thruster_limit: float | None = Field(None, gt=0)
    sensor_k: float | None = Field(None, allow_inf_nan=False)
    sensor_wn: float | None = Field(None, gt=0, allow_inf_nan=False)
    sensor_xi: float | None = Field(None, gt=0, allow_inf_nan=False)


class DesignSpec(_Base):
    actuators: Literal["both", "fin", "thruster"] = "both"
    p: int | None = Field(None, ge=1, le=MAX_PREDICTION_HORIZON)
    m: int | None = Field(None, ge=1, le=MAX_CONTROL_HORIZON)
    Ts: float = Field(DEFAULT_TS, gt=0, allow_inf_nan=False)
    R_fin: float | None = Field(None, gt=0, allow_inf_nan=False)
    R_thruster: float | None = Field(None, gt=0, allow_inf_nan=False)
    reduction: str | None = None
    numerator: str | None = None
    weights: Literal["auto", "manual"] | None = None
    ms: float = Field(DEFAULT_MS, gt=1, allow_inf_nan=False)
    allocation: Literal["joint", "independent"] | None = None
    integral: Literal["fin", "thruster", "separate"] | None = None
    # "auto", "none" or a fraction in (0, 1] of the actuators' authority
    reference_model: str | float = "auto"


class GainsSpec(_Base):
    kp: float = Field(allow_inf_nan=False)
    ki: float = Field(allow_inf_nan=False)
    kd: float = Field(allow_inf_nan=False)
    tf: float = Field(0.01, ge=0, allow_inf_nan=False)
    post: float = Field(0.0, allow_inf_nan=False)


class ChannelGains(_Base):
    fin: GainsSpec | None = None
    thruster: GainsSpec | None = None


class ControllerSpec(_Base):
    # None: the design's own choice (conditional with automatic weights), back-calculation
    # for explicit gains
    anti_windup: Literal["back-calculation", "conditional", "none"] | None = None
    tracking_time: float | None = Field(None, gt=0, allow_inf_nan=False)
    rate_limit_fin: float | None = Field(None, gt=0)
    rate_limit_thruster: float | None = Field(None, gt=0)
    derivative_on: Literal["measurement", "error"] | None = None
    gains: ChannelGains | None = None


class SimulationSpec(_Base):
    duration: float = Field(DEFAULT_DURATION, gt=0, allow_inf_nan=False)
    reference: str | float = DEFAULT_REFERENCE
    limits: bool = True
    noise_var: float = Field(0.0, ge=0, allow_inf_nan=False)
    seed: int = Field(0, ge=0, le=2**64 - 1)
    divergence_bound: float = Field(1e4, gt=0, allow_inf_nan=False)


class DisturbanceSpec(_Base):
    paper: bool = False
    fin: float = Field(0.0, allow_inf_nan=False)
    fin_start: float = Field(0.0, ge=0, allow_inf_nan=False)
    thruster: float = Field(0.0, allow_inf_nan=False)
    thruster_start: float = Field(0.0, ge=0, allow_inf_nan=False)
    moment: float = Field(0.0, allow_inf_nan=False)
    moment_start: float = Field(0.0, ge=0, allow_inf_nan=False)


class ThrusterSpec(_Base):
    model: Literal["continuous", "pwpf"] = "continuous"
    km: float | None = Field(None, gt=0, allow_inf_nan=False)
    tm: float | None = Field(None, gt=0, allow_inf_nan=False)
    u_on: float | None = Field(None, gt=0, allow_inf_nan=False)
    u_off: float | None = Field(None, ge=0, allow_inf_nan=False)
    min_on: float | None = Field(None, ge=0, allow_inf_nan=False)
    substeps: int | None = Field(None, ge=1, le=1000)


class MetricsSpec(_Base):
    rise_low: float = Field(0.1, ge=0, le=1)
    rise_high: float = Field(0.9, ge=0, le=1)
    settling_band: float = Field(0.02, gt=0, lt=1)
    steady_window: float = Field(10.0, ge=0, allow_inf_nan=False)
    variance_window: list[float] = Field(default_factory=lambda: [20.0])

    @field_validator("variance_window")
    @classmethod
    def _vw(cls, v: list[float]) -> list[float]:
        if not 1 <= len(v) <= 2 or not all(math.isfinite(x) and x >= 0 for x in v):
            raise ValueError("must be [t0] or [t0, t1] with finite times >= 0")
        if len(v) == 2 and v[1] <= v[0]:
            raise ValueError("must satisfy t0 < t1")
        return v


class Scenario(_Base):
    """A whole scenario; every section optional."""

    name: str | None = Field(None, max_length=MAX_NAME_CHARS)
    description: str | None = Field(None, max_length=16 * MAX_NAME_CHARS)
    plant: PlantSpec = PlantSpec()
    perturb: PerturbSpec = PerturbSpec()
    design: DesignSpec = DesignSpec()
    controller: ControllerSpec = ControllerSpec()
    simulation: SimulationSpec = SimulationSpec()
    disturbance: DisturbanceSpec = DisturbanceSpec()
    thruster: ThrusterSpec = ThrusterSpec()
    metrics: MetricsSpec = MetricsSpec()

    def with_overrides(self, **flat: Any) -> Scenario:
        """A copy with ``section.key`` values replaced (``None`` values are ignored), e.g.
        ``with_overrides(**{"design.p": 40, "simulation.noise_var": 0.09})``; validated."""
        data = self.model_dump()
        for key, val in flat.items():
            if val is None:
                continue
            node = data
            *path, last = key.split(".")
            for p in path:
                node = node[p]
            node[last] = val
        return parse_scenario(data)


def _loc(err: dict[str, Any]) -> str:
    loc = [str(x) for x in err.get("loc", ())]
    return ".".join(loc) or "scenario"


def parse_scenario(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Validate a scenario mapping; raises :class:`InputError` (one line naming the key)."""
    if not isinstance(data, dict):
        raise InputError(source, "must be a TOML table")
    check_nesting(data, "scenario")
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        errs = e.errors()
        err = errs[0]
        typ = err.get("type", "")
        msg = err.get("msg", "invalid")
        if typ == "extra_forbidden":
            msg = "unknown key (see docs/simulator.md for the schema)"
        elif typ == "literal_error":
            msg = msg.replace("Input should be", "must be")
        else:
            msg = msg.replace("Input should be", "must be")
        more = f" (+{len(errs) - 1} more)" if len(errs) > 1 else ""
        got = err.get("input") if typ != "extra_forbidden" else None
        if isinstance(got, dict):
            got = None
        raise InputError(_loc(err), msg + more, got) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    return parse_scenario(read_toml(path, field="scenario"), source=str(path))


def design_plant(sc: Scenario):
    """The plant the autopilot is designed for: ``[plant]`` (the condition and its
    overrides)."""
    pl = make_condition(sc.plant.condition)
    top = {k: getattr(sc.plant, k) for k in ("A1", "A2", "KA3") if getattr(sc.plant, k)
           is not None}
    for part in ("fin", "thruster", "sensor"):
        spec = getattr(sc.plant, part).model_dump(exclude_none=True)
        if spec:
            top[part] = dataclasses.replace(getattr(pl, part), **spec)
    if top:
        pl = pl.replace(**top)
    return pl


def perturbed_plant(sc: Scenario, pl):
    """The simulated plant: ``pl`` (the design plant) changed by ``[perturb]``."""
    d = sc.perturb.model_dump(exclude_none=True)
    ch: dict[str, float] = {}
    for k in ("A1", "A2", "KA3"):
        if k in d and f"{k}_factor" in d:
            raise InputError(f"perturb.{k}", f"give {k} or {k}_factor, not both")
        if f"{k}_factor" in d:
            ch[k] = getattr(pl, k) * d.pop(f"{k}_factor")
    ch.update(d)
    return perturb(pl, **ch) if ch else pl


def build_simulation(sc: Scenario) -> dict[str, Any]:
    """Everything :func:`gpcpid.sim.simulate.simulate` needs, built from a scenario.

    Returns a dict with ``design_plant``, ``plant`` (simulated, after ``[perturb]``),
    ``design`` (an ``AutopilotDesign`` or ``None`` when explicit gains are given),
    ``controllers``, ``kwargs`` (the keyword arguments of ``simulate``) and ``design_dict``
    (the JSON of ``gpcpid design --json``, or a gains-only record for explicit gains)."""
    from gpcpid.control.pid import DiscretePid, PidGains  # heavy: numba

    dp = design_plant(sc)
    pl = perturbed_plant(sc, dp)
    hp = PAPER_HORIZONS[0] if sc.design.p is None else sc.design.p
    if sc.design.m is not None and sc.design.m > hp:
        raise InputError("design.m", f"control horizon must be <= prediction horizon "
                         f"p={hp}", sc.design.m)
    Ts = sc.design.Ts
    c = sc.controller
    pid_kw: dict[str, Any] = {} if c.anti_windup is None else {"anti_windup": c.anti_windup}
    if c.tracking_time is not None:
        pid_kw["tracking_time"] = c.tracking_time
    if c.derivative_on is not None:
        pid_kw["derivative_on"] = c.derivative_on
    rate = {"fin": c.rate_limit_fin, "thruster": c.rate_limit_thruster}
    chans = {"both": ("fin", "thruster"), "fin": ("fin",),
             "thruster": ("thruster",)}[sc.design.actuators]
    design = None
    if c.gains is not None and any(getattr(c.gains, ch) is not None for ch in chans):
        ctl = {}
        for ch in chans:
            g = getattr(c.gains, ch)
            if g is None:
                raise InputError(f"controller.gains.{ch}", "gains needed for every actuator in "
                                 f"use (design.actuators = {sc.design.actuators!r})")
            kw = dict(pid_kw)
            if rate[ch] is not None:
                kw["rate_limit"] = rate[ch]
            ctl[ch] = DiscretePid(PidGains(g.kp, g.ki, g.kd, g.tf), Ts, post=g.post, **kw)
        design_dict: dict[str, Any] = {
            "condition": dp.name, "Ts": Ts, "source": "scenario gains",
            "plant": dp.to_dict(),
            "channels": {ch: {"gains": getattr(c.gains, ch).model_dump()} for ch in chans}}
    else:
        from gpcpid.control.reference_model import parse_reference_authority  # numba: deferred
        from gpcpid.gpc.autopilot import design_autopilot  # numba (the PID): deferred

        dkw: dict[str, Any] = {}
        if sc.design.reduction is not None:
            dkw["reduction"] = sc.design.reduction
        if sc.design.numerator is not None:
            dkw["numerator"] = sc.design.numerator
        ra = parse_reference_authority(sc.design.reference_model, "design.reference_model",
                                       text=False)
        design = design_autopilot(dp, sc.design.actuators, p=sc.design.p, m=sc.design.m,
                                  Ts=Ts, R_fin=sc.design.R_fin, R_thruster=sc.design.R_thruster,
                                  weights=sc.design.weights, ms=sc.design.ms,
                                  allocation=sc.design.allocation,
                                  integral=sc.design.integral,
                                  reference_authority=ra, **dkw)
        ctl = {}
        for ch, cd in design.channels.items():
            kw = dict(pid_kw)
            if rate[ch] is not None:
                kw["rate_limit"] = rate[ch]
            ctl[ch] = cd.pid(**kw)
        design_dict = None  # computed lazily by the caller (margins cost ~1 s)
    dist, opts = disturbances_and_metrics(sc)
    s = sc.simulation
    kwargs = {"duration": s.duration, "reference": parse_reference(s.reference),
              "disturbances": dist, "noise_var": s.noise_var, "seed": s.seed,
              "limits": s.limits, "metric_options": opts,
              "divergence_bound": s.divergence_bound}
    kwargs.update(_thruster_kwargs(sc))
    from gpcpid.control.feedforward import reference_plan  # numba: deferred, as above

    kwargs["reference_model"] = (False if design is None else
                                 reference_plan(design.reference_model, design.feedforward))
    return {"design_plant": dp, "plant": pl, "design": design, "controllers": ctl,
            "kwargs": kwargs, "design_dict": design_dict}


def disturbances_and_metrics(sc: Scenario) -> tuple[Disturbances, MetricOptions]:
    """The scenario's :class:`Disturbances` and :class:`MetricOptions` (cheap: no design)."""
    d = sc.disturbance
    if d.paper:
        if any((d.fin, d.thruster, d.moment)):
            raise InputError("disturbance.paper", "give paper = true or explicit values, "
                             "not both")
        dist = Disturbances.paper()
    else:
        dist = Disturbances(fin=d.fin, fin_start=d.fin_start, thruster=d.thruster,
                            thruster_start=d.thruster_start, moment=d.moment,
                            moment_start=d.moment_start)
    m = sc.metrics
    vw = (m.variance_window[0], m.variance_window[1] if len(m.variance_window) > 1 else None)
    opts = MetricOptions(rise_low=m.rise_low, rise_high=m.rise_high,
                         settling_band=m.settling_band, steady_window=m.steady_window,
                         variance_window=vw)
    return dist, opts


def scenario_warnings(sc: Scenario) -> dict[str, str]:
    """``{field: why}`` for what the scenario asks that cannot act on its run: a disturbance
    that starts after the end, a metric window longer than the run
    (:func:`gpcpid.sim.metrics.unavailable_metrics`; keyed by the window's setting,
    ``metrics.steady_window`` or ``metrics.variance_window``)."""
    dist, opts = disturbances_and_metrics(sc)
    Ts = sc.design.Ts
    n = math.floor(sc.simulation.duration / Ts + 1e-9) + 1
    out = dist.inactive((n - 1) * Ts)
    why = unavailable_metrics(opts, n, Ts)
    ss = [k for k in why if k != "error_variance"]
    if ss:
        out["metrics.steady_window"] = f"{why[ss[0]]} ({', '.join(ss)}: null)"
    if "error_variance" in why:
        out["metrics.variance_window"] = f"{why['error_variance']} (error_variance: null)"
    return out


def _thruster_kwargs(sc: Scenario) -> dict[str, Any]:
    """``thruster``/``pwpf`` keyword arguments of ``simulate`` from ``[thruster]`` (none for
    the continuous valve)."""
    from gpcpid.control.pwpf import PwpfSettings  # heavy: numba (the modulator)

    th = sc.thruster.model_dump(exclude_none=True)
    model = th.pop("model")
    if model == "continuous":
        if th:
            raise InputError(f"thruster.{sorted(th)[0]}", 'modulator settings need model = '
                             '"pwpf" (--thruster pwpf)')
        return {}
    try:
        settings = PwpfSettings(**th)
    except InputError as err:
        raise InputError("thruster." + err.field.removeprefix("pwpf."), err.allowed,
                         err.got) from None
    return {"thruster": "pwpf", "pwpf": settings}
