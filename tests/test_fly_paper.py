"""Issue 20's flight of the paper's vehicle (docs/flight.md, "The paper flight"): the dive of
``examples/paper_flight.csv`` from 48 km to 9 km through the paper's three conditions, roll
commands along it, flown with the schedule ``examples/paper_schedule.csv`` (``gpcpid sweep
--vehicle examples/paper_vehicle.toml --trajectory examples/paper_flight.csv --grid-size 16:4
--spec-reserve 1.15``):

* with the schedule every command meets the tracking specification (2 % settling within 2x
  the frozen plant's time-optimal bound, overshoot <= 5 %, no command on a limit in steady
  flight), with the vehicle's sensor noise and without;
* with the schedule the frozen-time loop meets the design specification (Ms <= 1.6, the
  MIL-F-9490D margins at every break point, the noise cap) at every analysed sample of the
  flight, between the schedule's nodes included;
* with the gains of one condition frozen for the whole flight the same flight does not;
* the shipped schedule's nodes are the library's default design at those points with the
  specification tightened by the reserve 1.15 (a spot check: the design is recomputed at one
  node).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gpcpid.control.schedule import read_schedule
from gpcpid.flight.fly import flight_conditions, fly, frozen_controllers, schedule_controllers
from gpcpid.flight.trajectory import read_trajectory
from gpcpid.flight.write import analyse_flight
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.spec import resolve_specification
from gpcpid.plant.vehicle_file import load_vehicle
from gpcpid.sweeps.flight_envelope import vehicle_plant

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = "steps:2=20,30=0,55=20,75=0"
SCHEDULE_RESERVE = 1.15  # the shipped schedule's --spec-reserve


@pytest.fixture(scope="module")
def flight_setup():
    veh = load_vehicle(ROOT / "examples" / "paper_vehicle.toml")
    tr = read_trajectory(ROOT / "examples" / "paper_flight.csv")
    cond = flight_conditions(veh, tr)
    sc = read_schedule(ROOT / "examples" / "paper_schedule.csv", Ts=veh.Ts,
                       allow_failing_points=True)
    return veh, cond, sc


def test_the_schedule_tracks_every_command(flight_setup):
    _veh, cond, sc = flight_setup
    ctl = schedule_controllers(sc, cond)
    noisy = fly(cond, ctl, reference=REFERENCE)
    assert len(noisy.phases) == 5 and all(p.meets for p in noisy.phases)
    f = fly(cond, ctl, reference=REFERENCE, noise_var=0.0)
    steps = [p for p in f.phases if not p.hold]
    assert len(f.phases) == 5 and len(steps) == 4
    for p in f.phases:
        assert p.meets, p
    assert max(p.settle_ratio for p in steps) <= 2.0
    assert max(p.overshoot for p in steps) <= 0.05
    assert all(p.saturated_steady == 0.0 for p in f.phases)
    # the gains move along the flight (a schedule, not one design)
    kp = f.columns()["kp_fin"]
    assert np.ptp(kp) > 0.5 * np.max(np.abs(kp))


def test_frozen_gains_fail_the_same_flight(flight_setup):
    veh, cond, _ = flight_setup
    d = design_autopilot(veh.plant_at("middle"), Ts=veh.Ts, sensor_noise=veh.sensor_noise)
    f = fly(cond, frozen_controllers(d, "middle"), reference=REFERENCE)
    assert not f.meets
    assert sum(p.meets for p in f.phases) < len(f.phases)


def test_the_shipped_schedule_is_the_default_design(flight_setup):
    veh, _, _sc = flight_setup
    df = pd.read_csv(ROOT / "examples" / "paper_schedule.csv")
    assert (df["both_weights"] == "auto").all() and df["both_meets_spec"].all()
    row = df.iloc[21]  # (qbar 834 Pa, speed 481 m/s)
    d = design_autopilot(vehicle_plant(veh, float(row["qbar"]), float(row["speed"])),
                         Ts=veh.Ts, sensor_noise=veh.sensor_noise, reserve=SCHEDULE_RESERVE)
    pids = d.pids()
    for ch in ("fin", "thruster"):
        for g in ("kp", "ki", "kd"):
            assert getattr(pids[ch].gains, g) == pytest.approx(row[f"both_{ch}_{g}"],
                                                               rel=1e-9, abs=1e-12)


def test_the_frozen_time_loop_meets_the_specification_along_the_flight(flight_setup):
    veh, cond, sc = flight_setup
    f = fly(cond, schedule_controllers(sc, cond), reference=REFERENCE, noise_var=0.0)
    spec = resolve_specification(ms=1.6, mt=None, sensor_noise=veh.sensor_noise,
                                 noise_cap=None, margins=None, overshoot=None)
    a = analyse_flight(f, spec, stride=97)  # (samples between the nodes, not on them)
    assert a.stable.all() and a.passes.all()
    assert np.max(a.ms) <= 1.6
    for where in ("sensor", "fin", "thruster"):
        assert np.nanmin(a.gm_db[where]) >= 6.0 and np.nanmin(a.pm_deg[where]) >= 45.0
