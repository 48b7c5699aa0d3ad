"""The designed autopilot of the dual-actuator roll loop: :func:`design_autopilot`.

Both actuators drive one rigid body and read one sensor. By default (automatic weights) they are
designed together: one GPC cost over both inputs on the shared error model
(``allocation="joint"``, :func:`gpcpid.gpc.weights.joint_gpc`), each move counted in units of
its actuator's authority, and run with one shared integral held by the fin (``integral="fin"``:
the fin holds the steady state, which costs no propellant, and what the fin's saturation cuts off
goes to the thruster; :mod:`gpcpid.control.pid`, pair mode). ``allocation="independent"`` keeps the
paper's literal structure (two SISO designs summed), ``integral="separate"`` two integrals.

The loop is analysed on the FULL-order plant (closed-loop eigenvalues, ``Ms``, margins with the
exact delay).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.analysis.closed_loop import closed_loop_poles, spectral_radius
from gpcpid.analysis.disk_margins import branches_cg, break_point_disk_margins
from gpcpid.analysis.freqresp import LoopResponse
from gpcpid.analysis.loop_model import LoopEvaluation, LoopModel
from gpcpid.analysis.margins import margins_at_input, margins_multi
from gpcpid.analysis.specification import LoopSpecification
from gpcpid.analysis.time_optimal import TimeOptimal, time_optimal
from gpcpid.control.feedforward import Feedforward, build_feedforward
from gpcpid.control.measurement_filter import measurement_filter_coefficients
from gpcpid.control.pid import DiscretePid, loop_controller
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.defaults import (
    DEFAULT_KAPPA,
    DEFAULT_MS,
    DEFAULT_Q_INTEGRAL,
    DEFAULT_R,
    DEFAULT_STEP,
    DEFAULT_TS,
)
from gpcpid.errors import InputError
from gpcpid.gpc.channel import (
    ChannelDesign,
    DiscreteModel,
    design_channel,
    reduce_and_discretize,
)
from gpcpid.gpc.integral import loop_ki, runtime_integral
from gpcpid.gpc.law import GpcPid
from gpcpid.gpc.memo import SEARCHES, exact_key
from gpcpid.gpc.spec import AutopilotOptions, resolve_autopilot_options
from gpcpid.gpc.verify import SpecificationCheck, check_specification
from gpcpid.gpc.weights import TuningInfo, design_gains, joint_gpc, manual_q, search_weights
from gpcpid.lti.reduction import ReducedModel
from gpcpid.plant.roll import RollPlant

__all__ = ["AutopilotDesign", "design_autopilot"]


@dataclass(frozen=True)
class AutopilotDesign:
    """The designed autopilot: plant, sample time, horizons and one :class:`ChannelDesign` per
    actuator in use, with the loop analysed on the full-order plant.

    ``allocation`` is ``"joint"`` (one cost over both inputs) or ``"independent"`` (one SISO
    design per actuator); ``integral`` the actuator that holds the pair's shared integral
    (``"fin"``/``"thruster"``) or ``"separate"`` (one per channel); ``tuning`` how the weights
    were chosen and the robustness reached; ``feedforward`` the model-following feedforward
    (:mod:`gpcpid.control.feedforward`; None: none); ``specification`` what the automatic design
    was asked to meet and ``check`` what the exact loop meets
    (:func:`gpcpid.gpc.verify.check_specification`; None with manual weights).
    """

    plant: RollPlant
    Ts: float
    p: int
    m: int
    channels: dict[str, ChannelDesign] = field(default_factory=dict)
    allocation: str = "independent"
    integral: str = "separate"
    tuning: TuningInfo | None = None
    reference_model: ReferenceModel | None = None
    feedforward: Feedforward | None = None
    specification: LoopSpecification | None = None
    check: SpecificationCheck | None = None

    def pids(self, **kw: Any) -> dict[str, DiscretePid]:
        """The discrete PIDs that run (pair mode set on the primary); ``kw`` forwarded."""
        return {ch: cd.pid(**kw) for ch, cd in self.channels.items()}

    def controllers(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return {ch: cd.controller_coefficients()[1] for ch, cd in self.channels.items()}

    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of the sampled-data loop on the full-order plant (shared integrator:
        see :mod:`gpcpid.analysis.closed_loop`)."""
        return closed_loop_poles(self.plant, self.controllers(), self.Ts)

    @property
    def spectral_radius(self) -> float:
        return spectral_radius(self.closed_loop_poles())

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def loop_model(self) -> LoopModel:
        """The full-order loop's :class:`gpcpid.analysis.loop_model.LoopModel` (the plant driven by
        the actuators in use)."""
        return LoopModel.from_roll(self.plant, list(self.channels), self.Ts)

    def loop_evaluation(self, model: LoopModel | None = None) -> LoopEvaluation:
        """Stability, ``Ms`` and ``Mt`` of the loop broken at the sensor (refined peak);
        ``model`` a :meth:`loop_model` already built."""
        model = self.loop_model() if model is None else model
        return model.evaluate([cd.controller_coefficients()[1]
                               for cd in self.channels.values()], refine=True)

    def loop_crossover(self, model: LoopModel | None = None) -> float:
        """Highest frequency [rad/s] where ``|L| = 1`` for the loop broken at the sensor
        (log-interpolated on the evaluation grid; ``nan`` if ``|L|`` never crosses 1);
        ``model`` a :meth:`loop_model` already built."""
        model = self.loop_model() if model is None else model
        L = model.loop_response([cd.controller_coefficients()[1]
                                 for cd in self.channels.values()])
        with np.errstate(divide="ignore"):  # |L| = 0 (a loop without that channel): -inf
            lm = np.log(np.abs(L))
        idx = np.flatnonzero(np.sign(lm[:-1]) * np.sign(lm[1:]) < 0)
        if idx.size == 0:
            return math.nan
        i = int(idx[-1])
        lw = np.log(model.w)
        f = lm[i] / (lm[i] - lm[i + 1])
        return float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))

    def time_optimal(self, step: float = DEFAULT_STEP) -> TimeOptimal:
        """Lower bound on the time to move the roll by ``step`` and stop with the actuators in
        use at their limits (:func:`gpcpid.analysis.time_optimal.time_optimal`)."""
        return time_optimal(self.plant, step, tuple(self.channels))

    def loop_controller(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` from ``[r, y]`` to ``[u_fin, u_thruster]``: see
        :func:`loop_controller`."""
        return loop_controller({ch: (cd.gains, cd.post, cd.derivative_on, cd.setpoint_weight)
                                for ch, cd in self.channels.items()}, self.Ts)

    def _branches(self) -> list[Any]:
        """Each channel's loop response ``Cy_i Gd_i``
        (:class:`gpcpid.analysis.freqresp.LoopResponse`, built from coefficients: no
        python-control objects)."""
        out = []
        for ch, cd in self.channels.items():
            _, cy = cd.controller_coefficients()
            num, den, L = self.plant.channel_coeffs(ch)
            out.append(LoopResponse.from_coeffs(cy, (num, den), L, self.Ts))
        return out

    def margins(self) -> dict[str, dict[str, Any]]:
        """Margins (exact delay) of each actuator's loop broken at that actuator's input with the
        other channel closed, and of the whole loop broken at the sensor (key ``"loop"``); each
        carries ``"stable"`` (closed-loop eigenvalues) and margins are ``null`` when the loop
        is unstable. Each also carries its loop-at-a-time disk margin (``"disk"``,
        :class:`gpcpid.analysis.disk_margins.DiskMargin`), and with two actuators ``"loop"``
        carries the multiloop disk margin at both actuator inputs at once
        (``"multiloop_disk"``)."""
        br = self._branches()
        st = self.stable
        disks = break_point_disk_margins(branches_cg(br), self.Ts, stable=st)
        out = {}
        for i, ch in enumerate(self.channels):
            out[ch] = margins_at_input(br, i, self.Ts, stable=st).to_dict()
            out[ch]["disk"] = disks.inputs[i].to_dict()
        out["loop"] = margins_multi(br, self.Ts, stable=st).to_dict()
        out["loop"]["disk"] = disks.sensor.to_dict()
        if disks.multiloop is not None:
            out["loop"]["multiloop_disk"] = disks.multiloop.to_dict()
        return out

    def _filter_dict(self) -> dict[str, Any]:
        tf = float(next(iter(self.channels.values())).filter_tf) if self.channels else 0.0
        return {"tf": tf, "form": "1/(1 + s Tf + (s Tf)^2/2), Tustin",
                "coefficients": measurement_filter_coefficients(tf, self.Ts).tolist()}

    def _channel_dict(self, ch: str, margins: dict[str, Any]) -> dict[str, Any]:
        cd = self.channels[ch]
        out = cd.to_dict(margins)
        wc = margins.get("wc", math.nan)
        wc = math.nan if wc is None else wc
        w_fit = wc if math.isfinite(wc) and wc > 0 else 1.0 / max(cd.reduced.delay, 1e-3)
        out["fit_errors"] = cd.reduced.fit_errors(w_max=w_fit).to_dict()
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``gpcpid design --json``; each channel's ``fit_errors`` are the
        reduction's errors up to that channel's crossover frequency."""
        mg = self.margins()
        ev = self.loop_evaluation()
        A, B, C, D = self.loop_controller()
        tun = self.tuning.to_dict() if self.tuning is not None else None
        try:
            t_opt: float | None = self.time_optimal().time_s
        except InputError:
            t_opt = None
        return {
            "condition": self.plant.name,
            "Ts": float(self.Ts),
            "p": int(self.p),
            "m": int(self.m),
            "plant": {"A1": float(self.plant.A1), "A2": float(self.plant.A2),
                      "KA3": float(self.plant.KA3)},
            "allocation": self.allocation,
            "integral": self.integral,
            "tuning": tun,
            "time_optimal_s": t_opt,
            "reference_model": (None if self.reference_model is None else
                                self.reference_model.to_dict()),
            "feedforward": None if self.feedforward is None else self.feedforward.to_dict(),
            "measurement_filter": self._filter_dict(),
            "specification": (None if self.specification is None else
                              self.specification.to_dict()),
            "specification_check": None if self.check is None else self.check.to_dict(),
            "channels": {ch: self._channel_dict(ch, mg[ch]) for ch in self.channels},
            "loop": {"margins": mg["loop"], "spectral_radius": self.spectral_radius,
                     "stable": self.stable, "ms": ev.ms, "mt": ev.mt,
                     "controller": {"Ts": float(self.Ts), "inputs": ["r", "y"],
                                    "outputs": ["u_fin", "u_thruster"],
                                    "A": A.tolist(), "B": B.tolist(), "C": C.tolist(),
                                    "D": D.tolist()}},
        }


def design_autopilot(plant: RollPlant, actuators: str = "both", *, p: int | None = None,
                     m: int | None = None, Ts: float = DEFAULT_TS, weights: str | None = None,
                     ms: float = DEFAULT_MS, allocation: str | None = None,
                     integral: str | None = None, R_fin: float | None = None,
                     R_thruster: float | None = None,
                     move_weights: tuple[float, float] | None = None,
                     mt: float | None = None, sensor_noise: float | None = None,
                     noise_cap: float | None = None, margins: str | None = None,
                     overshoot: float | str | None = None,
                     filter_tf: float | str | None = None,
                     noise_var: float | None = None, noise_authority: float | None = None,
                     reference_authority: float | str | None = "auto",
                     setpoint_weight: float | str = "auto",
                     feedforward: bool | str = "auto", reserve: float = 1.0,
                     **kw: Any) -> AutopilotDesign:
    """Design the GPC-based PID of every actuator in use (paper section 3).

    Parameters
    ----------
    plant : RollPlant
    actuators : {"both", "fin", "thruster"}
    p, m : int, optional
        Prediction and control horizons (``1 <= m <= p``); by default chosen by the automatic
        search among ``(30, 6)`` and ``(80, 4)``, and ``(30, 6)`` with manual weights.
    Ts : float
        Sample time [s].
    weights : {"auto", "manual"}, optional
        ``"auto"`` unless a weight (``R_fin``, ``R_thruster``, ``Q``, ``q_integral``,
        ``kappa``) is given: the weights giving the largest integral gain with the loop stable
        and ``Ms <= ms`` on the full-order plant.
    ms : float
        Maximum-sensitivity target of the automatic weights (loop broken at the sensor).
    allocation : {"joint", "independent"}, optional
        Two actuators: one cost over both inputs (default with automatic weights) or two SISO
        designs summed (default with manual weights: the paper's literal structure).
    integral : {"fin", "thruster", "separate"}, optional
        Which actuator holds the pair's single integral (default ``"fin"`` with automatic
        weights) or ``"separate"`` integrals (default with manual weights).
    R_fin, R_thruster : float, optional
        Manual move weights; defaults per condition from the paper's Tables 3-4
        (:data:`gpcpid.defaults.DEFAULT_R`).
    move_weights : (float, float), optional
        Relative move weights ``(w_fin, w_thruster)`` of the automatic joint design, each
        move counted in units of its actuator's limit (default ``(1, 1)``).
    mt : float, optional
        Also require ``Mt <= mt`` (complementary sensitivity) in the automatic search.
    sensor_noise : float, optional
        Variance [deg^2 per sample] of the white sensor noise the automatic design must
        tolerate (default :data:`gpcpid.defaults.DEFAULT_SENSOR_NOISE`, the paper's 0.09; 0:
        none): each command's closed-loop noise RMS must stay at most ``noise_cap`` times that
        actuator's limit, so noise does not hold the actuators in saturation.
    noise_cap : float, optional
        See ``sensor_noise`` (default :data:`gpcpid.defaults.DEFAULT_NOISE_CAP`).
    margins : {"mil", "none"}, optional
        Flight-control margins the automatic design must meet (default ``"mil"``: MIL-F-9490D,
        gain margin >= 6 dB up and down and phase margin >= 45 deg at the sensor and at each
        actuator input with the other loop closed).
    overshoot : float or "none", optional
        Cap on the linear loop's overshoot of a unit set-point step with the set-point weights
        (default :data:`gpcpid.defaults.DEFAULT_OVERSHOOT`); checked on the design, which is
        refused (a one-line error) when its set-point path exceeds it.
    filter_tf : float or "auto", optional
        The measurement filter's time constant [s] (:mod:`gpcpid.control.measurement_filter`):
        ``"auto"`` (default with automatic weights) designs it with the weights; a number fixes
        it (0: none, the default with manual weights: the paper's loop).
    noise_var, noise_authority : float, optional
        Older names of ``sensor_noise`` and ``noise_cap``.
    reference_authority : float, "auto" or None
        The autopilot's reference model (:mod:`gpcpid.control.reference_model`) bounds the command
        trajectory's acceleration to this fraction of the rigid body's acceleration with the
        actuators in use at their limits; ``None`` feeds the raw reference to the PIDs (the
        paper's loop). ``"auto"``: 0.5 (:data:`gpcpid.defaults.DEFAULT_REFERENCE_AUTHORITY`) with
        automatic weights, ``None`` with manual ones.
    feedforward : bool or "auto"
        The model-following feedforward (:mod:`gpcpid.control.feedforward`): the actuators
        driven along the reference model's trajectory open loop, the PIDs acting on the error
        from the nominal plant's response to it (set-point weight 1, derivative on the error
        unless given), the reference model without its smoothing filter. ``"auto"``: with
        automatic weights whenever there is a reference model.
    setpoint_weight : float or "auto"
        ``b`` in ``kp (b r - y)``. ``"auto"`` with the feedforward: 1. Else with automatic
        weights: 0 on the channel that
        holds the integral (its proportional and derivative act on the measurement, the
        reference enters through the integral: no set-point overshoot from the PID's zeros)
        and 1 on a pair's secondary (whose steady-state command must vanish: it has no
        integral to cancel a ``-kp y`` term); 1 everywhere (the paper's) with manual weights.
    reserve : float
        Design to the specification tightened by this factor in ``[1, 2]`` (automatic
        weights; :meth:`~gpcpid.analysis.specification.LoopSpecification.tightened`, which
        becomes the design's ``specification``): a gain schedule's nodes, whose interpolated
        gains must still meet it (``gpcpid sweep --spec-reserve``). Default 1: itself.
    **kw
        Forwarded to the channel designs (``Q``, ``q_scale``, ``q_integral``, ``kappa``,
        ``reduction``, ``numerator``, ``tail``, ``tau_f``, ``delay_rule``, ``derivative_on``,
        ``w_max``).

    The keywords are validated and resolved into one :class:`gpcpid.gpc.spec.AutopilotOptions`
    first; the design then runs in steps: the gains (:func:`_independent_channels` for the
    paper's two SISO designs with manual weights, else :func:`_manual_joint_gains` or
    :func:`_searched_gains` on the reduced, discretised channels), the channel designs
    (:func:`_channel_designs`) and the loop's completion (:func:`_complete`: pair mode, tuning
    record, reference model).

    Examples
    --------
    >>> from gpcpid.plant import condition
    >>> d = design_autopilot(condition("high"), "both")
    >>> sorted(d.channels), d.stable, d.allocation, d.tuning.ms <= 1.6 * 1.02
    (['fin', 'thruster'], True, 'joint', True)
    """
    opts = resolve_autopilot_options(
        plant, actuators, p=p, m=m, Ts=Ts, weights=weights, ms=ms, allocation=allocation,
        integral=integral, R_fin=R_fin, R_thruster=R_thruster, move_weights=move_weights, mt=mt,
        noise_var=noise_var, noise_authority=noise_authority,
        reference_authority=reference_authority, setpoint_weight=setpoint_weight, channel_kw=kw,
        sensor_noise=sensor_noise, noise_cap=noise_cap, margins=margins, overshoot=overshoot,
        filter_tf=filter_tf, feedforward=feedforward, reserve=reserve)
    if opts.mode == "manual" and opts.allocation == "independent":
        hp, hm = opts.horizons[0]
        return _complete(plant, opts, _independent_channels(plant, opts),
                         _Gains(p=hp, m=hm, ms_target=opts.ms,
                                filter_tf=float(opts.filter_tf or 0.0)))
    prep = {ch: reduce_and_discretize(*plant.channel_coeffs(ch), opts.Ts, opts.reduction,
                                      opts.w_max, opts.delay_rule) for ch in opts.names}
    models = [prep[ch][1] for ch in opts.names]
    if opts.mode == "manual":  # joint cost with manual weights
        g = _manual_joint_gains(plant, opts, models)
        return _complete(plant, opts, _channel_designs(plant, opts, prep, g), g)
    return _checked(plant, opts, prep, models)


_MARGINS = (1.0, 1.01, 1.03)
"""The grid screen's margin factors of the tries of :func:`_checked`: the first try screens
at the specification itself; a design the exact check refuses is searched again with every
grid constraint tightened by the next factor (``Ms / f``, ``noise cap / f``, the margins times
``f``)."""


def _checked(plant: RollPlant, opts: AutopilotOptions,
             prep: dict[str, tuple[ReducedModel, DiscreteModel]],
             models: list[DiscreteModel]) -> AutopilotDesign:
    """The automatic design checked on the exact loop against its specification
    (:func:`gpcpid.gpc.verify.check_specification`): never returned when it misses it."""
    spec = opts.spec
    assert spec is not None
    limits = {ch: plant.actuator(ch).limit for ch in opts.names}
    step = DEFAULT_STEP if opts.reference_authority is not None else 1.0
    failure = ("ms", "")
    for f in _MARGINS:
        grid = spec.tightened(f)
        g = _searched_gains(plant, dataclasses.replace(opts, spec=grid), models)
        d = _complete(plant, opts, _channel_designs(plant, opts, prep, g), g)
        chk = check_specification(d, spec, limits, step)
        miss = chk.failure()
        if miss is None:
            return dataclasses.replace(d, specification=spec, check=chk)
        failure = miss
        if miss[0] == "overshoot":  # the 2-DOF part's, not the search's: tightening won't help
            break
    raise InputError(failure[0], f"the design misses the specification on the exact loop "
                     f"({spec.describe()}): {failure[1]}")


@dataclass(frozen=True)
class _Gains:
    """The GPCs of the channels in use (``gpcs``, their weights ``Q``, ``R``) at the horizons
    ``p, m``; ``x`` the searched normalised weights (None: manual), ``evaluations`` the
    search's, ``model`` its full-order :class:`gpcpid.analysis.loop_model.LoopModel` (None:
    built when needed) and ``ms_target`` the Ms target as checked."""

    p: int
    m: int
    ms_target: float
    gpcs: list[GpcPid] = field(default_factory=list)
    Q: list[np.ndarray] = field(default_factory=list)
    R: list[float] = field(default_factory=list)
    x: np.ndarray | None = None
    evaluations: int = 0
    model: LoopModel | None = None
    filter_tf: float = 0.0


def _manual_R(plant: RollPlant, opts: AutopilotOptions) -> dict[str, float]:
    """The manual move weights: as given, else the condition's (paper Tables 3-4)."""
    defaults = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
    return {"fin": defaults["fin"] if opts.R_fin is None else opts.R_fin,
            "thruster": defaults["thruster"] if opts.R_thruster is None else opts.R_thruster}


def _independent_channels(plant: RollPlant, opts: AutopilotOptions
                          ) -> dict[str, ChannelDesign]:
    """The paper's structure with manual weights: one SISO design per actuator."""
    Rs = _manual_R(plant, opts)
    hp, hm = opts.horizons[0]
    return {ch: dataclasses.replace(
        design_channel(plant, ch, p=hp, m=hm, Ts=opts.Ts, R=Rs[ch], weights="manual",
                       **opts.channel_kw),
        setpoint_weight=opts.setpoint_weights[ch], filter_tf=float(opts.filter_tf or 0.0))
        for ch in opts.names}


def _manual_joint_gains(plant: RollPlant, opts: AutopilotOptions,
                        models: list[DiscreteModel]) -> _Gains:
    """One GPC cost over the actuators with manual weights (``Q`` normalised by the pair's
    authority ``sum_i |b1 + b2|_i ulim_i``)."""
    kw = opts.channel_kw
    given = _manual_R(plant, opts)
    Rs_ = [float(given[ch]) for ch in opts.names]
    limits = [plant.actuator(ch).limit for ch in opts.names]
    beta = sum(abs(dm.b1 + dm.b2) * (u if math.isfinite(u) else 1.0)
               for dm, u in zip(models, limits, strict=True))
    Qm = manual_q(kw.get("Q"), kw.get("q_scale") or "normalized",
                  DEFAULT_Q_INTEGRAL if kw.get("q_integral") is None else kw["q_integral"],
                  DEFAULT_KAPPA if kw.get("kappa") is None else kw["kappa"], beta)
    hp, hm = opts.horizons[0]
    gpcs = joint_gpc(models, p=hp, m=hm, Q=Qm, Rs=Rs_, tau_f=opts.tau_f, tail=opts.tail)
    return _Gains(p=hp, m=hm, ms_target=opts.ms, gpcs=gpcs, Q=[Qm] * len(opts.names), R=Rs_,
                  filter_tf=float(opts.filter_tf or 0.0))


def _searched_gains(plant: RollPlant, opts: AutopilotOptions,
                    models: list[DiscreteModel]) -> _Gains:
    """The automatic weights: searched on the full-order loop (:func:`search_weights`)."""
    names = list(opts.names)
    spec = opts.spec
    assert spec is not None  # automatic weights always carry their specification
    limits = [plant.actuator(ch).limit for ch in names]
    joint = opts.allocation == "joint"
    model = LoopModel.from_roll(plant, names, opts.Ts)  # also the final design's loop_model()
    # the search is a pure function of these (the full-order loop is the plant's at Ts):
    # memoised in this process (gpcpid.gpc.memo), the result copied out
    key = exact_key(("search_weights", plant, names, opts.Ts, models, opts.horizons, spec,
                     joint, opts.integral, opts.tau_f, opts.tail, opts.numerator, limits,
                     opts.move_weights, opts.filter_tf))
    hit = SEARCHES.get(key)
    if hit is None:
        hit = search_weights(model, models, list(opts.horizons), spec=spec, joint=joint,
                             integral=opts.integral, names=names, tau_f=opts.tau_f,
                             tail=opts.tail, numerator=opts.numerator, limits=limits,
                             move_weights=opts.move_weights, filter_tf=opts.filter_tf)
        hit[0].setflags(write=False)
        SEARCHES.put(key, hit)
    x, hp, hm, n_eval, ftf = hit
    x = x.copy()
    gpcs, Qs, Rl = design_gains(models, x, p=hp, m=hm, joint=joint, tau_f=opts.tau_f,
                                tail=opts.tail, numerator=opts.numerator, limits=limits,
                                move_weights=opts.move_weights)
    return _Gains(p=hp, m=hm, ms_target=spec.ms, gpcs=gpcs, Q=Qs, R=Rl, x=x,
                  evaluations=n_eval, model=model, filter_tf=ftf)


def _channel_designs(plant: RollPlant, opts: AutopilotOptions,
                     prep: dict[str, tuple[ReducedModel, DiscreteModel]], g: _Gains
                     ) -> dict[str, ChannelDesign]:
    """One :class:`ChannelDesign` per channel from its reduced and discrete models and GPC."""
    chans = {}
    for i, ch in enumerate(opts.names):
        red, dm = prep[ch]
        chans[ch] = ChannelDesign(name=ch, plant_num=tuple(red.full_num),
                                  plant_den=tuple(red.full_den),
                                  plant_delay=float(plant.actuator(ch).delay), reduced=red,
                                  discrete=dm, Q=g.Q[i], R=float(g.R[i]), gpc=g.gpcs[i],
                                  p=g.p, m=g.m, derivative_on=opts.derivative_on,
                                  setpoint_weight=opts.setpoint_weights[ch],
                                  anti_windup="conditional" if opts.mode == "auto"
                                  else "back-calculation", filter_tf=g.filter_tf)
    return chans


def _tuning_info(opts: AutopilotOptions, g: _Gains, chans: dict[str, ChannelDesign],
                 ev: LoopEvaluation) -> TuningInfo:
    """How the weights were chosen and the robustness reached (``ev``: the loop's)."""
    names = list(chans)
    ref = names.index(opts.integral) if opts.integral in names else 0
    ki = loop_ki([cd.gains for cd in chans.values()],
                 [cd.discrete for cd in chans.values()], ref)
    x = g.x
    return TuningInfo(weights=opts.mode, ms_target=g.ms_target if opts.mode == "auto" else None,
                      ms=ev.ms, mt=ev.mt, ki=float(ki),
                      rho=None if x is None else float(10.0 ** x[0]),
                      q_integral=None if x is None else float(10.0 ** x[1]),
                      q_rate=None if x is None or len(x) < 3 else float(10.0 ** x[2]),
                      p=int(g.p), m=int(g.m), evaluations=g.evaluations)


def _complete(plant: RollPlant, opts: AutopilotOptions, chans: dict[str, ChannelDesign],
              g: _Gains) -> AutopilotDesign:
    """Pair mode onto the channels, the tuning report and the reference model; ``g.model``
    the search's :class:`gpcpid.analysis.loop_model.LoopModel` of the same loop (None: built
    here)."""
    names = list(chans)
    gpcs: list[GpcPid] = [chans[ch].gpc for ch in names]
    kr, ovf = runtime_integral(gpcs, [chans[ch].discrete for ch in names], opts.integral,
                               names)
    chans = {ch: dataclasses.replace(chans[ch], Ki_run=kr[i], overflow=ovf[i])
             for i, ch in enumerate(names)}
    model = LoopModel.from_roll(plant, names, opts.Ts) if g.model is None else g.model
    d = AutopilotDesign(plant=plant, Ts=float(opts.Ts), p=int(g.p), m=int(g.m), channels=chans,
                        allocation=opts.allocation, integral=opts.integral)
    tun = _tuning_info(opts, g, chans, d.loop_evaluation(model))
    chans = {ch: dataclasses.replace(cd, tuning=tun) for ch, cd in chans.items()}
    d = dataclasses.replace(d, channels=chans, tuning=tun)
    if opts.reference_authority is None:
        return d
    try:
        m_max = d.time_optimal().m_max
    except InputError:  # an actuator without a limit: no authority bound to shape with
        return d
    wc = d.loop_crossover(model)
    omega = 0.5 * wc if math.isfinite(wc) and wc > 0 else None
    if opts.feedforward:  # the trajectory is followed open loop: no smoothing for the loop
        return dataclasses.replace(
            d, reference_model=ReferenceModel(opts.reference_authority * m_max, None),
            feedforward=build_feedforward(plant, names, opts.Ts, g.filter_tf))
    return dataclasses.replace(d, reference_model=ReferenceModel(
        opts.reference_authority * m_max, omega))
