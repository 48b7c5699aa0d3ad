"""The loop's equations that both kernels run (:mod:`gpcpid.sim.kernel`, one run at a time,
and :mod:`gpcpid.sim.lanes`, across lane groups): the plant update and the per-sample metric
accumulators (whose equations the lane kernel restates in place, see :func:`accumulate`; it
uses :func:`acc_init`, :func:`acc_read`, :func:`acc_store` around its loop). All are
``inline="always"``: numba inlines them into the calling kernel, which compiles them under its
own flags, so the arithmetic (operation order, FMA contraction) is the kernel's as if written
in place.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gpcpid.sim.layout import (
    A_AMP,
    A_DIV,
    A_IF,
    A_IMF,
    A_IMT,
    A_IT,
    A_KOUT,
    A_LCMAX,
    A_LCMIN,
    A_MAXS,
    A_NST,
    A_PHI0,
    A_SABS,
    A_SATF,
    A_SATT,
    A_SKABS,
    A_SSN,
    A_SSQ,
    A_SSS,
    A_SSUT,
    A_TLO,
    A_U2F,
    A_U2T,
    A_UAT,
    A_UMF,
    A_UMT,
    A_VN,
    A_VS,
    A_VSH,
    A_VSS,
    TINY,
)

__all__ = ["ACC_STATE", "NM", "acc_init", "acc_read", "acc_store", "acc_write", "accumulate",
           "flush", "plant_coeffs", "plant_rows"]


@nb.njit(inline="always")
def plant_coeffs(a, o, s):
    """The plant update's coefficients (the non-zero entries of a run's ``W`` in the order
    :data:`gpcpid.sim.layout.WIDX`) as a tuple, read from ``a[o + c * s]``, ``c < NW``."""
    return (a[o], a[o + s], a[o + 2 * s], a[o + 3 * s], a[o + 4 * s], a[o + 5 * s], a[o + 6 * s],
            a[o + 7 * s], a[o + 8 * s], a[o + 9 * s], a[o + 10 * s], a[o + 11 * s], a[o + 12 * s],
            a[o + 13 * s], a[o + 14 * s], a[o + 15 * s], a[o + 16 * s], a[o + 17 * s],
            a[o + 18 * s], a[o + 19 * s], a[o + 20 * s], a[o + 21 * s], a[o + 22 * s],
            a[o + 23 * s], a[o + 24 * s], a[o + 25 * s], a[o + 26 * s], a[o + 27 * s],
            a[o + 28 * s], a[o + 29 * s], a[o + 30 * s], a[o + 31 * s], a[o + 32 * s],
            a[o + 33 * s], a[o + 34 * s], a[o + 35 * s], a[o + 36 * s], a[o + 37 * s],
            a[o + 38 * s], a[o + 39 * s], a[o + 40 * s], a[o + 41 * s], a[o + 42 * s],
            a[o + 43 * s], a[o + 44 * s], a[o + 45 * s], a[o + 46 * s], a[o + 47 * s],
            a[o + 48 * s], a[o + 49 * s], a[o + 50 * s], a[o + 51 * s], a[o + 52 * s],
            a[o + 53 * s], a[o + 54 * s], a[o + 55 * s], a[o + 56 * s], a[o + 57 * s],
            a[o + 58 * s], a[o + 59 * s], a[o + 60 * s], a[o + 61 * s], a[o + 62 * s],
            a[o + 63 * s])


@nb.njit(inline="always")
def plant_rows(w, x0, x1, x2, x3, x4, x5, x6, x7, a1, b1, a2, b2, m):
    """``x[k+1]`` before the flush: ``sum_j W[j] z[j]`` over the non-zero pattern, with
    ``w = plant_coeffs(...)``, the state ``x0..x7``, the delay taps ``a1, b1`` (fin: inputs
    ``k-d1``, ``k-d1-1``), ``a2, b2`` (thruster) and the disturbance moment ``m``. The
    parenthesisation is part of the result (bit for bit)."""
    (w0_0, w1_0, w2_0, w3_0, w4_0, w5_0, w8_0, w9_0, w10_0, w11_0, w12_0, w0_1, w1_1, w2_1, w3_1,
     w4_1, w5_1, w8_1, w9_1, w10_1, w11_1, w12_1, w2_2, w3_2, w8_2, w9_2, w2_3, w3_3, w8_3, w9_3,
     w4_4, w5_4, w10_4, w11_4, w4_5, w5_5, w10_5, w11_5, w0_6, w1_6, w2_6, w3_6, w4_6, w5_6, w6_6,
     w7_6, w8_6, w9_6, w10_6, w11_6, w12_6, w0_7, w1_7, w2_7, w3_7, w4_7, w5_7, w6_7, w7_7, w8_7,
     w9_7, w10_7, w11_7, w12_7) = w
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
    return n0, n1, n2, n3, n4, n5, n6, n7


@nb.njit(inline="always")
def flush(v):
    """States decaying to exactly 0 (rates of a settled actuator, sensor, body) would turn
    subnormal, where arithmetic is ~100x slower: ``|v| < 1e-290`` becomes 0 (NaN is kept)."""
    return 0.0 if abs(v) < TINY else v


# ---- the metric accumulators: one tuple ``m`` per run, in the order of ACC_STATE
ACC_STATE = ("sabs", "ssq", "skabs", "max_s", "klo", "splo", "slo", "lodone", "khi", "sphi",
             "shi", "hidone", "s_prev", "kout", "lcmax", "lcmin", "sss", "ssut", "vsh", "vs",
             "vss", "u2f", "u2t", "uat", "umf", "umt", "satf", "satt", "imf", "imt", "ndone")
NM = len(ACC_STATE)


@nb.njit(inline="always")
def acc_init(have_amp):
    """The accumulators before the first sample (``have_amp``: the step has an amplitude;
    without one the rise-time crossings count as done)."""
    done = 0.0 if have_amp else 1.0
    return (0.0, 0.0, 0.0, -np.inf, -1.0, 0.0, 0.0, done, -1.0, 0.0, 0.0, done, 0.0, -1.0,
            -np.inf, np.inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0)


@nb.njit(inline="always")
def acc_read(a, o, s):
    """The accumulator tuple stored at ``a[o + c * s]``, ``c < NM`` (the lane kernel's)."""
    return (a[o], a[o + s], a[o + 2 * s], a[o + 3 * s], a[o + 4 * s], a[o + 5 * s], a[o + 6 * s],
            a[o + 7 * s], a[o + 8 * s], a[o + 9 * s], a[o + 10 * s], a[o + 11 * s], a[o + 12 * s],
            a[o + 13 * s], a[o + 14 * s], a[o + 15 * s], a[o + 16 * s], a[o + 17 * s],
            a[o + 18 * s], a[o + 19 * s], a[o + 20 * s], a[o + 21 * s], a[o + 22 * s],
            a[o + 23 * s], a[o + 24 * s], a[o + 25 * s], a[o + 26 * s], a[o + 27 * s],
            a[o + 28 * s], a[o + 29 * s], a[o + 30 * s])


@nb.njit(inline="always")
def acc_write(a, o, s, m):
    """Store the accumulator tuple at ``a[o + c * s]``."""
    a[o] = m[0]
    a[o + s] = m[1]
    a[o + 2 * s] = m[2]
    a[o + 3 * s] = m[3]
    a[o + 4 * s] = m[4]
    a[o + 5 * s] = m[5]
    a[o + 6 * s] = m[6]
    a[o + 7 * s] = m[7]
    a[o + 8 * s] = m[8]
    a[o + 9 * s] = m[9]
    a[o + 10 * s] = m[10]
    a[o + 11 * s] = m[11]
    a[o + 12 * s] = m[12]
    a[o + 13 * s] = m[13]
    a[o + 14 * s] = m[14]
    a[o + 15 * s] = m[15]
    a[o + 16 * s] = m[16]
    a[o + 17 * s] = m[17]
    a[o + 18 * s] = m[18]
    a[o + 19 * s] = m[19]
    a[o + 20 * s] = m[20]
    a[o + 21 * s] = m[21]
    a[o + 22 * s] = m[22]
    a[o + 23 * s] = m[23]
    a[o + 24 * s] = m[24]
    a[o + 25 * s] = m[25]
    a[o + 26 * s] = m[26]
    a[o + 27 * s] = m[27]
    a[o + 28 * s] = m[28]
    a[o + 29 * s] = m[29]
    a[o + 30 * s] = m[30]


@nb.njit(inline="always")
def accumulate(m, al, tk, in_ss, in_v, v_first, r, phi, u1, u2, i1, i2, act1, act2, umin1,
               umax1, umin2, umax2, phi0, sgni, band, rf, rlo, rhi):
    """One sample's streaming metrics (error on the true roll angle ``e = r - phi``;
    commands ``u1, u2``; integrators ``i1, i2`` after the controller update), every update
    gated by ``al`` (the run is alive; the lane kernel freezes a diverged run's
    accumulators, the scalar kernel stops it and passes True). ``tk = k`` as a float;
    ``in_ss``: the steady-state window, ``in_v``: the variance window, ``v_first``: its
    first sample. Branch-free (selects): under noise the conditions toggle at random. The
    rise-time crossings are recorded as (sample, response before, at); :func:`acc_store`
    interpolates them. The lane kernel restates these expressions in place
    (:func:`gpcpid.sim.lanes.lane_steps`, for speed): change both together."""
    (sabs, ssq, skabs, max_s, klo, splo, slo, lodone, khi, sphi, shi, hidone, s_prev, kout, lcmax,
     lcmin, sss, ssut, vsh, vs, vss, u2f, u2t, uat, umf, umt, satf, satt, imf, imt, ndone) = m
    e = r - phi
    ae = abs(e)
    sabs = sabs + ae if al else sabs
    ssq = ssq + e * e if al else ssq
    skabs = skabs + tk * ae if al else skabs
    s = (phi - phi0) * sgni
    max_s = s if (s > max_s) & al else max_s
    # rise-time crossings (first sample the normalised response reaches each level)
    hi_done = hidone > 0.5
    lo_done = lodone > 0.5
    nh = al & (not hi_done)
    c_lo = nh & (not lo_done) & (s >= rlo)
    c_hi = nh & (s >= rhi)
    klo = tk if c_lo else klo
    splo = s_prev if c_lo else splo
    slo = s if c_lo else slo
    lodone = 1.0 if (lo_done | c_lo) else 0.0
    khi = tk if c_hi else khi
    sphi = s_prev if c_hi else sphi
    shi = s if c_hi else shi
    hidone = 1.0 if (hi_done | c_hi) else 0.0
    s_prev = s if nh else s_prev
    out = abs(phi - rf) > band
    kout = tk if out & al else kout
    c_ss = in_ss & al
    lcmax = phi if c_ss & (phi > lcmax) else lcmax
    lcmin = phi if c_ss & (phi < lcmin) else lcmin
    sss = sss + e if c_ss else sss
    ssut = ssut + u2 if c_ss else ssut
    c_v = in_v & al
    vsh_k = e if v_first else vsh
    vsh = vsh_k if c_v else vsh
    de = e - vsh_k
    vs = vs + de if c_v else vs
    vss = vss + de * de if c_v else vss
    u2f = u2f + u1 * u1 if al else u2f
    u2t = u2t + u2 * u2 if al else u2t
    au1 = abs(u1)
    au2 = abs(u2)
    uat = uat + au2 if al else uat
    umf = au1 if (au1 > umf) & al else umf
    umt = au2 if (au2 > umt) & al else umt
    # (an unused actuator has u = 0 and limits 0: masked by act)
    satf += ((1.0 if u1 >= umax1 else 0.0) + (1.0 if u1 <= umin1 else 0.0)
             if act1 & al else 0.0)
    satt += ((1.0 if u2 >= umax2 else 0.0) + (1.0 if u2 <= umin2 else 0.0)
             if act2 & al else 0.0)
    ai1 = abs(i1)
    ai2 = abs(i2)
    imf = ai1 if (ai1 > imf) & al else imf
    imt = ai2 if (ai2 > imt) & al else imt
    ndone += 1.0 if al else 0.0
    return (sabs, ssq, skabs, max_s, klo, splo, slo, lodone, khi, sphi, shi, hidone, s_prev, kout,
            lcmax, lcmin, sss, ssut, vsh, vs, vss, u2f, u2t, uat, umf, umt, satf, satt, imf, imt,
            ndone)


@nb.njit(inline="always")
def acc_store(a, m, diverged, phi0, i1, i2, Ts, rf, rlo, rhi, k_ss0, k_v0, k_v1):
    """Write a run's raw accumulators (``a = acc[i]``, layout :data:`ACC`) except the
    thruster valve's (``valve, fire_thr, on_thr, minpulse_thr``, the kernel's own): the
    rise-time crossings interpolated, the window counts from the samples done."""
    (sabs, ssq, skabs, max_s, klo, splo, slo, _lodone, khi, sphi, shi, _hidone, _s_prev, kout,
     lcmax, lcmin, sss, ssut, vsh, vs, vss, u2f, u2t, uat, umf, umt, satf, satt, imf, imt,
     ndone) = m
    n_done = np.int64(ndone)
    a[A_SABS] = sabs
    a[A_SSQ] = ssq
    a[A_SKABS] = skabs
    a[A_MAXS] = max_s
    for which in range(2):
        kc = np.int64(klo if which == 0 else khi)
        sp = splo if which == 0 else sphi
        sc = slo if which == 0 else shi
        lev = rlo if which == 0 else rhi
        if kc < 0:  # noqa: SIM108
            tc = np.nan
        else:
            tc = Ts * kc if kc == 0 else Ts * (kc - 1 + (lev - sp) / (sc - sp))
        a[A_TLO + which] = tc
    a[A_KOUT] = kout
    a[A_SSS] = sss
    a[A_SSN] = max(0, n_done - k_ss0)
    a[A_VSH] = vsh
    a[A_VS] = vs
    a[A_VSS] = vss
    a[A_VN] = max(0, min(n_done, k_v1) - k_v0)
    a[A_U2F] = u2f
    a[A_U2T] = u2t
    a[A_UMF] = umf
    a[A_UMT] = umt
    a[A_SATF] = satf
    a[A_SATT] = satt
    a[A_NST] = n_done
    a[A_DIV] = 1.0 if diverged else 0.0
    a[A_PHI0] = phi0
    a[A_AMP] = rf - phi0
    a[A_IF] = i1
    a[A_IT] = i2
    a[A_IMF] = imf
    a[A_IMT] = imt
    a[A_UAT] = uat
    a[A_SSUT] = ssut
    a[A_LCMAX] = lcmax
    a[A_LCMIN] = lcmin
