"""The measurement filter F(s) = 1/(1 + s Tf + (s Tf)^2/2): its discrete form against scipy's
bilinear transform and lfilter, and its place in the PID's transfer functions and loop state
space (against python-control's series connection)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from gpcpid.control.measurement_filter import (
    measurement_filter_coefficients,
    measurement_filter_init,
    measurement_filter_ss,
    measurement_filter_step,
    measurement_filter_tf,
)
from gpcpid.control.pid import PidGains, loop_controller, pid_tf_coefficients
from gpcpid.errors import InputError


@pytest.mark.parametrize("tf", [0.005, 0.04, 0.4, 3.0])
@pytest.mark.parametrize("Ts", [0.01, 0.002])
def test_coefficients_are_scipys_bilinear_transform(tf: float, Ts: float) -> None:
    bz, az = signal.bilinear([1.0], [tf * tf / 2.0, tf, 1.0], fs=1.0 / Ts)
    num, den = measurement_filter_tf(tf, Ts)
    np.testing.assert_allclose(num, bz / az[0], rtol=1e-12)
    np.testing.assert_allclose(den, az / az[0], rtol=1e-12)
    # DC gain 1 (den(1) = 4/a0 is a cancellation of O(1) terms: rounding ~ a0 eps)
    assert abs(np.polyval(num, 1.0) / np.polyval(den, 1.0) - 1.0) < 1e-9
    assert np.all(np.abs(np.roots(den)) < 1.0)


def test_no_filter_is_identity() -> None:
    assert list(measurement_filter_coefficients(0.0, 0.01)) == [1.0, 0.0, 0.0, 0.0, 0.0]
    num, den = measurement_filter_tf(0.0, 0.01)
    assert list(num) == [1.0] and list(den) == [1.0]
    g = PidGains(kp=2.0, ki=0.5, kd=0.1)
    assert g.filter_tf == 0.0
    assert pid_tf_coefficients(g, 0.01)[1][0].tolist() == pid_tf_coefficients(
        PidGains(kp=2.0, ki=0.5, kd=0.1, filter_tf=0.0), 0.01)[1][0].tolist()


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_bad_filter_tf_names_the_field(bad: float) -> None:
    with pytest.raises(InputError, match="filter_tf"):
        PidGains(kp=1.0, ki=1.0, kd=0.0, filter_tf=bad)


@settings(max_examples=30, deadline=None)
@given(tf=st.floats(1e-3, 2.0), y0=st.floats(-50.0, 50.0), seed=st.integers(0, 2**31))
def test_step_matches_lfilter_from_rest(tf: float, y0: float, seed: int) -> None:
    Ts = 0.01
    c = measurement_filter_coefficients(tf, Ts)
    y = y0 + np.random.default_rng(seed).normal(size=300)
    num, den = measurement_filter_tf(tf, Ts)
    zi = signal.lfiltic(num, den, [y0, y0], [y0, y0])
    ref, _ = signal.lfilter(num, den, y, zi=zi)
    s = np.array(measurement_filter_init(c, y0))
    out = np.empty_like(y)
    for k, yk in enumerate(y):
        out[k], s = measurement_filter_step(c, s, yk)
    np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10 * (1 + abs(y0)))
    # at rest: a constant measurement comes out unchanged
    s = np.array(measurement_filter_init(c, y0))
    yf, _ = measurement_filter_step(c, s, y0)
    assert abs(yf - y0) <= 1e-12 * (1 + abs(y0))


def test_state_space_is_the_transfer_function() -> None:
    A, B, C, D = measurement_filter_ss(0.3, 0.01)
    n, d = measurement_filter_tf(0.3, 0.01)
    ss = control.ss(A, B, C, D, 0.01)
    z = np.exp(1j * np.geomspace(1e-2, np.pi / 0.01, 50) * 0.01)
    np.testing.assert_allclose(ss(z).ravel(), np.polyval(n, z) / np.polyval(d, z), rtol=1e-10,
                               atol=1e-12)


@pytest.mark.parametrize("don", ["measurement", "error"])
def test_pid_with_filter_is_the_series_connection(don: str) -> None:
    Ts = 0.01
    g0 = PidGains(kp=3.0, ki=2.0, kd=0.4, tf=0.01)
    g = PidGains(kp=3.0, ki=2.0, kd=0.4, tf=0.01, filter_tf=0.2)
    (nr0, dr0), (ny0, dy0) = pid_tf_coefficients(g0, Ts, setpoint_weight=0.5, derivative_on=don)
    (nr, dr), (ny, dy) = pid_tf_coefficients(g, Ts, setpoint_weight=0.5, derivative_on=don)
    F = control.tf(*measurement_filter_tf(0.2, Ts), Ts)
    cy_ref = F * control.tf(ny0, dy0, Ts)
    # polynomials in z with roots near z = 1: evaluation error grows like 1/|z - 1|^2
    z = np.exp(1j * np.geomspace(1e-3, np.pi / Ts, 80) * Ts)
    np.testing.assert_allclose(np.polyval(ny, z) / np.polyval(dy, z), cy_ref(z),
                               rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.polyval(nr, z) / np.polyval(dr, z),
                               np.polyval(nr0, z) / np.polyval(dr0, z), rtol=1e-7)
    # the loop's state space: u = Cr r - Cy y
    A, B, C, D = loop_controller({"fin": (g, 0.0, don, 0.5)}, Ts)
    ss = control.ss(A, B, C, D, Ts)
    H = ss(z)  # (2 outputs, 2 inputs, N)
    np.testing.assert_allclose(H[0, 1], -cy_ref(z), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(H[0, 0], np.polyval(nr0, z) / np.polyval(dr0, z), rtol=1e-7)
    np.testing.assert_allclose(H[1], 0.0)


def test_loop_controller_shares_one_filter_and_refuses_two() -> None:
    Ts = 0.01
    g1 = PidGains(kp=3.0, ki=2.0, kd=0.4, filter_tf=0.1)
    g2 = PidGains(kp=1.0, ki=0.0, kd=0.2, filter_tf=0.1)
    A, *_ = loop_controller({"fin": (g1, 0.0, "measurement"),
                             "thruster": (g2, 0.0, "measurement")}, Ts)
    A0, *_ = loop_controller({"fin": (PidGains(3.0, 2.0, 0.4), 0.0, "measurement"),
                              "thruster": (PidGains(1.0, 0.0, 0.2), 0.0, "measurement")}, Ts)
    assert A.shape[0] == A0.shape[0] + 2
    with pytest.raises(InputError, match="filter_tf"):
        loop_controller({"fin": (g1, 0.0, "measurement"),
                         "thruster": (PidGains(1.0, 0.0, 0.2, filter_tf=0.2), 0.0,
                                      "measurement")}, Ts)
