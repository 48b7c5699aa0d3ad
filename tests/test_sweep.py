"""Flight-envelope sweep: grids, gain schedule, fin-alone region, outputs, CLI errors."""

import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import RollPlant, from_physical
from gpcpid.sweeps.envelope import (
    PHYSICAL_DEFAULTS,
    SweepConfig,
    parse_axis,
    run_sweep,
    sweep_point,
)


def test_parse_axis():
    a = parse_axis("A1", "0.02:20:4:log")
    assert a.log and np.allclose(a.values(), [0.02, 0.2, 2.0, 20.0])
    assert np.allclose(parse_axis("x", "1:3:3").values(), [1, 2, 3])
    assert parse_axis("x", "5:5:1").values().tolist() == [5.0]
    for bad in ("1:2", "2:1:3", "0:1:3:log", "1:2:0", "1:2:x", "1:2:3:lin", "nan:1:2"):
        with pytest.raises(InputError):
            parse_axis("x", bad)


def test_points_aero_and_physical():
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "1:2:2"), y=parse_axis("A2", "0.1:0.3:3"))
    pts = cfg.points()
    assert len(pts) == 6 and pts[1]["A1"] == 2.0 and pts[1]["A2"] == 0.1 and pts[2]["iy"] == 1
    cfg = SweepConfig(grid="physical", x=parse_axis("qbar", "100:1e5:2:log"),
                      y=parse_axis("speed", "150:900:2"))
    p = cfg.points()[3]
    ref = from_physical(qbar=1e5, V=900.0, **PHYSICAL_DEFAULTS)
    assert (p["A1"], p["A2"], p["KA3"]) == (ref.A1, ref.A2, ref.KA3)
    # documented mapping of the default airframe
    assert math.isclose(p["A1"], 2e-4 * 1e5) and math.isclose(p["A2"], 0.003125 * 1e5 / 900)


def test_point_gains_are_the_design_at_that_point():
    # --weights manual: the paper's weights (the default designs: tests/test_schedule_spec.py)
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "1:1:1"), y=parse_axis("A2", "0.5:0.5:1"),
                      duration=30.0, weights="manual")
    row = sweep_point(cfg.points()[0], cfg)
    d = design_autopilot(RollPlant(A1=1.0, A2=0.5, KA3=0.35), "both", p=30, m=6,
                         R_fin=125.0, R_thruster=250.0)
    assert row["both_weights"] == "manual" and row["both_fin_derivative_on"] == "measurement"
    # the manual design checked against the default specification, exactly
    from gpcpid.gpc.spec import resolve_specification
    from gpcpid.gpc.verify import check_specification

    chk = check_specification(d, resolve_specification(
        ms=1.6, mt=None, sensor_noise=None, noise_cap=None, margins=None, overshoot=None),
        {"fin": 10.0, "thruster": 3.0}, 1.0)
    assert row["both_meets_spec"] == chk.all_met
    assert (row["both_spec_reason"] == "") == chk.all_met
    assert row["both_fin_kp"] == d.channels["fin"].gains.kp
    assert row["both_thruster_ki"] == d.channels["thruster"].gains.ki
    assert row["both_stable"] == d.stable and row["both_spectral_radius"] == d.spectral_radius
    assert 0.0 < row["both_fin_share"] < 1.0
    assert math.isclose(row["both_fin_share"], row["both_energy_fin"]
                        / (row["both_energy_fin"] + row["both_energy_thruster"]))


def test_sweep_outputs_and_fin_alone_region(tmp_path):
    # the paper's high-altitude fin (A1 = 0.02) cannot hold the loop alone; A1 = 2 can
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "0.02:2:2:log"),
                      y=parse_axis("A2", "0.1:1:2:log"), duration=200.0)
    df = run_sweep(tmp_path / "s", cfg)
    assert len(df) == 4
    assert df.loc[df["A1"] == 0.02, "fin_fails"].all()
    assert not df.loc[df["A1"] == 2.0, "fin_fails"].any()
    assert not df["both_fails"].any()
    for f in ("sweep.csv", "schedule.csv", "heatmaps.png", "sweep.json"):
        assert (tmp_path / "s" / f).stat().st_size > 0
    back = pd.read_csv(tmp_path / "s" / "sweep.csv")
    assert len(back) == 4 and {"both_phase_deg", "both_iae", "fin_iae", "both_fin_share",
                               "fin_fails", "iae_ratio_fin_both"} <= set(back.columns)
    sched = pd.read_csv(tmp_path / "s" / "schedule.csv")
    assert {"A1", "A2", "KA3", "both_fin_kp", "both_thruster_kd", "fin_fin_ki"} <= set(sched)
    assert not any(c.startswith("fin_thruster_") for c in sched.columns)
    js = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert js["points"] == 4 and js["fin_fails"] == 2


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "gpcpid.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=300)


def test_cli_physical_grid(tmp_path):
    # (manual weights: the grid and the CLI are the subject; the default designs at the points
    # are tests/test_schedule_spec.py's)
    r = _cli("--out", str(tmp_path / "p"), "--qbar", "1000:50000:2:log", "--speed", "300:600:2",
             "--duration", "30", "--no-plot", "--weights", "manual")
    assert r.returncode == 0, r.stderr
    assert "4 points (physical grid qbar x speed, manual weights)" in r.stdout
    df = pd.read_csv(tmp_path / "p" / "sweep.csv")
    assert {"qbar", "speed", "A1", "A2"} <= set(df.columns)


@pytest.mark.parametrize("args, field", [
    (["--a1", "1:2"], "--a1"),
    (["--a1", "1:2:2", "--qbar", "1:2:2"], "grid"),
    (["--speed", "0:1:2:log"], "--speed"),
    (["--duration", "-1"], "--duration"),
    (["--workers", "0"], "--workers"),
])
def test_cli_errors_one_line_exit_2(tmp_path, args, field):
    r = _cli("--out", str(tmp_path / "e"), *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"gpcpid: error: {field}")
    assert not (tmp_path / "e").exists()


def test_parallel_points_equal_serial(tmp_path):
    # (manual weights: the process pool is the subject, not the designs)
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "0.5:5:2:log"),
                      y=parse_axis("A2", "0.2:0.2:1"), duration=20.0, weights="manual")
    a = run_sweep(tmp_path / "a", cfg, workers=1, plot=False)
    b = run_sweep(tmp_path / "b", cfg, workers=2, plot=False)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
