"""`tune` (issue 8): the gpc default on plants of the batch kinds and others (stable on the
exact-delay plant, offset-free, Ms target met), the batch load criterion against SIMC, the
reduction/SIMC fixes (hand-computed SIMC values), and the CLI's new flags."""

from __future__ import annotations

import json
import math
import statistics

import control
import numpy as np
import pytest

from gpcpid.cli import main
from gpcpid.errors import InputError
from gpcpid.lti.expr import parse_tf
from gpcpid.lti.reduction import reduce
from gpcpid.tuning.batch import BATCH, loop_response
from gpcpid.tuning.tune import tune

MS = 1.6
# plants of the batch kinds (names from gpcpid.tuning.batch.BATCH) ...
BATCH_SUBSET = ["P1 T=10", "P1 T=1", "P1 T=0.1", "P2 T=1", "P4 n=4", "P6 T1=0.1", "P8 a=0.5"]
# ... and plants the batch does not contain (the examples among them); delays are
# whole samples so that python-control's c2d times z^-h is the exact sampled plant
OTHERS = [
    ("2/((s+1)*(s+3))", 0.2, 0.05),
    ("(0.5*s+1)/((s+0.2)*(s+2))", 0.1, 0.05),
    ("1/((s+1)*(s+0.1))", 0.3, 0.1),
    ("3/(s*(1+0.5*s))", 0.5, 0.05),
]
_BY_NAME = {p.name: p for p in BATCH}
CASES = [(p, _BY_NAME[p].expr, _BY_NAME[p].delay, _BY_NAME[p].Ts) for p in BATCH_SUBSET] + [
    (f"{e} L={d}", e, d, t) for e, d, t in OTHERS]


@pytest.fixture(scope="module")
def gpc():
    return {name: tune(expr, delay=L, Ts=Ts, method="gpc", migo_reference=False)
            for name, expr, L, Ts in CASES}


def _closed_loop_step(expr: str, delay: float, Ts: float, ctrl: dict) -> np.ndarray:
    """Set-point step of the loop built with python-control alone: ZOH c2d of the plant,
    the delay as z^-h (h whole), u = Cr r - Cy y."""
    h = round(delay / Ts)
    assert abs(h * Ts - delay) < 1e-12
    num, den = parse_tf(expr)
    Gd = control.c2d(control.tf(num, den), Ts, "zoh")
    bg = np.asarray(Gd.num[0][0], dtype=float)
    ag = np.polymul(np.asarray(Gd.den[0][0], dtype=float), [1.0] + [0.0] * h)
    nr, ny = (np.asarray(ctrl[k]["num"], dtype=float) for k in ("r_to_u", "y_to_u"))
    dc = np.asarray(ctrl["y_to_u"]["den"], dtype=float)
    assert np.allclose(dc, ctrl["r_to_u"]["den"])
    # y = G (Nr r - Ny y)/Dc  ->  y/r = Bg Nr / (Ag Dc + Bg Ny)
    char = np.polyadd(np.polymul(ag, dc), np.polymul(bg, ny))
    rho = float(np.max(np.abs(np.roots(char))))
    assert rho < 1.0
    T = control.tf(np.polymul(bg, nr), char, Ts)
    n = int(min(60000, max(500, math.log(1e-7) / math.log(rho))))
    _, y = control.forced_response(T, np.arange(n) * Ts, np.ones(n))
    return np.asarray(y)


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_gpc_default_stable_offset_free_and_meets_ms(gpc, name):
    _, expr, delay, Ts = next(c for c in CASES if c[0] == name)
    r = gpc[name]
    assert r["margins"]["stable"] is True
    assert r["tuning"]["weights"] == "auto" and r["tuning"]["ms_target"] == MS
    assert r["tuning"]["ms"] <= 1.02 * MS
    assert r["gains"]["ki"] > 0
    y = _closed_loop_step(expr, delay, Ts, r["controller"])
    assert abs(y[-1] - 1.0) < 1e-3, y[-1]


def test_batch_load_criterion_on_a_subset(gpc):
    """Over the plants where SIMC's own Ms <= 1.75, the median of gpc's load IAE over
    SIMC's is at most 1.25 (the full batch is in docs/tuning.md)."""
    ratios = []
    for name in BATCH_SUBSET:
        pl = _BY_NAME[name]
        num, den = parse_tf(pl.expr)
        s = tune(pl.expr, delay=pl.delay, Ts=pl.Ts, method="simc", migo_reference=False)
        if not (s["margins"]["stable"] and s["tuning"]["ms"] <= 1.75):
            continue
        ls = loop_response(num, den, pl.delay, pl.Ts, s["controller"])
        lg = loop_response(num, den, pl.delay, pl.Ts, gpc[name]["controller"])
        assert lg.stable and ls.stable
        ratios.append(lg.load_iae / ls.load_iae)
    assert len(ratios) >= 5
    assert statistics.median(ratios) <= 1.25, ratios


def test_every_method_reports_tuning_and_the_migo_ratio():
    ref = None
    for meth in ("zn", "simc", "amigo", "migo"):
        r = tune("1/(s+1)^3", delay=0.5, Ts=0.05, method=meth)
        tu = r["tuning"]
        assert {"weights", "ms_target", "ms", "mt", "ki"} <= set(tu)
        assert tu["weights"] == meth
        assert (tu["ms_target"] is None) == (meth != "migo")
        assert r["ki_migo"] > 0 and r["ms_migo"] == MS
        assert r["ki_ratio_migo"] == pytest.approx(tu["ki"] / r["ki_migo"], rel=1e-12)
        ref = r["ki_migo"] if ref is None else ref
        assert r["ki_migo"] == ref  # one reference for every method
        assert isinstance(r["margins"]["stable"], bool)
    assert r["ki_ratio_migo"] == pytest.approx(1.0)


# ------------------------------------------------------------------ reduction and SIMC
def test_simc_first_order_plant_is_a_pi_with_kd_exactly_zero():
    # 2 e^{-0.5 s}/(3 s + 1): tau_c = theta = 0.5, Kc = 3/(2 * 1) = 1.5, tau_I = min(3, 4) = 3
    r = tune("2/(3*s+1)", delay=0.5, Ts=0.05, method="simc", migo_reference=False)
    assert r["gains"]["kd"] == 0.0
    assert r["gains"]["kp"] == pytest.approx(1.5, rel=1e-12)
    assert r["gains"]["ki"] == pytest.approx(0.5, rel=1e-12)
    assert r["simc"]["tau_d"] == 0.0


@pytest.mark.parametrize("expr,delay,kp,ki,kd,rel", [
    # 1/(1+5s)^2 e^{-0.5s}: k=1, tau1=tau2=5, theta=0.5: Kc = 5/1 = 5, tau_I = min(5, 4) = 4,
    # tau_D = 5: kp = 5 (1 + 5/4) = 11.25, ki = 5/4, kd = 25
    ("1/(1+5*s)^2", 0.5, 11.25, 1.25, 25.0, 1e-9),
    # 1/(1+s)^3: two poles kept, the third folded (theta = 1): Kc = 1/(1*2) = 0.5,
    # tau_I = min(1, 8) = 1, tau_D = 1: kp = 1, ki = 0.5, kd = 0.5 (the split triple root
    # is only accurate to ~1e-5)
    ("1/(1+s)^3", 0.0, 1.0, 0.5, 0.5, 1e-4),
    # (1-0.5s)/(1+s)^3: the RHP zero adds 0.5 to the delay (theta = 1.5): Kc = 1/3,
    # tau_I = 1, tau_D = 1: kp = 2/3, ki = 1/3, kd = 1/3
    ("(1-0.5*s)/(1+s)^3", 0.0, 2 / 3, 1 / 3, 1 / 3, 1e-4),
])
def test_simc_repeated_poles_and_inverse_response(expr, delay, kp, ki, kd, rel):
    r = tune(expr, delay=delay, Ts=0.05, method="simc", migo_reference=False)
    g = r["gains"]
    assert (g["kp"], g["ki"], g["kd"]) == pytest.approx((kp, ki, kd), rel=rel)
    assert r["margins"]["stable"] is True


def test_reduction_folds_a_rhp_zero_into_the_delay():
    num, den = [-0.5, 1.0], np.poly([-1.0, -1.0, -1.0])
    assert reduce(num, den, 0.2).delay == pytest.approx(0.2 + 1.0 + 0.5, rel=1e-4)
    # half rule: half of the largest neglected lag (1) goes to the second time constant
    assert reduce(num, den, 0.2, method="half_rule").delay == pytest.approx(0.2 + 1.0, rel=1e-4)


def test_reduction_refuses_rhp_poles_and_names_the_frequency_reduction():
    with pytest.raises(InputError, match="frequency"):
        reduce([1.0], [1.0, 0.0, -1.0], 0.1)


def test_reduction_never_splits_a_complex_pair():
    # 1/((s+1)((0.5 s)^2 + 0.7 s + 1)): slowest pole real (-1), then a pair (w = 2, zeta = 0.7)
    # that becomes one lag of 2 zeta/w = 0.7 s; DC gain 1 kept
    den = np.polymul([1.0, 1.0], [0.25, 0.7, 1.0])
    r = reduce([1.0], den, 0.0)
    assert sorted(-np.real(r.poles)) == pytest.approx([1.0, 1 / 0.7], rel=1e-9)
    assert r.c / r.alpha0 == pytest.approx(1.0, rel=1e-12)
    assert r.delay == 0.0


def test_reduction_of_an_eightfold_root_keeps_the_sum_of_lags():
    r = reduce([1.0], np.poly([-1.0] * 8), 0.0)
    assert r.delay == pytest.approx(6.0, rel=0.01)
    assert sorted(-np.real(r.poles)) == pytest.approx([1.0, 1.0], rel=0.03)


# ------------------------------------------------------------------ CLI
def test_cli_gpc_default_on_a_non_minimum_phase_plant(capsys):
    main(["tune", "--tf", "(1-0.5*s)/(1+s)^3", "--ts", "0.05", "--method", "gpc", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert d["margins"]["stable"] is True and d["tuning"]["ms"] <= 1.02 * MS
    assert d["ki_migo"] > 0 and 0 < d["ki_ratio_migo"] <= 1.0 + 1e-9
    assert d["reduction"] == "dominant"


@pytest.mark.parametrize("args,flag", [
    (["--method", "gpc", "--ms", "1"], "--ms"),
    (["--method", "gpc", "--ms", "nan"], "--ms"),
    (["--method", "migo", "--ms", "0.5"], "--ms"),
    (["--method", "gpc", "--weights", "magic"], "--weights"),
    (["--method", "gpc", "--weights", "auto", "--r", "3"], "--weights"),
    (["--method", "gpc", "--q-scale", "xyz"], "--q-scale"),
    (["--method", "gpc", "--kappa", "-1"], "--kappa"),
    (["--method", "simc", "--reduction", "magic"], "--reduction"),
    (["--method", "zn", "--reduction", "frequency"], "--reduction"),
    (["--method", "zn", "--r", "3"], "--r"),
    (["--method", "simc", "--q-integral", "1e-3"], "--q-integral"),
    (["--method", "amigo", "--kind", "p"], "--kind"),
    (["--method", "amigo", "--tau-c", "1"], "--tau-c"),
    (["--method", "migo", "--p", "30"], "--p"),
    (["--method", "gpc", "--kind", "pi"], "--kind"),
    (["--method", "amigo", "--weights", "manual"], "--weights"),
])
def test_cli_bad_new_flags_one_line_exit_2(args, flag, capsys):
    with pytest.raises(SystemExit) as ei:
        main(["tune", "--tf", "1/(1+s)", "--delay", "1", "--ts", "0.05", *args])
    cap = capsys.readouterr()
    assert ei.value.code == 2
    lines = [ln for ln in cap.err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith(f"gpcpid: error: {flag}:"), cap.err
    assert cap.out == ""


def test_cli_unstable_plant_names_the_reduction(capsys):
    with pytest.raises(SystemExit) as ei:
        main(["tune", "--tf", "1/((s-1)*(s+2))", "--delay", "0.1", "--method", "simc"])
    err = capsys.readouterr().err
    assert ei.value.code == 2 and "frequency" in err and err.count("\n") == 1
