"""Trajectories (gpcpid.flight.trajectory, gpcpid trajectory): interpolation against
numpy.interp, the point-mass generator against closed forms and an independent fixed-step RK4,
the CSV reader's error cases, the command's exit-2 cases, and the paper flight through the
paper's three points."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gpcpid.cli import main
from gpcpid.errors import InputError
from gpcpid.flight.trajectory import (
    G0,
    Trajectory,
    generate_trajectory,
    read_trajectory,
    write_trajectory,
)
from gpcpid.plant.atmosphere import density, dynamic_pressure, speed_of_sound

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_flight.csv"
PAPER_CMD = ["trajectory", "--profile", "descent", "--h0", "48000", "--v0", "300", "--gamma",
             "-45", "--beta", "20000", "--thrust-accel", "0", "--h-end", "9000", "--dt", "0.1"]
# the paper's three conditions (qbar [Pa], speed [m/s], altitude [m]): PLAN of issue 20
PAPER_POINTS = ((128.0, 374.0, 45450.0), (6400.0, 697.0, 27630.0), (128000.0, 843.0, 11000.0))


# ----------------------------------------------------------------------------- interpolation
def _random_traj(seed: int = 1, altitude: bool = True) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 2.0, 40))])
    v = rng.uniform(50, 900, t.size)
    if not altitude:
        return Trajectory(t=t, qbar=rng.uniform(0, 1e5, t.size), speed=v)
    h = rng.uniform(0, 50000, t.size)
    return Trajectory(t=t, qbar=dynamic_pressure(h, v), speed=v, altitude=h)


def test_at_is_numpy_interp_between_rows():
    tr = _random_traj()
    rng = np.random.default_rng(2)
    x = np.sort(np.concatenate([rng.uniform(0, tr.duration, 500), tr.t, [0.0, tr.duration]]))
    q, v, h = tr.at(x)
    np.testing.assert_allclose(q, np.interp(x, tr.t, tr.qbar), rtol=0, atol=0)
    np.testing.assert_allclose(v, np.interp(x, tr.t, tr.speed), rtol=0, atol=0)
    np.testing.assert_allclose(h, np.interp(x, tr.t, tr.altitude), rtol=0, atol=0)
    # at the rows: the rows; half way: the mean of the neighbours
    np.testing.assert_array_equal(tr.at(tr.t)[0], tr.qbar)
    mid = 0.5 * (tr.t[3] + tr.t[4])
    assert tr.at(mid)[1] == pytest.approx(0.5 * (tr.speed[3] + tr.speed[4]), rel=1e-12)
    np.testing.assert_allclose(tr.mach, tr.speed / speed_of_sound(tr.altitude), rtol=1e-15)


def test_at_refuses_before_zero_and_after_the_end_unless_held():
    tr = _random_traj(altitude=False)
    assert tr.at([1.0])[2] is None
    with pytest.raises(InputError, match="times"):
        tr.at([-1e-9])
    with pytest.raises(InputError, match="last row"):
        tr.at([tr.duration + 1.0])
    q, v, _ = tr.at([tr.duration + 1.0, 1e6], hold=True)
    assert np.all(q == tr.qbar[-1]) and np.all(v == tr.speed[-1])


def test_sample_is_at_k_ts():
    tr = _random_traj()
    n = int(tr.duration / 0.01)
    for a, b in zip(tr.sample(0.01, n), tr.at(np.arange(n) * 0.01)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match="n"):
        tr.sample(0.01, 0)


@pytest.mark.parametrize("kw, field", [
    ({"t": [0.0, 1.0, 1.0]}, "t"), ({"t": [0.5, 1.0, 2.0]}, "t"),
    ({"qbar": [1.0, -1.0, 2.0]}, "qbar"), ({"speed": [1.0, 0.0, 2.0]}, "speed"),
    ({"speed": [1.0, 2.0]}, "speed"), ({"altitude": [0.0, 1e5, 0.0]}, "altitude"),
])
def test_trajectory_checks_its_arrays(kw, field):
    base = {"t": [0.0, 1.0, 2.0], "qbar": [1.0, 2.0, 3.0], "speed": [100.0, 200.0, 300.0]}
    with pytest.raises(InputError) as e:
        Trajectory(**{**base, **kw})
    assert e.value.field == field


def test_arrays_are_frozen():
    tr = _random_traj()
    with pytest.raises(ValueError):
        tr.qbar[0] = 1.0


# ----------------------------------------------------------------------------- generator
@pytest.mark.parametrize("profile, gamma, a_t", [("descent", -45.0, 0.0), ("descent", -90.0, 5.0),
                                                 ("glide", -3.0, 0.0), ("ascent", 30.0, 20.0),
                                                 ("ascent", 60.0, 0.0)])
def test_generator_without_drag_is_the_closed_form(profile, gamma, a_t):
    """beta = inf, constant gamma: V = V0 + (a_T - g0 sin gamma) t,
    h = h0 + sin(gamma) (V0 t + (a_T - g0 sin gamma) t^2 / 2)."""
    tr = generate_trajectory(profile, h0=20000.0, v0=300.0, gamma=gamma, beta=math.inf,
                             thrust_accel=a_t, duration=20.0, dt=0.5)
    s = math.sin(math.radians(gamma))
    acc = a_t - G0 * s
    t = tr.t
    np.testing.assert_allclose(tr.speed, 300.0 + acc * t, rtol=1e-10)
    np.testing.assert_allclose(tr.altitude, 20000.0 + s * (300.0 * t + 0.5 * acc * t * t),
                               rtol=1e-10)
    np.testing.assert_allclose(t, np.arange(41) * 0.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.qbar, 0.5 * density(tr.altitude) * tr.speed ** 2, rtol=1e-14)


def _rk4(h0: float, v0: float, gamma: float, beta: float, t_end: float, step: float
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An independent fixed-step RK4 of dV/dt = -qbar/beta - g0 sin(gamma), dh/dt = V sin(gamma)
    (no thrust), written here."""
    s = math.sin(math.radians(gamma))

    def f(y):
        q = 0.5 * float(density(y[1])) * y[0] ** 2
        return np.array([-q / beta - G0 * s, y[0] * s])

    n = round(t_end / step)
    ys = np.empty((n + 1, 2))
    ys[0] = (v0, h0)
    for k in range(n):
        y = ys[k]
        k1 = f(y)
        k2 = f(y + 0.5 * step * k1)
        k3 = f(y + 0.5 * step * k2)
        k4 = f(y + step * k3)
        ys[k + 1] = y + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(n + 1) * step, ys[:, 0], ys[:, 1]


def test_generator_matches_an_independent_rk4_with_drag():
    tr = generate_trajectory("descent", h0=48000.0, v0=300.0, gamma=-45.0, beta=20000.0,
                             duration=60.0, dt=1.0)
    t, v, h = _rk4(48000.0, 300.0, -45.0, 20000.0, 60.0, 0.02)
    k = np.searchsorted(t, tr.t - 1e-9)
    np.testing.assert_allclose(t[k], tr.t, atol=1e-9)
    np.testing.assert_allclose(tr.speed, v[k], rtol=1e-7)
    np.testing.assert_allclose(tr.altitude, h[k], rtol=1e-9)


def test_generator_stops_at_the_final_altitude_and_glides_to_equilibrium():
    tr = generate_trajectory("descent", h0=20000.0, v0=300.0, gamma=-30.0, beta=5000.0,
                             h_end=5000.0, dt=0.25)
    assert tr.altitude[-1] == 5000.0 and np.all(tr.altitude[:-1] > 5000.0)
    assert np.all(np.diff(tr.t)[:-1] == pytest.approx(0.25, abs=1e-12))
    gl = generate_trajectory("glide", h0=10000.0, v0=250.0, gamma=-5.0, beta=2000.0,
                             duration=600.0, dt=1.0)
    # the glide's speed tends to where drag balances gravity's along-path part
    q_eq = -2000.0 * G0 * math.sin(math.radians(-5.0))
    assert gl.qbar[-1] == pytest.approx(q_eq, rel=0.05)


@pytest.mark.parametrize("kw, field", [
    ({"profile": "dive"}, "profile"), ({"gamma": 10.0}, "gamma"),
    ({"profile": "ascent", "gamma": -10.0}, "gamma"),
    ({"profile": "glide", "gamma": -30.0}, "gamma"),
    ({"profile": "glide", "gamma": -3.0, "thrust_accel": 1.0}, "thrust_accel"),
    ({"h_end": 50000.0}, "h_end"), ({"beta": -1.0}, "beta"), ({"dt": 0.0}, "dt"),
    ({"v0": 0.0}, "v0"), ({"h0": 1e6}, "h0"), ({"duration": 1e6}, "duration"),
    ({"profile": "ascent", "gamma": 80.0, "thrust_accel": 50.0}, "duration"),
    ({"profile": "ascent", "gamma": 80.0, "h_end": 70000.0}, "thrust_accel"),
])
def test_generator_refuses_bad_profiles(kw, field):
    with pytest.raises(InputError) as e:
        generate_trajectory(**kw)
    assert e.value.field == field


# ----------------------------------------------------------------------------- files
def test_write_read_round_trip_exact(tmp_path):
    tr = _random_traj()
    p = write_trajectory(tr, tmp_path / "t.csv")
    back = read_trajectory(p)
    for name in ("t", "qbar", "speed", "altitude", "mach"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert p.read_text().splitlines()[0] == "t,qbar,speed,altitude,mach"
    assert oct(os.stat(p).st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_reader_altitude_columns_order_extras_and_comments(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("# my flight\nspeed , t,altitude,phase,alpha\n300,0,30000,boost,1.5\n\n"
                 "310,1.5,29000,coast,2\n")
    tr = read_trajectory(p)
    np.testing.assert_array_equal(tr.t, [0.0, 1.5])
    np.testing.assert_allclose(tr.qbar, dynamic_pressure([30000.0, 29000.0], [300.0, 310.0]),
                               rtol=1e-15)
    assert list(tr.extra["phase"]) == ["boost", "coast"]
    np.testing.assert_array_equal(tr.extra["alpha"], [1.5, 2.0])
    q = dynamic_pressure(30000.0, 300.0)
    p.write_text(f"t,qbar,speed,altitude\n0,{float(q) * 1.04!r},300,30000\n")
    assert read_trajectory(p).qbar[0] == pytest.approx(float(q) * 1.04)


_GOOD = "t,qbar,speed\n0,100,300\n1,200,310\n"
READ_ERRORS = [
    # (file text or None for a missing file / "DIR" for a directory, field, a word of the message)
    (None, "trajectory", "not found"),
    ("DIR", "trajectory", "directory"),
    ("", "trajectory", "empty"),
    ("# only a comment\n\n", "trajectory", "empty"),
    ("t,qbar,speed\n", "trajectory", "data row"),
    ("qbar,speed\n100,300\n", "trajectory.header", "missing: t"),
    ("t,qbar\n0,100\n", "trajectory.header", "missing: speed"),
    ("t,speed,mach\n0,300,1\n", "trajectory.header", "qbar or altitude"),
    ("t,qbar,speed,qbar\n0,1,2,3\n", "trajectory.header", "once"),
    ("t,,speed,qbar\n0,1,2,3\n", "trajectory.header", "no name"),
    ("t,qbar,speed\n0,100,300\n1,200\n", "trajectory.row", "line 3"),
    ("t,qbar,speed\n0.5,100,300\n1,200,310\n", "trajectory.t", "exactly 0"),
    ("t,qbar,speed\n0,100,300\n1,200,310\n1,200,310\n", "trajectory.t", "line 4"),
    ("t,qbar,speed\n0,100,300\n2,200,310\n1,200,310\n", "trajectory.t", "increase"),
    ("t,qbar,speed\n0,-100,300\n", "trajectory.qbar", ">= 0"),
    ("t,qbar,speed\n0,abc,300\n", "trajectory.qbar", "line 2"),
    ("t,qbar,speed\n0,100,0\n", "trajectory.speed", "> 0"),
    ("t,qbar,speed\n0,100,nan\n", "trajectory.speed", "finite"),
    ("t,qbar,speed\n0,100,inf\n", "trajectory.speed", "finite"),
    ("t,qbar,speed\nx,100,300\n", "trajectory.t", "time"),
    ("t,altitude,speed\n0,90000,300\n", "trajectory.altitude", "ICAO"),
    ("t,altitude,speed\n0,30000,300\n1,20000,-5\n", "trajectory.speed", "line 3"),
    ("t,qbar,speed,altitude\n0,5000,300,30000\n", "trajectory.qbar", "5 %"),
    ("t,altitude,speed,mach\n0,30000,300,3.0\n", "trajectory.mach", "5 %"),
    (b"t,qbar,speed\n0,1\xff,300\n", "trajectory", "UTF-8"),
]


@pytest.mark.parametrize("text, field, word", READ_ERRORS)
def test_reader_errors_name_the_field(tmp_path, text, field, word):
    p = tmp_path / "f.csv"
    if text == "DIR":
        p.mkdir()
    elif isinstance(text, bytes):
        p.write_bytes(text)
    elif text is not None:
        p.write_text(text)
    with pytest.raises(InputError) as e:
        read_trajectory(p)
    msg = str(e.value)
    assert e.value.field == field, msg
    assert word in msg and "\n" not in msg, msg


def test_reader_accepts_the_good_file(tmp_path):
    (tmp_path / "g.csv").write_text(_GOOD)
    tr = read_trajectory(tmp_path / "g.csv")
    assert tr.altitude is None and tr.mach is None and len(tr) == 2


# ----------------------------------------------------------------------------- the command
CLI_ERRORS = [
    (["--profile", "dive"], "--profile"),
    (["--gamma", "10"], "--gamma"),
    (["--profile", "glide", "--thrust-accel", "2"], "--thrust-accel"),
    (["--h-end", "60000"], "--h-end"),
    (["--beta", "-3"], "--beta"),
    (["--dt", "0"], "--dt"),
    (["--h0", "abc"], "--h0"),
    (["--v0", "nan"], "--v0"),
    (["--profile", "ascent", "--gamma", "80", "--thrust-accel", "50"], "--duration"),
]


@pytest.mark.parametrize("args, flag", CLI_ERRORS)
def test_cli_bad_input_exit_2_one_line_nothing_written(tmp_path, args, flag):
    out = tmp_path / "t.csv"
    r = CliRunner().invoke(main, ["trajectory", *args, "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpcpid: error: ") and flag in lines[0], \
        r.output
    assert sorted(os.listdir(tmp_path)) == []


def test_cli_output_rule(tmp_path):
    foreign = tmp_path / "mine.csv"
    foreign.write_text("a,b\n1,2\n")
    cases = [str(tmp_path / "missing" / "t.csv"), str(tmp_path), str(tmp_path / "t.txt"),
             str(foreign), str(tmp_path / "a\nb.csv")]
    (tmp_path / "d.csv").mkdir()
    cases.append(str(tmp_path / "d.csv"))
    for out in cases:
        r = CliRunner().invoke(main, ["trajectory", "--duration", "5", "--out", out])
        assert r.exit_code == 2 and r.output.startswith("gpcpid: error: --out"), (out, r.output)
    assert foreign.read_text() == "a,b\n1,2\n"
    # its own previous output is replaced
    out = tmp_path / "t.csv"
    for dur in ("5", "3"):
        r = CliRunner().invoke(main, ["trajectory", "--duration", dur, "--dt", "1", "--out",
                                      str(out)])
        assert r.exit_code == 0, r.output
    assert read_trajectory(out).duration == 3.0
    assert sorted(os.listdir(tmp_path)) == ["d.csv", "mine.csv", "t.csv"]  # no lock, no temp


# ----------------------------------------------------------------------------- the paper flight
@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "paper_flight.csv"
    r = CliRunner().invoke(main, [*PAPER_CMD, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return read_trajectory(out)


def test_the_shipped_paper_flight_is_the_documented_command(paper):
    shipped = read_trajectory(PAPER)
    for name in ("t", "qbar", "speed", "altitude", "mach"):
        np.testing.assert_allclose(getattr(shipped, name), getattr(paper, name), rtol=1e-9)
    doc = (ROOT / "docs" / "flight.md").read_text()
    assert "gpcpid " + " ".join(PAPER_CMD) + " --out examples/paper_flight.csv" in doc


def test_the_paper_flight_passes_the_papers_three_points():
    tr = read_trajectory(PAPER)
    assert np.all(np.diff(tr.qbar) > 0)  # qbar rises through the dive: each point is passed once
    for q, v, h in PAPER_POINTS:
        t = float(np.interp(q, tr.qbar, tr.t))
        qq, vv, hh = tr.at(t)
        assert float(qq) == pytest.approx(q, rel=1e-9)
        assert float(vv) == pytest.approx(v, rel=0.02), (q, float(vv))
        assert float(hh) == pytest.approx(h, rel=0.01), (q, float(hh))
    assert tr.altitude[0] == 48000.0 and tr.altitude[-1] == 9000.0
    assert tr.speed[0] == 300.0
