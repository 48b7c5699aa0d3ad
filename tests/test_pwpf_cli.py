"""The on/off thruster through scenarios, campaigns, sweeps and the command line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gpcpid.campaign.run import CampaignSpec, run_chunk
from gpcpid.cli import main
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.pwpf import PwpfSettings
from gpcpid.plant import condition
from gpcpid.scenarios.schema import build_simulation, parse_scenario
from gpcpid.sim.simulate import simulate
from gpcpid.sweeps.pwpf import pareto_mask

Ts = 0.01
CTL = {"fin": DiscretePid(PidGains(2.0, 0.2, 1.5), Ts),
       "thruster": DiscretePid(PidGains(2.0, 0.2, 2.5), Ts)}


def _err(capsys, args):
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gpcpid: error: ") and "\n" not in err
    return err


def test_simulate_cli_on_off_valve(tmp_path, capsys):
    out = tmp_path / "run"
    main(["simulate", "--thruster", "pwpf", "--km", "3.5", "--substeps", "5", "--duration",
          "20", "--out", str(out)])
    assert "firings=" in capsys.readouterr().out
    df = pd.read_csv(out / "trace.csv")
    assert set(np.unique(df["u_thruster"])) <= {-3.0, 0.0, 3.0}
    cols = list(df.columns)
    assert cols.index("u_thruster_command") == cols.index("act_thruster") + 1
    assert df["u_thruster_command"].abs().max() <= 3.0
    info = json.loads((out / "metrics.json").read_text())
    th = info["run"]["thruster"]
    assert th["model"] == "pwpf" and th["km"] == 3.5 and th["substeps"] == 5
    assert th["dt"] == pytest.approx(0.002) and th["dead_zone"] == pytest.approx(0.45 / 3.5)
    m = info["metrics"]
    assert m["thruster_firings"] >= 1 and m["thruster_on_time_s"] > 0
    assert m["propellant_thruster"] == pytest.approx(3.0 * m["thruster_on_time_s"])


def test_continuous_valve_metrics_are_null_in_json(tmp_path):
    out = tmp_path / "run"
    main(["simulate", "--duration", "15", "--out", str(out)])
    info = json.loads((out / "metrics.json").read_text())
    assert info["run"]["thruster"] == {"model": "continuous"}
    for k in ("thruster_firings", "thruster_on_time_s", "thruster_min_pulse_s"):
        assert info["metrics"][k] is None
    assert info["metrics"]["limit_cycle_deg"] is not None
    assert "u_thruster_command" not in pd.read_csv(out / "trace.csv").columns


# explicit gains: the thruster section's keyword arguments without a design search (~5 s each)
GAINS = {"controller": {"gains": {"fin": {"kp": 2.0, "ki": 0.2, "kd": 1.5},
                                  "thruster": {"kp": 2.0, "ki": 0.2, "kd": 2.5}}}}
GAINS_TOML = ("[controller.gains.fin]\nkp = 2.0\nki = 0.2\nkd = 1.5\n"
              "[controller.gains.thruster]\nkp = 2.0\nki = 0.2\nkd = 2.5\n")


def test_scenario_thruster_section():
    sc = parse_scenario({"thruster": {"model": "pwpf", "tm": 0.4, "min_on": 0.02}, **GAINS})
    kw = build_simulation(sc)["kwargs"]
    assert kw["thruster"] == "pwpf" and kw["pwpf"] == PwpfSettings(tm=0.4, min_on=0.02)
    assert "thruster" not in build_simulation(parse_scenario(GAINS))["kwargs"]
    over = sc.with_overrides(**{"thruster.km": 6.0})
    assert build_simulation(over)["kwargs"]["pwpf"].km == 6.0


@pytest.mark.parametrize(("args", "needle"), [
    (["--km", "3"], "--km: modulator settings need"),
    (["--thruster", "pwpf", "--u-off", "0.6"], "--u-off: must be < u_on"),
    (["--thruster", "pwpf", "--substeps", "0"], "--substeps"),
    (["--thruster", "valve"], "--thruster: must be"),
])
def test_simulate_bad_thruster_flags(tmp_path, capsys, args, needle):
    out = tmp_path / "never"
    err = _err(capsys, ["simulate", *args, "--duration", "5", "--out", str(out)])
    assert needle in err
    assert not out.exists()


def test_scenario_bad_thruster_section(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('[thruster]\nmodel = "continuous"\nkm = 3.0\n' + GAINS_TOML)
    assert "thruster.km" in _err(capsys, ["simulate", str(p), "--out", str(tmp_path / "o")])
    p.write_text('[thruster]\nmodel = "pwpf"\nu_on = 5.0\n' + GAINS_TOML)
    assert "thruster.u_on" in _err(capsys, ["simulate", str(p), "--out", str(tmp_path / "o")])


def test_campaign_definition_and_rows():
    spec = CampaignSpec(plant=condition("high"), controllers=CTL, runs=6, duration=15.0,
                        thruster="pwpf", pwpf=PwpfSettings(km=3.0))
    d = spec.to_definition()
    assert d["thruster"] == "pwpf" and d["pwpf"]["km"] == 3.0
    back = CampaignSpec.from_definition(json.loads(json.dumps(d)))
    assert back.pwpf == spec.pwpf and back.thruster == "pwpf"
    df = run_chunk(d, 2, 5)
    for _, row in df.iterrows():  # a row is the single run of its plant
        pl = spec.plant.replace(A1=float(row.A1), A2=float(row.A2))
        m = simulate(pl, CTL, duration=15.0, record=False, thruster="pwpf",
                     pwpf=PwpfSettings(km=3.0)).metrics.run(0)
        for k in ("iae", "thruster_firings", "thruster_on_time_s", "limit_cycle_deg"):
            assert m[k] == row[k], k
    cont = CampaignSpec(plant=condition("high"), controllers=CTL, runs=2, duration=5.0)
    assert "thruster" not in cont.to_definition() and "pwpf" not in cont.to_definition()
    assert run_chunk(cont, 0, 2)["thruster_firings"].isna().all()


def test_campaign_cli(tmp_path, capsys):
    out = tmp_path / "camp"
    main(["campaign", "--runs", "3", "--duration", "10", "--thruster", "pwpf", "--tm", "0.5",
          "--quiet", "--out", str(out)])
    df = pd.read_parquet(out / "runs.parquet")
    assert len(df) == 3 and (df["thruster_firings"] >= 1).all()
    summ = json.loads((out / "summary.json").read_text())
    assert summ["definition"]["pwpf"]["tm"] == 0.5
    assert summ["metrics"]["thruster_firings"]["n"] == 3
    capsys.readouterr()
    assert "--min-on" in _err(capsys, ["campaign", "--runs", "2", "--min-on", "0.1",
                                       "--out", str(tmp_path / "c2")])


def test_pareto_mask_hand_example():
    v = np.array([[1.0, 5.0, 2.0],   # front
                  [2.0, 4.0, 2.0],   # front
                  [2.0, 5.0, 2.0],   # dominated by row 0 and row 1
                  [1.0, 5.0, 2.0],   # equal to row 0: not dominated
                  [np.nan, 0.0, 0.0],  # excluded
                  [0.5, 9.0, 9.0]])  # front (best first objective)
    assert list(pareto_mask(v)) == [True, True, False, True, False, True]


def test_pwpf_sweep_cli(tmp_path, capsys):
    out = tmp_path / "sw"
    main(["sweep", "--pwpf", "--km", "3:5:2", "--tm", "0.5", "--u-on", "0.45", "--u-off",
          "0.1:0.5:2", "--duration", "30", "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["pwpf_sweep.csv", "pwpf_sweep.json",
                                                     "pwpf_tradeoff.png"]
    df = pd.read_csv(out / "pwpf_sweep.csv")
    assert len(df) == 4
    assert list(df["valid"]) == [True, False, True, False]  # u_off 0.5 >= u_on 0.45
    ok = df[df["valid"]]
    assert (ok["thruster_firings"] >= 1).all() and df.loc[~df["valid"], "iae"].isna().all()
    # each valid row equals the single run with its settings
    from gpcpid.gpc.autopilot import design_autopilot

    pl = condition("high")
    d = design_autopilot(pl, "both")
    r = ok.iloc[1]
    m = simulate(pl, d, duration=30.0, record=False, thruster="pwpf",
                 pwpf=PwpfSettings(km=r.km, tm=r.tm, u_on=r.u_on, u_off=r.u_off)).metrics.run(0)
    assert m["iae"] == pytest.approx(r.iae, rel=1e-12)
    assert m["thruster_firings"] == r.thruster_firings
    summ = json.loads((out / "pwpf_sweep.json").read_text())
    assert summ["valid"] == 2 and len(summ["pareto"]) == int(df["pareto"].sum()) >= 1
    assert summ["continuous_valve"]["thruster_firings"] is None  # NaN: no valve
    capsys.readouterr()
    assert "--a1" in _err(capsys, ["sweep", "--pwpf", "--a1", "0.1:1:2", "--out",
                                   str(tmp_path / "x")])
    assert "--condition" in _err(capsys, ["sweep", "--condition", "low", "--out",
                                          str(tmp_path / "y")])
    assert "--km" in _err(capsys, ["sweep", "--pwpf", "--km", "7:2:3", "--out",
                                   str(tmp_path / "z")])
    assert not (tmp_path / "x").exists() and not (tmp_path / "z").exists()


def test_envelope_sweep_with_the_modulator(tmp_path):
    from gpcpid.sweeps.envelope import SweepConfig, parse_axis, run_sweep

    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "0.02:0.02:1"),
                      y=parse_axis("A2", "0.1:0.1:1"), duration=20.0, thruster="pwpf",
                      pwpf=PwpfSettings(km=4.0))
    df = run_sweep(tmp_path / "env", cfg, plot=False)
    assert df["both_thruster_firings"].iloc[0] >= 1
    assert {"both_limit_cycle_deg", "both_propellant_thruster", "fin_thruster_on_time_s"} <= set(
        df.columns)
    assert cfg.to_dict()["pwpf"]["km"] == 4.0


def test_pwpf_sweep_follows_the_output_rule(tmp_path, capsys):
    """``sweep --pwpf`` checks --out like every command (nothing is computed or touched when
    the directory holds another command's files) and swaps its result in as a whole."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    err = _err(capsys, ["sweep", "--pwpf", "--km", "3", "--tm", "0.5", "--u-on", "0.45",
                        "--u-off", "0.1", "--duration", "5", "--out", str(out)])
    assert "not a previous `gpcpid sweep` output (notes.txt)" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # no lock or staging left
    (out / "notes.txt").unlink()
    (out / "pwpf_tradeoff.png").write_text("previous result")
    main(["sweep", "--pwpf", "--km", "3", "--tm", "0.5", "--u-on", "0.45", "--u-off", "0.1",
          "--duration", "5", "--no-plot", "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["pwpf_sweep.csv", "pwpf_sweep.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]
