"""``gpcpid fly``: a frozen trajectory gives ``gpcpid simulate``'s trace at that condition (to
1e-12 of each signal's range), the time-varying 2-DOF path at a constant condition is the
design's own (:class:`gpcpid.control.feedforward.Feedforward`), and bad input gets the
contract's one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.flight.fly import flight_conditions, flight_reference, frozen_controllers
from gpcpid.flight.trajectory import Trajectory
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant.vehicle_file import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "examples" / "paper_vehicle.toml"


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(VEHICLE)


@pytest.fixture(scope="module")
def middle(vehicle):
    return design_autopilot(vehicle.plant_at("middle"), Ts=vehicle.Ts,
                            sensor_noise=vehicle.sensor_noise)


def _constant_csv(path: Path, vehicle, point: str, duration: float) -> Path:
    pt = vehicle.point(point)
    path.write_text("t,qbar,speed,altitude\n"
                    f"0,{pt.qbar!r},{pt.speed!r},{pt.altitude!r}\n"
                    f"{duration!r},{pt.qbar!r},{pt.speed!r},{pt.altitude!r}\n")
    return path


def test_constant_condition_two_dof_is_the_designs(vehicle, middle):
    """At a constant condition the flight's reference model, feedforward and model response
    are the design's (ReferenceModel.trajectory + Feedforward.signals), to rounding."""
    pt = vehicle.point("middle")
    tr = Trajectory(t=np.array([0.0, 5.0]), qbar=np.full(2, pt.qbar),
                    speed=np.full(2, pt.speed), altitude=np.full(2, pt.altitude))
    cond = flight_conditions(vehicle, tr)
    ctl = frozen_controllers(middle, "middle")
    r = np.where(cond.t >= 0.5, 20.0, 0.0)
    r_seen, uff = flight_reference(r, cond, ctl.gains)
    rm: ReferenceModel = middle.reference_model
    assert rm.omega is None  # (the flight's reference model has no smoothing filter)
    traj = rm.trajectory(r, vehicle.Ts)
    ref_seen, ref_uff = middle.feedforward.signals(traj)
    assert np.max(np.abs(uff - ref_uff)) <= 1e-12 * np.max(np.abs(ref_uff))
    assert np.max(np.abs(r_seen - ref_seen)) <= 1e-12 * 20.0


def test_frozen_trajectory_gives_simulates_trace(tmp_path, vehicle):
    csv = _constant_csv(tmp_path / "const.csv", vehicle, "middle", 10.0)
    common = ["--vehicle", str(VEHICLE), "--reference", "step:20:0.5", "--noise", "0.09",
              "--seed", "3"]
    r1 = CliRunner().invoke(main, ["simulate", *common, "--point", "middle", "--duration",
                                   "10", "--out", str(tmp_path / "sim")])
    assert r1.exit_code == 0, r1.output
    r2 = CliRunner().invoke(main, ["fly", *common, "--trajectory", str(csv), "--frozen-point",
                                   "middle", "--no-analysis", "--out", str(tmp_path / "fly")])
    assert r2.exit_code == 0, r2.output
    a = pd.read_csv(tmp_path / "sim" / "trace.csv")
    b = pd.read_csv(tmp_path / "fly" / "trace.csv")
    assert len(a) == len(b) and np.array_equal(a["t"], b["t"])
    for col in ("reference", "reference_seen", "roll", "roll_rate", "roll_measured", "u_fin",
                "u_thruster", "act_fin", "act_thruster"):
        rng = max(float(np.ptp(a[col])), 1e-300)
        assert np.max(np.abs(a[col] - b[col])) <= 1e-12 * rng, col
    met = json.loads((tmp_path / "fly" / "metrics.json").read_text())
    assert met["flight"]["controllers"] == "frozen" and len(met["phases"]) == 2
    assert {"qbar", "speed", "A1", "kp_fin", "filter_tf", "ff_fin"} <= set(b.columns)
    assert np.all(b["A1"] == vehicle.plant_at("middle").A1)


@pytest.mark.parametrize("args, field", [
    (["--perturb", "0.7"], "--perturb"),
    (["--perturb", "0.7,-1"], "--perturb"),
    (["--frozen-point", "middle", "--nodes", "3"], "--schedule"),
    (["--frozen-point", "nowhere"], "--frozen-point"),
    (["--noise", "-1"], "--noise"),
    (["--stride", "0"], "--stride"),
    (["--setpoint", "fast"], "--setpoint"),
    (["--reference", "steps:5=1,2=3"], "--reference"),
    (["--duration", "99"], "--duration"),
    (["--trajectory", "missing.csv"], "--trajectory"),
    (["--vehicle", "missing.toml"], "--vehicle"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, vehicle, args, field):
    csv = _constant_csv(tmp_path / "const.csv", vehicle, "middle", 2.0)
    base = {"--vehicle": str(VEHICLE), "--trajectory": str(csv), "--frozen-point": "middle"}
    for k in args[::2]:
        base.pop(k, None)
    if "--nodes" in args:
        base.pop("--frozen-point", None)
    argv = ["fly", *[x for kv in base.items() for x in kv], *args, "--no-analysis",
            "--out", str(tmp_path / "out")]
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"gpcpid: error: {field}"), r.output
    assert not (tmp_path / "out").exists()
