"""Faults (docs/reliability.md): full disk, permission errors, signals, a failing worker,
damaged campaign parts, locks (two real drivers on one --out, a SIGKILLed driver's stale
lock), strict types of the Python API. Each fault ends with one stderr line, the documented
exit code and nothing temporary left behind."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gpcpid.cli import main
from gpcpid.errors import InputError, check_finite

LINE = "gpcpid: error: "


def listing(root: Path) -> list[tuple[str, int]]:
    out = []
    for dp, dns, fns in os.walk(root):
        for n in dns + fns:
            p = Path(dp) / n
            out.append((str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1))
    return sorted(out)


def hidden(root: Path) -> list[str]:
    """Temporary or lock files anywhere under ``root``."""
    return [n for n, _ in listing(root) if any(part.startswith(".") for part in Path(n).parts)]


def run(capsys, args):
    capsys.readouterr()
    try:
        main(args)
        code = 0
    except SystemExit as e:
        code = e.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def one_line(err: str) -> str:
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith(LINE), err
    assert "Traceback" not in err
    return lines[0]


SIM = ["simulate", "--duration", "1", "--actuators", "fin", "--out"]
CAMP = ["campaign", "--runs", "6", "--duration", "1", "--chunk-size", "2", "--quiet", "--out"]


@pytest.fixture(scope="module")
def sim_out(tmp_path_factory):
    """A finished simulate output (copied by each test)."""
    d = tmp_path_factory.mktemp("sim") / "o"
    main([*SIM, str(d)])
    return d


@pytest.fixture(scope="module")
def camp_ref(tmp_path_factory):
    """A complete campaign directory and its runs table, the reference of the resume tests."""
    d = tmp_path_factory.mktemp("camp") / "ref"
    main([*CAMP, str(d)])
    from gpcpid.campaign.store import load_runs

    return d, load_runs(d)


def _raise(kind: str, path: str = "x"):
    if kind == "sigterm":
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)  # the handler raises here
    if kind == "sigint":
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    code = {"enospc": errno.ENOSPC, "eacces": errno.EACCES, "erofs": errno.EROFS,
            "edquot": errno.EDQUOT, "eio": errno.EIO}[kind]
    raise OSError(code, os.strerror(code), path)


EXIT = {"enospc": 1, "eacces": 1, "erofs": 1, "edquot": 1, "eio": 1, "sigterm": 143,
        "sigint": 130}
WORD = {"enospc": "ENOSPC", "eacces": "EACCES", "erofs": "EROFS", "edquot": "EDQUOT",
        "eio": "EIO", "sigterm": "SIGTERM", "sigint": "SIGINT"}


@pytest.mark.parametrize("kind", ["enospc", "eacces", "sigterm", "sigint"])
def test_simulate_fault_keeps_previous_result(capsys, tmp_path, sim_out, kind, monkeypatch):
    from gpcpid.sim.simulate import SimulationResult

    out = tmp_path / "o"
    shutil.copytree(sim_out, out)
    before = listing(tmp_path)
    old = (out / "trace.csv").read_bytes()

    def boom(self, path, run=0):
        Path(path).write_text("partial")
        _raise(kind, str(path))

    monkeypatch.setattr(SimulationResult, "to_csv", boom)
    code, _, err = run(capsys, [*SIM, str(out)])
    line = one_line(err)
    assert code == EXIT[kind] and WORD[kind] in line
    assert listing(tmp_path) == before  # no staging directory, no lock file
    assert (out / "trace.csv").read_bytes() == old


@pytest.mark.parametrize("kind", ["erofs", "edquot", "eio"])
def test_simulate_fault_new_target(capsys, tmp_path, kind, monkeypatch):
    from gpcpid.sim.simulate import SimulationResult

    monkeypatch.setattr(SimulationResult, "plot", lambda self, *a, **k: _raise(kind, "roll.png"))
    code, _, err = run(capsys, [*SIM, str(tmp_path / "new")])
    assert code == 1 and WORD[kind] in one_line(err)
    assert listing(tmp_path) == []


def test_sweep_full_disk(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(pd.DataFrame, "to_csv", lambda self, p, **k: _raise("enospc", str(p)))
    code, _, err = run(capsys, ["sweep", "--a1", "1:2:1", "--a2", "0.5:1:1", "--duration", "1",
                                "--no-plot", "--out", str(tmp_path / "sw")])
    assert code == 1 and "ENOSPC" in one_line(err)
    assert listing(tmp_path) == []


def test_sweep_sigterm(capsys, tmp_path, monkeypatch):
    import gpcpid.sweeps.envelope as sw

    monkeypatch.setattr(sw, "sweep_point", lambda *a, **k: _raise("sigterm"))
    code, _, err = run(capsys, ["sweep", "--a1", "1:2:2", "--a2", "0.5:1:1", "--duration", "1",
                                "--no-plot", "--out", str(tmp_path / "sw")])
    assert code == 143 and "SIGTERM" in one_line(err)
    assert listing(tmp_path) == []


def test_stale_temporaries_of_dead_processes_only(tmp_path):
    from gpcpid.files.outputs import remove_stale_temps

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (tmp_path / f".o.gpcpid-tmp-{dead}-ab").mkdir()
    (tmp_path / f".o.gpcpid-tmp-{os.getpid()}-cd").mkdir()  # alive: kept
    (tmp_path / f".other.gpcpid-tmp-{dead}-ef").mkdir()  # another target: kept
    removed = remove_stale_temps(tmp_path / "o")
    assert [p.name for p in removed] == [f".o.gpcpid-tmp-{dead}-ab"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        f".o.gpcpid-tmp-{os.getpid()}-cd", f".other.gpcpid-tmp-{dead}-ef"]


@pytest.mark.parametrize("kind", ["enospc", "sigterm"])
def test_reproduce_fault(capsys, tmp_path, monkeypatch, kind):
    import gpcpid.report.runner as rr

    monkeypatch.setitem(rr.EXPERIMENTS, "E1", ("fails", lambda opt: _raise(kind)))
    prev = tmp_path / "rep"
    prev.mkdir()
    (prev / "claims.json").write_text("[]")  # a previous reproduce output
    before = listing(tmp_path)
    code, _, err = run(capsys, ["reproduce", "--only", "E1", "--quiet", "--out", str(prev)])
    assert code == EXIT[kind] and WORD[kind] in one_line(err)
    assert listing(tmp_path) == before


# ---- campaign ------------------------------------------------------------------------------

def test_campaign_full_disk_first_part_leaves_nothing(capsys, tmp_path, monkeypatch):
    from gpcpid.campaign.store import CampaignStore

    monkeypatch.setattr(CampaignStore, "write_part", lambda self, a, b, df: _raise("enospc"))
    code, _, err = run(capsys, [*CAMP, str(tmp_path / "c")])
    assert code == 1 and "ENOSPC" in one_line(err)
    assert listing(tmp_path) == []  # the new directory is removed again


def test_campaign_full_disk_later_resumes(capsys, tmp_path, monkeypatch, camp_ref):
    from gpcpid.campaign.store import CampaignStore, load_runs

    real = CampaignStore.write_part

    def part(self, a, b, df):
        if a >= 2:  # the first part is written, the second finds the disk full mid-file
            tmp = self.parts_dir / f".part-{a:010d}-{b:010d}.parquet.tmp-x"
            tmp.write_bytes(b"PAR1 half")
            try:
                _raise("enospc", str(tmp))
            finally:
                tmp.unlink()
        return real(self, a, b, df)

    monkeypatch.setattr(CampaignStore, "write_part", part)
    out = tmp_path / "c"
    code, _, err = run(capsys, [*CAMP, str(out)])
    assert code == 1 and "ENOSPC" in one_line(err)
    assert hidden(tmp_path) == []
    assert sorted(p.name for p in (out / "runs.parquet").iterdir()) == [
        "part-0000000000-0000000002.parquet"]
    monkeypatch.setattr(CampaignStore, "write_part", real)
    code, _, err = run(capsys, [*CAMP, str(out)])
    assert code == 0, err
    pd.testing.assert_frame_equal(load_runs(out), camp_ref[1])


def test_campaign_worker_exception(capsys, tmp_path, monkeypatch):
    import gpcpid.campaign.run as core

    real = core.run_chunk_columns  # the chunk function of gpcpid campaign (CHUNK_FN)

    def chunk(spec, a, b):
        if a >= 2:
            raise ZeroDivisionError("a bug in a worker")
        return real(spec, a, b)

    monkeypatch.setattr(core, "run_chunk_columns", chunk)
    out = tmp_path / "c"
    code, _, err = run(capsys, [*CAMP, str(out)])
    line = one_line(err)
    assert code == 1 and "runs [2, 4) failed" in line and "ZeroDivisionError" in line
    assert hidden(tmp_path) == []


def test_campaign_sigterm_in_process(capsys, tmp_path, monkeypatch):
    import gpcpid.campaign.run as core

    real = core.run_chunk_columns  # the chunk function of gpcpid campaign (CHUNK_FN)

    def chunk(spec, a, b):
        if a >= 4:
            _raise("sigterm")
        return real(spec, a, b)

    monkeypatch.setattr(core, "run_chunk_columns", chunk)
    out = tmp_path / "c"
    code, _, err = run(capsys, [*CAMP, str(out)])
    assert code == 143 and "SIGTERM" in one_line(err)
    assert hidden(tmp_path) == []
    assert len(list((out / "runs.parquet").iterdir())) == 2  # finished parts kept


def _damage(parts: Path, kind: str, tmp: Path) -> str:
    name = "part-0000000002-0000000004.parquet"
    p = parts / name
    if kind == "truncated":
        p.write_bytes(p.read_bytes()[:100])
    elif kind == "garbage":
        p.write_bytes(b"not parquet at all")
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "wrong-rows":
        pd.read_parquet(p).iloc[:1].to_parquet(p)
    elif kind == "foreign":  # the same run range from a campaign with another seed
        other = tmp / "other"
        main([*CAMP, str(other), "--seed", "7"])
        shutil.copy(other / "runs.parquet" / name, p)
        shutil.rmtree(other)
    elif kind == "overlap":
        name = "part-0000000001-0000000003.parquet"
        df = pd.read_parquet(parts / "part-0000000002-0000000004.parquet")
        pd.concat([df.iloc[:1].assign(run=1), df.iloc[:1]]).to_parquet(parts / name)
    (p.parent.parent / "summary.json").unlink()
    return name


@pytest.mark.parametrize("kind", ["truncated", "garbage", "empty", "wrong-rows", "foreign",
                                  "overlap"])
def test_damaged_part_is_reported_and_recomputed(capsys, tmp_path, camp_ref, kind):
    from gpcpid.campaign.store import load_runs

    out = tmp_path / "c"
    shutil.copytree(camp_ref[0], out)
    name = _damage(out / "runs.parquet", kind, tmp_path)
    code, _, err = run(capsys, [*CAMP, str(out)])
    assert code == 0, err
    assert f"runs.parquet/{name}" in err and "Traceback" not in err
    pd.testing.assert_frame_equal(load_runs(out), camp_ref[1])
    assert json.loads((out / "summary.json").read_text())["runs"] == 6


def test_worker_entry_point_validates_definition(capsys, tmp_path, camp_ref):
    from gpcpid.cli.campaign_worker import main as _main

    good = json.loads((camp_ref[0] / "campaign.json").read_text())["definition"]
    cases = {"notjson": "{", "list": "[]", "missing": json.dumps({"kind": "gpcpid-campaign"}),
             "bool-runs": json.dumps({**good, "runs": True}),
             "str-duration": json.dumps({**good, "duration": "1"}),
             "deep": "[" * 5000 + "]" * 5000}
    for name, text in cases.items():
        f = tmp_path / f"{name}.json"
        f.write_text(text)
        code = _main(["--definition", str(f), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        assert one_line(err).startswith(LINE + "--definition"), (name, err)
    assert not (tmp_path / "o").exists()


# ---- locks --------------------------------------------------------------------------------

HOLD = ("import sys, time; from gpcpid.files.outputs import OutputLock; "
        "OutputLock(sys.argv[1], sys.argv[2]).acquire(); print('held', flush=True); "
        "time.sleep(60)")


def test_lock_refuses_then_stale_lock_is_taken_over(capsys, tmp_path):
    out = tmp_path / "o"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out), "sweep"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = listing(tmp_path)
        code, _, err = run(capsys, [*SIM, str(out)])
        line = one_line(err)
        assert code == 2 and line.startswith(LINE + "--out: in use by another gpcpid sweep")
        assert f"pid {holder.pid}" in line
        assert listing(tmp_path) == before
    finally:
        holder.kill()
        holder.wait()
    lock = tmp_path / ".o.gpcpid-lock"
    assert json.loads(lock.read_text())["pid"] == holder.pid  # stale: its holder is dead
    (tmp_path / f".o.gpcpid-tmp-{holder.pid}-dead").mkdir()  # a killed run's staging dir
    code, _, err = run(capsys, [*SIM, str(out)])
    assert code == 0, err
    assert hidden(tmp_path) == []  # lock taken over and released, stale staging removed
    assert (out / "trace.csv").is_file()


def test_staged_output_modes_follow_umask(tmp_path):
    from gpcpid.files.outputs import staged_dir

    old = os.umask(0o027)
    try:
        with staged_dir(tmp_path / "o", "simulate") as d:
            (d / "trace.csv").write_text("t\n")
    finally:
        os.umask(old)
    assert (tmp_path / "o").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "o" / "trace.csv").stat().st_mode & 0o777 == 0o640


# ---- real driver processes ---------------------------------------------------------------

SLOW = ("import sys, time; import gpcpid.campaign.run as c; real = c.run_chunk_columns; "
        "c.run_chunk_columns = lambda d, a, b: "
        "(time.sleep(1.0 if a >= 4 else 0), real(d, a, b))[1]; "
        "from gpcpid.cli import main; main(sys.argv[1:])")
BIG = ["campaign", "--runs", "60", "--duration", "2", "--chunk-size", "2", "--quiet", "--out"]


def _wait_for(pred, timeout=60.0):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


def _parts(out: Path) -> int:
    d = out / "runs.parquet"
    return len([p for p in d.iterdir() if p.name.startswith("part-")]) if d.is_dir() else 0


def test_two_drivers_then_sigkill_then_resume(capsys, tmp_path):
    """Driver A holds --out; driver B (a plain `gpcpid campaign` process) is refused with exit
    2; A is SIGKILLed (its lock file stays, stale); C (in this process) resumes, takes the lock
    over and completes."""
    from gpcpid.campaign.store import load_runs

    out = tmp_path / "c"
    a = subprocess.Popen([sys.executable, "-c", SLOW, *BIG, str(out)],
                         stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: _parts(out) >= 2)
        b = subprocess.run([sys.executable, "-m", "gpcpid.cli", *BIG, str(out)],
                           capture_output=True, text=True, timeout=120)
        assert a.poll() is None, "driver A ended before B was checked"
        assert b.returncode == 2
        line = one_line(b.stderr)
        assert "in use by another gpcpid campaign" in line and f"pid {a.pid}" in line
        a.send_signal(signal.SIGKILL)
        a.wait(timeout=30)
    finally:
        if a.poll() is None:
            a.kill()
            a.wait()
    assert (tmp_path / ".c.gpcpid-lock").exists()  # left by the killed driver
    assert not (out / "summary.json").exists()
    code, _, err = run(capsys, [*BIG, str(out)])
    assert code == 0, err
    df = load_runs(out)
    assert len(df) == 60 and np.array_equal(df["run"].to_numpy(), np.arange(60))
    assert hidden(tmp_path) == []


def test_sigterm_driver_process(tmp_path):
    out = tmp_path / "c"
    a = subprocess.Popen([sys.executable, "-c", SLOW, *BIG, str(out)],
                         stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: _parts(out) >= 1)
        a.send_signal(signal.SIGTERM)
        _, err = a.communicate(timeout=60)
    finally:
        if a.poll() is None:
            a.kill()
    assert a.returncode == 143
    assert "SIGTERM" in one_line(err)
    assert hidden(tmp_path) == []  # no lock file, no temporary part
    assert _parts(out) >= 1


# ---- strict types, warnings ---------------------------------------------------------------

def test_python_api_strict_types():
    from gpcpid import condition, design_autopilot, simulate
    from gpcpid.campaign.run import CampaignSpec
    from gpcpid.scenarios.schema import parse_scenario

    with pytest.raises(InputError, match="plant"):
        design_autopilot("high", "both")
    with pytest.raises(InputError, match="actuators"):
        design_autopilot(condition("high"), ["fin"])
    with pytest.raises(InputError, match="plant"):
        simulate("high", {})
    for bad in ("0.5", True, np.bool_(True), b"1"):
        with pytest.raises(InputError):
            check_finite("x", bad)
    for data, field in (({"design": {"p": True}}, "design.p"),
                        ({"simulation": {"noise_var": "0.5"}}, "simulation.noise_var"),
                        ({"plant": "high"}, "plant")):
        with pytest.raises(InputError, match=field):
            parse_scenario(data)
    d = design_autopilot(condition("high"), "fin")
    with pytest.raises(InputError, match="runs"):
        CampaignSpec(plant=condition("high"), controllers={"fin": d.channels["fin"].pid()},
                     runs=True)


def test_numerical_warnings_are_not_output(capsys):
    import warnings

    from gpcpid.files.outputs import cli_guard

    def noisy():
        warnings.warn("loud", RuntimeWarning, stacklevel=1)
        return float(np.float64(1.0) / np.float64(0.0)) + float(np.log(np.float64(0.0)))

    res, code = cli_guard(noisy, lambda line: print(line, file=sys.stderr))
    assert (code is None and res == float("inf") - float("inf")) or np.isnan(res)
    assert capsys.readouterr().err == ""
