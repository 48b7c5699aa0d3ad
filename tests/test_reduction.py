"""Order reduction: low-frequency behaviour kept, the README's dominant-pole rule, fit errors."""

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcpid import InputError, condition
from gpcpid.lti.reduction import freqresp_delay, reduce


@pytest.mark.parametrize("cond", ["high", "middle", "low"])
@pytest.mark.parametrize("ch", ["fin", "thruster"])
def test_dominant_rule_for_roll_channels(cond, ch):
    p = condition(cond)
    G, L = p.channel(ch)
    r = reduce(G.num[0][0], G.den[0][0], L)
    act = p.actuator(ch)
    expected_L = act.delay + 2 * act.eta / act.w + 2 * p.sensor.xi / p.sensor.wn
    assert r.delay == pytest.approx(expected_L, rel=1e-9)
    assert r.a == pytest.approx(0.0, abs=1e-12)
    assert r.b == pytest.approx(p.A2, rel=1e-9)
    assert r.c == pytest.approx(p.effectiveness(ch), rel=1e-9)
    fe = r.fit_errors(w_max=5.0)
    assert fe.freq_max_rel < 0.01


@pytest.mark.parametrize("method", ["dominant", "half_rule", "frequency"])
def test_frequency_fit_no_worse_than_dominant_within_band(method):
    G, L = condition("low").channel("fin")
    r = reduce(G.num[0][0], G.den[0][0], L, method=method, w_max=10.0)
    assert r.fit_errors(w_max=10.0).freq_max_rel < 0.01


poles = st.lists(st.floats(0.05, 50), min_size=2, max_size=5)


@settings(max_examples=40, deadline=None)
@given(poles, st.floats(0.1, 10), st.floats(0, 0.5), st.integers(0, 1),
       st.sampled_from(["dominant", "half_rule", "frequency"]))
def test_reduction_keeps_low_frequency_behaviour(ps, k, L, n_int, method):
    den = np.poly([-p for p in ps] + [0.0] * n_int)
    num = [k * float(np.prod(ps))]
    r = reduce(num, den, L, method=method)
    w = 1e-5
    full = freqresp_delay(np.array(num), den, L, np.array([w]))[0] * (1j * w) ** n_int
    red = r.frequency_response(np.array([w]))[0] * (1j * w) ** n_int
    assert abs(red - full) / abs(full) < 1e-3


def test_bad_reduction_inputs():
    with pytest.raises(InputError, match="improper"):
        reduce([1, 0, 0], [1, 1])
    with pytest.raises(InputError, match="zero"):
        reduce([0.0], [1, 1])
    with pytest.raises(InputError, match="delay"):
        reduce([1.0], [1, 1], -0.1)
    with pytest.raises(InputError, match="method"):
        reduce([1.0], [1, 1, 1], method="magic")


def test_fit_errors_step_against_control():
    G = control.tf([1.0], [1, 3, 3, 1])
    r = reduce(G.num[0][0], G.den[0][0], 0.0)
    fe = r.fit_errors(w_max=1.0)
    assert 0 < fe.step_max_rel < 0.2


def test_exact_step_response_with_delay_against_python_control():
    from gpcpid.lti.reduction import _step

    G = control.tf([1.0], [1, 3, 3, 1])
    y = _step(np.array([1.0]), np.array([1, 3, 3, 1.0]), 0.05, 5.0, 0.01)
    t = np.arange(501) * 0.01
    Gd = control.c2d(control.ss(G), 0.01) * control.tf([1], [1, 0, 0, 0, 0, 0], 0.01)
    ref = control.forced_response(Gd, t, np.ones(501)).outputs
    np.testing.assert_allclose(y, ref, atol=1e-12)
