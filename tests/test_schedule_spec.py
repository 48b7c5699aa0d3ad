"""Issue 20, deliverable 6: the sweep's schedule is the library's default design, honest about
the points that miss the specification, with a scheduled measurement filter.

* a 2 x 2 aero grid spanning the paper's high- and low-altitude values: every point's gains
  are ``design_autopilot``'s (automatic weights, the default specification) at that point;
* a point that misses the specification is flagged in ``schedule.csv`` (``both_meets_spec``,
  ``both_spec_reason``), the CLI prints one warning line, ``gpcpid export --schedule`` refuses
  it (exit 2, nothing written) and accepts it with ``--allow-failing-points``;
* the scheduled filter's ``Tf`` and coefficients against a hand computation;
* the C of a schedule whose ``Tf`` differs between nodes replays the Python reference to 1e-12
  (compiled strictly with the system ``cc``, as tests/test_export_c.py does).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.control.measurement_filter import mfilter_rest
from gpcpid.control.schedule import read_schedule
from gpcpid.errors import InputError
from gpcpid.export.c import compile_replay, run_replay, schedule_export, write_export
from gpcpid.export.replay import compare_commands, read_trace
from gpcpid.flight import along as along_mod
from gpcpid.flight import fly as flight_fly
from gpcpid.flight import write as flight_write
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import RollPlant
from gpcpid.sim.simulate import resolve_controllers
from gpcpid.sweeps import envelope
from gpcpid.sweeps.envelope import SweepConfig, parse_axis, run_sweep

TOL = 1e-12
CH = ("fin", "thruster")
needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")


def _fake_sim(plant, designs, cfg):
    m = {"iae": 1.0, "ise": 1.0, "overshoot": 0.0, "rise_time": 1.0, "settling_time": 1.0,
         "steady_state_error": 0.0, "energy_fin": 1.0, "energy_thruster": 1.0,
         "max_abs_fin": 1.0, "max_abs_thruster": 1.0, "saturated_fin": 0.0,
         "saturated_thruster": 0.0, "diverged": False}
    return [dict(m) for _ in designs]


# ---- the schedule of default designs ------------------------------------------------------


@pytest.fixture(scope="module")
def default_sweep(tmp_path_factory):
    """A 2 x 2 aero grid spanning the paper's high (A1 0.02, A2 0.1) and low (A1 20, A2 1)
    values, default designs (the simulations, which do not enter schedule.csv, are skipped)."""
    out = tmp_path_factory.mktemp("sweep") / "s"
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "0.02:20:2:log"),
                      y=parse_axis("A2", "0.1:1:2:log"), duration=10.0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(envelope, "_loop_margins", lambda d: envelope._nan_margins())
        df = run_sweep(out, cfg, plot=False, simulate=_fake_sim)
    return out, df


def test_points_are_the_default_design(default_sweep):
    out, _ = default_sweep
    sched = pd.read_csv(out / "schedule.csv")
    assert {"both_meets_spec", "fin_meets_spec", "both_spec_reason", "both_weights",
            "both_fin_derivative_on", "both_fin_anti_windup", "both_fin_filter_tf"} <= set(sched)
    for _, row in sched.iterrows():
        plant = RollPlant(A1=float(row["A1"]), A2=float(row["A2"]), KA3=0.35, name="custom")
        assert row["both_weights"] == "auto"
        d = design_autopilot(plant, "both")  # the library's default design, defaults only
        assert bool(row["both_meets_spec"]) == d.check.all_met
        pids = resolve_controllers(d)
        for ch in CH:
            g = d.channels[ch].gains
            for k in ("kp", "ki", "kd", "tf"):
                assert row[f"both_{ch}_{k}"] == getattr(g, k), (ch, k)
            assert row[f"both_{ch}_b"] == pids[ch].setpoint_weight
            assert row[f"both_{ch}_overflow"] == pids[ch].overflow
            assert row[f"both_{ch}_filter_tf"] == g.filter_tf
            assert row[f"both_{ch}_derivative_on"] == pids[ch].derivative_on == "error"
            assert row[f"both_{ch}_anti_windup"] == pids[ch].anti_windup == "conditional"
    # the designs' filters differ along the envelope: the schedule's filter is scheduled
    tfs = sched["both_fin_filter_tf"].to_numpy()
    assert tfs.max() / tfs.min() > 3
    sc = read_schedule(out / "schedule.csv")
    assert sc.filter_scheduled and sc.derivative_on == "error"
    assert sc.anti_windup == "conditional" and sc.spec_recorded and not sc.failing
    # at a node the schedule runs that node's design (filter included)
    at = sc.controllers_at(sc.x[1], sc.y[0])
    d = design_autopilot(RollPlant(A1=float(sc.x[1]), A2=float(sc.y[0]), KA3=0.35), "both")
    for ch in CH:
        assert at[ch].gains == d.channels[ch].gains
    import json

    js = json.loads((out / "sweep.json").read_text())
    assert js["weights"] == "auto" and js["definition"]["weights"] == "auto"
    assert js["spec_misses"]["both"] == int((~sched["both_meets_spec"]).sum())


# ---- a point that misses the specification --------------------------------------------------

ARGS = ["sweep", "--a1", "0.5:2:2:log", "--a2", "0.5:0.5:1", "--duration", "5", "--no-plot"]


def _auto_fails_above(limit):
    """The automatic design (and its relaxed retry) misses the specification at A1 > limit;
    the manual fallback is the real one."""
    real = envelope.design_point.__globals__["design_autopilot"]

    def design(plant, *a, **kw):
        if plant.A1 > limit and kw.get("weights") != "manual":
            raise InputError("margins", "the design misses the specification on the exact "
                             "loop (test): GM 1 dB")
        return real(plant, *a, **kw)
    return design


@pytest.fixture(scope="module")
def failing_sweep(tmp_path_factory):
    """gpcpid sweep (CLI, in process) where the point A1 = 2 misses the specification."""
    import gpcpid.sweeps.point_design as pd_mod

    out = tmp_path_factory.mktemp("fail") / "s"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pd_mod, "design_autopilot", _auto_fails_above(1.0))
        mp.setattr(envelope, "_loop_margins", lambda d: envelope._nan_margins())
        mp.setattr(envelope, "_simulate_default", _fake_sim)
        r = CliRunner().invoke(main, [*ARGS, "--out", str(out)])
    return out, r


def test_failing_point_flagged_and_warned(failing_sweep):
    out, r = failing_sweep
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("gpcpid: warning: sweep: 1 of 2 points miss the specification")
    sched = pd.read_csv(out / "schedule.csv")
    bad = sched[sched["A1"] == 2.0].iloc[0]
    good = sched[sched["A1"] == 0.5].iloc[0]
    assert not bad["both_meets_spec"] and good["both_meets_spec"]
    assert bad["both_weights"] == "manual-fallback" and good["both_weights"] == "auto"
    assert isinstance(bad["both_spec_reason"], str) and bad["both_spec_reason"]
    assert not isinstance(good["both_spec_reason"], str) or good["both_spec_reason"] == ""
    # the fallback runs the automatic design's structure (one controller structure)
    assert bad["both_fin_derivative_on"] == good["both_fin_derivative_on"] == "error"
    assert bad["both_fin_anti_windup"] == "conditional"
    assert bad["both_fin_overflow"] > 0 and good["both_fin_overflow"] > 0
    assert bad["both_fin_filter_tf"] == 0.0 < good["both_fin_filter_tf"]
    # the fallback is the paper's manual weights in the joint, fin-integral structure
    plant = RollPlant(A1=2.0, A2=0.5, KA3=0.35, name="custom")
    d = design_autopilot(plant, "both", weights="manual", allocation="joint", integral="fin",
                         derivative_on="error")
    assert bad["both_fin_kp"] == d.channels["fin"].gains.kp


def test_export_refuses_failing_points_unless_allowed(failing_sweep, tmp_path):
    src, _ = failing_sweep
    out = tmp_path / "c"
    r = CliRunner().invoke(main, ["export", "--schedule", str(src / "schedule.csv"),
                                  "--out", str(out)])
    assert r.exit_code == 2, r.output
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("gpcpid: error: schedule.both_meets_spec: "), err
    assert "1 of 2 grid points" in err[0] and "--allow-failing-points" in err[0]
    assert not out.exists()
    r = CliRunner().invoke(main, ["export", "--schedule", str(src / "schedule.csv"),
                                  "--out", str(out), "--allow-failing-points"])
    assert r.exit_code == 0, r.output
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and warn[0].startswith("gpcpid: warning: --schedule: 1 of 2 "), warn
    hdr = (out / "gpcpid_autopilot.h").read_text()
    assert "MISSED at 1 grid point" in hdr and "A1=2, A2=0.5" in hdr
    # the flag belongs to --schedule
    r = CliRunner().invoke(main, ["export", "--condition", "high", "--out", str(tmp_path / "d"),
                                  "--allow-failing-points"])
    assert r.exit_code == 2 and "--allow-failing-points" in r.stderr


def test_a_real_miss_manual_weights(tmp_path):
    """No mock: the paper's manual weights with the sensor-noise and overshoot constraints
    dropped (--sensor-noise 0 --overshoot none) meet the MIL margins at A2 = 1 but not at
    A2 = 0.5 (PM 43.5 deg < 45 at the sensor; the exact check's verdict, cross-checked here
    with python-control's margins of the loop broken at the sensor)."""
    import control

    out = tmp_path / "m"
    r = CliRunner().invoke(main, ["sweep", "--weights", "manual", "--sensor-noise", "0",
                                  "--overshoot", "none", "--a1", "20:20:1", "--a2", "0.5:1:2",
                                  "--duration", "5", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "manual weights" in r.stdout and (out / "heatmaps.png").stat().st_size > 0
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and warn[0].startswith(
        "gpcpid: warning: sweep: 1 of 2 points miss the specification"), warn
    sched = pd.read_csv(out / "schedule.csv")
    assert list(sched["both_weights"]) == ["manual", "manual"]
    bad = sched[sched["A2"] == 0.5].iloc[0]
    assert not bad["both_meets_spec"] and bad["both_spec_reason"].startswith("margins: ")
    assert sched[sched["A2"] == 1.0].iloc[0]["both_meets_spec"]
    # python-control: the phase margin of the loop broken at the sensor (ZOH plant, its
    # one-sample delay, the controllers' Cy), below 45 deg
    d = design_autopilot(RollPlant(A1=20.0, A2=0.5, KA3=0.35, name="custom"), "both",
                         weights="manual")
    w = np.geomspace(1e-2, 0.999 * np.pi / d.Ts, 200000)
    z = np.exp(1j * w * d.Ts)
    L = 0
    for ch, cd in d.channels.items():
        _, (ny, dy) = cd.controller_coefficients()
        G, delay = d.plant.channel(ch)
        assert delay == d.Ts
        L = L + control.tf(ny, dy, d.Ts)(z) * control.sample_system(G, d.Ts, "zoh")(z) / z
    mag = np.abs(L)
    k = np.flatnonzero((mag[:-1] - 1) * (mag[1:] - 1) < 0)
    pm = min(180 + np.degrees(np.angle(L[i])) for i in k)
    assert 40.0 < pm < 45.0, pm
    r = CliRunner().invoke(main, ["export", "--schedule", str(out / "schedule.csv"),
                                  "--out", str(tmp_path / "c")])
    assert r.exit_code == 2 and "schedule.both_meets_spec" in r.stderr
    assert not (tmp_path / "c").exists()


# ---- the scheduled measurement filter -------------------------------------------------------


def _schedule_csv(folder, tf_table, pair=True):
    """A hand-made schedule.csv (3 x 2 physical grid) whose filter Tf differs per node."""
    gx = np.array([100.0, 1000.0, 100000.0])
    gy = np.array([300.0, 900.0])
    rows = []
    for iy, v in enumerate(gy):
        for ix, q in enumerate(gx):
            s = (q / 1000.0) ** -0.5 * (1 + v / 1000)
            rows.append({"ix": ix, "iy": iy, "qbar": q, "speed": v, "A1": 2e-4 * q,
                         "A2": 0.003125 * q / v, "KA3": 0.35, "both_stable": True,
                         "fin_stable": True, "both_fin_kp": 3 * s, "both_fin_ki": 1.5 * s,
                         "both_fin_kd": 0.5 * s, "both_fin_tf": 0.01, "both_fin_b": 1.0,
                         "both_fin_post": 0.0, "both_fin_overflow": 0.2 * s if pair else 0.0,
                         "both_thruster_kp": 0.5, "both_thruster_ki": 0.0 if pair else 0.05,
                         "both_thruster_kd": 0.1 * s, "both_thruster_tf": 0.01,
                         "both_thruster_b": 1.0, "both_thruster_post": 0.0,
                         "both_thruster_overflow": 0.0,
                         "both_fin_filter_tf": tf_table[iy][ix],
                         "both_thruster_filter_tf": tf_table[iy][ix],
                         "both_fin_derivative_on": "error", "both_thruster_derivative_on": "error",
                         "both_fin_anti_windup": "conditional",
                         "both_thruster_anti_windup": "conditional",
                         "both_meets_spec": True, "both_spec_reason": "",
                         "fin_fin_kp": 3 * s, "fin_fin_ki": 1.5 * s, "fin_fin_kd": 0.5 * s,
                         "fin_fin_tf": 0.01})
    p = folder / "schedule.csv"
    pd.DataFrame(rows).to_csv(p, index=False, float_format="%.17g")
    return p


TF = [[0.41, 0.2, 0.03], [0.3, 0.0, 0.05]]  # a node without a filter (a fallback point) too


def test_scheduled_filter_against_hand_computation(tmp_path):
    sc = read_schedule(_schedule_csv(tmp_path, TF), Ts=0.01)
    assert sc.filter_scheduled and sc.filter_tf_table.tolist() == TF
    # at nodes: the node's Tf exactly
    assert sc.filter_tf_at(1000.0, 900.0) == 0.0 and sc.filter_tf_at(100.0, 300.0) == 0.41
    # inside the cell qbar 1000..100000, speed 300..900; clamped outside
    qx, vy = 25750.0, 450.0
    tx, ty = (qx - 1000.0) / 99000.0, (vy - 300.0) / 600.0
    want = (1 - ty) * ((1 - tx) * 0.2 + tx * 0.03) + ty * ((1 - tx) * 0.0 + tx * 0.05)
    assert sc.filter_tf_at(qx, vy) == pytest.approx(want, rel=1e-15)
    assert sc.filter_tf_at(1e7, 10.0) == 0.03 and sc.filter_tf_at(0.0, 1e4) == 0.3
    assert sc.controllers_at(qx, vy)["fin"].gains.filter_tf == sc.filter_tf_at(qx, vy)
    # the coefficients from the interpolated Tf: Tustin of 1/(1 + s Tf + (s Tf)^2/2) by hand
    from gpcpid.control.measurement_filter import measurement_filter_coefficients

    tf, Ts = sc.filter_tf_at(qx, vy), 0.01
    c = 2 * tf / Ts
    den = 1 + c + c * c / 2
    hand = [1 / den, 2 / den, 1 / den, (2 - c * c) / den, (1 - c + c * c / 2) / den]
    assert measurement_filter_coefficients(tf, Ts) == pytest.approx(hand, rel=1e-13)
    # the filter's DC gain is 1 for every Tf (sum b = 1 + a1 + a2)
    assert sum(hand[:3]) == pytest.approx(1 + hand[3] + hand[4], rel=1e-13)
    # channels that disagree at a node: refused (one sensor, one filter)
    df = pd.read_csv(tmp_path / "schedule.csv")
    df.loc[4, "both_thruster_filter_tf"] = 0.1
    df.to_csv(tmp_path / "schedule.csv", index=False, float_format="%.17g")
    with pytest.raises(InputError) as e:
        read_schedule(tmp_path / "schedule.csv", Ts=0.01)
    assert "filter_tf" in e.value.field and "iy=1, ix=1" in str(e.value)


def _sched_trace(path, xs, ys, n=3000, y_start=2.0):
    """Scheduling variables swept across and beyond the grid (NaN stretches held), reference
    steps, a noisy measurement that does not start at 0 (the filter's start matters)."""
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(11)
    sx = np.geomspace(xs[0] / 3, xs[-1] * 3, n)
    sy = ys[0] + (ys[-1] - ys[0]) * (0.5 + 0.7 * np.sin(2 * np.pi * t / 9.0))
    sx[700:800] = np.nan
    sy[1500:1600] = np.nan
    df = pd.DataFrame({"t": t, "reference": np.where(t > 0.1, 20.0, 0.0) - 30 * (t > 17),
                       "roll": y_start,
                       "roll_measured": y_start + 15 * np.sin(0.5 * t) + rng.normal(0, 0.3, n),
                       "qbar": sx, "speed": sy})
    df.to_csv(path, index=False, float_format="%.17g")
    return path


@needs_cc
@pytest.mark.parametrize("pair", [True, False])
def test_scheduled_filter_c_replays_python(tmp_path, pair):
    sc = read_schedule(_schedule_csv(tmp_path, TF, pair=pair), Ts=0.01)
    ex = schedule_export(sc)
    src = ex.files["gpcpid_autopilot.c"]
    assert "sched_filter_coefficients(sched_filter_tf(sx, sy), c)" in src
    assert "#define GPCPID_FILTER_SCHEDULED 1" in ex.files["gpcpid_autopilot.h"]
    d = write_export(ex, tmp_path / "src")
    exe = compile_replay(d, tmp_path / "replay")
    st = subprocess.run([str(exe), "--selftest"], capture_output=True, text=True)
    assert st.returncode == 0, st.stdout + st.stderr
    tr_path = _sched_trace(tmp_path / "tr.csv", sc.x, sc.y)
    c = run_replay(exe, tr_path, tmp_path / "o.csv")
    tr = read_trace(tr_path, ("qbar", "speed"))
    ref = ex.reference(tr)
    for i, ch in enumerate(CH):
        k = compare_commands(c[f"u_{ch}"], ref[i])
        assert k["nonfinite_mismatch"] == 0 and k["max_rel_range"] <= TOL, (ch, k)
    # an independent reference of the filter: its per-sample coefficients by hand, states
    # carried over, started at rest at y0 with the first sample's coefficients
    y, lx, ly = tr["roll_measured"], float(sc.x[0]), float(sc.y[0])
    yf = np.empty_like(y)
    y0 = float(tr["roll"][0])
    for k in range(y.size):
        lx = lx if math.isnan(tr["qbar"][k]) else float(tr["qbar"][k])
        ly = ly if math.isnan(tr["speed"][k]) else float(tr["speed"][k])
        tf = sc.filter_tf_at(lx, ly)
        if tf == 0:
            b0, b1, b2, a1, a2 = 1.0, 0.0, 0.0, 0.0, 0.0
        else:
            cc = 2 * tf / 0.01
            a0 = 1 + cc + cc * cc / 2
            b0, b1, b2, a1, a2 = 1 / a0, 2 / a0, 1 / a0, (2 - cc * cc) / a0, (1 - cc + cc * cc
                                                                              / 2) / a0
        if k == 0:
            w1, w2 = mfilter_rest(b1, b2, a1, a2, y0)
        yf[k] = b0 * y[k] + w1
        w1, w2 = b1 * y[k] - a1 * yf[k] + w2, b2 * y[k] - a2 * yf[k]
    assert sc.controllers_at(1000.0, 900.0)["fin"].gains.filter_tf == 0.0
    # the filter matters: a constant filter (the first node's) gives other commands
    import dataclasses

    tabs = {ch: {k: v for k, v in t.items() if k != "filter_tf"} for ch, t in sc.tables.items()}
    const = dataclasses.replace(sc, filter_tf_table=None, filter_tf=0.41, tables=tabs)
    assert not const.filter_scheduled
    other = schedule_export(const).reference(tr)
    assert compare_commands(other[0], ref[0])["max_rel_range"] > 1e-6
    # the filtered measurement the reference runs is the hand computation's: with a pure
    # proportional channel (kp = 1, b = 0, no integral, no derivative) the command is -yf
    (tmp_path / "p").mkdir()
    p = _schedule_csv(tmp_path / "p", TF, pair=False)
    df = pd.read_csv(p)
    for col, v in (("kp", 1.0), ("ki", 0.0), ("kd", 0.0), ("b", 0.0)):
        df[f"both_fin_{col}"] = v
    df.to_csv(p, index=False, float_format="%.17g")
    scp = read_schedule(p, Ts=0.01, limits=False)
    u_fin, _ = schedule_export(scp).reference(tr)
    assert np.max(np.abs(-u_fin - yf)) <= 1e-12 * np.max(np.abs(yf))


@needs_cc
def test_constant_filter_keeps_literal_coefficients(tmp_path):
    """A Tf the same at every node is the one literal filter of before (same C)."""
    sc = read_schedule(_schedule_csv(tmp_path, [[0.15] * 3] * 2), Ts=0.01)
    assert not sc.filter_scheduled and sc.filter_tf == 0.15
    src = schedule_export(sc).files["gpcpid_autopilot.c"]
    assert "static const gpcpid_real mf_b0 = " in src and "sched_filter" not in src


def test_flight_kernel_reads_the_scheduled_filter(tmp_path):
    """gpcpid.sim.flight.scheduled_parameters (the flight's per-sample controllers) reads the
    scheduled filter from the schedule's tables: its coefficients at every sample are those
    of the interpolated Tf (measurement_filter_coefficients), bit for bit."""
    from gpcpid.control.measurement_filter import measurement_filter_coefficients
    from gpcpid.sim.flight import scheduled_parameters

    tf = [[0.41, 0.2, 0.03], [0.3, 0.1, 0.05]]  # (the flight kernel needs Tf > 0 throughout)
    sc = read_schedule(_schedule_csv(tmp_path, tf), Ts=0.01)
    assert all(np.array_equal(sc.tables[ch]["filter_tf"], tf) for ch in CH)
    sx = np.geomspace(30.0, 3e5, 257)
    sy = np.linspace(200.0, 1000.0, 257)
    g = scheduled_parameters(sc, sx, sy)
    want = np.array([measurement_filter_coefficients(sc.filter_tf_at(a, b), 0.01)
                     for a, b in zip(sx, sy, strict=True)])
    assert np.array_equal(np.asarray(g.filter).reshape(want.shape), want)


# ---- the schedule over a vehicle's flight (gpcpid sweep --vehicle F --trajectory T) ---------


def test_vehicle_sweep_over_the_trajectory_envelope(tmp_path):
    """The paper's vehicle over the paper flight's envelope: the grid spans the trajectory's
    qbar (geometric) and speed (linear) ranges, each point's plant is the vehicle's there (its
    coefficients from Vehicle.coefficients at the atmosphere's altitude of 2 qbar / V^2,
    clipped to the atmosphere at the corners no atmosphere holds), and the schedule reads
    back on (qbar, speed) with the vehicle's limits."""
    from gpcpid.flight.trajectory import read_trajectory
    from gpcpid.plant.atmosphere import ALTITUDE_RANGE
    from gpcpid.plant.vehicle_file import load_vehicle
    from gpcpid.sweeps.flight_envelope import point_altitude

    veh = load_vehicle("examples/paper_vehicle.toml")
    traj = read_trajectory("examples/paper_flight.csv")
    out = tmp_path / "v"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(envelope, "_loop_margins", lambda d: envelope._nan_margins())
        mp.setattr(envelope, "_simulate_default", _fake_sim)
        # (the along-trajectory check at every 1500th sample: its numbers are
        # tests/test_along_flight.py's; the sweep passes its own stride, None, which a
        # functools.partial would let override this one)
        mp.setattr(flight_write, "along_flight",
                   lambda *a, **k: along_mod.along_flight(*a, **{**k, "stride": 1500}))
        r = CliRunner().invoke(main, ["sweep", "--vehicle", "examples/paper_vehicle.toml",
                                      "--trajectory", "examples/paper_flight.csv",
                                      "--grid-size", "2:1", "--duration", "5", "--no-plot",
                                      "--out", str(out)])
    assert r.exit_code == 0, r.output
    # the schedule checked along the trajectory: a 2-point grid over a qbar range of 2800x
    # cannot hold the specification between its ends, and says so
    along = pd.read_csv(out / "schedule_along.csv")
    js0 = json.loads((out / "sweep.json").read_text())["along_trajectory"]
    assert js0["samples"] == len(along) >= 6
    assert js0["ms_max"] == pytest.approx(along["ms"][along["stable"] == 1].max(), rel=1e-12)
    assert js0["pass_share"] == pytest.approx(along["passes"].mean(), rel=1e-12)
    assert not js0["all_pass"] and js0["pass_share"] < 1
    assert "gpcpid: warning: sweep: the scheduled loop along the trajectory meets" in r.stderr
    # each analysed sample's gains are the schedule's at that sample's (qbar, speed)
    cond = flight_fly.flight_conditions(veh, traj)
    k = int(along["sample"].iloc[3])
    vals = read_schedule(out / "schedule.csv", Ts=veh.Ts,
                         allow_failing_points=True).values_at(float(cond.qbar[k]),
                                                              float(cond.speed[k]))
    assert along["A1"].iloc[3] == cond.A1[k]
    s0 = pd.read_csv(out / "schedule.csv")
    w = (cond.qbar[k] - s0["qbar"][0]) / (s0["qbar"][1] - s0["qbar"][0])
    assert 0 < w < 1
    assert vals["fin"]["kp"] == pytest.approx((1 - w) * s0["both_fin_kp"][0]
                                              + w * s0["both_fin_kp"][1], rel=1e-12)
    sched = pd.read_csv(out / "schedule.csv")
    q = traj.qbar[traj.qbar > 0]
    assert list(sched["qbar"]) == [float(q.min()), float(q.max())]
    assert list(sched["speed"]) == [float(traj.speed.min())] * 2
    for _, row in sched.iterrows():
        h = point_altitude(veh, row["qbar"], row["speed"])
        assert ALTITUDE_RANGE[0] <= h <= ALTITUDE_RANGE[1]
        A1, A2, KA3 = veh.coefficients(row["qbar"], row["speed"], h)
        assert (row["A1"], row["A2"], row["KA3"]) == (float(A1), float(A2), float(KA3))
        assert row["both_fin_u_limit"] == veh.fin.limit
        assert row["both_thruster_u_limit"] == veh.thruster.limit
    js = json.loads((out / "sweep.json").read_text())
    assert js["definition"]["vehicle"] == veh.name
    assert js["definition"]["trajectory_file"] == "examples/paper_flight.csv"
    assert js["definition"]["Ts"] == veh.Ts
    sc = read_schedule(out / "schedule.csv", allow_failing_points=True)
    assert (sc.x_name, sc.y_name) == ("qbar", "speed")
    assert sc.limits["fin"] == (-veh.fin.limit, veh.fin.limit)
    # the point's design is the default design of the vehicle's plant there
    row = sched.iloc[1]
    d = design_autopilot(veh.plant(row["qbar"], row["speed"],
                                   point_altitude(veh, row["qbar"], row["speed"])), "both",
                         Ts=veh.Ts, sensor_noise=veh.sensor_noise)
    assert row["both_fin_kp"] == d.channels["fin"].gains.kp
    # the flags belong together
    r = CliRunner().invoke(main, ["sweep", "--trajectory", "examples/paper_flight.csv",
                                  "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--trajectory: needs --vehicle" in r.stderr
    r = CliRunner().invoke(main, ["sweep", "--vehicle", "examples/paper_vehicle.toml",
                                  "--trajectory", "examples/paper_flight.csv", "--qbar",
                                  "1:2:2", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--trajectory" in r.stderr
    # the reserve: a factor in [1, 2], automatic weights only, not for --pwpf
    for extra, why in ((["--spec-reserve", "5"], "must be a factor in [1, 2]"),
                       (["--spec-reserve", "nan"], "must be"),
                       (["--spec-reserve", "1.1", "--weights", "manual"], "automatic weights")):
        r = CliRunner().invoke(main, ["sweep", "--vehicle", "examples/paper_vehicle.toml",
                                      "--trajectory", "examples/paper_flight.csv", *extra,
                                      "--out", str(tmp_path / "x")])
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1, r.stderr
        assert lines[0].startswith("gpcpid: error: --spec-reserve: ") and why in lines[0]
    r = CliRunner().invoke(main, ["sweep", "--pwpf", "--spec-reserve", "1.1",
                                  "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--spec-reserve" in r.stderr
    assert not (tmp_path / "x").exists()
