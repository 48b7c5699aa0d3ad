"""gpcpid serve in a real headless Chromium (the system's, driven by Playwright; no browser is
downloaded): the page loads, a moved control redraws it with the library's numbers, a bad
value shows the library's message beside its field, and the exports round-trip through
``gpcpid simulate``. Screenshots go to a temporary folder (and to ``$GPCPID_SCREENSHOTS`` when
set)."""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]

if not os.path.exists(CHROMIUM):
    pytest.skip(f"no chromium at {CHROMIUM} (.ci/run installs Debian's chromium)",
                allow_module_level=True)

from click.testing import CliRunner  # noqa: E402
from playwright import sync_api  # noqa: E402 - the test extra installs it

from gpcpid import condition, design_autopilot, simulate  # noqa: E402
from gpcpid.cli import main  # noqa: E402
from gpcpid.files.jsonio import jsonable  # noqa: E402

TIMEOUT_MS = 15_000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    import uvicorn
    from threadpoolctl import threadpool_limits

    from gpcpid.web.app import create_app, warm_up

    limits = threadpool_limits(limits=1, user_api="blas")  # as `gpcpid serve` does
    warm_up()
    port = _free_port()
    srv = uvicorn.Server(uvicorn.Config(create_app(), host="127.0.0.1", port=port,
                                        log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t0 = time.monotonic()
    while not srv.started:
        if time.monotonic() - t0 > 30 or not th.is_alive():
            pytest.fail("the server did not start")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    th.join(10)
    limits.restore_original_limits()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 1600, "height": 1000}, accept_downloads=True)
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    d = tmp_path_factory.mktemp("screens")
    extra = os.environ.get("GPCPID_SCREENSHOTS")

    def take(page, name: str) -> Path:
        p = d / f"{name}.png"
        page.screenshot(path=str(p), full_page=True)
        if extra:
            Path(extra).mkdir(parents=True, exist_ok=True)
            shutil.copy(p, Path(extra) / p.name)
        assert p.stat().st_size > 10_000
        return p

    return take


@pytest.fixture
def page(browser, server):
    pg = browser.new_page()
    requests: list[str] = []
    pg.on("request", lambda r: requests.append(r.url))
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.set_default_timeout(TIMEOUT_MS)
    pg.goto(server + "/")
    _wait_drawn(pg, 0)
    pg.requests = requests  # type: ignore[attr-defined]
    yield pg
    assert not errors, errors
    pg.close()


def _wait_drawn(pg, after: int) -> int:
    pg.wait_for_function(f"Number(document.body.dataset.drawn) > {after} && "
                         "document.body.dataset.state === 'ready'", timeout=TIMEOUT_MS)
    return int(pg.evaluate("Number(document.body.dataset.drawn)"))


def _field(pg, key: str):
    return pg.locator(f'[id="{key}"]')


def _cell(pg, key: str, which: str = "gpc") -> float:
    v = pg.get_attribute(f'[id="m-{which}-{key}"]', "data-value")
    assert v is not None, key
    shown = pg.inner_text(f'[id="m-{which}-{key}"]')
    x = float(v)
    assert math.isclose(float(shown), x, rel_tol=5e-4, abs_tol=1e-12), (key, shown, v)
    return x


def _set(pg, key: str, value: str) -> None:
    _field(pg, key).fill(value)


def test_page_redraws_with_the_librarys_numbers(page, server, shots):
    drawn = int(page.evaluate("Number(document.body.dataset.drawn)"))
    # the page opens on the library's default tuning (automatic weights where it has them)
    auto = _field(page, "design.weights").input_value() == "auto"
    kw = {"ms": 1.6} if auto else {"R_fin": 125.0, "R_thruster": 250.0}
    d = design_autopilot(condition("high"), "both", p=30, m=6, **kw)
    assert math.isclose(_cell(page, "kp-fin"), d.channels["fin"].gains.kp, rel_tol=1e-12)
    assert math.isclose(_cell(page, "gm"), d.margins()["loop"]["gain_db"], rel_tol=1e-7)
    shots(page, "tuner_default")
    if auto:  # manual weights: the R sliders appear
        _field(page, "design.weights").select_option("manual")
        drawn = _wait_drawn(page, drawn)
    # move the fin's R slider: 10^1.5
    page.locator("#slider-R_fin").fill("1.5")
    drawn = _wait_drawn(page, drawn)
    R = float(_field(page, "design.R_fin").input_value())
    assert math.isclose(R, 31.6, rel_tol=1e-9)
    d = design_autopilot(condition("high"), "both", R_fin=R, R_thruster=250.0)
    for ch in ("fin", "thruster"):
        g = d.channels[ch].gains
        assert math.isclose(_cell(page, f"kp-{ch}"), g.kp, rel_tol=1e-12)
        assert math.isclose(_cell(page, f"ki-{ch}"), g.ki, rel_tol=1e-12)
        assert math.isclose(_cell(page, f"kd-{ch}"), g.kd, rel_tol=1e-12)
    mg = d.margins()["loop"]
    assert math.isclose(_cell(page, "pm"), mg["phase_deg"], rel_tol=1e-7)
    assert math.isclose(_cell(page, "dm"), mg["delay_s"], rel_tol=1e-7)
    res = simulate(condition("high"), d, duration=200.0, reference="step:20")
    m = res.metrics.run(0)
    for k in ("iae", "overshoot", "energy_fin", "energy_thruster", "rise_time"):
        assert math.isclose(_cell(page, k), m[k], rel_tol=1e-6), k
    assert page.inner_text('[id="m-gpc-stable"]').startswith("yes" if d.stable else "NO")
    # switch the flight condition: presets fill A1/A2/K·A3 and the paper's R
    _field(page, "plant.condition").select_option("low")
    drawn = _wait_drawn(page, drawn)
    assert _field(page, "plant.A1").input_value() == "20"
    d = design_autopilot(condition("low"), "both", R_fin=1000.0, R_thruster=10000.0)
    assert math.isclose(_cell(page, "ki-fin"), d.channels["fin"].gains.ki, rel_tol=1e-12)
    page.wait_for_function("document.body.dataset.report === document.body.dataset.drawn")
    report = page.inner_text("#report-body")  # the library's report of the same design
    assert "1000" in report and "31.6" not in report, report
    shots(page, "tuner_low_altitude")
    assert all(u.startswith(server) for u in page.requests), page.requests  # offline page


def test_bad_value_shows_the_message_and_changes_nothing(page, shots):
    drawn = int(page.evaluate("Number(document.body.dataset.drawn)"))
    kp = _cell(page, "kp-fin")
    _set(page, "design.Ts", "-1")
    page.wait_for_function("document.body.dataset.state === 'invalid'")
    msg = page.inner_text('[data-err="design.Ts"]')
    assert msg == "Ts: must be a finite number > 0 (got '-1')"
    assert "invalid" in (_field(page, "design.Ts").get_attribute("class") or "")
    assert int(page.evaluate("Number(document.body.dataset.drawn)")) == drawn
    assert _cell(page, "kp-fin") == kp
    _set(page, "design.m", "50")  # a second bad value: the first the library checks is shown
    page.wait_for_function("document.querySelector('[data-err=\"design.m\"]')"
                           ".textContent.startsWith('m: control horizon')")
    assert page.inner_text('[data-err="design.Ts"]') == ""
    shots(page, "tuner_bad_value")
    assert int(page.evaluate("Number(document.body.dataset.drawn)")) == drawn
    _set(page, "design.m", "6")
    page.wait_for_function("document.querySelector('[data-err=\"design.Ts\"]')"
                           ".textContent.startsWith('Ts: must be')")
    _set(page, "design.Ts", "0.01")
    _wait_drawn(page, drawn)
    assert page.inner_text('[data-err="design.m"]') == ""
    assert page.inner_text('[data-err="design.Ts"]') == ""
    assert _cell(page, "kp-fin") == kp


def test_exports_round_trip_through_gpcpid_simulate(page, tmp_path, shots):
    drawn = int(page.evaluate("Number(document.body.dataset.drawn)"))
    if _field(page, "design.weights").input_value() != "manual":
        _field(page, "design.weights").select_option("manual")
        drawn = _wait_drawn(page, drawn)
    _field(page, "scenario.disturbance").check()
    drawn = _wait_drawn(page, drawn)
    _set(page, "scenario.duration", "150")
    drawn = _wait_drawn(page, drawn)
    _field(page, "scenario.uncertainty").check()
    drawn = _wait_drawn(page, drawn)
    shots(page, "tuner_disturbance_uncertainty")
    keys = ("iae", "overshoot", "energy_fin", "energy_thruster", "error_variance")
    for which, button in (("gpc", "#export-scenario"), ("baseline", "#export-baseline")):
        with page.expect_download() as dl:
            page.click(button)
        path = tmp_path / f"{which}.toml"
        dl.value.save_as(str(path))
        text = path.read_text()
        if which == "gpc":  # re-designed by gpcpid simulate from the same settings
            assert "R_fin = 125.0" in text and "[controller.gains" not in text, text
        else:  # the ZN gains themselves
            assert "[controller.gains.fin]" in text, text
        out = tmp_path / f"out-{which}"
        r = CliRunner().invoke(main, ["simulate", str(path), "--out", str(out)])
        assert r.exit_code == 0, r.output
        got = json.loads((out / "metrics.json").read_text())["metrics"]
        for k in keys:
            assert math.isclose(_cell(page, k, which), got[k], rel_tol=1e-6), (which, k)
    with page.expect_download() as dl:
        page.click("#export-design")
    assert dl.value.suggested_filename == "design.json"
    p = tmp_path / "design.json"
    dl.value.save_as(str(p))
    d = design_autopilot(condition("high"), "both", p=30, m=6, R_fin=125.0, R_thruster=250.0)
    assert json.loads(p.read_text()) == json.loads(json.dumps(jsonable(d.to_dict())))


def _phase_traces(pg) -> dict[str, list[float]]:
    return pg.evaluate("""Object.fromEntries(document.getElementById('plot-bode').data
        .filter((t) => (t.name || '').endsWith(' phase'))
        .map((t) => [t.name, Array.from(t.y)]))""")


def test_bode_phase_time_axis_and_physical_preset(page, shots):
    """The Bode phase of every curve is continuous and on one convention (starts in
    [-360, 0]); the time plots open on the transient and show the full run on request; the
    preset box says "physical" in physical mode and gives back the preset after."""
    drawn = int(page.evaluate("Number(document.body.dataset.drawn)"))
    phases = _phase_traces(page)
    assert len(phases) == 2, phases.keys()  # the GPC-PID's and the baseline's
    starts = []
    for name, y in phases.items():
        fin = [v for v in y if v is not None and math.isfinite(v)]
        assert max(abs(b - a) for a, b in itertools.pairwise(fin)) < 90.0, name  # no wrap
        assert -360.0 <= fin[0] <= 0.0, (name, fin[0])
        starts.append(fin[0])
    assert abs(starts[0] - starts[1]) < 90.0, starts  # the same branch for both curves
    # the time axis: a few settling times, not the 200-s run
    xr = page.evaluate("document.getElementById('plot-roll').layout.xaxis.range")
    settle = max(_cell(page, "settling_time", w) for w in ("gpc", "baseline"))
    assert xr[0] == 0 and settle < xr[1] < 200.0, (xr, settle)
    assert page.evaluate("document.getElementById('plot-cmd').layout.xaxis2.range")[1] == xr[1]
    shots(page, "tuner_transient_axis")
    page.locator("#view-full").check()
    page.wait_for_function("document.getElementById('plot-roll').layout.xaxis.range[1] === 200")
    page.locator("#view-full").uncheck()
    # physical mode: the preset box does not claim a preset
    _field(page, "plant.mode").select_option("physical")
    drawn = _wait_drawn(page, drawn)
    box = _field(page, "plant.condition")
    assert box.is_disabled()
    assert "physical" in page.evaluate(
        "(() => { const s = document.getElementById('plant.condition');"
        " return s.options[s.selectedIndex].textContent; })()")
    shots(page, "tuner_physical_mode")
    _field(page, "plant.mode").select_option("preset")
    _wait_drawn(page, drawn)
    assert not box.is_disabled() and box.input_value() == "high"
