"""`gpcpid design` and `gpcpid tune`: JSON contract, the controller reproduces the gains, errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from gpcpid.cli import main

CH_KEYS = {"reduced", "discrete", "weights", "gains", "controller", "margins"}


def run(*args):
    p = subprocess.run([sys.executable, "-m", "gpcpid.cli", *args], capture_output=True,
                       text=True, timeout=120)
    return p.returncode, p.stdout, p.stderr


def _check_ch(ch):
    assert CH_KEYS <= set(ch)
    assert set(ch["reduced"]) >= {"num", "den", "delay"}
    assert set(ch["discrete"]) >= {"b1", "b2", "a1", "a2", "h"}
    assert set(ch["weights"]) >= {"Q", "R"}
    assert set(ch["gains"]) >= {"kp", "ki", "kd", "tf"}
    assert set(ch["controller"]) >= {"Ts", "r_to_u", "y_to_u"}
    assert set(ch["margins"]) >= {"gain_db", "phase_deg", "delay_s"}
    for k in ("r_to_u", "y_to_u"):
        assert set(ch["controller"][k]) >= {"num", "den"}


def test_design_json_shape(capsys):
    with pytest.raises(SystemExit) as e:
        main(["design", "--condition", "high", "--json"], standalone_mode=True)
    assert e.value.code in (0, None)
    d = json.loads(capsys.readouterr().out)
    assert {"condition", "Ts", "p", "m", "plant", "channels"} <= set(d)
    assert set(d["plant"]) == {"A1", "A2", "KA3"}
    assert set(d["channels"]) == {"fin", "thruster"}
    for ch in d["channels"].values():
        _check_ch(ch)


def test_design_only_channels_in_use(capsys):
    main(["design", "--condition", "low", "--actuators", "fin", "--p", "80", "--m", "4",
          "--json"])
    d = json.loads(capsys.readouterr().out)
    assert set(d["channels"]) == {"fin"}
    assert d["p"] == 80 and d["m"] == 4


def test_controller_json_reproduces_gains_and_runs_the_pid(capsys):
    """The exact linear controller in the JSON equals the PID described by `gains`, and it is
    what the discrete PID step runs (independent check through python-control)."""
    import control

    from gpcpid.control.measurement_filter import (
        measurement_filter_coefficients,
        measurement_filter_init,
        measurement_filter_step,
    )
    from gpcpid.control.pid import DiscretePid, PidGains, pid_init_state, pid_step

    main(["design", "--condition", "middle", "--json"])
    d = json.loads(capsys.readouterr().out)
    for ch in d["channels"].values():
        g = PidGains(**ch["gains"])
        Ts = ch["controller"]["Ts"]
        Cy = control.tf(ch["controller"]["y_to_u"]["num"], ch["controller"]["y_to_u"]["den"], Ts)
        Cr = control.tf(ch["controller"]["r_to_u"]["num"], ch["controller"]["r_to_u"]["den"], Ts)
        n = 100
        rng = np.random.default_rng(0)
        y = rng.standard_normal(n)
        r = np.full(n, 20.0)
        t = np.arange(n) * Ts
        u_lin = (control.forced_response(Cr, t, r).outputs
                 - control.forced_response(Cy, t, y).outputs)
        don = ch["derivative_on"]
        prm = DiscretePid(g, Ts, anti_windup="none", derivative_on=don,
                          setpoint_weight=ch.get("setpoint_weight", 1.0)).params()
        s = pid_init_state(r0=20.0, y0=0.0, derivative_on=don)
        s[2] = 0.0  # the difference starts from 0, as the transfer function's zero state
        # the PID acts on the filtered measurement (gpcpid.control.measurement_filter)
        fc = measurement_filter_coefficients(g.filter_tf, Ts)
        assert g.filter_tf > 0
        fs = np.array(measurement_filter_init(fc, 0.0))
        u = []
        for k in range(n):
            yf, fs = measurement_filter_step(fc, fs, y[k])
            uk, s = pid_step(prm, s, r[k], yf)
            u.append(uk)
        np.testing.assert_allclose(u, u_lin, rtol=1e-8, atol=1e-8 * np.max(np.abs(u_lin)))


def test_tune_zn_textbook(capsys):
    main(["tune", "--tf", "1/(s+1)^3", "--method", "zn", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert d["ultimate"]["ku"] == pytest.approx(8.0, rel=1e-9)
    assert d["ultimate"]["tu"] == pytest.approx(2 * np.pi / np.sqrt(3), rel=1e-9)
    assert d["gains"]["kp"] == pytest.approx(0.6 * 8.0, rel=1e-9)
    assert {"method", "Ts", "plant", "ultimate"} <= set(d)
    _check_ch(d)


@pytest.mark.parametrize("method", ["gpc", "simc"])
def test_tune_other_methods(capsys, method):
    main(["tune", "--tf", "2*(s+0.5)/(s*(s+1)^2)", "--delay", "0.1", "--method", method,
          "--json"])
    d = json.loads(capsys.readouterr().out)
    _check_ch(d)
    assert d["plant"]["delay"] == 0.1
    assert d["margins"]["phase_deg"] > 0


@pytest.mark.parametrize("args", [
    ["design", "--condition", "space"],
    ["design", "--ts", "0"],
    ["design", "--ts", "nan"],
    ["design", "--p", "5", "--m", "6"],
    ["design", "--p", "0"],
    ["design", "--p", "100000000"],
    ["design", "--r-fin", "-1"],
    ["design", "--r-thruster", "inf"],
    ["design", "--actuators", "sail"],
    ["tune", "--tf", "1/(s+1", "--method", "gpc"],
    ["tune", "--tf", "s^3/(s+1)", "--method", "gpc"],
    ["tune", "--tf", "0/(s+1)", "--method", "gpc"],
    ["tune", "--tf", "__import__('os').system('true')", "--method", "gpc"],
    ["tune", "--tf", "1/(s+1)", "--delay", "-1", "--method", "gpc"],
    ["tune", "--tf", "1/(s+1)", "--method", "magic"],
    ["tune", "--tf", "1/(s+1)", "--method", "zn"],
    ["tune", "--tf", "1/(s+1)"],
])
def test_bad_input_one_line_exit_2(args, capsys):
    with pytest.raises(SystemExit) as ei:
        main(args)
    rc = ei.value.code
    cap = capsys.readouterr()
    out, err = cap.out, cap.err
    assert rc == 2, (args, rc, out, err)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert lines[0].startswith("gpcpid: error: ")
    assert "Traceback" not in err


@pytest.mark.parametrize(("act", "cond"), [
    ("both", "high"), ("both", "middle"), ("both", "low"),
    # one actuator alone at high altitude: the fin cannot hold the loop there (its margins
    # and limits are where non-finite numbers arise); the thruster alone at low altitude
    ("fin", "high"), ("thruster", "high"), ("fin", "low"), ("thruster", "low")])
def test_design_json_is_strict_json(capsys, cond, act):
    """Numbers are JSON numbers: no NaN/Infinity tokens anywhere (non-finite -> null)."""
    main(["design", "--condition", cond, "--actuators", act, "--json"])
    text = capsys.readouterr().out

    def refuse(tok):
        raise AssertionError(f"non-standard JSON token {tok}")

    d = json.loads(text, parse_constant=refuse)
    assert d["loop"]["stable"] is True


@pytest.mark.parametrize("args", [
    ["design", "--condition", "space"],
    ["tune", "--tf", "1/(s+1", "--method", "gpc"],
])
def test_bad_input_real_process_no_traceback(args):
    """The installed entry point in a real process: one line on stderr, exit 2."""
    rc, out, err = run(*args)
    assert rc == 2
    assert err.count("\n") == 1
    assert err.startswith("gpcpid: error: ")
    assert "Traceback" not in err
    assert out == ""


DISK_KEYS = {"alpha", "gain_lower_db", "gain_upper_db", "phase_deg", "w"}


def test_design_margins_at_every_break_point(capsys):
    """JSON: every break point carries its classic margins (upper and lower gain margins by
    name, phase and delay margins never negative on the stable loop) and its disk margin; the
    loop carries the multiloop disk margin at both inputs. The table prints them by name."""
    main(["design", "--condition", "high", "--json"])
    d = json.loads(capsys.readouterr().out)
    mgs = [d["channels"]["fin"]["margins"], d["channels"]["thruster"]["margins"],
           d["loop"]["margins"]]
    for mg in mgs:
        assert mg["stable"] is True
        assert mg["phase_deg"] >= 0 and mg["delay_s"] >= 0
        assert {"gain_upper_db", "gain_lower_db", "phase_signed_deg", "delay_signed_s"} <= set(mg)
        assert DISK_KEYS <= set(mg["disk"])
        assert mg["disk"]["gain_upper_db"] <= mg["gain_upper_db"]
    ml = d["loop"]["margins"]["multiloop_disk"]
    assert DISK_KEYS <= set(ml) and ml["inputs"] == 2
    assert ml["alpha"] <= min(m["disk"]["alpha"] for m in mgs[:2])
    main(["design", "--condition", "high"])
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert sum(ln.strip().startswith("margins   GM +") for ln in lines) == 3
    assert sum(ln.strip().startswith("disk      GM +") for ln in lines) == 3
    assert sum("(up/down)" in ln for ln in lines) == 3
    assert any(ln.strip().startswith("both-input disk GM +") for ln in lines)
    assert "PM -" not in text and "DM -" not in text
    main(["design", "--condition", "low", "--actuators", "fin", "--json"])
    one = json.loads(capsys.readouterr().out)
    assert "multiloop_disk" not in one["loop"]["margins"]
    assert DISK_KEYS <= set(one["loop"]["margins"]["disk"])


def test_design_other_controller_table_has_every_break_point(capsys):
    main(["design", "--controller", "full-gpc", "--condition", "high"])
    lines = capsys.readouterr().out.splitlines()
    assert [ln for ln in lines if ln.startswith("[")] == [
        "[fin input, the other loop closed]", "[thruster input, the other loop closed]",
        "[loop at the sensor]"]
    assert sum(ln.strip().startswith("disk      GM +") for ln in lines) == 3
    assert any(ln.strip().startswith("both-input disk GM +") for ln in lines)
