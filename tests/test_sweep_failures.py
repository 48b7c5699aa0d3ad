"""gpcpid sweep: a grid point whose design fails is a warning line per point; a grid where
every point fails is one error line, exit 2, nothing written (issue 21, item 2)."""

from __future__ import annotations

import pandas as pd
import pytest
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.errors import InputError
from gpcpid.sweeps import envelope, point_design

ARGS = ["sweep", "--a1", "0.5:2:2:log", "--a2", "0.5:0.5:1", "--duration", "5", "--no-plot"]


def _failing_above(limit):
    real = point_design.design_autopilot

    def design(plant, *a, **kw):
        if plant.A1 > limit:
            raise InputError("R_fin", "no stabilising weights found (test)")
        return real(plant, *a, **kw)
    return design


def test_a_point_that_fails_to_design_warns(tmp_path, monkeypatch):
    monkeypatch.setattr(point_design, "design_autopilot", _failing_above(1.0))
    out = tmp_path / "s"
    r = CliRunner().invoke(main, [*ARGS, "--out", str(out)])
    assert r.exit_code == 0, r.output
    warns = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warns) == 1, r.stderr
    assert warns[0].startswith("gpcpid: warning: sweep point ix=1 iy=0 (A1=2, A2=0.5): ")
    assert "both, fin design failed" in warns[0] and "no stabilising weights" in warns[0]
    df = pd.read_csv(out / "sweep.csv")
    assert df.loc[df["A1"] == 2.0, "both_iae"].isna().all()
    assert df.loc[df["A1"] == 0.5, "both_iae"].notna().all()


def test_a_sweep_where_every_point_fails_exits_2_writing_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(point_design, "design_autopilot", _failing_above(0.0))
    out = tmp_path / "s"
    r = CliRunner().invoke(main, [*ARGS, "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("gpcpid: error: grid: no point of the 2 "
                                                   "could be designed"), r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("errs,expected", [
    ({"both": "", "fin": ""}, []),
    ({"both": "", "fin": "bad\nthing"}, [("fin", "bad thing")]),
    ({"both": "x", "fin": "y"}, [("both, fin", "x")])])
def test_design_failures(errs, expected):
    row = {"ix": 0, "iy": 0, "A1": 1.0, "A2": 0.5,
           **{f"{k}_design_error": v for k, v in errs.items()}}
    got = envelope.design_failures([row])
    assert [(g[1], g[2]) for g in got] == expected
