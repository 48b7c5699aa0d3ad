"""The defaults give loops that are stable on the FULL-order plant (actuators, sensor, delays)
for every condition, every actuator set, (p, m) in {(30, 6), (80, 4)} and R in [1, 1e4]:
closed-loop eigenvalue test of the exact sampled-data loop."""

import numpy as np
import pytest

from gpcpid import condition
from gpcpid.gpc.autopilot import design_autopilot

R_GRID = [1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 3e3, 1e4]


@pytest.mark.parametrize("cond", ["high", "middle", "low"])
@pytest.mark.parametrize(("p", "m"), [(30, 6), (80, 4)])
def test_defaults_stable_on_full_order_plant(cond, p, m):
    plant = condition(cond)
    worst = 0.0
    for R in R_GRID:
        for act in ("fin", "thruster", "both"):
            d = design_autopilot(plant, act, p=p, m=m, R_fin=R, R_thruster=R)
            rho = d.spectral_radius
            assert rho < 1.0, (cond, p, m, R, act, rho)
            worst = max(worst, rho)
        # unequal weights for the pair
        d = design_autopilot(plant, "both", p=p, m=m, R_fin=R, R_thruster=1e4 / R)
        assert d.spectral_radius < 1.0
    assert worst < 1.0


def test_absolute_heavy_integral_weight_can_destabilise():
    """The issue's warning, shown: an un-normalised Q with a heavy integral weight gives
    gains that are unstable on the plant (why the default normalises Q)."""
    d = design_autopilot(condition("low"), "fin", p=30, m=6, R_fin=1.0, q_scale="absolute",
                         Q=np.diag([0.0, 1e3, 10.0]))
    assert d.spectral_radius > 1.0


def test_design_margins_exist_and_positive():
    """The loop broken at the sensor has positive margins; each actuator's broken loop (the
    other closed) carries the closed loop's verdict and finite margins. With the paper's
    manual weights every margin is positive (the loop each actuator sees is open-loop
    stable there)."""
    import math

    d = design_autopilot(condition("high"), "both")
    mg = d.margins()
    assert mg["loop"]["stable"] is True
    assert mg["loop"]["phase_deg"] > 0 and mg["loop"]["delay_s"] > 0
    assert mg["loop"]["gain_upper_db"] > 0
    for key in ("fin", "thruster"):
        assert mg[key]["stable"] is True
        assert all(math.isfinite(mg[key][k]) for k in ("phase_deg", "delay_s"))
    dm = design_autopilot(condition("high"), "both", weights="manual")
    mgm = dm.margins()
    for key in ("fin", "thruster", "loop"):
        assert mgm[key]["phase_deg"] > 0
        assert mgm[key]["gain_db"] > 0
        assert mgm[key]["delay_s"] > 0


@pytest.mark.parametrize("cond", ["high", "low"])
def test_closed_loop_poles_match_python_control_feedback(cond):
    """Independent reference: python-control c2d of the channel, the 10 ms delay as z^-1,
    feedback with Cy(z); the dominant closed-loop poles agree."""
    import control

    d = design_autopilot(condition(cond), "thruster")
    G, L = d.plant.channel("thruster")
    assert L == pytest.approx(d.Ts)
    Gd = control.c2d(control.ss(G), d.Ts, "zoh") * control.tf([1], [1, 0], d.Ts)
    _, (ny, dy) = d.channels["thruster"].controller_coefficients()
    cl = control.feedback(Gd, control.tf(ny, dy, d.Ts))
    ref = cl.poles()
    ours = list(d.closed_loop_poles())
    for r in ref:  # every pole of the reference loop is one of ours
        j = int(np.argmin([abs(o - r) for o in ours]))
        assert abs(ours[j] - r) < 1e-6 * max(1.0, abs(r)), (r, ours[j])
        ours.pop(j)
    # what is left: the idle fin servo's open-loop modes, e^{(-eta +- j sqrt(1-eta^2)) w Ts},
    # and its delay register (z = 0)
    f = d.plant.fin
    lam = np.exp((-f.eta + 1j * np.sqrt(1 - f.eta**2)) * f.w * d.Ts)
    left = sorted(ours, key=lambda z: z.imag)
    np.testing.assert_allclose(left, [np.conj(lam), 0.0, lam], atol=1e-9)
