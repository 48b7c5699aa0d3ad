"""Exact ZOH discretisation with delays, against python-control and a fine-grid reference."""

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from gpcpid.lti.zoh import delayed_ss, split_delay, zoh_input_delays

G = control.tf([2.0, 1.0], [1.0, 3.0, 2.0, 0.0])
S = control.ss(G)


@pytest.mark.parametrize("d", [0, 1, 3])
def test_integer_delay_matches_c2d_times_z_minus_d(d):
    T = 0.01
    D = delayed_ss(S.A, S.B, S.C, S.D, T, d * T)
    ref = control.c2d(S, T, "zoh") * control.tf([1], [1] + [0] * d, T)
    w = np.linspace(0.01, np.pi / T * 0.99, 40)
    z = np.exp(1j * w * T)
    np.testing.assert_allclose(D(z).ravel(), ref(z).ravel(), rtol=1e-9)


def _fine_reference(A, B, L, T, u, sub=2000):
    """Brute force: piecewise-constant delayed input on a fine grid of T/sub steps."""
    n = A.shape[0]
    h = T / sub
    Phi = expm(A * h)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B.reshape(n, 1)
    Gam = expm(M * h)[:n, n]
    x = np.zeros(n)
    out = [x.copy()]
    K = len(u)
    for k in range(K - 1):
        for j in range(sub):
            t = k * T + (j + 0.5) * h - L
            idx = int(np.floor(t / T + 1e-12))
            uu = u[idx] if idx >= 0 else 0.0
            x = Phi @ x + Gam * uu
        out.append(x.copy())
    return np.array(out)


def test_fractional_delay_exact_against_fine_grid():
    A = np.array([[0.0, 1.0], [-4.0, -0.8]])
    B = np.array([0.0, 4.0])
    T, L = 0.01, 0.0137
    rng = np.random.default_rng(1)
    u = rng.standard_normal(30)
    Phi, G0, G1, d = zoh_input_delays(A, B.reshape(2, 1), T, [L])
    x = np.zeros(2)
    xs = [x]
    for k in range(len(u) - 1):
        ua = u[k - d[0]] if k - d[0] >= 0 else 0.0
        ub = u[k - d[0] - 1] if k - d[0] - 1 >= 0 else 0.0
        x = Phi @ x + G0[:, 0] * ua + G1[:, 0] * ub
        xs.append(x)
    ref = _fine_reference(A, B, L, T, u, sub=1000)
    # the fine reference has midpoint sampling error O((T/sub)^2): tolerance reflects it
    np.testing.assert_allclose(np.array(xs), ref, atol=1e-9 * 100, rtol=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.floats(0, 0.2), st.sampled_from([0.01, 0.005, 0.02]))
def test_split_delay(L, T):
    d, eps = split_delay(L, T)
    assert 0 <= eps < T
    assert d * T + eps == pytest.approx(L, abs=1e-12)


def test_dc_gain_kept_by_exact_delay():
    Gs = control.ss(control.tf([3.0], [1.0, 2.0]))
    D = delayed_ss(Gs.A, Gs.B, Gs.C, Gs.D, 0.01, 0.0234)
    assert control.dcgain(D) == pytest.approx(1.5, rel=1e-10)
