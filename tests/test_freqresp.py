"""The frequency-response core (gpcpid.analysis.freqresp) and the one robustness check of the
weight searches (LoopModel.feasible_response)."""

from __future__ import annotations

import math

import numpy as np

from gpcpid.analysis.freqresp import (
    PlantResponse,
    RollPlantResponse,
    frequency_grid,
    input_loop,
    sensor_loop,
    z_grid,
)
from gpcpid.analysis.loop_model import N_GRID, LoopModel
from gpcpid.analysis.peaks import refine_peak_parabola, refine_peak_zoom
from gpcpid.control.pid import PidGains, pid_tf_coefficients
from gpcpid.plant import condition

TS = 0.01


def test_z_grid_is_exactly_minus_one_at_nyquist_only():
    w = frequency_grid(TS, 1e-4, 500)
    z = z_grid(w, TS)
    assert w[-1] == math.pi / TS and z[-1] == -1.0 + 0.0j
    np.testing.assert_array_equal(z[:-1], np.exp(1j * w[:-1] * TS))
    raw = z_grid(w, TS, snap_nyquist=False)
    assert raw[-1] != -1.0 and abs(raw[-1] + 1.0) < 1e-15


def test_loop_model_grid_is_the_core_grid():
    model = LoopModel.from_roll(condition("high"), ["fin", "thruster"], TS)
    assert model.w.size == N_GRID
    np.testing.assert_array_equal(model.z, z_grid(model.w, TS))


def test_roll_plant_response_is_each_channels_plant_response():
    plant = condition("low")
    w = np.array([1e-3, 0.3, 4.0, 50.0, math.pi / TS])
    both = RollPlantResponse(plant, TS)(w)
    for i, ch in enumerate(("fin", "thruster")):
        num, den, L = plant.channel_coeffs(ch)
        np.testing.assert_allclose(both[i], PlantResponse.from_coeffs(num, den, L, TS)(w),
                                   rtol=1e-9, atol=0)


def test_sensor_and_input_loops():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(2, 7)) + 1j * rng.normal(size=(2, 7))
    np.testing.assert_array_equal(sensor_loop(P), P[0] + P[1])
    np.testing.assert_allclose(input_loop(P, 0), P[0] / (1 + P[1]), rtol=1e-15)
    np.testing.assert_allclose(input_loop(P[:1], 0), P[0], rtol=1e-15)


def _pid_pair():
    out = []
    for g in (PidGains(kp=0.8, ki=0.4, kd=0.1, tf=0.01), PidGains(kp=0.2, ki=0.05, kd=0.0)):
        _, (num, den) = pid_tf_coefficients(g, TS)
        out.append((np.asarray(num, float), np.asarray(den, float)))
    return out


def test_feasible_response_is_feasible_of_the_transfer_functions():
    model = LoopModel.from_roll(condition("high"), ["fin", "thruster"], TS)
    tfs = _pid_pair()
    C = model.controller_response(tfs)
    for target in (1.2, 1.6, 3.0, 100.0):
        for noise in (None, (0.09, [0.5, 0.5]), (0.09, [1e9, 1e9])):
            assert model.feasible_response(C, target, tfs=tfs, noise=noise) == \
                model.feasible(tfs, target, noise=noise)


def test_refinements_never_below_the_grid_maximum():
    model = LoopModel.from_roll(condition("middle"), ["fin", "thruster"], TS)
    tfs = _pid_pair()
    ev = model.evaluate(tfs, refine=True)
    S = np.abs(1.0 / (1.0 + model.loop_response(tfs)))
    j = int(np.argmax(S))
    assert ev.ms >= S[j]

    def exact(w: np.ndarray) -> np.ndarray:
        return np.abs(1 / (1 + model.loop_response(tfs, w)))

    assert refine_peak_zoom(model.w, j, exact)[0] == ev.ms
    ms_p, _ = refine_peak_parabola(model.w, S, exact)
    assert ms_p >= S[j] and math.isclose(ms_p, ev.ms, rel_tol=1e-4)
