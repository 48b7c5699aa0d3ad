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
from gpcpid.control.pid import DiscretePid, loop_controller
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.defaults import DEFAULT_KAPPA, DEFAULT_MS, DEFAULT_Q_INTEGRAL, DEFAULT_R
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.gpc.channel import (
    ACTUATOR_SETS,
    ALLOCATIONS,
    INTEGRAL_MODES,
    ChannelDesign,
    DiscreteModel,
    _auto_search,
    _check_ms,
    _horizons,
    _loop_ki,
    _prepare,
    _runtime_integral,
    _weight_mode,
    _weights,
    design_channel,
)
from gpcpid.gpc.law import GpcPid, check_gpc_settings
from gpcpid.gpc.weights import TuningInfo, design_gains, joint_gpc
from gpcpid.plant.roll import RollPlant

__all__ = ["AutopilotDesign", "design_autopilot"]


@dataclass(frozen=True)
class AutopilotDesign:
    """The designed autopilot: plant, sample time, horizons and one :class:`ChannelDesign` per
    actuator in use, with the loop analysed on the full-order plant.

    ``allocation`` is ``"joint"`` (one cost over both inputs) or ``"independent"`` (one SISO
    design per actuator); ``integral`` the actuator that holds the pair's shared integral
    (``"fin"``/``"thruster"``) or ``"separate"`` (one per channel); ``tuning`` how the weights
    were chosen and the robustness reached.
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

    def loop_model(self):
        """The full-order loop's :class:`gpcpid.gpc.search.LoopModel` (the plant driven by
        the actuators in use)."""
        from gpcpid.gpc.search import LoopModel

        return LoopModel.from_roll(self.plant, list(self.channels), self.Ts)

    def loop_evaluation(self, model: Any = None):
        """Stability, ``Ms`` and ``Mt`` of the loop broken at the sensor (refined peak);
        ``model`` a :meth:`loop_model` already built."""
        model = self.loop_model() if model is None else model
        return model.evaluate([cd.controller_coefficients()[1]
                               for cd in self.channels.values()], refine=True)

    def loop_crossover(self, model: Any = None) -> float:
        """Highest frequency [rad/s] where ``|L| = 1`` for the loop broken at the sensor
        (log-interpolated on the evaluation grid; ``nan`` if ``|L|`` never crosses 1);
        ``model`` a :meth:`loop_model` already built."""
        model = self.loop_model() if model is None else model
        L = model.loop_response([cd.controller_coefficients()[1]
                                 for cd in self.channels.values()])
        lm = np.log(np.abs(L))
        idx = np.flatnonzero(np.sign(lm[:-1]) * np.sign(lm[1:]) < 0)
        if idx.size == 0:
            return math.nan
        i = int(idx[-1])
        lw = np.log(model.w)
        f = lm[i] / (lm[i] - lm[i + 1])
        return float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))

    def time_optimal(self, step: float = 20.0):
        """Lower bound on the time to move the roll by ``step`` and stop with the actuators in
        use at their limits (:func:`gpcpid.analysis.time_optimal.time_optimal`)."""
        from gpcpid.analysis.time_optimal import time_optimal

        return time_optimal(self.plant, step, tuple(self.channels))

    def loop_controller(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` from ``[r, y]`` to ``[u_fin, u_thruster]``: see
        :func:`loop_controller`."""
        return loop_controller({ch: (cd.gains, cd.post, cd.derivative_on, cd.setpoint_weight)
                                for ch, cd in self.channels.items()}, self.Ts)

    def _branches(self) -> list[Any]:
        """Each channel's loop response ``Cy_i Gd_i`` (:class:`gpcpid.analysis.margins._LoopFR`,
        built
        from coefficients: no python-control objects)."""
        from gpcpid.analysis.margins import _LoopFR

        out = []
        for ch, cd in self.channels.items():
            _, cy = cd.controller_coefficients()
            num, den, L = self.plant.channel_coeffs(ch)
            out.append(_LoopFR.from_coeffs(cy, (num, den), L, self.Ts))
        return out

    def margins(self) -> dict[str, dict[str, Any]]:
        """Margins (exact delay) of each actuator's loop broken at that actuator's input with the
        other channel closed, and of the whole loop broken at the sensor (key ``"loop"``); each
        carries ``"stable"`` (closed-loop eigenvalues) and margins are ``null`` when the loop
        is unstable."""
        from gpcpid.analysis.margins import _margins_at_input, _margins_multi

        br = self._branches()
        st = self.stable
        out = {}
        for i, ch in enumerate(self.channels):
            out[ch] = _margins_at_input(br, i, self.Ts, stable=st).to_dict()
        out["loop"] = _margins_multi(br, self.Ts, stable=st).to_dict()
        return out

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
            "channels": {ch: self._channel_dict(ch, mg[ch]) for ch in self.channels},
            "loop": {"margins": mg["loop"], "spectral_radius": self.spectral_radius,
                     "stable": self.stable, "ms": ev.ms, "mt": ev.mt,
                     "controller": {"Ts": float(self.Ts), "inputs": ["r", "y"],
                                    "outputs": ["u_fin", "u_thruster"],
                                    "A": A.tolist(), "B": B.tolist(), "C": C.tolist(),
                                    "D": D.tolist()}},
        }


def _finish(plant: RollPlant, Ts: float, p: int, m: int, chans: dict[str, ChannelDesign],
            allocation: str, integral: str, mode: str, ms: float, x: np.ndarray | None,
            n_eval: int, model: Any) -> AutopilotDesign:
    d = AutopilotDesign(plant=plant, Ts=float(Ts), p=int(p), m=int(m), channels=chans,
                        allocation=allocation, integral=integral)
    ev = d.loop_evaluation(model)
    names = list(chans)
    ref = names.index(integral) if integral in names else 0
    ki = _loop_ki([cd.gains for cd in chans.values()],
                  [cd.discrete for cd in chans.values()], ref)
    tun = TuningInfo(weights=mode, ms_target=ms if mode == "auto" else None, ms=ev.ms,
                     mt=ev.mt, ki=float(ki), rho=None if x is None else float(10.0 ** x[0]),
                     q_integral=None if x is None else float(10.0 ** x[1]),
                     q_rate=None if x is None or len(x) < 3 else float(10.0 ** x[2]),
                     p=int(p), m=int(m), evaluations=n_eval)
    chans = {ch: dataclasses.replace(cd, tuning=tun) for ch, cd in chans.items()}
    return dataclasses.replace(d, channels=chans, tuning=tun)


def design_autopilot(plant: RollPlant, actuators: str = "both", *, p: int | None = None,
                     m: int | None = None, Ts: float = 0.01, weights: str | None = None,
                     ms: float = DEFAULT_MS, allocation: str | None = None,
                     integral: str | None = None, R_fin: float | None = None,
                     R_thruster: float | None = None,
                     move_weights: tuple[float, float] | None = None,
                     mt: float | None = None, noise_var: float = 0.0,
                     noise_authority: float = 0.25,
                     reference_authority: float | str | None = "auto",
                     setpoint_weight: float | str = "auto",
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
    noise_var : float
        Variance [deg^2] of the white sensor noise the automatic design must tolerate
        (0: none): each command's closed-loop noise RMS must stay below ``noise_authority``
        times that actuator's limit, so noise does not hold the actuators in saturation.
    noise_authority : float
        See ``noise_var``.
    reference_authority : float, "auto" or None
        The autopilot's reference model (:mod:`gpcpid.control.reference_model`) bounds the command
        trajectory's acceleration to this fraction of the rigid body's acceleration with the
        actuators in use at their limits; ``None`` feeds the raw reference to the PIDs (the
        paper's loop). ``"auto"``: 0.5 with automatic weights, ``None`` with manual ones.
    setpoint_weight : float or "auto"
        ``b`` in ``kp (b r - y)``. ``"auto"`` with automatic weights: 0 on the channel that
        holds the integral (its proportional and derivative act on the measurement, the
        reference enters through the integral: no set-point overshoot from the PID's zeros)
        and 1 on a pair's secondary (whose steady-state command must vanish: it has no
        integral to cancel a ``-kp y`` term); 1 everywhere (the paper's) with manual weights.
    **kw
        Forwarded to the channel designs (``Q``, ``q_scale``, ``q_integral``, ``kappa``,
        ``reduction``, ``numerator``, ``tail``, ``tau_f``, ``delay_rule``, ``derivative_on``,
        ``w_max``).

    Examples
    --------
    >>> from gpcpid.plant import condition
    >>> d = design_autopilot(condition("high"), "both")
    >>> sorted(d.channels), d.stable, d.allocation, d.tuning.ms <= 1.6 * 1.02
    (['fin', 'thruster'], True, 'joint', True)
    """
    if not isinstance(plant, RollPlant):  # strict types: a string is not a plant
        raise InputError("plant", "must be a RollPlant (e.g. gpcpid.condition('high'))",
                         type(plant).__name__)
    if not isinstance(actuators, str) or actuators not in ACTUATOR_SETS:
        raise InputError("actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)
    names = list(ACTUATOR_SETS[actuators])
    for ch in names:
        if plant.effectiveness(ch) == 0:
            raise InputError("actuators", f"channel {ch!r} has zero effectiveness in this plant")
    mode = _weight_mode(weights, {"R_fin": R_fin, "R_thruster": R_thruster,
                                  **{k: kw.get(k) for k in ("Q", "q_integral", "kappa", "R",
                                                            "q_scale")}})
    if "R" in kw:
        raise InputError("R", "use R_fin / R_thruster for the autopilot's move weights")
    if allocation is None:
        allocation = "joint" if (mode == "auto" and len(names) == 2) else "independent"
    if allocation not in ALLOCATIONS:
        raise InputError("allocation", f"must be one of {list(ALLOCATIONS)}", allocation)
    if integral is None:
        integral = "fin" if (mode == "auto" and len(names) == 2) else "separate"
    if integral not in INTEGRAL_MODES:
        raise InputError("integral", f"must be one of {list(INTEGRAL_MODES)}", integral)
    if len(names) == 1:
        integral = "separate"
    if move_weights is not None:
        if mode != "auto" or len(move_weights) != 2:
            raise InputError("move_weights", "a pair (w_fin, w_thruster) for automatic weights")
        mw = [float(x) for x in move_weights]
        if not all(math.isfinite(x) and x > 0 for x in mw):
            raise InputError("move_weights", "must be finite numbers > 0", move_weights)
    horizons = _horizons(p, m, mode)
    nv = check_nonneg("noise_var", noise_var)
    na = check_positive("noise_authority", noise_authority)
    if isinstance(reference_authority, str):
        if reference_authority != "auto":
            raise InputError("reference_authority", "must be a number in (0, 1], 'auto' or "
                             "None", reference_authority)
        reference_authority = 0.5 if mode == "auto" else None
    if reference_authority is not None:
        ra = check_positive("reference_authority", reference_authority)
        if ra > 1.0:
            raise InputError("reference_authority", "must be in (0, 1] (a fraction of the "
                             "actuators' authority) or None", reference_authority)
    tau_f = kw.get("tau_f", 0.01)
    numerator = kw.get("numerator", "lump")
    tail = kw.get("tail", "hold")
    for hp, hm in horizons:
        check_gpc_settings(Ts=Ts, p=hp, m=hm, R=1.0, numerator=numerator, tail=tail,
                           tau_f=tau_f)
    derivative_on = kw.get("derivative_on", "measurement")
    if setpoint_weight == "auto":
        sp_w = dict.fromkeys(names, 1.0)
        if mode == "auto":  # 0 on the channel(s) holding an integral, 1 on a pair's secondary
            sp_w = {ch: (0.0 if integral in ("separate", ch) or len(names) == 1 else 1.0)
                    for ch in names}
    else:
        b = check_finite("setpoint_weight", setpoint_weight)
        sp_w = dict.fromkeys(names, b)

    if mode == "manual" and allocation == "independent":
        defaults = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        Rs = {"fin": defaults["fin"] if R_fin is None else R_fin,
              "thruster": defaults["thruster"] if R_thruster is None else R_thruster}
        hp, hm = horizons[0]
        chans = {ch: dataclasses.replace(
            design_channel(plant, ch, p=hp, m=hm, Ts=Ts, R=Rs[ch], weights="manual", **kw),
            setpoint_weight=sp_w[ch]) for ch in names}
        return _apply_integral(plant, Ts, hp, hm, chans, allocation, integral, mode, ms, None, 0,
                               reference_authority, None)

    reduction = kw.get("reduction", "dominant")
    prep = {}
    for ch in names:
        num, den, L = plant.channel_coeffs(ch)
        prep[ch] = _prepare(num, den, L, Ts, reduction, kw.get("w_max"),
                            kw.get("delay_rule", "round"))
    models: list[DiscreteModel] = [prep[ch][1] for ch in names]
    limits = [plant.actuator(ch).limit for ch in names]
    joint = allocation == "joint"
    if mode == "manual":  # joint cost with manual weights
        defaults = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        given = {"fin": R_fin, "thruster": R_thruster}
        Rs_ = [defaults[ch] if given[ch] is None else float(given[ch]) for ch in names]
        beta = sum(abs(dm.b1 + dm.b2) * (u if math.isfinite(u) else 1.0)
                   for dm, u in zip(models, limits, strict=True))
        Qm = _weights(kw.get("Q"), kw.get("q_scale") or "normalized",
                      DEFAULT_Q_INTEGRAL if kw.get("q_integral") is None else kw["q_integral"],
                      DEFAULT_KAPPA if kw.get("kappa") is None else kw["kappa"], beta)
        hp, hm = horizons[0]
        gpcs = joint_gpc(models, p=hp, m=hm, Q=Qm, Rs=Rs_, tau_f=tau_f, tail=tail)
        Qs, Rl = [Qm] * len(names), Rs_
        x, n_eval, model = None, 0, None
    else:
        from gpcpid.gpc.search import LoopModel

        ms = _check_ms(ms)
        model = LoopModel.from_roll(plant, names, Ts)  # also the final design's loop_model()
        x, hp, hm, n_eval = _auto_search(model, models, horizons, ms=ms, joint=joint,
                                         integral=integral, names=names, tau_f=tau_f,
                                         tail=tail, numerator=numerator, limits=limits,
                                         move_weights=move_weights, mt=mt,
                                         noise=(nv, [na * u for u in limits]) if nv > 0
                                         else None)
        gpcs, Qs, Rl = design_gains(models, x, p=hp, m=hm, joint=joint, tau_f=tau_f, tail=tail,
                                    numerator=numerator, limits=limits,
                                    move_weights=move_weights)
    chans = {}
    for i, ch in enumerate(names):
        red, dm = prep[ch]
        chans[ch] = ChannelDesign(name=ch, plant_num=tuple(red.full_num),
                                  plant_den=tuple(red.full_den),
                                  plant_delay=float(plant.actuator(ch).delay), reduced=red,
                                  discrete=dm, Q=Qs[i], R=float(Rl[i]), gpc=gpcs[i], p=hp, m=hm,
                                  derivative_on=derivative_on,
                                  setpoint_weight=sp_w[ch],
                                  anti_windup="conditional" if mode == "auto"
                                  else "back-calculation")
    return _apply_integral(plant, Ts, hp, hm, chans, allocation, integral, mode, ms, x, n_eval,
                           reference_authority, model)


def _apply_integral(plant: RollPlant, Ts: float, p: int, m: int,
                    chans: dict[str, ChannelDesign], allocation: str, integral: str, mode: str,
                    ms: float, x: np.ndarray | None, n_eval: int,
                    reference_authority: float | None, model: Any) -> AutopilotDesign:
    """Pair mode onto the channels, the tuning report and the reference model; ``model`` the
    search's :class:`gpcpid.gpc.search.LoopModel` of the same loop (None: built here)."""
    names = list(chans)
    gpcs: list[GpcPid] = [chans[ch].gpc for ch in names]
    kr, ovf = _runtime_integral(gpcs, [chans[ch].discrete for ch in names], integral, names)
    chans = {ch: dataclasses.replace(chans[ch], Ki_run=kr[i], overflow=ovf[i])
             for i, ch in enumerate(names)}
    if model is None:
        from gpcpid.gpc.search import LoopModel

        model = LoopModel.from_roll(plant, names, Ts)
    d = _finish(plant, Ts, p, m, chans, allocation, integral, mode, ms, x, n_eval, model)
    if reference_authority is None:
        return d
    from gpcpid.control.reference_model import ReferenceModel

    try:
        m_max = d.time_optimal().m_max
    except InputError:  # an actuator without a limit: no authority bound to shape with
        return d
    wc = d.loop_crossover(model)
    omega = 0.5 * wc if math.isfinite(wc) and wc > 0 else None
    return dataclasses.replace(d, reference_model=ReferenceModel(reference_authority * m_max,
                                                                 omega))
