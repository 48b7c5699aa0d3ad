"""Flight campaigns: a flight's row does not depend on the chunking or the executor (in process
or a Dask LocalCluster), a damaged directory is repaired and resumed to the same rows, and a
row is the flight ``gpcpid.flight.fly`` flies with the same draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib

from gpcpid.campaign.flights import (
    FlightCampaignSpec,
    load_flights,
    run_flight_campaign_dir,
    run_flight_chunk,
    sample_flights,
)
from gpcpid.campaign.store import PARTS, part_files
from gpcpid.errors import InputError
from gpcpid.flight.fly import flight_conditions, frozen_controllers
from gpcpid.flight.fly import fly as fly_flight
from gpcpid.flight.trajectory import read_trajectory
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant.vehicle_file import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "examples" / "paper_vehicle.toml"
FLIGHT = ROOT / "examples" / "paper_flight.csv"


@pytest.fixture(scope="module")
def spec():
    return FlightCampaignSpec(vehicle_data=tomllib.loads(VEHICLE.read_text()),
                              trajectory=read_trajectory(FLIGHT), runs=5, controllers="frozen",
                              point="middle", reference="steps:1=10", duration=6.0, seed=7)


@pytest.fixture(scope="module")
def reference_rows(spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("camp") / "c"
    run_flight_campaign_dir(spec, out, chunk_size=2)
    return out, load_flights(out)


def test_rows_do_not_depend_on_the_chunking(spec, reference_rows):
    _, df = reference_rows
    assert list(df["run"]) == list(range(5))
    again = pd.concat([run_flight_chunk(spec, 0, 3), run_flight_chunk(spec, 3, 5)],
                      ignore_index=True)
    pd.testing.assert_frame_equal(df, again, check_exact=True)
    draws = sample_flights(spec, 0, 5)
    assert np.all(np.abs(draws["f_Cl_delta_a"] - 1) <= 0.3)
    assert np.all(np.abs(draws["f_speed"] - 1) <= 0.05)
    assert len(set(draws["f_speed"])) == 5


def test_a_row_is_the_flight_fly_flies(spec, reference_rows):
    _, df = reference_rows
    veh = load_vehicle(VEHICLE)
    r = df.iloc[3]
    tr = read_trajectory(FLIGHT)
    from gpcpid.flight.trajectory import Trajectory

    f = float(r["f_speed"])
    tr = Trajectory(t=tr.t, qbar=tr.qbar * f * f, speed=tr.speed * f, altitude=tr.altitude)
    cond = flight_conditions(veh, tr, duration=6.0)
    import dataclasses

    cond = dataclasses.replace(cond, A1=cond.A1 * float(r["f_Cl_delta_a"]),
                               A2=cond.A2 * float(r["f_Cl_p"]))
    d = design_autopilot(veh.plant_at("middle"), Ts=veh.Ts, sensor_noise=veh.sensor_noise)
    fl = fly_flight(cond, frozen_controllers(d, "middle"), reference="steps:1=10",
                    seed=int(r["seed"]))
    assert fl.meets == bool(r["meets"])
    assert float(fl.result.metrics.run(0)["iae"]) == float(r["iae"])


def test_damaged_part_is_recomputed_identically(spec, reference_rows, tmp_path):
    out, df = reference_rows
    import shutil

    copy = tmp_path / "c"
    shutil.copytree(out, copy)
    parts = part_files(copy / PARTS)
    parts[1].write_bytes(b"not parquet")
    seen = []
    s = run_flight_campaign_dir(spec, copy, chunk_size=2, on_repair=seen.append)
    assert seen and s["chunks_computed"] == 1 and s["chunks_skipped"] == 2
    pd.testing.assert_frame_equal(load_flights(copy), df, check_exact=True)
    # a changed definition is refused, nothing written
    other = FlightCampaignSpec(**{**spec.__dict__, "seed": 8})
    with pytest.raises(InputError):
        run_flight_campaign_dir(other, copy, chunk_size=2)


def test_dask_local_cluster_gives_the_same_rows(spec, reference_rows, tmp_path):
    _, df = reference_rows
    s = run_flight_campaign_dir(spec, tmp_path / "d", chunk_size=2, workers=2)
    assert s["workers"] == 2 and s["flights"] == 5
    pd.testing.assert_frame_equal(load_flights(tmp_path / "d"), df, check_exact=True)
    assert 0.0 <= s["meets_fraction"] <= 1.0 and len(s["worst"]) == 5


def test_cli_flight_campaign_resumes_and_refuses_another(tmp_path):
    import json

    from click.testing import CliRunner

    from gpcpid.cli import main

    out = tmp_path / "c"
    argv = ["campaign", "--vehicle", str(VEHICLE), "--trajectory", str(FLIGHT),
            "--frozen-point", "middle", "--runs", "3", "--duration", "4", "--reference",
            "steps:1=10", "--chunk-size", "2", "--quiet", "--out", str(out)]
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["flights"] == 3 and s["chunks_computed"] == 2 and 0 <= s["meets_fraction"] <= 1
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 0 and json.loads((out / "summary.json").read_text())[
        "chunks_skipped"] == 2
    r = CliRunner().invoke(main, [*argv[:-2], "--seed", "5", "--out", str(out)])
    assert r.exit_code == 2 and "different campaign" in r.output
    r = CliRunner().invoke(main, ["campaign", "--runs", "3", "--nodes", "2", "--out",
                                  str(tmp_path / "x")])
    assert r.exit_code == 2 and r.output.startswith("gpcpid: error: --nodes")
