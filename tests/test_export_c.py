"""Flight code (gpcpid export --format c): the generated C99, compiled strictly, replays the
simulator's traces; a schedule replays the Python interpolation; bad schedules are refused.

The C is compiled with ``cc -std=c99 -Wall -Wextra -Werror -pedantic -O2 -ffp-contract=off``.
Two references, both independent of the generator:

* the Python controller step (:func:`gpcpid.control.pid.pid_step` /
  :func:`gpcpid.control.pid.pair_step`,
  strict IEEE) replayed on the trace: the C must agree to 1e-12 relative, sample by sample
  (in fact bit for bit);
* the trace's own commands (the simulator kernel, which lets LLVM fuse multiply-adds, so it
  differs from strict IEEE in the last bits): the C must agree to 1e-12 of each channel's
  command range at every sample.

Designs use explicit move weights (the paper's manual weights: fast to design); pair mode is
built from them as the design does it (the pair's integral moved onto the primary).
"""

import math
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from gpcpid.cli import main
from gpcpid.control.pid import PidGains
from gpcpid.errors import InputError
from gpcpid.export.c import (
    STRICT_CFLAGS,
    compile_replay,
    controllers_for,
    design_export,
    run_replay,
    schedule_export,
    write_export,
)
from gpcpid.export.replay import compare_commands, read_trace
from gpcpid.export.schedule import cell, lerp2, read_schedule
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")

TOL = 1e-12
R = {"R_fin": 125.0, "R_thruster": 250.0}
LIMIT = {"fin": 10.0, "thruster": 3.0}
CH = ("fin", "thruster")


def _write_trace(res, path):
    """The trace columns the harness reads, written exactly (repr round-trips, like the
    simulator's %.17g); a subset of trace.csv's columns, in the same format."""
    cols = ["t", "reference", "roll", "roll_measured", "u_fin", "u_thruster"]
    df = res.to_dataframe()[cols]
    lines = [",".join(cols)]
    lines += [",".join("" if math.isnan(v) else repr(float(v)) for v in row)
              for row in df.to_numpy()]
    path.write_text("\n".join(lines) + "\n")
    return {c: df[c].to_numpy() for c in cols}


class Build:
    """Write an export and compile it once; run the harness on many traces."""

    def __init__(self, export, folder, defines=()):
        self.export = export
        folder.mkdir(parents=True, exist_ok=True)
        self.dir = write_export(export, folder / "src")
        self.exe = compile_replay(self.dir, folder / "replay", defines=defines)
        self.folder = folder
        self.n = 0
        # every build passes its built-in self test (generator's reference commands)
        st = subprocess.run([str(self.exe), "--selftest"], capture_output=True, text=True)
        assert st.returncode == 0, st.stdout + st.stderr

    def run(self, trace_path):
        self.n += 1
        return run_replay(self.exe, trace_path, self.folder / f"out{self.n}.csv")


def _check(c, trace, ref, trace_tol=TOL):
    for ch in CH:
        d = compare_commands(c[f"u_{ch}"], ref[CH.index(ch)])
        assert d["nonfinite_mismatch"] == 0 and d["max_rel"] <= TOL, (ch, d)
        k = compare_commands(c[f"u_{ch}"], trace[f"u_{ch}"])
        assert k["nonfinite_mismatch"] == 0 and k["max_rel_range"] <= trace_tol, (ch, k)
    assert np.array_equal(c["t"], trace["t"])


def _traces(plant, ctl, folder):
    """Step (the paper's 20 deg), a step large enough to saturate (its proportional kick
    alone exceeds an actuator's limit) with the paper's disturbances and noise, a small step
    (not saturating)."""
    big = max(20.0, round(1.5 * min(LIMIT[ch] / pid.gains.kp for ch, pid in ctl.items())))
    cases = {"step": {"reference": "step:20"},
             "disturbance_noise": {"reference": f"step:{big:g}",
                                   "disturbances": Disturbances.paper(),
                                   "noise_var": 0.01, "seed": 7},
             "small_step": {"reference": "step:0.05"}}
    out = {}
    for name, kw in cases.items():
        res = simulate(plant, ctl, duration=200.0, **kw)
        assert not res.metrics.diverged[0]
        p = folder / f"{name}.csv"
        out[name] = (p, _write_trace(res, p))
    return out


@pytest.mark.parametrize("cond", ["high", "middle", "low"])
@pytest.mark.parametrize("acts", ["both", "fin", "thruster"])
def test_design_replays_simulator(tmp_path, cond, acts):
    plant = condition(cond)
    ctl = controllers_for(design_autopilot(plant, acts, **R))
    b = Build(design_export(ctl), tmp_path)
    sat = {}
    for name, (path, tr) in _traces(plant, ctl, tmp_path).items():
        c = b.run(path)
        ref = b.export.reference(read_trace(path))
        _check(c, tr, ref)
        sat[name] = {ch: float(np.max(np.abs(tr[f"u_{ch}"]))) for ch in ctl}
        for ch in CH:  # an actuator not in use gets 0
            if ch not in ctl:
                assert np.all(c[f"u_{ch}"] == 0.0)
    # the cases cover saturated and unsaturated commands
    assert any(sat["disturbance_noise"][ch] == LIMIT[ch] for ch in ctl), sat
    assert all(sat["small_step"][ch] < LIMIT[ch] for ch in ctl), sat


@pytest.mark.parametrize("cond", ["high", "middle", "low"])
def test_default_design_replays_simulator(tmp_path, cond):
    """The default design (automatic weights: joint cost, the pair's integral on one actuator,
    the measurement filter, the reference model and the feedforward) exactly as
    ``simulate(plant, design)`` runs it."""
    from gpcpid.export.c import feedforward_for, reference_model_for

    plant = condition(cond)
    d = design_autopilot(plant, "both")
    ctl = controllers_for(d)
    ex = design_export(ctl, reference_model=reference_model_for(d),
                       feedforward=feedforward_for(d))
    b = Build(ex, tmp_path)
    res = simulate(plant, d, duration=200.0, disturbances=Disturbances.paper(),
                   noise_var=0.01, seed=11)
    assert not res.metrics.diverged[0]
    tr = _write_trace(res, tmp_path / "tr.csv")
    _check(b.run(tmp_path / "tr.csv"), tr, ex.reference(read_trace(tmp_path / "tr.csv")))


def _pair(cond, primary, **pid_kw):
    """Pair mode built from the manual design as the design builds it: the pair's integral
    moved onto the primary (same integral action on the body), overflow = bd_p / bd_s."""
    d = design_autopilot(condition(cond), "both", **R)
    cds = d.channels
    bd = {ch: cds[ch].discrete.b1 + cds[ch].discrete.b2 for ch in CH}
    sec = "thruster" if primary == "fin" else "fin"
    ki = sum(cds[ch].gains.ki * bd[ch] for ch in CH) / bd[primary]
    out = {}
    for ch in CH:
        g = cds[ch].gains
        gains = PidGains(g.kp, ki if ch == primary else 0.0, g.kd, g.tf)
        out[ch] = cds[ch].pid(**pid_kw).replace(
            gains=gains, overflow=abs(bd[primary] / bd[sec]) if ch == primary else 0.0)
    return d.plant, out


@pytest.mark.parametrize("primary", ["fin", "thruster"])
def test_pair_mode_replays_simulator(tmp_path, primary):
    plant, pids = _pair("high" if primary == "fin" else "low", primary)
    ctl = controllers_for(pids, plant=plant)
    ex = design_export(ctl)
    assert ex.mode == f"pair-{primary}"
    src = ex.files["gpcpid_autopilot.c"]
    assert "pair_update(" in src and "pid_update(" not in src
    b = Build(ex, tmp_path)
    traces = _traces(plant, ctl, tmp_path)
    for path, tr in traces.values():
        _check(b.run(path), tr, ex.reference(read_trace(path)))
    # the secondary took over what the saturated primary could not deliver
    tr = traces["disturbance_noise"][1]
    assert np.max(np.abs(tr[f"u_{primary}"])) == LIMIT[primary]


def test_every_controller_option_replays_simulator(tmp_path):
    """Conditional anti-windup, rate limit, derivative on the error, post filter, set-point
    weight, an explicit tracking time, and no limits at all."""
    plant = condition("middle")
    d = design_autopilot(plant, "both", **R)
    f, t = d.channels["fin"], d.channels["thruster"]
    sets = [
        {"fin": f.pid(anti_windup="conditional", rate_limit=40.0, derivative_on="error",
                      setpoint_weight=0.7).replace(post=-0.2),
         "thruster": t.pid(anti_windup="back-calculation", tracking_time=0.3,
                           rate_limit=15.0)},
        {"fin": f.pid(anti_windup="none"), "thruster": t.pid(anti_windup="none")},
    ]
    for i, pids in enumerate(sets):
        for limits in (True, False):
            ctl = controllers_for(pids, plant=plant, limits=limits)
            folder = tmp_path / f"s{i}{int(limits)}"
            folder.mkdir()
            b = Build(design_export(ctl), folder)
            res = simulate(plant, ctl, duration=200.0, reference="square:15:40",
                           disturbances=Disturbances.paper(), noise_var=0.01, seed=1,
                           limits=limits)
            tr = _write_trace(res, folder / "tr.csv")
            _check(b.run(folder / "tr.csv"), tr, b.export.reference(read_trace(folder /
                                                                              "tr.csv")))


@pytest.mark.parametrize("omega", [None, 4.0])
def test_reference_model_replays_simulator(tmp_path, omega):
    """A design with the autopilot's reference model (time-optimal trajectory, optionally
    smoothed): the simulator feeds the controllers its trajectory; so does the C."""
    import dataclasses

    from gpcpid.control.reference_model import ReferenceModel
    from gpcpid.export.c import reference_model_for

    plant = condition("middle")
    d = dataclasses.replace(design_autopilot(plant, "both", **R),
                            reference_model=ReferenceModel(accel=150.0, omega=omega))
    rm = reference_model_for(d)
    assert rm is d.reference_model
    ctl = controllers_for(d)
    ex = design_export(ctl, reference_model=rm)
    src = ex.files["gpcpid_autopilot.c"]
    assert "reference_model(s, r)" in src and (("ref_ad" in src) == (omega is not None))
    assert "#define GPCPID_REFERENCE_MODEL 1" in ex.files["gpcpid_autopilot.h"]
    assert ex.hash != design_export(ctl).hash
    b = Build(ex, tmp_path)
    res = simulate(plant, d, duration=200.0, reference="square:30:40",
                   disturbances=Disturbances.paper(), noise_var=0.01, seed=4)
    tr = _write_trace(res, tmp_path / "tr.csv")
    _check(b.run(tmp_path / "tr.csv"), tr, ex.reference(read_trace(tmp_path / "tr.csv")))
    # the model matters: without it the commands differ from the trace
    plain = design_export(ctl).reference(read_trace(tmp_path / "tr.csv"))
    assert compare_commands(plain[0], tr["u_fin"])["max_rel_range"] > 1e-3


def test_single_precision_build(tmp_path):
    """-DGPCPID_SINGLE compiles under the same strict flags; the float controller tracks the
    double one closely (what single precision changes is documented in docs/flight-code.md)."""
    plant = condition("high")
    ctl = controllers_for(design_autopilot(plant, "both", **R))
    ex = design_export(ctl)
    d = Build(ex, tmp_path / "d")
    s = Build(ex, tmp_path / "s", defines=("-DGPCPID_SINGLE",))
    res = simulate(plant, ctl, duration=200.0, disturbances=Disturbances.paper(),
                   noise_var=0.01, seed=2)
    tr = _write_trace(res, tmp_path / "tr.csv")
    cd, cs = d.run(tmp_path / "tr.csv"), s.run(tmp_path / "tr.csv")
    # the built-in self test: exact in double, close in single precision
    for b, want in ((d, "largest deviation 0 "), (s, "largest deviation ")):
        p = subprocess.run([str(b.exe), "--selftest"], capture_output=True, text=True)
        assert p.returncode == 0 and want in p.stdout, p.stdout
    for ch in CH:
        k = compare_commands(cs[f"u_{ch}"], cd[f"u_{ch}"])
        assert 0 < k["max_rel_range"] < 1e-4, k
        assert np.array_equal(cd[f"u_{ch}"], tr[f"u_{ch}"]) or compare_commands(
            cd[f"u_{ch}"], tr[f"u_{ch}"])["max_rel_range"] <= TOL


def test_generated_code_is_self_contained_and_recorded(tmp_path):
    plant = condition("high")
    ctl = controllers_for(design_autopilot(plant, "both", **R))
    ex = design_export(ctl, info={"condition": "high"})
    hdr, src = ex.files["gpcpid_autopilot.h"], ex.files["gpcpid_autopilot.c"]
    includes = [ln for ln in (hdr + src).splitlines() if ln.startswith("#include")]
    assert includes == ["#include <math.h>", '#include "gpcpid_autopilot.h"']
    for word in ("malloc", "calloc", "free(", "printf", "static gpcpid_real u_", "goto"):
        assert word not in src
    from gpcpid import __version__

    assert f'GPCPID_VERSION "{__version__}"' in hdr and ex.hash in hdr
    assert repr(ctl["fin"].gains.kp) in hdr and repr(ctl["thruster"].gains.kd) in hdr
    # same controller, same hash and the same bytes (no time stamps); one gain changed,
    # another hash
    again = design_export(dict(ctl), info={"condition": "high"})
    assert again.hash == ex.hash and again.files == ex.files
    other = dict(ctl, fin=ctl["fin"].replace(gains=PidGains(ctl["fin"].gains.kp * (1 + 1e-15),
                                                            ctl["fin"].gains.ki,
                                                            ctl["fin"].gains.kd)))
    assert design_export(other).hash != ex.hash
    # no recursion: no function body calls its own function
    import re

    names, bodies, cur = [], {}, None
    for ln in src.splitlines():
        m = re.match(r"^[A-Za-z_][\w ]*?\b(\w+)\(", ln)
        if m and not ln.rstrip().endswith(";") and "=" not in ln:
            cur = m.group(1)
            names.append(cur)
            bodies[cur] = []
        elif cur is not None:
            bodies[cur].append(ln)
            if ln == "}":
                cur = None
    assert {"pid_core", "pid_integrate", "gpcpid_init", "gpcpid_step"} <= set(names)
    for name, body in bodies.items():
        assert not re.search(rf"\b{name}\(", "\n".join(body)), name


def test_harness_errors(tmp_path):
    plant = condition("high")
    ctl = controllers_for(design_autopilot(plant, "fin", **R))
    # user text in the header's comment cannot end it, nest it or leave ASCII
    b = Build(design_export(ctl, info={"--schedule": "x */ int y; /* \u00e9 ???= ??/"}),
              tmp_path)
    (tmp_path / "bad.csv").write_text("t,reference,roll\n0,1,0\n")
    with pytest.raises(InputError, match="roll_measured"):
        b.run(tmp_path / "bad.csv")
    (tmp_path / "bad2.csv").write_text("t,reference,roll_measured\n0,1,x\n")
    with pytest.raises(InputError, match="not a number"):
        b.run(tmp_path / "bad2.csv")


# ---- gain schedule ----------------------------------------------------------------------


def _fake_sim(plant, designs, cfg):
    m = {"iae": 1.0, "ise": 1.0, "overshoot": 0.0, "rise_time": 1.0, "settling_time": 1.0,
         "steady_state_error": 0.0, "energy_fin": 1.0, "energy_thruster": 1.0,
         "max_abs_fin": 1.0, "max_abs_thruster": 1.0, "saturated_fin": 0.0,
         "saturated_thruster": 0.0, "diverged": False}
    return [dict(m) for _ in designs]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """A real ``gpcpid sweep --weights manual`` output (3 x 1 aero grid: a one-point axis too;
    the simulations and margins, which do not enter schedule.csv, are skipped to keep the test
    fast; the paper's manual weights miss the specification at some points, so the schedule
    is read with ``allow_failing_points``: tests/test_schedule_spec.py tests the refusal)."""
    import gpcpid.sweeps.envelope as sweep
    from gpcpid.sweeps.envelope import SweepConfig, parse_axis, run_sweep

    out = tmp_path_factory.mktemp("sweep") / "s"
    cfg = SweepConfig(grid="aero", x=parse_axis("A1", "0.02:2:3:log"),
                      y=parse_axis("A2", "0.5:0.5:1"), duration=10.0, weights="manual")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sweep, "_loop_margins", lambda d: sweep._nan_margins())
        run_sweep(out, cfg, plot=False, simulate=_fake_sim)
    return out


def _sched_trace(path, x_name, y_name, xs, ys, n=4000):
    """A trace (measurement, reference) with the scheduling variables sweeping across and
    beyond the grid, with NaN stretches (held values)."""
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(5)
    sx = np.geomspace(xs[0] / 3, xs[-1] * 3, n)
    sy = ys[0] + (ys[-1] - ys[0]) * (0.5 + 0.7 * np.sin(2 * np.pi * t / 13.0))
    sx[1000:1100] = np.nan
    sy[2500:2600] = np.nan
    df = pd.DataFrame({"t": t, "reference": np.where(t > 0.1, 20.0, 0.0) - 30 * (t > 25),
                       "roll": 0.0,
                       "roll_measured": 18 * np.sin(0.4 * t) + rng.normal(0, 0.2, n),
                       x_name: sx, y_name: sy})
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def test_interpolation_is_bilinear_and_clamped():
    """The Python interpolation against scipy's (an independent bilinear interpolator)."""
    from scipy.interpolate import RegularGridInterpolator

    rng = np.random.default_rng(0)
    gx, gy = np.array([0.02, 0.1, 0.5, 2.0]), np.array([0.1, 0.4, 1.0])
    tab = rng.normal(size=(3, 4))
    ref = RegularGridInterpolator((gy, gx), tab, method="linear")
    for _ in range(200):
        x, y = rng.uniform(-0.5, 2.5), rng.uniform(-0.2, 1.3)
        i, i1, tx = cell(gx, x)
        j, j1, ty = cell(gy, y)
        v = lerp2(tab, i, i1, j, j1, tx, ty)
        want = ref([[min(max(y, gy[0]), gy[-1]), min(max(x, gx[0]), gx[-1])]])[0]
        assert v == pytest.approx(want, rel=1e-12, abs=1e-14)
    for jy in range(3):  # exactly the node's value at a node
        for jx in range(4):
            i, i1, tx = cell(gx, gx[jx])
            j, j1, ty = cell(gy, gy[jy])
            assert lerp2(tab, i, i1, j, j1, tx, ty) == tab[jy, jx]


def test_schedule_replays_python_interpolation(tmp_path, sweep_dir):
    sc = read_schedule(sweep_dir / "schedule.csv", allow_failing_points=True)
    assert (sc.x_name, sc.y_name, sc.Ts) == ("A1", "A2", 0.01)
    ex = schedule_export(sc)
    b = Build(ex, tmp_path)
    tr_path = _sched_trace(tmp_path / "tr.csv", "A1", "A2", sc.x, sc.y)
    tr = read_trace(tr_path, ("A1", "A2"))
    c = b.run(tr_path)
    ref = ex.reference(tr)
    for i, ch in enumerate(CH):
        d = compare_commands(c[f"u_{ch}"], ref[i])
        assert d["nonfinite_mismatch"] == 0 and d["max_rel"] <= TOL, d
    # the gains really move: the fin's kp spans a factor 100 over A1 = 0.02 .. 2
    assert sc.tables["fin"]["kp"].max() / sc.tables["fin"]["kp"].min() > 50
    # at a grid node the schedule runs exactly the sweep's design for that point
    # (the node's own value: 10**log10-spaced 0.2 is 0.20000000000000004 on some machines)
    x1, y0 = float(sc.x[1]), float(sc.y[0])
    assert x1 == pytest.approx(0.2, rel=1e-12) and y0 == 0.5
    d = design_autopilot(condition("high").replace(A1=x1, A2=y0), "both", **R)
    at = sc.controllers_at(x1, y0)
    assert at["fin"].gains == d.channels["fin"].gains
    assert at["thruster"].gains == d.channels["thruster"].gains
    # fin-alone design of the same schedule
    exf = schedule_export(read_schedule(sweep_dir / "schedule.csv", actuators="fin",
                                           allow_failing_points=True))
    bf = Build(exf, tmp_path / "f")
    cf = bf.run(tr_path)
    rf = exf.reference(tr)
    assert compare_commands(cf["u_fin"], rf[0])["max_rel"] <= TOL
    assert np.all(cf["u_thruster"] == 0.0)


def _synthetic_schedule(folder, pair=True, nx=4, ny=3):
    """A hand-made schedule.csv in the sweep's format with pair-mode columns."""
    gx = np.array([100.0, 1000.0, 10000.0, 100000.0])[:nx]
    gy = np.array([150.0, 400.0, 900.0])[:ny]
    rows = []
    for iy, v in enumerate(gy):
        for ix, q in enumerate(gx):
            s = (q / 1000.0) ** -0.5 * (1 + v / 1000)
            rows.append({"ix": ix, "iy": iy, "qbar": q, "speed": v, "A1": 2e-4 * q,
                         "A2": 0.003125 * q / v, "KA3": 0.35, "both_stable": True,
                         "fin_stable": True,
                         "both_fin_kp": 3 * s, "both_fin_ki": 1.5 * s, "both_fin_kd": 0.5 * s,
                         "both_fin_tf": 0.01, "both_fin_post": 0.0, "both_fin_b": 0.0,
                         "both_thruster_b": 0.5 + 0.1 * ix,
                         "both_fin_overflow": (0.2 * s if pair else 0.0),
                         "both_thruster_kp": 0.5, "both_thruster_ki": 0.0 if pair else 0.05,
                         "both_thruster_kd": 0.1 * s, "both_thruster_tf": 0.01,
                         "both_thruster_post": 0.0, "both_thruster_overflow": 0.0,
                         "fin_fin_kp": 3 * s, "fin_fin_ki": 1.5 * s, "fin_fin_kd": 0.5 * s,
                         "fin_fin_tf": 0.01})
    p = folder / "schedule.csv"
    pd.DataFrame(rows).to_csv(p, index=False, float_format="%.17g")
    return p


def test_pair_schedule_replays_python_interpolation(tmp_path):
    p = _synthetic_schedule(tmp_path)
    sc = read_schedule(p, Ts=0.01)
    assert (sc.x_name, sc.y_name, sc.primary) == ("qbar", "speed", "fin")
    ex = schedule_export(sc)
    assert ex.mode == "pair-fin"
    assert "gpcpid_real qbar" in ex.files["gpcpid_autopilot.h"]
    b = Build(ex, tmp_path)
    tr_path = _sched_trace(tmp_path / "tr.csv", "qbar", "speed", sc.x, sc.y, n=3000)
    c = b.run(tr_path)
    ref = ex.reference(read_trace(tr_path, ("qbar", "speed")))
    for i, ch in enumerate(CH):
        d = compare_commands(c[f"u_{ch}"], ref[i])
        assert d["nonfinite_mismatch"] == 0 and d["max_rel"] <= TOL, d
    assert np.max(np.abs(c["u_fin"])) == 10.0  # saturates, overflow goes to the thruster
    # scheduled set-point weight (thruster), constant ones exactly (fin b = 0, tf = 0.01)
    at = sc.controllers_at(3000.0, 500.0)
    assert at["fin"].setpoint_weight == 0.0 and at["fin"].gains.tf == 0.01
    assert 0.6 < at["thruster"].setpoint_weight < 0.7


# ---- command line ---------------------------------------------------------------------


def _cli(capsys, *args):
    try:
        main(list(args))
        code = 0
    except SystemExit as e:
        code = e.code or 0
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_cli_export_verify(tmp_path, capsys):
    sc = tmp_path / "sc.toml"
    sc.write_text('[plant]\ncondition = "middle"\n[design]\nR_fin = 125.0\n'
                  'R_thruster = 250.0\n[simulation]\nnoise_var = 0.01\n[disturbance]\n'
                  "paper = true\n")
    code, _, err = _cli(capsys, "simulate", str(sc), "--out", str(tmp_path / "sim"))
    assert code == 0, err
    trace = str(tmp_path / "sim" / "trace.csv")
    code, out, err = _cli(capsys, "export", "--format", "c", "--condition", "middle",
                          "--r-fin", "125", "--r-thruster", "250", "--out",
                          str(tmp_path / "c"), "--verify", trace)
    assert code == 0, err
    assert "verify: PASS" in out and "20001 samples" in out
    assert sorted(f.name for f in (tmp_path / "c").iterdir()) == [
        "gpcpid_autopilot.c", "gpcpid_autopilot.h", "gpcpid_replay.c", "gpcpid_selftest.c"]
    # the documented build line works on the folder as written
    exe = tmp_path / "replay"
    subprocess.run(["cc", *STRICT_CFLAGS, *map(str, sorted((tmp_path / "c").glob("*.c"))),
                    "-lm", "-o", str(exe)], check=True)
    subprocess.run([str(exe), trace, str(tmp_path / "o.csv")], check=True)
    o = pd.read_csv(tmp_path / "o.csv")
    assert list(o.columns) == ["t", "u_fin", "u_thruster"] and len(o) == 20001
    # another design does not verify against this trace: exit 1, one line
    code, out, err = _cli(capsys, "export", "--condition", "high", "--r-fin", "125",
                          "--r-thruster", "250", "--out", str(tmp_path / "h"),
                          "--verify", trace)
    assert code == 1 and err.count("\n") == 1 and err.startswith("gpcpid: error: verify")


def _bad_variants(src):
    df = pd.read_csv(src)
    yield "missing", df.drop(columns=["both_fin_kd"]), "missing column(s) both_fin_kd"
    nan = df.copy()
    nan.loc[2, "both_thruster_ki"] = np.nan
    yield "nan", nan, "both_thruster_ki: must be finite"
    mono = df.copy()
    a, b = mono.loc[mono.ix == 0, "A1"].to_numpy(), mono.loc[mono.ix == 1, "A1"].to_numpy()
    mono.loc[mono.ix == 0, "A1"], mono.loc[mono.ix == 1, "A1"] = b, a
    yield "monotone", mono, "A1: grid must be strictly increasing"
    yield "incomplete", df.drop(index=[1]), "every point"
    unst = df.copy()
    unst.loc[1, "both_stable"] = False
    yield "unstable", unst, "--allow-unstable"


def test_cli_bad_schedule(tmp_path, capsys, sweep_dir):
    for name, df, msg in _bad_variants(sweep_dir / "schedule.csv"):
        d = tmp_path / name
        d.mkdir()
        df.to_csv(d / "schedule.csv", index=False)
        (d / "sweep.json").write_text((sweep_dir / "sweep.json").read_text())
        out = tmp_path / f"out_{name}"
        code, stdout, err = _cli(capsys, "export", "--schedule", str(d / "schedule.csv"),
                                 "--out", str(out), "--allow-failing-points")
        assert code == 2, (name, err)
        assert err.startswith("gpcpid: error: ") and err.count("\n") == 1, err
        assert msg in err, (name, err)
        assert not out.exists() and stdout == ""
    # the flags of one design do not mix with a schedule; neither --condition nor --schedule
    code, _, err = _cli(capsys, "export", "--schedule", str(sweep_dir / "schedule.csv"),
                        "--r-fin", "3", "--out", str(tmp_path / "x"))
    assert code == 2 and "--r-fin" in err
    code, _, err = _cli(capsys, "export", "--out", str(tmp_path / "x"))
    assert code == 2 and "--condition" in err
    code, _, err = _cli(capsys, "export", "--format", "rust", "--condition", "high", "--out",
                        str(tmp_path / "x"))
    assert code == 2 and "--format" in err
    assert not (tmp_path / "x").exists()
    # the output rule: a folder holding anything but a previous export (here a .c file, which
    # would compile with it) is refused before any work
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "main.c").write_text("int main(void) { return 0; }\n")
    code, _, err = _cli(capsys, "export", "--condition", "low", "--r-fin", "1000",
                        "--r-thruster", "10000", "--out", str(tmp_path / "busy"))
    assert code == 2 and "main.c" in err and err.count("\n") == 1
    assert sorted(f.name for f in (tmp_path / "busy").iterdir()) == ["main.c"]


def test_verify_on_off_thruster_trace(tmp_path):
    """With the thruster's on/off valve (simulate thruster="pwpf") the trace's u_thruster is
    the valve; the exported autopilot's command is u_thruster_command, before the modulator."""
    from gpcpid.export.c import verify_export

    plant = condition("high")
    ctl = controllers_for(design_autopilot(plant, "both", **R))
    ex = design_export(ctl)
    write_export(ex, tmp_path / "src")
    res = simulate(plant, ctl, duration=200.0, thruster="pwpf",
                   disturbances=Disturbances.paper(), noise_var=0.01, seed=3)
    res.to_csv(tmp_path / "tr.csv")
    rep = verify_export(ex, tmp_path / "src", tmp_path / "tr.csv")
    assert rep["ok"] and rep["trace_columns"]["thruster"] == "u_thruster_command"
    assert all(d["max_rel"] <= TOL for d in rep["python"].values())
    valve = set(np.unique(res.signal("u_thruster")[0]))
    assert valve <= {-3.0, 0.0, 3.0}


EXTRA_WARNINGS = ("-Wshadow", "-Wconversion", "-Wdouble-promotion", "-Wfloat-equal",
                  "-Wcast-qual", "-Wstrict-prototypes", "-Wmissing-prototypes", "-Wundef")


def test_autopilot_compiles_under_stricter_warnings(tmp_path):
    """The flight part (not the harness) also compiles with the warnings flight-software
    standards usually add, in double and in single precision."""
    from gpcpid.control.reference_model import ReferenceModel

    plant, pids = _pair("middle", "thruster")
    exports = [design_export(controllers_for(pids, plant=plant)),
               design_export(controllers_for(pids, plant=plant),
                             reference_model=ReferenceModel(accel=150.0, omega=4.0)),
               schedule_export(read_schedule(_synthetic_schedule(tmp_path), Ts=0.01))]
    for k, ex in enumerate(exports):
        d = write_export(ex, tmp_path / f"e{k}")
        for define in ((), ("-DGPCPID_SINGLE",)):
            p = subprocess.run(["cc", *STRICT_CFLAGS, *EXTRA_WARNINGS, *define, "-c",
                                str(d / "gpcpid_autopilot.c"), "-o", str(d / "a.o")],
                               capture_output=True, text=True)
            assert p.returncode == 0, p.stderr


def test_cli_schedule_verify(tmp_path, capsys, sweep_dir):
    tr = _sched_trace(tmp_path / "tr.csv", "A1", "A2", np.array([0.02, 2.0]),
                      np.array([0.5, 0.5]), n=1500)
    code, out, err = _cli(capsys, "export", "--schedule", str(sweep_dir / "schedule.csv"),
                          "--out", str(tmp_path / "c"), "--verify", str(tr),
                          "--allow-failing-points")
    assert code == 0, err
    assert "(schedule, mode independent" in out and "verify: PASS" in out
    # a trace without the scheduling variables: refused before anything is written
    bad = tmp_path / "bad.csv"
    pd.read_csv(tr).drop(columns=["A2"]).to_csv(bad, index=False)
    code, _, err = _cli(capsys, "export", "--schedule", str(sweep_dir / "schedule.csv"),
                        "--out", str(tmp_path / "c2"), "--verify", str(bad),
                        "--allow-failing-points")
    assert code == 2 and "A2" in err and not (tmp_path / "c2").exists()


# ---- the measurement filter (gpcpid.control.measurement_filter) in the generated C -------


def _filtered(d, filter_tf):
    """``d`` with every channel's measurement filter at ``filter_tf`` (as the design sets it)."""
    import dataclasses

    chans = {k: dataclasses.replace(c, filter_tf=filter_tf) for k, c in d.channels.items()}
    return dataclasses.replace(d, channels=chans)


@pytest.mark.parametrize(("cond", "acts", "filter_tf"),
                         [("high", "both", 0.2), ("low", "fin", 0.04),
                          ("middle", "thruster", 0.16)])
def test_filtered_design_replays_simulator(tmp_path, cond, acts, filter_tf):
    """A design with a measurement filter (its reference model too): the simulator's PIDs act
    on the filtered measurement, so do the C's; both replay the simulator's trace to 1e-12 of
    each command's range, and the C equals the strict Python reference (filter included)."""
    from gpcpid.control.measurement_filter import measurement_filter_coefficients
    from gpcpid.export.c import reference_model_for
    from gpcpid.export.literals import c_real

    d = _filtered(design_autopilot(condition(cond), acts, **R), filter_tf)
    ctl = controllers_for(d)
    assert all(pid.gains.filter_tf == filter_tf for pid in ctl.values())
    ex = design_export(ctl, reference_model=reference_model_for(d))
    src, hdr = ex.files["gpcpid_autopilot.c"], ex.files["gpcpid_autopilot.h"]
    assert "measurement_filter(s, y)" in src and "#define GPCPID_MEASUREMENT_FILTER 1" in hdr
    for v in measurement_filter_coefficients(filter_tf, next(iter(ctl.values())).Ts):
        assert c_real(float(v)) in src  # the coefficients the kernel runs, as literals
    plain = design_export(controllers_for(_filtered(d, 0.0)),
                          reference_model=reference_model_for(d))
    assert plain.hash != ex.hash and "measurement_filter" not in plain.files[
        "gpcpid_autopilot.c"]
    b = Build(ex, tmp_path)
    for path, tr in _traces(d.plant, ctl, tmp_path).values():
        _check(b.run(path), tr, ex.reference(read_trace(path)))
    # the filter matters: the unfiltered controller does not replay the trace
    path, tr = _traces(d.plant, ctl, tmp_path)["disturbance_noise"]
    un = plain.reference(read_trace(path))
    ch = "fin" if "fin" in ctl else "thruster"
    assert compare_commands(un[CH.index(ch)], tr[f"u_{ch}"])["max_rel_range"] > 1e-6


def test_filtered_pair_design_replays_simulator(tmp_path):
    plant, pids = _pair("high", "fin")
    pids = {ch: p.replace(gains=PidGains(p.gains.kp, p.gains.ki, p.gains.kd, p.gains.tf,
                                         filter_tf=0.3)) for ch, p in pids.items()}
    ctl = controllers_for(pids, plant=plant)
    ex = design_export(ctl)
    assert ex.mode == "pair-fin" and "pair_update(&gpcpid_fin_params" in ex.files[
        "gpcpid_autopilot.c"].replace("    ", "").replace("\n", "")
    b = Build(ex, tmp_path)
    for path, tr in _traces(plant, ctl, tmp_path).values():
        _check(b.run(path), tr, ex.reference(read_trace(path)))


def test_export_refuses_channels_with_different_filters():
    d = design_autopilot(condition("high"), "both", **R)
    ctl = controllers_for(d)
    ctl["fin"] = ctl["fin"].replace(gains=PidGains(1.0, 0.1, 0.1, 0.01, filter_tf=0.1))
    with pytest.raises(InputError) as e:
        design_export(ctl)
    assert e.value.field == "filter_tf"


def test_filtered_schedule_replays_python_reference(tmp_path):
    """A schedule with one measurement filter (columns {design}_{channel}_filter_tf): the C
    replays the Python reference (filter, interpolation, PIDs); channels whose filters differ
    at a point are refused (one sensor; filters that differ between points are scheduled:
    tests/test_schedule_spec.py)."""
    p = _synthetic_schedule(tmp_path)
    df = pd.read_csv(p)
    for ch in CH:
        df[f"both_{ch}_filter_tf"] = 0.15
    df.to_csv(p, index=False, float_format="%.17g")
    sc = read_schedule(p, Ts=0.01)
    assert sc.filter_tf == 0.15
    ex = schedule_export(sc)
    assert "measurement_filter(s, y)" in ex.files["gpcpid_autopilot.c"]
    b = Build(ex, tmp_path)
    tr_path = _sched_trace(tmp_path / "tr.csv", "qbar", "speed", sc.x, sc.y, n=3000)
    c = b.run(tr_path)
    ref = ex.reference(read_trace(tr_path, ("qbar", "speed")))
    for i, ch in enumerate(CH):
        d = compare_commands(c[f"u_{ch}"], ref[i])
        assert d["nonfinite_mismatch"] == 0 and d["max_rel"] <= TOL, d
    # the filter is in the reference: without it the commands differ
    import dataclasses

    ref0 = schedule_export(dataclasses.replace(sc, filter_tf=0.0)).reference(
        read_trace(tr_path, ("qbar", "speed")))
    assert compare_commands(ref0[0], ref[0])["max_rel_range"] > 1e-6
    df.loc[0, "both_fin_filter_tf"] = 0.2  # the fin's differs from the thruster's there
    df.to_csv(p, index=False, float_format="%.17g")
    with pytest.raises(InputError) as e:
        read_schedule(p, Ts=0.01)
    assert "filter_tf" in e.value.field


# ---- the model-following feedforward (gpcpid.control.feedforward) in the generated C ------


def _ff_export(d):
    from gpcpid.export.c import feedforward_for, reference_model_for

    assert feedforward_for(d) is not None
    return design_export(controllers_for(d), reference_model=reference_model_for(d),
                         feedforward=feedforward_for(d))


def _ff_cases(plant, d, folder, noise=True):
    """A saturating 20 deg step with the paper's sensor noise and disturbances, a square wave
    (steps up and down, both directions of the trajectory) without noise."""
    cases = {"square": {"reference": "square:15:40"}}
    if noise:
        cases["noise"] = {"reference": "step:20", "disturbances": Disturbances.paper(),
                          "noise_var": 0.09, "seed": 5}
    out = {}
    for name, kw in cases.items():
        res = simulate(plant, d, duration=120.0, **kw)
        assert not res.metrics.diverged[0]
        p = folder / f"{name}.csv"
        out[name] = (p, _write_trace(res, p))
    return out


@pytest.mark.parametrize(("cond", "acts"), [("high", "both"), ("middle", "both"),
                                         ("low", "both"), ("high", "fin")])
def test_feedforward_design_replays_simulator(tmp_path, cond, acts):
    """The default design (automatic weights: measurement filter, reference model and the
    model-following feedforward, pair mode): the C runs the reference model's velocity and
    acceleration, the feedforward commands, the nominal plant model and the filter on its
    reading per sample; it replays the simulator's traces (with and without noise) to 1e-12
    of each command's range and equals the strict Python reference sample by sample."""
    plant = condition(cond)
    d = design_autopilot(plant, acts)
    ex = _ff_export(d)
    src, hdr = ex.files["gpcpid_autopilot.c"], ex.files["gpcpid_autopilot.h"]
    assert "#define GPCPID_FEEDFORWARD 1" in hdr and "feedforward(s, r, &ff_fin" in src
    ff = d.feedforward
    for v in (*ff.shares, ff.damping, ff.Ad[0, 1], ff.Bd[2, 0]):
        if v != 0:
            from gpcpid.export.literals import c_real

            assert c_real(float(v)) in src  # the kernel's numbers, as literals
    b = Build(ex, tmp_path)
    for path, tr in _ff_cases(plant, d, tmp_path).values():
        _check(b.run(path), tr, ex.reference(read_trace(path)))
    # the feedforward matters: the same controllers without it do not replay the trace
    from gpcpid.export.c import reference_model_for

    plain = design_export(controllers_for(d), reference_model=reference_model_for(d))
    assert "feedforward" not in plain.files["gpcpid_autopilot.c"] and plain.hash != ex.hash
    path, tr = _ff_cases(plant, d, tmp_path, noise=False)["square"]
    un = plain.reference(read_trace(path))
    assert max(compare_commands(un[i], tr[f"u_{ch}"])["max_rel_range"]
               for i, ch in enumerate(CH)) > 1e-6
