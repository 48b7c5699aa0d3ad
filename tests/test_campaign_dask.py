"""Chunked campaigns on Dask: independence of chunking and workers, resume, faults (real
processes killed with SIGKILL), refused definition changes, atomic parts."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gpcpid.campaign import CampaignSpec, run_campaign, summarize
from gpcpid.campaign.directory import campaign_definition, run_campaign_dir, summarize_dir
from gpcpid.campaign.executor import execute
from gpcpid.campaign.store import PARTS, CampaignStore, chunk_ranges, load_runs, missing_ranges
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.errors import InputError
from gpcpid.plant import condition

N = 1200
DUR = 5.0


def _spec(runs=N, seed=7, duration=DUR, noise=0.09):
    # fixed gains (no design in the test): a GPC-PID-like pair for the high-altitude plant
    ctl = {"fin": DiscretePid(PidGains(17.8, 0.174, 4.07, 0.01), 0.01),
           "thruster": DiscretePid(PidGains(0.518, 0.00504, 0.119, 0.01), 0.01)}
    return CampaignSpec(plant=condition("high"), controllers=ctl, runs=runs, seed=seed,
                        duration=duration, noise_var=noise)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted in-process result (the simulator's own run_campaign)."""
    return run_campaign(_spec(), chunk_size=N).runs


def _parts(d):
    """Finished parts (hidden temporary files excluded)."""
    return sorted(p.name for p in (Path(d) / PARTS).iterdir() if p.name.startswith("part-"))


def _no_tmp(d):
    return not [p for p in (Path(d) / PARTS).iterdir() if ".tmp-" in p.name]


def test_ranges():
    assert missing_ranges(10, []) == [(0, 10)]
    assert missing_ranges(10, [(0, 3), (5, 7)]) == [(3, 5), (7, 10)]
    assert chunk_ranges([(3, 5), (7, 10)], 4) == [(3, 4), (4, 5), (7, 8), (8, 10)]
    assert chunk_ranges([(0, 10)], 4) == [(0, 4), (4, 8), (8, 10)]


def test_inprocess_parts_equal_reference_and_summary(tmp_path, reference):
    s = run_campaign_dir(_spec(), tmp_path / "a", chunk_size=500)
    df = load_runs(tmp_path / "a")
    pd.testing.assert_frame_equal(df, reference, check_exact=True)
    # pandas reads the directory as one dataset, in run order
    raw = pd.read_parquet(tmp_path / "a" / PARTS)
    assert raw["run"].tolist() == list(range(N))
    assert s["runs"] == N and s["chunks_computed"] == 3 and s["chunks_skipped"] == 0
    assert s["run_steps"] == N * 501 and s["run_steps_per_s"] > 0
    on_disk = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert on_disk["runs"] == N and on_disk["diverged"] == s["diverged"]
    # streaming summary == the simulator's summarize on the full table
    assert summarize_dir(tmp_path / "a") == summarize(reference)
    man = json.loads((tmp_path / "a" / "campaign.json").read_text())
    assert man["definition"]["gpcpid_version"] and len(man["hash"]) == 16


def test_workers_and_chunk_size_do_not_change_results(tmp_path, reference):
    s = run_campaign_dir(_spec(), tmp_path / "w", chunk_size=137, workers=2)
    assert s["workers"] == 2 and s["chunks_computed"] == len(chunk_ranges([(0, N)], 137))
    pd.testing.assert_frame_equal(load_runs(tmp_path / "w"), reference, check_exact=True)


def test_resume_skips_finished_chunks_any_chunk_size(tmp_path, reference):
    d = tmp_path / "r"
    run_campaign_dir(_spec(), d, chunk_size=200)
    names = _parts(d)
    assert len(names) == 6
    for n in (names[1], names[4]):  # lose two chunks
        (d / PARTS / n).unlink()
    s = run_campaign_dir(_spec(), d, chunk_size=200)
    assert s["chunks_computed"] == 2 and s["chunks_skipped"] == 4 and s["runs_computed"] == 400
    pd.testing.assert_frame_equal(load_runs(d), reference, check_exact=True)
    # a resume with another chunk size fills the gap in its own chunks: same rows
    (d / PARTS / names[2]).unlink()
    s = run_campaign_dir(_spec(), d, chunk_size=64)
    assert s["runs_computed"] == 200 and s["chunks_computed"] == 4  # 400..448..512..576..600
    pd.testing.assert_frame_equal(load_runs(d), reference, check_exact=True)
    s = run_campaign_dir(_spec(), d, chunk_size=64)
    assert s["chunks_computed"] == 0 and s["runs"] == N


def test_stale_temporary_parts_are_ignored_and_removed(tmp_path, reference):
    d = tmp_path / "t"
    run_campaign_dir(_spec(), d, chunk_size=600)
    junk = d / PARTS / ".part-0000000000-0000000600.parquet.tmp-deadbeef"
    junk.write_bytes(b"half a parquet file")
    assert len(pd.read_parquet(d / PARTS)) == N  # hidden: pyarrow skips it
    run_campaign_dir(_spec(), d, chunk_size=600)
    assert not junk.exists()


def test_changed_definition_refused_nothing_written(tmp_path):
    d = tmp_path / "c"
    run_campaign_dir(_spec(runs=100), d, chunk_size=50)
    before = {p: p.stat().st_mtime_ns for p in d.rglob("*")}
    for other in (_spec(runs=100, seed=8), _spec(runs=120), _spec(runs=100, duration=6.0)):
        with pytest.raises(InputError, match="holds a different campaign"):
            run_campaign_dir(other, d, chunk_size=50)
    assert {p: p.stat().st_mtime_ns for p in d.rglob("*")} == before
    (tmp_path / "u" / PARTS).mkdir(parents=True)
    with pytest.raises(InputError, match="unknown campaign"):
        CampaignStore.open(tmp_path / "u", campaign_definition(_spec()), N)


CLI = [sys.executable, "-m", "gpcpid.cli", "campaign", "--runs", str(N), "--duration",
       str(DUR), "--noise", "0.09", "--seed", "11", "--quiet"]


def _cli(out, *extra, timeout=150):
    return subprocess.run([*CLI, "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def cli_reference(tmp_path_factory):
    """Uninterrupted in-process ``gpcpid campaign`` (one chunk)."""
    out = tmp_path_factory.mktemp("cliref") / "ref"
    r = _cli(out, "--chunk-size", str(N))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "run-steps/s" in r.stderr and "gpcpid campaign: 1200 runs" in r.stdout
    return load_runs(out)


def test_driver_sigkill_then_rerun_completes_identically(tmp_path):
    nk = 2000  # 100 chunks: the driver needs over a second for them, the kill lands early
    ref = _cli(tmp_path / "ref", "--runs", str(nk), "--chunk-size", str(nk))
    assert ref.returncode == 0, ref.stderr[-2000:]
    reference = load_runs(tmp_path / "ref")
    out = tmp_path / "k"
    args = ["--runs", str(nk), "--workers", "2", "--chunk-size", "20"]
    n_chunks = len(chunk_ranges([(0, nk)], 20))
    p = subprocess.Popen([*CLI, "--out", str(out), *args], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            if (out / PARTS).exists() and len(_parts(out)) >= 2:
                break
            if p.poll() is not None:
                pytest.fail(f"driver ended early: {p.stderr.read().decode()[-1500:]}")
            time.sleep(0.005)
        else:
            pytest.fail("no part appeared within 120 s")
        os.killpg(p.pid, signal.SIGKILL)  # driver, scheduler, nannies and workers at once
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == -signal.SIGKILL
    done = _parts(out)
    assert 2 <= len(done) < n_chunks, "the kill must land mid-campaign"
    # rerun the same command: only the missing chunks are computed
    r = _cli(out, *args)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["chunks_computed"] == n_chunks - len(done) and s["runs"] == nk
    df = load_runs(out)
    assert len(df) == nk and df["run"].is_unique and _no_tmp(out)
    pd.testing.assert_frame_equal(df, reference, check_exact=True)


def test_cli_changed_definition_exit_2_nothing_written(tmp_path, cli_reference):
    out = tmp_path / "d"
    assert _cli(out, "--chunk-size", "600").returncode == 0
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    r = _cli(out, "--seed", "12")  # the last --seed wins
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "holds a different campaign (differs in seed)" in lines[0]
    assert "use a new --out or delete it" in lines[0]
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    pd.testing.assert_frame_equal(load_runs(out), cli_reference, check_exact=True)


def test_worker_sigkill_costs_only_a_retry(tmp_path, reference):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", env={"NUMBA_NUM_THREADS": "1"})
    client = Client(cluster)
    killed = []
    try:
        pids = client.run(os.getpid)  # {worker address: pid}

        def kill_one(a, b):
            if not killed:
                victim = sorted(pids.values())[0]
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        defn = campaign_definition(_spec())
        # the campaign connects to the running cluster by address (--scheduler)
        res = execute(tmp_path / "wk", defn, N, "gpcpid.campaign.run:run_chunk",
                      chunk_size=25, scheduler=cluster.scheduler_address, on_part=kill_one)
        assert killed and res.chunks_computed == len(chunk_ranges([(0, N)], 25))
        assert res.scheduler == cluster.scheduler_address
        # the victim is gone and its nanny started a new worker process
        with pytest.raises(ProcessLookupError):
            os.kill(killed[0], 0)
        client.wait_for_workers(2, timeout=60)
        assert killed[0] not in client.run(os.getpid).values()
    finally:
        client.close()
        cluster.close()
    df = load_runs(tmp_path / "wk")
    assert len(df) == N and df["run"].is_unique
    pd.testing.assert_frame_equal(df, reference, check_exact=True)


def test_seed_per_run_independent_of_batch():
    spec = _spec(runs=50)
    from gpcpid.campaign import sample_runs

    a = sample_runs(spec, 0, 50)
    b = sample_runs(spec, 20, 30)
    assert np.array_equal(a["seed"][20:30], b["seed"]) and np.array_equal(a["A1"][20:30], b["A1"])


def test_changed_numerical_code_refused(tmp_path, monkeypatch):
    import gpcpid.campaign.directory as dist

    d = tmp_path / "v"
    run_campaign_dir(_spec(runs=50), d, chunk_size=50)
    monkeypatch.setattr(dist, "code_fingerprint", lambda: "0123456789abcdef")
    with pytest.raises(InputError, match=r"differs in gpcpid_code"):
        run_campaign_dir(_spec(runs=50), d, chunk_size=50)
