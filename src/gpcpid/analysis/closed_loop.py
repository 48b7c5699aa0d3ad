"""Linear analysis of the designed sampled-data loop on the FULL-order plant.

The closed loop is built exactly at the samples: the 8-state continuous plant (rigid body,
both actuators, sensor) discretised by ZOH with its transport delays as exact shift registers
(:func:`gpcpid.lti.zoh.delayed_ss_mimo`), in feedback with the discrete controllers
``Cy_i(z)`` of the channels in use.

Two PID channels acting on one error both integrate it. Realised separately, the pair has a
redundant mode (the difference of the two integrator states) with an eigenvalue at exactly
``z = 1``: it is not excited by the reference, the measurement or the disturbances, only by
initial states that differ (or by anti-windup acting on one channel). The linear analysis
therefore uses the minimal realisation of the single-input, multi-output controller
``y -> (u_fin, u_thruster)``: one shared integrator (common denominator factor ``z - 1``).
The pair is then asymptotically stable iff every eigenvalue has ``|z| < 1``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gpcpid.lti.zoh import delayed_ss_mimo
from gpcpid.plant.roll import RollPlant

__all__ = ["closed_loop_matrix", "closed_loop_poles", "feedback_matrix", "simo_realization",
           "spectral_radius"]


def _polydiv_exact(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    q, r = np.polydiv(a, b)
    if np.max(np.abs(r), initial=0.0) <= 1e-9 * max(1.0, np.max(np.abs(a))):
        return q
    return None


def simo_realization(tfs: Sequence[tuple[np.ndarray, np.ndarray]]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimal-by-construction state space of a single-input multi-output discrete controller
    given as ``[(num_i, den_i)]`` (descending powers of z, proper).

    The common denominator is ``(z - 1)`` (when every ``den_i`` has it) times the distinct
    remaining factors; a controllable canonical form with that denominator is returned as
    ``(A, B, C, D)``.
    """
    one = np.array([1.0, -1.0])
    dens = [np.asarray(d, dtype=float) / d[0] for _, d in tfs]
    nums = [np.asarray(n, dtype=float) / d[0] for n, d in tfs]
    shared_int = all(_polydiv_exact(d, one) is not None for d in dens)
    rests = [(_polydiv_exact(d, one) if shared_int else d) for d in dens]
    common = np.array([1.0])
    uniq: list[np.ndarray] = []
    for r in rests:
        assert r is not None
        if not any(len(u) == len(r) and np.allclose(u, r, rtol=1e-12, atol=1e-14) for u in uniq):
            uniq.append(r)
    for u in uniq:
        common = np.polymul(common, u)
    if shared_int:
        common = np.polymul(common, one)
    n = len(common) - 1
    # scale numerators to the common denominator
    scaled = []
    for num, den in zip(nums, dens, strict=True):
        q = _polydiv_exact(common, den)
        assert q is not None
        scaled.append(np.polymul(num, q))
    A = np.zeros((n, n))
    if n:
        A[0, :] = -common[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    C = np.zeros((len(tfs), n))
    D = np.zeros((len(tfs), 1))
    for i, num in enumerate(scaled):
        num = np.concatenate([np.zeros(n + 1 - len(num)), num])
        D[i, 0] = num[0]
        C[i, :] = num[1:] - num[0] * common[1:]
    return A, B, C, D


def closed_loop_matrix(plant: RollPlant, controllers: Mapping[str, tuple[np.ndarray, np.ndarray]],
                       Ts: float) -> np.ndarray:
    """Closed-loop state matrix of the sampled-data loop ``u_i = -Cy_i(z) y_m``.

    ``controllers`` maps ``"fin"``/``"thruster"`` to ``(num, den)`` of ``Cy_i``; channels not
    given are held at zero command.
    """
    A, B, C, _ = plant.state_space()
    Ap, Bp, Cp = delayed_ss_mimo(A, B[:, :2], C[:1], Ts, plant.input_delays[:2])
    chans = [ch for ch in ("fin", "thruster") if ch in controllers]
    Ac, Bc, Cc, Dc = simo_realization([controllers[ch] for ch in chans])
    Bsel = np.column_stack([Bp[:, 0 if ch == "fin" else 1] for ch in chans])
    return feedback_matrix(Ap, Bsel, Cp, Ac, Bc, Cc, Dc)


def feedback_matrix(Ap: np.ndarray, Bp: np.ndarray, Cp: np.ndarray, Ac: np.ndarray,
                    Bc: np.ndarray, Cc: np.ndarray, Dc: np.ndarray, negative: bool = True
                    ) -> np.ndarray:
    """State matrix of the discrete plant ``(Ap, Bp, Cp)`` in feedback with the controller
    ``(Ac, Bc, Cc, Dc)`` from ``y`` to ``u``: ``u = -(Cc xc + Dc y)`` (``negative=True``, the
    controllers ``Cy`` of ``u = Cr r - Cy y``) or ``u = Cc xc + Dc y`` (the sign included)."""
    n, nc = Ap.shape[0], Ac.shape[0]
    Acl = np.zeros((n + nc, n + nc))
    if negative:
        Acl[:n, :n] = Ap - Bp @ Dc @ Cp
        Acl[:n, n:] = -Bp @ Cc
    else:
        Acl[:n, :n] = Ap + Bp @ Dc @ Cp
        Acl[:n, n:] = Bp @ Cc
    Acl[n:, :n] = Bc @ Cp
    Acl[n:, n:] = Ac
    return Acl


def closed_loop_poles(plant: RollPlant, controllers: Mapping[str, tuple[np.ndarray, np.ndarray]],
                      Ts: float) -> np.ndarray:
    """Eigenvalues (z-plane) of :func:`closed_loop_matrix`."""
    return np.linalg.eigvals(closed_loop_matrix(plant, controllers, Ts))


def spectral_radius(poles: np.ndarray) -> float:
    return float(np.max(np.abs(poles)))
