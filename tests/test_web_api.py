"""gpcpid serve: every API endpoint without a browser (Starlette's TestClient).

The numbers the API returns are checked against the library called directly with the same
inputs (design, margins, simulation, ZN) and, for Ms and the plant's frequency response,
against python-control's discretisation, an implementation independent of both."""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

with warnings.catch_warnings():  # starlette >= 1.x nudges towards httpx2; httpx still works
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from gpcpid import condition, design_autopilot, from_physical, simulate, zn_gains
from gpcpid.analysis.freqresp import RollPlantResponse
from gpcpid.cli import main
from gpcpid.files.jsonio import jsonable
from gpcpid.web import arrays, inputs, loop, simulation, update
from gpcpid.web.app import MAX_BODY, BusyError, Jobs, TimeLimitError, create_app

warnings.filterwarnings("ignore", message=".*httpx.*", category=DeprecationWarning)

HIGH_R = {"fin": 125.0, "thruster": 250.0}
MANUAL = {"R_fin": 125.0, "R_thruster": 250.0}  # manual weights: no weight search


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as `gpcpid serve` does
        yield


@pytest.fixture(scope="module")
def client():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with TestClient(create_app(timeout=900)) as c:  # (cold numba compiles inside)
            yield c


def _post(client, path, body, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return client.post(path, json=body, **kw)


def _close(a, b, rel=1e-9, abs_=1e-12):
    if a is None or b is None or (isinstance(b, float) and not math.isfinite(b)):
        return a is None and (b is None or not math.isfinite(b))
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


# ---------------------------------------------------------------- page and assets
def test_page_and_assets_are_local(client):
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    html = r.text
    assert "http://" not in html and "https://" not in html  # no CDN: works offline
    for src in ("/static/app.js", "/static/app.css", "/static/plotly.min.js"):
        assert src in html
        a = client.get(src)
        assert a.status_code == 200 and len(a.content) > 1000
    assert b"plotly.js" in client.get("/static/plotly.min.js").content[:300]
    js = client.get("/static/app.js").text
    assert "http://" not in js and "https://" not in js


@pytest.mark.parametrize("path", ["/static/index.py", "/static/..%2Fcompute.py",
                                  "/static/%2e%2e%2fapp.py", "/static/../app.py"])
def test_static_serves_only_its_fixed_files(client, path):
    assert client.get(path).status_code == 404


def test_defaults(client):
    d = client.get("/api/defaults").json()
    assert set(d["conditions"]) == {"high", "middle", "low"}
    assert d["conditions"]["low"]["A1"] == 20.0 and d["conditions"]["low"]["R"]["fin"] == 1000.0
    assert "zn" in d["baselines"] and d["limits"]["max_body"] == MAX_BODY
    caps = d["capabilities"]
    assert isinstance(caps["auto_weights"], bool) and "reduction" in caps["options"]


# ---------------------------------------------------------------- update vs the library
def _independent_ms(design, Ts):
    """Ms and Mt from python-control: the plant discretised by ``c2d`` (ZOH) with its delay
    of exactly one sample as ``z^-1``, the controllers' transfer functions, a dense grid."""
    import control

    plant = design.plant
    w = np.geomspace(1e-3, math.pi / Ts, 60000)
    L = np.zeros(w.size, dtype=complex)
    z = np.exp(1j * w * Ts)
    for ch, cd in design.channels.items():
        G, delay = plant.channel(ch)
        assert math.isclose(delay, Ts)  # one whole sample
        Gd = control.c2d(G, Ts, "zoh")
        (_, _), (ny, dy) = cd.controller_coefficients()
        Gz = np.polyval(Gd.num[0][0], z) / np.polyval(Gd.den[0][0], z) / z
        L += np.polyval(ny, z) / np.polyval(dy, z) * Gz
    return float(np.max(1 / np.abs(1 + L))), float(np.max(np.abs(L / (1 + L))))


def test_update_matches_library(client):
    r = _post(client, "/api/update", {"design": {"R_fin": 80.0}})
    assert r.status_code == 200, r.text
    out = r.json()
    d = design_autopilot(condition("high"), "both", p=30, m=6, Ts=0.01, R_fin=80.0,
                         R_thruster=HIGH_R["thruster"])
    g = out["controllers"]["gpc"]
    for ch, cd in d.channels.items():
        for k, v in cd.gains.to_dict().items():
            assert _close(g["gains"][ch][k], v), (ch, k)
    lib = d.margins()["loop"]  # the library's exact margins (20000-point grid)
    for k in ("gain_db", "phase_deg", "delay_s", "wc"):
        assert _close(g["margins"][k], lib[k], rel=1e-7), k
    assert _close(g["spectral_radius"], d.spectral_radius, rel=1e-9)
    assert g["stable"] is d.stable
    ms, mt = _independent_ms(d, 0.01)
    assert _close(g["ms"], ms, rel=2e-4) and _close(g["mt"], mt, rel=2e-4)
    assert g["ms"] >= ms * (1 - 1e-9)  # refined maximum is not below the grid's
    res = simulate(condition("high"), d, duration=200.0, reference="step:20")
    met = jsonable(res.metrics.run(0))
    for k, v in met.items():
        assert _close(g["runs"][0]["metrics"][k], v, rel=1e-12) if v is not None and not \
            isinstance(v, bool) else g["runs"][0]["metrics"][k] == v, k
    # traces: decimated envelope keeps the extremes of the real roll trace
    roll = arrays.decode_array(g["runs"][0]["trace"]["roll"]["y"])
    assert math.isclose(roll.max(), res.signal("roll")[0].max(), rel_tol=1e-6)
    t = arrays.decode_array(g["runs"][0]["trace"]["roll"]["t"])
    assert t[0] == 0 and math.isclose(t[-1], 200.0, rel_tol=1e-6) and np.all(np.diff(t) > 0)
    # the baseline: textbook ZN on each actuator channel
    b = out["controllers"]["baseline"]
    for ch in ("fin", "thruster"):
        z = zn_gains(*condition("high").channel(ch), "pid", tf=0.01)
        assert _close(b["gains"][ch]["kp"], z.gains.kp) and _close(b["gains"][ch]["ki"],
                                                                    z.gains.ki)
    fr = {k: arrays.decode_array(v) for k, v in g["freq"].items()}
    assert fr["w"].size == loop.N_GRID // loop.PLOT_STRIDE
    assert np.allclose(fr["mag_db"], 20 * np.log10(np.hypot(fr["re"], fr["im"])), atol=1e-3)


def test_plant_response_and_poles_match_library():
    from gpcpid.analysis.closed_loop import closed_loop_poles
    from gpcpid.analysis.freqresp import plant_frequency_response

    plant = condition("middle").replace(
        fin=condition("middle").fin.__class__(w=60.0, eta=0.6, delay=0.013, limit=10.0,
                                              name="fin"))
    pr = RollPlantResponse(plant, 0.01)
    w = np.array([1e-3, 0.1, 1.0, 7.3, 100.0, math.pi / 0.01])
    got = pr(w)
    for i, ch in enumerate(("fin", "thruster")):
        ref = plant_frequency_response(*plant.channel(ch), 0.01, w)
        assert np.allclose(got[i], ref, rtol=1e-9, atol=0)
    d = design_autopilot(plant, "both")
    fb = {ch: cd.controller_coefficients()[1] for ch, cd in d.channels.items()}
    assert np.allclose(np.sort_complex(pr.closed_loop_poles(fb)),
                       np.sort_complex(closed_loop_poles(plant, fb, 0.01)), atol=1e-9)


def test_custom_physical_and_uncertainty(client):
    body = {"plant": {"mode": "physical", "condition": "low",
                      "physical": {"qbar": "20000", "V": 400}},
            "scenario": {"uncertainty": True, "duration": 50, "step": 10},
            "design": {"R_fin": 1000, "R_thruster": 10000},  # manual weights (fast)
            "baseline": {"method": "none"}}
    r = _post(client, "/api/update", body)
    assert r.status_code == 200, r.text
    out = r.json()
    phys = dict(inputs.PHYSICAL_DEFAULTS, qbar=20000.0, V=400.0)
    q = from_physical(**phys)
    assert _close(out["plant"]["A1"], q.A1) and _close(out["plant"]["A2"], q.A2)
    assert "baseline" not in out["controllers"]
    runs = out["controllers"]["gpc"]["runs"]
    assert next(r_["label"] for r_ in runs) == "nominal" and len(runs) == 5
    plant = condition("low").replace(A1=q.A1, A2=q.A2, KA3=q.KA3)
    d = design_autopilot(plant, "both", R_fin=1000.0, R_thruster=10000.0)
    corner = plant.replace(A1=plant.A1 * 1.3, A2=plant.A2 * 0.7)
    res = simulate(corner, d, duration=50.0, reference="step:10")  # the library runs d
    got = next(r_ for r_ in runs if r_["label"] == "A1×1.3, A2×0.7")["metrics"]
    assert _close(got["iae"], float(res.metrics.iae[0]), rel=1e-12)


def test_custom_coefficients_and_text_numbers(client):
    r = _post(client, "/api/update", {"plant": {"mode": "custom", "A1": "0.5", "A2": "0.2",
                                                "KA3": "0.35"},
                                      "design": {"p": "40", "m": "5", "R_fin": "300"},
                                      "scenario": {"duration": "20"}})
    assert r.status_code == 200, r.text
    d = design_autopilot(condition("high").replace(A1=0.5, A2=0.2), "both", p=40, m=5,
                         R_fin=300.0, R_thruster=250.0)
    assert _close(r.json()["controllers"]["gpc"]["gains"]["fin"]["ki"],
                  d.channels["fin"].gains.ki)


# ---------------------------------------------------------------- bad input
BAD = [
    ({"design": {"Ts": -1}}, "design.Ts", "Ts: must be a finite number > 0"),
    ({"design": {"Ts": "abc"}}, "design.Ts", "Ts: must be a finite number"),
    ({"design": {"Ts": ""}}, "design.Ts", "Ts: must be a finite number"),
    ({"design": {"p": 2.5}}, "design.p", "p: must be an integer in [1, 2000]"),
    ({"design": {"m": 40}}, "design.m", "m: control horizon must be <= prediction horizon"),
    ({"design": {"R_fin": 0}}, "design.R_fin", "R_fin: must be a finite number > 0"),
    ({"design": {"R_thruster": "nan"}}, "design.R_thruster", "R_thruster: must be a finite"),
    ({"design": {"actuators": "rudder"}}, "design.actuators", "actuators: must be one of"),
    ({"design": {"options": {"reduction": "magic"}}}, "design.options.reduction",
     "reduction: must be one of"),
    ({"design": {"options": {"exec": "rm -rf /"}}}, "design.options.exec",
     "exec: unknown design option"),
    ({"design": {"options": {"tau_f": [1, 2]}}}, "design.options.tau_f", "tau_f: must be a"),
    ({"plant": {"fin": {"limit": -3}}}, "plant.fin.limit", "limit: must be a finite number > 0"),
    ({"plant": {"thruster": {"delay": -0.1}}}, "plant.thruster.delay",
     "delay: must be a finite number >= 0"),
    ({"plant": {"mode": "custom", "A1": "inf"}}, "plant.A1", "A1: must be a finite number"),
    ({"plant": {"mode": "custom", "A1": 0, "KA3": 0}}, "plant.A1",
     "A1/KA3: at least one actuator must have non-zero effectiveness"),
    ({"plant": {"mode": "physical", "physical": {"V": 0}}}, "plant.physical.V",
     "V: must be a finite number > 0"),
    ({"plant": {"condition": "space"}}, "plant.condition", "condition: must be one of"),
    ({"scenario": {"duration": 5000}}, "scenario.duration", "duration: must be at most 1000"),
    ({"scenario": {"noise_var": -1}}, "scenario.noise_var", "noise_var: must be a finite number"),
    ({"scenario": {"seed": -1}}, "scenario.seed", "seed: must be an integer"),
    ({"scenario": {"limits": "yes"}}, "scenario.limits", "limits: must be true or false"),
    ({"scenario": {"reference": "csv:/etc/passwd"}}, "scenario.reference", "unknown key"),
    ({"scenario": {"step": None}}, "scenario.step", "step: must be a finite number"),
    ({"baseline": {"method": "eval"}}, "baseline.method", "method: must be one of"),
    ({"controller": {"anti_windup": 3}}, "controller.anti_windup", "anti_windup: must be one"),
    ({"plant": 3}, "plant", "must be a JSON object"),
    ({"output": "/tmp/x"}, "output", "unknown key"),
]


@pytest.mark.parametrize("body,field,msg", BAD)
def test_bad_input_names_the_field(client, body, field, msg):
    r = _post(client, "/api/update", body)
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["field"] == field
    assert err["message"].startswith(msg) or msg in err["message"], err["message"]
    assert "\n" not in err["message"] and "Traceback" not in err["message"]


def test_design_error_from_the_library_is_mapped_to_its_field(client):
    # a value only the library's design refuses (reduction method), passed through options
    r = _post(client, "/api/update", {"design": {"options": {"delay_rule": "nearest"},
                                                 **MANUAL}})
    assert r.status_code == 422
    assert r.json()["error"] == {"field": "design.options.delay_rule",
                                 "message": "delay_rule: must be one of ['round', 'floor', "
                                            "'ceil'] (got 'nearest')"}


def test_default_page_runs_what_the_library_runs(client):
    """With the page's defaults (automatic weights, the library's anti-windup) the GPC-PID is
    run as the library runs its design: the design's PIDs (conditional integration) and its
    reference model, so the table shows gpcpid's own default result (the 20-degree step at
    high altitude settles in about 11 s, not the 40 s of the bare max-ki PID)."""
    r = _post(client, "/api/update", {"baseline": {"method": "none"}})
    assert r.status_code == 200, r.text
    g = r.json()["controllers"]["gpc"]
    d = design_autopilot(condition("high"), "both", p=30, m=6, ms=1.6)
    assert d.reference_model is not None
    res = simulate(condition("high"), d, duration=200.0, reference="step:20")
    met = jsonable(res.metrics.run(0))
    for k, v in met.items():
        assert _close(g["runs"][0]["metrics"][k], v, rel=1e-12) if v is not None and not \
            isinstance(v, bool) else g["runs"][0]["metrics"][k] == v, k
    assert met["settling_time"] < 15.0 and met["overshoot"] < 10.0


def test_export_of_the_default_page_round_trips(client, tmp_path):
    """The default (automatic weights) GPC-PID exported as a scenario: gpcpid simulate designs
    the same controller and gives the page's metrics."""
    body = {"scenario": {"duration": 60}}
    r = _post(client, "/api/export/scenario?which=gpc", body)
    assert r.status_code == 200, r.text
    assert "anti_windup" not in r.text  # the design's own, as on the page
    path = tmp_path / "s.toml"
    path.write_text(r.text)
    res = CliRunner().invoke(main, ["simulate", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    got = json.loads((tmp_path / "out" / "metrics.json").read_text())["metrics"]
    page = _post(client, "/api/update", body).json()["controllers"]["gpc"]["runs"][0]["metrics"]
    for k in ("iae", "overshoot", "settling_time", "energy_fin", "energy_thruster", "rise_time"):
        assert _close(page[k], got[k], rel=1e-12), k


def test_automatic_weights_when_the_library_has_them(client):
    body = {"design": {"weights": "auto", "ms": 1.6}, "scenario": {"duration": 20},
            "baseline": {"method": "none"}}
    r = _post(client, "/api/update", body)
    if not inputs.capabilities()["auto_weights"]:
        assert r.status_code == 422 and r.json()["error"]["field"] == "design.weights"
        return
    assert r.status_code == 200, r.text
    out = r.json()
    d = design_autopilot(condition("high"), "both", p=30, m=6, ms=1.6)
    for ch, cd in d.channels.items():
        assert _close(out["controllers"]["gpc"]["gains"][ch]["ki"], cd.gains.ki)
    ex = out["design_extras"]
    lib = jsonable(d.to_dict())
    for key in ("tuning", "allocation", "time_optimal_s"):
        if key in lib:
            assert ex[key] == lib[key], key
    # the page's own Ms (exact response, refined peak) agrees with the library's
    if lib.get("loop", {}).get("ms") is not None:
        assert _close(out["controllers"]["gpc"]["ms"], lib["loop"]["ms"], rel=1e-6)
    bad = _post(client, "/api/update", dict(body, design={"weights": "auto", "ms": 0.5}))
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "design.ms"


def test_oversized_and_malformed_bodies(client):
    big = json.dumps({"design": {"options": {}}, "pad": "x" * (MAX_BODY + 10)})
    r = client.post("/api/update", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"]["field"] == "body"

    def chunks():  # no Content-Length: the stream itself is cut off
        for _ in range(MAX_BODY // 1024 + 2):
            yield b" " * 1024

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = client.post("/api/update", content=chunks())
    assert r.status_code == 413
    for body in (b"{not json", b"[1, 2]", b"\xff\xfe", b'"text"'):
        r = client.post("/api/update", content=body)
        assert r.status_code == 400 and r.json()["error"]["field"] == "body", body
    for path in ("/api/report", "/api/export/design", "/api/export/scenario"):
        r = client.post(path, content=big)
        assert r.status_code == 413
        assert _post(client, path, {"design": {"Ts": 0}}).status_code == 422
    assert client.get("/api/update").status_code == 405


# ---------------------------------------------------------------- supersession, pool
def test_newer_request_supersedes_older(client):
    ok = _post(client, "/api/update", {"client": "page-1", "seq": 5,
                                       "scenario": {"duration": 5}, "design": MANUAL})
    assert ok.status_code == 200
    stale = _post(client, "/api/update", {"client": "page-1", "seq": 4,
                                          "scenario": {"duration": 5}, "design": MANUAL})
    assert stale.status_code == 409 and stale.json() == {"superseded": True}
    other = _post(client, "/api/update", {"client": "page-2", "seq": 1,
                                          "scenario": {"duration": 5}, "design": MANUAL})
    assert other.status_code == 200
    bad = _post(client, "/api/update", {"client": "x" * 100, "seq": 1})
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "client"


def test_jobs_supersede_running_work_and_bound_the_queue():
    async def scenario():
        jobs = Jobs(workers=1, max_pending=2)
        started, release = threading.Event(), threading.Event()
        seen = []

        def slow(check):
            started.set()
            release.wait(5)
            try:
                check()
            except update.SupersededError:
                seen.append("superseded")
                raise
            return "old"

        t1 = asyncio.ensure_future(jobs.run("update", "c", 1, slow))
        await asyncio.get_running_loop().run_in_executor(None, started.wait, 5)
        t2 = asyncio.ensure_future(jobs.run("update", "c", 2, lambda check: "new"))
        await asyncio.sleep(0.05)
        with pytest.raises(BusyError):  # pool full: refused, not queued
            await jobs.run("update", "d", 1, lambda check: "third")
        release.set()
        with pytest.raises(update.SupersededError):
            await t1
        assert await t2 == "new" and seen == ["superseded"]
        jobs.close()

    asyncio.run(scenario())


def test_jobs_time_limit_answers_at_once_and_the_work_stops_at_its_next_check():
    async def scenario():
        jobs = Jobs(workers=1, max_pending=4, timeout=0.3)
        stages: list[int] = []
        gate = threading.Event()

        def long(check):
            for i in range(50):  # 50 stages of 0.1 s, checked between them
                stages.append(i)
                gate.wait(0.1)
                check()
            return "done"

        t0 = time.monotonic()
        first = asyncio.ensure_future(jobs.run("update", None, None, long))
        queued = asyncio.ensure_future(jobs.run("update", None, None, lambda check: "late"))
        with pytest.raises(TimeLimitError, match=r"time limit of 0\.3 s"):
            await first
        assert time.monotonic() - t0 < 0.3 + 0.25  # answered when the limit passed
        with pytest.raises(BusyError):  # waited the limit for the one worker, then refused
            await queued
        await asyncio.sleep(0.3)
        assert len(stages) <= 6 and jobs.busy() == 0  # the computation stopped at a check
        assert await jobs.run("update", None, None, lambda check: "next") == "next"
        jobs.close()
        with pytest.raises(TimeLimitError, match="stopping"):
            await jobs.run("update", None, None, lambda check: "after close")

    asyncio.run(scenario())


# ---------------------------------------------------------------- exports
def test_export_design_is_the_design_json(client):
    r = _post(client, "/api/export/design", {"design": {"R_thruster": 400}})
    assert r.status_code == 200
    assert 'filename="design.json"' in r.headers["content-disposition"]
    d = design_autopilot(condition("high"), "both", R_fin=125.0, R_thruster=400.0)
    assert r.json() == json.loads(json.dumps(jsonable(d.to_dict())))
    rep = _post(client, "/api/report", {"design": {"R_thruster": 400}})
    assert rep.status_code == 200 and rep.json() == r.json()


@pytest.mark.parametrize("which", ["gpc", "baseline"])
def test_export_scenario_round_trips_through_gpcpid_simulate(client, tmp_path, which):
    body = {"design": {"R_fin": 60}, "scenario": {"duration": 60, "disturbance": True,
                                                  "noise_var": 0.01, "seed": 3},
            "plant": {"mode": "custom", "A1": 0.05}}
    r = _post(client, f"/api/export/scenario?which={which}", body)
    assert r.status_code == 200, r.text
    path = tmp_path / "s.toml"
    path.write_text(r.text)
    res = CliRunner().invoke(main, ["simulate", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    got = json.loads((tmp_path / "out" / "metrics.json").read_text())["metrics"]
    page = _post(client, "/api/update", body).json()["controllers"][which]["runs"][0]["metrics"]
    for k in ("iae", "overshoot", "settling_time", "energy_fin", "energy_thruster",
              "error_variance", "rise_time"):
        assert _close(page[k], got[k], rel=1e-12), k


def test_export_scenario_refuses_unknown_which(client):
    r = _post(client, "/api/export/scenario?which=../../etc", {})
    assert r.status_code == 422 and r.json()["error"]["field"] == "which"


def test_export_gains_when_the_schema_cannot_express_the_design(client, tmp_path):
    body = {"design": {"q_integral": 3e-5}, "scenario": {"duration": 30}}
    text = _post(client, "/api/export/scenario", body).text
    assert "[controller.gains.fin]" in text and "q_integral=3e-05" in text
    (tmp_path / "s.toml").write_text(text)
    res = CliRunner().invoke(main, ["simulate", str(tmp_path / "s.toml"), "--out",
                                    str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    got = json.loads((tmp_path / "o" / "metrics.json").read_text())["metrics"]
    page = _post(client, "/api/update", body).json()["controllers"]["gpc"]["runs"][0]
    assert _close(page["metrics"]["iae"], got["iae"], rel=1e-12)


# ---------------------------------------------------------------- helpers
def test_envelope_keeps_every_peak():
    t = np.arange(20001) * 0.01
    rng = np.random.default_rng(1)
    y = rng.normal(size=t.size)
    y[12345] = 50.0
    y[777] = -40.0
    te, ye = simulation.envelope(t, y, buckets=500)
    assert ye.size <= 1000 and np.all(np.diff(te) > 0)
    assert ye.max() == 50.0 and ye.min() == -40.0
    y[5000:] = np.nan  # a diverged run: NaN after the divergence
    te, ye = simulation.envelope(t, y, buckets=500)
    assert np.all(np.isfinite(ye[te < 49.9]))
    s = arrays.encode_array(np.array([1.5, np.nan, -np.inf]))
    back = arrays.decode_array(s)
    assert back[0] == 1.5 and np.isnan(back[1]) and back[2] == -np.inf


def test_cli_serve_checks_its_flags(tmp_path):
    r = CliRunner().invoke(main, ["serve", "--port", "70000"])
    assert r.exit_code == 2 and "port: must be an integer in [1, 65535]" in r.output
    r = CliRunner().invoke(main, ["serve", "--host", "no such host.invalid"])
    assert r.exit_code == 2 and "host:" in r.output
    for bad in ("0", "nan", "-1", "1e9"):
        r = CliRunner().invoke(main, ["serve", "--timeout", bad])
        assert r.exit_code == 2 and r.output.startswith("gpcpid: error: --timeout: must be"), \
            (bad, r.output)
        assert len(r.output.strip().splitlines()) == 1


def test_cli_serve_warns_on_a_public_host_and_prints_its_url():
    import os
    import socket
    import subprocess
    import sys
    import time

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-m", "gpcpid.cli", "serve", "--host", "0.0.0.0",
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    lines = []
    try:
        t0 = time.monotonic()
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip())
            if "http://" in line or time.monotonic() - t0 > 120:
                break
        assert any(x.startswith("gpcpid: warning: serving on 0.0.0.0") for x in lines), lines
        assert f"http://127.0.0.1:{port}/" in lines[-1], lines
        for _ in range(100):  # uvicorn binds right after printing the URL
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/api/defaults", timeout=5)
                break
            except httpx.TransportError:
                time.sleep(0.1)
        assert r.status_code == 200 and "conditions" in r.json()
    finally:
        proc.terminate()
        proc.wait(10)


SHORT = {"duration": 20}


@pytest.mark.parametrize("body", [
    {"design": {"actuators": "fin"}},
    {"design": {"actuators": "thruster"}, "baseline": {"method": "zn-pi"}},
    {"scenario": {"limits": False, "step": -5}, "baseline": {"method": "zn-split"}},
    {"scenario": {"noise_var": 0.09, "seed": 7, "step": 0}, "baseline": {"method": "zn-fin"}},
    {"plant": {"thruster": {"limit": "inf"}}, "controller": {"anti_windup": "conditional"}},
    {"baseline": {"method": "gpc-paper"}, "controller": {"anti_windup": "none"}},
])
def test_update_variants(client, body):
    body = {k: dict(v) for k, v in body.items()}
    body.setdefault("design", {}).update({k: v for k, v in MANUAL.items()
                                          if k not in body["design"]})
    body.setdefault("scenario", {}).update({k: v for k, v in SHORT.items()
                                            if k not in body["scenario"]})
    r = _post(client, "/api/update", body)
    assert r.status_code == 200, r.text
    out = r.json()
    chans = {"fin": ["fin"], "thruster": ["thruster"]}.get(body["design"].get("actuators"),
                                                          ["fin", "thruster"])
    g = out["controllers"]["gpc"]
    assert sorted(g["gains"]) == sorted(chans)
    for ch in ("fin", "thruster"):
        u = arrays.decode_array(g["runs"][0]["trace"][f"u_{ch}"]["y"])
        assert (np.all(u == 0)) == (ch not in chans), ch  # an unused actuator is never driven
    if "baseline" in body and body["baseline"]["method"] == "zn-fin":
        assert sorted(out["controllers"]["baseline"]["gains"]) == ["fin"]
    if body["scenario"].get("limits") is False:
        assert out["limits"]["on"] is False
    m = g["runs"][0]["metrics"]
    if body["scenario"].get("step") == 0:
        assert m["overshoot"] is None  # no step: no step-response metrics (null, not NaN)
    # the exported scenario of every variant is accepted by the scenario schema
    assert _post(client, "/api/export/scenario", body).status_code == 200


def test_bode_phase_is_continuous_on_one_convention(client):
    """Both curves' phase: the angle of the same L (mod 360, checked against numpy's angle of
    the sent real and imaginary parts), continuous (unwrapped before the plot's thinning) and
    starting in [-360, 0] (the baseline used to start at +180, the GPC-PID at -180)."""
    r = _post(client, "/api/update", {"design": MANUAL, "scenario": {"duration": 5}})
    assert r.status_code == 200, r.text
    starts = []
    for key in ("gpc", "baseline"):
        f = r.json()["controllers"][key]["freq"]
        ph = arrays.decode_array(f["phase_deg"]).astype(float)
        L = arrays.decode_array(f["re"]).astype(float) + 1j * arrays.decode_array(f["im"])
        ok = np.isfinite(ph)
        wrapped = (ph[ok] - np.degrees(np.angle(L[ok])) + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(wrapped)) < 1e-2, key  # float32 transport
        assert np.max(np.abs(np.diff(ph[ok]))) < 90.0, key
        assert -360.0 <= ph[ok][0] <= 0.0, (key, ph[ok][0])
        starts.append(ph[ok][0])
    assert abs(starts[0] - starts[1]) < 90.0, starts
