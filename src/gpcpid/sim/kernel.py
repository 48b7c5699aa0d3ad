"""Compiled (numba) kernels of the closed-loop simulator.

This module holds the *only* implementation of the sampled-data loop's equations. A single
run is a batch of one: :func:`run_batch` is what :func:`gpcpid.sim.simulate.simulate` calls in
every case, and each run inside it executes :func:`_run_one`.

Per run and per sample ``k`` (``t = k Ts``), in this order:

1. read the plant state ``x[k]``: roll ``phi = x[0]``, clean sensor reading ``x[6]``;
   stop and flag the run if either is non-finite or ``|phi| > bound``;
2. measurement ``y_m = x[6] + sigma n[k]`` (``n[k]`` standard normal from the run's own
   counter-free splitmix64 stream and a ziggurat; bit-identical for any chunking/threading);
3. each active channel: ``u_i = pid_step_inplace(p_i, s_i, r[k], y_m)`` (the project's single
   PID implementation: saturation, rate limit, anti-windup, post filter); when both channels
   are active and one has ``overflow > 0`` the two run as one pair with a shared integral
   (:func:`gpcpid.control.pid.pair_update`);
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
``pwp[i, 0] = 0``) the continuous-valve path is the one above, unchanged.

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

The plant matrices come packed per run as ``W`` (shape ``(nrun, NZ, NX)``):
``W[:, j, :] = Phi[:, j]`` for ``j < NX`` and then the columns ``Gamma0_fin, Gamma1_fin,
Gamma0_thruster, Gamma1_thruster, Gamma0_M``, so that ``x[k+1] = sum_j W[j] z[j]`` with
``z = [x, v_fin[k-d1], v_fin[k-d1-1], v_thr[k-d2], v_thr[k-d2-1], M[k]]``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from gpcpid.control.pid import pair_update, pid_update
from gpcpid.control.pwpf import PW_LEN, pwpf_sample
from gpcpid.control.statespace import SS_COLS, SS_NMAX, SS_ROWS

__all__ = [
    "ACC",
    "CFG",
    "NSIG",
    "NX",
    "NZ",
    "SIGNALS",
    "SS_COLS",
    "SS_NMAX",
    "SS_ROWS",
    "no_pwpf",
    "normal_samples",
    "run_batch",
    "run_serial",
    "seed_to_state",
    "ziggurat_tables",
]

NX = 8  # plant states (RollPlant.state_space)
NZ = NX + 5  # state + 4 delayed actuator-input taps + disturbance moment
# state layout of RollPlant.state_space()
IX_ROLL, IX_RATE, IX_FIN, IX_THR, IX_MEAS = 0, 1, 2, 4, 6

# state-space controllers: at most SS_NMAX states; one packed (SS_ROWS, SS_COLS) block each
# (the layout is the controller's own: gpcpid.control.statespace)

# trace signals (last axis of the trace array)
SIGNALS = ("reference", "roll", "roll_rate", "roll_measured", "u_fin", "u_thruster",
           "act_fin", "act_thruster")
NSIG = len(SIGNALS)
_S_REF, _S_ROLL, _S_RATE, _S_MEAS, _S_UF, _S_UT, _S_AF, _S_AT = range(NSIG)

# configuration vector (float64)
CFG = ("Ts", "bound", "r_final", "rise_lo", "rise_hi", "band", "k_ss0", "k_var0", "k_var1")
_C_TS, _C_BOUND, _C_RF, _C_RLO, _C_RHI, _C_BAND, _C_KSS, _C_KV0, _C_KV1 = range(len(CFG))

# raw streaming accumulators per run (float64); metrics.py turns them into metrics
ACC = ("sum_abs_e", "sum_sq_e", "sum_k_abs_e", "max_s", "t_lo", "t_hi", "k_last_out",
       "ss_sum", "ss_n", "var_shift", "var_sum", "var_sumsq", "var_n",
       "u2_fin", "u2_thr", "umax_fin", "umax_thr", "sat_fin", "sat_thr",
       "n_steps", "diverged", "phi0", "amp", "int_fin", "int_thr", "intmax_fin",
       "intmax_thr", "uabs_thr", "ss_uthr", "lc_max", "lc_min", "valve", "fire_thr",
       "on_thr", "minpulse_thr")
(_A_SABS, _A_SSQ, _A_SKABS, _A_MAXS, _A_TLO, _A_THI, _A_KOUT, _A_SSS, _A_SSN, _A_VSH,
 _A_VS, _A_VSS, _A_VN, _A_U2F, _A_U2T, _A_UMF, _A_UMT, _A_SATF, _A_SATT, _A_NST, _A_DIV,
 _A_PHI0, _A_AMP, _A_IF, _A_IT, _A_IMF, _A_IMT, _A_UAT, _A_SSUT, _A_LCMAX, _A_LCMIN,
 _A_VALVE, _A_FIRE, _A_ON, _A_MINP) = range(len(ACC))

# ---------------------------------------------------------------------------------------
# random numbers: splitmix64 stream + Doornik's ziggurat (ZIGNOR, 128 layers)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_MASK7 = np.uint64(0x7F)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_TINY = 1e-290  # flush-to-zero threshold of the loop's states

_ZIG_C = 128
_ZIG_R = 3.442619855899
_ZIG_V = 9.91256303526217e-3


def ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    """Layer abscissae ``x`` (length 129) and ratios ``x[i+1]/x[i]`` (length 128) of the
    128-layer ziggurat for the standard normal (Doornik 2005, "An improved ziggurat method
    to generate normal random samples")."""
    f = math.exp(-0.5 * _ZIG_R * _ZIG_R)
    x = np.zeros(_ZIG_C + 1)
    x[0] = _ZIG_V / f
    x[1] = _ZIG_R
    for i in range(2, _ZIG_C):
        x[i] = math.sqrt(-2.0 * math.log(_ZIG_V / x[i - 1] + math.exp(-0.5 * x[i - 1] ** 2)))
    x[_ZIG_C] = 0.0
    r = x[1:] / x[:-1]
    return x, r


@nb.njit(cache=True, inline="always")
def _mix64(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def _uniform(z: np.uint64) -> float:
    """Uniform on ``(0, 1]`` from one 64-bit output (never 0, safe for ``log``)."""
    return (float(_mix64(z) >> _S11) + 1.0) * _INV53


@nb.njit(cache=True)
def _normal_tail(st: np.uint64, negative: bool) -> tuple[float, np.uint64]:
    while True:
        st += _GOLDEN
        x = math.log(_uniform(st)) / _ZIG_R
        st += _GOLDEN
        y = math.log(_uniform(st))
        if -2.0 * y >= x * x:
            break
    return (x - _ZIG_R if negative else _ZIG_R - x), st


@nb.njit(cache=True)
def _normal_slow(st: np.uint64, i: np.int64, u: float, zx: np.ndarray, zr: np.ndarray
                 ) -> tuple[float, np.uint64]:
    """The ziggurat's rare branches (tail / wedge rejection, ~3 % of draws) and its retries,
    entered after the first 64-bit draw ``(i, u)`` missed the rectangle."""
    while True:
        if i == 0:
            return _normal_tail(st, u < 0.0)
        x = u * zx[i]
        f0 = math.exp(-0.5 * (zx[i] * zx[i] - x * x))
        f1 = math.exp(-0.5 * (zx[i + 1] * zx[i + 1] - x * x))
        st += _GOLDEN
        if f1 + _uniform(st) * (f0 - f1) < 1.0:
            return x, st
        st += _GOLDEN
        b = _mix64(st)
        i = np.int64(b & _MASK7)
        u = 2.0 * (float(b >> _S11) * _INV53) - 1.0
        if abs(u) < zr[i]:
            return u * zx[i], st


_NBLOCK = 256  # normals drawn per refill of a run's noise block


@nb.njit(cache=True, error_model="numpy")
def _fill_normals(st: np.uint64, out: np.ndarray, zx: np.ndarray, zr: np.ndarray) -> np.uint64:
    """Fill ``out`` with the next standard normals of the stream and return the advanced
    state. The state is a splitmix64 counter: draw ``j`` is ``mix64(seed + j * golden)``;
    the ziggurat's rectangle test (~97 % of draws) is inline, the rest in
    :func:`_normal_slow`."""
    for k in range(out.shape[0]):
        st += _GOLDEN
        b = _mix64(st)
        zi = np.int64(b & _MASK7)
        zu = 2.0 * (float(b >> _S11) * _INV53) - 1.0
        if abs(zu) < zr[zi]:
            out[k] = zu * zx[zi]
        else:
            out[k], st = _normal_slow(st, zi, zu, zx, zr)
    return st


def normal_samples(seed: int | np.uint64, n: int) -> np.ndarray:
    """The first ``n`` standard-normal numbers of the stream a run with kernel seed ``seed``
    uses for its measurement noise (``y_m[k] = x_6[k] + sigma * normal_samples(seed)[k]``)."""
    zx, zr = ziggurat_tables()
    out = np.empty(int(n))
    _fill_normals(np.uint64(seed), out, zx, zr)
    return out


def seed_to_state(seed: int) -> np.uint64:
    """Kernel seed of a run from its user seed: first 64-bit word of ``SeedSequence(seed)``."""
    return np.random.SeedSequence(int(seed)).generate_state(1, dtype=np.uint64)[0]


# ---------------------------------------------------------------------------------------
# the loop


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def _run_one(i, W, dint, pidp, active, xinit, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
             record, traces, acc, pwp, G, dsub, ctrace, rctl, ssk, ssm):
    nk = ref.shape[0]
    ri = np.int64(i) if rctl.shape[0] > 1 else np.int64(0)  # (prange may give uint64)
    Ts = cfg[_C_TS]
    bound = cfg[_C_BOUND]
    rf = cfg[_C_RF]
    rlo = cfg[_C_RLO]
    rhi = cfg[_C_RHI]
    band = cfg[_C_BAND]
    k_ss0 = np.int64(cfg[_C_KSS])
    k_v0 = np.int64(cfg[_C_KV0])
    k_v1 = np.int64(cfg[_C_KV1])

    Wi = W[i]
    # plant coefficients in locals; structural zeros of Phi/Gamma (block structure of
    # RollPlant.state_space, enforced by simulate.pack_plants) are skipped
    w0_0 = Wi[0, 0]
    w1_0 = Wi[1, 0]
    w2_0 = Wi[2, 0]
    w3_0 = Wi[3, 0]
    w4_0 = Wi[4, 0]
    w5_0 = Wi[5, 0]
    w8_0 = Wi[8, 0]
    w9_0 = Wi[9, 0]
    w10_0 = Wi[10, 0]
    w11_0 = Wi[11, 0]
    w12_0 = Wi[12, 0]
    w0_1 = Wi[0, 1]
    w1_1 = Wi[1, 1]
    w2_1 = Wi[2, 1]
    w3_1 = Wi[3, 1]
    w4_1 = Wi[4, 1]
    w5_1 = Wi[5, 1]
    w8_1 = Wi[8, 1]
    w9_1 = Wi[9, 1]
    w10_1 = Wi[10, 1]
    w11_1 = Wi[11, 1]
    w12_1 = Wi[12, 1]
    w2_2 = Wi[2, 2]
    w3_2 = Wi[3, 2]
    w8_2 = Wi[8, 2]
    w9_2 = Wi[9, 2]
    w2_3 = Wi[2, 3]
    w3_3 = Wi[3, 3]
    w8_3 = Wi[8, 3]
    w9_3 = Wi[9, 3]
    w4_4 = Wi[4, 4]
    w5_4 = Wi[5, 4]
    w10_4 = Wi[10, 4]
    w11_4 = Wi[11, 4]
    w4_5 = Wi[4, 5]
    w5_5 = Wi[5, 5]
    w10_5 = Wi[10, 5]
    w11_5 = Wi[11, 5]
    w0_6 = Wi[0, 6]
    w1_6 = Wi[1, 6]
    w2_6 = Wi[2, 6]
    w3_6 = Wi[3, 6]
    w4_6 = Wi[4, 6]
    w5_6 = Wi[5, 6]
    w6_6 = Wi[6, 6]
    w7_6 = Wi[7, 6]
    w8_6 = Wi[8, 6]
    w9_6 = Wi[9, 6]
    w10_6 = Wi[10, 6]
    w11_6 = Wi[11, 6]
    w12_6 = Wi[12, 6]
    w0_7 = Wi[0, 7]
    w1_7 = Wi[1, 7]
    w2_7 = Wi[2, 7]
    w3_7 = Wi[3, 7]
    w4_7 = Wi[4, 7]
    w5_7 = Wi[5, 7]
    w6_7 = Wi[6, 7]
    w7_7 = Wi[7, 7]
    w8_7 = Wi[8, 7]
    w9_7 = Wi[9, 7]
    w10_7 = Wi[10, 7]
    w11_7 = Wi[11, 7]
    w12_7 = Wi[12, 7]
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
    nbuf = np.empty(_NBLOCK)

    # on/off thruster: PWPF modulator on N sub-samples per control interval
    pw = pwp[i, 0] > 0.5 if pwp.shape[0] > i else False
    qw = pwp[i] if pw else pwp[0]
    pw_a, pw_b, pw_km, pw_uon, pw_uoff = qw[1], qw[2], qw[3], qw[4], qw[5]
    pw_nmin = np.int64(qw[6]) if pw else 1
    pw_n = np.int64(qw[7]) if pw else 1
    pw_L = qw[8]
    pw_dt = qw[9]
    Gi = G[i] if pw else G[0]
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
    lcmax = -np.inf
    lcmin = np.inf

    # step-response bookkeeping
    phi0 = x0
    amp = rf - phi0
    have_amp = amp != 0.0
    sgn = 1.0 if amp >= 0.0 else -1.0
    inv_amp = 1.0 / abs(amp) if have_amp else 0.0
    band_abs = band * abs(amp)
    s_prev = 0.0
    t_lo = np.nan
    t_hi = np.nan
    max_s = -np.inf
    k_last_out = -1

    sabs = 0.0
    ssq = 0.0
    skabs = 0.0
    ss_sum = 0.0
    v_shift = 0.0
    v_s = 0.0
    v_ss = 0.0
    u2f = 0.0
    u2t = 0.0
    umf = 0.0
    umt = 0.0
    satf = 0
    satt = 0
    imf = 0.0
    imt = 0.0
    uat = 0.0
    ssut = 0.0
    diverged = False
    tk = 0.0
    lo_done = not have_amp
    hi_done = not have_amp
    sgn_inv = sgn * inv_amp
    n_done = 0

    for k in range(nk):
        phi = x0
        ymc = x6
        if not (abs(phi) <= bound) or not (abs(ymc) < np.inf):
            diverged = True
            if record:
                for kk in range(k, nk):
                    for q in range(NSIG):
                        traces[i, kk, q] = np.nan
                    if pw:
                        ctrace[i, kk] = np.nan
            break
        ym = ymc
        if noisy:
            kb = k & (_NBLOCK - 1)
            if kb == 0:
                st = _fill_normals(st, nbuf, zx, zr)
            ym = ymc + sig * nbuf[kb]
        r = ref[k]
        rc = rctl[ri, k]  # the reference the controllers see (reference model), ref otherwise
        u1 = 0.0
        u2 = 0.0
        if sk >= 0:
            ul1 = Sm[SS_NMAX, SS_NMAX] * rc + Sm[SS_NMAX, SS_NMAX + 1] * ym
            ul2 = Sm[SS_NMAX + 1, SS_NMAX] * rc + Sm[SS_NMAX + 1, SS_NMAX + 1] * ym
            for j in range(ns):
                ul1 += Sm[SS_NMAX, j] * xs[j]
                ul2 += Sm[SS_NMAX + 1, j] * xs[j]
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
                xsn[j] = 0.0 if abs(sj) < _TINY else sj
            for j in range(ns):
                xs[j] = xsn[j]
        elif pair == 1:
            u1, f0, f1, f2, f3, f4, u2, t0, t1, t2, t3, t4 = pair_update(
                p1, f0, f1, f2, f3, f4, p2, t0, t1, t2, t3, t4, rc, ym)
        elif pair == 2:
            u2, t0, t1, t2, t3, t4, u1, f0, f1, f2, f3, f4 = pair_update(
                p2, t0, t1, t2, t3, t4, p1, f0, f1, f2, f3, f4, rc, ym)
        else:
            if act1:
                u1, f0, f1, f2, f3, f4 = pid_update(p1, f0, f1, f2, f3, f4, rc, ym)
            if act2:
                u2, t0, t1, t2, t3, t4 = pid_update(p2, t0, t1, t2, t3, t4, rc, ym)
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
        e = r - phi
        ae = abs(e)
        sabs += ae
        ssq += e * e
        skabs += tk * ae
        tk += 1.0
        s = (phi - phi0) * sgn_inv
        max_s = s if s > max_s else max_s
        # rise-time crossings (first time the normalised response reaches each level)
        if not hi_done:
            if not lo_done and s >= rlo:
                t_lo = Ts * k if k == 0 else Ts * (k - 1 + (rlo - s_prev) / (s - s_prev))
                lo_done = True
            if s >= rhi:
                t_hi = Ts * k if k == 0 else Ts * (k - 1 + (rhi - s_prev) / (s - s_prev))
                hi_done = True
            s_prev = s
        k_last_out = k if abs(phi - rf) > band_abs else k_last_out
        if k >= k_ss0:
            ss_sum += e
            ssut += u2
            lcmax = phi if phi > lcmax else lcmax
            lcmin = phi if phi < lcmin else lcmin
        if k >= k_v0 and k < k_v1:
            if k == k_v0:
                v_shift = e
            de = e - v_shift
            v_s += de
            v_ss += de * de
        u2f += u1 * u1
        u2t += u2 * u2
        au1 = abs(u1)
        au2 = abs(u2)
        uat += au2
        umf = au1 if au1 > umf else umf
        umt = au2 if au2 > umt else umt
        # (branch-free: under noise these toggle at random; an unused actuator has u = 0 and
        # limits 0, so it is masked by act)
        satf += act1 * (np.int64(u1 >= umax1) + np.int64(u1 <= umin1))
        satt += act2 * (np.int64(u2 >= umax2) + np.int64(u2 <= umin2))
        ai1 = abs(f0)
        ai2 = abs(t0)
        imf = ai1 if ai1 > imf else imf
        imt = ai2 if ai2 > imt else imt

        if record:
            traces[i, k, _S_REF] = r
            traces[i, k, _S_ROLL] = phi
            traces[i, k, _S_RATE] = x1
            traces[i, k, _S_MEAS] = ym
            traces[i, k, _S_UF] = u1
            traces[i, k, _S_UT] = u2
            traces[i, k, _S_AF] = x2
            traces[i, k, _S_AT] = x4
            if pw:
                traces[i, k, _S_UT] = v0
                ctrace[i, k] = u2

        # --- actuators (input disturbance adds after saturation) and plant update
        buf1[k & mask] = u1 + dfin[k]
        buf2[k & mask] = 0.0 if pw else u2 + dthr[k]
        a1 = buf1[(k - d1) & mask]
        b1 = buf1[(k - d1 - 1) & mask]
        a2 = buf2[(k - d2) & mask]
        b2 = buf2[(k - d2 - 1) & mask]
        m = mdis[k]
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
                    h0 += Gi[mm, 0] * vv
                    h1 += Gi[mm, 1] * vv
                    h4 += Gi[mm, 4] * vv
                    h5 += Gi[mm, 5] * vv
                    h6 += Gi[mm, 6] * vv
                    h7 += Gi[mm, 7] * vv
            n0 += h0
            n1 += h1
            n4 += h4
            n5 += h5
            n6 += h6
            n7 += h7
        # states decaying to exactly 0 (rates of a settled actuator, sensor, body) would turn
        # subnormal, where arithmetic is ~100x slower: flush |x| < 1e-290 to 0 (NaN is kept)
        x0 = 0.0 if abs(n0) < _TINY else n0
        x1 = 0.0 if abs(n1) < _TINY else n1
        x2 = 0.0 if abs(n2) < _TINY else n2
        x3 = 0.0 if abs(n3) < _TINY else n3
        x4 = 0.0 if abs(n4) < _TINY else n4
        x5 = 0.0 if abs(n5) < _TINY else n5
        x6 = 0.0 if abs(n6) < _TINY else n6
        x7 = 0.0 if abs(n7) < _TINY else n7
        n_done += 1

    a = acc[i]
    a[_A_SABS] = sabs
    a[_A_SSQ] = ssq
    a[_A_SKABS] = skabs
    a[_A_MAXS] = max_s
    a[_A_TLO] = t_lo
    a[_A_THI] = t_hi
    a[_A_KOUT] = k_last_out
    a[_A_SSS] = ss_sum
    a[_A_SSN] = max(0, n_done - k_ss0)
    a[_A_VSH] = v_shift
    a[_A_VS] = v_s
    a[_A_VSS] = v_ss
    a[_A_VN] = max(0, min(n_done, k_v1) - k_v0)
    a[_A_U2F] = u2f
    a[_A_U2T] = u2t
    a[_A_UMF] = umf
    a[_A_UMT] = umt
    a[_A_SATF] = satf
    a[_A_SATT] = satt
    a[_A_NST] = n_done
    a[_A_DIV] = 1.0 if diverged else 0.0
    a[_A_PHI0] = phi0
    a[_A_AMP] = amp
    a[_A_IF] = f0
    a[_A_IT] = t0
    a[_A_IMF] = imf
    a[_A_IMT] = imt
    if pw:
        # thruster metrics of the valve command on the sub-grid (exact integrals)
        u2t = non_tot * (pw_L * pw_L) / pw_n
        uat = non_tot * pw_L / pw_n
        umt = pw_L if non_tot > 0 else 0.0
        ssut = non_ss * pw_L / pw_n
        a[_A_U2T] = u2t
        a[_A_UMT] = umt
    a[_A_UAT] = uat
    a[_A_SSUT] = ssut
    a[_A_LCMAX] = lcmax
    a[_A_LCMIN] = lcmin
    a[_A_VALVE] = 1.0 if pw else 0.0
    a[_A_FIRE] = nfire
    a[_A_ON] = non_tot * pw_dt
    a[_A_MINP] = minp * pw_dt if minp < 2**62 else np.inf


@nb.njit(cache=True, error_model="numpy")
def run_serial(W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
               record, traces, acc, pwp, G, dsub, ctrace, rctl, ssk=None, ssm=None):
    """:func:`run_batch` on the calling thread (no thread wake-up: for a single run)."""
    for i in range(W.shape[0]):
        _run_one(i, W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr,
                 cfg, record, traces, acc, pwp, G, dsub, ctrace, rctl, ssk, ssm)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def run_batch(W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr, cfg,
              record, traces, acc, pwp, G, dsub, ctrace, rctl, ssk=None, ssm=None):
    """Run every case of a batch (``prange`` over runs). All arrays are written in place:
    ``traces`` (``(nrun, nk, NSIG)`` if ``record`` else any shape) and ``acc``
    (``(nrun, len(ACC))``).

    On/off thruster: ``pwp`` (``(nrun, PW_LEN)``,
    :meth:`gpcpid.control.pwpf.PwpfSettings.params`; a row of zeros is a continuous
    valve), ``G`` (``(nrun, N+1, NX)``) and ``dsub`` (``(nrun,)``) from
    :func:`gpcpid.sim.subgrid.thruster_subgrid`, ``ctrace`` (``(nrun, nk)`` if
    ``record``: the thruster command before the modulator); :func:`no_pwpf` gives the
    continuous-valve placeholders. ``rctl`` (``(1, nk)`` or ``(nrun, nk)``): the reference
    the controllers see (the autopilot's reference model, :mod:`gpcpid.control.reference_model`;
    ``ref[None]`` without one); the metrics are always on ``ref``. ``ssk`` (``(nrun,)``
    int64, -1 for a PID run) and ``ssm`` (``(nctl, SS_ROWS, SS_COLS)``): the state-space
    controllers (module docstring); omitted (None): every run is a PID run."""
    for i in nb.prange(W.shape[0]):
        _run_one(i, W, dint, pidp, active, x0, ref, dfin, dthr, mdis, sigma, seed, zx, zr,
                 cfg, record, traces, acc, pwp, G, dsub, ctrace, rctl, ssk, ssm)


def no_pwpf() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``pwp, G, dsub, ctrace`` arguments of a continuous-valve batch."""
    return (np.zeros((1, PW_LEN)), np.zeros((1, 1, NX)), np.zeros(1, dtype=np.int64),
            np.zeros((1, 1)))


# ---------------------------------------------------------------------------------------
# matrix exponential for the batched discretisation (scipy's expm goes through OpenBLAS,
# whose threads make a batch of tiny matrices crawl on a busy machine: seconds per thousand)

_PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                    1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                    33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0])
_THETA13 = 5.371920351148152


@nb.njit(cache=True, error_model="numpy")
def _matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        for k in range(n):
            a = A[i, k]
            if a != 0.0:
                for j in range(n):
                    out[i, j] += a * B[k, j]


@nb.njit(cache=True, error_model="numpy")
def _norm1(A: np.ndarray) -> float:
    n = A.shape[0]
    norm = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(A[i, j])
        norm = max(norm, c)
    return norm


@nb.njit(cache=True, error_model="numpy")
def _expm1(M: np.ndarray, out: np.ndarray) -> None:
    """``out = e^M`` for one small dense matrix: scaling and squaring with the degree-13 Padé
    approximant and the scaling choice of Al-Mohy & Higham (2009, Alg. 5.1: ``s`` from
    ``||A^k||^(1/k)``, which avoids the over-scaling a plain 1-norm gives this very non-normal
    plant, plus the backward-error correction ``ell``) -- the algorithm of scipy.linalg.expm,
    in plain loops without BLAS."""
    n = M.shape[0]
    s = 0
    have_powers = False
    X2 = np.empty((n, n))
    X4 = np.empty((n, n))
    X6 = np.empty((n, n))
    if _norm1(M) > _THETA13:
        have_powers = True
        X8 = np.empty((n, n))
        X10 = np.empty((n, n))
        _matmul(M, M, X2)
        _matmul(X2, X2, X4)
        _matmul(X4, X2, X6)
        _matmul(X4, X4, X8)
        _matmul(X8, X2, X10)
        d6 = _norm1(X6) ** (1.0 / 6.0)
        d8 = _norm1(X8) ** (1.0 / 8.0)
        d10 = _norm1(X10) ** (1.0 / 10.0)
        eta = min(max(d6, d8), max(d8, d10))
        if eta > _THETA13:
            s = math.ceil(math.log2(eta / _THETA13))
        # ell(2^-s M, 13): extra scaling if the Padé backward error bound needs it
        Aa = np.abs(M) * (0.5 ** s)
        P = Aa.copy()
        T = np.empty((n, n))
        Q = Aa.copy()
        e = 1
        while e * 2 <= 27:
            _matmul(Q, Q, T)
            Q[:, :] = T
            e *= 2
            if e == 2 or e == 8 or e == 16:
                _matmul(P, Q, T)
                P[:, :] = T
        # P = |A|^(1 + 2 + 8 + 16) = |A|^27
        na = _norm1(Aa)
        if na > 0.0:
            alpha = 8.829961602018678e-36 * _norm1(P) / na
            if alpha > 0.0:
                extra = math.ceil(math.log2(alpha / 1.1102230246251565e-16) / 26.0)
                if extra > 0:
                    s += extra
    scale = 0.5 ** s
    A = M * scale
    A2 = np.empty((n, n))
    A4 = np.empty((n, n))
    A6 = np.empty((n, n))
    if have_powers:  # scaling by a power of two commutes exactly with the products
        A2[:, :] = X2 * scale ** 2
        A4[:, :] = X4 * scale ** 4
        A6[:, :] = X6 * scale ** 6
    else:
        _matmul(A, A, A2)
        _matmul(A2, A2, A4)
        _matmul(A4, A2, A6)
    b = _PADE13
    T1 = b[13] * A6 + b[11] * A4 + b[9] * A2
    T2 = np.empty((n, n))
    _matmul(A6, T1, T2)
    T2 += b[7] * A6 + b[5] * A4 + b[3] * A2
    for i in range(n):
        T2[i, i] += b[1]
    U = np.empty((n, n))
    _matmul(A, T2, U)
    T1 = b[12] * A6 + b[10] * A4 + b[8] * A2
    V = np.empty((n, n))
    _matmul(A6, T1, V)
    V += b[6] * A6 + b[4] * A4 + b[2] * A2
    for i in range(n):
        V[i, i] += b[0]
    # solve (V - U) R = (V + U) by Gaussian elimination with partial pivoting
    P = V - U
    R = V + U
    for c in range(n):
        piv = c
        big = abs(P[c, c])
        for r in range(c + 1, n):
            if abs(P[r, c]) > big:
                big = abs(P[r, c])
                piv = r
        if piv != c:
            for j in range(n):
                tmp = P[c, j]
                P[c, j] = P[piv, j]
                P[piv, j] = tmp
                tmp = R[c, j]
                R[c, j] = R[piv, j]
                R[piv, j] = tmp
        inv = 1.0 / P[c, c]
        for r in range(c + 1, n):
            f = P[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    P[r, j] -= f * P[c, j]
                for j in range(n):
                    R[r, j] -= f * R[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / P[c, c]
        for j in range(n):
            acc = R[c, j]
            for k in range(c + 1, n):
                acc -= P[c, k] * R[k, j]
            R[c, j] = acc * inv
    for _ in range(s):
        _matmul(R, R, T2)
        R[:, :] = T2
    out[:, :] = R


@nb.njit(cache=True, error_model="numpy")
def expm_serial(M: np.ndarray) -> np.ndarray:
    """:func:`expm_batch` on the calling thread (small stacks)."""
    out = np.empty_like(M)
    for i in range(M.shape[0]):
        _expm1(M[i], out[i])
    return out


@nb.njit(parallel=True, cache=True, error_model="numpy")
def expm_batch(M: np.ndarray) -> np.ndarray:
    """``e^{M[i]}`` for a stack ``(n, m, m)`` of small matrices (``prange``; each result
    depends on its own matrix only)."""
    out = np.empty_like(M)
    for i in nb.prange(M.shape[0]):
        _expm1(M[i], out[i])
    return out
