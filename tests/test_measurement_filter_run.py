"""The measurement filter runs in the simulated loop (gpcpid.sim.kernel, gpcpid.sim.lanes): the
PIDs act on F(y_m), its states at rest at the first sensor reading.

References, independent of the kernels: the continuous plant stepped on a fine grid with
scipy's expm, the filter stepped by measurement_filter_step and the PIDs by pid_step /
pair_step in a plain Python loop (limits, anti-windup, noise included); and, for the linear
loop, the filter checked to act as F(z) on the measurement (scipy.signal.lfilter on the
kernel's own measurement trace, which the filter does not change: it is a controller input).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import lfilter

import gpcpid.sim.kernel as kern
import gpcpid.sim.lanes as lanes
from gpcpid.control.measurement_filter import (
    measurement_filter_coefficients,
    measurement_filter_init,
    measurement_filter_step,
    measurement_filter_tf,
)
from gpcpid.control.pid import DiscretePid, PidGains, pair_step, pid_init_state, pid_step
from gpcpid.errors import InputError
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.layout import ACC, KernelBatch
from gpcpid.sim.rng import normal_samples, seed_to_state
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
TF = 0.2


def _gains(kp, ki, kd, filter_tf=TF):
    return PidGains(kp=kp, ki=ki, kd=kd, tf=0.01, filter_tf=filter_tf)


def _ctl(filter_tf=TF, pair=False, **kw):
    if pair:
        return {"fin": DiscretePid(_gains(2.0, 0.2, 1.5, filter_tf), Ts, overflow=0.4, **kw),
                "thruster": DiscretePid(_gains(1.0, 0.0, 0.8, filter_tf), Ts, **kw)}
    return {"fin": DiscretePid(_gains(2.0, 0.2, 1.5, filter_tf), Ts, **kw),
            "thruster": DiscretePid(_gains(1.0, 0.05, 0.8, filter_tf), Ts, **kw)}


def _fine_grid_loop(plant, ctl, duration, n_sub, r=20.0, noise=None, dist=None):
    """The continuous plant on a fine grid h = Ts/n_sub (expm), delayed inputs looked up in
    the command history; the measurement filter (measurement_filter_step, at rest at the
    first reading) and the PIDs (pid_step / pair_step) stepped in Python. Returns per sample
    (measurement, roll, u_fin, u_thruster)."""
    A, B, C, _ = plant.state_space()
    h = Ts / n_sub
    n = A.shape[0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    Ph, Gh = E[:n, :n], E[:n, n:]
    lag = [round(L / h) for L in (plant.fin.delay, plant.thruster.delay)]
    nk = math.floor(duration / Ts + 1e-9) + 1
    x = np.zeros(n)
    hist = {ch: np.zeros(nk) for ch in ("fin", "thruster")}
    states = {ch: pid_init_state() for ch in ctl}
    params = {ch: pid.params() for ch, pid in ctl.items()}
    tf = next(iter(ctl.values())).gains.filter_tf
    cf = measurement_filter_coefficients(tf, Ts)
    fs = np.array(measurement_filter_init(cf, 0.0))
    dsamp = (dist or Disturbances()).sample(np.arange(nk) * Ts)
    out = np.zeros((nk, 4))
    prim = [ch for ch, pid in ctl.items() if pid.overflow > 0 and len(ctl) == 2]
    for k in range(nk):
        ym = C[0] @ x + (0.0 if noise is None else noise[k])
        yf, fs = measurement_filter_step(cf, fs, ym) if tf > 0 else (ym, fs)
        if prim:
            a = prim[0]
            b = "thruster" if a == "fin" else "fin"
            hist[a][k], hist[b][k], states[a], states[b] = pair_step(
                params[a], states[a], params[b], states[b], r, yf)
        else:
            for ch in ctl:
                hist[ch][k], states[ch] = pid_step(params[ch], states[ch], r, yf)
        out[k] = [ym, x[0], hist["fin"][k], hist["thruster"][k]]
        v = {"fin": hist["fin"] + dsamp[:, 0], "thruster": hist["thruster"] + dsamp[:, 1]}
        for j in range(n_sub):
            m = k * n_sub + j
            u = np.zeros(3)
            for c, ch in enumerate(("fin", "thruster")):
                src = m - lag[c]
                u[c] = v[ch][src // n_sub] if src >= 0 else 0.0
            u[2] = dsamp[k, 2]
            x = Ph @ x + Gh @ u
    return out


def _relerr(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize(("pair", "limits", "noisy"),
                         [(False, False, False), (False, True, True), (True, True, True)])
def test_filtered_loop_equals_python_reference(pair, limits, noisy):
    plant = perturb(condition("middle"), fin_delay=0.015, thruster_delay=0.0235)
    kw = {"u_min": -10.0, "u_max": 10.0} if limits else {}
    ctl = _ctl(pair=pair, **kw)
    dist = Disturbances(fin=0.5, fin_start=3.0, moment=0.3, moment_start=5.0)
    dur = 10.0
    nk = math.floor(dur / Ts + 1e-9) + 1
    noise = (normal_samples(seed_to_state(3), nk) * 0.3) if noisy else None
    res = simulate(plant, ctl, duration=dur, reference="step:20", disturbances=dist,
                   noise_var=0.09 if noisy else 0.0, seed=3, limits=limits)
    run = res.controllers[0]  # the PIDs as run: their limits cut to the actuators'
    assert {ch: p.gains for ch, p in run.items()} == {ch: p.gains for ch, p in ctl.items()}
    ref = _fine_grid_loop(plant, run, dur, n_sub=20, noise=noise, dist=dist)
    got = res.traces[0]
    names = ("roll_measured", "roll", "u_fin", "u_thruster")
    for j, name in enumerate(names):
        assert _relerr(got[:, res.signals.index(name)], ref[:, j]) < 1e-9, name
    if limits:  # the case saturates
        assert np.max(np.abs(got[:, res.signals.index("u_fin")])) == 10.0
    # the filter matters: without it the commands differ
    ref0 = _fine_grid_loop(plant, {ch: p.replace(gains=_ctl(0.0, pair=pair)[ch].gains)
                                   for ch, p in run.items()}, dur, n_sub=20, noise=noise,
                           dist=dist)
    assert _relerr(ref0[:, 2], ref[:, 2]) > 1e-3


def test_pids_act_on_the_filtered_measurement():
    """Open the loop's question differently: with a proportional controller only (kp = 1,
    no limits) the fin command is r - F(y_m), so r - u_fin is the filtered measurement: it
    equals lfilter(F) of the kernel's own measurement trace started at rest."""
    plant = condition("high")
    ctl = {"fin": DiscretePid(PidGains(kp=1.0, ki=0.0, kd=0.0, filter_tf=TF), Ts)}
    res = simulate(plant, ctl, duration=5.0, reference="step:1", noise_var=0.09, seed=2,
                   limits=False)
    tr = res.traces[0]
    ym = tr[:, res.signals.index("roll_measured")]
    yf = tr[:, res.signals.index("reference")] - tr[:, res.signals.index("u_fin")]
    num, den = measurement_filter_tf(TF, Ts)
    # the filter at rest at the first (noise-free) reading 0
    want = lfilter(num, den, ym)
    assert np.max(np.abs(yf - want)) < 1e-12 * max(1.0, np.max(np.abs(want)))
    assert np.max(np.abs(yf - ym)) > 0.1  # (the noise is filtered)


def _batch(monkeypatch, plants, ctls, **kw):
    """The KernelBatch of a record=False simulate() call (and the call's metrics)."""
    got = {}
    real = lanes.run

    def spy(batch):
        real(batch)
        got["b"] = batch  # (its acc written by the run)

    monkeypatch.setattr(lanes, "run", spy)
    res = simulate(plants, ctls, record=False, **kw)
    monkeypatch.setattr(lanes, "run", real)
    return got["b"], res


def _mixed(n=40):
    base = condition("high")
    rng = np.random.default_rng(4)
    plants = [perturb(base, A1=base.A1 * f1, A2=base.A2 * f2,
                      fin_delay=(0.0, 0.015, 0.032)[j % 3])
              for j, (f1, f2) in enumerate(rng.uniform(0.7, 1.3, size=(n, 2)))]
    kinds = [_ctl(TF), _ctl(0.0), _ctl(0.05, pair=True), _ctl(0.0, pair=True),
             {"fin": DiscretePid(_gains(2.0, 0.2, 1.5, 0.1), Ts, rate_limit=40.0)},
             {"thruster": DiscretePid(_gains(1.0, 0.05, 0.8), Ts, derivative_on="error")}]
    return plants, [kinds[j % len(kinds)] for j in range(n)]


KW = {"duration": 30.0, "noise_var": 0.09, "seed": list(range(40)),
      "disturbances": Disturbances.paper()}


@pytest.fixture(scope="module")
def mixed_batch():
    mp = pytest.MonkeyPatch()
    try:
        plants, ctls = _mixed()
        b, res = _batch(mp, plants, ctls, **KW)
    finally:
        mp.undo()
    return plants, ctls, b, res


def test_batch_packs_one_filter_per_run(mixed_batch):
    _, ctls, b, _ = mixed_batch
    assert isinstance(b, KernelBatch) and b.mf.shape == (len(ctls), 6)
    for i, c in enumerate(ctls):
        tf = next(iter(c.values())).gains.filter_tf
        if tf > 0:
            assert b.mf[i, 0] == 1.0
            np.testing.assert_array_equal(b.mf[i, 1:], measurement_filter_coefficients(tf, Ts))
        else:
            assert not np.any(b.mf[i])


def test_lane_kernel_agrees_with_scalar_kernel(mixed_batch):
    """With the filter on, the lane kernel equals the scalar kernel to rounding (as without:
    FMA contraction differs between packed and scalar code, docs/performance.md)."""
    _, _, b, _ = mixed_batch
    acc_s = np.zeros_like(b.acc)
    kern.run(b.replace(acc=acc_s))
    acc_l = np.zeros_like(b.acc)
    lanes.run(b.replace(acc=acc_l))
    np.testing.assert_allclose(acc_l, acc_s, rtol=1e-9, atol=1e-12)
    # the filter changes the runs that have it
    b0 = b.replace(acc=np.zeros_like(b.acc), mf=np.zeros((1, 6)))
    lanes.run(b0)
    on = b.mf[:, 0] > 0
    assert np.all(np.any(b0.acc[on] != acc_l[on], axis=1))
    np.testing.assert_array_equal(b0.acc[~on], acc_l[~on])


def test_lane_grouping_does_not_change_a_bit_with_filters(mixed_batch):
    _, _, b, _ = mixed_batch
    a1 = np.zeros_like(b.acc)
    lanes.run(b.replace(acc=a1))
    # a reversed batch order (other groups, other lanes)
    groups, _ = lanes.make_groups(b.dint, b.pidp, b.active, mf=b.mf)
    rev = np.ascontiguousarray(groups[::-1, ::-1])
    a2 = np.zeros_like(b.acc)
    lanes.run_lanes(b.W, b.dint, b.pidp, b.active, b.x0, b.ref, b.dfin, b.dthr, b.mdis,
                    b.sigma, b.seed, b.zx, b.zr, b.cfg, a2, b.rctl, float(b.pwp[0, 9]),
                    groups=rev, mf=b.mf)
    np.testing.assert_array_equal(a1, a2)
    # a lane group may not mix filtered and unfiltered runs
    on, off = int(np.nonzero(b.mf[:, 0] > 0)[0][0]), int(np.nonzero(b.mf[:, 0] == 0)[0][0])
    key = lanes.group_keys(b.dint, b.pidp, b.active, b.mf)
    assert key[on, 3] == 1 and key[off, 3] == 0


def test_unfiltered_runs_do_not_depend_on_filtered_neighbours(mixed_batch, monkeypatch):
    """filter_tf = 0 runs exactly as without any filter in the batch (both kernels)."""
    plants, ctls, b, res = mixed_batch
    off = [i for i, c in enumerate(ctls) if next(iter(c.values())).gains.filter_tf == 0]
    kw = dict(KW, seed=[KW["seed"][i] for i in off])
    b2, _ = _batch(monkeypatch, [plants[i] for i in off], [ctls[i] for i in off], **kw)
    assert b2.mf.shape[0] == 1 and not np.any(b2.mf)  # no filter anywhere: the placeholder
    np.testing.assert_array_equal(b.acc[off], b2.acc)
    r1 = simulate(plants, ctls, **KW)
    r2 = simulate([plants[i] for i in off], [ctls[i] for i in off], **kw)
    np.testing.assert_array_equal(r1.traces[off], r2.traces)
    assert res.metrics.iae.shape == (len(ctls),)
    assert b2.acc.shape == (len(off), len(ACC))


def test_channels_of_a_run_must_share_the_filter():
    ctl = {"fin": DiscretePid(_gains(2.0, 0.2, 1.5, 0.2), Ts),
           "thruster": DiscretePid(_gains(1.0, 0.05, 0.8, 0.1), Ts)}
    with pytest.raises(InputError) as e:
        simulate(condition("high"), ctl, duration=1.0)
    assert e.value.field == "filter_tf"
