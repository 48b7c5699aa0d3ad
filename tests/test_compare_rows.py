"""gpcpid compare's rows say what they are: the perturbed rows' own Ms and margins, no
settling time for an unstable loop, Monte Carlo rows marked as medians (issue 21, item 2)."""

from __future__ import annotations

import csv

import pytest
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.compare.registry import build
from gpcpid.controllers.linear import analyse
from gpcpid.plant import condition


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "c"
    r = CliRunner().invoke(main, ["compare", "--out", str(out), "--controllers",
                                  "gpc-pid-joint,simc", "--runs", "3", "--duration", "20",
                                  "--quiet"])
    assert r.exit_code == 0, r.output
    with open(out / "compare.csv") as fh:
        return list(csv.DictReader(fh)), (out / "compare.md").read_text()


def test_perturbed_rows_carry_their_own_loop(rows):
    rs, _ = rows
    plant = condition("high")
    perturbed = {"A1-30": plant.replace(A1=plant.A1 * 0.7),
                 "A2+30": plant.replace(A2=plant.A2 * 1.3)}
    for name in ("gpc-pid-joint", "simc"):
        mine = {r["scenario"]: r for r in rs if r["controller"] == name}
        lin = build(name, plant, noise_var=0.09).linear
        for sc, p in perturbed.items():
            own = analyse(lin, p)
            assert float(mine[sc]["ms"]) == pytest.approx(own.ms, rel=1e-12)
            assert float(mine[sc]["ms"]) != float(mine["step"]["ms"])
        assert mine["monte-carlo"]["ms"] == mine["step"]["ms"]  # the nominal's


def test_no_settling_time_for_an_unstable_loop(rows):
    rs, md = rows
    unstable = [r for r in rs if r["stable"] == "False"]
    assert unstable, "simc's loop at high altitude is expected unstable (issue 21)"
    for r in unstable:
        assert r["settling_time"] in ("", "nan") and r["settling_ratio"] in ("", "nan"), r
        assert "unstable" in r["note"]
    stable_steps = [r for r in rs if r["stable"] == "True" and r["scenario"] == "step"]
    assert stable_steps and all(float(r["settling_time"]) > 0 for r in stable_steps)
    assert "unstable" in md


def test_monte_carlo_rows_say_they_are_medians(rows):
    rs, md = rows
    for r in rs:
        assert r["statistic"] == ("median" if r["scenario"] == "monte-carlo" else "value")
    assert "| statistic |" in md and "median" in md
