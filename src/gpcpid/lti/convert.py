"""Small SISO LTI helpers in numpy / scipy.linalg for the design path.

The design (:func:`gpcpid.design_autopilot`, the campaign) works on coefficient arrays and
matrices; these helpers give it the few conversions it needs without importing python-control
(which pulls in ``scipy.signal``, ``scipy.stats`` and ``matplotlib.pyplot``, about a second of
start-up). They follow python-control's own algorithms (``control.ss`` of a transfer function
is ``scipy.signal.tf2ss``; ``control.c2d(..., "zoh")`` is ``scipy.signal.cont2discrete``: the
controllable canonical form, one block matrix exponential, ``ss2tf`` by characteristic
polynomials), so the numbers are the same to rounding; ``tests/test_no_control_import.py``
checks them against python-control.

Polynomials are coefficient arrays in descending powers of ``s`` (or ``z``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpcpid.errors import InputError
from gpcpid.lti.zoh import zoh

__all__ = ["c2d_zoh", "series", "ss2tf", "tf2ss"]

#: numerator coefficients at most this large (after normalisation) count as leading zeros
#: (``scipy.signal.normalize``'s rule)
_LEADING_ZERO = 1e-14


def _normalize(num: Sequence[float] | np.ndarray, den: Sequence[float] | np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``num/den`` with ``den`` monic, leading zeros of both trimmed (one coefficient kept)."""
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    num = np.atleast_1d(np.asarray(num, dtype=float))
    if den.size == 0:
        raise InputError("tf", "denominator is zero")
    if num.ndim != 1 or den.ndim != 1:
        raise InputError("tf", "num and den must be 1-D coefficient sequences (SISO)")
    num, den = num / den[0], den / den[0]
    k = 0
    while k < num.size - 1 and abs(num[k]) <= _LEADING_ZERO:
        k += 1
    return num[k:], den


def tf2ss(num: Sequence[float] | np.ndarray, den: Sequence[float] | np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical realisation ``(A, B, C, D)`` of a proper SISO ``num/den``.

    The realisation of ``control.ss(control.tf(num, den))`` (``scipy.signal.tf2ss``):
    ``A`` has ``-den[1:]`` (monic ``den``) in its first row and ones on the subdiagonal,
    ``B = e_1``, ``C = num[1:] - num[0] den[1:]``, ``D = num[0]`` (``num`` padded to the length
    of ``den``). A static gain has no states: ``A`` is ``(0, 0)``, ``B`` ``(0, 1)``, ``C``
    ``(1, 0)``.

    Parameters
    ----------
    num, den : array_like
        Coefficients, descending powers; ``len(num) <= len(den)`` after trimming leading
        zeros.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        Shapes ``(n, n)``, ``(n, 1)``, ``(1, n)``, ``(1, 1)`` with ``n = len(den) - 1``.

    Raises
    ------
    InputError
        For an improper transfer function or a zero denominator.

    Examples
    --------
    >>> A, B, C, D = tf2ss([2.0], [1.0, 3.0, 2.0])
    >>> A.tolist(), B.ravel().tolist(), C.tolist(), D.tolist()
    ([[-3.0, -2.0], [1.0, 0.0]], [1.0, 0.0], [[0.0, 2.0]], [[0.0]])
    """
    num, den = _normalize(num, den)
    if num.size > den.size:
        raise InputError("tf", "improper transfer function; only proper ones are allowed")
    n = den.size - 1
    num = np.concatenate([np.zeros(den.size - num.size), num])
    D = np.array([[num[0]]])
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    C = (num[1:] - num[0] * den[1:]).reshape(1, n)
    return A, B, C, D


def ss2tf(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of a SISO ``(A, B, C, D)``: ``den = det(sI - A)``,
    ``num = det(sI - A + B C) + (D - 1) den`` (``scipy.signal.ss2tf``'s formula), both of
    length ``n + 1``; ``den`` is monic.

    Examples
    --------
    >>> num, den = ss2tf(*tf2ss([2.0], [1.0, 3.0, 2.0]))
    >>> np.round(num, 12).tolist(), den.tolist()
    ([0.0, 0.0, 2.0], [1.0, 3.0, 2.0])
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0] if A.size else 0
    d = float(np.asarray(D, dtype=float).reshape(-1)[0])
    if n == 0:
        return np.array([d]), np.array([1.0])
    B = np.asarray(B, dtype=float).reshape(n, 1)
    C = np.asarray(C, dtype=float).reshape(1, n)
    den = np.real(np.poly(A))
    num = np.real(np.poly(A - B @ C)) + (d - 1.0) * den
    return num, den


def c2d_zoh(num: Sequence[float] | np.ndarray, den: Sequence[float] | np.ndarray, Ts: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of a proper SISO ``num/den`` at sample time ``Ts``.

    The result of ``control.c2d(control.tf(num, den), Ts, "zoh")`` (``scipy.signal``'s
    ``cont2discrete``): :func:`tf2ss`, ``(e^{A Ts}, int_0^Ts e^{A s} ds B)`` from one block
    matrix exponential (:func:`gpcpid.lti.zoh.zoh`), then :func:`ss2tf`. Returns
    ``(num_d, den_d)`` in descending powers of ``z``, both of length ``len(den)`` (a strictly
    proper ``num/den`` gives ``num_d[0] = 0``), ``den_d`` monic.

    Examples
    --------
    >>> num, den = c2d_zoh([1.0], [1.0, 1.0], 0.1)   # (1 - e^-0.1) / (z - e^-0.1)
    >>> round(float(num[1]), 12), round(float(den[1]), 12)
    (0.095162581964, -0.904837418036)
    """
    A, B, C, D = tf2ss(num, den)
    if A.shape[0] == 0:
        return ss2tf(A, B, C, D)
    Phi, Gam = zoh(A, B, Ts)
    return ss2tf(Phi, Gam, C, D)


def series(*tfs: tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]
           ) -> tuple[np.ndarray, np.ndarray]:
    """Product ``prod_i num_i / prod_i den_i`` of SISO transfer functions given as
    ``(num, den)`` pairs, multiplied left to right (as python-control's ``G1 * G2 * ...``).

    Examples
    --------
    >>> num, den = series(([2.0], [1.0, 1.0]), ([3.0], [1.0, 0.0]))
    >>> num.tolist(), den.tolist()
    ([6.0], [1.0, 1.0, 0.0])
    """
    if not tfs:
        return np.array([1.0]), np.array([1.0])
    num = np.atleast_1d(np.asarray(tfs[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tfs[0][1], dtype=float))
    for n, d in tfs[1:]:
        num = np.polymul(num, np.atleast_1d(np.asarray(n, dtype=float)))
        den = np.polymul(den, np.atleast_1d(np.asarray(d, dtype=float)))
    return num, den
