"""The along-flight analysis (gpcpid.flight.along): at a frozen plant its numbers are those of
the single-point analysis (gpc.verify's exact check, the design's margins, analyze); the
scheduling rate against closed forms and a finite difference written here; the sample
selection; the table and the figures."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from gpcpid.analysis.specification import LoopSpecification
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.errors import InputError
from gpcpid.flight.along import (
    MAX_POINTS,
    along_flight,
    analysis_indices,
    node_indices,
    scheduling_rate,
    write_along_csv,
)
from gpcpid.gpc.verify import N_DENSE
from gpcpid.plant import condition, from_physical

TS = 0.01


@pytest.fixture(scope="module")
def design():
    from gpcpid.gpc.autopilot import design_autopilot

    return design_autopilot(condition("middle"))  # the library's default design


@pytest.fixture(scope="module")
def frozen(design):
    """Three samples of a frozen flight at the design's own condition, on the exact check's
    grid (N_DENSE points): every number must be the single-point analysis'."""
    spec = design.specification
    assert spec is not None
    plants = [design.plant] * 3
    return along_flight(plants, design.pids(), design.Ts, times=[0.0, 0.01, 0.02], spec=spec,
                        n_grid=N_DENSE)


def test_frozen_margins_are_the_exact_checks(design, frozen):
    chk = design.check
    assert chk is not None
    assert frozen.breaks == ("sensor", "fin", "thruster")
    for where, (g, p) in chk.margins.items():
        np.testing.assert_allclose(frozen.gm_db[where], g, rtol=1e-9)
        np.testing.assert_allclose(frozen.pm_deg[where], p, rtol=1e-9)
    assert np.all(frozen.stable) == design.stable is True
    np.testing.assert_allclose(frozen.ms, chk.ms, rtol=2e-4)
    if chk.spec.noise_active:
        np.testing.assert_allclose(frozen.noise, chk.noise_share, rtol=1e-9)
    met = chk.met()
    for name, ok in frozen.meets.items():
        assert np.all(ok == met[name]), name


def test_frozen_numbers_are_the_designs_margins_and_analysis(design, frozen):
    """Against the refined (brentq, exact-response) margins of AutopilotDesign.margins() and
    the analyze module's sensitivity peak and disk margin."""
    from gpcpid.analyze.responses import disk_margin_response, sensitivity_response

    m = design.margins()
    for where, key in (("sensor", "loop"), ("fin", "fin"), ("thruster", "thruster")):
        exact = m[key]
        gm = min(exact["gain_upper_db"], -exact["gain_lower_db"])
        np.testing.assert_allclose(frozen.gm_db[where], gm, rtol=1e-3)
        np.testing.assert_allclose(frozen.pm_deg[where], exact["phase_deg"], rtol=1e-3)
        np.testing.assert_allclose(frozen.disk[where], exact["disk"]["alpha"], rtol=1e-3)
        assert frozen.disk[where][0] == pytest.approx(
            disk_margin_response(design, where).disk_margin, rel=1e-3)
    assert frozen.ms[0] == pytest.approx(sensitivity_response(design).ms, rel=2e-4)
    assert frozen.wc[0] == pytest.approx(design.loop_crossover(), rel=1e-3)


def test_a_changing_flight_sample_by_sample(design):
    """Each analysed sample of a flight is the analysis of its plant alone (nothing leaks
    between samples), and the gains of the design frozen on a plant with 20x the fin
    effectiveness miss the specification there."""
    pl = [design.plant.replace(A1=a) for a in (1.0, 3.0, 20.0)]
    spec = design.specification
    a = along_flight(pl, design.pids(), TS, times=[0.0, 1.0, 2.0], spec=spec)
    for k, p in enumerate(pl):
        b = along_flight([p], design.pids(), TS, times=[0.0], spec=spec)
        for x, y in ((a.ms, b.ms), (a.pm_deg["fin"], b.pm_deg["fin"]), (a.disk["sensor"],
                                                                       b.disk["sensor"])):
            np.testing.assert_array_equal(x[k], y[0])
    assert a.passes[0] and not a.passes[2]
    assert a.stable[0] and np.isfinite(a.ms[0]) and np.isfinite(a.gm_db["sensor"][0])


# ----------------------------------------------------------------------------- scheduling rate
def _physical_flight(n: int = 201, dt: float = 0.05):
    """qbar = q0 exp(t / tau), V = V0 + c t: d ln A1/dt = 1/tau, dA2/dt = A2 (1/tau - c/V)."""
    t = np.arange(n) * dt
    tau, c = 4.0, 12.0
    q = 500.0 * np.exp(t / tau)
    V = 400.0 + c * t
    plants = [from_physical(qbar=float(qq), S=0.0625, d=0.25, V=float(v), Ixx=8.0,
                            Cl_omega=-40.0, Cl_delta_a=0.08, arm=0.35, force_gain=8.0)
              for qq, v in zip(q, V)]
    return t, plants, tau, c, V


def test_scheduling_rate_against_the_closed_form_and_a_finite_difference():
    t, plants, tau, c, V = _physical_flight()
    r = scheduling_rate(plants, t)
    np.testing.assert_allclose(r.rate_A1, 1.0 / tau, rtol=1e-4)
    np.testing.assert_allclose(r.rate_A2, r.A2 * np.abs(1.0 / tau - c / V), rtol=1e-4)
    np.testing.assert_array_equal(r.rate_KA3, 0.0)  # a constant does not move
    # d ln G(j wc)/dt of G = A1 / (s (s + A2)) by a central difference of the log response
    wc = np.full(t.size, 2.0)
    G = r.A1 / (1j * wc * (1j * wc + r.A2))
    fd = np.abs(np.diff(np.log(G))[1:] + np.diff(np.log(G))[:-1]) / (2 * (t[1] - t[0]))
    got = r.plant_rate(wc, ("fin",))
    np.testing.assert_allclose(got[1:-1], fd, rtol=1e-4)
    # the thruster's KA3 does not move: its response moves only through A2
    G3 = r.KA3 / (1j * wc * (1j * wc + r.A2))
    fd3 = np.abs(np.log(G3[2:]) - np.log(G3[:-2])) / (2 * (t[1] - t[0]))
    np.testing.assert_allclose(r.plant_rate(wc, ("thruster",))[1:-1], fd3, rtol=1e-4)
    assert np.all(r.plant_rate(wc, ("fin", "thruster")) >= got)


def test_the_ratio_is_the_plant_rate_over_the_crossover():
    t, plants, *_ = _physical_flight(n=5, dt=0.5)
    pid = {"fin": DiscretePid(PidGains(kp=1.0, ki=0.2, kd=0.3, tf=0.02), TS)}
    a = along_flight(plants, pid, TS, times=t)
    assert a.breaks == ("sensor",) and np.all(np.isfinite(a.wc))
    np.testing.assert_allclose(a.ratio, a.rate.plant_rate(a.wc, ("fin",)) / a.wc, rtol=1e-15)


# ----------------------------------------------------------------------------- samples
def test_analysis_indices_stride_nodes_and_last():
    assert analysis_indices(MAX_POINTS).tolist() == list(range(MAX_POINTS))
    idx = analysis_indices(10000)
    assert idx.size <= MAX_POINTS + 1 and idx[0] == 0 and idx[-1] == 9999
    assert set(np.diff(idx)) <= {25, 24}  # ceil(10000 / 400) = 25, and the last sample
    idx = analysis_indices(10000, stride=100, nodes=[7, 4321])
    assert {0, 7, 100, 4321, 9999} <= set(idx.tolist()) and idx.size == 103
    with pytest.raises(InputError):
        analysis_indices(10, nodes=[10])
    with pytest.raises(InputError):
        analysis_indices(10, stride=0)


def test_node_indices_nearest_to_each_crossing():
    q = np.array([1.0, 2.0, 4.0, 8.0, 16.0, 8.0])
    assert node_indices(q, [3.9, 10.0, 16.0]).tolist() == [2, 3, 4, 5]
    assert node_indices(q, [100.0]).tolist() == []


def test_along_flight_refuses_bad_input(design):
    p = design.plant
    pids = design.pids()
    cases = [
        (([], pids, TS), {"times": []}, "plants"),
        (([p, p], [pids], TS), {"times": [0, 1]}, "controllers"),
        (([p, p], pids, TS), {"times": [1, 0]}, "times"),
        (([p], {"fin": "pid"}, TS), {"times": [0]}, "controllers.fin"),
        (([p], pids, 0.02), {"times": [0]}, "controllers.fin.Ts"),
        (([p, p], [pids, {"fin": pids["fin"]}], TS), {"times": [0, 1]}, "controllers[1]"),
        (([p], pids, TS), {"times": [0], "spec": {"ms": 1.6}}, "spec"),
    ]
    for args, kw, field in cases:
        with pytest.raises(InputError) as e:
            along_flight(*args, **kw)
        assert e.value.field == field, (field, str(e.value))


# ----------------------------------------------------------------------------- table, figures
def test_table_csv_and_figures(design, frozen, tmp_path):
    df = frozen.to_frame()
    assert list(df.columns[:9]) == ["t", "sample", "A1", "A2", "KA3", "stable", "ms", "mt", "wc"]
    assert {"gm_db_fin", "pm_deg_thruster", "disk_sensor", "ratio", "passes"} <= set(df.columns)
    p = write_along_csv(frozen, tmp_path / "along.csv")
    rows = list(csv.DictReader(p.open()))
    assert len(rows) == 3 and float(rows[1]["ms"]) == frozen.ms[1]
    assert rows[0]["passes"] == str(int(frozen.passes[0]))
    s = frozen.summary()
    assert s["ms_max"] == pytest.approx(float(frozen.ms.max())) and s["samples"] == 3
    from gpcpid.flight.plots import along_figure, scheduling_rate_figure

    along_figure(frozen, tmp_path / "along.png")
    t, plants, *_ = _physical_flight(n=4, dt=0.5)
    a = along_flight(plants, {"fin": DiscretePid(PidGains(kp=1.0, ki=0.2, kd=0.3), TS)}, TS,
                     times=t, spec=LoopSpecification(ms=1.6, margins="mil"))
    scheduling_rate_figure(a, tmp_path / "rate.png")
    along_figure(a, tmp_path / "along2.png")
    assert all((tmp_path / f).stat().st_size > 1000 for f in ("along.png", "rate.png",
                                                               "along2.png"))
    assert math.isfinite(float(a.ratio.max()))
