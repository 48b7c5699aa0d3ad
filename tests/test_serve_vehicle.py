"""``gpcpid serve --vehicle FILE``: the page's presets are the vehicle file's points and its plant
the file's (docs/serve.md, "A vehicle file").

References: the paper's coefficients (eq. 26-28) for ``examples/paper_vehicle.toml``, the
coefficient formulas written out here for a second vehicle, the library's
``design_autopilot`` on ``Vehicle.plant_at`` / ``Vehicle.plant``, ``gpcpid design --vehicle``'s
JSON and the library's ``simulate``.
"""

from __future__ import annotations

import json
import math
import socket
import warnings
from pathlib import Path

import pytest
import tomllib
from click.testing import CliRunner

with warnings.catch_warnings():  # starlette >= 1.x nudges towards httpx2; httpx still works
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from gpcpid import design_autopilot, simulate
from gpcpid.cli import main
from gpcpid.files.jsonio import jsonable
from gpcpid.plant.vehicle_file import load_vehicle
from gpcpid.scenarios.schema import parse_scenario
from gpcpid.web.app import create_app
from gpcpid.web.vehicle import PageVehicle

warnings.filterwarnings("ignore", message=".*httpx.*", category=DeprecationWarning)

PAPER = Path(__file__).resolve().parents[1] / "examples" / "paper_vehicle.toml"
PAPER_COEF = {"high": (0.02, 0.1, 0.35), "middle": (1.0, 0.1, 0.35), "low": (20.0, 1.0, 0.35)}

OTHER = """
[vehicle]
name = "dart"
S = 0.05
d = 0.2
Ixx = 5.0
Cl_delta_a = 0.1
Cl_p = -20.0
arm = 0.3
force_gain = 10.0
sensor_noise = 0.05
Ts = 0.01

[vehicle.fin]
w = 50.0
eta = 0.7
delay = 0.02
limit = 12.0

[vehicle.thruster]
w = 80.0
eta = 0.7
delay = 0.015
limit = 2.5

[vehicle.sensor]
k = 1.0
wn = 500.0
xi = 0.7

[points.cruise]
qbar = 20000.0
speed = 500.0

[points.dash]
qbar = 60000.0
speed = 800.0
"""


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as `gpcpid serve` does
        yield


@pytest.fixture(scope="module")
def other_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("veh") / "dart.toml"
    p.write_text(OTHER, encoding="utf-8")
    return p


def _client(path: Path) -> TestClient:
    veh = PageVehicle(load_vehicle(path), str(path))
    return TestClient(create_app(timeout=900, vehicle=veh))


@pytest.fixture(scope="module")
def paper():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with _client(PAPER) as c:
            yield c


@pytest.fixture(scope="module")
def other(other_file):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with _client(other_file) as c:
            yield c


def _post(client, path, body):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return client.post(path, json=body)


def _gains_equal(got: dict, d, tol: float = 1e-12) -> None:
    assert set(got) == set(d.channels)
    for ch, cd in d.channels.items():
        for k, v in cd.gains.to_dict().items():
            g = got[ch][k]
            assert (g is None and not math.isfinite(v)) or abs(g - v) <= tol * max(1, abs(v)), \
                (ch, k, g, v)


# ------------------------------------------------------------------ the command line
def test_bad_vehicle_file_one_line_before_the_port(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(OTHER.replace("delay = 0.02", "delay = -1.0"), encoding="utf-8")
    with socket.socket() as s:  # a port that is taken: the vehicle is refused first
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        for path, field in ((bad, "vehicle.fin.delay"), (tmp_path / "none.toml", "--vehicle")):
            r = CliRunner().invoke(main, ["serve", "--vehicle", str(path), "--port",
                                          str(port)])
            assert r.exit_code == 2, r.output
            lines = r.output.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"gpcpid: error: {field}:"), lines
            assert "Traceback" not in r.output


def test_serve_passes_the_vehicle(monkeypatch, other_file):
    got = {}
    monkeypatch.setattr("gpcpid.web.app.serve", lambda *a, **kw: got.update(kw))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = CliRunner().invoke(main, ["serve", "--vehicle", str(other_file), "--port", str(port)])
    assert r.exit_code == 0, r.output
    assert got["vehicle"].names == ("cruise", "dash")
    assert got["vehicle"].vehicle == load_vehicle(other_file)
    r = CliRunner().invoke(main, ["serve", "--port", str(port)])
    assert r.exit_code == 0 and got["vehicle"] is None


# ------------------------------------------------------------------ the API
def test_defaults_list_the_points(paper, other):
    d = paper.get("/api/defaults").json()
    assert list(d["conditions"]) == ["high", "middle", "low"]
    for name, (A1, A2, KA3) in PAPER_COEF.items():
        c = d["conditions"][name]
        assert math.isclose(c["A1"], A1, rel_tol=1e-12) and math.isclose(c["A2"], A2,
                                                                         rel_tol=1e-12)
        assert math.isclose(c["KA3"], KA3, rel_tol=1e-12)
    assert d["conditions"]["high"]["qbar"] == 128.0 and d["conditions"]["high"]["speed"] == 374.5
    assert d["vehicle"]["name"] == "paper" and d["vehicle"]["file"] == str(PAPER)
    d = other.get("/api/defaults").json()
    assert list(d["conditions"]) == ["cruise", "dash"]
    S, dd, Ixx, Cld, Clp, arm, F = 0.05, 0.2, 5.0, 0.1, -20.0, 0.3, 10.0
    for name, (q, V) in {"cruise": (20000.0, 500.0), "dash": (60000.0, 800.0)}.items():
        c = d["conditions"][name]
        assert (c["qbar"], c["speed"]) == (q, V)
        assert math.isclose(c["A1"], q * S * dd * Cld / Ixx, rel_tol=1e-12)
        assert math.isclose(c["A2"], -q * S * dd ** 2 * Clp / (2 * V * Ixx), rel_tol=1e-12)
        assert math.isclose(c["KA3"], F * arm / Ixx, rel_tol=1e-12)
    df = d["defaults"]
    assert df["plant"]["condition"] == "cruise" and df["design"]["Ts"] == 0.01
    assert df["plant"]["fin"] == {"limit": 12.0, "delay": 0.02}
    assert df["plant"]["thruster"] == {"limit": 2.5, "delay": 0.015}
    assert set(df["plant"]["physical"]) == {"qbar", "V", "altitude"}
    assert d["vehicle"]["points"] == ["cruise", "dash"] and d["vehicle"]["sensor_noise"] == 0.05


@pytest.mark.parametrize("body, field", [
    ({"plant": {"condition": "high"}}, "plant.condition"),  # a paper name, not this vehicle's
    ({"plant": {"condition": "orbit"}}, "plant.condition"),
    ({"plant": {"mode": "physical", "physical": {"S": 1.0}}}, "plant.physical.S"),
    ({"plant": {"mode": "physical", "physical": {"V": 0}}}, "plant.physical.V"),
    ({"plant": {"mode": "physical", "physical": {"qbar": -5}}}, "plant.physical.qbar"),
])
def test_bad_point_names_the_field(other, body, field):
    r = _post(other, "/api/update", body)
    assert r.status_code in (400, 422), r.text
    err = r.json()["error"]
    assert err["field"] == field, err
    if field == "plant.condition":
        assert "['cruise', 'dash']" in err["message"]


def test_altitude_needs_a_vehicle():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with TestClient(create_app()) as c:
            r = c.post("/api/report", json={"plant": {"mode": "physical",
                                                      "physical": {"altitude": 1000}}})
            assert r.status_code == 422
            assert r.json()["error"]["field"] == "plant.physical.altitude"
            assert list(c.get("/api/defaults").json()["conditions"]) == ["high", "middle",
                                                                         "low"]


def test_paper_point_design_equals_gpcpid_design(paper):
    veh = load_vehicle(PAPER)
    r = _post(paper, "/api/report", {"plant": {"condition": "high"}})
    assert r.status_code == 200, r.text
    rep = r.json()
    d = design_autopilot(veh.plant_at("high"), "both", p=30, m=6, Ts=veh.Ts, ms=1.6,
                         sensor_noise=veh.sensor_noise)
    _gains_equal({ch: c["gains"] for ch, c in rep["channels"].items()}, d)
    cli = CliRunner().invoke(main, ["design", "--vehicle", str(PAPER), "--point", "high",
                                    "--p", "30", "--m", "6", "--json"])
    assert cli.exit_code == 0, cli.output
    ref = json.loads(cli.output)
    for ch in ("fin", "thruster"):
        for k, v in ref["channels"][ch]["gains"].items():
            assert rep["channels"][ch]["gains"][k] == pytest.approx(v, rel=1e-12, abs=1e-15)
    assert rep["vehicle"] == {"file": str(PAPER), "point": "high", "qbar": 128.0,
                              "speed": 374.5, "altitude": 45450.0}
    assert list(rep)[:2] == ["condition", "vehicle"]


def test_other_vehicle_design_and_run(other, other_file):
    """A vehicle unlike the paper's (actuators, delays, limits, sensor, sensor noise): the
    page's gains are the library's design on ``Vehicle.plant_at``, its run the library's
    simulation of that plant."""
    veh = load_vehicle(other_file)
    plant = veh.plant_at("dash")
    r = _post(other, "/api/update", {"plant": {"condition": "dash"},
                                     "scenario": {"duration": 20.0}})
    assert r.status_code == 200, r.text
    out = r.json()
    d = design_autopilot(plant, "both", p=30, m=6, Ts=veh.Ts, ms=1.6,
                         sensor_noise=veh.sensor_noise)
    g = out["controllers"]["gpc"]
    _gains_equal(g["gains"], d)
    assert out["limits"]["fin"] == 12.0 and out["limits"]["thruster"] == 2.5
    assert out["plant"]["condition"] == "dash" and out["Ts"] == veh.Ts
    res = simulate(plant, d, duration=20.0, reference="step:20")
    for k, v in jsonable(res.metrics.run(0)).items():
        got = g["runs"][0]["metrics"][k]
        if isinstance(v, float):
            assert got == pytest.approx(v, rel=1e-12, abs=1e-12), k
        else:
            assert got == v, k
    # the physical mode: Vehicle.plant at the typed flight condition
    r = _post(other, "/api/report", {"plant": {"mode": "physical", "physical": {
        "qbar": "35000", "V": 650, "altitude": ""}}})
    assert r.status_code == 200, r.text
    rep = r.json()
    d = design_autopilot(veh.plant(35000.0, 650.0), "both", p=30, m=6, Ts=veh.Ts, ms=1.6,
                         sensor_noise=veh.sensor_noise)
    _gains_equal({ch: c["gains"] for ch, c in rep["channels"].items()}, d)
    assert rep["vehicle"]["point"] is None and rep["vehicle"]["qbar"] == 35000.0


def test_scenario_export_carries_the_vehicle_plant(other, other_file):
    veh = load_vehicle(other_file)
    # automatic weights with the file's sensor noise (not the library's default): the
    # scenario's [design] has no key for it, and this design has no explicit-gains form
    r = _post(other, "/api/export/scenario", {"plant": {"condition": "cruise"}})
    assert r.status_code == 422 and r.json()["error"]["field"] == "export", r.text
    r = _post(other, "/api/export/scenario", {"plant": {"condition": "cruise"},
                                              "design": {"R_fin": 100, "R_thruster": 200}})
    assert r.status_code == 200, r.text
    sc = parse_scenario(tomllib.loads(r.text))
    p, want = sc.plant, veh.plant_at("cruise")
    assert (p.A1, p.A2, p.KA3) == (want.A1, want.A2, want.KA3)
    for part in ("fin", "thruster"):
        a, b = getattr(p, part), getattr(want, part)
        assert (a.w, a.eta, a.delay, a.limit) == (b.w, b.eta, b.delay, b.limit)
    assert (p.sensor.k, p.sensor.wn, p.sensor.xi) == (1.0, 500.0, 0.7)
    assert str(other_file) in r.text


def test_paper_name_on_another_plant_is_custom(tmp_path):
    """A point named after a paper condition whose plant is not that condition's takes the
    defaults of a custom plant (as ``gpcpid design --vehicle``), never the paper's weights;
    the paper vehicle's ``low`` takes the paper's (Tables 3-4)."""
    from gpcpid.defaults import DEFAULT_R
    from gpcpid.web.inputs import parse_inputs

    f = tmp_path / "named.toml"
    f.write_text(OTHER.replace("[points.dash]", "[points.low]"), encoding="utf-8")
    for path, want in ((f, DEFAULT_R["custom"]), (PAPER, DEFAULT_R["low"])):
        pv = PageVehicle(load_vehicle(path), str(path))
        assert pv.conditions()["low"]["R"] == want
        inp = parse_inputs({"plant": {"condition": "low"}, "design": {"weights": "manual"}},
                           pv)
        kw = dict(inp.design_kw)
        assert (kw["R_fin"], kw["R_thruster"]) == (want["fin"], want["thruster"])
        assert inp.preset == ("custom" if path == f else "low")


# ------------------------------------------------------------------ the page
def test_page_lists_the_vehicle_points(other_file):
    """In a real headless Chromium (Debian's, as tests/test_web_browser.py): the preset box is
    the vehicle's points, the vehicle is named, the drawn gains are the library's design at
    the point chosen, and the physical mode asks only for q̄, V and the altitude."""
    import shutil
    import tempfile
    import threading
    import time

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(chromium).exists():
        pytest.skip(f"no chromium at {chromium}")
    sync_api = pytest.importorskip("playwright.sync_api")
    import uvicorn

    veh = load_vehicle(other_file)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(timeout=900, vehicle=PageVehicle(veh, str(other_file)))
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t0 = time.monotonic()
    while not srv.started:
        assert time.monotonic() - t0 < 30 and th.is_alive(), "the server did not start"
        time.sleep(0.05)
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update"]
    errors: list[str] = []
    try:
        with sync_api.sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=chromium,
                                                        headless=True, args=flags)
            pg = ctx.new_page()
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.set_default_timeout(60_000)
            pg.goto(f"http://127.0.0.1:{port}/")

            def drawn(after: int) -> int:
                pg.wait_for_function(f"Number(document.body.dataset.drawn) > {after} && "
                                     "document.body.dataset.state === 'ready'")
                return int(pg.evaluate("Number(document.body.dataset.drawn)"))

            n = drawn(0)
            opts = pg.eval_on_selector_all('[id="plant.condition"] option', "os => os.map("
                                           "o => o.value)")
            assert opts == ["cruise", "dash"]
            assert "dart" in pg.inner_text("#vehicle-info")
            assert pg.input_value('[id="design.Ts"]') == "0.01"
            for point in ("cruise", "dash"):
                if point != "cruise":
                    pg.select_option('[id="plant.condition"]', point)
                    n = drawn(n)
                d = design_autopilot(veh.plant_at(point), "both", p=30, m=6, Ts=veh.Ts,
                                     ms=1.6, sensor_noise=veh.sensor_noise)
                kp = float(pg.get_attribute('[id="m-gpc-kp-fin"]', "data-value"))
                assert math.isclose(kp, d.channels["fin"].gains.kp, rel_tol=1e-12), point
            pg.select_option('[id="plant.mode"]', "physical")
            n = drawn(n)
            assert pg.is_visible('[id="plant.physical.altitude"]')
            assert not pg.is_visible('[id="plant.physical.S"]')
            assert pg.input_value('[id="plant.physical.qbar"]') == "60000"
            ctx.close()
    finally:
        srv.should_exit = True
        th.join(10)
    assert not errors, errors
