"""`tune` and `design_siso` at a specification (issue 19): the set-point overshoot within its
cap (an independent python-control simulation of the JSON controller), a design_siso that
misses its specification is never returned (hypothesis), the noise rms against a long Monte
Carlo simulation of the loop, MIGO at the same specification, and the CLI's flags."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gpcpid.analysis.specification import LoopSpecification
from gpcpid.cli import main
from gpcpid.control.pid import pid_tf_coefficients
from gpcpid.defaults import DEFAULT_OVERSHOOT
from gpcpid.errors import InputError
from gpcpid.gpc.channel import design_siso
from gpcpid.gpc.verify import check_siso
from gpcpid.lti.expr import parse_tf
from gpcpid.tuning.batch import BATCH
from gpcpid.tuning.tune import tune

_BY_NAME = {p.name: p for p in BATCH}
# a fast subset of the AMIGO batch (every family; delays whole samples); the whole batch is
# benchmarks/tuning_spec.py's table in docs/tuning.md
SUBSET = ["P1 T=10", "P1 T=0.1", "P2 T=1", "P6 T1=1", "P8 a=0.5"]


def _plant(name):
    pl = _BY_NAME[name]
    return pl.expr, pl.delay, pl.Ts


def _closed_loop(expr, delay, Ts, ctrl):
    """y/r and u/n of the JSON controller with python-control alone: ZOH c2d of the plant,
    the delay as z^-h (h whole), u = Cr r - Cy y."""
    h = round(delay / Ts)
    assert abs(h * Ts - delay) < 1e-12
    num, den = parse_tf(expr)
    Gd = control.c2d(control.tf(num, den), Ts, "zoh")
    bg = np.asarray(Gd.num[0][0], dtype=float)
    ag = np.polymul(np.asarray(Gd.den[0][0], dtype=float), [1.0] + [0.0] * h)
    nr, ny, dr, dy = (np.asarray(ctrl[a][b], dtype=float) for a, b in (
        ("r_to_u", "num"), ("y_to_u", "num"), ("r_to_u", "den"), ("y_to_u", "den")))
    return bg, ag, nr, dr, ny, dy


def _setpoint_overshoot(expr, delay, Ts, ctrl):
    bg, ag, nr, dr, ny, dy = _closed_loop(expr, delay, Ts, ctrl)
    assert np.allclose(dr, dy)  # one denominator: y/r = Bg Nr / (Ag Dy + Bg Ny)
    char = np.polyadd(np.polymul(ag, dy), np.polymul(bg, ny))
    rho = float(np.max(np.abs(np.roots(char))))
    assert rho < 1.0
    n = int(min(80000, max(2000, math.log(1e-6) / math.log(rho))))
    t = np.arange(n) * Ts
    _, y = control.forced_response(control.tf(np.polymul(bg, nr), char, Ts), t, np.ones(n))
    return float(np.max(y)) - 1.0, float(y[-1])


@pytest.mark.parametrize("name", SUBSET)
def test_setpoint_overshoot_within_the_cap_and_ki_kept(name):
    expr, delay, Ts = _plant(name)
    r = tune(expr, delay=delay, Ts=Ts, method="gpc", migo_reference=False)
    ov, final = _setpoint_overshoot(expr, delay, Ts, r["controller"])
    assert ov <= DEFAULT_OVERSHOOT + 1e-6, ov
    assert abs(final - 1.0) < 1e-3
    sp = r["setpoint"]
    assert sp["overshoot"] == pytest.approx(max(ov, 0.0), abs=1e-6)
    assert r["specification_check"]["met"]["overshoot"] is True
    # the feedback is the 1-DOF design's: ki and Cy unchanged by the set-point part
    one = tune(expr, delay=delay, Ts=Ts, method="gpc", migo_reference=False,
               overshoot="none")
    assert r["gains"] == one["gains"]
    assert one["setpoint"]["setpoint_weight"] == 1.0
    assert one["setpoint"]["reference_filter"] is None
    if sp["reference_filter"] is None and sp["setpoint_weight"] < 1.0:
        # the largest b: a hair more overshoots the cap
        assert one["setpoint"]["overshoot"] > DEFAULT_OVERSHOOT


def test_the_issue_example_no_longer_overshoots_75_percent():
    r = tune("1/(s*(s+0.5))", delay=0.05, Ts=0.01, method="gpc", migo_reference=False)
    sp = r["setpoint"]
    assert sp["overshoot_1dof"] > 0.7  # the 1-DOF loop's 75 %
    assert sp["setpoint_weight"] == 0.0 and sp["reference_filter"]["tr"] > 0
    ov, _ = _setpoint_overshoot("1/(s*(s+0.5))", 0.05, 0.01, r["controller"])
    assert ov <= DEFAULT_OVERSHOOT + 1e-6


SPECS = st.tuples(st.sampled_from([1.4, 1.6, 2.0]), st.sampled_from([0.0, 1e-4, 0.01]),
                  st.sampled_from([0.05, 0.2]), st.sampled_from(["none", "mil"]))
PLANTS = st.sampled_from([([1.0], [1.0, 1.0], 0.5, 0.05), ([1.0], [1.0, 0.5, 0.0], 0.05, 0.01),
                          ([2.0], [1.0, 4.0, 3.0], 0.2, 0.05)])


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(spec=SPECS, plant=PLANTS)
def test_design_siso_never_returns_a_design_that_misses_its_specification(spec, plant):
    ms, noise, cap, margins = spec
    num, den, L, Ts = plant
    try:
        cd = design_siso(num, den, L, Ts=Ts, ms=ms, sensor_noise=noise, noise_cap=cap,
                         margins=margins)
    except InputError as err:  # refused: one line, naming the binding constraint
        msg = str(err)
        assert "\n" not in msg
        return
    # the check redone here, independently of the design's record
    sp = LoopSpecification(ms=ms, sensor_noise=noise, noise_cap=cap, margins=margins)
    cr, cy = cd.controller_coefficients()
    chk = check_siso(num, den, L, Ts, cr, cy, sp)
    assert chk.all_met, chk.to_dict()
    assert cd.check is not None and cd.check.all_met
    # and against python-control: the margins at every crossover (MIL), the stability
    Gd = control.c2d(control.tf(num, den), Ts, "zoh")
    h = round(L / Ts)
    Ld = control.tf(cy[0], cy[1], Ts) * Gd * control.tf([1.0], [1.0] + [0.0] * h, Ts)
    cl = control.feedback(Ld, 1)
    assert np.max(np.abs(control.poles(cl))) < 1.0
    if margins == "mil":
        _mil(Ld)


def test_noise_rms_against_a_long_monte_carlo_simulation():
    """The command's noise rms of the tune result (the frequency-domain integral of the exact
    check) against 200 000 samples of white sensor noise through the linear loop."""
    expr, delay, Ts, var = "1/(s*(s+0.5))", 0.05, 0.01, 0.01
    r = tune(expr, delay=delay, Ts=Ts, method="gpc", sensor_noise=var, noise_cap=0.1,
             migo_reference=False)
    rms = r["specification_check"]["noise_rms"]["u"]
    assert r["measurement_filter"]["tf"] > 0
    bg, ag, _, _, ny, dy = _closed_loop(expr, delay, Ts, r["controller"])
    # u = -Cy (y + n), y = G u  ->  u/n = -Ny Ag / (Ag Dy + Bg Ny)
    char = np.polyadd(np.polymul(ag, dy), np.polymul(bg, ny))
    from scipy.signal import lfilter

    n = np.random.default_rng(19).normal(0.0, math.sqrt(var), 200_000)
    u = lfilter(-np.polymul(ny, ag), char, n)[5000:]
    assert float(np.std(u)) == pytest.approx(rms, rel=0.03)
    assert rms <= 0.1 * 1.0


def test_migo_meets_the_same_specification_and_is_the_reference():
    expr, delay, Ts = "1/(1+s)", 0.5, 0.05
    kw = {"sensor_noise": 1e-3, "noise_cap": 0.1, "margins": "mil"}
    m = tune(expr, delay=delay, Ts=Ts, method="migo", **kw)
    chk = m["specification_check"]
    assert chk["all_met"], chk
    assert chk["noise_share"] <= 1.0 and chk["margins"]["sensor"]["gain_db"] >= 6.0
    assert m["ki_ratio_migo"] == pytest.approx(1.0)
    assert m["migo_specification"]["sensor_noise"] == 1e-3
    assert m["migo_specification"]["margins"] == "mil"
    g = tune(expr, delay=delay, Ts=Ts, method="gpc", **kw)
    assert g["ki_migo"] == m["ki_migo"]  # the same reference, at the same specification
    # an independent check of MIGO's loop: python-control's margins and poles
    num, den = parse_tf(expr)
    gm = m["gains"]
    (_, _), (ny, dy) = pid_tf_coefficients(_gains(gm), Ts)
    Gd = control.c2d(control.tf(num, den), Ts, "zoh")
    Ld = control.tf(ny, dy, Ts) * Gd * control.tf([1.0], [1.0] + [0.0] * round(delay / Ts), Ts)
    _mil(Ld)


def _mil(Ld):
    """python-control's margins at every crossover: 6 dB up and down, 45 deg."""
    gm, pm, *_ = control.stability_margins(Ld, returnall=True)
    gm = np.atleast_1d(gm)
    pm = np.atleast_1d(pm)
    assert np.all(np.abs(20 * np.log10(gm[np.isfinite(gm)])) >= 6.0 - 0.05), gm
    assert np.all(np.abs(pm[np.isfinite(pm)]) >= 45.0 - 0.05), pm


def _gains(d):
    from gpcpid.control.pid import PidGains

    return PidGains(kp=d["kp"], ki=d["ki"], kd=d["kd"], tf=d["tf"], filter_tf=d["filter_tf"])


def test_amigo_takes_its_filter_rule_and_zn_stays_textbook():
    a = tune("1/(1+s)^2", delay=0.5, Ts=0.05, method="amigo", migo_reference=False)
    assert a["measurement_filter"]["tf"] == pytest.approx(a["amigo"]["td"] / 10.0)
    z = tune("1/(1+s)^2", delay=0.5, Ts=0.05, method="zn", migo_reference=False)
    assert z["measurement_filter"]["tf"] == 0.0
    assert z["setpoint"]["setpoint_weight"] == 1.0 and z["setpoint"]["overshoot_cap"] is None


def test_cli_tune_specification_flags(capsys):
    code = 0
    try:
        main(["tune", "--tf", "1/(1+s)", "--delay", "0.5", "--ts", "0.05", "--method", "gpc",
              "--sensor-noise", "1e-3", "--noise-cap", "0.2", "--u-limit", "2",
              "--margins", "mil", "--overshoot", "0.1", "--json"])
    except SystemExit as ex:
        code = ex.code
    assert code in (0, None)
    d = json.loads(capsys.readouterr().out)
    assert d["specification"]["noise_cap"] == 0.2 and d["specification"]["overshoot"] == 0.1
    assert d["specification_check"]["all_met"] is True
    assert d["migo_specification"]["u_limit"] == 2.0
    for key in ("ki_migo", "ki_ratio_migo", "ms_migo", "controller", "tuning", "margins"):
        assert key in d


@pytest.mark.parametrize("args, flag", [
    (["--u-limit", "0"], "--u-limit"), (["--margins", "maybe"], "--margins"),
    (["--overshoot", "x"], "--overshoot"), (["--noise-cap", "-1"], "--noise-cap")])
def test_cli_tune_bad_specification_one_line_exit_2(args, flag, capsys):
    with pytest.raises(SystemExit) as ei:
        main(["tune", "--tf", "1/(1+s)", "--delay", "0.5", "--method", "gpc", *args])
    cap = capsys.readouterr()
    assert ei.value.code == 2 and cap.out == ""
    assert cap.err.startswith(f"gpcpid: error: {flag}:") and cap.err.count("\n") == 1, cap.err


def test_json_controller_is_the_2dof_pid_that_runs():
    """``controller`` (r_to_u, y_to_u) reproduces the discrete PID of gpcpid.control.pid with
    the set-point weight b, fed the ZOH reference filter's output and the filtered
    measurement, sample by sample."""
    from scipy.signal import lfilter

    from gpcpid.control.measurement_filter import (
        measurement_filter_coefficients,
        measurement_filter_init,
        measurement_filter_step,
    )
    from gpcpid.control.pid import DiscretePid, pid_init_state, pid_step

    r_ = tune("1/(s*(s+0.5))", delay=0.05, Ts=0.01, method="gpc", sensor_noise=0.01,
              migo_reference=False)
    Ts, ctrl, sp = 0.01, r_["controller"], r_["setpoint"]
    g = _gains(r_["gains"])
    assert g.filter_tf > 0 and sp["reference_filter"] is not None
    n = 300
    rng = np.random.default_rng(1)
    y = rng.standard_normal(n)
    r = np.full(n, 1.0)
    t = np.arange(n) * Ts
    Cr = control.tf(ctrl["r_to_u"]["num"], ctrl["r_to_u"]["den"], Ts)
    Cy = control.tf(ctrl["y_to_u"]["num"], ctrl["y_to_u"]["den"], Ts)
    u_lin = control.forced_response(Cr, t, r).outputs - control.forced_response(Cy, t, y).outputs
    a = math.exp(-Ts / sp["reference_filter"]["tr"])
    rf = lfilter([0.0, 1.0 - a], [1.0, -a], r)
    prm = DiscretePid(g, Ts, anti_windup="none", setpoint_weight=sp["setpoint_weight"]).params()
    s = pid_init_state(r0=0.0, y0=0.0)
    s[2] = 0.0
    fc = measurement_filter_coefficients(g.filter_tf, Ts)
    fs = np.array(measurement_filter_init(fc, 0.0))
    u = []
    for k in range(n):
        yf, fs = measurement_filter_step(fc, fs, y[k])
        uk, s = pid_step(prm, s, rf[k], yf)
        u.append(uk)
    np.testing.assert_allclose(u, u_lin, rtol=1e-7, atol=1e-7 * np.max(np.abs(u_lin)))
