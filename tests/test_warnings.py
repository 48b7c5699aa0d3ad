"""A setting that cannot act says so: ``gpcpid: warning: <field>: <why>`` on stderr, and a
metric that cannot be computed is ``null`` with its reason (issue 21, item 2)."""

from __future__ import annotations

import json
import math

import numpy as np
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.plant import condition
from gpcpid.sim.metrics import (
    STEADY_WINDOW_METRICS,
    MetricOptions,
    metrics_from_trace,
    unavailable_metrics,
)
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
CTL = {"fin": DiscretePid(PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01), Ts),
       "thruster": DiscretePid(PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01), Ts)}


def _run(args):
    r = CliRunner().invoke(main, args)
    return r.exit_code, r.stdout, r.stderr


def _warnings(err):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith("gpcpid: warning: ") for ln in lines), err
    return lines


def test_a_disturbance_after_the_end_and_a_window_longer_than_the_run_warn(tmp_path):
    out = tmp_path / "run"
    code, _, err = _run(["simulate", "--condition", "high", "--duration", "10",
                            "--disturbance", "--out", str(out)])
    assert code == 0, err
    lines = _warnings(err)
    assert any(ln.startswith("gpcpid: warning: --disturbance: ") and "100 s" in ln
               and "10 s" in ln for ln in lines), lines
    assert any(ln.startswith("gpcpid: warning: metrics.steady_window: ")
               and "limit_cycle_deg" in ln for ln in lines), lines
    assert any(ln.startswith("gpcpid: warning: metrics.variance_window: ") for ln in lines)
    assert len(lines) == 3
    info = json.loads((out / "metrics.json").read_text())
    for name in (*STEADY_WINDOW_METRICS, "error_variance"):
        assert info["metrics"][name] is None and info["unavailable"][name], name
    assert info["metrics"]["iae"] > 0  # the rest is computed


def test_a_run_long_enough_warns_nothing(tmp_path):
    code, _, err = _run(["simulate", "--condition", "high", "--duration", "25",
                            "--out", str(tmp_path / "r")])
    assert code == 0 and err.strip() == "", err
    info = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert info["unavailable"] == {}
    assert math.isfinite(info["metrics"]["limit_cycle_deg"])
    assert math.isfinite(info["metrics"]["error_variance"])


def test_the_mpc_path_warns_too(tmp_path):
    code, _, err = _run(["simulate", "--controller", "mpc", "--condition", "low",
                            "--duration", "5", "--disturbance", "--out", str(tmp_path / "m")])
    assert code == 0, err
    lines = _warnings(err)
    assert any(ln.startswith("gpcpid: warning: --disturbance: ") for ln in lines)
    info = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert info["metrics"]["limit_cycle_deg"] is None
    assert "limit_cycle_deg" in info["unavailable"]


def test_window_metrics_are_nan_not_numbers_from_the_transient():
    """The kernel and the reference implementation agree: a 10-s window over a 10-s run (or
    longer) gives NaN; one sample less than the run gives the numbers of that window."""
    opts = MetricOptions()
    res = simulate(condition("high"), CTL, duration=10.0, metric_options=opts)
    m = res.metrics.run(0)
    for name in STEADY_WINDOW_METRICS:
        assert math.isnan(m[name]), name
    assert set(unavailable_metrics(opts, res.t.size, Ts)) == {*STEADY_WINDOW_METRICS,
                                                              "error_variance"}
    ref = metrics_from_trace(res.t, res.signal("reference")[0], res.signal("roll")[0],
                             res.signal("u_fin")[0], res.signal("u_thruster")[0],
                             options=opts)
    for name in STEADY_WINDOW_METRICS:
        assert math.isnan(ref[name]), name
    short = MetricOptions(steady_window=2.0, variance_window=(5.0, None))
    res2 = simulate(condition("high"), CTL, duration=10.0, metric_options=short)
    roll = res2.signal("roll")[0]
    k0 = round(8.0 / Ts)
    assert res2.metrics.run(0)["limit_cycle_deg"] == 0.5 * (roll[k0:].max() - roll[k0:].min())
    assert unavailable_metrics(short, res2.t.size, Ts) == {}


def test_disturbances_inactive():
    d = Disturbances.paper()
    assert set(d.inactive(50.0)) == {"disturbance.fin_start", "disturbance.thruster_start"}
    assert d.inactive(100.0) == {} and Disturbances().inactive(1.0) == {}
    assert np.all(d.sample(np.arange(0.0, 50.0, 0.5)) == 0.0)
