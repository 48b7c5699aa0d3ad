"""MIGO against a brute-force grid over (kp, ki, kd), each point judged by an independent
closed-form loop: the exact ZOH model of e^{-s}/(1+s) at Ts = 0.05 (the delay is 20 samples),
|1 + L| on a dense linear grid, stability from the roots of the characteristic polynomial."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcpid.analysis.loop_model import LoopModel
from gpcpid.tuning.migo import migo_gains

TS, TF, MS = 0.05, 0.01, 1.6
A = math.exp(-TS)  # Gd(z) = (1 - a) / ((z - a) z^20)
H = 20
TH = np.linspace(1e-4, math.pi, 5000)
Z = np.exp(1j * TH)
GD = (1 - A) / ((Z - A) * Z**H)
C = TF + TS
INT = TS / (Z - 1)                    # ki term of Cy
DER = (Z - 1) / (C * Z - TF)          # kd term of Cy


def _ms(kp, ki, kd):
    L = (kp + ki * INT + kd * DER) * GD
    return np.max(np.abs(1.0 / (1.0 + L)), axis=-1)


def _stable(kp, ki, kd):
    # (z - a) z^H (z - 1)(C z - TF) + (1 - a) Nc(z),  Cy = Nc / ((z - 1)(C z - TF))
    dc = np.polymul([1.0, -1.0], [C, -TF])
    nc = kp * dc + ki * TS * np.array([0.0, C, -TF]) + kd * np.array([1.0, -2.0, 1.0])
    dg = np.polymul([1.0, -A], np.concatenate([[1.0], np.zeros(H)]))
    char = np.polyadd(np.polymul(dg, dc), (1 - A) * nc)
    return bool(np.max(np.abs(np.roots(char))) < 1.0)


@pytest.fixture(scope="module")
def design():
    return migo_gains([1.0], [1.0, 1.0], 1.0, Ts=TS, ms=MS, tf=TF)


def test_migo_point_is_feasible_with_the_refined_ms(design):
    g = design.gains
    ev = LoopModel.from_siso([1.0], [1.0, 1.0], 1.0, TS).evaluate(
        [_cy(g.kp, g.ki, g.kd)], refine=True)
    assert ev.stable and ev.ms <= MS
    assert _stable(g.kp, g.ki, g.kd)
    assert _ms(g.kp, g.ki, g.kd) <= MS * (1 + 1e-3)
    assert design.ms <= MS


def _cy(kp, ki, kd):
    den = np.array([C, -(2 * TF + TS), TF])
    num = kp * den + np.array([0.0, ki * TS * C, -ki * TS * TF]) + kd * np.array([1.0, -2, 1])
    return num / C, den / C


def test_brute_force_grid_does_not_beat_migo(design):
    kps = np.linspace(0.3, 1.3, 21)
    kds = np.linspace(0.0, 0.72, 13)
    kis = np.linspace(0.3, 1.3, 51)
    best = 0.0
    for kp in kps:
        for kd in kds:
            ms = _ms(kp, kis[:, None], kd)
            for ki in kis[ms <= MS][::-1]:
                if ki <= best:
                    break
                if _stable(kp, ki, kd):
                    best = float(ki)
                    break
    ki_migo = design.gains.ki
    assert best <= ki_migo * 1.005, (best, ki_migo)
    assert best >= 0.9 * ki_migo  # the grid reaches the optimum's neighbourhood: not vacuous


def test_migo_is_monotone_in_the_target():
    lo = migo_gains([1.0], [1.0, 1.0], 1.0, Ts=TS, ms=1.4, tf=TF)
    hi = migo_gains([1.0], [1.0, 1.0], 1.0, Ts=TS, ms=2.0, tf=TF)
    assert lo.gains.ki < 0.95 * migo_gains([1.0], [1.0, 1.0], 1.0, Ts=TS, ms=MS).gains.ki
    assert hi.gains.ki > lo.gains.ki
    assert lo.ms <= 1.4 and hi.ms <= 2.0


def test_migo_is_deterministic(design):
    again = migo_gains([1.0], [1.0, 1.0], 1.0, Ts=TS, ms=MS, tf=TF)
    assert again.gains == design.gains


def test_docstring_examples():
    import doctest

    import gpcpid.tuning.migo as mod

    assert doctest.testmod(mod).failed == 0
