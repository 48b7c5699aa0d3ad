"""The SIMD lane-group kernel (gpcpid.sim.lanes): a run's numbers do not depend on its
batch, lane group or lane, and they agree with the scalar kernel (gpcpid.sim.kernel) to rounding.

The two kernels run the same equations (pid.pid_update / pair_update inlined, the plant update
and metric accumulators of gpcpid.sim.step); they are not bit-identical to each other because
LLVM contracts multiply-adds into FMAs differently in scalar and packed code (see
docs/performance.md), so that comparison has a tolerance, while every comparison *within* the
lane kernel is bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gpcpid.sim.kernel as _kernel
import gpcpid.sim.lanes as _kernel_lanes
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.layout import ACC, KernelBatch
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
FIN = PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01)
THR = PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01)
EXACT = ("n_steps", "diverged", "ss_n", "var_n", "valve", "fire_thr")


def _cases():
    """Plants and controllers covering every branch of the loop: independent channels and
    both pair modes, one channel only, anti-windup modes, rate limit, post filter, derivative
    on the error, fractional and integer delays; with KW: noise, disturbances on the three
    inputs, initial rolls, runs that stop (diverge) at the first sample and later."""
    base = condition("high")
    rng = np.random.default_rng(3)
    ctls = [
        {"fin": DiscretePid(FIN, Ts), "thruster": DiscretePid(THR, Ts)},
        {"fin": DiscretePid(FIN, Ts, overflow=0.4, anti_windup="conditional"),
         "thruster": DiscretePid(PidGains(1.0, 0.0, 0.8), Ts)},
        {"fin": DiscretePid(PidGains(2.0, 0.0, 1.5), Ts, rate_limit=40.0),
         "thruster": DiscretePid(THR, Ts, overflow=2.0, derivative_on="error")},
        {"fin": DiscretePid(FIN, Ts, anti_windup="none", post=0.2)},
        {"thruster": DiscretePid(THR, Ts, setpoint_weight=0.5)},
        {"fin": DiscretePid(PidGains(-40.0, 0.0, 0.0), Ts)},
    ]
    plants, cs = [], []
    for j in range(24):
        f1, f2 = rng.uniform(0.7, 1.3, 2)
        plants.append(perturb(base, A1=base.A1 * f1, A2=base.A2 * f2,
                              fin_delay=(0.0, 0.015, 0.032)[j % 3]))
        cs.append(ctls[j % len(ctls)])
    return plants, cs


def _capture(monkeypatch, plants, ctls, **kw):
    """The KernelBatch of a record=False simulate() call."""
    got = {}

    def spy(batch):  # capture only; the tests run the kernels themselves
        got["batch"] = batch

    monkeypatch.setattr(_kernel_lanes, "run", spy)
    simulate(plants, ctls, record=False, **kw)
    monkeypatch.undo()
    return got["batch"]


X0 = np.zeros((24, 8))
X0[11, 0] = 30.0  # starts beyond the bound
X0[10, 0] = -3.0  # another initial roll (step-response bookkeeping from phi0)
# the pair-mode runs with the fin holding the integral overshoot past 25 deg: they stop there
KW = {"duration": 12.0, "divergence_bound": 25.0, "x0": X0,
      "noise_var": [0.0, 0.04, 0.09] * 8, "seed": list(range(24)),
      "disturbances": Disturbances(fin=0.5, fin_start=3.0, thruster=0.2, thruster_start=5.0,
                                   moment=0.1, moment_start=7.0)}


@pytest.fixture(scope="module")
def batch():
    mp = pytest.MonkeyPatch()
    plants, ctls = _cases()
    args = _capture(mp, plants, ctls, **KW)
    assert _kernel_lanes.supports(args)
    # (the SimulationResult of the captured call froze the batch's reference_seen array: a
    # writable copy, as the kernel sees it inside simulate, keeps the kernels' signatures
    # those of simulate, compiled once)
    args = dataclasses.replace(args, rctl=args.rctl.copy())
    return plants, ctls, args


def _lanes(b, groups=None):
    out = np.full_like(b.acc, -7.0)
    _kernel_lanes.run_lanes(b.W, b.dint, b.pidp, b.active, b.x0, b.ref, b.dfin, b.dthr, b.mdis,
                            b.sigma, b.seed, b.zx, b.zr, b.cfg, out, b.rctl, float(b.pwp[0, 9]),
                            groups=groups)
    return out


def _same(a, b):
    return np.array_equal(a, b, equal_nan=True)


def test_the_cases_cover_the_modes_and_a_divergence(batch):
    _, _, args = batch
    acc = _lanes(args)
    modes = _kernel_lanes.pair_modes(args.pidp, args.active)
    assert set(modes.tolist()) == {0, 1, 2}
    div = acc[:, ACC.index("diverged")] > 0
    n = acc[:, ACC.index("n_steps")]
    assert div[11] and n[11] == 0 and div[1] and 0 < n[1] < 1201 and not div[0]
    assert 0 < div.sum() < 12
    assert np.all(acc != -7.0)  # every accumulator of every run written


def test_grouping_and_lane_position_do_not_change_a_bit(batch):
    _, _, args = batch
    ref = _lanes(args)
    G = _kernel_lanes.G
    key = _kernel_lanes.group_keys(args.dint, args.pidp, args.active)
    rng = np.random.default_rng(0)
    for _ in range(3):  # each run alone, at a random lane, among copies of others of its kind
        groups = []
        for i in rng.permutation(len(ref)):
            same = np.nonzero(np.all(key == key[i], axis=1))[0]
            g = rng.choice(same, G)
            g[rng.integers(G)] = i
            groups.append(g)
        acc = _lanes(args, np.array(groups))
        assert _same(acc, ref)
    # a run at every lane position of one group
    groups = np.array([np.roll(np.r_[0, np.full(G - 1, 6)], j) for j in range(G)])
    acc = _lanes(args, groups)
    assert _same(acc[[0, 6]], ref[[0, 6]])
    with pytest.raises(ValueError):
        _lanes(args, np.array([np.r_[0, np.full(G - 1, 1)]]))  # two kinds in one group


def test_a_run_alone_equals_its_row_in_a_batch(batch, monkeypatch):
    plants, ctls, args = batch
    ref = _lanes(args)
    for i in (0, 1, 2, 5, 7):
        one = _capture(monkeypatch, plants[i], ctls[i], duration=KW["duration"],
                       noise_var=KW["noise_var"][i], seed=KW["seed"][i],
                       disturbances=KW["disturbances"], divergence_bound=25.0, x0=X0[i])
        assert _same(_lanes(one)[0], ref[i])


def test_agrees_with_the_scalar_kernel_to_rounding(batch):
    _, _, args = batch
    new = _lanes(args)
    old = np.full_like(new, -7.0)
    _kernel.run(args.replace(acc=old))
    for j, name in enumerate(ACC):
        x, y = new[:, j], old[:, j]
        if name in EXACT:
            assert _same(x, y), name
        else:
            fin = np.isfinite(y)
            assert _same(np.isfinite(x), fin), name
            assert _same(x[~fin], y[~fin]), name
            np.testing.assert_allclose(x[fin], y[fin], rtol=1e-9, atol=1e-12, err_msg=name)


def test_unsupported_calls_go_to_the_scalar_kernel(batch):
    _, _, args = batch
    assert not _kernel_lanes.supports(args.replace(record=True))  # traces
    pwp = args.pwp.copy()
    pwp[0, 0] = 1.0  # an on/off thruster
    assert not _kernel_lanes.supports(args.replace(pwp=pwp))
    ssk = np.full(args.n, -1, dtype=np.int64)  # (state-space controllers)
    assert not _kernel_lanes.supports(args.replace(ssk=ssk, ssm=np.zeros((1, 2, 2))))
    assert not _kernel_lanes.supports(args.arrays())  # not a KernelBatch
    assert isinstance(args, KernelBatch)


# ---- feedforward commands (KernelBatch.uff, gpcpid.control.feedforward) ------------------


def _lanes_ff(b, uff, groups=None):
    out = np.full_like(b.acc, -7.0)
    _kernel_lanes.run_lanes(b.W, b.dint, b.pidp, b.active, b.x0, b.ref, b.dfin, b.dthr, b.mdis,
                            b.sigma, b.seed, b.zx, b.zr, b.cfg, out, b.rctl, float(b.pwp[0, 9]),
                            groups=groups, mf=b.mf, uff=uff)
    return out


def _scalar(b):
    out = np.full_like(b.acc, -7.0)
    _kernel.run(b.replace(acc=out))
    return out


def _agree(new, old):
    for j, name in enumerate(ACC):
        x, y = new[:, j], old[:, j]
        if name in EXACT:
            assert _same(x, y), name
        else:
            fin = np.isfinite(y)
            assert _same(np.isfinite(x), fin), name
            assert _same(x[~fin], y[~fin]), name
            np.testing.assert_allclose(x[fin], y[fin], rtol=1e-9, atol=1e-12, err_msg=name)


def _synthetic_uff(b):
    """Per run, smooth feedforward commands of both actuators (a few tenths of a degree,
    different per run and channel, with a step), shape ``(n, nk, 2)``."""
    k = np.arange(b.n_samples) * Ts
    n = b.n
    uff = np.empty((n, b.n_samples, 2))
    for i in range(n):
        uff[i, :, 0] = 0.3 * np.sin(0.7 * k + i) + np.where(k > 2.0, 0.2, 0.0)
        uff[i, :, 1] = -0.1 * np.cos(1.1 * k + 2 * i) + np.where(k > 4.0, -0.05, 0.0)
    return uff


def test_feedforward_runs_on_the_lane_kernel_and_agrees_with_the_scalar_kernel(batch):
    """Every pair mode, one channel only, noise, divergence (the cases of ``batch``) with
    feedforward commands: the lane kernel takes them, agrees with the scalar kernel to
    rounding, its grouping changes no bit, and the commands matter; zero commands are the
    runs without feedforward, bit for bit."""
    _, _, args = batch
    uff = _synthetic_uff(args)
    fb = args.replace(uff=uff)
    assert _kernel_lanes.supports(fb)
    new = _lanes_ff(args, uff)
    _agree(new, _scalar(fb))
    plain = _lanes(args)
    moved = [j for j, name in enumerate(ACC) if name not in EXACT and name != "valve"]
    assert not _same(new[:, moved], plain[:, moved])  # the feedforward reaches the loop
    assert _same(_lanes_ff(args, np.zeros_like(uff)), plain)  # ... and 0 is no feedforward
    G = _kernel_lanes.G
    groups = np.array([np.roll(np.r_[0, np.full(G - 1, 6)], j) for j in range(G)])
    assert _same(_lanes_ff(args, uff, groups)[[0, 6]], new[[0, 6]])
    # one command sequence for every run ((1, nk, 2)) is that sequence in every row
    one = np.repeat(uff[:1], args.n, axis=0)
    assert _same(_lanes_ff(args, uff[:1]), _lanes_ff(args, one))


@pytest.mark.parametrize("noisy", [False, True])
def test_default_design_batches_run_on_the_lane_kernel(monkeypatch, noisy):
    """The default design (measurement filter, reference model, feedforward, pair mode) over
    dispersed plants: its batch has feedforward commands, runs on the lane kernel and agrees
    with the scalar kernel to rounding."""
    from gpcpid.gpc.autopilot import design_autopilot

    base = condition("high")
    d = design_autopilot(base, "both")
    assert d.feedforward is not None and d.feedforward.filter_tf > 0
    rng = np.random.default_rng(5)
    plants = [perturb(base, A1=base.A1 * f1, A2=base.A2 * f2)
              for f1, f2 in rng.uniform(0.7, 1.3, (8, 2))]
    kw = {"noise_var": 0.09, "seed": list(range(8)),
          "disturbances": Disturbances.paper()} if noisy else {}
    b = _capture(monkeypatch, plants, d, duration=30.0, reference="step:20", **kw)
    assert b.uff.shape[1] == b.n_samples and np.any(b.uff != 0)
    assert _kernel_lanes.supports(b)
    _agree(_lanes_ff(b, b.uff), _scalar(b))
