"""Flight code of a flight: ``gpcpid export --schedule --verify`` replays a ``gpcpid fly``
trace (issue 20, deliverable 7): the generated C, fed the trace's measurement, scheduling
variables and set-point path outputs (``reference_seen``, ``ff_fin``, ``ff_thruster``), gives
the trace's own commands -- those of the time-varying flight kernel, an independent
implementation (numba, fused multiply-adds) -- to 1e-12 of each command's range, gain changes
included, with the raw reference and with the default 2-DOF feedforward."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gpcpid.cli import main
from gpcpid.control.schedule import read_schedule
from gpcpid.export.c import schedule_export, write_export
from gpcpid.export.harness import STRICT_CFLAGS
from gpcpid.export.replay import compare_commands

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "examples" / "paper_vehicle.toml"
TRAJECTORY = ROOT / "examples" / "paper_flight.csv"
TOL = 1e-12

# schedule.csv of `gpcpid sweep --vehicle examples/paper_vehicle.toml --trajectory
# examples/paper_flight.csv --grid-size 2:1 --duration 10 --workers 1` (2 grid points: the
# trajectory's lowest and highest qbar; the gains and the measurement filter's Tf differ
# between them), stored here because the sweep takes minutes
SCHEDULE_CSV = (
    "ix,iy,qbar,speed,A1,A2,KA3,both_stable,fin_stable,both_fin_kp,both_fin_ki,both_fin_kd,"
    "both_fin_tf,both_fin_b,both_fin_post,both_fin_overflow,both_fin_derivative_on,both_fin"
    "_anti_windup,both_fin_filter_tf,both_fin_u_limit,both_fin_rate_limit,both_thruster_kp,"
    "both_thruster_ki,both_thruster_kd,both_thruster_tf,both_thruster_b,both_thruster_post,"
    "both_thruster_overflow,both_thruster_derivative_on,both_thruster_anti_windup,both_thru"
    "ster_filter_tf,both_thruster_u_limit,both_thruster_rate_limit,fin_fin_kp,fin_fin_ki,fi"
    "n_fin_kd,fin_fin_tf,fin_fin_b,fin_fin_post,fin_fin_overflow,fin_fin_derivative_on,fin_"
    "fin_anti_windup,fin_fin_filter_tf,fin_fin_u_limit,fin_fin_rate_limit,both_weights,fin_"
    "weights,both_meets_spec,fin_meets_spec,both_spec_reason,fin_spec_reason\n"
    "0,0,59.25137951159671,300.0,0.009258028048686986,0.05778552507055461,0.35,True,True,0."
    "22455899234343235,6.295866525194239,0.722669817114114,0.01,1.0,0.0,0.02645150871279388"
    "5,error,conditional,0.4216965034285822,10.0,inf,0.7640512883539259,0.0,2.4588496726771"
    "742,0.01,1.0,0.0,0.0,error,conditional,0.4216965034285822,3.0,inf,5.3690399972342675,1"
    ".0056338418694455,38.24839604486691,0.01,1.0,0.0,0.0,error,conditional,1.1823713729959"
    "25,10.0,inf,auto,auto,True,True,,\n"
    "1,0,165318.18673742292,300.0,25.83096667772233,3.6292508182199876,0.35,True,True,0.632"
    "1382833617832,2.531949007443583,0.25656695715375966,0.01,1.0,0.0,73.8027619363276,erro"
    "r,conditional,0.029032913822564482,10.0,inf,0.0007708714959968541,0.0,0.00031287482389"
    "561047,0.01,1.0,0.0,0.0,error,conditional,0.029032913822564482,3.0,inf,0.6361482724927"
    "079,2.548065703761551,0.258164361119631,0.01,1.0,0.0,0.0,error,conditional,0.029262309"
    "117846486,10.0,inf,auto,auto,True,True,,\n"
)


def _cli(capsys, *args):
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = e.code or 0
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.fixture(scope="module")
def schedule_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("sw")
    (d / "schedule.csv").write_text(SCHEDULE_CSV)
    (d / "sweep.json").write_text('{"definition": {"Ts": 0.01}}')
    return d / "schedule.csv"


@pytest.fixture(scope="module")
def traces(schedule_path, tmp_path_factory):
    """Short flights (20 s, a 20 deg command at 2 s) with the raw reference and with the
    default set-point path (reference model + model-following feedforward), along the
    paper's ascent flown 4 times faster (--time-scale 4: its first 80 s in 20 s, qbar 59 to
    61000 Pa), so that the gains move far across the schedule's cell."""
    d = tmp_path_factory.mktemp("fly")
    out = {}
    for name, extra in (("raw", ["--setpoint", "raw"]), ("feedforward", [])):
        code = 0
        try:
            main(["fly", "--vehicle", str(VEHICLE), "--trajectory", str(TRAJECTORY),
                  "--schedule", str(schedule_path), "--reference", "steps:2=20",
                  "--duration", "20", "--time-scale", "4", "--no-analysis", *extra,
                  "--out", str(d / name)])
        except SystemExit as e:
            code = e.code or 0
        assert code == 0
        out[name] = d / name / "trace.csv"
    return out


@pytest.mark.parametrize("setpoint", ["raw", "feedforward"])
def test_export_schedule_verify_replays_the_fly_trace(capsys, tmp_path, schedule_path, traces,
                                                      setpoint):
    tr_path = traces[setpoint]
    tr = pd.read_csv(tr_path)
    # the gains change along the flight (the schedule is not one controller) ...
    assert tr["kp_fin"].iloc[-1] - tr["kp_fin"].iloc[0] > 0.1
    assert np.all(np.diff(tr["kp_fin"]) >= 0) and np.sum(np.diff(tr["kp_fin"]) > 0) > 1000
    assert tr["filter_tf"].nunique() > 100
    if setpoint == "raw":
        assert np.array_equal(tr["reference_seen"], tr["reference"])
        assert not tr["ff_fin"].any() and not tr["ff_thruster"].any()
    else:  # ... and the 2-DOF path gives the PIDs another reference and a feedforward
        assert np.max(np.abs(tr["reference_seen"] - tr["reference"])) > 1.0
        assert np.max(np.abs(tr["ff_fin"])) > 0.1 and np.max(np.abs(tr["ff_thruster"])) > 0.01
    code, out, err = _cli(capsys, "export", "--schedule", schedule_path, "--verify", tr_path,
                          "--out", tmp_path / "c")
    assert code == 0, err
    assert "verify: C vs simulator trace" in out and "verify: PASS" in out
    # the C commands themselves, compiled here and compared with the trace's own commands
    exe = tmp_path / "replay"
    srcs = sorted(str(p) for p in (tmp_path / "c").glob("*.c"))
    p = subprocess.run(["cc", *STRICT_CFLAGS, *srcs, "-lm", "-o", str(exe)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run([str(exe), str(tr_path), str(tmp_path / "u.csv")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    c = pd.read_csv(tmp_path / "u.csv")
    assert len(c) == len(tr) == 2001
    for ch in ("fin", "thruster"):
        d = compare_commands(c[f"u_{ch}"].to_numpy(), tr[f"u_{ch}"].to_numpy())
        assert d["nonfinite_mismatch"] == 0 and d["max_rel_range"] <= TOL, (ch, d)
        assert np.ptp(tr[f"u_{ch}"]) > 0.1  # the commands move


def test_verify_fails_without_the_feedforward(capsys, tmp_path, schedule_path, traces):
    """The comparison with the trace's commands can fail: the feedforward flight's trace
    without its feedforward columns is refused (exit 1, one line)."""
    tr = pd.read_csv(traces["feedforward"])
    bad = tmp_path / "noff.csv"
    tr.drop(columns=["ff_fin", "ff_thruster"]).to_csv(bad, index=False, float_format="%.17g")
    code, out, err = _cli(capsys, "export", "--schedule", schedule_path, "--verify", bad,
                          "--out", tmp_path / "c")
    assert code == 1 and "verify: PASS" not in out
    assert err.strip().count("\n") == 0 and err.startswith("gpcpid: error: verify:")


def test_step_ff_with_zero_feedforward_is_step(tmp_path, schedule_path):
    """gpcpid_step is gpcpid_step_ff with zero feedforward (the contract of before): a
    replay with all-zero ff columns gives the same commands bit for bit."""
    ex = schedule_export(read_schedule(schedule_path))
    d = write_export(ex, tmp_path / "c")
    exe = tmp_path / "replay"
    srcs = sorted(str(p) for p in d.glob("*.c"))
    assert subprocess.run(["cc", *STRICT_CFLAGS, *srcs, "-lm", "-o", str(exe)]).returncode == 0
    n = 3000
    t = np.arange(n) * 0.01
    base = pd.DataFrame({"t": t, "reference": np.where(t > 0.1, 20.0, 0.0), "roll": 0.0,
                         "roll_measured": 18 * np.sin(0.4 * t),
                         "qbar": np.geomspace(30.0, 3e5, n), "speed": 300.0})
    base.to_csv(tmp_path / "a.csv", index=False, float_format="%.17g")
    base.assign(ff_fin=0.0, ff_thruster=0.0).to_csv(tmp_path / "b.csv", index=False,
                                                    float_format="%.17g")
    for name in ("a", "b"):
        subprocess.run([str(exe), str(tmp_path / f"{name}.csv"), str(tmp_path / f"{name}.out")],
                       check=True)
    a, b = pd.read_csv(tmp_path / "a.out"), pd.read_csv(tmp_path / "b.out")
    assert a.equals(b) and np.ptp(a["u_fin"]) > 1.0
