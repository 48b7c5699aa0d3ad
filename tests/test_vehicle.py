"""The vehicle (gpcpid.plant.vehicle) and its file (gpcpid.plant.vehicle_file): the paper's
vehicle reproduces the three conditions exactly, the coefficients against a hand computation
of eq. 2-3, 9 with an independent atmosphere (ambiance directly), linearity in qbar, and the
library's errors (issue 20, deliverables 1 and 6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from ambiance import Atmosphere
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcpid.errors import InputError
from gpcpid.plant import CONDITIONS, FlightPoint, Table, Vehicle, condition, from_physical
from gpcpid.plant.roll import Actuator, Sensor
from gpcpid.plant.vehicle_file import load_vehicle

PAPER = Path(__file__).resolve().parent.parent / "examples" / "paper_vehicle.toml"


@pytest.fixture(scope="module")
def paper():
    return load_vehicle(PAPER)


def _vehicle(**kw):
    base = dict(name="t", S=0.05, d=0.2, Ixx=6.0, Cl_delta_a=0.1, Cl_p=-3.0, arm=0.3,
                force_gain=9.0, fin=Actuator(60.0, 0.6, 0.01, 10.0, name="fin"),
                thruster=Actuator(70.0, 0.75, 0.01, 3.0, name="thruster"), sensor=Sensor(),
                sensor_noise=0.09, Ts=0.01, points=(("p", FlightPoint(1000.0, 300.0)),))
    base.update(kw)
    return Vehicle(**base)


def test_paper_vehicle_gives_the_three_conditions_exactly(paper):
    assert paper.point_names == ("high", "middle", "low")
    assert paper.Ts == 0.01 and paper.sensor_noise == 0.09
    for name in CONDITIONS:
        p = paper.plant_at(name)
        assert (p.A1, p.A2, p.KA3) == CONDITIONS[name]  # exact, not approximate
        assert p == condition(name)  # actuators, sensor and name: Tables 1-2's


def test_paper_design_same_gains_as_the_condition(paper):
    from gpcpid.gpc.autopilot import design_autopilot

    a = design_autopilot(paper.plant_at("high"), "both").to_dict()
    b = design_autopilot(condition("high"), "both").to_dict()
    assert a == b


def test_coefficients_between_nodes_by_hand(paper):
    """Between the altitude nodes: Cl_p interpolated linearly, eq. 2-3 and 9 by hand."""
    qbar, V, h = 3000.0, 600.0, 20000.0
    x, y = (11000.0, 27630.0, 45450.0), (-26.976, -44.608000000000004, -1198.4)
    clp = y[0] + (h - x[0]) / (x[1] - x[0]) * (y[1] - y[0])
    A1, A2, KA3 = paper.coefficients(qbar, V, h)
    assert float(A1) == pytest.approx(qbar * 0.0625 * 0.25 * 0.08 / 8.0, rel=1e-14)
    assert float(A2) == pytest.approx(-qbar * 0.0625 * 0.25**2 * clp / (2 * V * 8.0),
                                      rel=1e-13)
    assert float(KA3) == 0.35
    # outside the nodes the end values are held
    _, A2hi, _ = paper.coefficients(qbar, V, 60000.0)
    assert float(A2hi) == pytest.approx(qbar * 0.0625 * 0.0625 * 1198.4 / (2 * V * 8), rel=1e-14)
    # no altitude: the altitude of the density 2 qbar / V^2 (ambiance's inverse, directly)
    h0 = float(Atmosphere.from_density(np.array([2 * qbar / V**2])).h[0])
    assert float(paper.coefficients(qbar, V)[1]) == pytest.approx(
        float(paper.coefficients(qbar, V, h0)[1]), rel=1e-9)


def test_mach_table_uses_the_speed_of_sound():
    tab = Table("mach", (0.5, 2.0, 4.0), (0.2, 0.1, 0.05))
    v = _vehicle(Cl_delta_a=tab)
    qbar, V, h = 5000.0, 500.0, 15000.0  # Mach 1.69: between the first two nodes
    mach = V / float(Atmosphere(np.array([h])).speed_of_sound[0])
    assert 0.5 < mach < 2.0
    cld = 0.2 + (mach - 0.5) / 1.5 * (0.1 - 0.2)
    A1, A2, KA3 = v.coefficients(qbar, V, h)
    assert float(A1) == pytest.approx(qbar * 0.05 * 0.2 * cld / 6.0, rel=1e-12)
    assert float(A2) == pytest.approx(qbar * 0.05 * 0.04 * 3.0 / (2 * V * 6.0), rel=1e-14)
    assert float(KA3) == pytest.approx(9.0 * 0.3 / 6.0, rel=1e-15)


def test_vectorised_equals_pointwise_and_from_physical(paper):
    q = np.array([128.0, 900.0, 6400.0, 50000.0])
    V = np.array([374.5, 450.0, 697.0, 800.0])
    h = np.array([45450.0, 33000.0, 27630.0, 15000.0])
    A1, A2, KA3 = paper.coefficients(q, V, h)
    assert A1.shape == A2.shape == KA3.shape == (4,)
    for i in range(4):
        clp = float(paper.Cl_p(altitude=h[i]))
        ref = from_physical(qbar=q[i], S=0.0625, d=0.25, V=V[i], Ixx=8.0, Cl_omega=clp,
                            Cl_delta_a=0.08, arm=0.35, force_gain=8.0)
        assert (A1[i], A2[i], KA3[i]) == (ref.A1, ref.A2, ref.KA3)  # same expression order


@settings(max_examples=40, deadline=None)
@given(q1=st.floats(1.0, 2e5), q2=st.floats(1.0, 2e5), c=st.floats(0.01, 100.0),
       V=st.floats(100.0, 2000.0), h=st.floats(0.0, 60000.0))
def test_A1_linear_in_qbar_at_fixed_mach_and_altitude(q1, q2, c, V, h):
    v = _vehicle(Cl_delta_a=Table("mach", (0.5, 3.0, 6.0), (0.2, 0.12, 0.07)),
                 Cl_p=Table("altitude", (0.0, 30000.0), (-2.0, -9.0)))
    a1 = float(v.coefficients(q1, V, h)[0])
    a2 = float(v.coefficients(q2, V, h)[0])
    assert float(v.coefficients(c * q1, V, h)[0]) == pytest.approx(c * a1, rel=1e-12)
    assert float(v.coefficients(q1 + q2, V, h)[0]) == pytest.approx(a1 + a2, rel=1e-12)


def test_from_physical_requires_every_parameter():
    with pytest.raises(TypeError, match="arm"):
        from_physical(qbar=1e3, S=0.05, d=0.25, V=300, Ixx=10, Cl_omega=-2.0,
                      Cl_delta_a=0.004, force_gain=10.0)
    with pytest.raises(TypeError, match="force_gain"):
        from_physical(qbar=1e3, S=0.05, d=0.25, V=300, Ixx=10, Cl_omega=-2.0,
                      Cl_delta_a=0.004, arm=0.35)


@pytest.mark.parametrize("kw, field", [
    (dict(S=-1.0), "S"), (dict(Ixx=math.nan), "Ixx"), (dict(Ts=0.0), "Ts"),
    (dict(points=()), "points"), (dict(rate_limit_fin=-5.0), "rate_limit_fin"),
    (dict(Cl_p=math.inf), "Cl_p"),
])
def test_vehicle_refuses_bad_fields(kw, field):
    with pytest.raises(InputError) as e:
        _vehicle(**kw)
    assert e.value.field == field


def test_table_and_point_errors(paper):
    with pytest.raises(InputError, match="strictly increasing"):
        Table("altitude", (1.0, 1.0), (2.0, 3.0))
    with pytest.raises(InputError, match="axis"):
        Table("alpha", (1.0,), (2.0,))
    with pytest.raises(InputError) as e:
        paper.point("nope")
    assert e.value.field == "point"
    with pytest.raises(InputError) as e:
        paper.coefficients(-1.0, 300.0, 1000.0)
    assert e.value.field == "qbar"
    with pytest.raises(InputError) as e:
        paper.coefficients(100.0, 300.0, 1e6)
    assert e.value.field == "altitude"


def test_docstring_examples():
    import doctest

    import gpcpid.plant.vehicle as mod

    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0
