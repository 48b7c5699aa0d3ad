"""The per-phase tracking metrics of a flight against closed forms: a first-order response's 2 %
settling time ``tau ln(50)``, an underdamped second-order response's overshoot
``exp(-zeta pi / sqrt(1 - zeta^2))`` (Ogata, Modern Control Engineering, eq. 5-21), and the
time-optimal bound against :func:`gpcpid.analysis.time_optimal.bang_bang_time`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcpid.analysis.time_optimal import bang_bang_time
from gpcpid.errors import InputError
from gpcpid.flight.phases import TrackingSpec, phase_bounds, phase_metrics
from gpcpid.plant import RollPlant

TS = 1e-3
PLANT = RollPlant(A1=1.0, A2=0.1, KA3=0.35)


def _flight(y_of_t, t_step=1.0, T=40.0, A=20.0):
    t = np.arange(0.0, T, TS)
    r = np.where(t >= t_step, A, 0.0)
    y = np.where(t >= t_step, y_of_t(np.maximum(t - t_step, 0.0)), 0.0)
    return t, r, y


def test_phase_bounds_split_at_every_change():
    r = np.array([0, 0, 1, 1, 1, -2, -2.0])
    assert phase_bounds(r) == [(0, 2), (2, 5), (5, 7)]
    with pytest.raises(InputError):
        phase_bounds(np.array([]))


def test_first_order_settling_time_and_bound():
    tau = 2.0
    t, r, y = _flight(lambda s: 20.0 * (1.0 - np.exp(-s / tau)))
    ph = phase_metrics(t, r, y, [(np.zeros_like(t), 10.0)], [PLANT] * t.size,
                       actuators=("fin",), spec=TrackingSpec(settle_factor=100.0))
    assert len(ph) == 2 and ph[0].hold and ph[0].meets
    p = ph[1]
    assert p.settling_s == pytest.approx(tau * math.log(50.0), abs=2 * TS)
    t1, t2 = bang_bang_time(20.0, PLANT.A2, PLANT.A1 * 10.0)
    assert p.bound_s == pytest.approx(t1 + t2 + PLANT.fin.delay, rel=1e-12)
    assert p.overshoot == 0.0 and p.meets and p.reason is None
    assert p.settle_ratio == pytest.approx(p.settling_s / p.bound_s)


@pytest.mark.parametrize("zeta", [0.3, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    wn = 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.atan2(math.sqrt(1 - zeta**2), zeta)

    def y(s):
        return 20.0 * (1 - np.exp(-zeta * wn * s) * np.sin(wd * s + phi) / math.sqrt(1 - zeta**2))

    t, r, yy = _flight(y)
    p = phase_metrics(t, r, yy, [], [PLANT] * t.size, spec=TrackingSpec(settle_factor=100.0))[1]
    assert p.overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)),
                                        rel=1e-4)
    assert p.meets == (p.overshoot <= 0.05)


def test_saturation_in_steady_flight_and_unsettled_phase():
    tau = 1.0
    t, r, y = _flight(lambda s: 20.0 * (1.0 - np.exp(-s / tau)))
    u = np.where(t > 30.0, 10.0, 1.0)  # on the fin's limit late in the phase
    p = phase_metrics(t, r, y, [(u, 10.0)], [PLANT] * t.size,
                      spec=TrackingSpec(settle_factor=100.0))[1]
    assert not p.meets and "limit" in p.reason and 0 < p.saturated_steady < 1
    # a response that never enters the band
    t, r, y = _flight(lambda s: 19.0 * (1.0 - np.exp(-s)))
    p = phase_metrics(t, r, y, [], [PLANT] * t.size)[1]
    assert p.settling_s is None and not p.meets and "not settled" in p.reason
