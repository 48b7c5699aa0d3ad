"""SIMD lane-group kernel of the closed-loop simulator (batches without traces).

The same loop as :func:`gpcpid.sim.kernel._run_one`, restructured so that LLVM vectorises it
*across runs*: runs are packed in groups of :data:`G` lanes, every per-run quantity (plant
coefficients, PID parameters and states, accumulators) lives in a structure-of-arrays block
``Z[slot * G + lane]``, and each sample ``k`` is a few passes over the lanes whose bodies have
no branches (all the kernel's conditions are per-lane selects): a copy-in of the noise sample
and the controllers' reference, the PID and streaming metrics, a copy-out of the actuator
inputs to the delay lines, the plant update. The two big loops compile to packed AVX
instructions (one vector of runs per instruction).

Equations and exactness:

* the per-lane arithmetic is the very code of :func:`gpcpid.control.pid.pid_update` /
  :func:`gpcpid.control.pid.pair_update` (inlined, as in ``_run_one``) and the plant update with the
  same parenthesisation, under the same flags (``fastmath={"contract"}``,
  ``error_model="numpy"``);
* a run's numbers never depend on its batch, group or lane (bit for bit): lanes do not
  interact, and runs are grouped by *structure* only (pair mode, integer delays), each group
  padded with copies of its first run whose results are equal;
* they are equal to ``_run_one``'s to rounding, not bit for bit: LLVM fuses multiply-adds
  (FMA contraction) differently in scalar and in packed code (``docs/performance.md``,
  ``benchmarks/fma_contraction.py``), hence :mod:`gpcpid.sim.simulate` uses this kernel for every
  call without traces, of any size, so that a run's metrics never depend on its batch;
* where ``_run_one`` stops a diverged run, a lane keeps computing with a cleared ``alive``
  flag that freezes every accumulator and both integrators (so the outputs are those of the
  sample before the divergence);
* the rise-time interpolation (two divisions) is evaluated once after the loop from the
  crossing sample and the two normalised responses around it (the same expression);
* the measurement noise comes from each run's own stream (:func:`gpcpid.sim.kernel._fill_normals`,
  the same numbers in the same order as ``_run_one``), :data:`_B` normals at a time;
* the pair mode (which channel holds the shared integral) is per group, compiled as three
  branch-free variants of the lane loop.

:func:`run_batch` has the signature of :func:`gpcpid.sim.kernel.run_batch` and hands what this
kernel does not implement (traces, an on/off PWPF valve, another argument list or accumulator
layout of ``_kernel``) to ``_kernel``.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

import gpcpid.sim.kernel as kern
from gpcpid.control.pid import P_LEN, pair_update, pid_update

__all__ = ["MIN_RUNS", "G", "make_groups", "pair_modes", "run_batch", "run_lanes", "supports"]

G = 32  # lanes per group
MIN_RUNS = 1  # smallest batch this kernel takes
_TINY = kern._TINY
# the accumulator layout this kernel writes, and the arguments of kern.run_batch it takes
_ACC_NAMES = ("sum_abs_e", "sum_sq_e", "sum_k_abs_e", "max_s", "t_lo", "t_hi", "k_last_out",
              "ss_sum", "ss_n", "var_shift", "var_sum", "var_sumsq", "var_n",
              "u2_fin", "u2_thr", "umax_fin", "umax_thr", "sat_fin", "sat_thr",
              "n_steps", "diverged", "phi0", "amp", "int_fin", "int_thr", "intmax_fin",
              "intmax_thr", "uabs_thr", "ss_uthr", "lc_max", "lc_min", "valve", "fire_thr",
              "on_thr", "minpulse_thr")
_NARGS = 22
_B = 64  # samples per block of noise and controller reference (any size gives the same run)

# ---- slots of the per-group structure-of-arrays block Z (float64, Z[slot * G + lane])
# plant coefficients (the non-zero pattern of W, in _run_one's order)
_WIDX = ((0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (8, 0), (9, 0), (10, 0), (11, 0),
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
_NW = len(_WIDX)  # 64
_WJ = np.array([j for j, _ in _WIDX], dtype=np.int64)
_WQ = np.array([q for _, q in _WIDX], dtype=np.int64)
_P1 = _NW  # fin PID parameters (14)
_P2 = _P1 + P_LEN  # thruster PID parameters (14)
_X = _P2 + P_LEN  # plant state (8)
_F = _X + 8  # fin PID state (5)
_T = _F + 5  # thruster PID state (5)
(_ACT1, _ACT2, _SIG, _ALIVE, _PHI0, _SGNI, _BAND, _SPREV, _MAXS, _KLO, _SPLO, _SLO, _KHI,
 _SPHI, _SHI, _LODONE, _HIDONE, _KOUT, _SABS, _SSQ, _SKABS, _SSS, _VSH, _VS, _VSS, _U2F,
 _U2T, _UMF, _UMT, _SATF, _SATT, _IMF, _IMT, _UAT, _SSUT, _NDONE, _LCMAX,
 _LCMIN, _NOISE, _RC, _V1, _V2) = range(_T + 5, _T + 47)
_NSLOT = _T + 47


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _steps(PAIR, Z, buf1, buf2, nbuf, rbuf, ref, dfin, dthr, mdis, k0, k1, mask, d1, d2,
           bound, rf, rlo, rhi, k_ss0, k_v0, k_v1):
    """Samples ``k0 <= k < k1`` of one lane group. ``PAIR`` (a literal at every call site):
    0 = independent channels, 1 = fin holds the pair's integral, 2 = the thruster does.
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
        # without run-time alias checks; small copy loops bring the noise sample and the
        # controllers' reference in and take the actuator inputs to the delay lines; the
        # plant loop reads the delay lines)
        nb0 = kb * G
        for ln in range(G):
            Z[_NOISE * G + ln] = nbuf[nb0 + ln]
            Z[_RC * G + ln] = rbuf[nb0 + ln]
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
            sig = Z[_SIG * G + ln]
            ym = ymc + sig * Z[_NOISE * G + ln] if sig > 0.0 else ymc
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
            if PAIR == 1:
                u1, g0, g1, g2, g3, g4, u2, h0, h1, h2, h3, h4 = pair_update(
                    p1, f0, f1, f2, f3, f4, p2, t0, t1, t2, t3, t4, rc, ym)
            elif PAIR == 2:
                u2, h0, h1, h2, h3, h4, u1, g0, g1, g2, g3, g4 = pair_update(
                    p2, t0, t1, t2, t3, t4, p1, f0, f1, f2, f3, f4, rc, ym)
            else:
                v1, g0, g1, g2, g3, g4 = pid_update(p1, f0, f1, f2, f3, f4, rc, ym)
                v2, h0, h1, h2, h3, h4 = pid_update(p2, t0, t1, t2, t3, t4, rc, ym)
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

            # --- streaming metrics (as _run_one; every update gated by al)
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
            w0_0 = Z[0 * G + ln]
            w1_0 = Z[1 * G + ln]
            w2_0 = Z[2 * G + ln]
            w3_0 = Z[3 * G + ln]
            w4_0 = Z[4 * G + ln]
            w5_0 = Z[5 * G + ln]
            w8_0 = Z[6 * G + ln]
            w9_0 = Z[7 * G + ln]
            w10_0 = Z[8 * G + ln]
            w11_0 = Z[9 * G + ln]
            w12_0 = Z[10 * G + ln]
            w0_1 = Z[11 * G + ln]
            w1_1 = Z[12 * G + ln]
            w2_1 = Z[13 * G + ln]
            w3_1 = Z[14 * G + ln]
            w4_1 = Z[15 * G + ln]
            w5_1 = Z[16 * G + ln]
            w8_1 = Z[17 * G + ln]
            w9_1 = Z[18 * G + ln]
            w10_1 = Z[19 * G + ln]
            w11_1 = Z[20 * G + ln]
            w12_1 = Z[21 * G + ln]
            w2_2 = Z[22 * G + ln]
            w3_2 = Z[23 * G + ln]
            w8_2 = Z[24 * G + ln]
            w9_2 = Z[25 * G + ln]
            w2_3 = Z[26 * G + ln]
            w3_3 = Z[27 * G + ln]
            w8_3 = Z[28 * G + ln]
            w9_3 = Z[29 * G + ln]
            w4_4 = Z[30 * G + ln]
            w5_4 = Z[31 * G + ln]
            w10_4 = Z[32 * G + ln]
            w11_4 = Z[33 * G + ln]
            w4_5 = Z[34 * G + ln]
            w5_5 = Z[35 * G + ln]
            w10_5 = Z[36 * G + ln]
            w11_5 = Z[37 * G + ln]
            w0_6 = Z[38 * G + ln]
            w1_6 = Z[39 * G + ln]
            w2_6 = Z[40 * G + ln]
            w3_6 = Z[41 * G + ln]
            w4_6 = Z[42 * G + ln]
            w5_6 = Z[43 * G + ln]
            w6_6 = Z[44 * G + ln]
            w7_6 = Z[45 * G + ln]
            w8_6 = Z[46 * G + ln]
            w9_6 = Z[47 * G + ln]
            w10_6 = Z[48 * G + ln]
            w11_6 = Z[49 * G + ln]
            w12_6 = Z[50 * G + ln]
            w0_7 = Z[51 * G + ln]
            w1_7 = Z[52 * G + ln]
            w2_7 = Z[53 * G + ln]
            w3_7 = Z[54 * G + ln]
            w4_7 = Z[55 * G + ln]
            w5_7 = Z[56 * G + ln]
            w6_7 = Z[57 * G + ln]
            w7_7 = Z[58 * G + ln]
            w8_7 = Z[59 * G + ln]
            w9_7 = Z[60 * G + ln]
            w10_7 = Z[61 * G + ln]
            w11_7 = Z[62 * G + ln]
            w12_7 = Z[63 * G + ln]
            n0 = ((((w0_0 * x0 + w1_0 * x1) + (w2_0 * x2 + w3_0 * x3)) + ((w4_0 * x4 + w5_0 * x5)
                  + (w8_0 * a1 + w9_0 * b1))) + ((w10_0 * a2 + w11_0 * b2) + w12_0 * m))
            n1 = ((((w0_1 * x0 + w1_1 * x1) + (w2_1 * x2 + w3_1 * x3)) + ((w4_1 * x4 + w5_1 * x5)
                  + (w8_1 * a1 + w9_1 * b1))) + ((w10_1 * a2 + w11_1 * b2) + w12_1 * m))
            n2 = ((w2_2 * x2 + w3_2 * x3) + (w8_2 * a1 + w9_2 * b1))
            n3 = ((w2_3 * x2 + w3_3 * x3) + (w8_3 * a1 + w9_3 * b1))
            n4 = ((w4_4 * x4 + w5_4 * x5) + (w10_4 * a2 + w11_4 * b2))
            n5 = ((w4_5 * x4 + w5_5 * x5) + (w10_5 * a2 + w11_5 * b2))
            n6 = ((((w0_6 * x0 + w1_6 * x1) + (w2_6 * x2 + w3_6 * x3)) + ((w4_6 * x4 + w5_6 * x5)
                  + (w6_6 * x6 + w7_6 * x7))) + (((w8_6 * a1 + w9_6 * b1)
                  + (w10_6 * a2 + w11_6 * b2)) + w12_6 * m))
            n7 = ((((w0_7 * x0 + w1_7 * x1) + (w2_7 * x2 + w3_7 * x3)) + ((w4_7 * x4 + w5_7 * x5)
                  + (w6_7 * x6 + w7_7 * x7))) + (((w8_7 * a1 + w9_7 * b1)
                  + (w10_7 * a2 + w11_7 * b2)) + w12_7 * m))
            Z[(_X + 0) * G + ln] = 0.0 if abs(n0) < _TINY else n0
            Z[(_X + 1) * G + ln] = 0.0 if abs(n1) < _TINY else n1
            Z[(_X + 2) * G + ln] = 0.0 if abs(n2) < _TINY else n2
            Z[(_X + 3) * G + ln] = 0.0 if abs(n3) < _TINY else n3
            Z[(_X + 4) * G + ln] = 0.0 if abs(n4) < _TINY else n4
            Z[(_X + 5) * G + ln] = 0.0 if abs(n5) < _TINY else n5
            Z[(_X + 6) * G + ln] = 0.0 if abs(n6) < _TINY else n6
            Z[(_X + 7) * G + ln] = 0.0 if abs(n7) < _TINY else n7


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def _group(runs, mode, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma, seed, zx,
           zr, cfg, acc, pwdt, rctl):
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
        for c in range(_NW):
            Z[c * G + ln] = W[i, _WJ[c], _WQ[c]]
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
        Z[_MAXS * G + ln] = -np.inf
        Z[_KLO * G + ln] = -1.0
        Z[_KHI * G + ln] = -1.0
        Z[_LODONE * G + ln] = 0.0 if have_amp else 1.0
        Z[_HIDONE * G + ln] = 0.0 if have_amp else 1.0
        Z[_KOUT * G + ln] = -1.0
        Z[_LCMAX * G + ln] = -np.inf
        Z[_LCMIN * G + ln] = np.inf
        dmax = max(dmax, dint[i, 0], dint[i, 1])
    # the group's integer delays and pair mode are uniform (run_lanes groups by them)
    i0 = runs[0]
    d1 = dint[i0, 0]
    d2 = dint[i0, 1]

    L = 2
    while dmax + 2 > L:
        L *= 2
    mask = (L - 1) & 0x3FFFFFFF  # (known >= 0 to LLVM: no negative-index wrap-around)
    buf1 = np.zeros(L * G)
    buf2 = np.zeros(L * G)
    nbuf = np.zeros(_B * G)
    rbuf = np.zeros(_B * G)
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
                    st[ln] = kern._fill_normals(st[ln], tmp, zx, zr)
                    for j in range(_B):
                        nbuf[j * G + ln] = tmp[j]
        for ln in range(G):
            ri = runs[ln] if rctl.shape[0] > 1 else 0
            for j in range(k1 - k0):
                rbuf[j * G + ln] = rctl[ri, k0 + j]
        if mode == 1:
            _steps(1, Z, buf1, buf2, nbuf, rbuf, ref, dfin, dthr, mdis, k0, k1, mask, d1, d2,
                   bound, rf, rlo, rhi, k_ss0, k_v0, k_v1)
        elif mode == 2:
            _steps(2, Z, buf1, buf2, nbuf, rbuf, ref, dfin, dthr, mdis, k0, k1, mask, d1, d2,
                   bound, rf, rlo, rhi, k_ss0, k_v0, k_v1)
        else:
            _steps(0, Z, buf1, buf2, nbuf, rbuf, ref, dfin, dthr, mdis, k0, k1, mask, d1, d2,
                   bound, rf, rlo, rhi, k_ss0, k_v0, k_v1)
        # all lanes stopped: the rest of the run changes nothing
        done = True
        for ln in range(G):
            done = done and Z[_ALIVE * G + ln] < 0.5
        if done:
            break
    for ln in range(G):
        i = runs[ln]
        a = acc[i]
        n_done = np.int64(Z[_NDONE * G + ln])
        a[0] = Z[_SABS * G + ln]
        a[1] = Z[_SSQ * G + ln]
        a[2] = Z[_SKABS * G + ln]
        a[3] = Z[_MAXS * G + ln]
        for which in range(2):
            kc = np.int64(Z[(_KLO if which == 0 else _KHI) * G + ln])
            sp = Z[(_SPLO if which == 0 else _SPHI) * G + ln]
            sc = Z[(_SLO if which == 0 else _SHI) * G + ln]
            lev = rlo if which == 0 else rhi
            if kc < 0:
                tc = np.nan
            else:
                tc = Ts * kc if kc == 0 else Ts * (kc - 1 + (lev - sp) / (sc - sp))
            a[4 + which] = tc
        a[6] = Z[_KOUT * G + ln]
        a[7] = Z[_SSS * G + ln]
        a[8] = max(0, n_done - k_ss0)
        a[9] = Z[_VSH * G + ln]
        a[10] = Z[_VS * G + ln]
        a[11] = Z[_VSS * G + ln]
        a[12] = max(0, min(n_done, k_v1) - k_v0)
        a[13] = Z[_U2F * G + ln]
        a[14] = Z[_U2T * G + ln]
        a[15] = Z[_UMF * G + ln]
        a[16] = Z[_UMT * G + ln]
        a[17] = Z[_SATF * G + ln]
        a[18] = Z[_SATT * G + ln]
        a[19] = n_done
        a[20] = 0.0 if Z[_ALIVE * G + ln] > 0.5 else 1.0
        a[21] = Z[_PHI0 * G + ln]
        a[22] = rf - Z[_PHI0 * G + ln]
        a[23] = Z[(_F + 0) * G + ln]
        a[24] = Z[(_T + 0) * G + ln]
        a[25] = Z[_IMF * G + ln]
        a[26] = Z[_IMT * G + ln]
        a[27] = Z[_UAT * G + ln]
        a[28] = Z[_SSUT * G + ln]
        a[29] = Z[_LCMAX * G + ln]
        a[30] = Z[_LCMIN * G + ln]
        a[31] = 0.0  # continuous valve
        a[32] = 0.0
        a[33] = 0 * pwdt  # (what _run_one writes for a continuous valve)
        a[34] = np.inf


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _run_groups(groups, modes, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma,
                seed, zx, zr, cfg, acc, pwdt, rctl):
    for g in nb.prange(groups.shape[0]):
        _group(groups[g], modes[g], W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma,
               seed, zx, zr, cfg, acc, pwdt, rctl)


def pair_modes(pidp: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per run: 0 (independent channels), 1 (fin holds the pair's integral) or 2 (thruster),
    chosen as :func:`gpcpid.sim.kernel._run_one` does."""
    both = active[:, 0] & active[:, 1]
    return np.where(both & (pidp[:, 0, 13] > 0.0), 1,
                    np.where(both & (pidp[:, 1, 13] > 0.0), 2, 0)).astype(np.int64)


def _group_keys(dint: np.ndarray, pidp: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per run, what a lane group must share: the integer delays and the pair mode."""
    return np.stack([dint[:, 0], dint[:, 1], pair_modes(pidp, active)], axis=1)


def make_groups(dint: np.ndarray, pidp: np.ndarray, active: np.ndarray, lanes: int = G
                ) -> tuple[np.ndarray, np.ndarray]:
    """Pack runs into lane groups of ``lanes``: the runs that share integer delays and pair
    mode (:func:`_group_keys`), in batch order, the last group of each padded with its first
    run. Returns ``(groups (ng, lanes) int64, modes (ng,) int64)``,
    ``modes`` the groups' pair modes (:func:`pair_modes`)."""
    modes = pair_modes(pidp, active)
    key = _group_keys(dint, pidp, active)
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
              pwdt: float = 0.0, *, groups: np.ndarray | None = None) -> None:
    """Every run of a continuous-valve batch on the lane kernel; writes ``acc``
    (``(nrun, len(ACC))``) in place. Arguments as for :func:`gpcpid.sim.kernel.run_batch`;
    ``pwdt`` is ``pwp[0, 9]`` (``_run_one`` writes ``0 * pwdt`` as a continuous valve's
    on-time). ``groups`` (``(ng, G)`` batch indices; the runs of a group must share what
    :func:`make_groups` groups by; padding lanes repeat a run of the group) overrides the packing of
    :func:`make_groups` (tests use it to show that the grouping does not matter)."""
    if groups is None:
        groups, modes = make_groups(dint, pidp, active)
    else:
        groups = np.ascontiguousarray(groups, dtype=np.int64)
        if groups.ndim != 2 or groups.shape[1] != G:
            raise ValueError(f"groups must have shape (ng, {G})")
        modes = pair_modes(pidp, active)[groups[:, 0]]
        key = _group_keys(dint, pidp, active)
        for g in groups:
            if np.any(key[g] != key[g[0]]):
                raise ValueError("the runs of a lane group must share integer delays and "
                                 "pair mode")
    _run_groups(groups, modes, W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed,
                zx, zr, cfg, acc, float(pwdt), rctl)


def supports(args: tuple[Any, ...]) -> bool:
    """Whether :func:`run_lanes` implements this call of ``_kernel.run_batch``: the
    arguments and accumulator layout of the kernel it was written for (``_kernel.ACC`` as
    :data:`_ACC_NAMES`), no traces (``record=False``), a continuous thruster valve (no PWPF
    row), and at least :data:`MIN_RUNS` runs. Anything else goes to ``_kernel.run_batch``."""
    if len(args) != _NARGS or tuple(kern.ACC) != _ACC_NAMES:
        return False
    W, pidp, record, acc, pwp = args[0], args[2], args[14], args[16], args[17]
    n = W.shape[0]
    return bool(not record and n >= MIN_RUNS and acc.shape == (n, len(_ACC_NAMES))
                and pidp.shape[1:] == (2, P_LEN) and W.shape[1:] == (kern.NZ, kern.NX)
                and not np.any(pwp[:n, 0] > 0.5))


def run_batch(*args: Any) -> None:
    """Drop-in for :func:`gpcpid.sim.kernel.run_batch` (same arguments, same results bit for
    bit): the lane kernel where :func:`supports` says so, ``_kernel.run_batch`` otherwise."""
    if supports(args):
        (W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg, _rec,
         _tr, acc, pwp, _g, _ds, _ct, rctl) = args
        run_lanes(W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
                  acc, rctl, float(pwp[0, 9]))
    elif args[0].shape[0] == 1:
        kern.run_serial(*args)  # one run stays on the calling thread
    else:
        kern.run_batch(*args)
