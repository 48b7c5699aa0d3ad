"""The design path and the campaign command never import python-control (nor what it pulls in:
``scipy.signal``, ``scipy.stats``, ``matplotlib``; about a second of start-up; the campaign
not ``scipy.optimize`` either, ~0.5 s, which only the exact margins need), and the numpy
replacements they use (:mod:`gpcpid.lti.convert`, :meth:`RollPlant.channel_coeffs`, the coefficient
paths of :mod:`gpcpid.analysis.margins` and :class:`gpcpid.analysis.loop_model.LoopModel`) give
python-control's
numbers (python-control is the independent reference here)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import gpcpid.lti.convert as lti
from gpcpid.analysis.freqresp import LoopResponse, PlantResponse
from gpcpid.analysis.loop_model import LoopModel
from gpcpid.analysis.margins import (
    loop_margins_at_input,
    loop_margins_multi,
    margins_at_input,
    margins_multi,
)
from gpcpid.gpc.channel import discretize_reduced
from gpcpid.lti.reduction import reduce
from gpcpid.lti.zoh import delayed_ss, delayed_ss_matrices
from gpcpid.plant import CONDITIONS, condition

HEAVY = ("control", "scipy.signal", "scipy.stats", "matplotlib")


def _loaded(code: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    probe = ("import sys\nbad = sorted(m for m in sys.modules if any(m == h or "
             f"m.startswith(h + '.') for h in {heavy!r}))\nprint('LOADED', ' '.join(bad))")
    out = subprocess.run([sys.executable, "-c", f"{code}\n{probe}"], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("LOADED")][-1]
    return line.split()[1:]


def test_design_autopilot_imports_no_control() -> None:
    code = ("from gpcpid.plant import condition\nfrom gpcpid import design_autopilot\n"
            "d = design_autopilot(condition('high'))\nassert d.stable\n"
            "js = d.to_dict()\nassert js['loop']['margins']['stable'] is True")
    assert _loaded(code) == []


def test_campaign_command_imports_no_control(tmp_path: Path) -> None:
    out = tmp_path / "camp"
    argv = ["gpcpid", "campaign", "--runs", "50", "--duration", "1", "--out", str(out),
            "--quiet"]
    code = (f"import sys\nsys.argv = {argv!r}\nimport gpcpid.cli\ntry:\n"
            "    gpcpid.cli.main()\nexcept SystemExit as e:\n"
            "    assert e.code in (0, None), e.code")
    # nor pandas (~0.4 s): the chunks are written from their columns with pyarrow
    assert _loaded(code, (*HEAVY, "scipy.optimize", "pandas")) == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 50 and summary["diverged"] == 0


# ---------------------------------------------------------------- numbers vs python-control
def _tf_cases() -> list[tuple[list[float], list[float]]]:
    rng = np.random.default_rng(14)
    cases: list[tuple[list[float], list[float]]] = [
        ([2.0], [1.0, 3.0, 2.0]),
        ([2.0, 1.0], [1.0, 3.0, 2.0, 0.0]),            # integrator
        ([1.0, 2.0, 3.0], [2.0, 3.0, 4.0]),            # biproper, non-monic
        ([0.0, 0.0, 5.0], [1.0, 0.5, 4.0]),            # leading zeros in num
        ([0.02], [1.0, 0.1, 0.0]),
    ]
    for n in (3, 5, 7):
        den = np.poly(-rng.uniform(0.1, 50.0, n))
        num = rng.normal(size=int(rng.integers(1, n + 1)))
        cases.append((num.tolist(), (den * rng.uniform(0.5, 2.0)).tolist()))
    return cases


def _channels() -> list[tuple[str, str]]:
    return [(c, ch) for c in CONDITIONS for ch in ("fin", "thruster")]


def _close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-12) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    scale = max(float(np.max(np.abs(b), initial=0.0)), 1e-300)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale)


@pytest.mark.parametrize(("num", "den"), _tf_cases())
def test_tf2ss_is_python_controls_realisation(num: list[float], den: list[float]) -> None:
    ref = control.ss(control.tf(num, den))
    A, B, C, D = lti.tf2ss(num, den)
    for mine, theirs in zip((A, B, C, D), (ref.A, ref.B, ref.C, ref.D), strict=True):
        _close(mine, theirs)


def test_tf2ss_static_gain_and_improper() -> None:
    A, B, C, D = lti.tf2ss([3.0], [2.0])
    assert A.shape == (0, 0) and B.shape == (0, 1) and C.shape == (1, 0)
    assert float(D[0, 0]) == 1.5
    from gpcpid.errors import InputError

    with pytest.raises(InputError):
        lti.tf2ss([1.0, 0.0, 0.0], [1.0, 1.0])


@pytest.mark.parametrize(("num", "den"), _tf_cases())
def test_ss2tf_matches_python_control(num: list[float], den: list[float]) -> None:
    ref = control.ss2tf(control.ss(control.tf(num, den)))
    n_ref = np.trim_zeros(np.asarray(ref.num[0][0], dtype=float), "f")
    d_ref = np.asarray(ref.den[0][0], dtype=float)
    n, d = lti.ss2tf(*lti.tf2ss(num, den))
    # python-control drops leading zeros; equal polynomials after monic scaling
    n = n[len(n) - len(n_ref):]
    _close(d, d_ref / d_ref[0], 1e-10)
    _close(n, n_ref / d_ref[0], 1e-10)


@pytest.mark.parametrize("Ts", [0.01, 0.05, 0.3])
@pytest.mark.parametrize(("num", "den"), _tf_cases())
def test_c2d_zoh_matches_python_control(num: list[float], den: list[float], Ts: float) -> None:
    ref = control.c2d(control.tf(num, den), Ts, "zoh")
    n_ref = np.asarray(ref.num[0][0], dtype=float)
    d_ref = np.asarray(ref.den[0][0], dtype=float)
    n, d = lti.c2d_zoh(num, den, Ts)
    assert len(d) == len(np.trim_zeros(np.asarray(den, float), "f"))
    _close(d, d_ref / d_ref[0])
    n_ref = np.concatenate([np.zeros(len(n) - len(n_ref)), n_ref]) / d_ref[0]
    _close(n, n_ref, 1e-11)


def test_c2d_zoh_first_order_closed_form() -> None:
    # (1 - e^{-aT}) b/a / (z - e^{-aT}) for b/(s + a): an exact reference
    a, b, T = 2.5, 3.0, 0.07
    n, d = lti.c2d_zoh([b], [1.0, a], T)
    e = np.exp(-a * T)
    _close(d, [1.0, -e], 1e-15)
    _close(n, [0.0, b / a * (1 - e)], 1e-14)


@pytest.mark.parametrize(("cond", "ch"), _channels())
def test_channel_coeffs_are_the_python_control_product(cond: str, ch: str) -> None:
    p = condition(cond)
    act = p.actuator(ch)
    ref = (control.tf(act.num, act.den) * control.tf([p.effectiveness(ch)], [1.0, p.A2, 0.0])
           * control.tf(p.sensor.num, p.sensor.den))
    num, den, L = p.channel_coeffs(ch)
    _close(num, ref.num[0][0])
    _close(den, ref.den[0][0])
    assert L == act.delay
    G, L2 = p.channel(ch)  # the public API still gives a python-control transfer function
    assert isinstance(G, control.TransferFunction) and L2 == L
    _close(G.num[0][0], ref.num[0][0])
    _close(G.den[0][0], ref.den[0][0])


@pytest.mark.parametrize(("cond", "ch"), _channels())
def test_discretized_reduced_model_matches_c2d(cond: str, ch: str) -> None:
    num, den, L = condition(cond).channel_coeffs(ch)
    red = reduce(num, den, L)
    for Ts in (0.01, 0.02):
        dm = discretize_reduced(red, Ts)
        ref = control.c2d(control.tf(red.num, red.den), Ts, "zoh")
        n_ref = np.asarray(ref.num[0][0], float) / ref.den[0][0][0]
        d_ref = np.asarray(ref.den[0][0], float) / ref.den[0][0][0]
        _close([dm.b1, dm.b2], n_ref[-2:])
        _close([1.0, dm.a1, dm.a2], d_ref)


@pytest.mark.parametrize(("cond", "ch"), _channels())
def test_plant_response_from_coeffs_matches_python_control(cond: str, ch: str) -> None:
    Ts = 0.01
    num, den, L = condition(cond).channel_coeffs(ch)
    G = control.tf(num, den)
    w = np.geomspace(1e-3, np.pi / Ts, 60)[:-1]
    ref = delayed_ss(*control.ssdata(control.ss(G)), Ts, L)(np.exp(1j * w * Ts))
    got = PlantResponse.from_coeffs(num, den, L, Ts)(w)
    np.testing.assert_allclose(got, np.ravel(ref), rtol=1e-9)


def test_loop_model_from_siso_matches_python_control_construction() -> None:
    num, den, delay, Ts = [1.0, 0.5], [1.0, 3.0, 3.0, 1.0], 0.123, 0.05
    model = LoopModel.from_siso(num, den, delay, Ts)
    ref = delayed_ss(*control.ssdata(control.ss(control.tf(num, den))), Ts, delay)
    _close(model.Ap, ref.A)
    _close(model.Bp, ref.B)
    _close(model.Cp, ref.C)
    w = model.w[::100]
    np.testing.assert_allclose(model.G[0][::100],
                               np.ravel(ref(np.exp(1j * w * Ts))), rtol=1e-9)
    mats = delayed_ss_matrices(*lti.tf2ss(num, den), Ts, delay)
    for mine, theirs in zip(mats, (ref.A, ref.B, ref.C, ref.D), strict=True):
        assert np.array_equal(mine, theirs)


def test_autopilot_margins_match_python_control_branches() -> None:
    from gpcpid import design_autopilot

    d = design_autopilot(condition("middle"), p=30, m=6)
    brs_ref = []
    for ch, cd in d.channels.items():
        _, (ny, dy) = cd.controller_coefficients()
        G, L = d.plant.channel(ch)
        brs_ref.append((control.tf(ny, dy, d.Ts), G, L))
    brs = [LoopResponse.from_coeffs(cd.controller_coefficients()[1], d.plant.channel_coeffs(ch)[:2],
                               d.plant.channel_coeffs(ch)[2], d.Ts)
           for ch, cd in d.channels.items()]
    kw = {"n": 2000, "stable": True}
    pairs = [(loop_margins_multi(brs_ref, d.Ts, **kw), margins_multi(brs, d.Ts, **kw))]
    pairs += [(loop_margins_at_input(brs_ref, i, d.Ts, **kw), margins_at_input(brs, i, d.Ts, **kw))
              for i in range(len(brs))]
    for ref, got in pairs:
        for k in ("gain_db", "phase_deg", "delay_s", "wc", "w180"):
            assert getattr(got, k) == pytest.approx(getattr(ref, k), rel=1e-12, nan_ok=True), k
        assert got.gain_crossovers == pytest.approx(ref.gain_crossovers, rel=1e-12)
    assert np.isfinite(pairs[0][1].phase_deg)
