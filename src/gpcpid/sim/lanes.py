"""SIMD lane-group kernel of the closed-loop simulator (batches without traces).

The same loop as :func:`gpcpid.sim.kernel.run_one`, restructured so that LLVM vectorises it
*across runs*: runs are packed in groups of :data:`G` lanes, every per-run quantity (plant
coefficients, PID parameters and states, accumulators) lives in a structure-of-arrays block
``Z[slot * G + lane]``, and each sample ``k`` is a few passes over the lanes whose bodies have
no branches (all the kernel's conditions are per-lane selects): a copy-in of the noise sample
and the controllers' reference, the PID and streaming metrics, a copy-out of the actuator
inputs to the delay lines, the plant update. The two big loops compile to packed AVX
instructions (one vector of runs per instruction).

Equations and exactness:

* the per-lane arithmetic is the very code of :func:`gpcpid.control.pid.pid_update` /
  :func:`gpcpid.control.pid.pair_update` and the plant update of :mod:`gpcpid.sim.step` (the
  same inlined functions ``run_one`` calls); the metric accumulators are the expressions of
  :func:`gpcpid.sim.step.accumulate` restated in place in the lane loop (see the comment
  there: the tuple form spills in packed code); all under the same flags
  (``fastmath={"contract"}``, ``error_model="numpy"``);
* a run's numbers never depend on its batch, group or lane (bit for bit): lanes do not
  interact, and runs are grouped by *structure* only (pair mode, integer delays), each group
  padded with copies of its first run whose results are equal;
* they are equal to ``run_one``'s to rounding, not bit for bit: LLVM fuses multiply-adds
  (FMA contraction) differently in scalar and in packed code (``docs/performance.md``,
  ``benchmarks/fma_contraction.py``), hence :mod:`gpcpid.sim.simulate` uses this kernel for every
  call without traces, of any size, so that a run's metrics never depend on its batch;
* where ``run_one`` stops a diverged run, a lane keeps computing with a cleared ``alive``
  flag that freezes every accumulator and both integrators (so the outputs are those of the
  sample before the divergence);
* the rise-time interpolation (two divisions) is evaluated once after the loop from the
  crossing sample and the two normalised responses around it (the same expression);
* the measurement noise comes from each run's own stream (:func:`gpcpid.sim.rng.fill_normals`,
  the same numbers in the same order as ``run_one``), :data:`_B` normals at a time;
* the pair mode (which channel holds the shared integral) is per group, compiled as three
  branch-free variants of the lane loop;
* the measurement filter (:func:`gpcpid.control.measurement_filter.mfilter_update`) is per
  group too (runs are grouped by whether they have one): it runs in the small copy-in loop
  that brings each lane's measurement in, so the big lane loop is the same code with or
  without it, and a group without a filter does exactly the arithmetic of before the
  filter existed.

:func:`run` takes a :class:`gpcpid.sim.layout.KernelBatch`, as :func:`gpcpid.sim.kernel.run`
does, and hands what this kernel does not implement (traces, an on/off PWPF valve,
state-space controllers) to the scalar kernel.
"""

from __future__ import annotations

import numba as nb
import numpy as np

import gpcpid.sim.kernel as kern
from gpcpid.control.measurement_filter import MF_LEN, mfilter_rest, mfilter_update
from gpcpid.control.pid import P_LEN, pair_update, pid_update
from gpcpid.sim.layout import (
    A_FIRE,
    A_MINP,
    A_ON,
    A_VALVE,
    ACC,
    MF_COLS,
    NW,
    NX,
    NZ,
    WJ,
    WQ,
    KernelBatch,
)
from gpcpid.sim.rng import fill_normals
from gpcpid.sim.step import (
    NM,
    acc_init,
    acc_read,
    acc_store,
    acc_write,
    flush,
    plant_coeffs,
    plant_rows,
)

__all__ = ["MIN_RUNS", "G", "filter_flags", "group_keys", "lane_steps", "make_groups",
           "pair_modes", "run", "run_group", "run_lanes", "supports"]

G = 32  # lanes per group
MIN_RUNS = 1  # smallest batch this kernel takes
_B = 64  # samples per block of noise and controller reference (any size gives the same run)

# ---- slots of the per-group structure-of-arrays block Z (float64, Z[slot * G + lane])
# plant coefficients: slots 0 .. NW-1 (the non-zero pattern of W, layout.WIDX)
_P1 = NW  # fin PID parameters (14)
_P2 = _P1 + P_LEN  # thruster PID parameters (14)
_X = _P2 + P_LEN  # plant state (8)
_F = _X + 8  # fin PID state (5)
_T = _F + 5  # thruster PID state (5)
# (_YM: what the PIDs act on, the measurement or the filtered measurement)
(_ACT1, _ACT2, _SIG, _ALIVE, _PHI0, _SGNI, _BAND, _YM, _RC, _V1, _V2) = range(_T + 5, _T + 16)
_MF = _T + 16  # measurement filter coefficients (b0, b1, b2, a1, a2)
_MW = _MF + MF_LEN  # measurement filter states (w1, w2)
_M = _MW + 2  # the metric accumulators (NM slots, gpcpid.sim.step.ACC_STATE)
_FF1 = _M + NM  # the fin's and the thruster's feedforward commands of this sample
_FF2 = _FF1 + 1
_NSLOT = _FF2 + 1
# (each accumulator's slot, for the in-place metrics of lane_steps)
(_SABS, _SSQ, _SKABS, _MAXS, _KLO, _SPLO, _SLO, _LODONE, _KHI, _SPHI, _SHI, _HIDONE, _SPREV,
 _KOUT, _LCMAX, _LCMIN, _SSS, _SSUT, _VSH, _VS, _VSS, _U2F, _U2T, _UAT, _UMF, _UMT, _SATF,
 _SATT, _IMF, _IMT, _NDONE) = range(_M, _M + NM)


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def lane_steps(PAIR, FF, Z, buf1, buf2, nbuf, rbuf, fbuf, ref, dfin, dthr, mdis, k0, k1, mask,
               d1, d2, bound, rf, rlo, rhi, k_ss0, k_v0, k_v1, filt):
    """Samples ``k0 <= k < k1`` of one lane group. ``PAIR`` (a literal at every call site):
    0 = independent channels, 1 = fin holds the pair's integral, 2 = the thruster does.
    ``FF`` (a run-time flag): the group's runs have feedforward commands (``fbuf``, two per
    sample and lane, copied in as the controllers' reference is; without it the lane loop is
    the one of before the feedforward, its commands a constant 0).
    ``filt``: the group's runs have a measurement filter (uniform per group, see
    :func:`group_keys`; a copy-in loop of its own, so the lane loop is the same either way).
    Every per-run quantity (the PID parameters too) is read per lane from ``Z``: with
    group-uniform parameters LLVM turns their tests into branches and no longer vectorises."""
    for k in range(k0, k1):
        r = ref[k]
        dfk = dfin[k]
        dtk = dthr[k]
        m = mdis[k]
        tk = float(k)
        kb = k - k0
        in_ss = k >= k_ss0
        in_v = (k >= k_v0) & (k < k_v1)
        v_first = k == k_v0
        w1 = (k & mask) * G
        ra1 = ((k - d1) & mask) * G
        rb1 = ((k - d1 - 1) & mask) * G
        ra2 = ((k - d2) & mask) * G
        rb2 = ((k - d2 - 1) & mask) * G
        # (the main lane loop touches Z only, at constant offsets, so that LLVM vectorises it
        # without run-time alias checks; small copy loops bring the measurement (with its
        # noise sample, through the measurement filter if the group has one) and the
        # controllers' reference in and take the actuator inputs to the delay lines; the
        # plant loop reads the delay lines)
        nb0 = kb * G
        if filt:
            for ln in range(G):
                ymc = Z[(_X + 6) * G + ln]
                sig = Z[_SIG * G + ln]
                ym = ymc + sig * nbuf[nb0 + ln] if sig > 0.0 else ymc
                yf, mw1, mw2 = mfilter_update(
                    Z[_MF * G + ln], Z[(_MF + 1) * G + ln], Z[(_MF + 2) * G + ln],
                    Z[(_MF + 3) * G + ln], Z[(_MF + 4) * G + ln], Z[_MW * G + ln],
                    Z[(_MW + 1) * G + ln], ym)
                Z[_MW * G + ln] = mw1
                Z[(_MW + 1) * G + ln] = mw2
                Z[_YM * G + ln] = yf
                Z[_RC * G + ln] = rbuf[nb0 + ln]
        else:
            for ln in range(G):
                ymc = Z[(_X + 6) * G + ln]
                sig = Z[_SIG * G + ln]
                Z[_YM * G + ln] = ymc + sig * nbuf[nb0 + ln] if sig > 0.0 else ymc
                Z[_RC * G + ln] = rbuf[nb0 + ln]
        if FF:
            for ln in range(G):
                Z[_FF1 * G + ln] = fbuf[2 * nb0 + ln]
                Z[_FF2 * G + ln] = fbuf[2 * nb0 + G + ln]
        for ln in range(G):
            x0 = Z[(_X + 0) * G + ln]
            x1 = Z[(_X + 1) * G + ln]
            x2 = Z[(_X + 2) * G + ln]
            x3 = Z[(_X + 3) * G + ln]
            x4 = Z[(_X + 4) * G + ln]
            x5 = Z[(_X + 5) * G + ln]
            x6 = Z[(_X + 6) * G + ln]
            x7 = Z[(_X + 7) * G + ln]
            phi = x0
            ymc = x6
            al = (Z[_ALIVE * G + ln] > 0.5) & (abs(phi) <= bound) & (abs(ymc) < np.inf)
            ym = Z[_YM * G + ln]
            f0 = Z[(_F + 0) * G + ln]
            f1 = Z[(_F + 1) * G + ln]
            f2 = Z[(_F + 2) * G + ln]
            f3 = Z[(_F + 3) * G + ln]
            f4 = Z[(_F + 4) * G + ln]
            t0 = Z[(_T + 0) * G + ln]
            t1 = Z[(_T + 1) * G + ln]
            t2 = Z[(_T + 2) * G + ln]
            t3 = Z[(_T + 3) * G + ln]
            t4 = Z[(_T + 4) * G + ln]
            rc = Z[_RC * G + ln]  # the reference the controllers see
            p1 = (Z[(_P1 + 0) * G + ln], Z[(_P1 + 1) * G + ln], Z[(_P1 + 2) * G + ln],
                  Z[(_P1 + 3) * G + ln], Z[(_P1 + 4) * G + ln], Z[(_P1 + 5) * G + ln],
                  Z[(_P1 + 6) * G + ln], Z[(_P1 + 7) * G + ln], Z[(_P1 + 8) * G + ln],
                  Z[(_P1 + 9) * G + ln], Z[(_P1 + 10) * G + ln], Z[(_P1 + 11) * G + ln],
                  Z[(_P1 + 12) * G + ln], Z[(_P1 + 13) * G + ln])
            p2 = (Z[(_P2 + 0) * G + ln], Z[(_P2 + 1) * G + ln], Z[(_P2 + 2) * G + ln],
                  Z[(_P2 + 3) * G + ln], Z[(_P2 + 4) * G + ln], Z[(_P2 + 5) * G + ln],
                  Z[(_P2 + 6) * G + ln], Z[(_P2 + 7) * G + ln], Z[(_P2 + 8) * G + ln],
                  Z[(_P2 + 9) * G + ln], Z[(_P2 + 10) * G + ln], Z[(_P2 + 11) * G + ln],
                  Z[(_P2 + 12) * G + ln], Z[(_P2 + 13) * G + ln])
            act1 = Z[_ACT1 * G + ln] > 0.5
            act2 = Z[_ACT2 * G + ln] > 0.5
            ff1 = Z[_FF1 * G + ln] if FF else 0.0
            ff2 = Z[_FF2 * G + ln] if FF else 0.0
            if PAIR == 1:
                u1, g0, g1, g2, g3, g4, u2, h0, h1, h2, h3, h4 = pair_update(
                    p1, f0, f1, f2, f3, f4, p2, t0, t1, t2, t3, t4, rc, ym, ff1, ff2)
            elif PAIR == 2:
                u2, h0, h1, h2, h3, h4, u1, g0, g1, g2, g3, g4 = pair_update(
                    p2, t0, t1, t2, t3, t4, p1, f0, f1, f2, f3, f4, rc, ym, ff2, ff1)
            else:
                v1, g0, g1, g2, g3, g4 = pid_update(p1, f0, f1, f2, f3, f4, rc, ym, ff1)
                v2, h0, h1, h2, h3, h4 = pid_update(p2, t0, t1, t2, t3, t4, rc, ym, ff2)
                u1 = v1 if act1 else 0.0
                u2 = v2 if act2 else 0.0
                g0 = g0 if act1 else f0
                g1 = g1 if act1 else f1
                g2 = g2 if act1 else f2
                g3 = g3 if act1 else f3
                g4 = g4 if act1 else f4
                h0 = h0 if act2 else t0
                h1 = h1 if act2 else t1
                h2 = h2 if act2 else t2
                h3 = h3 if act2 else t3
                h4 = h4 if act2 else t4
            # the integrators are outputs: frozen at divergence (the others do not matter)
            Z[(_F + 0) * G + ln] = g0 if al else f0
            Z[(_F + 1) * G + ln] = g1
            Z[(_F + 2) * G + ln] = g2
            Z[(_F + 3) * G + ln] = g3
            Z[(_F + 4) * G + ln] = g4
            Z[(_T + 0) * G + ln] = h0 if al else t0
            Z[(_T + 1) * G + ln] = h1
            Z[(_T + 2) * G + ln] = h2
            Z[(_T + 3) * G + ln] = h3
            Z[(_T + 4) * G + ln] = h4

            # --- streaming metrics (as run_one; every update gated by al). The equations of
            # gpcpid.sim.step.accumulate restated in place, each accumulator read from Z just
            # before its update and written back at once: calling accumulate on
            # acc_read(Z, ...) loads all NM accumulators at the top of this (already
            # register-starved) vector loop, LLVM keeps the 31 vectors live across the
            # metrics and spills them to the stack (~40 % more time per run-step). Same
            # expressions, same results bit for bit (tests/test_kernel_lanes.py).
            e = r - phi
            ae = abs(e)
            sabs = Z[_SABS * G + ln]
            Z[_SABS * G + ln] = sabs + ae if al else sabs
            ssq = Z[_SSQ * G + ln]
            Z[_SSQ * G + ln] = ssq + e * e if al else ssq
            skabs = Z[_SKABS * G + ln]
            Z[_SKABS * G + ln] = skabs + tk * ae if al else skabs
            s = (phi - Z[_PHI0 * G + ln]) * Z[_SGNI * G + ln]
            max_s = Z[_MAXS * G + ln]
            Z[_MAXS * G + ln] = s if (s > max_s) & al else max_s
            hi_done = Z[_HIDONE * G + ln] > 0.5
            lo_done = Z[_LODONE * G + ln] > 0.5
            s_prev = Z[_SPREV * G + ln]
            nh = al & (not hi_done)
            c_lo = nh & (not lo_done) & (s >= rlo)
            c_hi = nh & (s >= rhi)
            Z[_KLO * G + ln] = tk if c_lo else Z[_KLO * G + ln]
            Z[_SPLO * G + ln] = s_prev if c_lo else Z[_SPLO * G + ln]
            Z[_SLO * G + ln] = s if c_lo else Z[_SLO * G + ln]
            Z[_LODONE * G + ln] = 1.0 if (lo_done | c_lo) else 0.0
            Z[_KHI * G + ln] = tk if c_hi else Z[_KHI * G + ln]
            Z[_SPHI * G + ln] = s_prev if c_hi else Z[_SPHI * G + ln]
            Z[_SHI * G + ln] = s if c_hi else Z[_SHI * G + ln]
            Z[_HIDONE * G + ln] = 1.0 if (hi_done | c_hi) else 0.0
            Z[_SPREV * G + ln] = s if nh else s_prev
            out = abs(phi - rf) > Z[_BAND * G + ln]
            Z[_KOUT * G + ln] = tk if out & al else Z[_KOUT * G + ln]
            c_ss = in_ss & al
            lcmax = Z[_LCMAX * G + ln]
            Z[_LCMAX * G + ln] = phi if c_ss & (phi > lcmax) else lcmax
            lcmin = Z[_LCMIN * G + ln]
            Z[_LCMIN * G + ln] = phi if c_ss & (phi < lcmin) else lcmin
            sss = Z[_SSS * G + ln]
            Z[_SSS * G + ln] = sss + e if c_ss else sss
            ssut = Z[_SSUT * G + ln]
            Z[_SSUT * G + ln] = ssut + u2 if c_ss else ssut
            c_v = in_v & al
            vsh = e if v_first else Z[_VSH * G + ln]
            Z[_VSH * G + ln] = vsh if c_v else Z[_VSH * G + ln]
            de = e - vsh
            vs = Z[_VS * G + ln]
            Z[_VS * G + ln] = vs + de if c_v else vs
            vss = Z[_VSS * G + ln]
            Z[_VSS * G + ln] = vss + de * de if c_v else vss
            u2f = Z[_U2F * G + ln]
            Z[_U2F * G + ln] = u2f + u1 * u1 if al else u2f
            u2t = Z[_U2T * G + ln]
            Z[_U2T * G + ln] = u2t + u2 * u2 if al else u2t
            au1 = abs(u1)
            au2 = abs(u2)
            uat = Z[_UAT * G + ln]
            Z[_UAT * G + ln] = uat + au2 if al else uat
            umf = Z[_UMF * G + ln]
            Z[_UMF * G + ln] = au1 if (au1 > umf) & al else umf
            umt = Z[_UMT * G + ln]
            Z[_UMT * G + ln] = au2 if (au2 > umt) & al else umt
            # (an unused actuator has u = 0 and limits 0: masked by act)
            Z[_SATF * G + ln] += ((1.0 if u1 >= p1[7] else 0.0) + (1.0 if u1 <= p1[6] else 0.0)
                                  if act1 & al else 0.0)
            Z[_SATT * G + ln] += ((1.0 if u2 >= p2[7] else 0.0) + (1.0 if u2 <= p2[6] else 0.0)
                                  if act2 & al else 0.0)
            ai1 = abs(g0)
            ai2 = abs(h0)
            imf = Z[_IMF * G + ln]
            Z[_IMF * G + ln] = ai1 if (ai1 > imf) & al else imf
            imt = Z[_IMT * G + ln]
            Z[_IMT * G + ln] = ai2 if (ai2 > imt) & al else imt
            Z[_NDONE * G + ln] += 1.0 if al else 0.0
            Z[_ALIVE * G + ln] = 1.0 if al else 0.0

            # --- actuators (input disturbance after saturation)
            Z[_V1 * G + ln] = u1 + dfk
            Z[_V2 * G + ln] = u2 + dtk
        for ln in range(G):
            buf1[w1 + ln] = Z[_V1 * G + ln]
            buf2[w1 + ln] = Z[_V2 * G + ln]
        # --- plant update (a second lane loop: the delay taps read what the first wrote)
        for ln in range(G):
            x0 = Z[(_X + 0) * G + ln]
            x1 = Z[(_X + 1) * G + ln]
            x2 = Z[(_X + 2) * G + ln]
            x3 = Z[(_X + 3) * G + ln]
            x4 = Z[(_X + 4) * G + ln]
            x5 = Z[(_X + 5) * G + ln]
            x6 = Z[(_X + 6) * G + ln]
            x7 = Z[(_X + 7) * G + ln]
            a1 = buf1[ra1 + ln]
            b1 = buf1[rb1 + ln]
            a2 = buf2[ra2 + ln]
            b2 = buf2[rb2 + ln]
            n0, n1, n2, n3, n4, n5, n6, n7 = plant_rows(plant_coeffs(Z, ln, G), x0, x1, x2,
                                                        x3, x4, x5, x6, x7, a1, b1, a2, b2, m)
            Z[(_X + 0) * G + ln] = flush(n0)
            Z[(_X + 1) * G + ln] = flush(n1)
            Z[(_X + 2) * G + ln] = flush(n2)
            Z[(_X + 3) * G + ln] = flush(n3)
            Z[(_X + 4) * G + ln] = flush(n4)
            Z[(_X + 5) * G + ln] = flush(n5)
            Z[(_X + 6) * G + ln] = flush(n6)
            Z[(_X + 7) * G + ln] = flush(n7)


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def run_group(runs, mode, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma, seed, zx,
              zr, cfg, acc, pwdt, rctl, mf, uff):
    """One lane group: ``runs`` (length ``G``) are the batch indices of its lanes (padding
    lanes repeat a run; their results are not written twice differently: they are equal)."""
    nk = ref.shape[0]
    Ts = cfg[0]
    bound = cfg[1]
    rf = cfg[2]
    rlo = cfg[3]
    rhi = cfg[4]
    band = cfg[5]
    k_ss0 = np.int64(cfg[6])
    k_v0 = np.int64(cfg[7])
    k_v1 = np.int64(cfg[8])
    Z = np.zeros(_NSLOT * G)
    dmax = 0
    for ln in range(G):
        i = runs[ln]
        for c in range(NW):
            Z[c * G + ln] = W[i, WJ[c], WQ[c]]
        for c in range(P_LEN):
            Z[(_P1 + c) * G + ln] = pidp[i, 0, c]
            Z[(_P2 + c) * G + ln] = pidp[i, 1, c]
        Z[_ACT1 * G + ln] = 1.0 if active[i, 0] else 0.0
        Z[_ACT2 * G + ln] = 1.0 if active[i, 1] else 0.0
        for c in range(8):
            Z[(_X + c) * G + ln] = xinit[i, c]
        x6 = xinit[i, 6]
        ri = i if rctl.shape[0] > 1 else 0
        Z[(_F + 2) * G + ln] = rctl[ri, 0] - x6 if pidp[i, 0, 11] > 0.5 else x6
        Z[(_T + 2) * G + ln] = rctl[ri, 0] - x6 if pidp[i, 1, 11] > 0.5 else x6
        if mf.shape[0] > i and mf[i, 0] > 0.5:  # measurement filter at rest at x6
            for c in range(MF_LEN):
                Z[(_MF + c) * G + ln] = mf[i, 1 + c]
            w1r, w2r = mfilter_rest(mf[i, 2], mf[i, 3], mf[i, 4], mf[i, 5], x6)
            Z[_MW * G + ln] = w1r
            Z[(_MW + 1) * G + ln] = w2r
        Z[_SIG * G + ln] = sigma[i]
        Z[_ALIVE * G + ln] = 1.0
        phi0 = xinit[i, 0]
        amp = rf - phi0
        have_amp = amp != 0.0
        sgn = 1.0 if amp >= 0.0 else -1.0
        inv_amp = 1.0 / abs(amp) if have_amp else 0.0
        Z[_PHI0 * G + ln] = phi0
        Z[_SGNI * G + ln] = sgn * inv_amp
        Z[_BAND * G + ln] = band * abs(amp)
        acc_write(Z, _M * G + ln, G, acc_init(have_amp))
        dmax = max(dmax, dint[i, 0], dint[i, 1])
    # the group's integer delays and pair mode are uniform (run_lanes groups by them)
    i0 = runs[0]
    d1 = dint[i0, 0]
    d2 = dint[i0, 1]
    filt = mf.shape[0] > i0 and mf[i0, 0] > 0.5

    L = 2
    while dmax + 2 > L:
        L *= 2
    mask = (L - 1) & 0x3FFFFFFF  # (known >= 0 to LLVM: no negative-index wrap-around)
    buf1 = np.zeros(L * G)
    buf2 = np.zeros(L * G)
    nbuf = np.zeros(_B * G)
    rbuf = np.zeros(_B * G)
    hasff = uff.shape[1] == nk  # feedforward commands (else a (1, 1, 2) placeholder)
    fbuf = np.zeros(2 * _B * G if hasff else 1)
    tmp = np.empty(_B)
    st = np.empty(G, dtype=np.uint64)
    noisy = False
    for ln in range(G):
        st[ln] = seed[runs[ln]]
        noisy = noisy or sigma[runs[ln]] > 0.0
    for k0 in range(0, nk, _B):
        k1 = min(nk, k0 + _B)
        if noisy:
            for ln in range(G):
                if sigma[runs[ln]] > 0.0:
                    st[ln] = fill_normals(st[ln], tmp, zx, zr)
                    for j in range(_B):
                        nbuf[j * G + ln] = tmp[j]
        for ln in range(G):
            ri = runs[ln] if rctl.shape[0] > 1 else 0
            for j in range(k1 - k0):
                rbuf[j * G + ln] = rctl[ri, k0 + j]
        if hasff:
            for ln in range(G):
                fi = runs[ln] if uff.shape[0] > 1 else 0
                for j in range(k1 - k0):
                    fbuf[2 * j * G + ln] = uff[fi, k0 + j, 0]
                    fbuf[(2 * j + 1) * G + ln] = uff[fi, k0 + j, 1]
        # (hasff a runtime flag, not a literal: three inlined copies of the loop, not six,
        # halve the cold-start compile; without feedforward fbuf is never read)
        if mode == 1:
            lane_steps(1, hasff, Z, buf1, buf2, nbuf, rbuf, fbuf, ref, dfin, dthr, mdis, k0, k1,
                       mask, d1, d2, bound, rf, rlo, rhi, k_ss0, k_v0, k_v1, filt)
        elif mode == 2:
            lane_steps(2, hasff, Z, buf1, buf2, nbuf, rbuf, fbuf, ref, dfin, dthr, mdis, k0, k1,
                       mask, d1, d2, bound, rf, rlo, rhi, k_ss0, k_v0, k_v1, filt)
        else:
            lane_steps(0, hasff, Z, buf1, buf2, nbuf, rbuf, fbuf, ref, dfin, dthr, mdis, k0, k1,
                       mask, d1, d2, bound, rf, rlo, rhi, k_ss0, k_v0, k_v1, filt)
        # all lanes stopped: the rest of the run changes nothing
        done = True
        for ln in range(G):
            done = done and Z[_ALIVE * G + ln] < 0.5
        if done:
            break
    for ln in range(G):
        i = runs[ln]
        a = acc[i]
        acc_store(a, acc_read(Z, _M * G + ln, G), Z[_ALIVE * G + ln] < 0.5, Z[_PHI0 * G + ln],
                  Z[(_F + 0) * G + ln], Z[(_T + 0) * G + ln], Ts, rf, rlo, rhi, k_ss0, k_v0,
                  k_v1)
        a[A_VALVE] = 0.0  # continuous valve
        a[A_FIRE] = 0.0
        a[A_ON] = 0 * pwdt  # (what run_one writes for a continuous valve)
        a[A_MINP] = np.inf


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _run_groups(groups, modes, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma,
                seed, zx, zr, cfg, acc, pwdt, rctl, mf, uff):
    for g in nb.prange(groups.shape[0]):
        run_group(groups[g], modes[g], W, dint, pidp, active, xinit, ref, dfin, dthr, mdis,
                  sigma, seed, zx, zr, cfg, acc, pwdt, rctl, mf, uff)


def pair_modes(pidp: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per run: 0 (independent channels), 1 (fin holds the pair's integral) or 2 (thruster),
    chosen as :func:`gpcpid.sim.kernel.run_one` does."""
    both = active[:, 0] & active[:, 1]
    return np.where(both & (pidp[:, 0, 13] > 0.0), 1,
                    np.where(both & (pidp[:, 1, 13] > 0.0), 2, 0)).astype(np.int64)


def filter_flags(mf: np.ndarray | None, n: int) -> np.ndarray:
    """Per run: 1 where it has a measurement filter (``mf[i, 0] = 1``), else 0."""
    out = np.zeros(n, dtype=np.int64)
    if mf is not None and mf.shape[0] == n:
        out[:] = mf[:, 0] > 0.5
    return out


def group_keys(dint: np.ndarray, pidp: np.ndarray, active: np.ndarray,
               mf: np.ndarray | None = None) -> np.ndarray:
    """Per run, what a lane group must share: the integer delays, the pair mode and whether
    it has a measurement filter."""
    return np.stack([dint[:, 0], dint[:, 1], pair_modes(pidp, active),
                     filter_flags(mf, dint.shape[0])], axis=1)


def make_groups(dint: np.ndarray, pidp: np.ndarray, active: np.ndarray, lanes: int = G,
                mf: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pack runs into lane groups of ``lanes``: the runs that share integer delays, pair
    mode and measurement filter flag (:func:`group_keys`), in batch order, the last group of
    each padded with its first run. Returns ``(groups (ng, lanes) int64, modes (ng,)
    int64)``, ``modes`` the groups' pair modes (:func:`pair_modes`)."""
    modes = pair_modes(pidp, active)
    key = group_keys(dint, pidp, active, mf)
    if np.all(key == key[:1]):  # the usual case: one kind of run
        uniq, inv = key[:1], np.zeros(key.shape[0], dtype=np.int64)
    else:
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    groups: list[np.ndarray] = []
    gmodes: list[int] = []
    for u in range(uniq.shape[0]):
        idx = np.nonzero(inv == u)[0]
        for a in range(0, idx.size, lanes):
            g = idx[a:a + lanes]
            if g.size < lanes:
                g = np.concatenate([g, np.full(lanes - g.size, g[0])])
            groups.append(g)
            gmodes.append(int(modes[g[0]]))
    if not groups:
        return np.zeros((0, lanes), dtype=np.int64), np.zeros(0, dtype=np.int64)
    return (np.ascontiguousarray(np.stack(groups), dtype=np.int64),
            np.array(gmodes, dtype=np.int64))


def run_lanes(W: np.ndarray, dint: np.ndarray, pidp: np.ndarray, active: np.ndarray,
              x0: np.ndarray, ref: np.ndarray, dfin: np.ndarray, dthr: np.ndarray,
              mdis: np.ndarray, sigma: np.ndarray, seed: np.ndarray, zx: np.ndarray,
              zr: np.ndarray, cfg: np.ndarray, acc: np.ndarray, rctl: np.ndarray,
              pwdt: float = 0.0, *, groups: np.ndarray | None = None,
              mf: np.ndarray | None = None, uff: np.ndarray | None = None) -> None:
    """Every run of a continuous-valve batch on the lane kernel; writes ``acc``
    (``(nrun, len(ACC))``) in place. Arguments as for :func:`gpcpid.sim.kernel.run_batch`;
    ``pwdt`` is ``pwp[0, 9]`` (``run_one`` writes ``0 * pwdt`` as a continuous valve's
    on-time). ``groups`` (``(ng, G)`` batch indices; the runs of a group must share what
    :func:`make_groups` groups by; padding lanes repeat a run of the group) overrides the packing of
    :func:`make_groups` (tests use it to show that the grouping does not matter). ``mf``: the
    measurement filters (:class:`gpcpid.sim.layout.KernelBatch`; None: no run has one);
    ``uff`` the feedforward commands (``(1 or nrun, nk, 2)``; None: none)."""
    mf = np.zeros((1, MF_COLS)) if mf is None else np.ascontiguousarray(mf, dtype=float)
    uff = np.zeros((1, 1, 2)) if uff is None else np.ascontiguousarray(uff, dtype=float)
    if groups is None:
        groups, modes = make_groups(dint, pidp, active, mf=mf)
    else:
        groups = np.ascontiguousarray(groups, dtype=np.int64)
        if groups.ndim != 2 or groups.shape[1] != G:
            raise ValueError(f"groups must have shape (ng, {G})")
        modes = pair_modes(pidp, active)[groups[:, 0]]
        key = group_keys(dint, pidp, active, mf)
        for g in groups:
            if np.any(key[g] != key[g[0]]):
                raise ValueError("the runs of a lane group must share integer delays, "
                                 "pair mode and measurement filter flag")
    _run_groups(groups, modes, W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed,
                zx, zr, cfg, acc, float(pwdt), rctl, mf, uff)


def supports(batch: KernelBatch) -> bool:
    """Whether :func:`run_lanes` implements ``batch``: no traces (``record=False``), a
    continuous thruster valve (no PWPF row), PID controllers only (no state-space block), the
    accumulator, parameter and plant layouts this kernel reads, and at least
    :data:`MIN_RUNS` runs (feedforward commands, ``uff``, are read like the controllers'
    reference).
    Anything else goes to the scalar kernel (:func:`run`)."""
    if not isinstance(batch, KernelBatch):
        return False
    n = batch.n
    return bool(not batch.record and batch.ssk is None and n >= MIN_RUNS
                and batch.acc.shape == (n, len(ACC)) and batch.pidp.shape[1:] == (2, P_LEN)
                and batch.W.shape[1:] == (NZ, NX) and not np.any(batch.pwp[:n, 0] > 0.5))


def run(batch: KernelBatch) -> None:
    """Run ``batch`` (same results bit for bit whatever its size or grouping): the lane kernel
    where :func:`supports` says so, the scalar kernel (:func:`gpcpid.sim.kernel.run`)
    otherwise."""
    if supports(batch):
        b = batch
        run_lanes(b.W, b.dint, b.pidp, b.active, b.x0, b.ref, b.dfin, b.dthr, b.mdis, b.sigma,
                  b.seed, b.zx, b.zr, b.cfg, b.acc, b.rctl, float(b.pwp[0, 9]), mf=b.mf,
                  uff=b.uff)
    else:
        kern.run(batch)
