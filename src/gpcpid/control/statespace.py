"""A general discrete state-space controller from ``[r, y]`` to ``[u_fin, u_thruster]``.

Linear law (``w = [r(k), y_m(k)]``, ``x`` the controller state)::

    u_lin = C x + D w
    u     = clip(u_lin, u_min, u_max)            (per actuator)
    x+    = A x + B w + K (u - u_lin)

``K`` is the anti-windup gain in the observer ("conditioning") form: for a controller built
around an observer of the plant (the full-order GPC and the MPC's Kalman filter, the
incremental GPC's past-input registers) ``K`` holds the columns through which the applied
command enters the controller's own model, so the state is driven by the *saturated*
command, as if the controller had computed it (Åström & Wittenmark, *Computer-Controlled
Systems*, sec. 9.4; Hanus' conditioning technique). Unsaturated, ``u = u_lin`` and ``K``
plays no part: the controller is the LTI system ``(A, B, C, D)``, which is what the loop
analysis uses. The simulator kernel runs this law (:mod:`gpcpid.sim.kernel`, at most
:data:`gpcpid.sim.kernel.SS_NMAX` states); :func:`step` is its plain-Python reference.

Sign convention: ``B[:, 0]``/``D[:, 0]`` act on the reference, ``B[:, 1]``/``D[:, 1]`` on the
measurement (a feedback controller has ``D[:, 1] < 0`` in the usual case), as in the
``"loop": {"controller": ...}`` of ``gpcpid design --json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.errors import InputError
from gpcpid.plant.roll import CHANNELS, RollPlant

# the packed block the simulator kernel runs (gpcpid.sim.kernel): at most SS_NMAX states, one
# (SS_ROWS, SS_COLS) array per controller (layout in :func:`pack`)
SS_NMAX = 32
SS_ROWS = SS_NMAX + 2
SS_COLS = SS_NMAX + 5

__all__ = ["ChannelLimits", "StateSpaceController", "embed_channels", "pack", "step"]


@dataclass(frozen=True)
class ChannelLimits:
    """What a simulation result records for each actuator of a state-space run (the
    counterpart of a :class:`gpcpid.control.pid.DiscretePid` there)."""

    u_min: float
    u_max: float
    anti_windup: str = "observer"


@dataclass(frozen=True, eq=False)
class StateSpaceController:
    """A discrete controller ``[r, y] -> [u_fin, u_thruster]`` as the simulator runs it.

    Parameters
    ----------
    Ts : float
        Sample time [s].
    A, B, C, D : ndarray
        ``(n, n)``, ``(n, 2)``, ``(2, n)``, ``(2, 2)``: the linear law (module docstring).
    K : ndarray, optional
        ``(n, 2)`` anti-windup gain (observer form); zeros by default (no anti-windup).
    x0 : ndarray, optional
        Initial state (zeros by default).
    channels : tuple of str
        The actuators in use (``"fin"``, ``"thruster"``); an unused one gets a zero command.
    u_min, u_max : (float, float)
        The controller's own command limits (fin, thruster), intersected in the simulator with
        the actuators' limits.
    name : str
        What the controller is (``"full-gpc"``, ``"incremental"``, ...).
    info : dict
        JSON-ready description (weights, horizons, ...).
    reference_model : optional
        A :class:`gpcpid.control.reference_model.ReferenceModel` shaping what the controller sees.
    """

    Ts: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray | None = None
    x0: np.ndarray | None = None
    channels: tuple[str, ...] = CHANNELS
    u_min: tuple[float, float] = (-math.inf, -math.inf)
    u_max: tuple[float, float] = (math.inf, math.inf)
    name: str = "state-space"
    info: dict[str, Any] = field(default_factory=dict)
    reference_model: Any = None

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0] if A.size else 0
        A = A.reshape(n, n)
        B = np.asarray(self.B, dtype=float).reshape(n, 2)
        C = np.asarray(self.C, dtype=float).reshape(2, n)
        D = np.asarray(self.D, dtype=float).reshape(2, 2)
        K = np.zeros((n, 2)) if self.K is None else np.asarray(self.K, dtype=float).reshape(n, 2)
        x0 = np.zeros(n) if self.x0 is None else np.asarray(self.x0, dtype=float).reshape(n)
        if n > SS_NMAX:
            raise InputError("controller", f"state-space order must be <= {SS_NMAX}", n)
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D), ("K", K), ("x0", x0)):
            if not np.all(np.isfinite(M)):
                raise InputError(f"controller.{name}", "must be finite")
        if not self.channels or any(ch not in CHANNELS for ch in self.channels):
            raise InputError("controller.channels", f"must be among {list(CHANNELS)}",
                             self.channels)
        if float(self.Ts) <= 0 or not math.isfinite(float(self.Ts)):
            raise InputError("Ts", "must be a finite number > 0", self.Ts)
        for j, ch in enumerate(CHANNELS):
            if ch not in self.channels:
                C[j] = 0.0
                D[j] = 0.0
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D), ("K", K), ("x0", x0)):
            M.setflags(write=False)
            object.__setattr__(self, name, M)

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def limits_for(self, plant: RollPlant | None, limits: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Effective ``(lo, hi)`` per actuator (fin, thruster): the controller's own limits
        intersected with the plant's actuator limits; unused actuators ``[0, 0]``."""
        lo = np.array(self.u_min, dtype=float)
        hi = np.array(self.u_max, dtype=float)
        if not limits:
            lo[:], hi[:] = -math.inf, math.inf
        elif plant is not None:
            for j, ch in enumerate(CHANNELS):
                lim = plant.actuator(ch).limit
                lo[j], hi[j] = max(lo[j], -lim), min(hi[j], lim)
        for j, ch in enumerate(CHANNELS):
            if ch not in self.channels:
                lo[j] = hi[j] = 0.0
        return lo, hi

    def loop_ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the linear controller (limits off)."""
        return self.A, self.B, self.C, self.D

    def feedback_ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B_y, C, D_y)`` from the measurement to the commands of the actuators in use,
        ``u = C x + D_y y`` (the feedback sign included), for
        :meth:`gpcpid.analysis.loop_model.LoopModel.closed_loop_poles`."""
        rows = [CHANNELS.index(ch) for ch in self.channels]
        return self.A, self.B[:, 1:2], self.C[rows], self.D[rows][:, 1:2]

    def feedback_response(self, w: np.ndarray) -> np.ndarray:
        """``Cy_i(e^{j w Ts})`` per actuator in use, with ``u_i = -Cy_i y`` (the convention of
        :class:`gpcpid.analysis.loop_model.LoopModel`): shape ``(n_used, len(w))``."""
        A, By, C, Dy = self.feedback_ss()
        z = np.exp(1j * np.asarray(w, dtype=float) * self.Ts)
        n = A.shape[0]
        out = np.empty((C.shape[0], z.size), dtype=complex)
        if n == 0:
            out[:] = -Dy[:, :1]
            return out
        # (zI - A)^{-1} By by batched LU solves (an eigendecomposition fails on the
        # defective shift registers of delays and past-move states)
        M = z[:, None, None] * np.eye(n)[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(By, (z.size, n, 1)))[:, :, 0]
        out[:] = -(X @ C.T + Dy[:, 0]).T
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``"controller"`` JSON (``r_to_u``/``y_to_u`` columns of ``B``/``D``)."""
        return {"kind": self.name, "Ts": float(self.Ts), "inputs": ["r", "y"],
                "outputs": ["u_fin", "u_thruster"], "order": self.order,
                "channels": list(self.channels),
                "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
                "D": self.D.tolist(), "anti_windup": {"form": "observer",
                                                      "K": self.K.tolist()},
                "x0": self.x0.tolist(), **({"info": self.info} if self.info else {})}


def embed_channels(C: np.ndarray, D: np.ndarray, K: np.ndarray, channels: tuple[str, ...]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A controller's output rows ``C``, ``D`` and anti-windup columns ``K`` of its
    ``channels`` placed into the kernel's two outputs ``[u_fin, u_thruster]`` (zero for a
    channel not in use): ``(C2 (2, n), D2 (2, 2), K2 (n, 2))``."""
    rows = [CHANNELS.index(ch) for ch in channels]
    n = C.shape[1]
    C2 = np.zeros((2, n))
    D2 = np.zeros((2, 2))
    K2 = np.zeros((n, 2))
    C2[rows] = C
    D2[rows] = D
    K2[:, rows] = K
    return C2, D2, K2


def pack(ctl: StateSpaceController, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The kernel's ``(SS_ROWS, SS_COLS)`` block of one controller with limits ``lo, hi``:
    rows ``j < n``: ``[A[j], 0.., B[j], K[j], x0[j]]``; rows ``SS_NMAX + i``: ``[C[i], 0..,
    D[i], lo[i], hi[i], (n for i = 0)]``."""
    n = ctl.order
    S = np.zeros((SS_ROWS, SS_COLS))
    S[:n, :n] = ctl.A
    S[:n, SS_NMAX:SS_NMAX + 2] = ctl.B
    S[:n, SS_NMAX + 2:SS_NMAX + 4] = ctl.K
    S[:n, SS_NMAX + 4] = ctl.x0
    S[SS_NMAX:, :n] = ctl.C
    S[SS_NMAX:, SS_NMAX:SS_NMAX + 2] = ctl.D
    S[SS_NMAX:, SS_NMAX + 2] = lo
    S[SS_NMAX:, SS_NMAX + 3] = hi
    S[SS_NMAX, SS_NMAX + 4] = n
    return S


def step(ctl: StateSpaceController, x: np.ndarray, r: float, y: float, lo: np.ndarray,
         hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plain-Python reference of one sample (module docstring): ``(u, x_next)``."""
    w = np.array([r, y], dtype=float)
    ul = ctl.C @ x + ctl.D @ w
    u = np.minimum(np.maximum(ul, lo), hi)
    return u, ctl.A @ x + ctl.B @ w + ctl.K @ (u - ul)
