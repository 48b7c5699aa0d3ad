"""The on/off thruster with its PWPF modulator, against the analytic static characteristic,
hand-computed pulse trains and an independent sub-grid simulation of the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.pwpf import PwpfSettings, modulate, parse_pwpf, static_characteristic
from gpcpid.errors import InputError
from gpcpid.lti.zoh import zoh_input_delays
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.metrics import metrics_from_trace
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import discretize_plants, simulate
from gpcpid.sim.subgrid import thruster_subgrid

Ts = 0.01
ZERO = PidGains(kp=0.0, ki=0.0, kd=0.0, tf=0.01)
# hand-made thruster PID for the high-altitude loop (A1 = 0.02: the thruster does the work);
# with the continuous valve it settles the 20 deg step in ~15 s without a limit cycle
THR = PidGains(kp=2.0, ki=0.2, kd=2.5, tf=0.01)


def _phases(o):
    """Lengths (samples) of the completed on and off phases of a valve sequence, after the
    first pulse."""
    on = o != 0
    d = np.diff(np.r_[0, on.astype(int), 0])
    st, en = np.nonzero(d > 0)[0], np.nonzero(d < 0)[0]
    return (en - st)[1:-1], (st[1:] - en[:-1])[1:-1]


@pytest.mark.parametrize("dt", [0.01, 0.001])
@pytest.mark.parametrize("C", [0.12, 0.2, 0.35, 0.5, 0.7, 0.9, 0.97])
def test_static_characteristic_within_one_modulator_sample(C, dt):
    """Krøvel's T_on, T_off (hence duty cycle and pulse frequency) for a constant input: every
    on and off phase of the sampled modulator lies in [T, T + dt)."""
    s = PwpfSettings(min_on=0.0)
    o = modulate(np.full(int(40 / dt), C), s, dt=dt)
    n_on, n_off = _phases(o)
    assert n_on.size >= 3
    sc = static_characteristic(C, s)
    # the formulas themselves, written out again
    h = 0.45 - 0.15
    t_on = -0.85 * math.log(1 - h / (0.45 - 4.5 * (C - 1)))
    t_off = -0.85 * math.log(1 - h / (4.5 * C - 0.15))
    assert sc["t_on"] == pytest.approx(t_on, rel=1e-12)
    assert sc["t_off"] == pytest.approx(t_off, rel=1e-12)
    for n, t in ((n_on, t_on), (n_off, t_off)):
        assert np.all(n * dt >= t - 1e-9) and np.all(n * dt < t + dt + 1e-9)
    duty = n_on.mean() / (n_on.mean() + n_off.mean())
    per = (n_on.mean() + n_off.mean()) * dt
    assert abs(per - 1 / sc["frequency"]) < 2 * dt
    assert abs(duty - sc["duty"]) <= dt / per + 1e-12


def test_dead_zone_and_saturated_input():
    s = PwpfSettings()
    assert not np.any(modulate(np.full(5000, 0.3 * 0.099), s, dt=0.001, limit=0.3))
    sc = static_characteristic([-1.0, -0.05, 0.05, 1.0, 1.5], s)
    assert list(sc["duty"]) == [-1.0, 0.0, 0.0, 1.0, 1.0]
    o = modulate(np.full(100, -3.0), s, dt=0.01, limit=3.0)
    assert np.all(o == -3.0)


def test_static_characteristic_in_the_simulator():
    """The kernel's modulator at the control rate (substeps = 1): the valve trace of a loop
    with a constant thruster input (zero gains, input disturbance) has the same phases."""
    C = 0.5
    s = PwpfSettings(min_on=0.0, substeps=1)
    res = simulate(condition("high"), {"thruster": DiscretePid(ZERO, Ts)}, duration=30.0,
                   reference=0.0, disturbances=Disturbances(thruster=3.0 * C),
                   thruster="pwpf", pwpf=s)
    o = res.signal("u_thruster")[0]
    assert set(np.unique(o)) <= {0.0, 3.0}
    n_on, n_off = _phases(o)
    sc = static_characteristic(C, s)
    assert np.all(n_on * Ts >= sc["t_on"]) and np.all(n_on * Ts < sc["t_on"] + Ts)
    assert np.all(n_off * Ts >= sc["t_off"]) and np.all(n_off * Ts < sc["t_off"] + Ts)


def test_firings_and_propellant_hand_computed():
    """Constant relative input C = 0.5 (zero gains, 1.5 deg on the thruster input), Km = 4.5,
    Tm = 0.85 s, Uon = 0.45, Uoff = 0.15, modulator at 1 ms (substeps 10), 2 s (201 control
    samples = 2010 modulator samples). By hand, a = exp(-dt/Tm):
    first opening when 2.25 (1 - a^j) >= 0.45: j >= -0.85 ln(0.8) / 0.001 = 189.67 -> 190;
    on phases ceil(T_on/dt) = ceil(100.12) = 101, off phases ceil(131.03) = 132 samples;
    openings at 190 + 233 p: 190, 423, ..., 1821 (p = 0..7; 2054 is past the end): 8 firings,
    all completed (1821 + 101 < 2010), on-time 8 x 101 ms = 0.808 s, shortest pulse 0.101 s,
    propellant 3 deg x 0.808 s = 2.424 deg s, energy 9 x 0.808 = 7.272 deg^2 s."""
    res = simulate(condition("high"), {"thruster": DiscretePid(ZERO, Ts)}, duration=2.0,
                   reference=0.0, disturbances=Disturbances(thruster=1.5), thruster="pwpf",
                   pwpf=PwpfSettings(min_on=0.0, substeps=10))
    m = res.metrics.run(0)
    assert m["thruster_firings"] == 8
    assert m["thruster_on_time_s"] == pytest.approx(0.808, abs=1e-12)
    assert m["thruster_min_pulse_s"] == pytest.approx(0.101, abs=1e-12)
    assert m["propellant_thruster"] == pytest.approx(2.424, abs=1e-12)
    assert m["energy_thruster"] == pytest.approx(7.272, abs=1e-12)
    assert m["max_abs_thruster"] == 3.0
    # the trace holds the valve state at the control samples: the first opening (sub-sample
    # 190) is seen at the control sample 19; the command before the modulator is 0
    ut = res.signal("u_thruster")[0]
    assert ut[18] == 0.0 and ut[19] == 3.0
    assert np.all(res.thruster_command == 0.0)


def test_minimum_on_time_hand_computed():
    """A lag much faster than the modulator (Tm = 1 us, so f[j+1] = Km (c - o[j]) exactly),
    Km = 1, c = 0.5, minimum on-time 3 ms at dt = 1 ms: f = 0.5 opens the valve, f = -0.5 would
    close it at once but the valve stays open 3 samples, then one sample closed: openings at
    sub-samples 1, 5, 9, ..., 2009 -> 503 firings; 502 completed pulses of 3 samples plus the
    open last sample: on-time 1.507 s; shortest completed pulse 3 ms."""
    s = PwpfSettings(km=1.0, tm=1e-6, u_on=0.45, u_off=0.15, min_on=0.003, substeps=10)
    res = simulate(condition("high"), {"thruster": DiscretePid(ZERO, Ts)}, duration=2.0,
                   reference=0.0, disturbances=Disturbances(thruster=1.5), thruster="pwpf",
                   pwpf=s)
    m = res.metrics.run(0)
    assert m["thruster_firings"] == 503
    assert m["thruster_on_time_s"] == pytest.approx(1.507, abs=1e-12)
    assert m["thruster_min_pulse_s"] == pytest.approx(0.003, abs=1e-12)
    assert m["propellant_thruster"] == pytest.approx(3.0 * 1.507, abs=1e-12)


@pytest.mark.parametrize("substeps", [1, 10])
def test_always_saturated_equals_continuous_valve_at_its_limit(substeps):
    """A command saturated for the whole run (step of 1000 deg, 5 s) holds the valve open:
    the on/off run equals the continuous valve at its limit."""
    pl = condition("high")
    ctl = {"thruster": DiscretePid(PidGains(1.0, 0.0, 0.0), Ts)}
    kw = {"duration": 5.0, "reference": "step:1000"}
    rc = simulate(pl, ctl, **kw)
    rp = simulate(pl, ctl, thruster="pwpf", pwpf=PwpfSettings(substeps=substeps), **kw)
    assert np.all(rc.signal("u_thruster") == 3.0)
    assert np.all(rp.signal("u_thruster") == 3.0)
    for sig in ("roll", "roll_rate", "act_thruster", "roll_measured"):
        a, b = rp.signal(sig)[0], rc.signal(sig)[0]
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), sig
    mc, mp = rc.metrics.run(0), rp.metrics.run(0)
    for k in ("iae", "propellant_thruster", "energy_thruster", "max_abs_thruster"):
        assert mp[k] == pytest.approx(mc[k], rel=1e-12), k
    assert mp["thruster_firings"] == 1
    assert mp["thruster_on_time_s"] == pytest.approx(rc.t.size * Ts, rel=1e-12)
    assert math.isnan(mp["thruster_min_pulse_s"])  # the one pulse never closed
    assert math.isnan(mc["thruster_firings"]) and math.isnan(mc["thruster_on_time_s"])


def test_valve_never_exceeds_its_full_opening():
    """Noise, the paper's disturbances (0.3 deg on the thruster input goes into the
    modulator) and a large-gain thruster PID: the valve command is only -3, 0 or +3 deg."""
    pl = condition("high")
    ctl = {"fin": DiscretePid(PidGains(2.0, 0.2, 1.5), Ts),
           "thruster": DiscretePid(PidGains(20.0, 2.0, 10.0), Ts)}
    res = simulate(pl, ctl, duration=120.0, noise_var=0.09, seed=4,
                   disturbances=Disturbances(fin=1.0, fin_start=50.0, thruster=0.3,
                                             thruster_start=50.0), thruster="pwpf")
    u = res.signal("u_thruster")[0]
    assert set(np.unique(u)) == {-3.0, 0.0, 3.0}
    assert res.metrics.max_abs_thruster[0] == 3.0
    assert np.max(np.abs(res.thruster_command)) <= 3.0
    lim = pl.thruster.limit
    m = res.metrics.run(0)
    assert m["propellant_thruster"] == pytest.approx(lim * m["thruster_on_time_s"], rel=1e-12)
    assert m["energy_thruster"] == pytest.approx(lim**2 * m["thruster_on_time_s"], rel=1e-12)


def test_subgrid_taps_equal_control_rate_discretisation_for_one_substep():
    pl = perturb(condition("middle"), thruster_delay=0.0137)
    W, d = discretize_plants([pl], Ts)
    G, ds = thruster_subgrid([pl], Ts, 1)
    assert ds[0] == d[0, 1]
    np.testing.assert_allclose(G[0, 1], W[0, 10], rtol=1e-13, atol=1e-18)  # Gamma0
    np.testing.assert_allclose(G[0, 0], W[0, 11], rtol=1e-13, atol=1e-18)  # Gamma1


def test_switched_plant_equals_independent_subgrid_simulation():
    """Roll of the on/off loop (zero gains, constant thruster input, fractional thruster delay
    on the modulator grid) against the plant stepped on the 1 ms grid with scipy's ZOH and the
    valve sequence of the modulator alone."""
    pl = perturb(condition("high"), thruster_delay=0.0123)
    N, T = 10, 3.0
    s = PwpfSettings(substeps=N)
    res = simulate(pl, {"thruster": DiscretePid(ZERO, Ts)}, duration=T, reference=0.0,
                   disturbances=Disturbances(thruster=1.2), thruster="pwpf", pwpf=s)
    nk = res.t.size
    h = Ts / N
    v = modulate(np.full(nk * N, 1.2), s, dt=h, limit=3.0)
    A, B, _, _ = pl.state_space()
    Phi, G0, G1, d = zoh_input_delays(A, B[:, 1:2], h, [pl.thruster.delay])
    x = np.zeros(8)
    roll = np.empty(nk)
    for n in range(nk * N):
        if n % N == 0:
            roll[n // N] = x[0]
        vd = v[n - d[0]] if n - d[0] >= 0 else 0.0
        vd1 = v[n - d[0] - 1] if n - d[0] - 1 >= 0 else 0.0
        x = Phi @ x + G0[:, 0] * vd + G1[:, 0] * vd1
    got = res.signal("roll")[0]
    assert np.max(np.abs(got - roll)) <= 1e-10 * np.max(np.abs(roll))
    assert np.max(np.abs(roll)) > 1.0


def test_streaming_metrics_equal_trace_reference():
    """Modulator at the control rate: every streaming metric (the valve's included) equals
    the whole-trace reference of gpcpid.sim.metrics."""
    pl = condition("high")
    ctl = {"fin": DiscretePid(PidGains(2.0, 0.2, 1.5), Ts), "thruster": DiscretePid(THR, Ts)}
    res = simulate(pl, ctl, duration=60.0, noise_var=0.01, seed=1, thruster="pwpf",
                   pwpf=PwpfSettings(substeps=1, min_on=0.02))
    tr = {k: res.signal(k)[0] for k in ("reference", "roll", "u_fin", "u_thruster")}
    ref = metrics_from_trace(res.t, tr["reference"], tr["roll"], tr["u_fin"], tr["u_thruster"],
                             limits_fin=(-10, 10), limits_thruster=(-3, 3), valve_dt=Ts)
    got = res.metrics.run(0)
    for k, v in ref.items():
        if k == "saturated_thruster":  # the autopilot's command at its limit, not the valve
            continue
        if isinstance(v, bool) or math.isnan(v):
            assert got[k] == v or (math.isnan(got[k]) and math.isnan(v)), k
        else:
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert got["thruster_firings"] > 10
    assert got["thruster_min_pulse_s"] >= 0.02


def test_high_altitude_loop_settles_in_a_bounded_limit_cycle():
    """High altitude, fin + thruster, 20 deg step, 120 s: with the modulator the roll settles
    (within 0.5 deg of the step from 40 s on) and stays in a limit cycle of bounded
    amplitude, equal to half the peak-to-peak of the trace over the last 10 s."""
    pl = condition("high")
    ctl = {"fin": DiscretePid(PidGains(2.0, 0.2, 1.5), Ts), "thruster": DiscretePid(THR, Ts)}
    rc = simulate(pl, ctl, duration=120.0)
    rp = simulate(pl, ctl, duration=120.0, thruster="pwpf")
    roll = rp.signal("roll")[0]
    assert not rp.metrics.diverged[0]
    assert np.max(np.abs(roll[rp.t >= 40.0] - 20.0)) < 0.5
    m = rp.metrics.run(0)
    w = roll[rp.t >= rp.t[-1] - 10.0 - 1e-9]
    assert m["limit_cycle_deg"] == pytest.approx(0.5 * (w.max() - w.min()), rel=1e-12)
    assert 0.0 < m["limit_cycle_deg"] < 0.25
    assert rc.metrics.run(0)["limit_cycle_deg"] < 1e-3
    # the cycle is sustained: the valve still fires after 60 s (the damped body drifts, the
    # integral builds up until the next pulse), and no pulse is shorter than the minimum
    assert m["thruster_firings"] > 5 and m["thruster_min_pulse_s"] >= 0.01 - 1e-12
    late = rp.signal("u_thruster")[0][rp.t > 60.0]
    assert np.count_nonzero(np.diff(late != 0).astype(int) > 0) >= 1


def test_project_design_runs_with_the_modulator():
    """The autopilot designed for the continuous valve (design_autopilot, high altitude,
    both actuators) run with the on/off valve: bounded, and it ends where the continuous
    valve's loop ends (within 0.5 deg), with a limit cycle below 0.5 deg."""
    from gpcpid.gpc.autopilot import design_autopilot

    pl = condition("high")
    d = design_autopilot(pl, "both")
    rc = simulate(pl, d, duration=200.0, record=False)
    rp = simulate(pl, d, duration=200.0, record=False, thruster="pwpf")
    mc, mp = rc.metrics.run(0), rp.metrics.run(0)
    assert not mp["diverged"]
    assert abs(mp["steady_state_error"] - mc["steady_state_error"]) < 0.5
    assert mp["limit_cycle_deg"] < 0.5
    assert mp["thruster_firings"] > 0


def test_bad_settings_are_one_line_errors():
    with pytest.raises(InputError, match=r"pwpf\.u_off"):
        PwpfSettings(u_on=0.2, u_off=0.3)
    with pytest.raises(InputError, match=r"pwpf\.substeps"):
        PwpfSettings(substeps=0)
    with pytest.raises(InputError, match=r"pwpf\.tm"):
        PwpfSettings(tm=0.0)
    with pytest.raises(InputError, match="--pwpf"):
        parse_pwpf("km=4.5,foo=1")
    with pytest.raises(InputError, match="--pwpf km"):
        parse_pwpf("km=-1")
    assert parse_pwpf("km=3,substeps=5") == PwpfSettings(km=3.0, substeps=5)
    ctl = {"thruster": DiscretePid(THR, Ts)}
    with pytest.raises(InputError, match="thruster"):
        simulate(condition("high"), ctl, duration=1.0, thruster="bang-bang")
    with pytest.raises(InputError, match="pwpf"):
        simulate(condition("high"), ctl, duration=1.0, pwpf=PwpfSettings())
    import dataclasses

    pl = condition("high")
    inf_valve = pl.replace(thruster=dataclasses.replace(pl.thruster, limit=math.inf))
    with pytest.raises(InputError, match=r"thruster\.limit"):
        simulate(inf_valve, ctl, duration=1.0, thruster="pwpf")


def test_describe_states_the_static_gain():
    d = PwpfSettings().describe(Ts)
    assert d["dead_zone"] == pytest.approx(0.1)
    assert d["dt"] == pytest.approx(0.001)
    assert 0.95 < d["static_gain"] < 1.1
    assert d["min_pulse_s"] == pytest.approx(-0.85 * math.log(1 - 0.3 / 4.5))
