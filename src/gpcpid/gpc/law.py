"""GPC-based PID (paper section 3; Tan, Huang & Lee 2002).

Model (eq. 16): ``y(z) = (b1 z + b2)/(z^2 + a1 z + a2) z^{-h} u(z)``. With a constant set point
the error ``e = r - y`` obeys (eq. 17)::

    e(k+1) = -a1 e(k) - a2 e(k-1) - b1 u~(k-h),   u~(k) = u(k) + (b2/b1) u(k-1)

State ``X(k) = [e(k-1), e(k), theta(k)]`` with ``theta(k) = sum_{j<k} e(j)`` (the paper's
index labels are off by one; this is the reading under which its ``F`` is right)::

    F = [[0, 1, 0], [-a2, -a1, 0], [0, 1, 1]],  B = [0, -b1, 0]^T
    X(k+1) = F X(k) + B u~(k-h)

Prediction over ``p`` steps with ``m`` moves (eq. 19), cost (eq. 20)
``J = sum_l ||X(k+l)||_Q^2 + sum_j R u~(k+j-1)^2``, receding-horizon gain (eq. 22)
``D = H (A^T Qbar A + R I)^{-1} A^T Qbar G F``. The dead time is handled by the predicted state
``X(k+h) ~ F^h X(k)`` (the past-input terms are dropped), i.e. ``K(h) = D F^h = [K1, K2, K3]`` and
(eq. 24) ``Kp = -(K1 + K2)``, ``Ki = -K3``, ``Kd = K1`` on ``(e, theta, e(k) - e(k-1))``.

Two readings the paper leaves open are parameters (see ``docs/assumptions.md``):

* ``numerator``: ``"lump"`` (default) replaces ``b1 z + b2`` by ``(b1 + b2) z`` before the
  design, keeping the DC gain, so ``u = u~`` and the controller is a pure PID;
  ``"filter"`` keeps the paper's literal ``u(k) = u~(k) - (b2/b1) u(k-1)``, a filter with its pole
  at ``-b2/b1`` (about -0.99 for ``1/(s(s+A2))``), which rings at the Nyquist frequency.
* ``tail``: ``"hold"`` (default) holds the last move from step ``m`` on; ``"zero"`` is the
  paper's printed ``A`` (moves after ``m`` are zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpcpid.control.pid import PidGains, discrete_to_continuous
from gpcpid.defaults import DEFAULT_TAU_F, MAX_CONTROL_HORIZON, MAX_PREDICTION_HORIZON
from gpcpid.errors import (
    InputError,
    check_finite,
    check_int_range,
    check_positive,
    check_psd,
    strict_int,
)

__all__ = [
    "NUMERATOR_MODES",
    "TAIL_MODES",
    "GpcPid",
    "check_gpc_settings",
    "gpc_gain",
    "gpc_gain_multi",
    "gpc_matrices",
    "gpc_multi_matrices",
    "gpc_pid",
]

NUMERATOR_MODES = ("lump", "filter")
TAIL_MODES = ("hold", "zero")
MAX_HORIZON = MAX_PREDICTION_HORIZON


def gpc_matrices(a1: float, a2: float, b1: float, p: int, m: int, tail: str = "hold"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``F, B, G, A`` of the error model and its prediction (eq. 18-19).

    ``G`` is ``(3p, 3)`` = ``[I; F; ...; F^{p-1}]`` and ``A`` is ``(3p, m)`` lower block-triangular
    with blocks ``F^{i-j} B``; with ``tail="hold"`` the last column sums the blocks from
    column ``m-1`` to row ``i``.
    """
    F = np.array([[0.0, 1.0, 0.0], [-a2, -a1, 0.0], [0.0, 1.0, 1.0]])
    B = np.array([0.0, -b1, 0.0])
    Fp = [np.eye(3)]
    for _ in range(p):
        Fp.append(F @ Fp[-1])
    G = np.vstack(Fp[:p])
    FB = np.array([Fk @ B for Fk in Fp[:p]])  # FB[i] = F^i B
    A = np.zeros((3 * p, m))
    for i in range(p):
        for j in range(min(i + 1, m)):
            if j == m - 1 and tail == "hold":
                A[3 * i:3 * i + 3, j] = FB[: i - j + 1].sum(axis=0)
            else:
                A[3 * i:3 * i + 3, j] = FB[i - j]
    return F, B, G, A


def gpc_gain(a1: float, a2: float, b1: float, p: int, m: int, Q: np.ndarray, R: float,
             tail: str = "hold") -> np.ndarray:
    """The receding-horizon gain ``D`` (1 x 3) of eq. 22."""
    F, _, G, A = gpc_matrices(a1, a2, b1, p, m, tail)
    Qbar = np.kron(np.eye(p), Q)
    M = A.T @ Qbar @ A + R * np.eye(m)
    rhs = A.T @ Qbar @ G @ F
    sol = np.linalg.solve(M, rhs)
    return sol[0]


def gpc_multi_matrices(a1: float, a2: float, bs: tuple[float, ...] | list[float], p: int, m: int,
                       tail: str = "hold") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F, G, A`` of the error model driven by several inputs on one rigid body.

    ``X(k+1) = F X(k) + sum_i B_i u_i(k)`` with ``B_i = [0, -b_i, 0]``: the inputs share the
    error model's poles (one rigid body), each has its own effectiveness ``b_i``. ``A`` is
    ``(3p, m n_u)``: the blocks of :func:`gpc_matrices` for each input side by side (input
    ``i``'s moves in columns ``i m .. i m + m - 1``).
    """
    if len(bs) == 0:
        raise InputError("bs", "need at least one input")
    mats = [gpc_matrices(a1, a2, b, p, m, tail) for b in bs]
    F, _, G, _ = mats[0]
    return F, G, np.hstack([mt[3] for mt in mats])


def gpc_gain_multi(a1: float, a2: float, bs: tuple[float, ...] | list[float], p: int, m: int,
                   Q: np.ndarray, Rs: tuple[float, ...] | list[float], tail: str = "hold"
                   ) -> np.ndarray:
    """Receding-horizon gain ``D`` (``n_u x 3``) of the joint cost over several inputs.

    ``J = sum_{l=1..p} ||X(k+l)||_Q^2 + sum_i R_i sum_{j<m} u_i(k+j)^2`` minimised over the
    ``m`` moves of every input at once; row ``i`` of ``D`` gives input ``i``'s first move,
    ``u_i(k) = -D_i X(k)``. With one input it equals :func:`gpc_gain`.
    """
    F, G, A = gpc_multi_matrices(a1, a2, bs, p, m, tail)
    nu = len(bs)
    A3 = A.reshape(p, 3, m * nu)
    GF = (G @ F).reshape(p, 3, 3)
    QA = np.einsum("ij,pjc->pic", Q, A3)
    M = np.einsum("pic,pid->cd", A3, QA)
    M[np.diag_indices_from(M)] += np.repeat(np.asarray(Rs, dtype=float), m)
    rhs = np.einsum("pic,pik->ck", QA, GF)
    sol = np.linalg.solve(M, rhs)
    return sol[::m][:nu].copy()


def check_gpc_settings(*, Ts: float, p: int, m: int, R: float, numerator: str, tail: str,
                       tau_f: float) -> tuple[float, int, int, float, float]:
    """Validate the design settings shared by :func:`gpc_pid` and its callers; returns
    ``(Ts, p, m, R, tau_f)`` as checked numbers."""
    Ts = check_positive("Ts", Ts)
    p = strict_int("p", p, 1, MAX_HORIZON)
    m = strict_int("m", m, 1, MAX_CONTROL_HORIZON)
    if m > p:
        raise InputError("m", f"control horizon must be <= prediction horizon p={p}", m)
    R = check_positive("R", R)
    if numerator not in NUMERATOR_MODES:
        raise InputError("numerator", f"must be one of {list(NUMERATOR_MODES)}", numerator)
    if tail not in TAIL_MODES:
        raise InputError("tail", f"must be one of {list(TAIL_MODES)}", tail)
    tau_f = check_finite("tau_f", tau_f)
    if tau_f < 0:
        raise InputError("tau_f", "must be >= 0", tau_f)
    return Ts, p, m, R, tau_f


@dataclass(frozen=True)
class GpcPid:
    """Result of the GPC-based PID design for one discrete model.

    ``K`` = ``D F^h`` = ``[K1, K2, K3]``; ``Kp, Ki, Kd`` the discrete gains (eq. 24) acting on
    ``e(k)``, ``sum_{j<k} e(j)`` and ``e(k) - e(k-1)``; ``post`` the coefficient of the optional
    post-filter ``u(k) = u~(k) - post u(k-1)`` (0 unless ``numerator="filter"``).
    """

    D: np.ndarray
    K: np.ndarray
    Kp: float
    Ki: float
    Kd: float
    Ts: float
    tau_f: float
    post: float
    b1_design: float

    @property
    def gains(self) -> PidGains:
        """Continuous parallel gains ``kp = Kp``, ``ki = Ki/Ts``, ``kd = Kd Ts``."""
        return discrete_to_continuous(self.Kp, self.Ki, self.Kd, self.Ts, self.tau_f)


def gpc_pid(b1: float, b2: float, a1: float, a2: float, h: int, *, Ts: float, p: int, m: int,
            Q: object = None, R: float = 1.0, numerator: str = "lump", tail: str = "hold",
            tau_f: float = DEFAULT_TAU_F) -> GpcPid:
    """GPC-based PID gains for ``(b1 z + b2)/(z^2 + a1 z + a2) z^{-h}``.

    Parameters
    ----------
    b1, b2, a1, a2 : float
        Discrete model coefficients (eq. 16).
    h : int
        Dead time in samples (>= 0).
    Ts : float
        Sample time [s].
    p, m : int
        Prediction and control horizons, ``1 <= m <= p``.
    Q : scalar, length-3 vector or 3x3 matrix, optional
        State weight on ``[e(k-1), e(k), theta(k)]`` (positive semidefinite, not all zero).
        Default ``diag(0, 1, 0.01)``.
    R : float
        Move weight (> 0).
    numerator, tail, tau_f
        See the module docstring.

    Examples
    --------
    >>> import numpy as np
    >>> g = gpc_pid(2e-4, 1.9e-4, -1.999, 0.999, 2, Ts=0.01, p=30, m=6, R=1.0)
    >>> bool(g.Kp > 0 and g.Ki > 0)
    True
    """
    for name, v in (("b1", b1), ("b2", b2), ("a1", a1), ("a2", a2)):
        check_finite(name, v)
    Ts, p, m, R, tau_f = check_gpc_settings(Ts=Ts, p=p, m=m, R=R, numerator=numerator,
                                            tail=tail, tau_f=tau_f)
    h = check_int_range("h", h, 0, 100000)
    Qm = check_psd("Q", np.diag([0.0, 1.0, 0.01]) if Q is None else Q, 3)
    if not np.any(Qm):
        raise InputError("Q", "must not be all zero")
    if numerator == "lump":
        bd, post = b1 + b2, 0.0
    else:
        if b1 == 0:
            raise InputError("b1", "must be non-zero for numerator='filter' (use 'lump')", b1)
        bd, post = b1, b2 / b1
    if bd == 0:
        raise InputError("b1+b2", "discrete model has zero gain; cannot design", bd)
    D = gpc_gain(a1, a2, bd, p, m, Qm, R, tail)
    F = np.array([[0.0, 1.0, 0.0], [-a2, -a1, 0.0], [0.0, 1.0, 1.0]])
    K = D @ np.linalg.matrix_power(F, h)
    K1, K2, K3 = (float(x) for x in K)
    return GpcPid(D=D, K=K, Kp=-(K1 + K2), Ki=-K3, Kd=K1, Ts=Ts, tau_f=float(tau_f),
                  post=post, b1_design=bd)
