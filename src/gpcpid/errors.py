"""Input validation shared by every entry point.

Every check raises :class:`InputError` with a one-line message that names the
field and says what is allowed, e.g. ``"Ts: must be a finite number > 0 (got -1)"``.
The CLI turns it into that line on stderr and exit code 2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "InputError",
    "check_finite",
    "check_int_range",
    "check_nonneg",
    "check_positive",
    "check_psd",
    "strict_int",
]


class InputError(ValueError):
    """Bad user input. ``str(err)`` is one line: ``"<field>: <what is allowed> (got <value>)"``."""

    def __init__(self, field: str, allowed: str, got: Any = None) -> None:
        self.field = field
        self.allowed = allowed
        self.got = got
        msg = f"{field}: {allowed}"
        if got is not None:
            try:
                shown = repr(got)
            except ValueError:  # an int past Python's digit limit cannot be printed
                shown = (f"an integer of about {int(got.bit_length() * 0.30103) + 1} digits"
                         if isinstance(got, int) else "a value holding a huge integer")
            if len(shown) > 200:  # a hostile 1 MB value stays a readable one-line message
                shown = f"{shown[:120]}... ({len(shown)} characters)"
            msg += f" (got {shown})"
        super().__init__(msg)


def check_finite(field: str, value: Any) -> float:
    """Return ``value`` as float, or raise if it is not a finite real number (strict: a
    boolean or a string such as ``"0.5"`` is not a number)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise InputError(field, "must be a finite number", value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(field, "must be a finite number", value) from None
    if not math.isfinite(x):
        raise InputError(field, "must be a finite number", value)
    return x


def check_positive(field: str, value: Any) -> float:
    """Finite and strictly positive."""
    x = check_finite(field, value)
    if x <= 0:
        raise InputError(field, "must be a finite number > 0", value)
    return x


def check_nonneg(field: str, value: Any) -> float:
    """Finite and >= 0."""
    x = check_finite(field, value)
    if x < 0:
        raise InputError(field, "must be a finite number >= 0", value)
    return x


def check_int_range(field: str, value: Any, lo: int, hi: int) -> int:
    """An integer in ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InputError(field, f"must be an integer in [{lo}, {hi}]", value)
    v = int(value)
    if not lo <= v <= hi:
        raise InputError(field, f"must be an integer in [{lo}, {hi}]", value)
    return v


def strict_int(field: str, value: Any, lo: int, hi: int) -> int:
    """An integer (``int`` or numpy integer; not a bool, not a float such as ``30.0``) in
    ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(field, f"must be an integer in [{lo}, {hi}] (not a "
                         f"{type(value).__name__})", value)
    return check_int_range(field, value, lo, hi)


def check_psd(field: str, M: Any, n: int, *, definite: bool = False) -> np.ndarray:
    """A symmetric ``n x n`` positive semidefinite (or definite) matrix.

    A scalar is taken as ``scalar * I`` and a vector of length ``n`` as ``diag(vector)``.
    """
    kind = "definite" if definite else "semidefinite"
    try:
        A = np.asarray(M, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, f"must be a symmetric positive {kind} matrix") from None
    if A.ndim == 0:
        A = float(A) * np.eye(n)
    elif A.ndim == 1 and A.shape[0] == n:
        A = np.diag(A)
    if A.shape != (n, n):
        raise InputError(field, f"must be a scalar, a length-{n} vector or an {n}x{n} matrix",
                         list(np.shape(M)))
    if not np.all(np.isfinite(A)):
        raise InputError(field, "must contain finite numbers only")
    if not np.allclose(A, A.T, rtol=1e-10, atol=1e-12):
        raise InputError(field, "must be symmetric")
    w = np.linalg.eigvalsh(A)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(w))))
    if (definite and w.min() <= tol) or (not definite and w.min() < -tol):
        raise InputError(field, f"must be positive {kind} (smallest eigenvalue {w.min():.3g})")
    return A
