"""Exact ZOH of the thruster input switched on a sub-grid of the control interval.

With the on/off valve the thruster's input ``v`` is piecewise constant on the modulator's grid
``h = Ts / N`` (``v[n]`` over ``[n h, (n+1) h)``) while the fin command and the disturbance
moment stay constant over the control interval. With the thruster's transport delay split on
the sub-grid, ``L = d_s h + eps`` (``0 <= eps < h``), one sub-step of the plant is
``x <- Phi_h x + Gamma0_h v[n - d_s] + Gamma1_h v[n - d_s - 1]`` (the formulas of
:mod:`gpcpid.lti.zoh` with ``T = h``), so over one control interval (sub-steps
``n = k N + j``, ``j = 0 .. N-1``)::

    x[k+1] = Phi x[k] + (fin and moment terms, as for the continuous valve)
             + sum_{m=0}^{N} G_m v[k N + m - d_s - 1]
    G_m = [m >= 1] e^{A (N-m) h} Gamma0_h + [m <= N-1] e^{A (N-1-m) h} Gamma1_h

exact at the control samples for any delay (each ``e^{A p h}`` is its own matrix
exponential, not a power). With ``N = 1``, ``G_0 = Gamma1`` and ``G_1 = Gamma0`` of the
control-rate discretisation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpcpid.errors import check_int_range, check_positive
from gpcpid.lti.zoh import split_delay
from gpcpid.sim.expm import expm_stack
from gpcpid.sim.layout import NX

__all__ = ["thruster_subgrid"]

_IN_THR = 1  # thruster input column of RollPlant.state_space's B


def thruster_subgrid(plants: Sequence, Ts: float, substeps: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Sub-grid coefficients of the thruster input for each plant.

    Returns ``G`` (``(n, N+1, NX)``, ``G[i, m]`` as in the module docstring) and the integer
    sub-grid delays ``d_s`` (``(n,)``). Each plant's result depends on that plant only.
    """
    Ts = check_positive("Ts", Ts)
    N = check_int_range("pwpf.substeps", substeps, 1, 1000)
    plants = list(plants)
    uniq: dict = {}
    inv = np.empty(len(plants), dtype=np.int64)
    for i, p in enumerate(plants):
        inv[i] = uniq.setdefault(p, len(uniq))
    up = list(uniq)
    nu, nx = len(up), NX
    h = Ts / N
    A = np.empty((nu, nx, nx))
    b = np.empty((nu, nx))
    ds = np.empty(nu, dtype=np.int64)
    eps = np.empty(nu)
    for j, p in enumerate(up):
        a_, B, _, _ = p.state_space()
        A[j], b[j] = a_, B[:, _IN_THR]
        ds[j], eps[j] = split_delay(p.input_delays[_IN_THR], h)

    def gamma(t: np.ndarray) -> np.ndarray:
        """``int_0^t e^{A s} ds b`` per plant (block exponential)."""
        M = np.zeros((nu, nx + 1, nx + 1))
        M[:, :nx, :nx] = A * t[:, None, None]
        M[:, :nx, nx] = b * t[:, None]
        return expm_stack(M)[:, :nx, nx]

    g0 = gamma(h - eps)  # Gamma0_h
    g1 = np.zeros((nu, nx))
    frac = eps > 0
    if np.any(frac):
        ge = gamma(np.where(frac, eps, 0.0))
        Ptm = expm_stack(A * (h - eps)[:, None, None])
        g1[frac] = np.einsum("iqr,ir->iq", Ptm[frac], ge[frac])
    # e^{A p h}, p = 0 .. N-1
    P = expm_stack((A[:, None] * (h * np.arange(N))[None, :, None, None]).reshape(nu * N, nx, nx)
              ).reshape(nu, N, nx, nx)
    G = np.zeros((nu, N + 1, nx))
    for m in range(N + 1):
        if m >= 1:
            G[:, m] += np.einsum("iqr,ir->iq", P[:, N - m], g0)
        if m <= N - 1:
            G[:, m] += np.einsum("iqr,ir->iq", P[:, N - 1 - m], g1)
    # the thruster input does not reach the fin states (block structure of the plant)
    G[:, :, 2:4] = 0.0
    return G[inv], ds[inv]
