"""Plant models against the paper's printed transfer functions (eq. 26-28)."""

import math

import control
import numpy as np
import pytest

from gpcpid import InputError, RollPlant, condition, from_physical
from gpcpid.plant.roll import Actuator


@pytest.mark.parametrize(("name", "A1", "A2"), [("high", 0.02, 0.1), ("middle", 1.0, 0.1),
                                                 ("low", 20.0, 1.0)])
def test_presets_match_eq26_28(name, A1, A2):
    p = condition(name)
    G, L = p.channel("fin")
    # eq. 26: A1/(s(s+A2)) * 3600/(s^2+72s+3600) e^{-0.01 s}, then the sensor
    ref = (control.tf([A1], [1, A2, 0]) * control.tf([3600], [1, 72, 3600])
           * control.tf([(2 * math.pi * 100) ** 2],
                        [1, 2 * 0.7 * 2 * math.pi * 100, (2 * math.pi * 100) ** 2]))
    w = np.logspace(-2, 3, 50)
    np.testing.assert_allclose(G(1j * w), ref(1j * w), rtol=1e-10)
    assert L == pytest.approx(0.01)
    Gt, _ = p.channel("thruster")
    ref_t = (control.tf([0.35], [1, A2, 0]) * control.tf([4900], [1, 105, 4900])
             * control.tf([(2 * math.pi * 100) ** 2],
                          [1, 2 * 0.7 * 2 * math.pi * 100, (2 * math.pi * 100) ** 2]))
    np.testing.assert_allclose(Gt(1j * w), ref_t(1j * w), rtol=1e-10)


def test_state_space_equals_channel_transfer_functions():
    p = condition("middle")
    A, B, C, D = p.state_space()
    ss = control.ss(A, B, C, D)
    w = np.logspace(-1, 3, 30)
    for i, ch in enumerate(("fin", "thruster")):
        G, _ = p.channel(ch)
        H = control.ss(A, B[:, i:i + 1], C[:1], D[:1, i:i + 1])
        np.testing.assert_allclose(H(1j * w).ravel(), G(1j * w).ravel(), rtol=1e-8)
    # disturbance moment enters as 1/(s(s+A2)) to phi
    Hd = control.ss(A, B[:, 2:3], C[1:2], D[1:2, 2:3])
    np.testing.assert_allclose(Hd(1j * w).ravel(), 1 / ((1j * w) * (1j * w + 0.1)), rtol=1e-8)
    assert ss.nstates == 8


def test_from_physical_eq2_3():
    p = from_physical(qbar=2e4, S=0.03, d=0.2, V=500.0, Ixx=10.0, Cl_omega=-5.0,
                      Cl_delta_a=0.1, arm=0.35, force_gain=10.0)
    assert p.A2 == pytest.approx(2e4 * 0.03 * 0.04 * 5.0 / (2 * 500.0 * 10.0))
    assert p.A1 == pytest.approx(2e4 * 0.03 * 0.2 * 0.1 / 10.0)
    assert p.KA3 == pytest.approx(10 * 0.35 / 10)


@pytest.mark.parametrize("bad", [
    dict(A1=float("nan"), A2=0.1, KA3=0.35),
    dict(A1=0.0, A2=0.1, KA3=0.0),
    dict(A1=1.0, A2=float("inf"), KA3=0.35),
])
def test_bad_plant(bad):
    with pytest.raises(InputError):
        RollPlant(**bad)


def test_bad_actuator_and_condition():
    with pytest.raises(InputError, match="eta"):
        Actuator(w=60, eta=0.0, delay=0.01, name="fin")
    with pytest.raises(InputError, match="delay"):
        Actuator(w=60, eta=0.6, delay=-1, name="fin")
    with pytest.raises(InputError, match="condition"):
        condition("space")
    with pytest.raises(InputError, match="qbar"):
        from_physical(qbar=-1, S=1, d=1, V=1, Ixx=1, Cl_omega=-1, Cl_delta_a=1, arm=1,
                      force_gain=1)


def test_frozen_and_replace():
    p = condition("high")
    q = p.replace(A1=0.03)
    assert q.A1 == 0.03 and p.A1 == 0.02
    with pytest.raises(AttributeError):
        p.A1 = 1.0  # type: ignore[misc]
