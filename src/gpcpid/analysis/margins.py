"""Gain, phase and delay margins of a sampled-data loop with the exact plant delay.

The loop ``L(e^{j w Ts})`` is the discrete controller ``Cy(z)`` (``u = Cr r - Cy y``, so
negative feedback) in series with the exact zero-order-hold discretisation ``Gd(z)`` of a
continuous plant with an input delay of any length; its frequency response is
:mod:`gpcpid.analysis.freqresp`'s (the one core of the package).

Definitions (``w`` in ``(0, pi/Ts]``):

* **gain margin** ``gain_db = -20 log10 |L(j w180)|`` at the phase crossover ``w180``
  (phase -180 deg modulo 360: the Nyquist curve crosses the negative real axis) whose
  margin is closest to 0 dB (python-control's convention); ``inf`` (and ``w180 = nan``)
  if there is none. At the Nyquist frequency ``L`` is real, so a negative
  ``L(e^{j pi}) = L(-1)`` counts as a crossover at ``w = pi/Ts``. Also reported:
  ``gain_upper_db``, the smallest positive margin (how much more gain the loop takes;
  ``inf`` if none) and ``gain_lower_db``, the negative margin closest to 0 (how much gain
  *reduction* a conditionally stable loop takes, typical of two integrators in the loop;
  ``-inf`` if none). For a loop that is stable (check its closed-loop eigenvalues) a
  negative ``gain_db`` is a gain-reduction margin, not instability.
* **phase margin** ``phase_deg``: the smallest phase change, lag or lead, that puts a gain
  crossover on -1: ``min_i |wrap(180 + arg L(j wc_i))|`` over the gain crossovers
  ``|L(j wc_i)| = 1``, wrapped to ``(-180, 180]``, so in ``[0, 180]``: never negative, also on
  a conditionally stable loop whose crossover lies below -180 deg (``180 + arg L = -32`` deg
  there means a phase *lead* of 32 deg destabilises it: ``phase_deg = 32``). ``wc`` is that
  crossover. ``inf`` (and ``wc = nan``) if ``|L|`` never crosses 1. The signed value at the
  same crossover (python-control's ``stability_margins`` convention, negative when the
  crossover lies below -180 deg) is kept as ``phase_signed_deg``.
* **delay margin** ``delay_s``: the extra delay [s] at the plant input that first puts a point
  of the Nyquist curve on -1. A delay only lags, so it is ``min_i ((180 + arg L(j wc_i)) mod
  360) [rad] / wc_i`` over all gain crossovers: ``>= 0`` always. ``inf`` if there is no
  crossover. The old signed value (``PM/wc`` when the signed phase margin is negative, else
  the same) is kept as ``delay_signed_s``. For a sampled loop an extra *continuous* delay
  ``dL`` only acts as ``e^{-j w dL}`` on ``Gd`` when ``dL`` is a multiple of ``Ts``; in between
  the ZOH aliasing changes ``Gd`` slightly, so the delay margin is approximate (exact at
  multiples of ``Ts``).

Until issue 19, ``phase_deg`` and ``delay_s`` were the signed values (a stable loop's thruster
channel read ``PM = -32 deg, DM = -0.19 s``); they are now the sizes of the smallest
destabilising perturbation, the signed ones live on under the ``*_signed_*`` keys. Disk margins
(skew 0) are :mod:`gpcpid.analysis.disk_margins`'.

Every crossover is reported (``gain_crossovers``: the ``wc`` of each ``|L| = 1``;
``phase_crossovers``: each ``w180`` with its gain margin). A margin only means something for a
loop that is stable: every function here takes ``stable`` (the closed-loop eigenvalues' verdict;
:func:`loop_margins` computes it itself from the exact-delay loop) and when it is ``False`` the
margins are ``nan`` (``null`` in JSON) beside ``"stable": false`` -- never a positive margin on
an unstable loop.

Crossings are bracketed on a dense log-spaced grid (``w_min`` to ``pi/Ts``, 20000
points by default) and refined with :func:`scipy.optimize.brentq` on the exact response
(:func:`loop_margins` and friends) or on the linear interpolation in ``log w`` of
``log|L|`` and the unwrapped phase (:func:`margins_from_response`). Crossings below
``w_min`` (1e-4 rad/s by default) are not seen.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gpcpid.analysis.freqresp import (
    LoopResponse,
    branch_responses,
    check_continuous_plant,
    frequency_grid,
    input_loop,
    sensor_loop,
)
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.errors import InputError, check_positive

__all__ = [
    "Branch",
    "Margins",
    "loop_margins",
    "loop_margins_at_input",
    "loop_margins_multi",
    "margins_at_input",
    "margins_from_function",
    "margins_from_response",
    "margins_multi",
    "siso_loop_stable",
]

_N_GRID = 20000
_W_MIN = 1e-4

Branch = tuple[object, object, float]
"""``(Cy_i, plant_tf_i, delay_i)``: one actuator branch of a multi-actuator loop."""


@dataclass(frozen=True)
class Margins:
    """Stability margins of a loop ``L`` (see the module docstring for definitions).

    Attributes
    ----------
    gain_db : float
        Gain margin [dB] at ``w180``; ``inf`` if no phase crossover.
    phase_deg : float
        Phase margin [deg] in ``[0, 180]`` at ``wc`` (the smallest lag or lead that reaches -1);
        ``inf`` if no gain crossover.
    delay_s : float
        Delay margin [s] ``>= 0`` (the smallest extra delay that reaches -1); ``inf`` if no gain
        crossover.
    wc : float
        Gain-crossover frequency [rad/s] of the reported phase margin (``nan`` if none).
    w180 : float
        Phase-crossover frequency [rad/s] of ``gain_db`` (``nan`` if none).
    gain_upper_db, gain_lower_db : float
        Smallest gain increase (``> 0`` dB; ``inf`` if none) and smallest gain reduction
        (``<= 0`` dB; ``-inf`` if none) that put a phase crossover on -1.
    phase_signed_deg : float
        The phase margin at ``wc`` with its sign, in ``(-180, 180]`` (python-control's).
    delay_signed_s : float
        The delay margin as reported before issue 19: ``phase_signed_deg / wc`` [rad/s] when
        negative, else ``delay_s``.
    """

    gain_db: float
    phase_deg: float
    delay_s: float
    wc: float
    w180: float
    gain_upper_db: float = math.inf
    gain_lower_db: float = -math.inf
    stable: bool | None = None
    gain_crossovers: tuple[float, ...] = ()
    phase_crossovers: tuple[tuple[float, float], ...] = ()
    phase_signed_deg: float = math.inf
    delay_signed_s: float = math.inf

    def to_dict(self) -> dict[str, object]:
        return {"gain_db": self.gain_db, "phase_deg": self.phase_deg,
                "delay_s": self.delay_s, "wc": self.wc, "w180": self.w180,
                "gain_upper_db": self.gain_upper_db, "gain_lower_db": self.gain_lower_db,
                "stable": self.stable,
                "gain_crossovers": [float(x) for x in self.gain_crossovers],
                "phase_crossovers": [{"w": float(w), "gain_db": float(g)}
                                     for w, g in self.phase_crossovers],
                "phase_signed_deg": self.phase_signed_deg,
                "delay_signed_s": self.delay_signed_s}

    def with_stability(self, stable: bool | None) -> Margins:
        """The same margins with the closed loop's verdict: an unstable loop has no margins
        (``nan``), its crossovers are kept."""
        if stable is None:
            return dataclasses.replace(self, stable=None)
        if stable:
            return dataclasses.replace(self, stable=True)
        nan = math.nan
        return dataclasses.replace(self, stable=False, gain_db=nan, phase_deg=nan, delay_s=nan,
                                   gain_upper_db=nan, gain_lower_db=nan,
                                   phase_signed_deg=nan, delay_signed_s=nan)


def _brentq() -> Callable[..., float]:
    """:func:`scipy.optimize.brentq`, imported on first use (scipy.optimize costs ~0.5 s of
    start-up that the design and the campaign do not need)."""
    from scipy.optimize import brentq  # heavy: scipy.optimize, only to refine a crossing

    return brentq


# ----------------------------------------------------------------------------- margins
def _wrap_pm(pm_deg: np.ndarray) -> np.ndarray:
    """Wrap to ``(-180, 180]``."""
    return 180.0 - np.mod(180.0 - pm_deg, 360.0)


def _compute(w: np.ndarray, L: np.ndarray, exact: Callable[[float], complex] | None,
             nyquist_end: bool) -> Margins:
    w = np.asarray(w, dtype=float)
    L = np.asarray(L, dtype=complex)
    if w.ndim != 1 or w.shape != L.shape or w.size < 2:
        raise InputError("w/L", "must be 1-D arrays of the same length >= 2",
                         (np.shape(w), np.shape(L)))
    if not (np.all(np.isfinite(w)) and np.all(w > 0) and np.all(np.diff(w) > 0)):
        raise InputError("w", "must be finite, > 0 and strictly increasing")
    if not np.all(np.isfinite(L)):
        raise InputError("L", "must be finite at every grid frequency (a pole on the "
                         "unit circle inside the grid?)")
    lw = np.log(w)
    mag = np.abs(L)
    with np.errstate(divide="ignore"):
        lmag = np.log(mag)
    phase = np.unwrap(np.angle(L))

    def interp_lmag(x: float) -> float:
        return float(np.interp(math.log(x), lw, lmag))

    def interp_phase(x: float) -> float:
        return float(np.interp(math.log(x), lw, phase))

    # ---- phase crossovers: phase = -pi + 2 pi k ------------------------------------
    # interior detection on the grid, leaving the Nyquist endpoint to its own test
    last = w.size - 1 if nyquist_end else w.size
    g = (phase[:last] + math.pi) / (2 * math.pi)
    kfl = np.floor(g)
    idx = np.flatnonzero(kfl[1:] != kfl[:-1])
    w180s: list[float] = []
    for i in idx:
        # the multiple of 2 pi crossed between w[i] and w[i+1]
        k = max(kfl[i], kfl[i + 1])
        target = -math.pi + 2 * math.pi * k
        if exact is not None:
            def f(x: float, target: float = target) -> float:
                return float(np.angle(exact(x) * np.exp(-1j * target)))
        else:
            def f(x: float, target: float = target) -> float:
                return interp_phase(x) - target
        fa, fb = f(w[i]), f(w[i + 1])
        if fa == 0.0:
            w180s.append(float(w[i]))
        elif fb == 0.0:
            w180s.append(float(w[i + 1]))
        elif fa * fb < 0:
            w180s.append(float(_brentq()(f, w[i], w[i + 1], xtol=1e-14 * w[i], rtol=1e-14)))
        else:  # phase wrap inside a coarse bracket; take the interpolated point
            dp = phase[i + 1] - phase[i]
            t = (target - phase[i]) / dp if dp != 0 else 0.5
            w180s.append(float(np.exp(lw[i] + min(max(t, 0.0), 1.0) * (lw[i + 1] - lw[i]))))
    if nyquist_end:
        Ln = exact(float(w[-1])) if exact is not None else L[-1]
        if Ln.real < 0 and abs(Ln.imag) <= 1e-9 * abs(Ln):
            w180s.append(float(w[-1]))
    gms = []
    for x in w180s:
        m180 = abs(exact(x)) if exact is not None else math.exp(interp_lmag(x))
        gms.append(math.inf if m180 == 0 else -20.0 * math.log10(m180))
    upper = [g for g in gms if g > 0]
    lower = [g for g in gms if g <= 0]
    gain_upper = min(upper) if upper else math.inf
    gain_lower = max(lower) if lower else -math.inf
    if gms:
        j180 = int(np.argmin(np.abs(gms)))
        gain_db, w180 = gms[j180], w180s[j180]
    else:
        gain_db, w180 = math.inf, math.nan
    gx: dict[str, object] = {"gain_upper_db": gain_upper, "gain_lower_db": gain_lower,
                             "phase_crossovers": tuple(zip(w180s, gms, strict=True))}

    # ---- gain crossovers: |L| = 1 ---------------------------------------------------
    s = np.sign(lmag)
    cidx = np.flatnonzero((s[:-1] * s[1:] < 0) | ((s[1:] == 0) & (s[:-1] != 0)))
    wcs: list[float] = []
    for i in cidx:
        if lmag[i + 1] == 0.0:
            wcs.append(float(w[i + 1]))
            continue
        if exact is not None:
            def h(x: float) -> float:
                return math.log(abs(exact(x)))
        else:
            h = interp_lmag
        wcs.append(float(_brentq()(h, w[i], w[i + 1], xtol=1e-14 * w[i], rtol=1e-14)))
    if lmag[0] == 0.0:
        wcs.insert(0, float(w[0]))
    gx["gain_crossovers"] = tuple(wcs)
    if not wcs:
        return Margins(gain_db=gain_db, phase_deg=math.inf, delay_s=math.inf,
                       wc=math.nan, w180=w180, **gx)  # type: ignore[arg-type]
    wc_arr = np.asarray(wcs)
    if exact is not None:
        ang = np.array([np.angle(exact(x)) for x in wc_arr])
    else:
        ang = np.interp(np.log(wc_arr), lw, phase)
    pms = _wrap_pm(180.0 + np.degrees(ang))
    j = int(np.argmin(np.abs(pms)))
    pm, wc = float(pms[j]), float(wc_arr[j])
    # the smallest lag (a delay only lags) that takes a crossover to -1
    dm = float(np.min(np.radians(np.mod(pms, 360.0)) / wc_arr))
    return Margins(gain_db=gain_db, phase_deg=abs(pm), delay_s=dm, wc=wc, w180=w180,
                   phase_signed_deg=pm,
                   delay_signed_s=math.radians(pm) / wc if pm < 0 else dm,
                   **gx)  # type: ignore[arg-type]


def margins_from_response(w: np.ndarray, L: np.ndarray) -> Margins:
    """Margins from a sampled frequency response (see the module docstring).

    Parameters
    ----------
    w : array_like
        Strictly increasing frequencies ``> 0`` [rad/s] (dense; crossings between grid
        points are found by linear interpolation in ``log w`` of ``log|L|`` and of the
        unwrapped phase).
    L : array_like
        Complex loop response at ``w``.

    Returns
    -------
    Margins
        The last grid point is treated like any other (no Nyquist-endpoint rule).
    """
    return _compute(np.asarray(w, dtype=float), np.asarray(L, dtype=complex), None, False)


def margins_from_function(func: Callable[[np.ndarray], np.ndarray], Ts: float, *,
                          w_min: float = _W_MIN, n: int = _N_GRID,
                          stable: bool | None = None) -> Margins:
    """Margins of a sampled loop given as a vectorised function ``w -> L(e^{j w Ts})``.

    The grid runs from ``w_min`` to the Nyquist frequency ``pi/Ts`` (``n`` log-spaced
    points); crossings are refined with brentq on ``func`` itself, and a negative real
    ``L(-1)`` counts as a phase crossover at ``pi/Ts``.
    """
    Ts = check_positive("Ts", Ts)
    w = frequency_grid(Ts, w_min, n)
    L = np.asarray(func(w), dtype=complex)

    def exact(x: float) -> complex:
        return complex(np.asarray(func(np.array([x])), dtype=complex)[0])

    return _compute(w, L, exact, True).with_stability(stable)


def loop_margins(Cy, plant_tf, delay: float, Ts: float, *, w_min: float = _W_MIN,
                 n: int = _N_GRID, stable: bool | None = None,
                 check_stability: bool = True) -> Margins:
    """Margins of the single loop ``Cy(z) Gd(z)`` (see
    :func:`gpcpid.analysis.freqresp.loop_frequency_response`).

    Parameters
    ----------
    Cy : control.TransferFunction
        Discrete controller, ``dt = Ts``.
    plant_tf : control.TransferFunction
        Continuous SISO plant.
    delay : float
        Plant input delay ``>= 0`` [s].
    Ts : float
        Sample time [s].
    w_min : float
        Lowest grid frequency [rad/s].
    n : int
        Number of log-spaced grid points up to ``pi/Ts``.

    stable : bool, optional
        Closed-loop verdict; computed here from the exact-delay loop's eigenvalues when not
        given (unless ``check_stability=False``: the raw crossover quantities, ``stable`` is
        ``None``).

    Returns
    -------
    Margins
    """
    Ts = check_positive("Ts", Ts)
    lf = LoopResponse(Cy, plant_tf, delay, Ts)
    if stable is None and check_stability:
        stable = siso_loop_stable(lf, plant_tf, delay, Ts)
    return margins_from_function(lf, Ts, w_min=w_min, n=n, stable=stable)


def siso_loop_stable(lf: LoopResponse, plant_tf, delay: float, Ts: float) -> bool:
    """Whether ``u = -Cy y`` (``lf.c``) on ``plant_tf`` is stable: the closed-loop eigenvalues
    on the exact-delay ZOH plant inside the unit circle."""
    import control  # heavy: python-control, only for python-control inputs

    sys = control.ss(check_continuous_plant(plant_tf))
    tf = control.ss2tf(sys)
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    model = LoopModel.from_siso(num, den, delay, Ts)
    poles = model.closed_loop_poles([(lf.c.num, lf.c.den)])
    return bool(np.max(np.abs(poles), initial=0.0) < 1.0)


def _check_branches(branches: Sequence[Branch], Ts: float) -> list[LoopResponse]:
    if isinstance(branches, (str, bytes)) or not isinstance(branches, Sequence):
        raise InputError("branches", "must be a list of (Cy, plant_tf, delay) tuples")
    if len(branches) == 0:
        raise InputError("branches", "must contain at least one (Cy, plant_tf, delay)")
    out: list[LoopResponse] = []
    for k, br in enumerate(branches):
        if not isinstance(br, (tuple, list)) or len(br) != 3:
            raise InputError(f"branches[{k}]", "must be a (Cy, plant_tf, delay) tuple")
        Cy, plant, delay = br
        out.append(LoopResponse(Cy, plant, delay, Ts, f"branches[{k}]."))
    return out


def loop_margins_multi(branches: Sequence[Branch], Ts: float, *, w_min: float = _W_MIN,
                       n: int = _N_GRID, stable: bool | None = None) -> Margins:
    """Margins of the summed loop ``L = sum_i Cy_i Gd_i`` (several actuators, one sensor).

    Parameters
    ----------
    branches : sequence of (Cy_i, plant_tf_i, delay_i)
        Discrete controller (``dt = Ts``), continuous plant from actuator ``i``'s command
        to the common measurement, and that branch's input delay [s].
    Ts : float
        Sample time [s].
    w_min, n : float, int
        Grid (see :func:`loop_margins`).

    Returns
    -------
    Margins
        Margins for a common gain / phase / delay change in all branches at once (the
        loop broken at the measurement).
    """
    Ts = check_positive("Ts", Ts)
    return margins_multi(_check_branches(branches, Ts), Ts, w_min=w_min, n=n, stable=stable)


def margins_multi(brs: Sequence[LoopResponse], Ts: float, *, w_min: float = _W_MIN,
                  n: int = _N_GRID, stable: bool | None = None) -> Margins:
    """:func:`loop_margins_multi` of branches already built
    (:meth:`LoopResponse.from_coeffs <gpcpid.analysis.freqresp.LoopResponse.from_coeffs>`:
    the design's own arrays, no python-control objects)."""
    return margins_from_function(lambda w: sensor_loop(branch_responses(brs, w)), Ts,
                                 w_min=w_min, n=n, stable=stable)


def loop_margins_at_input(branches: Sequence[Branch], i: int, Ts: float, *,
                          w_min: float = _W_MIN, n: int = _N_GRID,
                          stable: bool | None = None) -> Margins:
    """Margins at actuator ``i``'s input with the other branches' loops closed.

    The loop broken at input ``i`` is ``L_i = Cy_i Gd_i / (1 + sum_{j != i} Cy_j Gd_j)``.

    Parameters
    ----------
    branches : sequence of (Cy_i, plant_tf_i, delay_i)
        See :func:`loop_margins_multi`.
    i : int
        Index of the branch whose input is broken.
    Ts : float
        Sample time [s].
    w_min, n : float, int
        Grid (see :func:`loop_margins`).

    Returns
    -------
    Margins
        Valid as margins when the loop closed through the other branches,
        ``1/(1 + sum_{j != i} Cy_j Gd_j)``, is itself stable.
    """
    Ts = check_positive("Ts", Ts)
    brs = _check_branches(branches, Ts)
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < len(brs):
        raise InputError("i", f"must be a branch index in [0, {len(brs) - 1}]", i)
    return margins_at_input(brs, int(i), Ts, w_min=w_min, n=n, stable=stable)


def margins_at_input(brs: Sequence[LoopResponse], i: int, Ts: float, *,
                     w_min: float = _W_MIN, n: int = _N_GRID,
                     stable: bool | None = None) -> Margins:
    """:func:`loop_margins_at_input` of branches already built
    (:meth:`LoopResponse.from_coeffs <gpcpid.analysis.freqresp.LoopResponse.from_coeffs>`)."""
    return margins_from_function(lambda w: input_loop(branch_responses(brs, w), i), Ts,
                                 w_min=w_min, n=n, stable=stable)
