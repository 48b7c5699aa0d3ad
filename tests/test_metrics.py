"""Streaming metrics against their definitions computed from whole traces."""

from __future__ import annotations

import math

import pytest

from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.errors import InputError
from gpcpid.plant import condition
from gpcpid.sim.metrics import METRIC_NAMES, MetricOptions, Metrics, metrics_from_trace
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
FIN = PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01)
THR = PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01)
CTL = {"fin": DiscretePid(FIN, Ts), "thruster": DiscretePid(THR, Ts)}


def _check(res, i=0, rtol=1e-9):
    tr = {n: res.signal(n)[i] for n in res.signals}
    c = res.controllers[i]
    lim = {ch: (c[ch].u_min, c[ch].u_max) if ch in c else (-math.inf, math.inf)
           for ch in ("fin", "thruster")}
    ref = metrics_from_trace(res.t, tr["reference"], tr["roll"], tr["u_fin"], tr["u_thruster"],
                             limits_fin=lim["fin"], limits_thruster=lim["thruster"],
                             options=res.metrics.options)
    got = res.metrics.run(i)
    for k in METRIC_NAMES:
        a, b = got[k], ref[k]
        if isinstance(b, bool) or (isinstance(b, float) and math.isnan(b)):
            assert (a == b) or (math.isnan(a) and math.isnan(b)), k
        else:
            assert a == pytest.approx(b, rel=rtol, abs=1e-12), k
    return got


@pytest.mark.parametrize("reference", ["step:20", "step:-5:1", "ramp:0.5", "square:10:8"])
def test_streaming_metrics_equal_trace_definitions(reference):
    res = simulate(condition("middle"), CTL, duration=40.0, reference=reference,
                   noise_var=0.01, seed=3, disturbances=Disturbances.paper())
    _check(res)


def test_metrics_with_saturation_and_options():
    opts = MetricOptions(rise_low=0.05, rise_high=0.95, settling_band=0.05, steady_window=5.0,
                         variance_window=(5.0, 25.0))
    res = simulate(condition("high"), CTL, duration=60.0, metric_options=opts)
    got = _check(res)
    assert got["saturated_fin"] > 0.0 and got["max_abs_fin"] == 10.0


def test_analytic_values_with_idle_controllers():
    zero = {"fin": DiscretePid(PidGains(0.0, 0.0, 0.0), Ts)}
    res = simulate(condition("high"), zero, duration=10.0, reference="step:2")
    m = res.metrics.run(0)
    n = 1001
    assert m["iae"] == pytest.approx(Ts * n * 2.0)
    assert m["ise"] == pytest.approx(Ts * n * 4.0)
    assert m["itae"] == pytest.approx(Ts * 2.0 * Ts * n * (n - 1) / 2)
    assert m["overshoot"] == 0.0
    assert math.isnan(m["rise_time"]) and math.isnan(m["settling_time"])
    # the default 10-s steady-state window is the whole 10-s run: no steady state (issue 21)
    assert math.isnan(m["steady_state_error"]) and math.isnan(m["limit_cycle_deg"])
    assert math.isnan(m["error_variance"])  # default window starts at 20 s
    five = simulate(condition("high"), zero, duration=10.0, reference="step:2",
                    metric_options=MetricOptions(steady_window=5.0)).metrics.run(0)
    assert five["steady_state_error"] == pytest.approx(2.0) and five["limit_cycle_deg"] == 0.0
    assert m["energy_fin"] == 0.0 and m["saturated_fin"] == 0.0 and not m["diverged"]


def test_step_metrics_on_a_good_loop():
    res = simulate(condition("middle"), CTL, duration=60.0)
    m = _check(res)
    assert 0 < m["rise_time"] < 10 and 0 <= m["overshoot"] < 100
    assert m["rise_time"] < m["settling_time"] < 60
    assert abs(m["steady_state_error"]) < 0.05


def test_windows_and_options_validation():
    o = MetricOptions()
    k_ss0, k0, k1 = o.windows(20001, Ts)
    assert (k_ss0, k0, k1) == (19000, 2000, 20001)
    assert MetricOptions(variance_window=(1.0, 2.0)).windows(1001, Ts)[1:] == (100, 201)
    # a steady-state window reaching back to t = 0 is empty (k_ss0 = n); one sample shorter
    # than the run starts at the second sample
    assert o.windows(1001, Ts)[0] == 1001 and o.windows(1002, Ts)[0] == 1
    with pytest.raises(InputError, match="rise_low"):
        MetricOptions(rise_low=0.9, rise_high=0.1)
    with pytest.raises(InputError, match="settling_band"):
        MetricOptions(settling_band=1.5)
    with pytest.raises(InputError, match="variance_window"):
        MetricOptions(variance_window=(5.0, 1.0))


def test_metrics_object_is_typed_and_read_only():
    res = simulate([condition("middle")] * 2, CTL, duration=5.0, record=False)
    m = res.metrics
    assert isinstance(m, Metrics) and m.diverged.dtype == bool
    with pytest.raises(ValueError, match="read-only"):
        m.iae[0] = 0.0
    both = Metrics.concat([m, m.take([0])])
    assert len(both) == 3 and both.iae[2] == m.iae[0]
    assert set(m.columns()) == set(METRIC_NAMES)
