"""Reference / disturbance signals and the scenario schema."""

from __future__ import annotations

import numpy as np
import pytest

from gpcpid.errors import InputError
from gpcpid.plant.perturb import perturb
from gpcpid.scenarios import Scenario, build_simulation, parse_scenario
from gpcpid.sim.signals import Disturbances, Ramp, Square, Step, TableReference, parse_reference

T = np.arange(0, 1001) * 0.01


def test_reference_shapes():
    assert np.all(parse_reference("step:20").sample(T) == 20.0)
    s = parse_reference("step:-5:2.5").sample(T)
    assert s[249] == 0.0 and s[250] == -5.0  # the sample at the start time is on
    r = parse_reference("ramp:0.5:1").sample(T)
    assert r[100] == 0.0 and r[300] == pytest.approx(1.0)
    q = parse_reference("square:3:4").sample(T)
    assert q[0] == 3.0 and q[199] == 3.0 and q[200] == -3.0 and q[400] == 3.0
    assert parse_reference(7) == Step(7.0)
    assert isinstance(parse_reference("ramp:1"), Ramp)
    assert isinstance(parse_reference("square:1:2"), Square)


def test_csv_reference_is_interpolated(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("t,reference\n0,0\n2,10\n4,10\n")
    ref = parse_reference(f"csv:{p}")
    assert isinstance(ref, TableReference)
    v = ref.sample(np.array([0.0, 1.0, 3.0, 9.0]))
    assert np.allclose(v, [0.0, 5.0, 10.0, 10.0])
    for text, needle in (("a,b\n1,2\n", "header"), ("t,reference\n0,x\n", "line 2"),
                         ("t,reference\n1,0\n0,1\n", "increasing")):
        p.write_text(text)
        with pytest.raises(InputError, match=needle):
            parse_reference(f"csv:{p}")
    with pytest.raises(InputError, match="not found"):
        parse_reference(f"csv:{tmp_path / 'missing.csv'}")


@pytest.mark.parametrize("bad", ["sine:1", "step:", "step:a", "square:1", "ramp:1:2:3", ""])
def test_bad_references(bad):
    with pytest.raises(InputError, match="reference"):
        parse_reference(bad)


def test_disturbances():
    d = Disturbances.paper().sample(np.arange(0, 20001) * 0.01)
    assert d[9999].tolist() == [0.0, 0.0, 0.0] and d[10000].tolist() == [1.0, 0.3, 0.0]
    with pytest.raises(InputError, match=r"disturbance\.fin_start"):
        Disturbances(fin=1.0, fin_start=-1.0)


def test_perturb():
    from gpcpid.plant import condition

    p = perturb(condition("high"), A2=0.13, thruster_w=50.0, thruster_eta=0.5, sensor_xi=0.8)
    assert (p.A2, p.thruster.w, p.thruster.eta, p.sensor.xi) == (0.13, 50.0, 0.5, 0.8)
    with pytest.raises(InputError, match="fin_speed"):
        perturb(p, fin_speed=1.0)


def test_scenario_schema_and_build():
    sc = parse_scenario({"plant": {"condition": "middle", "fin": {"limit": 8.0}},
                         "perturb": {"A1_factor": 1.3, "fin_delay": 0.015},
                         "controller": {"gains": {"fin": {"kp": 1, "ki": 0.1, "kd": 0.2},
                                                  "thruster": {"kp": 1, "ki": 0, "kd": 0}},
                                        "rate_limit_fin": 100.0},
                         "simulation": {"duration": 5, "reference": "ramp:1"},
                         "disturbance": {"paper": True}})
    b = build_simulation(sc)
    assert b["design"] is None and b["plant"].A1 == pytest.approx(1.3)
    assert b["plant"].fin.delay == 0.015 and b["design_plant"].fin.limit == 8.0
    assert b["controllers"]["fin"].rate_limit == 100.0
    assert b["kwargs"]["disturbances"] == Disturbances.paper()
    assert Scenario().with_overrides(**{"design.p": 40}).design.p == 40
    with pytest.raises(InputError, match=r"perturb\.A1"):
        build_simulation(parse_scenario({"perturb": {"A1": 1.0, "A1_factor": 1.1}}))
    with pytest.raises(InputError, match=r"controller\.gains\.thruster"):
        build_simulation(parse_scenario({"controller": {"gains": {"fin": {"kp": 1, "ki": 0,
                                                                          "kd": 0}}}}))
    with pytest.raises(InputError, match=r"simulation\.seed"):
        parse_scenario({"simulation": {"seed": -1}})


@pytest.mark.parametrize("name", ["gpcpid.sim.signals", "gpcpid.sim.simulate",
                                  "gpcpid.plant.perturb"])
def test_docstring_examples(name):
    import doctest
    import importlib

    res = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert res.failed == 0 and res.attempted > 0
