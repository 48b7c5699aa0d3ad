"""The simulator kernels' array layout: plant state and packed plant matrices, trace signals,
configuration vector, raw metric accumulators, and :class:`KernelBatch`, the one object a
kernel runs (every array of a batch, by name).

The plant matrices come packed per run as ``W`` (shape ``(nrun, NZ, NX)``):
``W[:, j, :] = Phi[:, j]`` for ``j < NX`` and then the columns ``Gamma0_fin, Gamma1_fin,
Gamma0_thruster, Gamma1_thruster, Gamma0_M``, so that ``x[k+1] = sum_j W[j] z[j]`` with
``z = [x, v_fin[k-d1], v_fin[k-d1-1], v_thr[k-d2], v_thr[k-d2-1], M[k]]``. Only the entries
of :data:`PATTERN` may be non-zero (the block structure of ``RollPlant.state_space``); the
kernels read them in the order :data:`WIDX`.

Pure numpy: importing this module compiles nothing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "ACC",
    "CFG",
    "MF_COLS",
    "NSIG",
    "NW",
    "NX",
    "NZ",
    "PATTERN",
    "SIGNALS",
    "TINY",
    "WIDX",
    "KernelBatch",
]

NX = 8  # plant states (RollPlant.state_space)
NZ = NX + 5  # state + 4 delayed actuator-input taps + disturbance moment
# state layout of RollPlant.state_space()
IX_ROLL, IX_RATE, IX_FIN, IX_THR, IX_MEAS = 0, 1, 2, 4, 6

TINY = 1e-290  # flush-to-zero threshold of the loop's states

# measurement filter per run (KernelBatch.mf): [on, b0, b1, b2, a1, a2]; on = 1.0 for a run
# whose PIDs act on the filtered measurement (gpcpid.control.measurement_filter), a row of zeros
# (or no row: a batch without any filter has one placeholder row) runs no filter
MF_COLS = 6

# trace signals (last axis of the trace array)
SIGNALS = ("reference", "roll", "roll_rate", "roll_measured", "u_fin", "u_thruster",
           "act_fin", "act_thruster")
NSIG = len(SIGNALS)
S_REF, S_ROLL, S_RATE, S_MEAS, S_UF, S_UT, S_AF, S_AT = range(NSIG)

# configuration vector (float64)
CFG = ("Ts", "bound", "r_final", "rise_lo", "rise_hi", "band", "k_ss0", "k_var0", "k_var1")
C_TS, C_BOUND, C_RF, C_RLO, C_RHI, C_BAND, C_KSS, C_KV0, C_KV1 = range(len(CFG))

# raw streaming accumulators per run (float64); metrics.finalize turns them into metrics
ACC = ("sum_abs_e", "sum_sq_e", "sum_k_abs_e", "max_s", "t_lo", "t_hi", "k_last_out",
       "ss_sum", "ss_n", "var_shift", "var_sum", "var_sumsq", "var_n",
       "u2_fin", "u2_thr", "umax_fin", "umax_thr", "sat_fin", "sat_thr",
       "n_steps", "diverged", "phi0", "amp", "int_fin", "int_thr", "intmax_fin",
       "intmax_thr", "uabs_thr", "ss_uthr", "lc_max", "lc_min", "valve", "fire_thr",
       "on_thr", "minpulse_thr")
(A_SABS, A_SSQ, A_SKABS, A_MAXS, A_TLO, A_THI, A_KOUT, A_SSS, A_SSN, A_VSH,
 A_VS, A_VSS, A_VN, A_U2F, A_U2T, A_UMF, A_UMT, A_SATF, A_SATT, A_NST, A_DIV,
 A_PHI0, A_AMP, A_IF, A_IT, A_IMF, A_IMT, A_UAT, A_SSUT, A_LCMAX, A_LCMIN,
 A_VALVE, A_FIRE, A_ON, A_MINP) = range(len(ACC))

# sparsity the kernels rely on (structure of RollPlant.state_space): W[j, q] may be non-zero
# only where PATTERN[j, q]; the rest is zero in exact arithmetic (checked numerically by
# gpcpid.sim.discretize.discretize_plants)
PATTERN = np.zeros((NZ, NX), dtype=bool)
for _q in (0, 1):
    PATTERN[[0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12], _q] = True
for _q in (2, 3):
    PATTERN[[2, 3, 8, 9], _q] = True
for _q in (4, 5):
    PATTERN[[4, 5, 10, 11], _q] = True
for _q in (6, 7):
    PATTERN[:, _q] = True
del _q

# the non-zero entries (j, q) of W in the order the plant update reads them (row q of
# x[k+1] after row q-1; the coefficient tuple of gpcpid.sim.step.plant_rows)
WIDX = ((0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (8, 0), (9, 0), (10, 0), (11, 0),
        (12, 0),
        (0, 1), (1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (8, 1), (9, 1), (10, 1), (11, 1),
        (12, 1),
        (2, 2), (3, 2), (8, 2), (9, 2),
        (2, 3), (3, 3), (8, 3), (9, 3),
        (4, 4), (5, 4), (10, 4), (11, 4),
        (4, 5), (5, 5), (10, 5), (11, 5),
        (0, 6), (1, 6), (2, 6), (3, 6), (4, 6), (5, 6), (6, 6), (7, 6), (8, 6), (9, 6),
        (10, 6), (11, 6), (12, 6),
        (0, 7), (1, 7), (2, 7), (3, 7), (4, 7), (5, 7), (6, 7), (7, 7), (8, 7), (9, 7),
        (10, 7), (11, 7), (12, 7))
NW = len(WIDX)  # 64
WJ = np.array([j for j, _ in WIDX], dtype=np.int64)
WQ = np.array([q for _, q in WIDX], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class KernelBatch:
    """Every array of one kernel call, by name (built by :func:`gpcpid.sim.pack.pack_batch`).

    The kernels write ``acc`` (``(nrun, len(ACC))``), ``traces`` (``(nrun, nk, NSIG)`` if
    ``record``, else any shape) and ``ctrace`` in place.

    W, dint : packed plant matrices ``(nrun, NZ, NX)`` and integer delays ``(nrun, 2)``
    pidp, active : PID parameters ``(nrun, 2, P_LEN)`` (``DiscretePid.params``) and which
        channels run ``(nrun, 2)`` bool
    x0 : initial plant states ``(nrun, NX)``
    ref, dfin, dthr, mdis : reference and the three disturbance inputs, ``(nk,)``
    sigma, seed : noise standard deviation and kernel seed (``uint64``) per run
    zx, zr : ziggurat tables (:func:`gpcpid.sim.rng.ziggurat_tables`)
    cfg : configuration vector (:data:`CFG`)
    pwp, G, dsub, ctrace : on/off thruster: modulator parameters ``(nrun, PW_LEN)`` (a row of
        zeros is a continuous valve), sub-grid taps ``(nrun, N+1, NX)`` and delays
        ``(nrun,)`` (:func:`gpcpid.sim.subgrid.thruster_subgrid`), the thruster command trace
        ``(nrun, nk)`` if ``record``; :func:`gpcpid.sim.pack.no_pwpf` gives the
        continuous-valve placeholders
    rctl : ``(1, nk)`` or ``(nrun, nk)``: the reference the controllers see (the reference
        model's trajectory; ``ref[None]`` without one); the metrics are always on ``ref``
    mf : measurement filter ``(nrun, MF_COLS)`` (:data:`MF_COLS`: flag, then ``(b0, b1, b2,
        a1, a2)`` of :func:`gpcpid.control.measurement_filter.measurement_filter_coefficients`)
        or ``(1, MF_COLS)`` zeros when no run of the batch has one
        (:func:`gpcpid.sim.pack.no_filter`): the PIDs act on the filtered measurement, whose
        states start at rest at the initial sensor reading
    ssk, ssm : state-space controllers: per run the block index (``-1``: a PID run) and the
        packed blocks ``(nctl, SS_ROWS, SS_COLS)``; None: every run is a PID run
    """

    W: np.ndarray
    dint: np.ndarray
    pidp: np.ndarray
    active: np.ndarray
    x0: np.ndarray
    ref: np.ndarray
    dfin: np.ndarray
    dthr: np.ndarray
    mdis: np.ndarray
    sigma: np.ndarray
    seed: np.ndarray
    zx: np.ndarray
    zr: np.ndarray
    cfg: np.ndarray
    record: bool
    traces: np.ndarray
    acc: np.ndarray
    pwp: np.ndarray
    G: np.ndarray
    dsub: np.ndarray
    ctrace: np.ndarray
    rctl: np.ndarray
    mf: np.ndarray
    ssk: np.ndarray | None = None
    ssm: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of runs."""
        return int(self.W.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.ref.shape[0])

    def arrays(self) -> tuple[Any, ...]:
        """The positional arguments of the numba entry points
        (:func:`gpcpid.sim.kernel.run_batch`), in their order: the one place that unpacks a
        batch. ``ssk, ssm`` are left out when None (the PID-only specialisation)."""
        out = tuple(getattr(self, f.name) for f in dataclasses.fields(self))
        return out if self.ssk is not None else out[:-2]

    def replace(self, **changes: Any) -> KernelBatch:
        return dataclasses.replace(self, **changes)
