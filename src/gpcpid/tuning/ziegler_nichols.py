"""Ziegler–Nichols ultimate-gain (closed-loop, frequency-response) tuning.

The ultimate point is computed from the EXACT frequency response
``G(jw) e^{-jwL}`` (no Padé approximation): ``wu`` is the lowest frequency at which
the phase crosses -180 deg, ``Ku = 1/|G(j wu)|`` is the proportional gain that puts a
P-controlled loop on the stability boundary, and ``Tu = 2 pi / wu`` the period of the
resulting oscillation.

The phase is computed as a continuous function of ``w``: with
``G(s) = k prod(s - z_i) / prod(s - p_i)``,

    arg G(jw) e^{-jwL} = sum_i arg(jw - z_i) - sum_i arg(jw - p_i) - w L + const,

where each factor's angle is taken on the branch on which it is continuous for
``w > 0`` (``(-pi/2, pi/2)`` for left-half-plane roots, ``(pi/2, 3 pi/2)`` for right-half
plane roots, ``pi/2`` for roots at ``s = 0``), and the constant is fixed by the low-frequency
asymptote ``G ~ K0 (jw)^{-n0}`` with ``K0 > 0`` (``n0`` = number of integrators, i.e. poles
minus zeros at the origin), so the phase starts at ``-n0 * 90`` deg. Integrators are
therefore handled exactly. The phase is evaluated on a dense log-spaced grid, the first
sign change of ``phase + pi`` is bracketed and refined with :func:`scipy.optimize.brentq`.

Classic table (Ziegler & Nichols 1942), ideal form ``Kp (1 + 1/(Ti s) + Td s)``:

=====  ===========  ===========  ==========
kind   Kp           Ti           Td
=====  ===========  ===========  ==========
P      0.5 Ku       --           --
PI     0.45 Ku      Tu / 1.2     --
PID    0.6 Ku       Tu / 2       Tu / 8
=====  ===========  ===========  ==========

converted to the project's parallel gains ``kp = Kp``, ``ki = Kp/Ti``, ``kd = Kp Td``.

Examples
--------
>>> import control
>>> up = ultimate_point(control.tf([1], [1, 3, 3, 1]))
>>> round(up.ku, 6), round(up.wu ** 2, 6)
(8.0, 3.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from gpcpid.control.pid import PidGains
from gpcpid.defaults import DEFAULT_TAU_F
from gpcpid.errors import InputError, check_nonneg, check_positive

__all__ = [
    "ZN_KINDS",
    "UltimatePoint",
    "ZieglerNicholsDesign",
    "ultimate_point",
    "zn_gains",
    "zn_table",
]

ZN_KINDS = ("p", "pi", "pid")
_GRID_POINTS = 20000
_ROOT_TOL = 1e-9  # roots with |Re| below this (relative) count as on the imaginary axis


@dataclass(frozen=True)
class UltimatePoint:
    """Ultimate (critical) point of a loop under proportional control.

    Attributes
    ----------
    ku : float
        Ultimate gain ``1/|G(j wu)|``.
    tu : float
        Ultimate period ``2 pi / wu`` [s].
    wu : float
        Phase-crossover frequency [rad/s] where ``arg G(j wu) e^{-j wu L} = -180`` deg.
    """

    ku: float
    tu: float
    wu: float


@dataclass(frozen=True)
class ZieglerNicholsDesign:
    """Result of :func:`zn_gains`.

    Attributes
    ----------
    ultimate : UltimatePoint
    gains : PidGains
        Continuous parallel gains.
    kind : str
        ``"p"``, ``"pi"`` or ``"pid"``.
    """

    ultimate: UltimatePoint
    gains: PidGains
    kind: str


def _check_kind(kind: str) -> str:
    k = kind.lower() if isinstance(kind, str) else kind
    if k not in ZN_KINDS:
        raise InputError("kind", "must be one of 'p', 'pi', 'pid'", kind)
    return k


def zn_table(ku: float, tu: float, kind: str = "pid", tf: float = DEFAULT_TAU_F) -> PidGains:
    """Classic Ziegler–Nichols ultimate-gain table as continuous parallel gains.

    Parameters
    ----------
    ku : float
        Ultimate gain (> 0).
    tu : float
        Ultimate period [s] (> 0).
    kind : {"p", "pi", "pid"}
    tf : float
        Derivative filter time constant passed to :class:`~gpcpid.control.pid.PidGains`.

    Returns
    -------
    PidGains
        ``P: kp = 0.5 Ku``; ``PI: kp = 0.45 Ku, Ti = Tu/1.2``;
        ``PID: kp = 0.6 Ku, Ti = Tu/2, Td = Tu/8``; with ``ki = kp/Ti``, ``kd = kp Td``.
    """
    ku = check_positive("ku", ku)
    tu = check_positive("tu", tu)
    k = _check_kind(kind)
    if k == "p":
        return PidGains(kp=0.5 * ku, ki=0.0, kd=0.0, tf=tf)
    if k == "pi":
        kp = 0.45 * ku
        return PidGains(kp=kp, ki=kp / (tu / 1.2), kd=0.0, tf=tf)
    kp = 0.6 * ku
    return PidGains(kp=kp, ki=kp / (tu / 2.0), kd=kp * tu / 8.0, tf=tf)


def _siso_coeffs(G, field: str) -> tuple[np.ndarray, np.ndarray]:
    import control  # heavy: python-control, only to read the given plant object

    if isinstance(G, control.StateSpace):
        G = control.ss2tf(G)
    if not isinstance(G, control.TransferFunction):
        raise InputError(field, "must be a python-control TransferFunction",
                         type(G).__name__)
    if G.ninputs != 1 or G.noutputs != 1:
        raise InputError(field, "must be SISO", f"{G.noutputs}x{G.ninputs}")
    if G.dt not in (0, None):
        raise InputError(field, "must be a continuous-time transfer function (dt = 0)",
                         G.dt)
    num = np.trim_zeros(np.atleast_1d(np.asarray(G.num[0][0], dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(G.den[0][0], dtype=float)), "f")
    if num.size == 0:
        raise InputError(field, "must not be identically zero")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(field, "must have finite coefficients")
    if num.size > den.size:
        raise InputError(field, "must be proper (numerator degree <= denominator degree)")
    return num, den


class _Phase:
    """Continuous phase and magnitude of ``G(jw) e^{-jwL}`` for ``w > 0``."""

    def __init__(self, num: np.ndarray, den: np.ndarray, delay: float, field: str) -> None:
        self.num, self.den, self.delay = num, den, delay
        zeros = np.roots(num) if num.size > 1 else np.zeros(0, complex)
        poles = np.roots(den) if den.size > 1 else np.zeros(0, complex)
        scale = max(1.0, *(np.abs(zeros).tolist() + np.abs(poles).tolist()))
        tol = _ROOT_TOL * scale

        def split(r: np.ndarray, what: str) -> tuple[int, np.ndarray]:
            r = np.asarray(r, dtype=complex)
            at0 = np.abs(r) <= tol
            on_axis = (~at0) & (np.abs(r.real) <= tol)
            if np.any(on_axis):
                raise InputError(field, f"has {what} on the imaginary axis away from s = 0 "
                                 "(undamped oscillation); Ziegler–Nichols tuning does not "
                                 "support them", np.round(r[on_axis], 6).tolist())
            return int(np.count_nonzero(at0)), r[~at0]

        nz0, self.zeros = split(zeros, "zeros")
        np0, self.poles = split(poles, "poles")
        self.n0 = np0 - nz0  # net integrators
        # low-frequency gain sign: G ~ K0 s^{-n0}; K0 = ratio of lowest nonzero coefficients
        k0 = num[np.flatnonzero(num)[-1]] / den[np.flatnonzero(den)[-1]]
        if k0 < 0:
            raise InputError(field, "must have a positive low-frequency (DC) gain sign; "
                             "negate the controller sign convention instead")
        corners = np.abs(np.concatenate([self.zeros, self.poles]))
        corners = corners[corners > 0]
        lo = float(corners.min()) if corners.size else 1.0
        hi = float(corners.max()) if corners.size else 1.0
        if delay > 0:
            lo = min(lo, 1.0 / delay)
            n_roots = self.zeros.size + self.poles.size
            hi = max(hi, (2.0 * n_roots + 4.0) * math.pi / delay)
        self.w_lo = 1e-4 * lo
        self.w_hi = 1e4 * hi
        # the constant: phase(w -> 0+) must equal -n0 * pi/2
        self.offset = 0.0
        raw0 = self._raw(np.array([0.0]))[0]
        target0 = -self.n0 * math.pi / 2.0
        self.offset = target0 - raw0
        m = self.offset / (2 * math.pi)
        if abs(m - round(m)) > 1e-6:  # pragma: no cover - guarded by the k0 sign check
            raise InputError(field, "must have a positive low-frequency (DC) gain sign")
        self.offset = 2 * math.pi * round(m)

    @staticmethod
    def _branch_angle(w: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``arg(jw - r)`` for each root, continuous in ``w >= 0``; shape (len(w), len(r))."""
        v = 1j * w[:, None] - r[None, :]
        ang = np.angle(v)
        rhp = r.real > 0
        if np.any(rhp):
            ang[:, rhp] = np.mod(ang[:, rhp], 2 * math.pi)
        return ang

    def _raw(self, w: np.ndarray) -> np.ndarray:
        # integrators contribute -pi/2 each for w > 0 (w = 0 means the limit 0+);
        # a negative high-frequency coefficient ratio contributes pi
        lead = math.pi if self.num[0] / self.den[0] < 0 else 0.0
        ph = np.full(w.shape, lead - self.n0 * math.pi / 2.0)
        if self.zeros.size:
            ph = ph + self._branch_angle(w, self.zeros).sum(axis=1)
        if self.poles.size:
            ph = ph - self._branch_angle(w, self.poles).sum(axis=1)
        return ph - w * self.delay

    def phase(self, w: np.ndarray) -> np.ndarray:
        return self._raw(np.asarray(w, dtype=float)) + self.offset

    def mag(self, w: float) -> float:
        s = 1j * w
        return float(abs(np.polyval(self.num, s) / np.polyval(self.den, s)))


def ultimate_point(G, delay: float = 0.0, *, field: str = "tf") -> UltimatePoint:
    """Ultimate gain, period and frequency of ``G(s) e^{-s delay}`` under P control.

    Parameters
    ----------
    G : control.TransferFunction
        Continuous SISO plant, proper, positive low-frequency gain sign. Poles and zeros
        at ``s = 0`` are allowed; other roots on the imaginary axis are not.
    delay : float
        Transport delay ``L >= 0`` [s], applied exactly as ``e^{-jwL}``.
    field : str
        Name used in error messages.

    Returns
    -------
    UltimatePoint
        At the lowest frequency where the phase crosses -180 deg.

    Raises
    ------
    InputError
        If the phase never crosses -180 deg (e.g. ``1/(s+1)`` without delay), or ``G``
        is not a valid plant.
    """
    delay = check_nonneg("delay", delay)
    num, den = _siso_coeffs(G, field)
    ph = _Phase(num, den, delay, field)
    w = np.geomspace(ph.w_lo, ph.w_hi, _GRID_POINTS)
    f = ph.phase(w) + math.pi
    sgn = np.sign(f)
    idx = np.flatnonzero((sgn[:-1] * sgn[1:] < 0) | ((sgn[1:] == 0) & (sgn[:-1] != 0)))
    if idx.size == 0:
        raise InputError(field, "the loop G(s) e^{-sL} has no -180 deg phase crossing; "
                         "Ziegler–Nichols ultimate-gain tuning needs one (add a delay or "
                         "use --method simc)")
    i = int(idx[0])
    if f[i + 1] == 0.0:
        wu = float(w[i + 1])
    else:
        wu = float(brentq(lambda x: float(ph.phase(np.array([x]))[0]) + math.pi,
                          w[i], w[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps,
                          maxiter=200))
    mag = ph.mag(wu)
    if not (mag > 0 and math.isfinite(mag)):
        raise InputError(field, "has a degenerate gain at the -180 deg phase crossing",
                         mag)
    return UltimatePoint(ku=1.0 / mag, tu=2.0 * math.pi / wu, wu=wu)


def zn_gains(G, delay: float = 0.0, kind: str = "pid", tf: float = DEFAULT_TAU_F, *,
             field: str = "tf") -> ZieglerNicholsDesign:
    """Ziegler–Nichols ultimate-gain design for ``G(s) e^{-s delay}``.

    Parameters
    ----------
    G : control.TransferFunction
        Continuous SISO plant (see :func:`ultimate_point`).
    delay : float
        Transport delay [s].
    kind : {"p", "pi", "pid"}
    tf : float
        Derivative filter time constant of the resulting gains.
    field : str
        Name used in error messages about ``G``.

    Returns
    -------
    ZieglerNicholsDesign
    """
    k = _check_kind(kind)
    check_nonneg("tf", tf)
    up = ultimate_point(G, delay, field=field)
    return ZieglerNicholsDesign(ultimate=up, gains=zn_table(up.ku, up.tu, k, tf), kind=k)
