"""The campaign's per-run random words, compiled: ``numpy.random.SeedSequence([seed, i])
.generate_state(3, numpy.uint64)`` for many consecutive runs ``i`` at once.

A run's three words (its noise seed and the two uniforms of its A1/A2 dispersion) come from its
own ``SeedSequence`` of the campaign seed and the run index, so they do not depend on the
chunk. Building a ``SeedSequence`` object per run cost ~7.5 us, 15 ms per 2048-run chunk; this
is numpy's algorithm (``numpy/random/bit_generator.pyx``: the entropy as 32-bit words, the
pool of 4 words mixed by ``hashmix``/``mix``, the state words hashed out of the pool in a
cycle, pairs of 32-bit words read as little-endian uint64) in a loop, bit for bit
(``tests/test_campaign.py`` checks it against ``SeedSequence`` on random seeds and run
indices, 64-bit seeds and indices above 2^32 included).
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["run_words"]

_M32 = np.uint64(0xFFFFFFFF)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_X = np.uint64(16)
_W = np.uint64(32)


def _int_words(n: int) -> np.ndarray:
    """``SeedSequence``'s 32-bit words of a non-negative int (least significant first; 0 is
    one word)."""
    n = int(n)
    if n < 0:
        raise ValueError("entropy must be non-negative")
    words = [0] if n == 0 else []
    while n > 0:
        words.append(n & 0xFFFFFFFF)
        n >>= 32
    return np.array(words, dtype=np.uint64)


@nb.njit(cache=True)
def _words(seed_words: np.ndarray, i0: np.uint64, n: int) -> np.ndarray:  # pragma: no cover
    out = np.empty((n, 3), dtype=np.uint64)
    ent = np.empty(seed_words.size + 2, dtype=np.uint64)
    pool = np.empty(4, dtype=np.uint64)
    state = np.empty(6, dtype=np.uint64)
    for j in range(n):
        i = i0 + np.uint64(j)
        ne = 0
        for w in seed_words:
            ent[ne] = w
            ne += 1
        if i == 0:
            ent[ne] = np.uint64(0)
            ne += 1
        while i > 0:
            ent[ne] = i & _M32
            ne += 1
            i = i >> _W
        hc = _INIT_A
        for k in range(4):  # the pool from the entropy (zeros beyond it)
            v = (ent[k] if k < ne else np.uint64(0)) ^ hc
            hc = (hc * _MULT_A) & _M32
            v = (v * hc) & _M32
            pool[k] = v ^ (v >> _X)
        for s in range(4):  # mix every pool word into every other
            for d in range(4):
                if s != d:
                    v = pool[s] ^ hc
                    hc = (hc * _MULT_A) & _M32
                    v = (v * hc) & _M32
                    v = v ^ (v >> _X)
                    r = ((_MIX_L * pool[d]) - (_MIX_R * v)) & _M32
                    pool[d] = r ^ (r >> _X)
        for s in range(4, ne):  # entropy beyond the pool's size
            for d in range(4):
                v = ent[s] ^ hc
                hc = (hc * _MULT_A) & _M32
                v = (v * hc) & _M32
                v = v ^ (v >> _X)
                r = ((_MIX_L * pool[d]) - (_MIX_R * v)) & _M32
                pool[d] = r ^ (r >> _X)
        hb = _INIT_B
        for k in range(6):  # generate_state: 6 words of 32 bits, cycling over the pool
            v = pool[k % 4] ^ hb
            hb = (hb * _MULT_B) & _M32
            v = (v * hb) & _M32
            state[k] = v ^ (v >> _X)
        for k in range(3):
            out[j, k] = state[2 * k] | (state[2 * k + 1] << _W)
    return out


def run_words(seed: int, i0: int, i1: int) -> np.ndarray:
    """``(i1 - i0, 3)`` uint64: row ``j`` is
    ``SeedSequence([seed, i0 + j]).generate_state(3, np.uint64)``."""
    n = int(i1) - int(i0)
    if n <= 0:
        return np.zeros((0, 3), dtype=np.uint64)
    if int(i0) < 0 or int(i1) > 2**64:
        raise ValueError("run indices must be in [0, 2**64)")
    return _words(_int_words(seed), np.uint64(int(i0)), n)
