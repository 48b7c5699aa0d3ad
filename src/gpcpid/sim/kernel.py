"""Compiled (numba) kernels of the closed-loop simulator.

This module holds the scalar implementation of the sampled-data loop (its plant update and
metric accumulators are :mod:`gpcpid.sim.step`'s, which the lane kernel runs too). A single
run is a batch of one: :func:`run` (:func:`run_batch`, or :func:`run_serial` for one run) is
what :func:`gpcpid.sim.simulate.simulate` calls for traces, on/off valves and state-space
controllers, and each run inside it executes :func:`run_one`.

Per run and per sample ``k`` (``t = k Ts``), in this order:

1. read the plant state ``x[k]``: roll ``phi = x[0]``, clean sensor reading ``x[6]``;
   stop and flag the run if either is non-finite or ``|phi| > bound``;
2. measurement ``y_m = x[6] + sigma n[k]`` (``n[k]`` standard normal from the run's own
   counter-free splitmix64 stream and a ziggurat; bit-identical for any chunking/threading);
   with a measurement filter (``mf[i, 0] = 1``, the PIDs' ``gains.filter_tf > 0``) the PIDs
   act on ``y_f = F(y_m)`` (:func:`gpcpid.control.measurement_filter.mfilter_update`, its
   states at rest at the initial sensor reading ``x[6]``, as the PIDs' previous sample);
   without one on ``y_m`` itself (the filter is skipped: the arithmetic of a loop without a
   filter is the same as before the filter existed); the trace's ``roll_measured`` is
   ``y_m``;
3. each active channel: ``u_i = pid_step_inplace(p_i, s_i, r[k], y)``, ``y = y_f`` or
   ``y_m`` (the project's single PID implementation: saturation, rate limit, anti-windup,
   post filter); when both channels are active and one has ``overflow > 0`` the two run as
   one pair with a shared integral (:func:`gpcpid.control.pid.pair_update`);
4. streaming metric accumulators (error ``e = r[k] - phi``, commands ``u_i``);
5. optional trace sample;
6. actuator inputs ``v_i[k] = u_i + d_i[k]`` go into per-actuator ring buffers, and
   ``x[k+1] = Phi x[k] + sum_i Gamma0_i v_i[k-d_i] + Gamma1_i v_i[k-d_i-1] + Gamma0_M M[k]``
   (the exact ZOH equations of :func:`gpcpid.lti.zoh.zoh_input_delays`).

On/off thruster (optional arguments ``pwp, G, dsub, ctrace``; a run with ``pwp[i, 0] = 1``):
after step 3 the thruster command plus its input disturbance, relative to the valve's full
opening, drives the PWPF modulator (:func:`gpcpid.control.pwpf.pwpf_sample`) for ``N``
modulator samples; the valve commands ``-L, 0, +L`` go into a sub-grid ring buffer and the
thruster's term of the plant update is ``sum_m G[i, m] v[k N + m - dsub - 1]``
(:mod:`gpcpid.sim.subgrid`) instead of the control-rate taps. The thruster's metric
accumulators then integrate the valve command on the sub-grid. Without those arguments (or
``pwp[i, 0] = 0``) the continuous-valve path is the one above, unchanged; :func:`run` passes
None for all four when no run of the batch has an on/off valve, and numba then compiles the
loop without the modulator (as with ``ssk, ssm`` None: ``x is None`` tests on arguments of
type none are pruned; docs/performance.md, "First run").

State-space controllers (optional arguments ``ssk, ssm``; a run with ``ssk[i] >= 0``): step 3
is then the discrete state-space controller ``ssm[ssk[i]]`` (:data:`SS_NMAX` states at most,
packed by :func:`gpcpid.control.statespace.pack`) from ``w = [r_ctl[k], y_m]`` to both
commands, ``u_lin = C xc + D w``, ``u = clip(u_lin, u_min, u_max)`` per actuator and, in the
observer ("conditioning") form of anti-windup, ``xc <- A xc + B w + K (u - u_lin)``: the
controller's state is driven by the saturated command (``K`` = the model's input columns for
an observer-based controller; ``K = 0``: no anti-windup). Without those arguments (the
default) or with ``ssk[i] < 0`` the run is a PID run, unchanged.

Floating point: strict IEEE except that the loop kernel lets LLVM fuse multiply-adds
(``fastmath={"contract"}``: one rounding instead of two, ~15 % faster); batches and single
runs execute the same code, so they agree bit for bit on a given machine.

The arrays of a batch and their layout: :class:`gpcpid.sim.layout.KernelBatch`. The plant
update and the metric accumulators are :mod:`gpcpid.sim.step`'s, shared with the lane kernel
(:mod:`gpcpid.sim.lanes`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gpcpid.control.measurement_filter import mfilter_rest, mfilter_update
from gpcpid.control.pid import pair_update, pid_update
from gpcpid.control.pwpf import pwpf_sample
from gpcpid.control.statespace import SS_COLS, SS_NMAX, SS_ROWS
from gpcpid.sim.layout import (
    A_FIRE,
    A_MINP,
    A_ON,
    A_SSUT,
    A_U2T,
    A_UAT,
    A_UMT,
    A_VALVE,
    C_BAND,
    C_BOUND,
    C_KSS,
    C_KV0,
    C_KV1,
    C_RF,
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
    TINY,
    WJ,
    WQ,
    KernelBatch,
)
from gpcpid.sim.rng import NBLOCK, fill_normals
from gpcpid.sim.step import acc_init, acc_store, accumulate, flush, plant_coeffs, plant_rows

__all__ = ["SERIAL_MAX_RUNS", "SERIAL_RUN_STEPS", "run", "run_batch", "run_one", "run_serial"]


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def run_one(i, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
            record, traces, acc, pwp, G, dsub, ctrace, rctl, mfc, uff, ssk, ssm):
    nk = ref.shape[0]
    ri = np.int64(i) if rctl.shape[0] > 1 else np.int64(0)  # (prange may give uint64)
    hasff = uff.shape[1] == ref.shape[0]  # feedforward commands (else a (1, 1, 2) placeholder)
    fi = np.int64(i) if uff.shape[0] > 1 else np.int64(0)
    Ts = cfg[C_TS]
    bound = cfg[C_BOUND]
    rf = cfg[C_RF]
    rlo = cfg[C_RLO]
    rhi = cfg[C_RHI]
    band = cfg[C_BAND]
    k_ss0 = np.int64(cfg[C_KSS])
    k_v0 = np.int64(cfg[C_KV0])
    k_v1 = np.int64(cfg[C_KV1])

    # the plant coefficients (the non-zero pattern of W) in locals
    Wi = W[i]
    wf = np.empty(NW)
    for c in range(NW):
        wf[c] = Wi[WJ[c], WQ[c]]
    wc = plant_coeffs(wf, 0, 1)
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
    # controller parameters (tuples, see DiscretePid.params) and states
    q1 = pidp[i, 0]
    q2 = pidp[i, 1]
    p1 = (q1[0], q1[1], q1[2], q1[3], q1[4], q1[5], q1[6], q1[7], q1[8], q1[9], q1[10],
          q1[11], q1[12], q1[13])
    p2 = (q2[0], q2[1], q2[2], q2[3], q2[4], q2[5], q2[6], q2[7], q2[8], q2[9], q2[10],
          q2[11], q2[12], q2[13])
    act1 = active[i, 0]
    act2 = active[i, 1]
    # pair mode: one shared integral on the primary (fin: 1, thruster: 2), overflow to the other
    pair = 0
    if act1 and act2:
        pair = 1 if q1[13] > 0.0 else (2 if q2[13] > 0.0 else 0)
    umin1 = q1[6]
    umax1 = q1[7]
    umin2 = q2[6]
    umax2 = q2[7]
    # pid_init_state: integral 0, previous sample = first sample (no derivative kick)
    f0, f1, f3, f4 = 0.0, 0.0, 0.0, 0.0
    t0, t1, t3, t4 = 0.0, 0.0, 0.0, 0.0
    f2 = rctl[ri, 0] - x6 if q1[11] > 0.5 else x6
    t2 = rctl[ri, 0] - x6 if q2[11] > 0.5 else x6
    # measurement filter (mfc[i, 0] = 1): states at rest at the first sensor reading
    filt = mfc[i, 0] > 0.5 if mfc.shape[0] > i else False
    qm = mfc[i] if filt else mfc[0]
    m0, m1, m2, m3, m4 = qm[1], qm[2], qm[3], qm[4], qm[5]
    mw1, mw2 = mfilter_rest(m1, m2, m3, m4, x6) if filt else (0.0, 0.0)
    # state-space controller (ssk[i] >= 0): packed block, state xs (module docstring)
    # (plain `x is None` tests: numba prunes them when the argument is omitted)
    sk = -1
    if ssk is not None:  # noqa: SIM102
        if ssk.shape[0] > i:
            sk = ssk[i]
    if ssm is None:  # noqa: SIM108
        Sm = np.zeros((SS_ROWS, SS_COLS))
    else:
        Sm = ssm[max(sk, 0)]
    ns = np.int64(Sm[SS_NMAX, SS_NMAX + 4]) if sk >= 0 else 0
    xs = np.zeros(max(ns, 1))
    xsn = np.zeros(max(ns, 1))
    for j in range(ns):
        xs[j] = Sm[j, SS_NMAX + 4]
    if sk >= 0:
        pair = 0
        umin1 = Sm[SS_NMAX, SS_NMAX + 2]
        umax1 = Sm[SS_NMAX, SS_NMAX + 3]
        umin2 = Sm[SS_NMAX + 1, SS_NMAX + 2]
        umax2 = Sm[SS_NMAX + 1, SS_NMAX + 3]
    # noise stream
    st = seed[i]
    sig = sigma[i]
    noisy = sig > 0.0
    nbuf = np.empty(NBLOCK)

    # on/off thruster: PWPF modulator on N sub-samples per control interval (pwp None: no
    # run of the batch has one, and numba compiles the loop without the modulator)
    pw = False
    pw_a, pw_b, pw_km, pw_uon, pw_uoff = 0.0, 0.0, 0.0, 0.0, 0.0
    pw_nmin = 1
    pw_n = 1
    pw_L = 0.0
    pw_dt = 0.0
    smask = 1
    sbuf = np.zeros(2)
    if pwp is not None:
        pw = pwp[i, 0] > 0.5 if pwp.shape[0] > i else False
        qw = pwp[i] if pw else pwp[0]
        pw_a, pw_b, pw_km, pw_uon, pw_uoff = qw[1], qw[2], qw[3], qw[4], qw[5]
        pw_nmin = np.int64(qw[6]) if pw else 1
        pw_n = np.int64(qw[7]) if pw else 1
        pw_L = qw[8]
        pw_dt = qw[9]
        ds = dsub[i] if pw else dsub[0]
        Ls = 2
        while ds + pw_n + 2 > Ls:
            Ls *= 2
        smask = Ls - 1
        sbuf = np.zeros(Ls)
    mf = 0.0
    mfp = 0.0
    mo = 0.0
    mnon = 0
    nfire = 0
    non_tot = 0
    non_ss = 0
    minp = np.int64(2**62)
    v0 = 0.0
    kb0 = 0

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
                    if pwp is not None:  # noqa: SIM102
                        if pw:
                            ctrace[i, kk] = np.nan
            break
        ym = ymc
        if noisy:
            kb = k & (NBLOCK - 1)
            if kb == 0:
                st = fill_normals(st, nbuf, zx, zr)
            ym = ymc + sig * nbuf[kb]
        yc = ym  # what the PIDs act on: the (filtered) measurement
        if filt:
            yc, mw1, mw2 = mfilter_update(m0, m1, m2, m3, m4, mw1, mw2, ym)
        r = ref[k]
        rc = rctl[ri, k]  # the reference the controllers see (reference model), ref otherwise
        ff1 = uff[fi, k, 0] if hasff else 0.0  # the feedforward commands (none: 0)
        ff2 = uff[fi, k, 1] if hasff else 0.0
        u1 = 0.0
        u2 = 0.0
        ssrun = False  # (ssm None: PIDs only, and numba compiles the loop without this)
        if ssm is not None:  # noqa: SIM102
            if sk >= 0:
                ssrun = True
                ul1 = Sm[SS_NMAX, SS_NMAX] * rc + Sm[SS_NMAX, SS_NMAX + 1] * ym
                ul2 = Sm[SS_NMAX + 1, SS_NMAX] * rc + Sm[SS_NMAX + 1, SS_NMAX + 1] * ym
                for j in range(ns):
                    ul1 += Sm[SS_NMAX, j] * xs[j]
                    ul2 += Sm[SS_NMAX + 1, j] * xs[j]
                if hasff:  # the feedforward commands, before the limits (as the PIDs')
                    ul1 += ff1
                    ul2 += ff2
                u1 = umax1 if ul1 > umax1 else ul1
                u1 = umin1 if u1 < umin1 else u1
                u2 = umax2 if ul2 > umax2 else ul2
                u2 = umin2 if u2 < umin2 else u2
                c1 = u1 - ul1
                c2 = u2 - ul2
                for j in range(ns):
                    sj = ((Sm[j, SS_NMAX] * rc + Sm[j, SS_NMAX + 1] * ym)
                          + (Sm[j, SS_NMAX + 2] * c1 + Sm[j, SS_NMAX + 3] * c2))
                    for q in range(ns):
                        sj += Sm[j, q] * xs[q]
                    xsn[j] = 0.0 if abs(sj) < TINY else sj
                for j in range(ns):
                    xs[j] = xsn[j]
        if ssrun:
            pass
        elif pair == 1:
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
        if pwp is not None:  # noqa: SIM102
            if pw:
                # the valve command (+ input disturbance) relative to the full opening, held
                # over the control interval; N modulator samples into the sub-grid buffer
                cm = (u2 + dthr[k]) / pw_L
                kb0 = k * pw_n
                for j in range(pw_n):
                    on, fu, mf, mnon, ended = pwpf_sample(cm, mf, mfp, mo, mnon, pw_a, pw_b,
                                                          pw_km, pw_uon, pw_uoff, pw_nmin)
                    if on != mo and on != 0.0:
                        nfire += 1
                    if ended > 0 and ended < minp:
                        minp = ended
                    if on != 0.0:
                        non_tot += 1
                        if k >= k_ss0:
                            non_ss += np.int64(on)
                    if j == 0:
                        v0 = on * pw_L
                    sbuf[(kb0 + j) & smask] = on * pw_L
                    mfp = fu
                    mo = on

        # --- streaming metrics (error on the true roll angle)
        macc = accumulate(macc, True, tk, k >= k_ss0, (k >= k_v0) & (k < k_v1), k == k_v0, r,
                          phi, u1, u2, f0, t0, act1, act2, umin1, umax1, umin2, umax2, phi0,
                          sgn_inv, band_abs, rf, rlo, rhi)
        tk += 1.0

        if record:
            traces[i, k, S_REF] = r
            traces[i, k, S_ROLL] = phi
            traces[i, k, S_RATE] = x1
            traces[i, k, S_MEAS] = ym
            traces[i, k, S_UF] = u1
            traces[i, k, S_UT] = u2
            traces[i, k, S_AF] = x2
            traces[i, k, S_AT] = x4
            if pwp is not None:  # noqa: SIM102
                if pw:
                    traces[i, k, S_UT] = v0
                    ctrace[i, k] = u2

        # --- actuators (input disturbance adds after saturation) and plant update
        buf1[k & mask] = u1 + dfin[k]
        buf2[k & mask] = 0.0 if pw else u2 + dthr[k]
        a1 = buf1[(k - d1) & mask]
        b1 = buf1[(k - d1 - 1) & mask]
        a2 = buf2[(k - d2) & mask]
        b2 = buf2[(k - d2 - 1) & mask]
        m = mdis[k]
        n0, n1, n2, n3, n4, n5, n6, n7 = plant_rows(wc, x0, x1, x2, x3, x4, x5, x6, x7, a1,
                                                    b1, a2, b2, m)
        if pwp is not None:  # noqa: SIM102
            if pw:
                # the thruster's sub-grid taps (its control-rate taps a2, b2 are 0 here)
                h0 = 0.0
                h1 = 0.0
                h4 = 0.0
                h5 = 0.0
                h6 = 0.0
                h7 = 0.0
                for mm in range(pw_n + 1):
                    vv = sbuf[(kb0 + mm - ds - 1) & smask]
                    if vv != 0.0:
                        h0 += G[i, mm, 0] * vv
                        h1 += G[i, mm, 1] * vv
                        h4 += G[i, mm, 4] * vv
                        h5 += G[i, mm, 5] * vv
                        h6 += G[i, mm, 6] * vv
                        h7 += G[i, mm, 7] * vv
                n0 += h0
                n1 += h1
                n4 += h4
                n5 += h5
                n6 += h6
                n7 += h7
        x0 = flush(n0)
        x1 = flush(n1)
        x2 = flush(n2)
        x3 = flush(n3)
        x4 = flush(n4)
        x5 = flush(n5)
        x6 = flush(n6)
        x7 = flush(n7)

    a = acc[i]
    acc_store(a, macc, diverged, phi0, f0, t0, Ts, rf, rlo, rhi, k_ss0, k_v0, k_v1)
    if pw:
        # thruster metrics of the valve command on the sub-grid (exact integrals)
        a[A_U2T] = non_tot * (pw_L * pw_L) / pw_n
        a[A_UMT] = pw_L if non_tot > 0 else 0.0
        a[A_UAT] = non_tot * pw_L / pw_n
        a[A_SSUT] = non_ss * pw_L / pw_n
    a[A_VALVE] = 1.0 if pw else 0.0
    a[A_FIRE] = nfire
    a[A_ON] = non_tot * pw_dt
    a[A_MINP] = minp * pw_dt if minp < 2**62 else np.inf


@nb.njit(cache=True, error_model="numpy")
def run_serial(W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
               record, traces, acc, pwp, G, dsub, ctrace, rctl, mf, uff, ssk=None, ssm=None):
    """:func:`run_batch` on the calling thread (no thread wake-up: for a single run)."""
    for i in range(W.shape[0]):
        run_one(i, W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr,
                cfg, record, traces, acc, pwp, G, dsub, ctrace, rctl, mf, uff, ssk, ssm)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def run_batch(W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
              record, traces, acc, pwp, G, dsub, ctrace, rctl, mf, uff, ssk=None, ssm=None):
    """Run every case of a batch (``prange`` over runs): the arrays of a
    :class:`gpcpid.sim.layout.KernelBatch` (:meth:`~gpcpid.sim.layout.KernelBatch.arrays`,
    or :func:`run` with the batch itself). All arrays are written in place:
    ``traces`` (``(nrun, nk, NSIG)`` if ``record`` else any shape) and ``acc``
    (``(nrun, len(ACC))``).

    On/off thruster: ``pwp`` (``(nrun, PW_LEN)``,
    :meth:`gpcpid.control.pwpf.PwpfSettings.params`; a row of zeros is a continuous
    valve), ``G`` (``(nrun, N+1, NX)``) and ``dsub`` (``(nrun,)``) from
    :func:`gpcpid.sim.subgrid.thruster_subgrid`, ``ctrace`` (``(nrun, nk)`` if
    ``record``: the thruster command before the modulator); :func:`gpcpid.sim.pack.no_pwpf`
    gives the continuous-valve placeholders. ``rctl`` (``(1, nk)`` or ``(nrun, nk)``): the reference
    the controllers see (the autopilot's reference model, :mod:`gpcpid.control.reference_model`;
    ``ref[None]`` without one); the metrics are always on ``ref``. ``mf`` (``(nrun,
    MF_COLS)`` or one row of zeros): the measurement filters (module docstring). ``ssk``
    (``(nrun,)`` int64, -1 for a PID run) and ``ssm`` (``(nctl, SS_ROWS, SS_COLS)``): the
    state-space controllers (module docstring); omitted (None): every run is a PID run."""
    for i in nb.prange(W.shape[0]):
        # np.int64: the index type of run_serial's range, so that both share one compiled
        # run_one (prange gives uint64: a second ~20-s compile of the loop on a cold start)
        run_one(np.int64(i), W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx,
                zr, cfg, record, traces, acc, pwp, G, dsub, ctrace, rctl, mf, uff, ssk, ssm)


SERIAL_RUN_STEPS = 2_000_000
"""Batches of at most this many run-steps (runs x samples, ~0.1 s of work) and
:data:`SERIAL_MAX_RUNS` runs run on the calling thread, one :func:`run_one` call per run from
Python: threads would save a few tens of milliseconds, and a command that only runs such
batches compiles :func:`run_one` alone on a cold numba cache, not also :func:`run_serial` or
the parallel :func:`run_batch` (docs/performance.md, "First run")."""

SERIAL_MAX_RUNS = 64
"""At most this many Python-level :func:`run_one` calls per batch (~20 us of dispatch each)."""


def _uses_pwpf(batch: KernelBatch) -> bool:
    """Whether a run of ``batch`` has an on/off valve (else its PWPF arrays are the
    placeholders of :func:`gpcpid.sim.pack.no_pwpf`, and :func:`run` passes None for them:
    the same numbers, ``a[A_ON] = 0 * pwp[0, 9]`` is 0.0 either way)."""
    pwp = batch.pwp
    return bool(np.any(pwp[:, 0] > 0.5) or not (pwp[0, 9] == 0.0 and not np.signbit(pwp[0, 9])))


def run(batch: KernelBatch, serial: bool = False) -> None:
    """Run ``batch`` on this kernel: :func:`run_one` per run on this thread for one run, a
    small batch or ``serial`` (no thread wake-up, nothing more to compile), :func:`run_batch`
    otherwise (the same numbers, bit for bit)."""
    args = batch.arrays()
    if batch.ssk is None:  # explicit None (not omitted): one run_one signature for both paths
        args = (*args, None, None)
    if not _uses_pwpf(batch):  # (pwp, G, dsub, ctrace): the loop without the modulator
        args = (*args[:17], None, None, None, None, *args[21:])
    if serial or batch.n == 1 or (batch.n <= SERIAL_MAX_RUNS
                                  and batch.n * batch.n_samples <= SERIAL_RUN_STEPS):
        for i in range(batch.n):
            run_one(i, *args)
    else:
        run_batch(*args)
