"""Matrix exponentials of stacks of small matrices for the batched discretisation.

scipy's expm goes through OpenBLAS, whose threads make a batch of tiny matrices crawl on a
busy machine (seconds per thousand); these are the same algorithm in plain compiled loops.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["SERIAL_STACK", "expm_batch", "expm_serial", "expm_stack"]


_PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                    1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                    33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0])
_THETA13 = 5.371920351148152


@nb.njit(cache=True, error_model="numpy")
def _matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        for k in range(n):
            a = A[i, k]
            if a != 0.0:
                for j in range(n):
                    out[i, j] += a * B[k, j]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _copy(A: np.ndarray, out: np.ndarray) -> None:
    n = A.shape[0]
    for i in range(n):
        for j in range(A.shape[1]):
            out[i, j] = A[i, j]


@nb.njit(cache=True, error_model="numpy")
def _norm1(A: np.ndarray) -> float:
    n = A.shape[0]
    norm = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(A[i, j])
        norm = max(norm, c)
    return norm


@nb.njit(cache=True, error_model="numpy", inline="always")
def _solve(P: np.ndarray, R: np.ndarray) -> None:
    """``R <- P^-1 R`` in place (``P`` overwritten): Gaussian elimination with partial
    pivoting, then back substitution."""
    n = P.shape[0]
    for c in range(n):
        piv = c
        big = abs(P[c, c])
        for r in range(c + 1, n):
            if abs(P[r, c]) > big:
                big = abs(P[r, c])
                piv = r
        if piv != c:
            for j in range(n):
                tmp = P[c, j]
                P[c, j] = P[piv, j]
                P[piv, j] = tmp
                tmp = R[c, j]
                R[c, j] = R[piv, j]
                R[piv, j] = tmp
        inv = 1.0 / P[c, c]
        for r in range(c + 1, n):
            f = P[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    P[r, j] -= f * P[c, j]
                for j in range(n):
                    R[r, j] -= f * R[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / P[c, c]
        for j in range(n):
            acc = R[c, j]
            for k in range(c + 1, n):
                acc -= P[c, k] * R[k, j]
            R[c, j] = acc * inv


@nb.njit(cache=True, error_model="numpy")
def _expm1(M: np.ndarray, out: np.ndarray) -> None:
    """``out = e^M`` for one small dense matrix: scaling and squaring with the degree-13 Padé
    approximant and the scaling choice of Al-Mohy & Higham (2009, Alg. 5.1: ``s`` from
    ``||A^k||^(1/k)``, which avoids the over-scaling a plain 1-norm gives this very non-normal
    plant, plus the backward-error correction ``ell``) -- the algorithm of scipy.linalg.expm,
    in plain loops without BLAS."""
    n = M.shape[0]
    s = 0
    have_powers = False
    X2 = np.empty((n, n))
    X4 = np.empty((n, n))
    X6 = np.empty((n, n))
    if _norm1(M) > _THETA13:
        have_powers = True
        X8 = np.empty((n, n))
        X10 = np.empty((n, n))
        _matmul(M, M, X2)
        _matmul(X2, X2, X4)
        _matmul(X4, X2, X6)
        _matmul(X4, X4, X8)
        _matmul(X8, X2, X10)
        d6 = _norm1(X6) ** (1.0 / 6.0)
        d8 = _norm1(X8) ** (1.0 / 8.0)
        d10 = _norm1(X10) ** (1.0 / 10.0)
        eta = min(max(d6, d8), max(d8, d10))
        if eta > _THETA13:
            s = math.ceil(math.log2(eta / _THETA13))
        # ell(2^-s M, 13): extra scaling if the Padé backward error bound needs it
        c = 0.5 ** s
        Aa = np.empty((n, n))
        P = np.empty((n, n))
        Q = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                Aa[i, j] = abs(M[i, j]) * c
                P[i, j] = Aa[i, j]
                Q[i, j] = Aa[i, j]
        T = np.empty((n, n))
        e = 1
        while e * 2 <= 27:
            _matmul(Q, Q, T)
            _copy(T, Q)
            e *= 2
            if e == 2 or e == 8 or e == 16:
                _matmul(P, Q, T)
                _copy(T, P)
        # P = |A|^(1 + 2 + 8 + 16) = |A|^27
        na = _norm1(Aa)
        if na > 0.0:
            alpha = 8.829961602018678e-36 * _norm1(P) / na
            if alpha > 0.0:
                extra = math.ceil(math.log2(alpha / 1.1102230246251565e-16) / 26.0)
                if extra > 0:
                    s += extra
    scale = 0.5 ** s
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = M[i, j] * scale
    A2 = np.empty((n, n))
    A4 = np.empty((n, n))
    A6 = np.empty((n, n))
    if have_powers:  # scaling by a power of two commutes exactly with the products
        sc2 = scale ** 2
        sc4 = scale ** 4
        sc6 = scale ** 6
        for i in range(n):
            for j in range(n):
                A2[i, j] = X2[i, j] * sc2
                A4[i, j] = X4[i, j] * sc4
                A6[i, j] = X6[i, j] * sc6
    else:
        _matmul(A, A, A2)
        _matmul(A2, A2, A4)
        _matmul(A4, A2, A6)
    # (element loops, not array expressions: the same operations per element, in the same
    # order, without the broadcasting machinery that doubles the compile on a cold start)
    b = _PADE13
    T1 = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            T1[i, j] = b[13] * A6[i, j] + b[11] * A4[i, j] + b[9] * A2[i, j]
    T2 = np.empty((n, n))
    _matmul(A6, T1, T2)
    for i in range(n):
        for j in range(n):
            T2[i, j] = T2[i, j] + (b[7] * A6[i, j] + b[5] * A4[i, j] + b[3] * A2[i, j])
    for i in range(n):
        T2[i, i] += b[1]
    U = np.empty((n, n))
    _matmul(A, T2, U)
    for i in range(n):
        for j in range(n):
            T1[i, j] = b[12] * A6[i, j] + b[10] * A4[i, j] + b[8] * A2[i, j]
    V = np.empty((n, n))
    _matmul(A6, T1, V)
    for i in range(n):
        for j in range(n):
            V[i, j] = V[i, j] + (b[6] * A6[i, j] + b[4] * A4[i, j] + b[2] * A2[i, j])
    for i in range(n):
        V[i, i] += b[0]
    # solve (V - U) R = (V + U) by Gaussian elimination with partial pivoting
    P = np.empty((n, n))
    R = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            P[i, j] = V[i, j] - U[i, j]
            R[i, j] = V[i, j] + U[i, j]
    _solve(P, R)
    for _ in range(s):
        _matmul(R, R, T2)
        _copy(T2, R)
    _copy(R, out)


@nb.njit(cache=True, error_model="numpy")
def expm_serial(M: np.ndarray) -> np.ndarray:
    """:func:`expm_batch` on the calling thread (small stacks)."""
    out = np.empty_like(M)
    for i in range(M.shape[0]):
        _expm1(M[i], out[i])
    return out


@nb.njit(parallel=True, cache=True, error_model="numpy")
def expm_batch(M: np.ndarray) -> np.ndarray:
    """``e^{M[i]}`` for a stack ``(n, m, m)`` of small matrices (``prange``; each result
    depends on its own matrix only)."""
    out = np.empty_like(M)
    for i in nb.prange(M.shape[0]):
        _expm1(M[i], out[i])
    return out


SERIAL_STACK = 100_000
"""Stacks under this many matrices go to :func:`expm_serial` (the same numbers, bit for bit).
An ``11 x 11`` exponential costs ~13 us compiled (13 ms per 1000 serial, 7 ms on two
threads), while compiling the parallel :func:`expm_batch` costs 8 s of CPU on a cold numba
cache: below ~1e5 matrices (1.3 s of work) the threads are not worth their first compile
(``gpcpid compare``'s 1000 perturbed plants paid it; docs/performance.md, "First run")."""


def expm_stack(M: np.ndarray) -> np.ndarray:
    """:func:`expm_serial` for small stacks (under :data:`SERIAL_STACK`), :func:`expm_batch`
    otherwise."""
    return expm_serial(M) if M.shape[0] < SERIAL_STACK else expm_batch(M)
