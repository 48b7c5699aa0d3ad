"""`--vehicle FILE` on the CLI: bad files and flags give one line and exit 2 with nothing
written; the paper's vehicle gives `--condition`'s design, export and simulation exactly
(issue 20, deliverable 1)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from gpcpid.cli import main

PAPER = Path(__file__).resolve().parent.parent / "examples" / "paper_vehicle.toml"
BASE = PAPER.read_text()


def _cli(*args):
    r = CliRunner().invoke(main, [str(a) for a in args])
    return r.exit_code, r.stdout, r.stderr


def _sub(old, new, count=1):
    assert old in BASE, old
    return BASE.replace(old, new, count)


# (file text, the field the error must name)
BAD_FILES = {
    "missing field": (_sub("S = 0.0625", ""), "vehicle.S"),
    "missing table": (_sub("[vehicle.fin]", "[vehicle.fins]"), "vehicle.fin"),
    "wrong type": (_sub("Ixx = 8.0", 'Ixx = "8"'), "vehicle.Ixx"),
    "boolean": (_sub("Ts = 0.01", "Ts = true"), "vehicle.Ts"),
    "negative": (_sub("delay = 0.01            # transport", "delay = -0.01 #"),
                 "vehicle.fin.delay"),
    "zero speed": (_sub("speed = 843.0", "speed = 0.0"), "points.low.speed"),
    "negative qbar": (_sub("qbar = 128.0 ", "qbar = -128.0 "), "points.high.qbar"),
    "nan": (_sub("Ixx = 8.0", "Ixx = nan"), "vehicle.Ixx"),
    "inf": (_sub("d = 0.25 ", "d = inf "), "vehicle.d"),
    "nan string": (_sub("arm = 0.35", 'arm = "nan"'), "vehicle.arm"),
    "inf string": (_sub("Ixx = 8.0", 'Ixx = "inf"'), "vehicle.Ixx"),
    "unknown field": (_sub("Ixx = 8.0", "Ixx = 8.0\nIyy = 3.0"), "vehicle.Iyy"),
    "unknown table": (BASE + "\n[extra]\na = 1\n", "extra"),
    "unknown point field": (_sub("altitude = 11000.0", "altitude = 11000.0\nmach = 2.8"),
                            "points.low.mach"),
    "non-increasing table": (_sub("x = [11000.0, 27630.0, 45450.0]",
                                  "x = [11000.0, 11000.0, 45450.0]"), "vehicle.Cl_p.x"),
    "table lengths": (_sub("y = [-26.976, -44.608000000000004, -1198.4]", "y = [-26.976]"),
                      "vehicle.Cl_p.y"),
    "table axis": (_sub('axis = "altitude"', 'axis = "alpha"'), "vehicle.Cl_p.axis"),
    "derivative type": (_sub("Cl_delta_a = 0.08", 'Cl_delta_a = "x"'), "vehicle.Cl_delta_a"),
    "huge integer": (_sub("Ixx = 8.0", "Ixx = 1" + "0" * 5000), "vehicle.Ixx"),
    "no points": (BASE[:BASE.index("[points.high]")], "points"),
    "qbar off the atmosphere": (_sub("qbar = 6400.0", "qbar = 9000.0"), "points.middle.qbar"),
    "altitude off the atmosphere": (_sub("altitude = 11000.0", "altitude = 90000.0"),
                                    "points.low.altitude"),
    "zero sensor gain": (_sub("k = 1.0 ", "k = 0.0 "), "vehicle.sensor.k"),
    "bad point name": (_sub("[points.low]", '[points."a b"]'), "points"),
    "bad TOML": (_sub("Ts = 0.01", "Ts = = 0.01"), "--vehicle"),
}


def _one_error_line(err, field):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gpcpid: error: {field}: "), err
    assert "Traceback" not in err


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_vehicle_file(case, tmp_path):
    text, field = BAD_FILES[case]
    f = tmp_path / "v.toml"
    f.write_text(text)
    out = tmp_path / "out"
    code, stdout, err = _cli("export", "--vehicle", f, "--point", "high", "--out", out)
    assert code == 2, (stdout, err)
    _one_error_line(err, field)
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("where", ["missing", "directory"])
def test_missing_file_and_directory(where, tmp_path):
    path = tmp_path / "nope.toml" if where == "missing" else tmp_path
    code, stdout, err = _cli("design", "--vehicle", path, "--point", "high")
    assert code == 2 and stdout == ""
    _one_error_line(err, "--vehicle")


@pytest.mark.parametrize("args, field", [
    (["--vehicle", PAPER, "--point", "high", "--condition", "high"], "--vehicle"),
    (["--vehicle", PAPER, "--point", "high", "--ts", "0.02"], "--ts"),
    (["--vehicle", PAPER], "--point"),
    (["--vehicle", PAPER, "--point", "space"], "--point"),
    (["--vehicle", PAPER, "--point", "high", "--qbar", "100"], "--point"),
    (["--vehicle", PAPER, "--qbar", "100"], "--speed"),
    (["--vehicle", PAPER, "--qbar", "6400", "--speed", "697", "--altitude", "11000"],
     "--qbar"),
    (["--vehicle", PAPER, "--qbar", "6400", "--speed", "-1"], "--speed"),
    (["--point", "high"], "--point"),
    (["--qbar", "100", "--speed", "300"], "--qbar"),
])
def test_bad_vehicle_flags(args, field):
    code, stdout, err = _cli("design", *args)
    assert code == 2 and stdout == "", err
    _one_error_line(err, field)


def test_ts_message_says_what_to_do():
    _, _, err = _cli("design", "--vehicle", PAPER, "--point", "low", "--ts", "0.02")
    assert "--ts: the vehicle file sets Ts = 0.01; drop --ts or edit the file" in err


def test_compare_simulate_campaign_refuse_both_sources(tmp_path):
    for cmd in (["compare", "--out", tmp_path / "c"], ["simulate", "--out", tmp_path / "s"],
                ["campaign", "--runs", "2", "--out", tmp_path / "k"]):
        code, _, err = _cli(*cmd, "--vehicle", PAPER, "--point", "high", "--condition", "low")
        assert code == 2
        _one_error_line(err, "--vehicle")
    assert not any((tmp_path / d).exists() for d in "csk")


def test_design_json_equals_the_condition_subprocess():
    """A fresh process (as a user runs it): the numbers of --vehicle --point high equal
    --condition high's; the JSON records the vehicle beside the condition."""
    p = subprocess.run([sys.executable, "-m", "gpcpid.cli", "design", "--vehicle", str(PAPER),
                        "--point", "high", "--json"], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    a = json.loads(p.stdout)
    code, out, err = _cli("design", "--condition", "high", "--json")
    assert code == 0, err
    b = json.loads(out)
    assert a.pop("vehicle") == {"file": str(PAPER), "point": "high", "qbar": 128.0,
                                "speed": 374.5, "altitude": 45450.0}
    assert list(a) == list(b) and a == b


def test_export_and_simulate_equal_the_condition(tmp_path):
    code, _out, err = _cli("export", "--vehicle", PAPER, "--point", "middle", "--out",
                          tmp_path / "ev")
    assert code == 0, err
    code, _out, err = _cli("export", "--condition", "middle", "--out", tmp_path / "ec")
    assert code == 0, err
    for f in ("gpcpid_autopilot.c", "gpcpid_replay.c"):
        assert (tmp_path / "ev" / f).read_text() == (tmp_path / "ec" / f).read_text()
    runs = {"vehicle": ["--vehicle", PAPER, "--point", "middle", "--noise", "0"],
            "condition": ["--condition", "middle"],
            "noisy": ["--vehicle", PAPER, "--point", "middle"]}
    for name, src in runs.items():
        code, _out, err = _cli("simulate", *src, "--duration", "5", "--out", tmp_path / name)
        assert code == 0, err
    sim = {k: (tmp_path / k / "trace.csv").read_text() for k in runs}
    assert sim["vehicle"] == sim["condition"]  # the vehicle = the condition, noise off
    assert sim["noisy"] != sim["condition"]  # the vehicle's sensor noise: simulate's default


def test_compare_equals_the_condition(tmp_path):
    import csv

    rows = {}
    for name, src in {"v": ["--vehicle", PAPER, "--point", "low"],
                      "c": ["--condition", "low"]}.items():
        code, _out, err = _cli("compare", *src, "--controllers", "simc", "--runs", "1",
                               "--duration", "5", "--quiet", "--out", tmp_path / name)
        assert code == 0, err
        with open(tmp_path / name / "compare.csv") as fh:
            rows[name] = [{k: v for k, v in r.items() if not k.startswith("cost_")}
                          for r in csv.DictReader(fh)]  # cost_*: wall-clock timings
    assert rows["v"] == rows["c"]


def test_rate_limits_reach_the_simulation(tmp_path):
    """A rate limit given in the file is the PID's command rate limit of the simulation."""
    from gpcpid.cli.simulate import vehicle_overrides
    from gpcpid.plant.vehicle_file import load_vehicle
    from gpcpid.scenarios.schema import Scenario

    f = tmp_path / "v.toml"
    f.write_text(_sub("# rate_limit = 200.0", "rate_limit = 50.0"))
    veh = load_vehicle(f)
    assert veh.rate_limits == {"fin": 50.0}
    over = vehicle_overrides(veh, veh.plant_at("low"), Scenario(), None)
    assert over["controller.rate_limit_fin"] == 50.0
    assert "controller.rate_limit_thruster" not in over
    assert over["simulation.noise_var"] == 0.09 and over["design.Ts"] == 0.01
    sc = Scenario().with_overrides(**over)
    assert sc.controller.rate_limit_fin == 50.0 and sc.plant.A1 == 20.0


def test_qbar_speed_altitude_equal_the_point():
    """--qbar/--speed/--altitude of the middle point: the middle condition's numbers, the
    plant named custom (a flight condition, not a named point)."""
    code, out, err = _cli("design", "--vehicle", PAPER, "--qbar", "6400", "--speed", "697",
                          "--altitude", "27630", "--json")
    assert code == 0, err
    a = json.loads(out)
    code, out, err = _cli("design", "--condition", "middle", "--json")
    b = json.loads(out)
    assert a.pop("vehicle") == {"file": str(PAPER), "point": None, "qbar": 6400.0,
                                "speed": 697.0, "altitude": 27630.0}
    assert (a.pop("condition"), b.pop("condition")) == ("custom", "middle")
    assert a == b
