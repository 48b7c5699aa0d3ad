"""Two runs of one writing command on one ``--out`` (issue 21): the second is refused at once.

For each writing command a first run starts as a subprocess; once it holds the ``--out`` lock
(its lock file records its pid) the same command runs in-process on the same ``--out`` and must
end with exit 2 and one line ``gpcpid: error: --out: in use ...`` while the first still works
(every command takes its lock before it starts working, not only when it writes). The first is
then interrupted (SIGTERM): exit 143, and it leaves nothing behind (no output, no temporary
directory, no lock file). ``export --verify`` is held in its verification by a compiler that
sleeps: a second export cannot replace the files the first verifies.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpcpid.cli import main

TRACE = ("t,reference,roll_measured,roll,u_fin,u_thruster\n"
         + "".join(f"{k * 0.01:g},20,0,0,0,0\n" for k in range(20)))

# command -> (first run's arguments, second run's arguments); OUT, TRACE, CC are filled in
RUNS: dict[str, tuple[list[str], list[str]]] = {
    "simulate": (["simulate", "--duration", "10000", "--out", "OUT"],
                 ["simulate", "--duration", "1", "--out", "OUT"]),
    "simulate-controller": (["simulate", "--controller", "mpc", "--duration", "2000", "--out",
                             "OUT"],
                            ["simulate", "--controller", "incremental", "--duration", "1",
                             "--out", "OUT"]),
    "sweep": (["sweep", "--no-plot", "--out", "OUT"],
              ["sweep", "--a1", "1:2:1", "--a2", "0.5:1:1", "--duration", "1", "--no-plot",
               "--out", "OUT"]),
    "sweep-pwpf": (["sweep", "--pwpf", "--km", "2:7:10", "--tm", "0.2:1:10", "--u-on",
                    "0.3:0.6:5", "--u-off", "0.05:0.25:3", "--duration", "100", "--no-plot",
                    "--out", "OUT"],
                   ["sweep", "--pwpf", "--km", "3", "--tm", "0.5", "--u-on", "0.4", "--u-off",
                    "0.1", "--duration", "1", "--no-plot", "--out", "OUT"]),
    # (the MPC's scenarios run a Python loop per sample: a signal acts at once; a long native
    # kernel call, such as the other controllers' Monte Carlo batch, defers it to its end)
    "compare": (["compare", "--controllers", "mpc", "--quiet", "--out", "OUT"],
                ["compare", "--runs", "2", "--duration", "2", "--quiet", "--out", "OUT"]),
    "export": (["export", "--condition", "high", "--verify", "TRACE", "--cc", "CC", "--out",
                "OUT"], ["export", "--condition", "high", "--out", "OUT"]),
    "campaign": (["campaign", "--runs", "200000", "--quiet", "--out", "OUT"],
                 ["campaign", "--runs", "4", "--duration", "1", "--chunk-size", "2", "--quiet",
                  "--out", "OUT"]),
    "reproduce": (["reproduce", "--quiet", "--out", "OUT"],
                  ["reproduce", "--only", "E1", "--duration", "2", "--no-sensitivity",
                   "--quiet", "--out", "OUT"]),
}


def _fill(args: list[str], d: Path) -> list[str]:
    sub = {"OUT": str(d / "out"), "TRACE": str(d / "trace.csv"), "CC": str(d / "slow-cc")}
    return [sub.get(a, a) for a in args]


def _holds_lock(d: Path, pid: int) -> bool:
    try:
        rec = json.loads((d / ".out.gpcpid-lock").read_text() or "{}")
    except (OSError, ValueError):
        return False
    return rec.get("pid") == pid


def _log(p: subprocess.Popen) -> str:
    p.log.seek(0)
    return p.log.read().decode(errors="replace")


def _entries(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


@pytest.fixture(scope="module")
def warm():
    """The modules the second runs import, imported once first (a second run is then quick)."""
    import gpcpid.campaign.directory
    import gpcpid.compare.runner
    import gpcpid.export.c
    import gpcpid.report.runner
    import gpcpid.scenarios.runner
    import gpcpid.sweeps.envelope
    import gpcpid.sweeps.pwpf  # noqa: F401


@pytest.fixture
def first(warm, tmp_path):
    """Start the first run of a command (one at a time: the runs do not compete for the CPU);
    kill it if the test left it running."""
    started = []

    def start(name):
        (tmp_path / "trace.csv").write_text(TRACE)
        cc = tmp_path / "slow-cc"
        cc.write_text("#!/bin/sh\nsleep 600\nexit 1\n")
        cc.chmod(0o755)
        before = _entries(tmp_path)
        env = dict(os.environ, MPLBACKEND="Agg")
        # stderr to a file beside the run (a pipe nobody reads could fill and block it)
        log = open(tmp_path.parent / f"{tmp_path.name}.stderr", "w+b")  # noqa: SIM115
        p = subprocess.Popen([sys.executable, "-m", "gpcpid.cli",
                              *_fill(RUNS[name][0], tmp_path)], cwd=tmp_path, env=env,
                             stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
        p.log = log
        started.append(p)
        return p, tmp_path, before

    yield start
    for p in started:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        p.log.close()


@pytest.mark.parametrize("name", list(RUNS))
def test_second_run_is_refused_at_once(first, capsys, monkeypatch, name):
    p, d, before = first(name)
    deadline = time.monotonic() + 240
    while not _holds_lock(d, p.pid):
        assert p.poll() is None, (name, p.returncode, _log(p)[-2000:])
        assert time.monotonic() < deadline, f"{name}: the first run never took the lock"
        time.sleep(0.05)
    monkeypatch.chdir(d)
    capsys.readouterr()
    t0 = time.monotonic()
    try:
        main(_fill(RUNS[name][1], d))
        code = 0
    except SystemExit as e:
        code = e.code
    took = time.monotonic() - t0
    err = capsys.readouterr().err
    assert p.poll() is None, f"{name}: the first run ended before the second was refused"
    assert code == 2, (name, code, err[-2000:])
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("gpcpid: error: --out: in use"), err
    assert "Traceback" not in err
    assert took < 30, f"{name}: refused only after {took:.1f} s"
    # the first run, interrupted: exit 143, nothing left behind
    os.kill(p.pid, signal.SIGTERM)
    try:
        rc = p.wait(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail(f"{name}: SIGTERM did not stop the first run in 180 s")
    tail = _log(p)
    assert rc == 143, (name, rc, tail[-2000:])
    assert "Traceback" not in tail
    left = _entries(d) - before
    if name == "campaign":  # a campaign keeps its finished parts (resumable), nothing else
        left = {e for e in left if not e.startswith("out")}
    assert not left, (name, sorted(left))
