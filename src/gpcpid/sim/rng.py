"""Random numbers of the simulator: a counter-free splitmix64 stream per run and Doornik's
ziggurat (ZIGNOR, 128 layers) for the standard normal.

Draw ``j`` of a run is ``mix64(seed + j * golden)``, so a run's numbers depend on its seed
only (bit-identical for any chunking or threading); :func:`seed_to_state` maps a user seed
to the kernel seed.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["NBLOCK", "fill_normals", "normal_samples", "seed_to_state", "zig",
           "ziggurat_tables"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_MASK7 = np.uint64(0x7F)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53

_ZIG_C = 128
_ZIG_R = 3.442619855899
_ZIG_V = 9.91256303526217e-3


def ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    """Layer abscissae ``x`` (length 129) and ratios ``x[i+1]/x[i]`` (length 128) of the
    128-layer ziggurat for the standard normal (Doornik 2005, "An improved ziggurat method
    to generate normal random samples")."""
    f = math.exp(-0.5 * _ZIG_R * _ZIG_R)
    x = np.zeros(_ZIG_C + 1)
    x[0] = _ZIG_V / f
    x[1] = _ZIG_R
    for i in range(2, _ZIG_C):
        x[i] = math.sqrt(-2.0 * math.log(_ZIG_V / x[i - 1] + math.exp(-0.5 * x[i - 1] ** 2)))
    x[_ZIG_C] = 0.0
    r = x[1:] / x[:-1]
    return x, r


@nb.njit(cache=True, inline="always")
def _mix64(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def _uniform(z: np.uint64) -> float:
    """Uniform on ``(0, 1]`` from one 64-bit output (never 0, safe for ``log``)."""
    return (float(_mix64(z) >> _S11) + 1.0) * _INV53


@nb.njit(cache=True)
def _normal_tail(st: np.uint64, negative: bool) -> tuple[float, np.uint64]:
    while True:
        st += _GOLDEN
        x = math.log(_uniform(st)) / _ZIG_R
        st += _GOLDEN
        y = math.log(_uniform(st))
        if -2.0 * y >= x * x:
            break
    return (x - _ZIG_R if negative else _ZIG_R - x), st


@nb.njit(cache=True)
def _normal_slow(st: np.uint64, i: np.int64, u: float, zx: np.ndarray, zr: np.ndarray
                 ) -> tuple[float, np.uint64]:
    """The ziggurat's rare branches (tail / wedge rejection, ~3 % of draws) and its retries,
    entered after the first 64-bit draw ``(i, u)`` missed the rectangle."""
    while True:
        if i == 0:
            return _normal_tail(st, u < 0.0)
        x = u * zx[i]
        f0 = math.exp(-0.5 * (zx[i] * zx[i] - x * x))
        f1 = math.exp(-0.5 * (zx[i + 1] * zx[i + 1] - x * x))
        st += _GOLDEN
        if f1 + _uniform(st) * (f0 - f1) < 1.0:
            return x, st
        st += _GOLDEN
        b = _mix64(st)
        i = np.int64(b & _MASK7)
        u = 2.0 * (float(b >> _S11) * _INV53) - 1.0
        if abs(u) < zr[i]:
            return u * zx[i], st


NBLOCK = 256  # normals drawn per refill of a run's noise block


@nb.njit(cache=True, error_model="numpy")
def fill_normals(st: np.uint64, out: np.ndarray, zx: np.ndarray, zr: np.ndarray) -> np.uint64:
    """Fill ``out`` with the next standard normals of the stream and return the advanced
    state. The state is a splitmix64 counter: draw ``j`` is ``mix64(seed + j * golden)``;
    the ziggurat's rectangle test (~97 % of draws) is inline, the rest in
    :func:`_normal_slow`."""
    for k in range(out.shape[0]):
        st += _GOLDEN
        b = _mix64(st)
        zi = np.int64(b & _MASK7)
        zu = 2.0 * (float(b >> _S11) * _INV53) - 1.0
        if abs(zu) < zr[zi]:
            out[k] = zu * zx[zi]
        else:
            out[k], st = _normal_slow(st, zi, zu, zx, zr)
    return st


def normal_samples(seed: int | np.uint64, n: int) -> np.ndarray:
    """The first ``n`` standard-normal numbers of the stream a run with kernel seed ``seed``
    uses for its measurement noise (``y_m[k] = x_6[k] + sigma * normal_samples(seed)[k]``)."""
    zx, zr = ziggurat_tables()
    out = np.empty(int(n))
    fill_normals(np.uint64(seed), out, zx, zr)
    return out


def seed_to_state(seed: int) -> np.uint64:
    """Kernel seed of a run from its user seed: first 64-bit word of ``SeedSequence(seed)``."""
    return np.random.SeedSequence(int(seed)).generate_state(1, dtype=np.uint64)[0]


_ZIG: tuple[np.ndarray, np.ndarray] | None = None


def zig() -> tuple[np.ndarray, np.ndarray]:
    """:func:`ziggurat_tables`, computed once per process."""
    global _ZIG
    if _ZIG is None:
        _ZIG = ziggurat_tables()
    return _ZIG
