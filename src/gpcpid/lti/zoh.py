"""Exact zero-order-hold discretisation with transport delays (no Padé, no ODE solver).

For ``x' = A x + B u(t - L)`` with ``u`` held constant over ``[kT, (k+1)T)`` write
``L = d T + eps`` with ``d = floor(L/T)`` and ``0 <= eps < T``. Over one interval the
delayed input equals ``u[k-d-1]`` on ``[kT, kT+eps)`` and ``u[k-d]`` afterwards, so

    x[k+1] = Phi x[k] + Gamma0 u[k-d] + Gamma1 u[k-d-1]
    Phi    = e^{A T}
    Gamma0 = ∫_0^{T-eps} e^{A s} ds B
    Gamma1 = e^{A (T-eps)} ∫_0^{eps} e^{A s} ds B

(Åström & Wittenmark, *Computer-Controlled Systems*, sec. 2.3). This is exact at the
samples for any delay, integer multiple of T or not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm

from gpcpid.errors import InputError, check_nonneg, check_positive

__all__ = ["delayed_ss", "delayed_ss_matrices", "delayed_ss_mimo", "split_delay", "zoh",
           "zoh_input_delays"]


def zoh(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A t}, ∫_0^t e^{A s} ds B)`` from one block matrix exponential."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * t)
    return E[:n, :n], E[:n, n:]


def split_delay(L: float, T: float) -> tuple[int, float]:
    """``L = d T + eps`` with integer ``d >= 0`` and ``0 <= eps < T`` (robust to round-off)."""
    L = check_nonneg("delay", L)
    T = check_positive("Ts", T)
    q = L / T
    d = math.floor(q + 1e-9)
    eps = L - d * T
    if abs(eps) < 1e-12 * max(1.0, T):
        eps = 0.0
    eps = min(max(eps, 0.0), T)
    if eps >= T:
        d, eps = d + 1, 0.0
    return d, eps


def zoh_input_delays(A: np.ndarray, B: np.ndarray, T: float, delays: Sequence[float]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``x' = A x + sum_i B[:, i] u_i(t - L_i)``.

    Returns ``Phi, Gamma0, Gamma1, d`` with ``x[k+1] = Phi x[k] + sum_i Gamma0[:, i] u_i[k-d_i]
    + Gamma1[:, i] u_i[k-d_i-1]``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    if len(delays) != B.shape[1]:
        raise InputError("delays", f"must have one entry per input ({B.shape[1]})", len(delays))
    T = check_positive("Ts", T)
    Phi, _ = zoh(A, B, T)
    n, m = B.shape
    G0 = np.zeros((n, m))
    G1 = np.zeros((n, m))
    d = np.zeros(m, dtype=np.int64)
    for i, L in enumerate(delays):
        di, eps = split_delay(L, T)
        d[i] = di
        _, g0 = zoh(A, B[:, i:i + 1], T - eps)
        G0[:, i] = g0[:, 0]
        if eps > 0:
            _, ge = zoh(A, B[:, i:i + 1], eps)
            Ptm, _ = zoh(A, B[:, i:i + 1], T - eps)
            G1[:, i] = (Ptm @ ge)[:, 0]
    return Phi, G0, G1, d


def delayed_ss(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float,
               delay: float):
    """Exact discrete state space (python-control, ``dt = T``) of a SISO continuous system
    ``(A, B, C, D)`` with input delay ``delay`` under ZOH.

    The delayed inputs are extra states (a shift register), so the result is an ordinary
    LTI discrete system whose frequency response, poles and margins are exact. Its matrices
    are those of :func:`delayed_ss_matrices`.
    """
    import control

    return control.ss(*delayed_ss_matrices(A, B, C, D, T, delay), T)


def delayed_ss_matrices(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float,
                        delay: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad, Bd, Cd, Dd)`` of :func:`delayed_ss` as arrays (no python-control object): the
    exact ZOH discretisation of the SISO ``(A, B, C, D)`` with input delay ``delay``, the
    delayed inputs as a shift register."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, 1)
    C = np.asarray(C, dtype=float).reshape(1, n)
    Dm = float(np.asarray(D, dtype=float).reshape(-1)[0]) if np.size(D) else 0.0
    Phi, G0, G1, dd = zoh_input_delays(A, B, T, [delay])
    d = int(dd[0])
    eps_nonzero = bool(np.any(G1 != 0))
    nb = d + (1 if eps_nonzero else 0)  # buffer: u[k-1] ... u[k-nb]
    N = n + nb
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, 1))
    Cd = np.zeros((1, N))
    Ad[:n, :n] = Phi
    # input term u[k-d]
    if d == 0:
        Bd[:n, 0] += G0[:, 0]
    else:
        Ad[:n, n + d - 1] += G0[:, 0]
    if eps_nonzero:
        Ad[:n, n + d] += G1[:, 0]
    if nb > 0:
        Bd[n, 0] = 1.0
        for j in range(1, nb):
            Ad[n + j, n + j - 1] = 1.0
    Cd[0, :n] = C[0]
    Dd = np.array([[0.0]])
    if Dm != 0.0:
        # feedthrough of the delayed input at the sample instant: u(kT - L) = u[k-ceil(L/T)]
        if d == 0 and not eps_nonzero:
            Dd[0, 0] = Dm
        else:
            j = d + (1 if eps_nonzero else 0)
            Cd[0, n + j - 1] += Dm
    return Ad, Bd, Cd, Dd


def delayed_ss_mimo(A: np.ndarray, B: np.ndarray, C: np.ndarray, T: float,
                    delays: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discrete ``(Ad, Bd, Cd)`` of ``x' = A x + sum_i B_i u_i(t - L_i)``, ``y = C x`` under
    ZOH, with one shift register per delayed input (strictly proper: no feedthrough)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    Phi, G0, G1, dd = zoh_input_delays(A, B, T, delays)
    m = B.shape[1]
    nbs = [int(dd[i]) + (1 if np.any(G1[:, i] != 0) else 0) for i in range(m)]
    N = n + sum(nbs)
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, m))
    Ad[:n, :n] = Phi
    off = n
    for i in range(m):
        d, nb = int(dd[i]), nbs[i]
        if d == 0:
            Bd[:n, i] += G0[:, i]
        else:
            Ad[:n, off + d - 1] += G0[:, i]
        if nb > d:
            Ad[:n, off + d] += G1[:, i]
        if nb > 0:
            Bd[off, i] = 1.0
            for j in range(1, nb):
                Ad[off + j, off + j - 1] = 1.0
        off += nb
    Cd = np.zeros((C.shape[0], N))
    Cd[:, :n] = C
    return Ad, Bd, Cd
