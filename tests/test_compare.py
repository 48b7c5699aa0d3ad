"""gpcpid compare and --controller on design/simulate (CLI)."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner

from gpcpid.cli import main


def _run(args):
    r = CliRunner().invoke(main, args)
    return r.exit_code, r.output


@pytest.mark.parametrize("args", [
    ["--runs", "0"], ["--controllers", "pid,zn"], ["--thruster", "onoff"],
    ["--condition", "space"], ["--controllers", "zn,zn"], ["--duration", "-5"]])
def test_bad_options_one_line_exit_2_nothing_written(tmp_path, args):
    out = tmp_path / "c"
    code, text = _run(["compare", "--out", str(out), *args])
    assert code == 2
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("gpcpid: error: --"), text
    assert not out.exists()


def test_compare_pid_numbers_equal_simulate(tmp_path):
    out = tmp_path / "cmp"
    code, text = _run(["compare", "--out", str(out), "--controllers", "gpc-pid-joint,zn",
                       "--runs", "3", "--duration", "20", "--quiet"])
    assert code == 0, text
    for f in ("compare.csv", "compare.md", "compare.html", "compare_step.png",
              "compare_step.svg", "compare_disturbance.svg", "compare_noise.png"):
        assert (out / f).is_file(), f
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert next(iter(rows[0])) == "controller"
    assert {r["scenario"] for r in rows} == {"step", "disturbance", "noise", "A1-30", "A1+30",
                                             "A2-30", "A2+30", "monte-carlo"}
    assert len(rows) == 16
    html = (out / "compare.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.replace(
        "http-equiv", "")
    assert 'class="best"' in html and html.count('class="multiples"') == 3
    step = next(r for r in rows if r["controller"] == "gpc-pid-joint" and r["scenario"] == "step")
    for k in ("ms", "gm_db_loop", "time_optimal_s", "cost_median_us", "settling_ratio",
              "gm_upper_db_loop", "gm_lower_db_loop", "disk_alpha_loop", "disk_gm_db_fin",
              "disk_pm_deg_thruster", "disk_alpha_both_inputs"):
        assert k in step
    # the multiloop disk margin takes both inputs at once: at most either input's
    assert float(step["disk_alpha_both_inputs"]) <= min(float(step["disk_alpha_fin"]),
                                                       float(step["disk_alpha_thruster"]))
    sim = tmp_path / "sim"
    code, text = _run(["simulate", "--duration", "20", "--out", str(sim)])
    assert code == 0, text
    met = json.loads((sim / "metrics.json").read_text())["metrics"]
    for k in ("iae", "overshoot", "energy_fin", "energy_thruster", "ise"):
        assert float(step[k]) == pytest.approx(met[k], rel=1e-12, abs=0.0), k
    noise = next(r for r in rows if r["controller"] == "gpc-pid-joint"
                 and r["scenario"] == "noise")
    sim2 = tmp_path / "sim2"
    code, _ = _run(["simulate", "--duration", "20", "--noise", "0.09", "--out", str(sim2)])
    met2 = json.loads((sim2 / "metrics.json").read_text())["metrics"]
    assert float(noise["iae"]) == pytest.approx(met2["iae"], rel=1e-12, abs=0.0)


def test_design_controller_json_has_the_loop_controller():
    code, text = _run(["design", "--controller", "full-gpc", "--condition", "low", "--json"])
    assert code == 0, text
    d = json.loads(text)
    ctl = d["controller"]
    n = ctl["order"]
    assert len(ctl["A"]) == n and len(ctl["B"][0]) == 2 and len(ctl["C"]) == 2
    assert set(ctl["r_to_u"]) == {"B", "D"} and set(d["loop"]["controller"]) >= {
        "Ts", "A", "B", "C", "D"}
    assert d["loop"]["stable"] and d["loop"]["ms"] <= 1.6 + 1e-9


def test_simulate_controller_writes_the_outputs_of_today(tmp_path):
    import pandas as pd

    out = tmp_path / "s"
    code, text = _run(["simulate", "--controller", "mpc", "--condition", "low", "--duration",
                       "5", "--out", str(out)])
    assert code == 0, text
    df = pd.read_csv(out / "trace.csv")
    assert list(df.columns) == ["t", "reference", "roll", "roll_rate", "roll_measured",
                                "u_fin", "u_thruster", "act_fin", "act_thruster", "d_fin",
                                "d_thruster", "m_dis", "error", "reference_seen"]
    assert df["u_fin"].abs().max() <= 10.0 and df["u_thruster"].abs().max() <= 3.0
    assert df["u_fin"].abs().max() == 10.0  # the 20 deg step saturates the fin
    assert json.loads((out / "design.json").read_text())["controller_kind"] == "mpc"
    for f in ("metrics.json", "roll.png"):
        assert (out / f).is_file()
    code, text = _run(["simulate", "--controller", "mpc", "--thruster", "pwpf", "--out",
                       str(tmp_path / "p")])
    assert code == 2 and text.startswith("gpcpid: error: --thruster") and not (
        tmp_path / "p").exists()


def test_joint_gpc_pid_runs_with_its_reference_model_on_a_custom_plant():
    """The joint GPC-PID of compare runs as gpcpid simulate runs it (its reference model) on a
    custom plant too, not only at the preset conditions; the independent pair sees the raw
    reference like the other baselines."""
    from gpcpid.compare.registry import build
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.plant import condition as make_condition

    plant = make_condition("middle").replace(A1=0.9, name="custom")
    b = build("gpc-pid-joint", plant)
    d = design_autopilot(plant, "both", p=30, m=6)
    assert d.reference_model is not None
    rm = b.sim_kwargs["reference_model"]  # the 2-DOF part: the model and its feedforward
    assert rm[0] == d.reference_model and rm[1].shares == d.feedforward.shares
    assert build("gpc-pid-independent", plant).sim_kwargs["reference_model"] is False
