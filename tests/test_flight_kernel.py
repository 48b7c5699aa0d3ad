"""The time-varying loop (gpcpid.sim.flight, gpcpid.sim.flight_kernel): a frozen flight is
``simulate``'s run, the time-varying plant matches an ODE integration of the continuous system
within the frozen-per-sample bound, gains change bumplessly, and the schedule's per-sample
parameters are DiscretePid's bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gpcpid.control.feedforward import build_feedforward
from gpcpid.control.measurement_filter import measurement_filter_coefficients
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.control.schedule import SCHEDULE_PARAMS, Schedule
from gpcpid.control.statespace import StateSpaceController
from gpcpid.errors import InputError
from gpcpid.plant.roll import Actuator, RollPlant, condition
from gpcpid.sim.flight import (
    FlightGains,
    PlantPath,
    pid_parameters,
    scheduled_parameters,
    simulate_flight,
)
from gpcpid.sim.layout import SIGNALS
from gpcpid.sim.pack import controller_reference
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

TS = 0.01


def _pids(filter_tf: float = 0.0, pair: bool = False) -> dict[str, DiscretePid]:
    fin = DiscretePid(PidGains(1.2, 0.3, 0.4, 0.02, filter_tf=filter_tf), TS,
                      setpoint_weight=0.8, overflow=0.3 if pair else 0.0)
    thr = DiscretePid(PidGains(2.0, 0.0 if pair else 0.5, 0.8, 0.02, filter_tf=filter_tf), TS)
    return {"fin": fin, "thruster": thr}


@pytest.mark.parametrize("pair", [False, True])
def test_frozen_flight_is_simulate(pair: bool) -> None:
    """The same plant and controllers at every sample give simulate's run to 1e-12 of each
    signal's range: reference model and feedforward, measurement filter, noise, the three
    disturbances, limits (the fin saturates on the 40-deg step)."""
    plant = condition("middle")
    pids = _pids(filter_tf=0.02, pair=pair)
    ff = build_feedforward(plant, ("fin", "thruster"), TS, filter_tf=0.02)
    rm = (ReferenceModel(accel=150.0, omega=6.0), ff)
    dist = Disturbances(fin=1.0, fin_start=4.0, thruster=0.3, thruster_start=6.0, moment=2.0,
                        moment_start=8.0)
    kw = {"reference": "step:40", "noise_var": 0.09, "seed": 11, "disturbances": dist}
    sim = simulate(plant, pids, duration=12.0, reference_model=rm, **kw)
    nk = sim.t.size
    rctl, uff = controller_reference([rm], sim.reference.sample(sim.t), TS, np.zeros((1, 8)))
    assert np.array_equal(rctl, sim.reference_seen)
    fl = simulate_flight([plant] * nk, [pids] * nk, reference_seen=rctl[0], feedforward=uff[0],
                         **kw)
    assert fl.traces.shape == sim.traces.shape
    assert np.max(np.abs(sim.signal("u_fin"))) == pytest.approx(10.0)  # saturated
    for q, name in enumerate(SIGNALS):
        a, b = fl.traces[0, :, q], sim.traces[0, :, q]
        rng = max(np.ptp(b), 1e-300)
        assert np.max(np.abs(a - b)) <= 1e-12 * rng, name
    for name in ("iae", "ise", "overshoot", "settling_time", "energy_fin", "saturated_fin"):
        assert getattr(fl.metrics, name)[0] == pytest.approx(getattr(sim.metrics, name)[0],
                                                             rel=1e-10, nan_ok=True), name
    np.testing.assert_allclose(fl.integrators, sim.integrators, rtol=1e-10, atol=1e-12)
    # the gains in use are the controllers' (limits applied)
    assert np.all(fl.gains.gain("kp", "fin") == 1.2)
    assert np.all(fl.gains.gain("u_max", "thruster") == 3.0)


def _a_of_t(t: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """A fast-changing condition: A1 from 2 to 18 and A2 from 0.2 to 1.8 and back with
    ``rate`` cycles per second (the low point's A1 changes by 16 within half a cycle)."""
    w = 2 * math.pi * rate
    return 10.0 - 8.0 * np.cos(w * t), 1.0 - 0.8 * np.cos(w * t + 0.7)


def _ode(plant: RollPlant, u: np.ndarray, m: np.ndarray, rate: float, T: float,
         ts: float = TS) -> np.ndarray:
    """The continuous time-varying 8-state system (``A1(t), A2(t)`` of :func:`_a_of_t`)
    driven by the fin and thruster commands ``u[k]`` held over each sample behind their
    delays and the moment ``m[k]`` held without delay, at the samples (solve_ivp, rtol
    1e-10), integrated piece by piece between the instants where an input changes."""
    A0, B, _, _ = plant.state_space()
    nk = u.shape[0]
    delays = plant.input_delays

    def held(ch: int, tt: float) -> float:
        k = math.floor((tt - delays[ch]) / ts + 1e-9)
        return float(u[k, ch]) if 0 <= k < nk else 0.0

    def rhs(tt: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        a1, a2 = _a_of_t(np.array(tt), rate)
        A = A0.copy()
        A[1, 1] = -a2
        A[1, 2] = a1
        return A @ x + B @ v

    brk = sorted({round(k * ts + d, 12) for k in range(nk) for d in (0.0, *delays[:2])
                  if k * ts + d < T} | {T})
    x = np.zeros(8)
    out = np.zeros((nk, 8))
    t0 = 0.0
    for t1 in brk:
        if t1 <= t0:
            continue
        mid = 0.5 * (t0 + t1)
        km = min(math.floor(mid / ts), nk - 1)
        v = np.array([held(0, mid), held(1, mid), float(m[km])])
        sol = solve_ivp(rhs, (t0, t1), x, args=(v,), method="DOP853", rtol=1e-10,
                        atol=1e-13)
        x = sol.y[:, -1]
        t0 = t1
        k = round(t1 / ts)
        if abs(t1 - k * ts) < 1e-9 and k < nk:
            out[k] = x
    return out


def _open_loop(plant: RollPlant, rate: float, T: float, where: float, ts: float = TS
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel driven open loop (zero gains, the commands as feedforward) with the plant
    frozen at ``t_k + where Ts``; returns its states roll, rate, fin, thruster, sensor at
    the samples (from the traces), the commands and the moment."""
    nk = round(T / ts) + 1
    t = np.arange(nk) * ts
    u = np.stack([2.0 * np.sin(3.0 * t) + 1.0, 0.8 * np.cos(5.0 * t)], axis=1)
    m = 0.5 * np.sin(2.0 * t)
    A1, A2 = _a_of_t(t + where * ts, rate)
    zero = {ch: DiscretePid(PidGains(0.0, 0.0, 0.0), ts) for ch in ("fin", "thruster")}
    fl = simulate_flight(PlantPath(plant, A1, A2, plant.KA3), zero, reference=0.0,
                         feedforward=u, disturbances=np.stack([0 * t, 0 * t, m], axis=1),
                         limits=False)
    assert np.array_equal(fl.signal("u_fin")[0], u[:, 0])  # the commands are the feedforward
    tr = fl.traces[0]
    return tr[:, [1, 2, 6, 7]], u, m


def test_time_varying_plant_matches_the_ode() -> None:
    """Against the continuous time-varying system (A1 by 16 and A2 by 1.6 per half second):
    the error of the plant frozen over each sample is within its bound and shrinks ~Ts
    (frozen at the left end ``t_k``) and ~Ts^2 (at the midpoint ``t_k + Ts/2``).

    Bound (gpcpid.sim.flight's docstring): over a sample the frozen model's state ``z`` and the
    exact ``x`` differ by ``e = z - x``, ``e' = A_k e - (A(t) - A_k) x``. The actuators do not
    depend on the condition (their error is 0) and ``A(t) - A_k`` is non-zero only in the rate
    row, so ``e_p' = -A2_k e_p - g``, ``g = dA1(t) delta_a - dA2(t) p``, ``e_phi' = e_p``. With
    ``A2 > 0`` the decay only helps: ``|e_p(t)| <= int_0^t |g|``. Frozen at ``t_k``, ``|dA(t)|
    <= max|A'| (t - t_k)``: per sample ``int |g| <= Ts^2 / 2 c1``, ``c1 = max|A1'| max|delta_a|
    + max|A2'| max|p|``, so after ``T``: ``|e_p| <= T Ts c1 / 2`` and ``|e_phi| <= T^2 Ts c1 /
    4`` (first order; rigorous). Frozen at the midpoint the first-order term of ``dA`` is odd
    about the midpoint and integrates to the products of the derivatives: per sample ``|int g|
    <= Ts^3 c2`` to leading order, ``c2 = (|A1'| (|delta_a'| + A2 |delta_a|) + |A2'| (|p'| + A2
    |p|)) / 12 + (|A1''| |delta_a| + |A2''| |p|) / 24``: ``|e_p| <= T Ts^2 c2``, ``|e_phi| <=
    T^2 Ts^2 c2 / 2``
    (second order)."""
    plant = condition("low")
    T = 2.0
    w = 2 * math.pi
    d1, d2, dd1, dd2 = 8.0 * w, 0.8 * w, 8.0 * w * w, 0.8 * w * w  # max |A'|, |A''|
    err = {}
    for ts in (TS, TS / 2):
        left, u, m = _open_loop(plant, 1.0, T, 0.0, ts)
        mid, _, _ = _open_loop(plant, 1.0, T, 0.5, ts)
        x = _ode(plant, u, m, 1.0, T, ts)
        t = np.arange(x.shape[0]) * ts
        A1, A2 = _a_of_t(t, 1.0)
        pdot = -A2 * x[:, 1] + A1 * x[:, 2] + plant.KA3 * x[:, 4] + m
        da, dad, p, pd = (np.abs(v).max() for v in (x[:, 2], x[:, 3], x[:, 1], pdot))
        c1 = d1 * da + d2 * p
        a2 = A2.max()
        c2 = (d1 * (dad + a2 * da) + d2 * (pd + a2 * p)) / 12 + (dd1 * da + dd2 * p) / 24
        for name, z, b_rate, b_roll in (
                ("left", left, T * ts * c1 / 2, T * T * ts * c1 / 4),
                ("mid", mid, T * ts**2 * c2, T * T * ts**2 * c2 / 2)):
            e_roll = np.max(np.abs(z[:, 0] - x[:, 0]))
            e_rate = np.max(np.abs(z[:, 1] - x[:, 1]))
            assert e_rate < b_rate and e_roll < b_roll, (name, ts)
            err[name, ts] = e_roll
    assert err["left", TS] > 1e-3  # the plant does change within a sample: visible
    assert 1.8 < err["left", TS] / err["left", TS / 2] < 2.2  # first order
    assert 3.5 < err["mid", TS] / err["mid", TS / 2] < 4.5  # second order
    assert err["mid", TS] < 0.02 * err["left", TS]


def test_bumpless_gain_change() -> None:
    """kp and ki step mid-run: up to the switch the runs agree, at the switch the command
    jumps by dkp (b r - y) only (the integral does not step) and one sample later by
    dkp (b r - y) + dki Ts e(k*) (the new ki acts on the next increment)."""
    plant = condition("middle")
    base = _pids()
    nk = 801
    ks = 400
    new = {"fin": base["fin"].replace(gains=PidGains(2.0, 0.9, 0.4, 0.02)),
           "thruster": base["thruster"]}
    kw = {"reference": "step:5", "noise_var": 1e-4, "seed": 3}
    a = simulate_flight([plant] * nk, [base] * nk, **kw)
    b = simulate_flight([plant] * nk, [base] * ks + [new] * (nk - ks), **kw)
    ua, ub = a.signal("u_fin")[0], b.signal("u_fin")[0]
    assert np.array_equal(ua[:ks], ub[:ks])
    # no saturation at the switch (the increments are linear)
    assert np.max(np.abs(np.r_[ua[ks - 2:ks + 3], ub[ks - 2:ks + 3]])) < 5.0
    y = a.signal("roll_measured")[0]
    assert y[ks + 1] == b.signal("roll_measured")[0][ks + 1]  # the delay: same plant state
    r = 5.0
    bw = base["fin"].setpoint_weight
    dkp = 2.0 - 1.2
    dki = 0.9 - 0.3
    assert ub[ks] - ua[ks] == pytest.approx(dkp * (bw * r - y[ks]), rel=1e-12, abs=1e-13)
    e = r - y[ks]
    want = dkp * (bw * r - y[ks + 1]) + dki * TS * e
    assert ub[ks + 1] - ua[ks + 1] == pytest.approx(want, rel=1e-10, abs=1e-13)
    g = b.gains.gain("kp", "fin")[0]
    assert g[ks - 1] == 1.2 and g[ks] == 2.0


def _schedule(rng: np.random.Generator, pair: bool = False) -> Schedule:
    x = np.array([100.0, 1000.0, 8000.0, 60000.0])
    y = np.array([300.0, 600.0, 900.0])
    tables = {}
    for ch in ("fin", "thruster"):
        t = {k: rng.uniform(0.1, 3.0, (3, 4)) for k in ("kp", "ki", "kd")}
        t["tf"] = rng.uniform(0.005, 0.05, (3, 4))
        t["b"] = np.full((3, 4), 0.9)
        t["post"] = np.zeros((3, 4))
        t["overflow"] = np.zeros((3, 4))
        tables[ch] = {k: t[k] for k in SCHEDULE_PARAMS}
    tables["fin"]["kd"][1, 2] = 0.0  # no derivative at one node
    return Schedule(x_name="qbar", y_name="speed", x=x, y=y, Ts=TS,
                    channels=("fin", "thruster"), tables=tables,
                    limits={"fin": (-10.0, 10.0), "thruster": (-3.0, 3.0)},
                    rate_limit={"fin": 200.0}, filter_tf=0.03)


def test_scheduled_parameters_are_discrete_pid_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    sched = _schedule(rng)
    sx = rng.uniform(0.0, 80000.0, 50)
    sy = rng.uniform(200.0, 1000.0, 50)
    sx[:3] = [100.0, 8000.0, 60000.0]  # nodes, the edges
    sy[:3] = [300.0, 600.0, 900.0]
    sx[10] = np.nan  # held at the last valid value
    g = scheduled_parameters(sched, sx, sy)
    assert g.params.shape == (1, 50, 2, 14)
    c = ("fin", "thruster")
    lx = ly = None
    for k in range(50):
        lx = lx if np.isnan(sx[k]) else sx[k]
        ly = ly if np.isnan(sy[k]) else sy[k]
        pids = sched.controllers_at(lx, ly)
        for j, ch in enumerate(c):
            assert np.array_equal(g.params[0, k, j], pids[ch].params()), (k, ch)
    assert np.array_equal(g.filter[0], np.tile(measurement_filter_coefficients(0.03, TS),
                                               (50, 1)))
    # the per-flight form: (flights, samples)
    g2 = scheduled_parameters(sched, np.stack([sx, sx[::-1]]), np.stack([sy, sy[::-1]]))
    assert np.array_equal(g2.params[0], g.params[0])


def test_scheduled_flight_replays() -> None:
    """A flight on a schedule (gains and filter coefficients changing every sample) gives the
    commands of the export's Python replay of the same schedule on the recorded measurement
    (strict IEEE): to 1e-12 of each command's range."""
    from gpcpid.export.replay import replay_schedule

    rng = np.random.default_rng(2)
    sched = _schedule(rng)
    nk = 1501
    t = np.arange(nk) * TS
    qbar = 100.0 * (60000.0 / 100.0) ** (t / t[-1])
    speed = 300.0 + 600.0 * t / t[-1]
    A1 = 20.0 * qbar / 60000.0 + 0.01
    fl = simulate_flight(PlantPath(condition("middle"), A1, 0.5, 0.35),
                         scheduled_parameters(sched, qbar, speed), reference="step:10",
                         noise_var=0.05, seed=4)
    uf, ut = replay_schedule(sched, fl.reference[0], fl.signal("roll_measured")[0], qbar,
                             speed, 0.0)
    for got, want in ((fl.signal("u_fin")[0], uf), (fl.signal("u_thruster")[0], ut)):
        assert np.max(np.abs(got - want)) <= 1e-12 * np.ptp(want)
    assert not fl.metrics.diverged[0]


def test_flight_refusals_and_batch() -> None:
    plant = condition("middle")
    pids = _pids()
    other = plant.replace(fin=Actuator(60.0, 0.6, 0.02, 10.0, "fin"))
    with pytest.raises(InputError, match="actuators"):
        simulate_flight([plant, other], pids)
    ss = StateSpaceController(Ts=TS, A=np.zeros((1, 1)), B=np.zeros((1, 2)),
                              C=np.zeros((2, 1)), D=np.zeros((2, 2)))
    with pytest.raises(InputError, match="PIDs only"):
        simulate_flight([plant] * 2, [ss, ss])
    with pytest.raises(InputError, match="Ts"):
        simulate_flight([plant] * 2, pids, Ts=0.02)
    f_on = _pids(filter_tf=0.02)
    # a filter off at one sample and on at the next: no filter there, (1, 0, 0, 0, 0)
    mixed = simulate_flight([plant] * 2, [pids, f_on])
    assert np.array_equal(mixed.gains.filter[0][0], [1.0, 0.0, 0.0, 0.0, 0.0])
    assert np.array_equal(mixed.gains.filter[0][1],
                          measurement_filter_coefficients(0.02, pids["fin"].Ts))
    with pytest.raises(InputError, match="pair mode"):
        simulate_flight([plant] * 2, [pids, _pids(pair=True)])
    # a batch in one call (the parallel kernel), each flight the same as alone
    nk = 301
    A1 = np.stack([np.linspace(1.0, 5.0, nk), np.full(nk, 1.0), np.linspace(5.0, 1.0, nk),
                   np.full(nk, 2.0), np.full(nk, 3.0)])
    gains = pid_parameters(pids)
    assert isinstance(gains, FlightGains)
    bat = simulate_flight(PlantPath(plant, A1, 0.1, 0.35), gains, noise_var=0.09,
                          seed=[1, 2, 3, 4, 5])
    one = simulate_flight(PlantPath(plant, A1[2], 0.1, 0.35), gains, noise_var=0.09, seed=3)
    assert np.array_equal(bat.traces[2], one.traces[0])
    assert bat.metrics.iae[2] == one.metrics.iae[0]
    cols = bat.columns(2)
    assert np.array_equal(cols["A1"], A1[2]) and np.all(cols["kp_thruster"] == 2.0)
    assert np.array_equal(cols["u_fin"], one.signal("u_fin")[0])


def test_filter_coefficients_per_sample() -> None:
    """A measurement filter whose Tf moves every sample (the schedule's filter scheduled per
    node): the kernel's commands are those of a Python loop over the project's own steps
    (mfilter_update, pid_update) on the recorded measurement, the filter's states carried
    over while its coefficients change, from rest at the initial reading."""
    from gpcpid.control.measurement_filter import mfilter_rest, mfilter_update
    from gpcpid.control.pid import pid_update

    plant = condition("middle")
    pids = {"fin": _pids()["fin"]}
    nk = 601
    tf = np.linspace(0.01, 0.06, nk)
    coef = np.array([measurement_filter_coefficients(v, TS) for v in tf])
    base = pid_parameters(pids)
    g = FlightGains(params=np.repeat(base.params, nk, axis=1), channels=("fin",), Ts=TS,
                    filter=coef)
    fl = simulate_flight([plant] * nk, g, reference="step:8", noise_var=0.09, seed=9)
    ym = fl.signal("roll_measured")[0]
    p = tuple(float(v) for v in fl.gains.params[0, 0, 0])
    s = (0.0, 0.0, 0.0, 0.0, 0.0)  # integral 0, previous measurement = y0 = 0
    w1, w2 = mfilter_rest(*coef[0, 1:], 0.0)
    u = np.empty(nk)
    for k in range(nk):
        yf, w1, w2 = mfilter_update(*coef[k], w1, w2, float(ym[k]))
        u[k], *s = pid_update(p, *s, 8.0, yf, 0.0)
    got = fl.signal("u_fin")[0]
    assert np.max(np.abs(got - u)) <= 1e-12 * np.ptp(u)
    assert np.all(fl.signal("u_thruster") == 0.0)
    # the same flight with the filter of the first sample held differs: the coefficients act
    g0 = FlightGains(params=g.params, channels=("fin",), Ts=TS, filter=np.tile(coef[:1], (nk, 1)))
    f0 = simulate_flight([plant] * nk, g0, reference="step:8", noise_var=0.09, seed=9)
    assert np.max(np.abs(f0.signal("u_fin")[0] - got)) > 1e-3


def test_chunks_streaming_and_divergence(monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunked batches and record=False give the same flights; a diverging flight stops,
    flagged, its remaining samples NaN."""
    import gpcpid.sim.flight as flight

    plant = condition("middle")
    nk = 201
    A1 = np.stack([np.linspace(1.0, 1.0 + j, nk) for j in range(6)])
    gains = pid_parameters(_pids())
    full = simulate_flight(PlantPath(plant, A1, 0.1, 0.35), gains, noise_var=0.09, seed=7)
    monkeypatch.setattr(flight, "FLIGHT_CHUNK_BYTES", 2 * nk * 64 * 8)  # 2 flights a chunk
    part = simulate_flight(PlantPath(plant, A1, 0.1, 0.35), gains, noise_var=0.09, seed=7,
                           record=False)
    assert part.traces is None
    assert np.array_equal(part.metrics.iae, full.metrics.iae)
    assert np.array_equal(part.integrators, full.integrators)
    bad = {"fin": DiscretePid(PidGains(-50.0, 0.0, 0.0), TS)}
    div = simulate_flight([plant] * nk, bad, reference="step:10", limits=False)
    assert div.metrics.diverged[0]
    roll = div.signal("roll")[0]
    k = int(np.argmax(np.isnan(roll)))
    assert k > 0 and np.all(np.isnan(roll[k:])) and np.all(np.isfinite(roll[:k]))
