"""Exact ZOH discretisation of a batch of roll plants, packed for the simulator kernels."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpcpid.errors import InputError, check_positive
from gpcpid.lti.zoh import split_delay
from gpcpid.plant.roll import RollPlant
from gpcpid.sim.expm import expm_stack
from gpcpid.sim.layout import IX_MEAS, IX_ROLL, NX, NZ, PATTERN

__all__ = ["discretize_matrices", "discretize_plants"]


def discretize_plants(plants: Sequence[RollPlant], Ts: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of many plants at once, packed for the kernel.

    Returns ``W`` (``(n, NZ, NX)``, see :mod:`gpcpid.sim.layout`) and the integer delays ``d``
    (``(n, 2)``, fin and thruster). The equations are those of
    :func:`gpcpid.lti.zoh.zoh_input_delays` (``Phi = e^{AT}``; per delayed input
    ``L = dT + eps``: ``Gamma0 = int_0^{T-eps} e^{As} ds B``,
    ``Gamma1 = e^{A(T-eps)} int_0^{eps} e^{As} ds B``), evaluated for the whole batch at once
    by :func:`gpcpid.sim.expm.expm_batch` (one ``11 x 11`` block exponential per plant, plus two
    per input with a fractional delay; the Al-Mohy-Higham scaling-and-squaring Padé algorithm
    of ``scipy.linalg.expm``, compiled and parallel: the per-plant function costs ~0.7 ms and
    scipy's OpenBLAS threads crawl on tiny matrices when the machine is busy). Agreement with
    ``zoh_input_delays`` (to ~1e-14) is a test. Each plant's result depends on that plant
    only, so it is the same whatever the batch.
    """
    Ts = check_positive("Ts", Ts)
    plants = list(plants)
    uniq: dict[RollPlant, int] = {}
    inv = np.empty(len(plants), dtype=np.int64)
    for i, p in enumerate(plants):
        inv[i] = uniq.setdefault(p, len(uniq))
    up = list(uniq)
    nu = len(up)
    A = np.empty((nu, NX, NX))
    B = np.empty((nu, NX, 3))
    dint = np.empty((nu, 2), dtype=np.int64)
    eps = np.empty((nu, 2))
    splits: dict[float, tuple[int, float]] = {}
    for j, p in enumerate(up):
        a, b, c, _ = p.state_space()
        if (a.shape != (NX, NX) or c[0, IX_MEAS] != 1.0
                or c[1, IX_ROLL] != 1.0):
            raise InputError("plant", "simulator needs the 8-state RollPlant.state_space layout")
        A[j], B[j] = a, b
        dl = p.input_delays
        if dl[2] != 0.0:
            raise InputError("plant", "the disturbance moment cannot have a delay", dl[2])
        for ch in range(2):
            sp = splits.get(dl[ch])
            if sp is None:
                sp = splits[dl[ch]] = split_delay(dl[ch], Ts)
            dint[j, ch], eps[j, ch] = sp

    W = discretize_matrices(A, B, eps, Ts)
    return W[inv], dint[inv]


def _block_expm(Am: np.ndarray, Bm: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A t}, int_0^t e^{A s} ds B)`` per matrix of the stacks, one block exponential."""
    n, m = Am.shape[1], Bm.shape[2]
    M = np.zeros((Am.shape[0], n + m, n + m))
    M[:, :n, :n] = Am
    M[:, :n, n:] = Bm
    Mt = M * t[:, None, None]
    E = expm_stack(Mt)
    return E[:, :n, :n], E[:, :n, n:]


def discretize_matrices(A: np.ndarray, B: np.ndarray, eps: np.ndarray, Ts: float
                        ) -> np.ndarray:
    """The packed ``W`` (``(n, NZ, NX)``) of a stack of continuous models in the layout of
    ``RollPlant.state_space`` (``A`` ``(n, NX, NX)``, ``B`` ``(n, NX, 3)``) whose fin and
    thruster inputs have the fractional delays ``eps`` (``(n, 2)``, the ``eps`` of
    :func:`gpcpid.lti.zoh.split_delay`; the disturbance moment has none): the arithmetic of
    :func:`discretize_plants` (which calls it on its distinct plants), so that a plant gives
    the same ``W`` bit for bit through either."""
    nu = A.shape[0]
    Phi, Gfull = _block_expm(A, B, np.full(nu, Ts))
    G0 = Gfull.copy()
    G1 = np.zeros_like(G0)
    for ch in range(2):
        frac = np.nonzero(eps[:, ch] > 0)[0]
        if frac.size:
            Bi = B[frac][:, :, ch:ch + 1]
            e = eps[frac, ch]
            Ptm, g0 = _block_expm(A[frac], Bi, Ts - e)
            _, ge = _block_expm(A[frac], Bi, e)
            G0[frac, :, ch] = g0[:, :, 0]
            G1[frac, :, ch] = (Ptm @ ge)[:, :, 0]
    W = np.empty((nu, NZ, NX))
    W[:, :NX, :] = np.transpose(Phi, (0, 2, 1))
    W[:, NX + 0] = G0[:, :, 0]
    W[:, NX + 1] = G1[:, :, 0]
    W[:, NX + 2] = G0[:, :, 1]
    W[:, NX + 3] = G1[:, :, 1]
    W[:, NX + 4] = G0[:, :, 2]
    off = W[:, ~PATTERN]
    scale = np.max(np.abs(W), axis=(1, 2))
    if np.any(np.abs(off) > 1e-14 * scale[:, None]):  # pragma: no cover - structural
        raise RuntimeError("discretised plant lost its block structure")
    W[:, ~PATTERN] = 0.0
    return W
