"""Disk margins (skew 0) of the sampled loop with the exact delay, against python-control's
``disk_margins`` on the same discrete loop (the delay a whole number of samples, ``z^-d``), and
the two-input multiloop margin against a destabilising diagonal perturbation built here."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest

from gpcpid.analysis.disk_margins import (
    DiskMargin,
    branches_cg,
    break_point_disk_margins,
    disk_margin_from_function,
    loop_disk_margin,
    mu_diagonal_2x2,
    multiloop_disk_margin_from_function,
    sigma_max_2x2,
)
from gpcpid.analysis.freqresp import LoopResponse, frequency_grid
from gpcpid.control.pid import PidGains, pid_tf
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant import condition

TS = 0.01
PLANT = control.tf([1.0], [1.0, 0.5, 0.0])  # 1/(s (s + 0.5)), delay 0.05 s = 5 samples
DELAY = 0.05


def _z_delay(d: int, Ts: float) -> control.TransferFunction:
    return control.tf([1.0], [1.0] + [0.0] * d, Ts)


def _pc_disk(L, w: np.ndarray) -> tuple[float, float, float]:
    """python-control's worst-case ``(alpha, DGM [dB], DPM [deg])`` on the grid ``w``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dm, dgm, dpm = control.disk_margins(L, w, skew=0.0)
    return float(dm), float(dgm), float(dpm)


def _grid_with(w_extra: float, Ts: float) -> np.ndarray:
    """The margins' grid with the critical frequency added (python-control then sees the
    refined peak too)."""
    return np.unique(np.append(frequency_grid(Ts, 1e-4, 20000), w_extra))


def _check_against(dk: DiskMargin, L, Ts: float, rel: float = 1e-6) -> None:
    alpha, dgm, dpm = _pc_disk(L, _grid_with(dk.w, Ts))
    assert dk.alpha == pytest.approx(alpha, rel=rel)
    assert dk.gain_upper_db == pytest.approx(dgm, rel=rel)
    assert dk.gain_lower_db == pytest.approx(-dgm, rel=rel)
    assert dk.phase_deg == pytest.approx(dpm, rel=rel)


@pytest.mark.parametrize(("kp", "ki", "kd"), [(0.3, 0.05, 0.2), (1.0, 0.2, 0.5), (0.2, 0.01, 0.0)])
def test_siso_against_python_control(kp: float, ki: float, kd: float) -> None:
    _, Cy = pid_tf(PidGains(kp, ki, kd, 0.02), TS)
    lf = LoopResponse(Cy, PLANT, DELAY, TS)
    dk = disk_margin_from_function(lf, TS, stable=True)
    L = Cy * control.c2d(control.ss(PLANT), TS, "zoh") * _z_delay(5, TS)
    _check_against(dk, L, TS)
    # the critical point is where |S - 1/2| peaks (python-control's frequency response; the
    # peak is flat and the two responses agree to ~4e-8, so its frequency is defined to ~1e-4)
    S = control.feedback(control.ss([], [], [], 1.0, TS), L)
    w = _grid_with(dk.w, TS)
    mag = np.abs(S.frequency_response(w).frdata[0, 0] - 0.5)
    assert dk.w == pytest.approx(w[int(np.argmax(mag))], rel=1e-3)
    assert 1.0 / dk.alpha == pytest.approx(np.max(mag), rel=1e-7)
    # disk margins inside the classic ones (gain alone, phase alone are disk perturbations)
    from gpcpid.analysis.margins import loop_margins

    m = loop_margins(Cy, PLANT, DELAY, TS)
    assert m.stable is True
    assert dk.gain_upper_db <= m.gain_upper_db + 1e-9
    assert dk.gain_lower_db >= m.gain_lower_db - 1e-9
    assert dk.phase_deg <= m.phase_deg + 1e-9


def test_disk_formulas() -> None:
    """skew 0: gamma = (1 + a/2)/(1 - a/2), DPM = 2 atan(a/2), python-control's formulas."""
    dk = DiskMargin.from_alpha(0.5, 1.0, stable=True)
    assert dk.gain_upper_db == pytest.approx(20 * math.log10(1.25 / 0.75), rel=1e-14)
    assert dk.gain_lower_db == -dk.gain_upper_db
    g1, g2 = 0.75 / 1.25, 1.25 / 0.75
    assert dk.phase_deg == pytest.approx(math.degrees(math.acos((1 + g1 * g2) / (g1 + g2))))
    big = DiskMargin.from_alpha(2.5, 1.0, stable=True)
    assert big.gain_upper_db == math.inf and big.gain_lower_db == -math.inf
    unstable = DiskMargin.from_alpha(0.5, 1.0, stable=False)
    assert math.isnan(unstable.alpha) and unstable.stable is False
    assert set(dk.to_dict()) >= {"alpha", "gain_lower_db", "gain_upper_db", "phase_deg", "w"}


def test_loop_disk_margin_carries_the_verdict() -> None:
    """python-control inputs; an unstable loop has no disk margin (never a positive one)."""
    _, Cy = pid_tf(PidGains(0.3, 0.05, 0.2, 0.02), TS)
    a = loop_disk_margin(Cy, PLANT, DELAY, TS)
    b = disk_margin_from_function(LoopResponse(Cy, PLANT, DELAY, TS), TS, stable=True)
    assert a == b and a.stable is True
    _, hot = pid_tf(PidGains(60.0, 5.0, 0.0, 0.02), TS)
    bad = loop_disk_margin(hot, PLANT, DELAY, TS)
    assert bad.stable is False and math.isnan(bad.alpha) and math.isnan(bad.phase_deg)
    raw = loop_disk_margin(hot, PLANT, DELAY, TS, check_stability=False)
    assert raw.stable is None and raw.alpha > 0


@pytest.fixture(scope="module")
def high():
    return design_autopilot(condition("high"), "both")


def _pc_channel(d, ch: str):
    """``(Cy, Gd)`` of a channel as python-control discrete state spaces (the 10 ms actuator
    delay as z^-1)."""
    num, den, L = d.plant.channel_coeffs(ch)
    nd = round(L / d.Ts)
    assert nd * d.Ts == pytest.approx(L, rel=1e-12)
    Gd = control.c2d(control.ss(control.tf(num, den)), d.Ts, "zoh") * _z_delay(nd, d.Ts)
    _, (cn, cd) = d.channels[ch].controller_coefficients()
    return control.ss(control.tf(cn, cd, d.Ts)), control.ss(Gd)


def test_roll_loop_at_a_time_against_python_control(high) -> None:
    """The design's disk margins at the sensor and at each actuator input (the other loop
    closed), against python-control's disk_margins of the same discrete loops."""
    mg = high.margins()
    (cf, gf), (ct, gt) = _pc_channel(high, "fin"), _pc_channel(high, "thruster")
    Lf, Lt = cf * gf, ct * gt
    one = control.ss([], [], [], 1.0, high.Ts)
    loops = {"loop": Lf + Lt, "fin": Lf * control.feedback(one, Lt),
             "thruster": Lt * control.feedback(one, Lf)}
    for key, L in loops.items():
        dk = mg[key]["disk"]
        _check_against(DiskMargin(dk["alpha"], dk["gain_lower_db"], dk["gain_upper_db"],
                                  dk["phase_deg"], dk["w"]), L, high.Ts, rel=1e-5)
        assert dk["stable"] is True and dk["inputs"] == 1


def _pc_input_loop(d):
    """The 2x2 loop at the plant input, ``L_in = C G`` (``C = [Cy_fin; Cy_thr]``, ``G = [Gd_fin,
    Gd_thr]``), built with python-control state spaces."""
    (cf, gf), (ct, gt) = _pc_channel(d, "fin"), _pc_channel(d, "thruster")
    return _stack(cf, ct, column=True) * _stack(gf, gt, column=False)


def _stack(a, b, column: bool):
    """``[a; b]`` (one input, two outputs) or ``[a, b]`` (two inputs, one output)."""
    na, nb = a.nstates, b.nstates
    A = np.block([[a.A, np.zeros((na, nb))], [np.zeros((nb, na)), b.A]])
    if column:
        B, D = np.vstack([a.B, b.B]), np.vstack([a.D, b.D])
        C = np.block([[a.C, np.zeros((1, nb))], [np.zeros((1, na)), b.C]])
    else:
        B = np.block([[a.B, np.zeros((na, 1))], [np.zeros((nb, 1)), b.B]])
        C, D = np.hstack([a.C, b.C]), np.hstack([a.D, b.D])
    return control.ss(A, B, C, D, a.dt)


def test_multiloop_against_python_control(high) -> None:
    """python-control's MIMO disk_margins (mu upper bound by SLICOT AB13MD, needs slycot)."""
    pytest.importorskip("slycot")
    dk = high.margins()["loop"]["multiloop_disk"]
    Lin = _pc_input_loop(high)
    w = np.unique(np.append(np.geomspace(dk["w"] / 3, dk["w"] * 3, 400), dk["w"]))
    alpha, dgm, dpm = _pc_disk(Lin, w)
    assert dk["alpha"] == pytest.approx(alpha, rel=1e-6)
    assert dk["gain_upper_db"] == pytest.approx(dgm, rel=1e-6)
    assert dk["phase_deg"] == pytest.approx(dpm, rel=1e-6)


def test_multiloop_is_a_destabilising_diagonal_perturbation(high) -> None:
    """Independent of mu theory: at the critical frequency, independent factors
    ``f_i = (1 + d_i/2)/(1 - d_i/2)`` at the two inputs with ``max |d_i| = alpha`` (found by a
    brute-force search here) put a closed-loop pole on the unit circle: ``det(I + L_in F) = 0``
    with ``L_in`` python-control's; no smaller pair does (the minimum of the search)."""
    from scipy.optimize import minimize

    mg = high.margins()
    dk = mg["loop"]["multiloop_disk"]
    Lw = _pc_input_loop(high).frequency_response([dk["w"]]).frdata[:, :, 0]
    M = np.linalg.inv(np.eye(2) + Lw) - 0.5 * np.eye(2)
    det = np.linalg.det(M)

    def size(x: np.ndarray) -> float:
        d1 = x[0] + 1j * x[1]
        d2 = (1 - M[0, 0] * d1) / (M[1, 1] - det * d1)  # det(I - M diag(d1, d2)) = 0
        return max(abs(d1), abs(d2))

    r, th = np.meshgrid(np.linspace(0.01, 3, 150), np.linspace(-math.pi, math.pi, 361))
    starts = np.column_stack([(r * np.cos(th)).ravel(), (r * np.sin(th)).ravel()])
    vals = np.array([size(x) for x in starts])
    best = min((minimize(size, starts[k], method="Nelder-Mead",
                         options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 4000})
                for k in np.argsort(vals)[:5]), key=lambda res: res.fun)
    assert best.fun == pytest.approx(dk["alpha"], rel=1e-4)
    d1 = best.x[0] + 1j * best.x[1]
    d2 = (1 - M[0, 0] * d1) / (M[1, 1] - det * d1)
    F = np.diag([(1 + d / 2) / (1 - d / 2) for d in (d1, d2)])
    assert abs(np.linalg.det(np.eye(2) + Lw @ F)) < 1e-6 * np.linalg.norm(np.eye(2) + Lw)
    # both inputs at once take less than either alone; the unstructured bound is below both
    assert dk["alpha"] <= min(mg["fin"]["disk"]["alpha"], mg["thruster"]["disk"]["alpha"])
    assert dk["alpha_unstructured"] <= dk["alpha"]
    assert dk["inputs"] == 2 and dk["stable"] is True


def test_mu_closed_form_against_numerical_d_scaling() -> None:
    """``inf_d sigma_max(D M D^-1)`` by a dense search over ``d`` (numpy SVD) equals the closed
    form; ``sigma_max`` equals numpy's."""
    rng = np.random.default_rng(3)
    M = rng.normal(size=(50, 2, 2)) + 1j * rng.normal(size=(50, 2, 2))
    M[0, 0, 1] = 0.0  # triangular: mu = max |eigenvalue|
    d = np.geomspace(1e-4, 1e4, 20001)
    for k in range(M.shape[0]):
        s = [np.linalg.svd(np.array([[M[k, 0, 0], x * M[k, 0, 1]], [M[k, 1, 0] / x, M[k, 1, 1]]]),
                           compute_uv=False)[0] for x in d[::20]]
        j = int(np.argmin(s)) * 20
        fine = d[max(j - 20, 0):j + 21]
        s = min(np.linalg.svd(np.array([[M[k, 0, 0], x * M[k, 0, 1]],
                                        [M[k, 1, 0] / x, M[k, 1, 1]]]), compute_uv=False)[0]
                for x in fine)
        assert mu_diagonal_2x2(M[k]) == pytest.approx(s, rel=1e-6)
        assert sigma_max_2x2(M[k]) == pytest.approx(np.linalg.svd(M[k], compute_uv=False)[0],
                                                    rel=1e-12)
    assert mu_diagonal_2x2(M[0]) == pytest.approx(max(abs(M[0, 0, 0]), abs(M[0, 1, 1])))


def test_function_forms_agree(high) -> None:
    """``multiloop_disk_margin_from_function`` of ``L_in`` built from the branches equals
    ``break_point_disk_margins``; one actuator gives no multiloop margin."""
    br = high._branches()
    bp = break_point_disk_margins(branches_cg(br), high.Ts, stable=True)

    def Lin(w: np.ndarray) -> np.ndarray:
        c, g = branches_cg(br)(w)
        return c.T[:, :, None] * g.T[:, None, :]

    ml = multiloop_disk_margin_from_function(Lin, high.Ts, stable=True)
    assert ml.alpha == pytest.approx(bp.multiloop.alpha, rel=1e-9)
    single = break_point_disk_margins(branches_cg(br[:1]), high.Ts, stable=True)
    assert single.multiloop is None
    assert single.sensor.alpha == pytest.approx(single.inputs[0].alpha, rel=1e-12)


#: the PIDs of the high condition's default design before issue 19 (shared integral on the fin):
#: a stable loop whose thruster input has a gain crossover below -180 deg
FIN_PID = PidGains(41.07, 4666.6, 13.907, 0.01)
THRUSTER_PD = PidGains(64.69, 0.0, 21.90, 0.01)


def test_roll_classic_margins_at_the_thruster_input() -> None:
    """The issue's case: the stable loop broken at the thruster input (fin loop closed) has a
    gain crossover below -180 deg (signed PM -32 deg). Its phase and delay margins are the
    sizes of the smallest destabilising lead/lag and delay, never negative; upper and lower
    gain margins by name; all against python-control's FRD margins of the same loop, and the
    delay margin against the closed-loop poles with extra thruster delay."""
    from gpcpid.analysis.margins import loop_margins_at_input

    plant, Ts = condition("high"), 0.01
    (Gf, df), (Gt, dt) = plant.channel("fin"), plant.channel("thruster")
    assert df == dt == pytest.approx(Ts)
    Cf, Ct = pid_tf(FIN_PID, Ts)[1], pid_tf(THRUSTER_PD, Ts)[1]
    Ct = control.minreal(Ct, verbose=False)  # no integral: the PID's z = 1 cancels
    cf, ct = control.ss(Cf), control.ss(Ct)
    gf, gt = (control.c2d(control.ss(G), Ts, "zoh") * _z_delay(1, Ts) for G in (Gf, Gt))

    def rho(extra: int) -> float:
        """Spectral radius with ``extra`` samples more delay at the thruster input (the
        parallel realisation's second rigid-body integrator, z = 1, is unobservable and left
        out)."""
        p = control.feedback(cf * gf + ct * gt * _z_delay(extra, Ts), 1).poles()
        return float(np.max(np.abs(p[np.abs(p - 1.0) > 1e-9])))

    assert rho(0) < 1.0
    mg = loop_margins_at_input([(Cf, Gf, df), (Ct, Gt, dt)], 1, Ts, stable=True).to_dict()
    assert mg["phase_signed_deg"] < 0 < mg["phase_deg"] and mg["delay_s"] > 0
    one = control.ss([], [], [], 1.0, Ts)
    L = ct * gt * control.feedback(one, cf * gf)
    w = frequency_grid(Ts, 1e-4, 20000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, _, wc, _ = control.stability_margins(control.frd(L, w), returnall=True)
    gm_db = 20 * np.log10(np.asarray(gm))
    assert mg["gain_upper_db"] == pytest.approx(np.min(gm_db[gm_db > 0]), rel=1e-5)
    assert mg["gain_lower_db"] == pytest.approx(np.max(gm_db[gm_db <= 0]), rel=1e-5)
    pm, wc = np.asarray(pm), np.asarray(wc)
    assert sorted(mg["gain_crossovers"]) == pytest.approx(sorted(wc), rel=1e-4)
    assert mg["phase_deg"] == pytest.approx(np.min(np.abs(pm)), rel=1e-5)
    assert mg["delay_s"] == pytest.approx(np.min(np.radians(np.mod(pm, 360)) / wc), rel=1e-4)
    # stable up to floor(DM / Ts) extra samples, unstable one sample later
    k = math.floor(mg["delay_s"] / Ts)
    assert rho(k) < 1.0 < rho(k + 1)
