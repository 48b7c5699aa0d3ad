"""The designed loop checked against its specification, exactly: :func:`check_specification`.

The weight search screens candidates on a :class:`gpcpid.analysis.loop_model.LoopModel`'s grid
(:func:`gpcpid.analysis.specification.screen_specification`); the design it returns is checked
here once more on the exact-delay loop, independently of that grid, before it is returned:

* stability: the closed-loop eigenvalues of the full-order loop (controller with its
  measurement filter, plant with its delays as shift registers);
* ``Ms``: the refined peak of ``|S|`` (:meth:`gpcpid.analysis.loop_model.LoopModel.evaluate`);
* noise: each command's RMS under the sensor noise, ``sigma^2 / pi * int_0^pi |Cy_i S|^2``
  on a dense grid (:data:`N_DENSE` log-spaced points to the Nyquist frequency);
* margins: every gain and phase crossover of the loop broken at the sensor and at each
  actuator input (the other loop closed) on the same dense grid of exact responses
  (:func:`gpcpid.analysis.specification.grid_margins`);
* overshoot: the peak of the linear loop's response to a set-point step through the design's
  2-DOF part (set-point weights, measurement filter, and the reference model and feedforward
  when it has them; limits off), simulated on the exact discrete loop for 30 crossover periods
  (at least 2000, at most :data:`STEP_SAMPLES` samples); the step is the vehicle's
  :data:`gpcpid.defaults.DEFAULT_STEP` (the reference model's trajectory depends on its size)
  and a unit step for ``tune``.

:class:`SpecificationCheck` holds the values and the verdict per constraint (``"met"`` in the
design JSON's ``specification_check``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.analysis.freqresp import LoopResponse, branch_responses, input_loop, sensor_loop
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.specification import LoopSpecification, grid_margins

__all__ = ["N_DENSE", "RETRY_FACTORS", "SISO_STEP_SAMPLES", "STEP_SAMPLES", "SpecificationCheck",
           "check_siso", "check_specification", "setpoint_overshoot", "setpoint_step",
           "siso_step_horizon", "siso_step_responses", "tightened"]

N_DENSE = 20000
"""Points of the dense log-spaced grid (``1e-4`` rad/s to ``pi/Ts``) of the exact check."""
STEP_SAMPLES = 20000
"""Longest simulated unit set-point step [samples] of the overshoot check."""
SISO_STEP_SAMPLES = 60000
"""Longest simulated unit set-point step [samples] of a SISO loop (:func:`check_siso`: long
enough for a slow reference filter)."""
RETRY_FACTORS = (1.0, 1.01, 1.03)
"""The grid screen's margin factors of a design's tries (the same as
:func:`gpcpid.gpc.autopilot.design_autopilot`'s): the first try screens at the specification
itself; a design the exact check refuses is searched again with every grid constraint
tightened by the next factor (:func:`tightened`)."""


def tightened(spec: LoopSpecification, f: float) -> LoopSpecification:
    """``spec`` with its grid constraints tightened by ``f >= 1``: ``Ms - 1`` and the noise cap
    divided by ``f``, the margins multiplied by it (:meth:`LoopSpecification.tightened`)."""
    return spec.tightened(f)


@dataclass(frozen=True)
class SpecificationCheck:
    """The designed loop against ``spec`` (module docstring). ``noise_rms`` [command units]
    per channel; ``noise_share`` the largest RMS as a fraction of its cap; ``margins`` per
    break point (``"sensor"``, ``"fin"``, ``"thruster"``) the smallest gain margin up or down
    [dB] and the smallest phase margin [deg] over every crossover; ``overshoot`` of the unit
    set-point step (a fraction)."""

    spec: LoopSpecification
    stable: bool
    ms: float
    noise_rms: dict[str, float]
    noise_share: float
    margins: dict[str, tuple[float, float]]
    overshoot: float

    def met(self) -> dict[str, bool]:
        s = self.spec
        out = {"stable": self.stable, "ms": self.ms <= s.ms}
        if s.noise_active:
            out["noise_cap"] = self.noise_share <= 1.0
        if s.margins_active:
            out["margins"] = all(g >= s.gain_margin_db and p >= s.phase_margin_deg
                                 for g, p in self.margins.values())
        if s.overshoot is not None:
            out["overshoot"] = self.overshoot <= s.overshoot
        return out

    @property
    def all_met(self) -> bool:
        return all(self.met().values())

    def failure(self) -> tuple[str, str] | None:
        """``(field, reason)`` of the first constraint not met, or None."""
        met = self.met()
        s = self.spec
        if not met["stable"]:
            return "ms", "the closed loop is unstable"
        if not met["ms"]:
            return "ms", f"Ms {self.ms:.4g} > {s.ms:g}"
        if not met.get("noise_cap", True):
            return "noise_cap", (f"noise rms {self.noise_share * s.noise_cap:.3g} x limit > "
                                 f"{s.noise_cap:g}")
        if not met.get("margins", True):
            where, (g, p) = min(self.margins.items(),
                                key=lambda kv: min(kv[1][0] / s.gain_margin_db,
                                                   kv[1][1] / s.phase_margin_deg))
            return "margins", (f"GM {g:.3g} dB, PM {p:.3g} deg at the {where} (need "
                               f"{s.gain_margin_db:g} dB, {s.phase_margin_deg:g} deg)")
        if not met.get("overshoot", True):
            return "overshoot", (f"set-point overshoot {100 * self.overshoot:.3g} % > "
                                 f"{100 * (s.overshoot or 0.0):g} %")
        return None

    def to_dict(self) -> dict[str, Any]:
        return {"specification": self.spec.to_dict(), "stable": self.stable, "ms": self.ms,
                "noise_rms": dict(self.noise_rms), "noise_share": self.noise_share,
                "margins": {k: {"gain_db": g, "phase_deg": p}
                            for k, (g, p) in self.margins.items()},
                "overshoot": self.overshoot, "met": self.met(), "all_met": self.all_met}


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else math.inf


def setpoint_step(design: Any, n: int, r: np.ndarray | None = None,
                  uff: np.ndarray | None = None) -> np.ndarray:
    """The roll's measured response ``y(k)``, ``k = 0..n-1``, of the linear loop (limits off)
    to the reference the controllers see, ``r`` (default: a unit step), with the feedforward
    commands ``uff`` (``(n, 2)``: fin, thruster; default none) added to the PIDs': the exact
    discrete plant (:meth:`gpcpid.gpc.autopilot.AutopilotDesign.loop_model`) with the
    controller of :meth:`gpcpid.gpc.autopilot.AutopilotDesign.loop_controller` (from
    ``[r, y]``)."""
    model = design.loop_model()
    Ap, Bp, Cp = model.Ap, model.Bp, model.Cp
    A, B, C, D = design.loop_controller()
    rows = [0 if ch == "fin" else 1 for ch in design.channels]
    C, D = C[rows], D[rows]
    Br, By = B[:, :1], B[:, 1:]
    Dr, Dy = D[:, :1], D[:, 1:]
    npl, nc = Ap.shape[0], A.shape[0]
    Acl = np.block([[Ap + Bp @ Dy @ Cp, Bp @ C], [By @ Cp, A]])
    Bcl = np.vstack([Bp @ Dr, Br])[:, 0]
    Bff = np.vstack([Bp, np.zeros((nc, Bp.shape[1]))])
    x = np.zeros(npl + nc)
    y = np.empty(n)
    cp = np.concatenate([Cp[0], np.zeros(nc)])
    rr = np.ones(n) if r is None else np.asarray(r, dtype=float)
    ff = None if uff is None else np.asarray(uff, dtype=float)[:, rows]
    for k in range(n):
        y[k] = cp @ x
        x = Acl @ x + Bcl * rr[k]
        if ff is not None:
            x = x + Bff @ ff[k]
    return y


def setpoint_overshoot(design: Any, step: float, n: int) -> float:
    """Overshoot (a fraction of ``step``) of the linear loop's response to a set-point step of
    ``step`` through the design's 2-DOF part: its reference model and feedforward when it has
    them (:meth:`gpcpid.control.feedforward.Feedforward.signals`), else the step itself."""
    raw = np.full(n, float(step))
    rm = getattr(design, "reference_model", None)
    ff = getattr(design, "feedforward", None)
    uff = None
    if rm is None:
        r = raw
    else:
        traj = rm.trajectory(raw, design.Ts)
        r, uff = ff.signals(traj) if ff is not None else (traj[:, 0], None)
    y = setpoint_step(design, n, r, uff)
    if not np.all(np.isfinite(y)):
        return math.inf
    return max(0.0, float(np.max(y)) / float(step) - 1.0)


def check_specification(design: Any, spec: LoopSpecification, limits: dict[str, float],
                        step: float = 1.0) -> SpecificationCheck:
    """:class:`SpecificationCheck` of an :class:`gpcpid.gpc.autopilot.AutopilotDesign`
    against ``spec`` (``limits``: each channel's command limit, the noise cap's scale;
    ``step``: the set-point step of the overshoot check, :func:`setpoint_overshoot`)."""
    model = design.loop_model()
    ev = design.loop_evaluation(model)
    Ts = float(design.Ts)
    names = list(design.channels)
    brs = []
    for ch, cd in design.channels.items():
        num, den, L = design.plant.channel_coeffs(ch)
        brs.append(LoopResponse.from_coeffs(cd.controller_coefficients()[1], (num, den), L, Ts))
    w = np.geomspace(1e-4, math.pi / Ts, N_DENSE)
    with np.errstate(all="ignore"):
        parts = branch_responses(brs, w)
        L = sensor_loop(parts)
        S = 1.0 / (1.0 + L)
        th = w * Ts
        noise_rms = {}
        share = 0.0
        for i, ch in enumerate(names):
            Cy = brs[i].c(w)
            p2 = np.abs(Cy * S) ** 2
            rms = math.sqrt(spec.sensor_noise / math.pi
                            * float(0.5 * np.sum((p2[1:] + p2[:-1]) * np.diff(th))))
            noise_rms[ch] = rms
            lim = limits.get(ch, math.inf)
            if spec.noise_active and math.isfinite(lim) and lim > 0:
                share = max(share, rms / (spec.noise_cap * lim))
        loops = {"sensor": L}
        if len(names) == 2:
            loops.update({ch: input_loop(parts, i) for i, ch in enumerate(names)})
        margins = {}
        for where, Lb in loops.items():
            g, p = grid_margins(Lb[None])
            margins[where] = (_finite(float(g[0])), _finite(float(p[0])))
    wc = design.loop_crossover(model)
    n = STEP_SAMPLES
    if math.isfinite(wc) and wc > 0:
        n = int(min(STEP_SAMPLES, max(2000, math.ceil(30.0 * 2.0 * math.pi / (wc * Ts)))))
    overshoot = setpoint_overshoot(design, step, n) if ev.stable else math.inf
    return SpecificationCheck(spec=spec, stable=bool(ev.stable), ms=float(ev.ms),
                              noise_rms=noise_rms, noise_share=float(share), margins=margins,
                              overshoot=overshoot)


def _observable(num_r: np.ndarray, num_y: np.ndarray, den: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space of ``u = (Nr r - Ny y)/Den`` from ``[r, y]`` (observable canonical form)."""
    den = np.asarray(den, dtype=float)
    num_r, num_y = np.asarray(num_r, dtype=float) / den[0], np.asarray(num_y, dtype=float) / den[0]
    den = den / den[0]
    n = len(den) - 1
    nr = np.concatenate([np.zeros(n + 1 - len(num_r)), num_r])
    ny = np.concatenate([np.zeros(n + 1 - len(num_y)), num_y])
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -den[1:]
        A[:-1, 1:] = np.eye(n - 1)
    B = np.column_stack([nr[1:] - nr[0] * den[1:], -(ny[1:] - ny[0] * den[1:])])
    C = np.zeros((1, n))
    if n:
        C[0, 0] = 1.0
    D = np.array([[nr[0], -ny[0]]])
    return A, B, C, D


def siso_step_horizon(model: LoopModel, cy: tuple[np.ndarray, np.ndarray],
                      extra: float = 0.0) -> int:
    """Samples a SISO loop's set-point step is simulated for: until the slowest closed-loop
    mode has decayed by ``1e-5`` (spectral radius) plus ``extra`` samples, at least 2000, at
    most :data:`SISO_STEP_SAMPLES`."""
    poles = model.closed_loop_poles([cy])
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    if not rho < 1.0:
        return SISO_STEP_SAMPLES
    n = math.log(1e-5) / math.log(rho) if rho > 0 else 0.0
    return int(min(SISO_STEP_SAMPLES, max(2000.0, math.ceil(n + extra))))


def siso_step_responses(model: LoopModel, crs: list[np.ndarray],
                        cy: tuple[np.ndarray, np.ndarray], n: int,
                        r: np.ndarray | None = None) -> np.ndarray:
    """``(n, len(crs))``: the measured output of the linear SISO loop ``u = Cr r - Cy y`` (limits
    off) on ``model``'s exact discrete plant (delay as a shift register) for the set point ``r``
    (default: a unit step), one column per set-point numerator ``crs[j]`` over ``Cy``'s
    denominator."""
    Ap, Bp, Cp = model.Ap, model.Bp, model.Cp
    npl = Ap.shape[0]
    cols = []
    for j, nr in enumerate(crs):
        A, B, C, D = _observable(nr, cy[0], cy[1])
        if j == 0:
            nc = A.shape[0]
            Acl = np.zeros((npl + nc, npl + nc))
            Acl[:npl, :npl] = Ap + Bp @ (D[:, 1:2] @ Cp)
            Acl[:npl, npl:] = Bp @ C
            Acl[npl:, :npl] = B[:, 1:2] @ Cp
            Acl[npl:, npl:] = A
        cols.append(np.concatenate([Bp[:, 0] * D[0, 0], B[:, 0]]))
    Bcl = np.column_stack(cols)
    c = np.concatenate([Cp[0], np.zeros(Acl.shape[0] - npl)])
    X = np.zeros((Acl.shape[0], len(crs)))
    y = np.empty((n, len(crs)))
    rr = np.ones(n) if r is None else np.asarray(r, dtype=float)
    with np.errstate(all="ignore"):
        for k in range(n):
            y[k] = c @ X
            X = Acl @ X + Bcl * rr[k]
    return y


def check_siso(num: Any, den: Any, delay: float, Ts: float,
               cr: tuple[np.ndarray, np.ndarray], cy: tuple[np.ndarray, np.ndarray],
               spec: LoopSpecification, u_limit: float = 1.0, name: str = "u",
               model: LoopModel | None = None,
               reference_filter: tuple[Any, Any] | None = None) -> SpecificationCheck:
    """:class:`SpecificationCheck` of the SISO loop ``u = Cr r - Cy y`` around the continuous
    plant ``num/den e^{-delay s}`` sampled at ``Ts`` (ZOH, exact delay), ``Cr`` and ``Cy`` given
    as ``(num, den)`` in powers of z over one denominator (the measurement filter, set-point
    weight included; ``reference_filter = (num, den)`` in powers of z, when given, shapes the
    set point before ``Cr``): stability (closed-loop eigenvalues), refined ``Ms``,
    the command's noise RMS on the dense grid (``u_limit``: its cap's scale), every crossover's
    margin of the loop broken at the sensor, and the overshoot of a unit set-point step
    simulated on the exact discrete loop (:func:`siso_step_responses`, until the slowest mode
    has decayed). The check of :func:`gpcpid.gpc.channel.design_siso` and
    :func:`gpcpid.tuning.tune.tune`; the same verdicts as :func:`check_specification`."""
    model = LoopModel.from_siso(num, den, delay, Ts) if model is None else model
    ev = model.evaluate([cy], refine=True)
    br = LoopResponse.from_coeffs(cy, (np.asarray(num, dtype=float),
                                       np.asarray(den, dtype=float)), delay, Ts)
    w = np.geomspace(1e-4, math.pi / Ts, N_DENSE)
    with np.errstate(all="ignore"):
        L = br(w)
        S = 1.0 / (1.0 + L)
        p2 = np.abs(br.c(w) * S) ** 2
        rms = math.sqrt(spec.sensor_noise / math.pi
                        * float(0.5 * np.sum((p2[1:] + p2[:-1]) * np.diff(w * Ts))))
        g, p = grid_margins(L[None])
    share = 0.0
    if spec.noise_active and math.isfinite(u_limit) and u_limit > 0:
        share = rms / (spec.noise_cap * u_limit) if math.isfinite(rms) else math.inf
    overshoot = math.inf
    if ev.stable:
        n = siso_step_horizon(model, cy)
        r = None
        if reference_filter is not None:
            from scipy.signal import lfilter  # heavy: scipy.signal, only for the filter

            fn, fd = (np.asarray(c, dtype=float) for c in reference_filter)
            pf = np.roots(fd)
            rho_f = float(np.max(np.abs(pf))) if pf.size else 0.0
            if 0.0 < rho_f < 1.0:
                n = int(min(SISO_STEP_SAMPLES, n + math.ceil(math.log(1e-5) / math.log(rho_f))))
            fn = np.concatenate([np.zeros(len(fd) - len(fn)), fn])
            r = lfilter(fn, fd, np.ones(n))
        y = siso_step_responses(model, [np.asarray(cr[0], dtype=float)], cy, n, r)[:, 0]
        if np.all(np.isfinite(y)):
            overshoot = max(0.0, float(np.max(y)) - 1.0)
    return SpecificationCheck(spec=spec, stable=bool(ev.stable), ms=float(ev.ms),
                              noise_rms={name: rms}, noise_share=float(share),
                              margins={"sensor": (_finite(float(g[0])), _finite(float(p[0])))},
                              overshoot=overshoot)
