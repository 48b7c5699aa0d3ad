"""``gpcpid analyze`` and its data functions (:mod:`gpcpid.analyze.responses`), checked against
python-control's own responses of the same discrete loop: the controller's ``Cy``/``Cr`` from
the design's coefficients and each channel's full-order plant discretised by
``control.c2d(..., "zoh")`` at ``dt = Ts`` with its delay as ``z^-d`` (a multiple of ``Ts``
at the paper's conditions)."""

from __future__ import annotations

import csv
import json
import math
import warnings

import numpy as np
import pytest

control = pytest.importorskip("control")

from gpcpid.analyze import responses as r  # noqa: E402
from gpcpid.analyze.write import FIGURES, analyze_loop, write_analysis  # noqa: E402
from gpcpid.cli import main  # noqa: E402
from gpcpid.errors import InputError  # noqa: E402
from gpcpid.files.jsonio import dumps  # noqa: E402
from gpcpid.files.outputs import COMMAND_FILES  # noqa: E402
from gpcpid.gpc.autopilot import design_autopilot  # noqa: E402
from gpcpid.plant import condition  # noqa: E402

# python-control's reference loop goes through ss(tf(...)) of the design's controller, whose
# second-order measurement filter puts poles near z = 1: that polynomial form limits the
# agreement to about 1e-8 relative (the design's own responses are exact to rounding)
RTOL = 1e-6


def _close(actual, desired):
    """Agreement to RTOL, and to 1e-12 of the largest value where the response vanishes (the
    measurement filter's double zero at the Nyquist frequency)."""
    d = np.asarray(desired)
    np.testing.assert_allclose(actual, d, rtol=RTOL, atol=1e-12 * np.max(np.abs(d)))


@pytest.fixture(scope="module")
def design():
    return design_autopilot(condition("high"), "both")


@pytest.fixture(scope="module")
def fin_design():
    return design_autopilot(condition("middle"), "fin", R_fin=125.0)


def _branches(d):
    """``{ch: (Cy Gd, Cr Gd)}`` as python-control discrete state spaces."""
    out = {}
    for ch, cd in d.channels.items():
        (nr, dr), (ny, dy) = cd.controller_coefficients()
        num, den, delay = d.plant.channel_coeffs(ch)
        k = round(delay / d.Ts)
        assert math.isclose(k * d.Ts, delay, rel_tol=0, abs_tol=1e-12)
        G = control.c2d(control.ss(control.tf(num, den)), d.Ts, "zoh")
        Gd = G * control.ss(control.tf([1.0], [1.0] + [0.0] * k, d.Ts))
        out[ch] = (control.ss(control.tf(ny, dy, d.Ts)) * Gd,
                   control.ss(control.tf(nr, dr, d.Ts)) * Gd)
    return out


def _ref_loop(d, where, w):
    """python-control's complex response of the loop broken at ``where``."""
    br = {ch: control.frequency_response(b[0], w).complex for ch, b in _branches(d).items()}
    if where == "sensor":
        return sum(br.values())
    others = sum((v for ch, v in br.items() if ch != where), np.zeros(w.size, complex))
    return br[where] / (1.0 + others)


def _sensor_ss(d):
    return sum(b[0] for b in _branches(d).values())


@pytest.fixture(scope="module")
def w(design):
    return r.analysis_grid(design, n=400)


@pytest.mark.parametrize("where", ["sensor", "fin", "thruster"])
def test_bode_matches_python_control(design, w, where):
    fr = r.loop_frequency_response(design, where, w)
    ref = _ref_loop(design, where, w)
    _close(fr.response, ref)
    live = np.abs(ref) > 1e-9 * np.max(np.abs(ref))  # (not the filter's zero at Nyquist)
    np.testing.assert_allclose(fr.mag_db[live], 20 * np.log10(np.abs(ref[live])), rtol=0,
                               atol=1e-6)
    # continuous phase: no jump of half a turn between neighbours, first value in [-360, 0]
    assert np.max(np.abs(np.diff(fr.phase_deg))) < 180.0
    assert -360.0 <= fr.phase_deg[0] <= 0.0
    np.testing.assert_allclose(
        np.angle(np.exp(1j * np.radians(fr.phase_deg[live])) / ref[live]), 0.0, atol=1e-6)


def test_bode_phase_is_python_controls_plotted_phase(design, w):
    """The sensor loop's phase is the curve python-control's ``bode_plot`` draws (its unwrap
    and initial-phase rule)."""
    ref = control.frequency_response(_sensor_ss(design), w)
    cp = control.bode_plot(ref, deg=True, dB=True)
    phase = np.asarray(cp.lines[1, 0][0].get_ydata())
    import matplotlib.pyplot as plt  # heavy: pyplot, only to close python-control's figure

    plt.close("all")
    fr = r.loop_frequency_response(design, "sensor", w)
    np.testing.assert_allclose(fr.phase_deg, phase, rtol=0, atol=1e-6)


def test_continuous_phase_starts_near_minus_180():
    # a response whose phase starts just past -180 deg (np.angle gives +179.9): shifted down
    ph = np.radians(np.linspace(-180.1, -400.0, 50))
    out = r.continuous_phase(np.exp(1j * ph))
    np.testing.assert_allclose(out, np.degrees(ph), atol=1e-9)


def test_nyquist_matches_python_control(design, w):
    ny = r.nyquist_response(design, "sensor", w)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its warnings about the contour near z = 1
        ref = control.nyquist_response(_sensor_ss(design), omega=w)
    np.testing.assert_allclose(np.asarray(ref.contour), np.exp(1j * w * design.Ts), rtol=1e-12)
    _close(ny.response, np.asarray(ref.response))
    # Ms: the design's own (refined) Ms and the minimum distance of the curve to -1
    assert math.isclose(ny.ms, design.loop_evaluation().ms, rel_tol=1e-6)
    assert ny.ms >= 1.0 / np.min(np.abs(1.0 + np.asarray(ref.response))) * (1 - 1e-12)
    assert math.isclose(ny.circle_radius, 1.0 / ny.ms)


def test_sensitivity(design, w):
    sr = r.sensitivity_response(design, "sensor", w)
    ref = control.frequency_response(_sensor_ss(design), w).complex
    _close(sr.S, 1.0 / (1.0 + ref))
    _close(sr.T, ref / (1.0 + ref))
    assert sr.ms >= np.max(np.abs(sr.S)) and sr.mt >= np.max(np.abs(sr.T))
    ev = design.loop_evaluation()
    assert math.isclose(sr.ms, ev.ms, rel_tol=1e-6) and math.isclose(sr.mt, ev.mt, rel_tol=1e-5)


@pytest.mark.parametrize("where", ["sensor", "fin", "thruster"])
def test_disk_margins_match_python_control(design, w, where):
    """python-control's ``disk_margins`` (skew 0) of the same loop, frequency by frequency and
    its minimum."""
    dm = r.disk_margin_response(design, where, w)
    b = _branches(design)
    if where == "sensor":
        L = _sensor_ss(design)
    else:
        other = next(ch for ch in b if ch != where)
        one = control.ss([], [], [], [[1.0]], design.Ts)
        L = b[where][0] * control.feedback(one, b[other][0])
    DM, DGM, DPM = control.disk_margins(L, w, skew=0.0, returnall=True)
    tol = 1e-6 if where == "sensor" else 1e-5  # the state-space forms cost digits (RTOL)
    np.testing.assert_allclose(dm.alpha, DM, rtol=tol)
    np.testing.assert_allclose(dm.phase_deg, DPM, rtol=tol)
    fin = np.isfinite(DGM)
    np.testing.assert_allclose(dm.gain_db[fin], DGM[fin], rtol=max(tol, 1e-7))
    dm_min, dgm_min, dpm_min = control.disk_margins(L, w, skew=0.0)
    assert dm.stable and math.isclose(dm.disk_margin, dm_min, rel_tol=tol)
    s = dm.summary()
    assert math.isclose(s["gain_db"], dgm_min, rel_tol=1e-6)
    assert math.isclose(s["phase_deg"], dpm_min, rel_tol=1e-6)


def test_disk_margin_definition():
    # alpha = 1/|S - 1/2|; a = 1 guarantees gain factors [1/3, 3] and +-53.13 deg
    L = np.array([0.5 + 0.3j, -0.2 - 1.1j])
    S = 1 / (1 + L)
    np.testing.assert_allclose(r.disk_margin_alpha(L), 1 / np.abs(S - 0.5), rtol=1e-14)
    lo, hi, pm = r.disk_gain_phase(np.array([1.0, 2.5]))
    np.testing.assert_allclose([lo[0], hi[0], pm[0]], [1 / 3, 3.0, 2 * math.degrees(
        math.atan(0.5))])
    assert lo[1] == 0.0 and hi[1] == math.inf


def test_step_matches_python_control(design):
    st = r.step_response(design, 3.0)
    b = _branches(design)
    one = control.ss([], [], [], [[1.0]], design.Ts)
    L = _sensor_ss(design)
    T = sum(v[1] for v in b.values()) * control.feedback(one, L)
    ref = control.step_response(T, T=st.t)
    np.testing.assert_allclose(st.y, np.asarray(ref.outputs).ravel(), rtol=0, atol=1e-6)
    assert st.t[1] == pytest.approx(design.Ts) and st.t[-1] == pytest.approx(3.0)
    for ch, cd in design.channels.items():
        (nr, dr), (ny, dy) = cd.controller_coefficients()
        u = (control.ss(control.tf(nr, dr, design.Ts))
             - control.ss(control.tf(ny, dy, design.Ts)) * T)
        ref_u = np.asarray(control.step_response(u, T=st.t).outputs).ravel()
        np.testing.assert_allclose(st.u[ch], ref_u, rtol=1e-6, atol=1e-6 * np.max(abs(ref_u)))


def test_single_actuator(fin_design):
    assert r.loop_breaks(fin_design) == ("sensor", "fin")
    w = r.analysis_grid(fin_design, n=200)
    a = r.loop_frequency_response(fin_design, "sensor", w)
    b = r.loop_frequency_response(fin_design, "fin", w)
    np.testing.assert_allclose(a.response, b.response, rtol=1e-14)
    _close(a.response, _ref_loop(fin_design, "sensor", w))
    assert set(r.step_response(fin_design, 1.0).u) == {"fin"}
    with pytest.raises(InputError, match="where"):
        r.loop_frequency_response(fin_design, "thruster")


def test_bad_library_input(design):
    with pytest.raises(InputError, match="duration"):
        r.step_response(design, -1.0)
    with pytest.raises(InputError, match="duration"):
        r.step_response(design, 1e9)
    with pytest.raises(InputError, match=r"^w"):
        r.loop_frequency_response(design, "sensor", np.array([1.0, -2.0, 3.0]))


def test_write_analysis(design, tmp_path):
    a = analyze_loop(design, r.analysis_grid(design, n=100))
    names = write_analysis(a, tmp_path)
    assert set(names) == COMMAND_FILES["analyze"] == {p.name for p in tmp_path.iterdir()}
    assert {n.split(".")[0] for n in names} == {*FIGURES, "margins", "analysis"}
    with open(tmp_path / "bode.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["w"] + [f"{k}_{x}" for x in ("sensor", "fin", "thruster")
                               for k in ("mag_db", "phase_deg")]
    assert len(rows) == 101
    assert float(rows[1][2]) == pytest.approx(a.bode[0].phase_deg[0], rel=1e-15)
    with open(tmp_path / "step.csv", newline="") as f:
        assert next(csv.reader(f)) == ["t", "roll", "y", "u_fin", "u_thruster"]
    assert json.loads((tmp_path / "margins.json").read_text()) == json.loads(
        dumps(design.margins()))
    summ = json.loads((tmp_path / "analysis.json").read_text())
    assert set(summ["breaks"]) == {"sensor", "fin", "thruster"}
    assert summ["breaks"]["sensor"]["disk_margin"]["alpha"] > 0
    assert (tmp_path / "nyquist.svg").read_text().lstrip().startswith("<?xml")


def _cli(capsys, *args):
    try:
        main.main(list(args), prog_name="gpcpid")
        code = 0
    except SystemExit as e:
        code = e.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_cli_writes_the_files(capsys, tmp_path, design):
    out = tmp_path / "an"
    code, stdout, err = _cli(capsys, "analyze", "--condition", "high", "--out", str(out))
    assert code == 0, err
    assert "Ms=" in stdout and "disk margin" in stdout
    assert {p.name for p in out.iterdir()} == COMMAND_FILES["analyze"]
    assert json.loads((out / "margins.json").read_text()) == json.loads(dumps(design.margins()))
    # the command's own previous output is replaced
    code, _, err = _cli(capsys, "analyze", "--condition", "high", "--out", str(out))
    assert code == 0, err


@pytest.mark.parametrize("args, field", [
    (["--condition", "bogus"], "--condition"),
    (["--actuators", "both+"], "--actuators"),
    (["--ts", "0"], "--ts"),
    (["--ms", "nan"], "--ms"),
    (["--p", "0"], "--p"),
    (["--reference-model", "2"], "--reference-model"),
])
def test_cli_bad_input(capsys, tmp_path, args, field):
    out = tmp_path / "bad"
    code, _, err = _cli(capsys, "analyze", *args, "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"gpcpid: error: {field}"), err
    assert "Traceback" not in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == []  # nothing written beside it


def test_cli_refuses_a_foreign_out(capsys, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    (out / "bode.csv").mkdir()  # a directory named like an output: foreign
    code, _, err = _cli(capsys, "analyze", "--out", str(out))
    assert code == 2 and err.startswith("gpcpid: error: --out"), err
    assert (out / "notes.txt").read_text() == "keep" and (out / "bode.csv").is_dir()


def test_a_measurement_filter_flows_in(design):
    """A measurement filter on the channels (ChannelDesign.filter_tf) reaches every response:
    the Bode data (from the controller's coefficients) and the step (from the loop controller's
    state space) both still match python-control's loop built from the coefficients."""
    import dataclasses

    fd = dataclasses.replace(design, channels={
        ch: dataclasses.replace(cd, filter_tf=0.02) for ch, cd in design.channels.items()})
    w = r.analysis_grid(fd, n=200)
    fr = r.loop_frequency_response(fd, "sensor", w)
    ref_l = _ref_loop(fd, "sensor", w)
    # (the Tustin filter's zeros at z = -1: |L| ~ 1e-21 at the Nyquist frequency, rounding)
    np.testing.assert_allclose(fr.response, ref_l, rtol=RTOL, atol=1e-15 * np.max(abs(ref_l)))
    plain = r.loop_frequency_response(dataclasses.replace(design, channels={
        ch: dataclasses.replace(cd, filter_tf=0.0) for ch, cd in design.channels.items()}),
        "sensor", w)
    assert np.abs(fr.response[-1]) < 0.5 * np.abs(plain.response[-1])  # the filter acts
    st = r.step_response(fd, 2.0)
    one = control.ss([], [], [], [[1.0]], fd.Ts)
    b = _branches(fd)
    T = sum(v[1] for v in b.values()) * control.feedback(one, _sensor_ss(fd))
    ref = np.asarray(control.step_response(T, T=st.t).outputs).ravel()
    np.testing.assert_allclose(st.y, ref, rtol=0, atol=1e-6)


def test_cli_second_run_on_one_out_is_refused_at_once(capsys, tmp_path):
    """The lock on --out: while another command holds it, analyze stops at once with one line,
    before designing anything, and writes nothing."""
    import subprocess
    import sys
    import time

    hold = ("import sys, time; from gpcpid.files.outputs import OutputLock; "
            "OutputLock(sys.argv[1], 'analyze').acquire(); print('held', flush=True); "
            "time.sleep(60)")
    out = tmp_path / "o"
    holder = subprocess.Popen([sys.executable, "-c", hold, str(out)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = sorted(p.name for p in tmp_path.iterdir())
        t0 = time.perf_counter()
        code, _, err = _cli(capsys, "analyze", "--condition", "high", "--out", str(out))
        assert time.perf_counter() - t0 < 2.0  # refused before the design
        assert code == 2 and err.startswith("gpcpid: error: --out: in use"), err
        assert err.count("\n") == 1
        assert sorted(p.name for p in tmp_path.iterdir()) == before
    finally:
        holder.kill()
        holder.wait()


def test_disk_margin_is_a_guarantee_on_the_closed_loop_eigenvalues(design):
    """Independent of the frequency response: scaling the loop gain (both actuators'
    effectiveness, A1 and KA3) anywhere inside the disk-based gain range keeps the closed-loop
    eigenvalues inside the unit circle; far outside it they leave, and then the disk margin
    is 0 with null margins."""
    import dataclasses

    s = r.disk_margin_response(design).summary()

    def scaled(f):
        pl = design.plant
        return dataclasses.replace(design, plant=pl.replace(A1=pl.A1 * f, KA3=pl.KA3 * f))

    for f in (s["gain_lo"] * 1.001, 0.9, 1.1, s["gain_hi"] * 0.999):
        assert scaled(f).stable, f
    bad = scaled(10.0)
    assert not bad.stable
    dm = r.disk_margin_response(bad)
    assert dm.disk_margin == 0.0 and not dm.stable
    assert dm.summary() == {"alpha": 0.0, "w": None, "stable": False, "gain_lo": None,
                            "gain_hi": None, "gain_db": None, "phase_deg": None}


def test_bode_with_a_two_sample_delay():
    """Ts = 0.005 s: the 0.01 s delays are z^-2; manual weights (the paper's loop)."""
    d = design_autopilot(condition("low"), "both", Ts=0.005, R_fin=1000.0, R_thruster=10000.0)
    w = r.analysis_grid(d, n=300)
    for where in ("sensor", "thruster"):
        fr = r.loop_frequency_response(d, where, w)
        _close(fr.response, _ref_loop(d, where, w))
    assert w[-1] == pytest.approx(math.pi / 0.005, rel=1e-15)
