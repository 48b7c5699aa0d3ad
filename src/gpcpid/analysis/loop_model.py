"""Fast robustness checks of a sampled-data loop: the :class:`LoopModel` every tuner consults.

A :class:`LoopModel` holds what does not change while a tuner tries controllers: the exact
zero-order-hold frequency response ``Gd_i(e^{j w Ts})`` of every actuator branch (the FULL-order
plant with its exact delay, :class:`gpcpid.analysis.freqresp.PlantResponse`) on a fixed grid
(:func:`gpcpid.analysis.freqresp.z_grid`), and the discrete state space of the same plant (delays
as shift registers) for closed-loop eigenvalues. :meth:`LoopModel.evaluate` then costs one
polynomial evaluation per branch and one small eigenvalue problem per candidate controller
``u_i = -Cy_i(z) y``:

* ``stable``: every closed-loop eigenvalue has ``|z| < 1`` (spectral radius ``rho``);
* ``ms = max_w |1/(1 + L)|`` and ``mt = max_w |L/(1 + L)|`` with ``L = sum_i Cy_i Gd_i`` (the
  loop broken at the sensor), maximised over the grid and refined around the peak with the
  exact response when ``refine=True`` (:func:`gpcpid.analysis.peaks.refine_peak_zoom`).

:meth:`LoopModel.feasible` (controllers as transfer functions) and
:meth:`LoopModel.feasible_response` (any linear controller given by its frequency response and
state space) are the one check "stable, ``Ms <= target`` [, ``Mt <= target``] [, each command's
noise RMS below its cap]" of every weight search (the GPC-PID's, MIGO's, the incremental and the
full-order GPC's).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gpcpid.analysis.closed_loop import feedback_matrix, simo_realization
from gpcpid.analysis.freqresp import PlantResponse, z_grid
from gpcpid.analysis.peaks import refine_peak_zoom
from gpcpid.errors import InputError
from gpcpid.lti.convert import tf2ss
from gpcpid.lti.zoh import delayed_ss_matrices, delayed_ss_mimo

__all__ = ["N_GRID", "LoopEvaluation", "LoopModel"]

N_GRID = 1200
"""Points of a :class:`LoopModel`'s log-spaced grid, ``w_min`` to ``pi/Ts``."""


@dataclass(frozen=True)
class LoopEvaluation:
    """Robustness of one candidate loop (see the module docstring)."""

    stable: bool
    rho: float
    ms: float
    mt: float
    w_ms: float

    def feasible(self, ms_target: float) -> bool:
        return self.stable and self.ms <= ms_target


class LoopModel:
    """Precomputed plant data of a loop ``y -> u_i = -Cy_i(z) y -> plant -> y``.

    Parameters
    ----------
    Ap, Bp, Cp : ndarray
        Exact discrete plant (``(n, n)``, ``(n, n_u)``, ``(1, n)``) with the delays as states.
    responses : sequence of callables
        ``w -> Gd_i(e^{j w Ts})`` of each input column of ``Bp`` (exact, any ``w``).
    Ts : float
        Sample time [s].
    w_min : float
        Lowest grid frequency [rad/s]; the grid has :data:`N_GRID` log-spaced points up to
        ``pi/Ts``.
    """

    def __init__(self, Ap: np.ndarray, Bp: np.ndarray, Cp: np.ndarray,
                 responses: Sequence[Callable[[np.ndarray], np.ndarray]], Ts: float,
                 w_min: float = 1e-4) -> None:
        self.Ap = np.asarray(Ap, dtype=float)
        self.Bp = np.asarray(Bp, dtype=float).reshape(self.Ap.shape[0], -1)
        self.Cp = np.asarray(Cp, dtype=float).reshape(1, -1)
        self.Ts = float(Ts)
        self.responses = list(responses)
        if len(self.responses) != self.Bp.shape[1]:
            raise InputError("responses", "need one frequency response per plant input")
        self.w = np.geomspace(w_min, math.pi / self.Ts, N_GRID)
        self.z = z_grid(self.w, self.Ts)
        self.G = np.array([f(self.w) for f in self.responses])

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_siso(cls, num: Sequence[float], den: Sequence[float], delay: float, Ts: float
                  ) -> LoopModel:
        """One continuous plant ``num/den e^{-delay s}`` (realised by
        :func:`gpcpid.lti.convert.tf2ss`, python-control's ``ss`` of the transfer function)."""
        A, B, C, D = tf2ss(num, den)
        if A.shape[0] == 0:
            raise InputError("tf", "a static gain has no dynamics to tune a PID for; give a "
                             "transfer function with at least one pole")
        Ad, Bd, Cd, Dd = delayed_ss_matrices(A, B, C, D, Ts, delay)
        if np.any(Dd != 0):
            raise InputError("tf", "must be strictly proper (or have a delay) for a sampled "
                             "PID loop")
        fr = PlantResponse.from_ss(A, B, C, D, delay, Ts)
        return cls(Ad, Bd, Cd, [fr], Ts)

    @classmethod
    def from_roll(cls, plant: object, channels: Sequence[str], Ts: float) -> LoopModel:
        """The roll channel's full-order plant (rigid body, actuators, sensor, delays) driven
        by the actuators ``channels``."""
        A, B, C, _ = plant.state_space()  # type: ignore[attr-defined]
        Ap, Bp, Cp = delayed_ss_mimo(A, B[:, :2], C[:1], Ts, plant.input_delays[:2])  # type: ignore[attr-defined]
        cols = [0 if ch == "fin" else 1 for ch in channels]
        frs = []
        for ch in channels:
            num, den, L = plant.channel_coeffs(ch)  # type: ignore[attr-defined]
            frs.append(PlantResponse.from_coeffs(num, den, L, Ts))
        return cls(Ap, Bp[:, cols], Cp, frs, Ts)

    # ------------------------------------------------------------------ evaluation
    def controller_response(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]],
                            z: np.ndarray | None = None) -> np.ndarray:
        zz = self.z if z is None else z
        return np.array([np.polyval(n, zz) / np.polyval(d, zz) for n, d in tfs])

    def screen_response(self, L: np.ndarray, ms_target: float,
                        mt_target: float | None = None,
                        noise: tuple[float, Sequence[float]] | None = None,
                        C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The frequency-domain checks of :meth:`feasible` for ``B`` candidates at once, from
        their loop responses ``L`` (``(B, N)`` on the grid) and, for the noise caps, their
        controllers' responses ``C`` (``(B, n_u, N)``). Returns ``(passes, ms)`` (``(B,)``
        each): ``Ms <= ms_target`` [and ``Mt <= mt_target``] [and each command's noise RMS
        below its cap] on the grid, and the grid's ``Ms`` (``inf`` where the response is not
        finite)."""
        with np.errstate(all="ignore"):
            Sc = 1.0 / (1.0 + L)
            S = np.abs(Sc)
            finite = np.all(np.isfinite(S), axis=1)
            ms = np.full(S.shape[0], math.inf)
            ms[finite] = np.max(S[finite], axis=1)
            ok = ms <= ms_target
            if mt_target is not None:
                ok &= np.max(np.abs(L * Sc), axis=1) <= mt_target
            if noise is not None and noise[0] > 0:
                if C is None:
                    raise InputError("noise", "the noise caps need the controllers' responses")
                rms = self._noise(C, Sc[:, None, :], noise[0])
                ok &= np.all(rms <= np.asarray(noise[1]), axis=1)
        return ok, ms

    def spectral_radii(self, ctrls: Sequence[tuple[np.ndarray, ...]]) -> np.ndarray:
        """Closed-loop spectral radius with each controller state space ``(A, B, C, D)`` from
        ``y`` to ``u`` (the feedback sign included, as in :meth:`closed_loop_poles`): ``(B,)``,
        ``nan`` where the closed-loop matrix is not finite or its eigenvalues do not converge.
        Eigenvalue problems of one size are solved in one stacked call."""
        out = np.full(len(ctrls), math.nan)
        with np.errstate(all="ignore"):
            mats = [feedback_matrix(self.Ap, self.Bp, self.Cp, *c, negative=False)
                    for c in ctrls]
        sizes: dict[int, list[int]] = {}
        for i, M in enumerate(mats):
            if np.all(np.isfinite(M)):
                sizes.setdefault(M.shape[0], []).append(i)
        for n, idx_all in sizes.items():
            if n == 0:
                out[idx_all] = 0.0
                continue
            # stacks of at most ~2e6 matrix entries per LAPACK call (the same numbers: each
            # matrix is solved alone): a long loop (hundreds of delay states) then returns to
            # Python every second or so, where a caller's time limit can interrupt it
            chunk = max(1, int(2_000_000 // (n * n)))
            for c0 in range(0, len(idx_all), chunk):
                idx = idx_all[c0:c0 + chunk]
                try:
                    ev = np.linalg.eigvals(np.stack([mats[i] for i in idx]))
                    out[idx] = np.max(np.abs(ev), axis=1)
                except np.linalg.LinAlgError:  # one failed: the others one by one
                    for i in idx:
                        with contextlib.suppress(np.linalg.LinAlgError):
                            out[i] = float(np.max(np.abs(np.linalg.eigvals(mats[i]))))
        return out

    def loop_response(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]],
                      w: np.ndarray | None = None) -> np.ndarray:
        """``L(e^{j w Ts}) = sum_i Cy_i Gd_i`` on the grid (or at ``w``: there the controllers
        see ``e^{j w Ts}`` as computed, not snapped to ``-1`` at the Nyquist frequency, as this
        refinement always has; the plant responses are snapped)."""
        if w is None:
            return np.sum(self.controller_response(tfs) * self.G, axis=0)
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = z_grid(w, self.Ts, snap_nyquist=False)
        G = np.array([f(w) for f in self.responses])
        return np.sum(self.controller_response(tfs, z) * G, axis=0)

    def closed_loop_poles(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
                          ss: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
        """Closed-loop eigenvalues with the controllers ``u_i = -Cy_i y`` given as ``tfs``, or
        as a state space ``ss = (A, B, C, D)`` from ``y`` to ``u`` (``u = C x + D y``, the
        feedback sign included; one column of :func:`gpcpid.control.pid.loop_controller`)."""
        if ss is None:
            assert tfs is not None
            return np.linalg.eigvals(feedback_matrix(self.Ap, self.Bp, self.Cp,
                                                     *simo_realization(tfs)))
        return np.linalg.eigvals(feedback_matrix(self.Ap, self.Bp, self.Cp, *ss,
                                                 negative=False))

    def evaluate(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]], *,
                 refine: bool = False) -> LoopEvaluation:
        """Stability and ``Ms``/``Mt`` of ``u_i = -Cy_i y`` (``tfs[i] = (num, den)`` of
        ``Cy_i`` in descending powers of z, one per plant input)."""
        if len(tfs) != self.Bp.shape[1]:
            raise InputError("controllers", f"need {self.Bp.shape[1]} controller(s)", len(tfs))
        with np.errstate(all="ignore"):
            poles = self.closed_loop_poles(tfs)
            rho = float(np.max(np.abs(poles))) if poles.size else 0.0
            L = self.loop_response(tfs)
            S = np.abs(1.0 / (1.0 + L))
            T = np.abs(L / (1.0 + L))
        if not (np.all(np.isfinite(S)) and math.isfinite(rho)):
            return LoopEvaluation(False, math.inf, math.inf, math.inf, math.nan)
        j = int(np.argmax(S))
        ms, w_ms, mt = float(S[j]), float(self.w[j]), float(np.max(T))
        if refine:
            ms, w_ms = self._refine(tfs, j, lambda Lx: np.abs(1.0 / (1.0 + Lx)))
            jt = int(np.argmax(T))
            mt = max(mt, self._refine(tfs, jt, lambda Lx: np.abs(Lx / (1.0 + Lx)))[0])
        return LoopEvaluation(rho < 1.0, rho, ms, mt, w_ms)

    def noise_rms(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]], noise_var: float
                  ) -> np.ndarray:
        """RMS of each command due to white sensor noise of variance ``noise_var`` in the
        closed loop: ``sigma_u_i^2 = noise_var / pi * int_0^pi |Cy_i S|^2 dtheta`` (trapezoid
        on the grid, ``theta = w Ts``)."""
        with np.errstate(all="ignore"):
            C = self.controller_response(tfs)
            S = 1.0 / (1.0 + np.sum(C * self.G, axis=0))
        return self._noise(C, S, noise_var)

    def _noise(self, C: np.ndarray, S: np.ndarray, noise_var: float) -> np.ndarray:
        th = self.w * self.Ts
        v = np.abs(C * S) ** 2
        integral = 0.5 * np.sum((v[..., 1:] + v[..., :-1]) * np.diff(th), axis=-1)
        return np.sqrt(noise_var / math.pi * integral)

    def feasible(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]], ms_target: float,
                 ss: tuple[np.ndarray, ...] | None = None, mt_target: float | None = None,
                 noise: tuple[float, Sequence[float]] | None = None) -> tuple[bool, float]:
        """``(stable and Ms <= ms_target [and Mt <= mt_target] [and noise], Ms on the
        grid)`` of the controllers ``u_i = -Cy_i y`` (``tfs[i] = (num, den)``; their state space
        ``ss`` for the eigenvalues when given): :meth:`feasible_response` of their responses on
        the grid."""
        with np.errstate(all="ignore"):
            C = self.controller_response(tfs)
        return self.feasible_response(C, ms_target, ss=ss, tfs=tfs, mt_target=mt_target,
                                      noise=noise)

    def feasible_response(self, C: np.ndarray, ms_target: float, *,
                          ss: tuple[np.ndarray, ...] | None = None,
                          tfs: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
                          mt_target: float | None = None,
                          noise: tuple[float, Sequence[float]] | None = None
                          ) -> tuple[bool, float]:
        """The check of every weight search: ``(stable and Ms <= ms_target [and Mt <=
        mt_target] [and noise], Ms on the grid)`` of a linear controller given by its responses
        ``C`` on the grid (``(n_u, N)``, ``u_i = -C_i y``) and, for the eigenvalues, its state
        space ``ss = (A, B, C, D)`` from ``y`` to ``u`` (the sign included, as in
        :meth:`closed_loop_poles`) or its transfer functions ``tfs``. ``noise = (noise_var,
        caps)`` also asks that each command's noise RMS (:meth:`noise_rms`) stay below
        ``caps[i]`` (checked only when ``noise_var > 0``). The eigenvalues are computed only
        when the frequency-domain checks pass (the search's fast path)."""
        with np.errstate(all="ignore"):
            L = np.sum(C * self.G, axis=0)
        ok, ms = self.screen_response(L[None], ms_target, mt_target, noise, C[None])
        if not ok[0]:
            return False, float(ms[0])
        with np.errstate(all="ignore"):
            poles = self.closed_loop_poles(tfs, ss)
        rho = float(np.max(np.abs(poles))) if poles.size else 0.0
        return bool(rho < 1.0), float(ms[0])

    def _refine(self, tfs: Sequence[tuple[np.ndarray, np.ndarray]], j: int,
                f: Callable[[np.ndarray], np.ndarray]) -> tuple[float, float]:
        return refine_peak_zoom(self.w, j, lambda w: f(self.loop_response(tfs, w)))
