"""Frequency responses of the sampled-data loop: the one core that the margins, the search's
:class:`~gpcpid.analysis.loop_model.LoopModel`, the state-space controllers' analysis and the
``gpcpid serve`` page evaluate.

The loop is the discrete controller ``Cy(z)`` (``u = Cr r - Cy y``, so negative feedback) in
series with the exact zero-order-hold discretisation ``Gd(z)`` of a continuous plant with an
input delay of any length, integer multiple of ``Ts`` or not. ``Gd`` comes from
:mod:`gpcpid.lti.zoh` (the same ``Phi, Gamma0, Gamma1, d`` that
:func:`~gpcpid.lti.zoh.delayed_ss` assembles into a shift-register state space); its frequency
response is evaluated in closed form::

    Gd(z) = C (z I - Phi)^{-1} (Gamma0 + Gamma1 z^{-1}) z^{-d} + D z^{-d'}

(``d' = d`` or ``d + 1`` for a fractional delay), which is exactly the frequency response of
the ``delayed_ss`` realisation but costs ``O(n^3)`` per frequency with ``n`` the plant order
instead of the order of the delay buffer. Everything is evaluated at ``z = e^{j w Ts}``
(:func:`z_grid`: exactly ``-1`` at the Nyquist frequency, so ``L(-1)`` is real there).

* :class:`ControllerResponse`: ``Cy(e^{j w Ts})`` of a discrete SISO controller;
* :class:`PlantResponse`: ``Gd(e^{j w Ts})`` of one continuous SISO plant with its delay;
* :class:`LoopResponse`: their product, one actuator branch ``Cy_i Gd_i`` of the loop;
* :class:`RollPlantResponse`: ``Gd_i`` of both actuators of the full-order roll plant from its
  discrete state space with the delays as shift registers (one linear solve per frequency for
  both actuators; the realisation :mod:`gpcpid.analysis.closed_loop` builds), with the
  closed-loop eigenvalues of the same realisation;
* :func:`sensor_loop` and :func:`input_loop`: a multi-actuator loop broken at the sensor
  (``sum_i Cy_i Gd_i``) or at actuator ``i``'s input (the other loops closed) from the branches'
  responses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from gpcpid.analysis.closed_loop import feedback_matrix, simo_realization
from gpcpid.errors import InputError, check_nonneg, check_positive
from gpcpid.lti.convert import tf2ss
from gpcpid.lti.zoh import delayed_ss_mimo, split_delay, zoh_input_delays
from gpcpid.plant.roll import RollPlant

__all__ = [
    "ControllerResponse",
    "LoopResponse",
    "PlantResponse",
    "RollPlantResponse",
    "branch_responses",
    "check_continuous_plant",
    "check_discrete_controller",
    "controller_response",
    "frequency_grid",
    "input_loop",
    "loop_frequency_response",
    "plant_frequency_response",
    "sensor_loop",
    "z_grid",
]


# ----------------------------------------------------------------------------- grids
def z_grid(w: np.ndarray, Ts: float, *, snap_nyquist: bool = True) -> np.ndarray:
    """``z = e^{j w Ts}`` at the frequencies ``w`` [rad/s].

    With ``snap_nyquist`` (the default, every grid of the package) ``z`` is exactly ``-1`` where
    ``w Ts`` is ``pi`` to within ``1e-14`` relative, so that a loop's response is real at the
    Nyquist frequency. ``snap_nyquist=False`` gives ``e^{j w Ts}`` as computed: what
    :meth:`LoopModel.loop_response <gpcpid.analysis.loop_model.LoopModel.loop_response>` uses for
    the controllers off its grid (its peak refinement; kept so that the search's numbers stay
    those it has always given)."""
    x = np.asarray(w, dtype=float)
    z = np.exp(1j * x * Ts)
    if not snap_nyquist:
        return z
    nyq = np.isclose(x * Ts, math.pi, rtol=1e-14, atol=0.0)
    return np.where(nyq, -1.0 + 0.0j, z)


def frequency_grid(Ts: float, w_min: float, n: int) -> np.ndarray:
    """``n`` log-spaced frequencies from ``w_min`` to the Nyquist frequency ``pi/Ts``
    (both included, ``w[-1] == pi/Ts`` exactly), checked."""
    w_nyq = math.pi / Ts
    if not 0 < w_min < w_nyq:
        raise InputError("w_min", f"must be in (0, pi/Ts = {w_nyq:.6g})", w_min)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 10:
        raise InputError("n", "must be an integer >= 10", n)
    return np.geomspace(w_min, w_nyq, int(n))


# ----------------------------------------------------------------------------- inputs
def check_discrete_controller(Cy, Ts: float, field: str = "Cy"):
    """``Cy`` as a discrete SISO python-control transfer function with ``dt = Ts`` (a state
    space is converted), else :class:`InputError` at ``field``."""
    import control  # heavy: python-control, only for python-control inputs

    if isinstance(Cy, control.StateSpace):
        Cy = control.ss2tf(Cy)
    if not isinstance(Cy, control.TransferFunction):
        raise InputError(field, "must be a discrete python-control TransferFunction",
                         type(Cy).__name__)
    if Cy.ninputs != 1 or Cy.noutputs != 1:
        raise InputError(field, "must be SISO", f"{Cy.noutputs}x{Cy.ninputs}")
    dt = Cy.dt
    if dt is None or dt is False or dt == 0:
        raise InputError(field, f"must be a discrete transfer function with dt = Ts = {Ts}",
                         dt)
    if dt is not True and not math.isclose(float(dt), Ts, rel_tol=1e-9, abs_tol=0.0):
        raise InputError(field, f"must have dt equal to Ts = {Ts}", dt)
    return Cy


def check_continuous_plant(plant, field: str = "plant_tf"):
    """``plant`` as a continuous, proper SISO python-control state space, else
    :class:`InputError` at ``field``."""
    import control  # heavy: python-control, only for python-control inputs

    if isinstance(plant, control.TransferFunction):
        if plant.ninputs != 1 or plant.noutputs != 1:
            raise InputError(field, "must be SISO", f"{plant.noutputs}x{plant.ninputs}")
        if plant.dt not in (0, None):
            raise InputError(field, "must be a continuous transfer function (dt = 0)",
                             plant.dt)
        num = np.trim_zeros(np.atleast_1d(np.asarray(plant.num[0][0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(plant.den[0][0], float)), "f")
        if num.size > den.size:
            raise InputError(field, "must be proper (numerator degree <= denominator "
                             "degree)")
        return control.ss(plant)
    if isinstance(plant, control.StateSpace):
        if plant.ninputs != 1 or plant.noutputs != 1:
            raise InputError(field, "must be SISO", f"{plant.noutputs}x{plant.ninputs}")
        if plant.dt not in (0, None):
            raise InputError(field, "must be continuous (dt = 0)", plant.dt)
        return plant
    raise InputError(field, "must be a continuous python-control TransferFunction",
                     type(plant).__name__)


# ---------------------------------------------------------------- frequency responses
class ControllerResponse:
    """Precomputed ``Cy(e^{j w Ts})`` evaluator (``num``, ``den`` in descending powers of z)."""

    def __init__(self, Cy, Ts: float, field: str = "Cy") -> None:
        Cy = check_discrete_controller(Cy, Ts, field)
        self.Ts = Ts
        self.num = np.asarray(Cy.num[0][0], dtype=float)
        self.den = np.asarray(Cy.den[0][0], dtype=float)

    @classmethod
    def from_coeffs(cls, num: np.ndarray, den: np.ndarray, Ts: float) -> ControllerResponse:
        """From ``(num, den)`` in descending powers of z (trusted: not checked)."""
        self = cls.__new__(cls)
        self.Ts = Ts
        self.num = np.asarray(num, dtype=float)
        self.den = np.asarray(den, dtype=float)
        return self

    def __call__(self, w: np.ndarray) -> np.ndarray:
        z = z_grid(np.atleast_1d(w), self.Ts)
        return np.polyval(self.num, z) / np.polyval(self.den, z)


class PlantResponse:
    """Precomputed ``Gd(e^{j w Ts})`` evaluator (exact ZOH with the delay)."""

    def __init__(self, plant, delay: float, Ts: float, field: str = "plant_tf") -> None:
        sys = check_continuous_plant(plant, field)
        self._setup(sys.A, sys.B, sys.C, sys.D, delay, Ts)

    @classmethod
    def from_coeffs(cls, num: np.ndarray, den: np.ndarray, delay: float, Ts: float
                    ) -> PlantResponse:
        """From a proper continuous ``num/den`` (descending powers of s) and its delay,
        realised by :func:`gpcpid.lti.convert.tf2ss` (the realisation ``control.ss`` gives)."""
        return cls.from_ss(*tf2ss(num, den), delay, Ts)

    @classmethod
    def from_ss(cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, delay: float,
                Ts: float) -> PlantResponse:
        """From a continuous SISO ``(A, B, C, D)`` and its input delay (trusted: not
        checked)."""
        self = cls.__new__(cls)
        self._setup(A, B, C, D, delay, Ts)
        return self

    def _setup(self, A, B, C, D, delay: float, Ts: float) -> None:
        self.Ts = Ts
        A = np.asarray(A, dtype=float)
        self.n = A.shape[0] if A.ndim == 2 else 0
        self.D = (float(np.asarray(D, dtype=float).reshape(-1)[0])
                  if np.size(D) else 0.0)
        self.d, eps = split_delay(delay, Ts)
        self.frac = eps > 0
        if self.n > 0:
            B = np.asarray(B, dtype=float)
            self.C = np.asarray(C, dtype=float)[0].astype(complex)
            self.Phi, G0, G1, _ = zoh_input_delays(A, B, Ts, [delay])
            self.G0, self.G1 = G0[:, 0], G1[:, 0]

    def __call__(self, w: np.ndarray) -> np.ndarray:
        z = z_grid(np.atleast_1d(w), self.Ts)
        zd = z ** (-self.d)
        out = np.zeros(z.shape, dtype=complex)
        if self.n > 0:
            g = self.G0[None, :] + self.G1[None, :] / z[:, None]  # (nw, n)
            M = z[:, None, None] * np.eye(self.n)[None] - self.Phi[None]
            x = np.linalg.solve(M, g[:, :, None])[:, :, 0]
            out = (x @ self.C) * zd
        if self.D != 0.0:
            # y(kT) = D u(kT - L) = D u[k - d - (eps > 0)]  (as in delayed_ss)
            out = out + self.D * zd * (1.0 / z if self.frac else 1.0)
        return out


class LoopResponse:
    """One actuator branch ``Cy(e^{j w Ts}) Gd(e^{j w Ts})`` of a loop (``c``: the
    :class:`ControllerResponse`, ``g``: the :class:`PlantResponse`)."""

    def __init__(self, Cy, plant, delay: float, Ts: float, prefix: str = "") -> None:
        delay = check_nonneg(f"{prefix}delay", delay)
        self.c = ControllerResponse(Cy, Ts, f"{prefix}Cy")
        self.g = PlantResponse(plant, delay, Ts, f"{prefix}plant_tf")

    @classmethod
    def from_coeffs(cls, Cy: tuple[np.ndarray, np.ndarray], plant: tuple[np.ndarray, np.ndarray],
                    delay: float, Ts: float) -> LoopResponse:
        """From ``Cy = (num, den)`` (discrete, powers of z) and ``plant = (num, den)``
        (continuous, powers of s) with the plant's input delay: the design's own arrays,
        trusted (not checked), no python-control objects."""
        self = cls.__new__(cls)
        self.c = ControllerResponse.from_coeffs(Cy[0], Cy[1], Ts)
        self.g = PlantResponse.from_coeffs(plant[0], plant[1], delay, Ts)
        return self

    def __call__(self, w: np.ndarray) -> np.ndarray:
        return self.c(w) * self.g(w)


def branch_responses(branches: Sequence[LoopResponse], w: np.ndarray) -> np.ndarray:
    """``(n_branches, len(w))``: each branch's ``Cy_i Gd_i`` at ``w``."""
    return np.array([f(w) for f in branches])


def sensor_loop(parts: np.ndarray) -> np.ndarray:
    """The loop broken at the sensor, ``L = sum_i Cy_i Gd_i``, from the branches' responses
    ``parts`` (``(n_branches, N)``)."""
    return np.sum(parts, axis=0)


def input_loop(parts: np.ndarray, i: int) -> np.ndarray:
    """The loop broken at actuator ``i``'s input with the other branches' loops closed,
    ``L_i = Cy_i Gd_i / (1 + sum_{j != i} Cy_j Gd_j)``, from the branches' responses ``parts``
    (``(n_branches, N)``)."""
    others = (np.sum(np.delete(parts, i, axis=0), axis=0) if len(parts) > 1
              else np.zeros_like(parts[i]))
    return parts[i] / (1.0 + others)


def controller_response(Cy, Ts: float, w: np.ndarray) -> np.ndarray:
    """``Cy(e^{j w Ts})`` of a discrete SISO controller with ``dt = Ts``."""
    Ts = check_positive("Ts", Ts)
    return ControllerResponse(Cy, Ts)(w)


def plant_frequency_response(plant_tf, delay: float, Ts: float, w: np.ndarray
                             ) -> np.ndarray:
    """``Gd(e^{j w Ts})``: exact ZOH discretisation of ``plant_tf e^{-delay s}``.

    Parameters
    ----------
    plant_tf : control.TransferFunction or control.StateSpace
        Continuous SISO plant.
    delay : float
        Input delay ``>= 0`` [s], any value (not only multiples of ``Ts``).
    Ts : float
        Sample time [s].
    w : array_like
        Frequencies [rad/s].

    Returns
    -------
    numpy.ndarray
        Complex response, shape of ``np.atleast_1d(w)``. Equal to the frequency response
        of :func:`gpcpid.lti.zoh.delayed_ss` of the same plant and delay.
    """
    Ts = check_positive("Ts", Ts)
    delay = check_nonneg("delay", delay)
    return PlantResponse(plant_tf, delay, Ts)(w)


def loop_frequency_response(Cy, plant_tf, delay: float, Ts: float, w: np.ndarray
                            ) -> np.ndarray:
    """``L(e^{j w Ts}) = Cy(e^{j w Ts}) Gd(e^{j w Ts})`` of the sampled loop.

    Parameters
    ----------
    Cy : control.TransferFunction
        Discrete feedback controller with ``dt = Ts`` (``u = Cr r - Cy y``).
    plant_tf : control.TransferFunction
        Continuous SISO plant (without the delay).
    delay : float
        Plant input delay ``>= 0`` [s].
    Ts : float
        Sample time [s].
    w : array_like
        Frequencies [rad/s], normally in ``(0, pi/Ts]``.

    Returns
    -------
    numpy.ndarray
        Complex loop response.
    """
    Ts = check_positive("Ts", Ts)
    return LoopResponse(Cy, plant_tf, delay, Ts)(w)


# ----------------------------------------------------------- the roll plant, both inputs
class RollPlantResponse:
    """Exact ZOH frequency response ``Gd_i(e^{j w Ts})`` from each actuator command to the
    sensor reading of the full-order roll plant (8 states, both delays as exact shift registers:
    :func:`gpcpid.lti.zoh.delayed_ss_mimo`, the realisation of
    :func:`gpcpid.analysis.closed_loop.closed_loop_matrix`), for both actuators with one linear
    solve per frequency.

    It is the same response as :class:`PlantResponse` of each channel (to rounding: a
    different realisation); the ``gpcpid serve`` page uses this one. ``grid`` (optional) is
    evaluated once; :meth:`at` returns it when asked for exactly that grid.
    """

    def __init__(self, plant: RollPlant, Ts: float, grid: np.ndarray | None = None) -> None:
        A, B, C, _ = plant.state_space()
        self.Ts = Ts
        self.Ap, self.Bp, self.Cp = delayed_ss_mimo(
            A, B[:, :2], C[:1], Ts, [plant.fin.delay, plant.thruster.delay])
        self.grid = grid
        if grid is not None:
            self.z_grid = z_grid(grid, Ts)
            self.on_grid = self(grid)

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """``(2, len(w))``: fin and thruster responses."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = z_grid(w, self.Ts)
        n = self.Ap.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.Ap[None]
        x = np.linalg.solve(M, np.broadcast_to(self.Bp, (z.size, *self.Bp.shape)))
        return np.einsum("j,wjk->kw", self.Cp[0], x)

    def at(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(z, Gd)`` at ``w`` (the grid's are computed once)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if self.grid is not None and w.shape == self.grid.shape and \
                np.array_equal(w, self.grid):
            return self.z_grid, self.on_grid
        return z_grid(w, self.Ts), self(w)

    def closed_loop_poles(self, fb: Mapping[str, tuple[np.ndarray, np.ndarray]]
                          ) -> np.ndarray:
        """Eigenvalues of the sampled loop ``u_i = -Cy_i(z) y_m`` (``fb[ch] = (num, den)`` of
        ``Cy``) on the full-order plant, assembled as
        :func:`gpcpid.analysis.closed_loop.closed_loop_matrix` does (one shared integrator,
        :func:`gpcpid.analysis.closed_loop.simo_realization`) from the cached
        discretisation."""
        chans = [ch for ch in ("fin", "thruster") if ch in fb]
        Ac, Bc, Cc, Dc = simo_realization([fb[ch] for ch in chans])
        Bsel = np.column_stack([self.Bp[:, 0 if ch == "fin" else 1] for ch in chans])
        return np.linalg.eigvals(feedback_matrix(self.Ap, Bsel, self.Cp, Ac, Bc, Cc, Dc))
