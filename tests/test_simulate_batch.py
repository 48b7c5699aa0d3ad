"""Batches, seeds, threads, limits and the two channels not fighting."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

import gpcpid.sim.rng as _rng
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.errors import InputError
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import SIGNALS, simulate

Ts = 0.01
FIN = PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01)
THR = PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01)


def _ctl(aw="back-calculation", **kw):
    return {"fin": DiscretePid(FIN, Ts, anti_windup=aw, **kw),
            "thruster": DiscretePid(THR, Ts, anti_windup=aw, **kw)}


case = st.fixed_dictionaries({
    "cond": st.sampled_from(["high", "middle", "low"]),
    "fA1": st.floats(0.7, 1.3), "fA2": st.floats(0.7, 1.3),
    "fin_delay": st.sampled_from([0.0, 0.01, 0.015, 0.032]),
    "noise": st.sampled_from([0.0, 0.01, 0.09]),
    "seed": st.integers(0, 2**63),
    "aw": st.sampled_from(["back-calculation", "conditional", "none"]),
})


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases=st.lists(case, min_size=2, max_size=4), limits=st.booleans())
def test_batch_equals_runs_one_by_one(cases, limits):
    plants, ctls = [], []
    for c in cases:
        p = condition(c["cond"])
        plants.append(perturb(p, A1=p.A1 * c["fA1"], A2=p.A2 * c["fA2"],
                              fin_delay=c["fin_delay"]))
        ctls.append(_ctl(c["aw"]))
    kw = {"duration": 8.0, "limits": limits, "disturbances": Disturbances.paper()}
    batch = simulate(plants, ctls, noise_var=[c["noise"] for c in cases],
                     seed=[c["seed"] for c in cases], **kw)
    for i, c in enumerate(cases):
        one = simulate(plants[i], ctls[i], noise_var=c["noise"], seed=c["seed"], **kw)
        assert np.array_equal(batch.traces[i], one.traces[0], equal_nan=True)
        a, b = batch.metrics.run(i), one.metrics.run(0)
        assert a.keys() == b.keys()
        for k in a:
            assert (a[k] == b[k]) or (a[k] != a[k] and b[k] != b[k]), k


def test_results_do_not_depend_on_thread_count_or_recording():
    plants = [perturb(condition("middle"), A1=a) for a in np.linspace(0.7, 1.3, 7)]
    kw = {"duration": 20.0, "noise_var": 0.09, "seed": list(range(7))}
    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        r1 = simulate(plants, _ctl(), **kw)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        r2 = simulate(plants, _ctl(), **kw)
    finally:
        numba.set_num_threads(n0)
    assert np.array_equal(r1.traces, r2.traces)
    # without traces the lane kernel runs (gpcpid.sim.lanes): bit-identical to itself for
    # any thread count, equal to the traced kernel to rounding (FMA contraction differs between
    # scalar and packed code; docs/performance.md)
    try:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        r3 = simulate(plants, _ctl(), record=False, **kw)
        numba.set_num_threads(1)
        r4 = simulate(plants, _ctl(), record=False, **kw)
    finally:
        numba.set_num_threads(n0)
    for name in r1.metrics.NAMES:
        a, b = getattr(r1.metrics, name), getattr(r3.metrics, name)
        assert np.array_equal(b, getattr(r4.metrics, name), equal_nan=True)
        if a.dtype == bool:
            assert np.array_equal(a, b)
        else:
            np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-13, err_msg=name)


def test_noise_is_the_seeded_gaussian_stream():
    zero = {"fin": DiscretePid(PidGains(0.0, 0.0, 0.0), Ts)}
    res = simulate(condition("high"), zero, duration=30.0, reference=0.0, noise_var=0.09,
                   seed=12345)
    n = res.signal("roll_measured")[0]  # plant at rest: the reading is the noise alone
    expect = 0.3 * _rng.normal_samples(_rng.seed_to_state(12345), n.size)
    assert np.array_equal(n, expect)
    again = simulate(condition("high"), zero, duration=30.0, reference=0.0, noise_var=0.09,
                     seed=12345)
    assert np.array_equal(again.traces, res.traces)
    other = simulate(condition("high"), zero, duration=30.0, reference=0.0, noise_var=0.09,
                     seed=12346)
    assert not np.array_equal(other.traces, res.traces)


def test_normal_generator_statistics():
    z = _rng.normal_samples(np.uint64(2024), 400_000)
    assert abs(z.mean()) < 0.01 and abs(z.var() - 1.0) < 0.01
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # the tails are there (ziggurat tail branch) and not too heavy
    assert 0.0015 < np.mean(np.abs(z) > 3.0) < 0.0035
    assert abs(stats.kurtosis(z)) < 0.05


@settings(max_examples=8, deadline=None)
@given(kp=st.floats(0.1, 50.0), ki=st.floats(0.0, 5.0), kd=st.floats(0.0, 5.0),
       lim_f=st.floats(0.5, 20.0), lim_t=st.floats(0.1, 5.0),
       aw=st.sampled_from(["back-calculation", "conditional", "none"]),
       rate=st.sampled_from([float("inf"), 50.0]))
def test_saturated_commands_stay_within_limits(kp, ki, kd, lim_f, lim_t, aw, rate):
    g = PidGains(kp, ki, kd)
    ctl = {"fin": DiscretePid(g, Ts, anti_windup=aw, rate_limit=rate),
           "thruster": DiscretePid(g, Ts, anti_windup=aw, rate_limit=rate)}
    plant = perturb(condition("middle"), fin_limit=lim_f, thruster_limit=lim_t)
    res = simulate(plant, ctl, duration=5.0, noise_var=0.09, seed=1, divergence_bound=1e6)
    uf, ut = res.signal("u_fin")[0], res.signal("u_thruster")[0]
    ok = ~np.isnan(uf)
    assert np.all(np.abs(uf[ok]) <= lim_f) and np.all(np.abs(ut[ok]) <= lim_t)
    if rate < np.inf:
        assert np.all(np.abs(np.diff(uf[ok])) <= rate * Ts * (1 + 1e-12))
    sat = res.metrics.saturated_fin[0]
    assert 0.0 <= sat <= 1.0 or np.isnan(sat)


@pytest.mark.parametrize("aw", ["back-calculation", "conditional"])
def test_channels_do_not_fight_under_noise(aw):
    """200 s of noise (variance 0.09), both actuators, limits on: no sustained opposite
    saturation (zero net moment), commands bounded, integrators bounded and not drifting."""
    from gpcpid.gpc.autopilot import design_autopilot

    plant = condition("high")
    # the paper's literal structure (manual weights: two PIDs, two integrals)
    d = design_autopilot(plant, "both", p=30, m=6, weights="manual")
    ctl = {ch: cd.pid(anti_windup=aw) for ch, cd in d.channels.items()}
    runs = {T: simulate(plant, ctl, duration=T, noise_var=0.09, seed=7) for T in (200.0, 400.0)}
    r = runs[200.0]
    assert not r.diverged[0]
    uf, ut = r.signal("u_fin")[0], r.signal("u_thruster")[0]
    assert np.max(np.abs(uf)) <= 10.0 and np.max(np.abs(ut)) <= 3.0
    opposite = (np.abs(uf) >= 10.0) & (np.abs(ut) >= 3.0) & (np.sign(uf) != np.sign(ut))
    assert opposite.mean() < 0.01
    # the body follows the reference on average in the second half (no stalemate)
    roll = r.signal("roll")[0]
    assert abs(np.mean(roll[roll.size // 2:]) - 20.0) < 3.0
    imax200, imax400 = runs[200.0].integrator_max[0], runs[400.0].integrator_max[0]
    assert np.all(imax400 <= 1.05 * imax200 + 1.0)  # no drift with time
    assert np.all(np.abs(runs[400.0].integrators[0]) < 50.0)


def test_default_pair_has_no_bias_under_noise():
    """The default design (one shared integral, conditional integration) under the paper's
    noise: the roll's mean error after the transient stays small (no standing fight that
    holds the roll off the reference) and the thruster's mean command is near zero."""
    from gpcpid.gpc.autopilot import design_autopilot

    plant = condition("high")
    d = design_autopilot(plant, "both")
    r = simulate(plant, d, duration=200.0, noise_var=0.09, seed=2024)
    e = r.signal("reference")[0] - r.signal("roll")[0]
    assert abs(np.mean(e[5000:])) < 1.0
    assert abs(np.mean(r.signal("u_thruster")[0][5000:])) < 0.5


def test_batch_metrics_shape_and_signals():
    res = simulate([condition("middle")] * 3, _ctl(), duration=2.0, record=False)
    assert res.traces is None and len(res.metrics) == 3
    assert set(res.metrics.run(0)) >= {"iae", "ise", "itae", "overshoot", "rise_time",
                                        "settling_time", "steady_state_error",
                                        "error_variance", "energy_fin", "energy_thruster",
                                        "rms_fin", "rms_thruster", "saturated_fin",
                                        "saturated_thruster", "diverged"}
    assert SIGNALS[:4] == ("reference", "roll", "roll_rate", "roll_measured")


def test_scalar_kernel_without_traces_gives_the_traced_runs_numbers():
    """``kernel="scalar"`` without traces: the numbers of the same runs with traces (the same
    scalar kernel), bit for bit; the lane kernel's (``"auto"``) to rounding. A designed
    autopilot (pair mode, measurement filter, reference model) and plain PIDs, with noise."""
    from gpcpid.gpc.autopilot import design_autopilot

    for cond, ctl in (("middle", _ctl()), ("high", None)):
        plants = [perturb(condition(cond), A1=a) for a in (0.8, 1.0, 1.25)]
        ctl = ctl if ctl is not None else design_autopilot(condition(cond))
        kw = {"duration": 30.0, "noise_var": 0.09, "seed": [3, 4, 5]}
        traced = simulate(plants, ctl, **kw)
        scalar = simulate(plants, ctl, record=False, kernel="scalar", **kw)
        lanes = simulate(plants, ctl, record=False, **kw)
        assert scalar.traces is None
        assert np.array_equal(scalar.integrators, traced.integrators)
        for name in traced.metrics.NAMES:
            a, b, c = (getattr(r.metrics, name) for r in (traced, scalar, lanes))
            assert np.array_equal(a, b, equal_nan=a.dtype != bool), name
            if a.dtype == bool:
                assert np.array_equal(a, c), name
            else:
                np.testing.assert_allclose(c, a, rtol=1e-9, atol=1e-12, err_msg=name)
    # a batch past the serial limits: traced on the threads (run_batch), "scalar" one run
    # after the other on this thread: the same numbers
    plants = [perturb(condition("low"), A2=a) for a in np.linspace(0.7, 1.3, 70)]
    kw = {"duration": 3.0, "noise_var": 0.09, "seed": list(range(70))}
    traced = simulate(plants, _ctl(), **kw)
    scalar = simulate(plants, _ctl(), record=False, kernel="scalar", **kw)
    for name in traced.metrics.NAMES:
        a, b = getattr(traced.metrics, name), getattr(scalar.metrics, name)
        assert np.array_equal(a, b, equal_nan=a.dtype != bool), name
    with pytest.raises(InputError, match="kernel"):
        simulate(condition("high"), _ctl(), duration=1.0, kernel="lanes")
