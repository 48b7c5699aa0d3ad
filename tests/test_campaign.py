"""In-process Monte Carlo: chunk-independent seeding, reproducibility, summary."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcpid.campaign import CampaignSpec, run_campaign, run_chunk, sample_runs, summarize
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.errors import InputError
from gpcpid.plant import condition
from gpcpid.sim.metrics import METRIC_NAMES
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
CTL = {"fin": DiscretePid(PidGains(2.0, 0.2, 1.5), Ts),
       "thruster": DiscretePid(PidGains(1.0, 0.05, 0.8), Ts)}


def _spec(**kw):
    base = {"plant": condition("middle"), "controllers": CTL, "runs": 23, "seed": 11,
            "duration": 6.0, "noise_var": 0.04, "disturbances": Disturbances(fin=0.5,
                                                                             fin_start=2.0)}
    base.update(kw)
    return CampaignSpec(**base)


def test_rows_do_not_depend_on_chunking():
    spec = _spec()
    whole = run_campaign(spec, chunk_size=100).runs
    pieces = pd.concat([run_chunk(spec, a, b) for a, b in ((0, 5), (5, 6), (6, 17), (17, 23))],
                       ignore_index=True)
    pd.testing.assert_frame_equal(whole, pieces)
    assert list(whole["run"]) == list(range(23))
    assert {"run", "seed", "A1", "A2", "diverged", *METRIC_NAMES} <= set(whole.columns)
    assert whole["seed"].dtype == np.uint64


def test_dispersion_and_seeding_rule():
    spec = _spec(uncertainty=0.3)
    s = sample_runs(spec, 0, 2000)
    A1, A2 = spec.plant.A1, spec.plant.A2
    assert np.all(np.abs(s["A1"] / A1 - 1) <= 0.3) and np.all(np.abs(s["A2"] / A2 - 1) <= 0.3)
    assert np.abs(s["A1"] / A1 - 1).max() > 0.29  # uses the whole range
    w = np.random.SeedSequence([11, 7]).generate_state(3, np.uint64)
    assert s["seed"][7] == w[0]
    assert s["A1"][7] == A1 * (1 + 0.3 * (2 * float(w[1] >> np.uint64(11)) * 2**-53 - 1))


def test_a_row_is_reproduced_by_simulate():
    spec = _spec()
    df = run_chunk(spec, 4, 6)
    row = df.iloc[1]
    plant = spec.plant.replace(A1=float(row["A1"]), A2=float(row["A2"]))
    res = simulate(plant, CTL, duration=6.0, noise_var=0.04, seed=int(row["seed"]),
                   disturbances=spec.disturbances, record=False)
    assert res.metrics.iae[0] == row["iae"]


def test_same_seed_same_numbers_and_summary():
    a = run_campaign(_spec(), chunk_size=7)
    b = run_campaign(_spec(), chunk_size=23)
    pd.testing.assert_frame_equal(a.runs, b.runs)
    assert json.dumps(a.summary) == json.dumps(b.summary)
    c = run_campaign(_spec(seed=12), chunk_size=23)
    assert not np.array_equal(a.runs["iae"], c.runs["iae"])
    s = a.summary
    assert s["runs"] == 23 and s["diverged"] == 0
    st = s["metrics"]["iae"]
    assert st["min"] <= st["p5"] <= st["p50"] <= st["p95"] <= st["max"]
    assert st["mean"] == pytest.approx(float(a.runs["iae"].mean()))


def test_diverged_runs_are_counted_not_summarised():
    bad = {"fin": DiscretePid(PidGains(-5.0, 0.0, 0.0), Ts)}
    spec = _spec(controllers=bad, plant=condition("low"), limits=False, runs=4,
                 noise_var=0.0)
    r = run_campaign(spec)
    assert r.summary["diverged"] == 4 and r.summary["metrics"]["iae"]["n"] == 0
    df = summarize(r.runs)
    assert df["diverged"] == 4


def test_definition_round_trip_and_validation():
    spec = _spec(reference="square:5:4", limits=False)
    d = spec.to_definition()
    json.dumps(d, allow_nan=False)
    assert CampaignSpec.from_definition(d) == spec
    pd.testing.assert_frame_equal(run_chunk(d, 0, 3), run_chunk(spec, 0, 3))
    with pytest.raises(InputError, match="uncertainty"):
        _spec(uncertainty=1.5)
    with pytest.raises(InputError, match="runs"):
        _spec(runs=0)
    with pytest.raises(InputError, match="i1"):
        run_chunk(spec, 0, 99)


def test_campaign_runs_the_design_with_its_reference_model(tmp_path):
    """`gpcpid campaign` runs the autopilot as designed: the design's PIDs AND its reference
    model (the 2-DOF autopilot of the automatic weights), so a row equals
    simulate(dispersed plant, design) -- which uses the design's reference model -- and the
    nominal step settles as the design does (about 11 s at high altitude), not as the bare
    max-ki PIDs (~33 s, 40 % overshoot)."""
    from click.testing import CliRunner

    from gpcpid.cli import main
    from gpcpid.gpc.autopilot import design_autopilot

    out = tmp_path / "c"
    r = CliRunner().invoke(main, ["campaign", "--runs", "6", "--duration", "40", "--out",
                                  str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(out / "runs.parquet").sort_values("run")
    summ = json.loads((out / "summary.json").read_text())
    d = design_autopilot(condition("high"), "both", p=30, m=6)
    assert d.reference_model is not None
    assert summ["definition"]["reference_model"]["accel"] == d.reference_model.accel
    spec = CampaignSpec.from_definition(summ["definition"])
    assert spec.reference_model == d.reference_model
    for _, row in df.iloc[[0, 5]].iterrows():
        plant = condition("high").replace(A1=float(row["A1"]), A2=float(row["A2"]))
        res = simulate(plant, d, duration=40.0, reference="step:20", record=False)
        assert res.metrics.iae[0] == row["iae"]
        assert res.metrics.settling_time[0] == row["settling_time"]
    assert float(df["settling_time"].max()) < 15.0
    assert float(df["overshoot"].max()) < 5.0
    with pytest.raises(InputError, match="reference_model"):
        _spec(reference_model="fast")


def test_columns_path_writes_and_reads_what_pandas_does(tmp_path):
    """The pandas-free chunk path (run_chunk_columns -> campaign.arrow) writes the same
    Parquet values and types as a DataFrame through pa.Table.from_pandas, and read_column
    reads back what pandas.read_parquet reads (NaN, infinity and booleans included)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from gpcpid.campaign.arrow import read_column, table_from_columns
    from gpcpid.campaign.run import run_chunk_columns

    spec = _spec(runs=13)
    cols = {k: np.array(v) for k, v in run_chunk_columns(spec, 2, 13).items()}
    cols["A1"][3] = np.nan
    cols["iae"][4] = np.inf
    df = pd.DataFrame(cols)
    pq.write_table(table_from_columns(cols), tmp_path / "a.parquet")
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), tmp_path / "b.parquet")
    a = pd.read_parquet(tmp_path / "a.parquet")
    b = pd.read_parquet(tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, df)
    for name in ("run", "seed", "A1", "iae", "diverged"):
        got = read_column([tmp_path / "a.parquet", tmp_path / "b.parquet"], name)
        want = np.concatenate([df[name].to_numpy(), df[name].to_numpy()])
        assert got.dtype == want.dtype, name
        np.testing.assert_array_equal(got, want)
    # a sliced (offset) array and a bool column longer than a byte
    t = table_from_columns({"x": np.arange(20, dtype=np.float64),
                            "b": np.arange(20) % 3 == 0}).slice(5, 9)
    pq.write_table(t, tmp_path / "c.parquet")
    np.testing.assert_array_equal(read_column([tmp_path / "c.parquet"], "b"),
                                  (np.arange(5, 14) % 3 == 0))


@settings(max_examples=60, deadline=None)
@given(seed=st.one_of(st.integers(0, 2**32 + 5), st.integers(0, 2**64 - 1)),
       i0=st.one_of(st.integers(0, 100), st.integers(2**32 - 3, 2**32 + 3),
                    st.integers(0, 2**40)),
       n=st.integers(1, 9))
def test_compiled_run_words_are_numpy_seedsequence(seed, i0, n):
    """campaign.seeding.run_words is numpy's SeedSequence([seed, i]).generate_state(3) bit for
    bit (the reference is numpy itself), for 32- and 64-bit seeds and indices around 2^32."""
    from gpcpid.campaign.seeding import run_words

    got = run_words(seed, i0, i0 + n)
    want = np.array([np.random.SeedSequence([seed, i]).generate_state(3, np.uint64)
                     for i in range(i0, i0 + n)])
    np.testing.assert_array_equal(got, want)
