"""The time-varying loop of the simulator's kernel family: a batch of flights (numba).

:func:`fly_one` runs one flight of a batch, :func:`fly_batch` the batch (``prange`` over
flights), :func:`fly` picks between them. The loop is :func:`gpcpid.sim.kernel.run_one`'s
(its steps 1-6, same order, same noise stream, same shared equations: the plant update
:func:`gpcpid.sim.step.plant_rows`, the PID :func:`gpcpid.control.pid.pid_update` /
:func:`gpcpid.control.pid.pair_update`, the measurement filter
:func:`gpcpid.control.measurement_filter.mfilter_update`, the metric accumulators
:func:`gpcpid.sim.step.accumulate`), with per sample ``k`` of flight ``i``:

* the plant coefficients ``W[i, k]`` (``NW`` entries in the order
  :data:`gpcpid.sim.layout.WIDX`): the plant frozen over ``[t_k, t_k + Ts)`` and discretised
  exactly for it (:func:`gpcpid.sim.discretize.discretize_matrices`); the integer delays
  ``dint[i]`` are those of the whole flight (the delay taps of the ring buffers do not move);
* the PID parameters ``pidp[i, k, ch]`` (:meth:`gpcpid.control.pid.DiscretePid.params`: the
  scheduled gains, with the limits the kernel runs);
* the measurement filter's coefficients ``mf[i, k]`` (``[on, b0, b1, b2, a1, a2]``; ``on`` is
  read at ``k = 0`` and holds for the flight);
* the reference the controllers see ``rctl[i, k]`` and the feedforward ``uff[i, k, ch]``.

A leading axis of length 1 is shared by every flight of the batch; ``uff`` of shape
``(.., 1, 2)`` and ``mf`` of shape ``(.., 1, MF_COLS)`` mean none.

Bumpless transfer: the controllers' states carry over unchanged from sample to sample
whatever the parameters do. The PID's integral is held in command units (``I(k+1) = I(k) +
ki(k) Ts e(k)``), so a change of ``ki`` acts on the next increment and the integral never
steps; a change of ``kp`` acts on the proportional term of that sample (the command jumps by
``dkp (b r - y)``, the price of a proportional gain that changes); a change of ``kd`` or
``tf`` acts on that sample's derivative update from the filter state as it is; the
measurement filter's states ``w1, w2`` carry over when its coefficients change. Pair mode
(which channel holds the shared integral) and the filter's presence are fixed per flight
(:mod:`gpcpid.sim.flight` refuses a flight in which they change).

PIDs only: no on/off valve, no state-space controller (:mod:`gpcpid.sim.flight` refuses them).

Floating point: the flags of :func:`gpcpid.sim.kernel.run_one` (``error_model="numpy"``,
``fastmath={"contract"}``), so a flight whose inputs are the same at every sample gives
:func:`gpcpid.sim.simulate.simulate`'s samples (to the rounding of fused multiply-adds, which
LLVM may place differently in another kernel: tested to 1e-12).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gpcpid.control.measurement_filter import mfilter_rest, mfilter_update
from gpcpid.control.pid import pair_update, pid_update
from gpcpid.sim.layout import (
    A_FIRE,
    A_MINP,
    A_ON,
    A_VALVE,
    C_BAND,
    C_BOUND,
    C_KSS,
    C_KV0,
    C_KV1,
    C_RHI,
    C_RLO,
    C_TS,
    NSIG,
    NW,
    S_AF,
    S_AT,
    S_MEAS,
    S_RATE,
    S_REF,
    S_ROLL,
    S_UF,
    S_UT,
)
from gpcpid.sim.rng import NBLOCK, fill_normals
from gpcpid.sim.step import acc_init, acc_store, accumulate, flush, plant_coeffs, plant_rows

__all__ = ["FLY_SERIAL_MAX", "fly", "fly_batch", "fly_one"]


@nb.njit(inline="always")
def _params(q):
    """The parameter tuple of one PID (``q = pidp[i, k, ch]``)."""
    return (q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], q[12],
            q[13])


@nb.njit(inline="always")
def _row(a, i):
    """The row of flight ``i`` in an array shared by the batch (leading axis 1) or not."""
    return np.int64(i) if a.shape[0] > 1 else np.int64(0)


@nb.njit(inline="always")
def _controllers(pair, act1, act2, p1, p2, f0, f1, f2, f3, f4, t0, t1, t2, t3, t4, rc, yc, ff1,
                 ff2):
    """This sample's commands and the PIDs' next states (:func:`gpcpid.sim.kernel.run_one`'s
    step 3 for PIDs): ``(u1, f0..f4, u2, t0..t4)``."""
    u1 = 0.0
    u2 = 0.0
    if pair == 1:
        u1, f0, f1, f2, f3, f4, u2, t0, t1, t2, t3, t4 = pair_update(
            p1, f0, f1, f2, f3, f4, p2, t0, t1, t2, t3, t4, rc, yc, ff1, ff2)
    elif pair == 2:
        u2, t0, t1, t2, t3, t4, u1, f0, f1, f2, f3, f4 = pair_update(
            p2, t0, t1, t2, t3, t4, p1, f0, f1, f2, f3, f4, rc, yc, ff2, ff1)
    else:
        if act1:
            u1, f0, f1, f2, f3, f4 = pid_update(p1, f0, f1, f2, f3, f4, rc, yc, ff1)
        if act2:
            u2, t0, t1, t2, t3, t4 = pid_update(p2, t0, t1, t2, t3, t4, rc, yc, ff2)
    return u1, f0, f1, f2, f3, f4, u2, t0, t1, t2, t3, t4


@nb.njit(inline="always")
def _record(traces, i, k, r, phi, rate, ym, u1, u2, af, at):
    traces[i, k, S_REF] = r
    traces[i, k, S_ROLL] = phi
    traces[i, k, S_RATE] = rate
    traces[i, k, S_MEAS] = ym
    traces[i, k, S_UF] = u1
    traces[i, k, S_UT] = u2
    traces[i, k, S_AF] = af
    traces[i, k, S_AT] = at


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def fly_one(i, W, dint, pidp, active, xinit, ref, rctl, uff, dis, mf, sigma, seed, zx, zr, cfg,
            record, traces, acc):
    """Flight ``i`` of the batch (module docstring; arrays as :func:`fly_batch`)."""
    nk = W.shape[1]
    ri, ci, pi = _row(ref, i), _row(rctl, i), _row(pidp, i)
    di, fi, mi = _row(dis, i), _row(uff, i), _row(mf, i)
    hasff = uff.shape[1] == nk
    Ts = cfg[C_TS]
    bound = cfg[C_BOUND]
    rlo = cfg[C_RLO]
    rhi = cfg[C_RHI]
    band = cfg[C_BAND]
    k_ss0 = np.int64(cfg[C_KSS])
    k_v0 = np.int64(cfg[C_KV0])
    k_v1 = np.int64(cfg[C_KV1])
    rf = ref[ri, nk - 1]

    Wi = W[_row(W, i)].reshape(nk * NW)
    x0_ = xinit[i]
    x0, x1, x2, x3 = x0_[0], x0_[1], x0_[2], x0_[3]
    x4, x5, x6, x7 = x0_[4], x0_[5], x0_[6], x0_[7]

    # ring buffers of actuator inputs (power-of-two length > max delay + 1)
    d1 = dint[i, 0]
    d2 = dint[i, 1]
    L = 2
    while max(d1, d2) + 2 > L:
        L *= 2
    mask = L - 1
    buf1 = np.zeros(L)
    buf2 = np.zeros(L)
    act1 = active[i, 0]
    act2 = active[i, 1]
    q1 = pidp[pi, 0, 0]
    q2 = pidp[pi, 0, 1]
    # pair mode (fixed for the flight): one shared integral on the primary
    pair = 0
    if act1 and act2:
        pair = 1 if q1[13] > 0.0 else (2 if q2[13] > 0.0 else 0)
    # pid_init_state: integral 0, previous sample = first sample (no derivative kick)
    f0, f1, f3, f4 = 0.0, 0.0, 0.0, 0.0
    t0, t1, t3, t4 = 0.0, 0.0, 0.0, 0.0
    f2 = rctl[ci, 0] - x6 if q1[11] > 0.5 else x6
    t2 = rctl[ci, 0] - x6 if q2[11] > 0.5 else x6
    # measurement filter (mf[., 0, 0] = 1): states at rest at the first sensor reading
    filt = mf.shape[1] == nk and mf[mi, 0, 0] > 0.5
    qm = mf[mi, 0]
    mw1, mw2 = mfilter_rest(qm[2], qm[3], qm[4], qm[5], x6) if filt else (0.0, 0.0)
    # noise stream
    st = seed[i]
    sig = sigma[i]
    noisy = sig > 0.0
    nbuf = np.empty(NBLOCK)

    # step-response bookkeeping
    phi0 = x0
    amp = rf - phi0
    have_amp = amp != 0.0
    sgn = 1.0 if amp >= 0.0 else -1.0
    inv_amp = 1.0 / abs(amp) if have_amp else 0.0
    band_abs = band * abs(amp)
    sgn_inv = sgn * inv_amp
    macc = acc_init(have_amp)
    diverged = False
    tk = 0.0

    for k in range(nk):
        phi = x0
        ymc = x6
        if not (abs(phi) <= bound) or not (abs(ymc) < np.inf):
            diverged = True
            if record:
                for kk in range(k, nk):
                    for q in range(NSIG):
                        traces[i, kk, q] = np.nan
            break
        ym = ymc
        if noisy:
            kb = k & (NBLOCK - 1)
            if kb == 0:
                st = fill_normals(st, nbuf, zx, zr)
            ym = ymc + sig * nbuf[kb]
        yc = ym
        if filt:
            qm = mf[mi, k]
            yc, mw1, mw2 = mfilter_update(qm[1], qm[2], qm[3], qm[4], qm[5], mw1, mw2, ym)
        r = ref[ri, k]
        rc = rctl[ci, k]
        ff1 = uff[fi, k, 0] if hasff else 0.0
        ff2 = uff[fi, k, 1] if hasff else 0.0
        q1 = pidp[pi, k, 0]
        q2 = pidp[pi, k, 1]
        p1, p2 = _params(q1), _params(q2)
        u1, f0, f1, f2, f3, f4, u2, t0, t1, t2, t3, t4 = _controllers(
            pair, act1, act2, p1, p2, f0, f1, f2, f3, f4, t0, t1, t2, t3, t4, rc, yc, ff1, ff2)

        # --- streaming metrics (error on the true roll angle; the limits in force now)
        macc = accumulate(macc, True, tk, k >= k_ss0, (k >= k_v0) & (k < k_v1), k == k_v0, r,
                          phi, u1, u2, f0, t0, act1, act2, q1[6], q1[7], q2[6], q2[7], phi0,
                          sgn_inv, band_abs, rf, rlo, rhi)
        tk += 1.0

        if record:
            _record(traces, i, k, r, phi, x1, ym, u1, u2, x2, x4)

        # --- actuators (input disturbance adds after saturation) and plant update with the
        # coefficients of this sample
        buf1[k & mask] = u1 + dis[di, k, 0]
        buf2[k & mask] = u2 + dis[di, k, 1]
        a1 = buf1[(k - d1) & mask]
        b1 = buf1[(k - d1 - 1) & mask]
        a2 = buf2[(k - d2) & mask]
        b2 = buf2[(k - d2 - 1) & mask]
        m = dis[di, k, 2]
        wc = plant_coeffs(Wi, k * NW, 1)
        n0, n1, n2, n3, n4, n5, n6, n7 = plant_rows(wc, x0, x1, x2, x3, x4, x5, x6, x7, a1,
                                                    b1, a2, b2, m)
        x0, x1, x2, x3 = flush(n0), flush(n1), flush(n2), flush(n3)
        x4, x5, x6, x7 = flush(n4), flush(n5), flush(n6), flush(n7)

    a = acc[i]
    acc_store(a, macc, diverged, phi0, f0, t0, Ts, rf, rlo, rhi, k_ss0, k_v0, k_v1)
    a[A_VALVE] = 0.0
    a[A_FIRE] = 0.0
    a[A_ON] = 0.0
    a[A_MINP] = np.inf


@nb.njit(parallel=True, cache=True, error_model="numpy")
def fly_batch(W, dint, pidp, active, xinit, ref, rctl, uff, dis, mf, sigma, seed, zx, zr, cfg,
              record, traces, acc):
    """Every flight of a batch (``prange``). ``n`` flights of ``nk`` samples:

    W : ``(n | 1, nk, NW)`` plant coefficients per sample (C-contiguous); dint ``(n, 2)``
    pidp : ``(n | 1, nk, 2, P_LEN)`` PID parameters per sample; active ``(n, 2)`` bool
    xinit : ``(n, NX)``; ref, rctl ``(n | 1, nk)``; uff ``(n | 1, nk | 1, 2)``
    dis : ``(n | 1, nk, 3)`` input disturbances of the fin, the thruster and the moment
    mf : ``(n | 1, nk | 1, MF_COLS)``; sigma ``(n,)``, seed ``(n,)`` uint64; zx, zr the
    ziggurat tables; cfg :data:`gpcpid.sim.layout.CFG` (its ``r_final`` is not read: each
    flight's is the last sample of its ``ref``); traces ``(n, nk, NSIG)`` if ``record``;
    acc ``(n, len(ACC))``, written in place."""
    for i in nb.prange(acc.shape[0]):
        fly_one(np.int64(i), W, dint, pidp, active, xinit, ref, rctl, uff, dis, mf, sigma, seed,
                zx, zr, cfg, record, traces, acc)


FLY_SERIAL_MAX = 4
"""Batches of at most this many flights run :func:`fly_one` per flight on the calling thread
(nothing more to compile on a cold numba cache)."""


def fly(W, dint, pidp, active, xinit, ref, rctl, uff, dis, mf, sigma, seed, zx, zr, cfg,
        record, traces, acc) -> None:
    """:func:`fly_one` per flight for a small batch, :func:`fly_batch` otherwise."""
    args = (W, dint, pidp, active, xinit, ref, rctl, uff, dis, mf, sigma, seed, zx, zr, cfg,
            record, traces, acc)
    if acc.shape[0] <= FLY_SERIAL_MAX:
        for i in range(acc.shape[0]):
            fly_one(i, *args)
    else:
        fly_batch(*args)
