"""The simulator against independent computations of the same sampled-data loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.linalg import expm

from gpcpid.control.pid import DiscretePid, PidGains, pair_step, pid_init_state, pid_step, pid_tf
from gpcpid.lti.zoh import zoh_input_delays
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import SIGNALS, discretize_plants, simulate

Ts = 0.01
# hand-made gains that stabilise the loops used here (the design module is tested elsewhere)
FIN = PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01)
THR = PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01)


def _ctl(**kw):
    return {"fin": DiscretePid(FIN, Ts, **kw), "thruster": DiscretePid(THR, Ts, **kw)}


def _relerr(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _control_loop(plant, ctl, T):
    """The linear loop built with python-control alone: c2d of the continuous plant, the
    integer input delays as z^-1 blocks, the PIDs as (Cr, Cy) transfer functions."""
    A, B, C, D = plant.state_space()
    P = control.c2d(control.ss(A, B, C, D), T, "zoh")
    P = control.ss(P.A, P.B, P.C, P.D, T, inputs=["v_fin", "v_thruster", "M"],
                   outputs=["ym", "phi"], name="plant")
    blocks = [P]
    for ch in ("fin", "thruster"):
        d = round(plant.actuator(ch).delay / T)
        assert abs(d * T - plant.actuator(ch).delay) < 1e-12
        z = control.tf([1.0], [1.0] + [0.0] * d, T) if d else control.tf([1.0], [1.0], T)
        blocks.append(control.ss(z, inputs=f"u_{ch}", outputs=f"v_{ch}", name=f"delay_{ch}"))
        if ch in ctl:
            g = ctl[ch].gains
            Cr, Cy = pid_tf(g, T)
            blocks.append(control.ss(Cr, inputs="r", outputs=f"ur_{ch}", name=f"Cr_{ch}"))
            blocks.append(control.ss(Cy, inputs="ym", outputs=f"uy_{ch}", name=f"Cy_{ch}"))
            blocks.append(control.summing_junction([f"ur_{ch}", f"-uy_{ch}"], f"u_{ch}", dt=T,
                                                   name=f"sum_{ch}"))
        else:
            blocks.append(control.ss([], [], [], [[0.0]], T, inputs="r", outputs=f"u_{ch}",
                                     name=f"zero_{ch}"))
    return control.interconnect(blocks, inplist=["r", "M"],
                                outlist=["ym", "phi", "u_fin", "u_thruster"], dt=T)


@pytest.mark.parametrize(("cond", "acts"), [("high", ("fin", "thruster")),
                                            ("middle", ("fin", "thruster")),
                                            ("low", ("fin",)), ("middle", ("thruster",))])
def test_linear_loop_equals_python_control(cond, acts):
    plant = condition(cond)
    ctl = {ch: c for ch, c in _ctl().items() if ch in acts}
    dist = Disturbances(moment=0.05, moment_start=3.0)
    res = simulate(plant, ctl, duration=30.0, reference="step:20", limits=False,
                   disturbances=dist)
    assert not res.diverged[0]
    sys = _control_loop(plant, ctl, Ts)
    t = res.t
    U = np.vstack([np.full(t.size, 20.0), dist.sample(t)[:, 2]])
    out = control.forced_response(sys, T=t, U=U).outputs
    tr = res.traces[0]
    for name, row in (("roll_measured", 0), ("roll", 1), ("u_fin", 2), ("u_thruster", 3)):
        ref = out[row]
        got = tr[:, SIGNALS.index(name)]
        if not np.any(ref):
            assert not np.any(got)
            continue
        assert _relerr(got, ref) < 1e-9, name


def _fine_grid_loop(plant, ctl, duration, n_sub, r=20.0, dist=None):
    """Independent reference for any delays that are multiples of Ts/n_sub: the continuous
    plant stepped on a fine grid h = Ts/n_sub with scipy's expm, the delayed inputs looked up
    in the command history, the PIDs stepped by pid_step (limits, anti-windup included)."""
    A, B, C, _ = plant.state_space()
    h = Ts / n_sub
    n = A.shape[0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    Ph, Gh = E[:n, :n], E[:n, n:]
    delays = [plant.fin.delay, plant.thruster.delay]
    lag = [round(L / h) for L in delays]
    for L, q in zip(delays, lag, strict=True):
        assert abs(q * h - L) < 1e-12
    nk = math.floor(duration / Ts + 1e-9) + 1
    x = np.zeros(n)
    hist = {ch: np.zeros(nk) for ch in ("fin", "thruster")}
    states = {ch: pid_init_state() for ch in ctl}
    params = {ch: pid.params() for ch, pid in ctl.items()}
    dsamp = (dist or Disturbances()).sample(np.arange(nk) * Ts)
    out = np.zeros((nk, 4))
    prim = [ch for ch, pid in ctl.items() if pid.overflow > 0 and len(ctl) == 2]
    for k in range(nk):
        ym = C[0] @ x
        if prim:  # the pair with one shared integral
            a = prim[0]
            b = "thruster" if a == "fin" else "fin"
            hist[a][k], hist[b][k], states[a], states[b] = pair_step(
                params[a], states[a], params[b], states[b], r, ym)
        else:
            for ch in ctl:
                hist[ch][k], states[ch] = pid_step(params[ch], states[ch], r, ym)
        out[k] = [ym, x[0], hist["fin"][k], hist["thruster"][k]]
        v = {"fin": hist["fin"] + dsamp[:, 0], "thruster": hist["thruster"] + dsamp[:, 1]}
        for j in range(n_sub):
            m = k * n_sub + j  # fine step index: t = m h
            u = np.zeros(3)
            for c, ch in enumerate(("fin", "thruster")):
                src = m - lag[c]  # input u(t - L) on [m h, (m+1) h)
                u[c] = v[ch][src // n_sub] if src >= 0 else 0.0
            u[2] = dsamp[k, 2]
            x = Ph @ x + Gh @ u
    return out


@pytest.mark.parametrize("limits", [False, True])
def test_fractional_delays_equal_fine_grid_reference(limits):
    plant = perturb(condition("middle"), fin_delay=0.015, thruster_delay=0.0235)
    kw = {"u_min": -10.0, "u_max": 10.0} if limits else {}
    ctl = {"fin": DiscretePid(FIN, Ts, **kw), "thruster": DiscretePid(THR, Ts, **kw)}
    if limits:
        ctl["thruster"] = ctl["thruster"].replace(u_min=-3.0, u_max=3.0)
    dist = Disturbances(fin=1.0, fin_start=1.0, thruster=0.3, thruster_start=1.5)
    res = simulate(plant, ctl, duration=3.0, limits=limits, disturbances=dist)
    ref = _fine_grid_loop(plant, ctl, 3.0, n_sub=20, dist=dist)
    tr = res.traces[0]
    if limits:
        assert np.max(np.abs(tr[:, SIGNALS.index("u_fin")])) == 10.0  # saturation exercised
    for name, col in (("roll_measured", 0), ("roll", 1), ("u_fin", 2), ("u_thruster", 3)):
        assert _relerr(tr[:, SIGNALS.index(name)], ref[:, col]) < 1e-9, name


def test_batched_discretisation_equals_zoh_input_delays():
    plants = [condition("high"), condition("low"),
              perturb(condition("middle"), fin_delay=0.015, thruster_delay=0.027, fin_w=45.0),
              perturb(condition("high"), fin_delay=0.0, thruster_delay=0.004)]
    W, dint = discretize_plants(plants, Ts)
    for p, Wi, di in zip(plants, W, dint, strict=True):
        A, B, _, _ = p.state_space()
        Phi, G0, G1, d = zoh_input_delays(A, B, Ts, p.input_delays)
        assert list(di) == list(d[:2])
        cols = [Phi.T, G0[:, 0][None], G1[:, 0][None], G0[:, 1][None], G1[:, 1][None],
                G0[:, 2][None]]
        ref = np.vstack(cols)
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(Wi - ref)) < 1e-13 * scale
        nz = ref != 0
        assert np.max(np.abs(Wi[nz] - ref[nz]) / np.abs(ref[nz])) < 1e-11


def test_result_is_immutable_and_shaped():
    res = simulate(condition("middle"), _ctl(), duration=1.0)
    assert res.traces.shape == (1, 101, len(SIGNALS))
    assert res.t[-1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="read-only"):
        res.traces[0, 0, 0] = 1.0
    with pytest.raises(AttributeError):
        res.Ts = 1.0  # type: ignore[misc]
    assert res.metrics.iae.shape == (1,)
    # convention: command at t=0 from the reading at t=0; actuators move only after the delay
    af = res.signal("act_fin")[0]
    assert af[0] == 0.0 and af[1] == 0.0 and af[2] != 0.0


def test_input_disturbance_enters_after_saturation():
    zero = PidGains(0.0, 0.0, 0.0)
    ctl = {"fin": DiscretePid(zero, Ts), "thruster": DiscretePid(zero, Ts)}
    dist = Disturbances(fin=1.0, fin_start=0.5, thruster=0.3, thruster_start=0.7)
    res = simulate(condition("high"), ctl, duration=3.0, reference=0.0, disturbances=dist)
    tr = res.traces[0]
    assert not np.any(tr[:, SIGNALS.index("u_fin")])  # commands are the controllers' only
    af = tr[:, SIGNALS.index("act_fin")]
    at = tr[:, SIGNALS.index("act_thruster")]
    k05 = 50
    assert not np.any(af[: k05 + 2])  # 1 sample of transport delay, then the servo
    assert af[-1] == pytest.approx(1.0, abs=1e-6) and at[-1] == pytest.approx(0.3, abs=1e-6)
    df = res.to_dataframe()
    assert df["d_fin"].iloc[k05] == 1.0 and df["d_fin"].iloc[k05 - 1] == 0.0


def test_divergence_is_flagged_and_stops():
    bad = {"fin": DiscretePid(PidGains(-5.0, 0.0, 0.0), Ts)}
    res = simulate(condition("low"), bad, duration=50.0, limits=False, divergence_bound=1e3)
    m = res.metrics
    assert m.diverged[0]
    td = m.divergence_time[0]
    assert 0 < td < 50
    k = round(td / Ts)
    roll = res.signal("roll")[0]
    assert np.all(np.isfinite(roll[:k])) and np.all(np.isnan(roll[k:]))
    assert abs(roll[k - 1]) <= 1e3
    assert m.iae[0] == math.inf and math.isnan(m.overshoot[0])
    # and without traces the same flag and time
    res2 = simulate(condition("low"), bad, duration=50.0, limits=False, divergence_bound=1e3,
                    record=False)
    assert res2.traces is None and res2.metrics.divergence_time[0] == td


def test_non_finite_state_is_divergence_not_nan():
    huge = {"fin": DiscretePid(PidGains(1e300, 0.0, 0.0), Ts)}
    res = simulate(condition("low"), huge, duration=5.0, limits=False)
    assert res.metrics.diverged[0]
    assert not np.any(np.isnan(res.metrics.iae))


def test_unused_actuator_and_limits():
    res = simulate(condition("low"), {"fin": DiscretePid(FIN, Ts)}, duration=5.0)
    assert not np.any(res.signal("u_thruster"))
    assert np.max(np.abs(res.signal("u_fin"))) == 10.0
    assert res.metrics.saturated_thruster[0] == 0.0
    eff = res.controllers[0]["fin"]
    assert (eff.u_min, eff.u_max) == (-10.0, 10.0)
    nol = simulate(condition("low"), {"fin": DiscretePid(FIN, Ts)}, duration=5.0, limits=False)
    assert np.max(np.abs(nol.signal("u_fin"))) > 10.0


@pytest.mark.parametrize("primary", ["fin", "thruster"])
def test_pair_mode_equals_fine_grid_reference(primary):
    """Shared-integral pair (one integral, saturation overflow to the other actuator, its
    anti-windup on what the other cannot deliver) in the kernel equals the same equations
    stepped in Python (pair_step) on an expm fine-grid plant, with limits biting."""
    plant = condition("high")
    other = "thruster" if primary == "fin" else "fin"
    gains = {"fin": FIN, "thruster": THR}
    ratio = plant.A1 / plant.KA3 if primary == "fin" else plant.KA3 / plant.A1
    ctl = {primary: DiscretePid(gains[primary], Ts, overflow=ratio),
           other: DiscretePid(PidGains(kp=gains[other].kp, ki=0.0, kd=gains[other].kd), Ts)}
    ctl = {ch: c.replace(u_min=-plant.actuator(ch).limit, u_max=plant.actuator(ch).limit)
           for ch, c in ctl.items()}
    dist = Disturbances(fin=1.0, fin_start=1.0, thruster=0.3, thruster_start=1.5)
    res = simulate(plant, ctl, duration=4.0, limits=True, disturbances=dist)
    ref = _fine_grid_loop(plant, ctl, 4.0, 1, dist=dist)
    tr = res.traces[0]
    for j, name in enumerate(("roll_measured", "roll", "u_fin", "u_thruster")):
        assert _relerr(tr[:, SIGNALS.index(name)], ref[:, j]) < 1e-10, name
    # the limits bite (overflow and anti-windup are exercised)
    assert res.metrics.saturated_fin[0] > 0 or res.metrics.saturated_thruster[0] > 0
    # the secondary has no integral of its own
    assert res.integrators[0, 1 if primary == "fin" else 0] == 0.0


def test_pair_mode_rejects_two_integrals():
    from gpcpid.errors import InputError

    plant = condition("high")
    ctl = {"fin": DiscretePid(FIN, Ts, overflow=0.05), "thruster": DiscretePid(THR, Ts)}
    with pytest.raises(InputError, match=r"controllers\.thruster\.ki"):
        simulate(plant, ctl, duration=1.0)
