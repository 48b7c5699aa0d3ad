"""gpcpid serve's contract against a real server (``python -m gpcpid.cli serve`` in a
subprocess on a free port of 127.0.0.1): every malformed request answers 4xx with a JSON
``{"error": {"field", "message"}}`` naming the field (never a 5xx, never a traceback) and the
server stays alive; an oversized request is refused before any work; 200 concurrent bounded
requests all succeed; a request over its time limit answers 503 with a one-line reason; SIGTERM
and SIGINT stop the server within 5 s while a request computes (docs/serve.md, "Bounds and
errors")."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

# (light: the server's own bounds come from GET /api/defaults; this process stays small)
from gpcpid.resources import MAX_NESTING

START_S = 180  # a cold numba cache compiles in the server's warm-up
MANUAL = {"R_fin": 125.0, "R_thruster": 250.0}  # manual weights: no weight search
HEAVY = {"design": {"Ts": 2e-5}, "scenario": {"duration": 0.5}}  # in range, minutes of work
HUGE = "9" * 5000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(*flags: str) -> tuple[subprocess.Popen, str]:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "gpcpid.cli", "serve", "--port", str(port),
                             *flags], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=dict(os.environ))
    return proc, f"http://127.0.0.1:{port}"


def _wait_up(proc: subprocess.Popen, url: str) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < START_S:
        if proc.poll() is not None:
            pytest.fail(f"the server exited: {proc.stdout.read().decode()[-2000:]}")
        try:
            if httpx.get(url + "/api/defaults", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the server did not start")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)


_PROCS: dict[str, subprocess.Popen] = {}


@pytest.fixture(scope="module")
def servers():
    """Two servers started at once: the default one and one with a 3-s time limit."""
    started = [_launch(), _launch("--timeout", "3")]
    try:
        for proc, url in started:
            _wait_up(proc, url)
            _PROCS[url] = proc
        yield [url for _, url in started]
    finally:
        for proc, _ in started:
            _stop(proc)


@pytest.fixture(scope="module")
def server(servers):
    return servers[0]


def _alive(url: str) -> None:
    r = httpx.get(url + "/api/defaults", timeout=10)
    assert r.status_code == 200


# ---------------------------------------------------------------- malformed requests
# (body or raw JSON text, the field the answer names)
MALFORMED = [
    # huge integers, non-finite numbers, strings for numbers
    (f'{{"design": {{"p": {HUGE}}}}}', "design.p"),
    (f'{{"design": {{"m": {HUGE}}}}}', "design.m"),
    (f'{{"scenario": {{"seed": {HUGE}}}}}', "scenario.seed"),
    (f'{{"scenario": {{"seed": -{HUGE}}}}}', "scenario.seed"),
    (f'{{"design": {{"Ts": {HUGE}}}}}', "design.Ts"),
    ({"scenario": {"seed": 2**64}}, "scenario.seed"),
    ({"scenario": {"seed": "1" * 30}}, "scenario.seed"),
    ({"design": {"p": "1" * 100}}, "design.p"),
    ('{"design": {"Ts": NaN}}', "design.Ts"),
    ('{"design": {"Ts": Infinity}}', "design.Ts"),
    ('{"scenario": {"step": -Infinity}}', "scenario.step"),
    ({"design": {"Ts": "1e999"}}, "design.Ts"),
    ({"design": {"R_fin": "nan"}}, "design.R_fin"),
    ({"design": {"options": {"w_max": "10"}}}, "design.options.w_max"),
    ({"design": {"options": {"tau_f": "0.01"}}}, "design.options.tau_f"),
    ({"design": {"options": {"noise_var": "1"}}}, "design.options.noise_var"),
    # absurd values
    ({"design": {"options": {"setpoint_weight": "x"}}}, "design.options.setpoint_weight"),
    ({"design": {"options": {"setpoint_weight": -1e308}}}, "design.options.setpoint_weight"),
    ({"design": {"options": {"setpoint_weight": 2}}}, "design.options.setpoint_weight"),
    ({"design": {"options": {"mt": 0.5}}}, "design.options.mt"),
    ({"design": {"options": {"w_max": -1}}}, "design.options.w_max"),
    ({"design": {"options": {"tau_f": 1e308}, **MANUAL}}, "design"),
    ({"design": {"options": {"tau_f": -1}}}, "design.options.tau_f"),
    ({"design": {"options": {"reference_authority": 5}}}, "design.options.reference_authority"),
    ({"design": {"options": {"noise_authority": 0}}}, "design.options.noise_authority"),
    ({"plant": {"fin": {"delay": 1e6}}}, "plant.fin.delay"),
    ({"plant": {"thruster": {"delay": 1e6}}}, "plant.thruster.delay"),
    ({"plant": {"fin": {"delay": -1}}}, "plant.fin.delay"),
    ({"plant": {"fin": {"limit": 0}}}, "plant.fin.limit"),
    ({"plant": {"mode": "physical", "physical": {"qbar": 1e300}}}, "plant"),
    ({"plant": {"mode": "physical", "physical": {"V": -1}}}, "plant.physical.V"),
    ({"plant": {"mode": "custom", "A1": 1e308, "A2": 1e308}}, "plant"),
    ({"design": {"Ts": 1e-6}, "scenario": {"duration": 0.1}}, "design.Ts"),
    ({"design": {"Ts": 0}}, "design.Ts"),
    ({"design": {"Ts": -1e308}}, "design.Ts"),
    ({"design": {"p": 10**6}}, "design.p"),
    ({"design": {"p": 0}}, "design.p"),
    ({"design": {"p": 10, "m": 11}}, "design.m"),
    ({"design": {"ms": -1e308}}, "design.ms"),
    ({"scenario": {"duration": 1e7}}, "scenario.duration"),
    ({"scenario": {"duration": 0}}, "scenario.duration"),
    ({"scenario": {"duration": 1000, "step": 1}, "design": {"Ts": 1e-3}}, "scenario.duration"),
    ({"scenario": {"noise_var": -1}}, "scenario.noise_var"),
    ({"scenario": {"seed": -1}}, "scenario.seed"),
    # wrong types
    ({"design": {"options": {"derivative_on": 3}}}, "design.options.derivative_on"),
    ({"design": {"options": {"derivative_on": "sideways"}, **MANUAL}},
     "design.options.derivative_on"),
    ({"design": {"options": {"move_weights": 3}}}, "design.options.move_weights"),
    ({"design": {"options": {"move_weights": [1, 2, 3]}}}, "design.options.move_weights"),
    ({"design": {"options": {"move_weights": ["a", "b"]}}}, "design.options.move_weights"),
    ({"design": {"options": {"move_weights": {"fin": 1}}}}, "design.options.move_weights"),
    ({"design": {"options": {"mt": "x"}}}, "design.options.mt"),
    ({"design": {"options": {"mt": True}}}, "design.options.mt"),
    ({"design": {"options": {"mt": [1.5]}}}, "design.options.mt"),
    ({"design": {"options": {"integral": 5}}}, "design.options.integral"),
    ({"design": {"options": {"unknown": 1}}}, "design.options.unknown"),
    ({"design": {"options": [1, 2]}}, "design.options"),
    ({"plant": {"condition": ["high"]}}, "plant.condition"),
    ({"plant": {"condition": {"name": "high"}}}, "plant.condition"),
    ({"plant": {"condition": 3}}, "plant.condition"),
    ({"plant": {"mode": ["custom"]}}, "plant.mode"),
    ({"design": {"actuators": ["both"]}}, "design.actuators"),
    ({"design": {"actuators": {"fin": True}}}, "design.actuators"),
    ({"baseline": {"method": ["zn"]}}, "baseline.method"),
    ({"baseline": {"method": {"zn": 1}}}, "baseline.method"),
    ({"controller": {"anti_windup": None}}, "controller.anti_windup"),
    ({"design": {"weights": 1}}, "design.weights"),
    ({"design": {"p": True}}, "design.p"),
    ({"design": {"p": [30]}}, "design.p"),
    ({"design": {"p": {"v": 30}}}, "design.p"),
    ({"design": {"Ts": [0.01]}}, "design.Ts"),
    ({"design": {"Ts": True}}, "design.Ts"),
    ({"design": {"Ts": "x" * 1000}}, "design.Ts"),
    ({"design": {"allocation": ["joint"]}}, "design.allocation"),
    ({"scenario": {"limits": "yes"}}, "scenario.limits"),
    ({"scenario": {"limits": 1}}, "scenario.limits"),
    ({"scenario": {"uncertainty": [True]}}, "scenario.uncertainty"),
    ({"plant": {"fin": 10}}, "plant.fin"),
    ({"plant": {"fin": {"limit": [10]}}}, "plant.fin.limit"),
    ({"plant": {"physical": "big"}}, "plant.physical"),
    ({"plant": 3}, "plant"),
    ({"design": "auto"}, "design"),
    ({"scenario": []}, "scenario"),
    ({"scenario": {"reference": "csv:/etc/passwd"}}, "scenario.reference"),
    ({"output": "/tmp/x"}, "output"),
    ({"client": ["a"], "seq": 1}, "client"),
    ({"client": "a", "seq": "x"}, "seq"),
    # nesting and bodies
    ('{"design": ' + "[" * 30000 + "]" * 30000 + "}", "design"),
    ('{"plant": {"fin": ' + "[" * (MAX_NESTING + 2) + "]" * (MAX_NESTING + 2) + "}}",
     "plant.fin"),
    ("[" * 30000 + "]" * 30000, "body"),
    ('{"a": ' + '{"a": ' * 5000 + "1" + "}" * 5000 + "}", ".".join(["a"] * MAX_NESTING)),
    ("{not json", "body"),
    ("[1, 2]", "body"),
    ('"text"', "body"),
    ("\xff\xfe", "body"),
]


def _send(url: str, body, path: str = "/api/update") -> httpx.Response:
    content = body if isinstance(body, str) else json.dumps(body)
    return httpx.post(url + path, content=content.encode("utf-8", "surrogateescape"),
                      headers={"content-type": "application/json"}, timeout=30)


def test_the_table_is_large_enough():
    assert len(MALFORMED) >= 60


@pytest.mark.parametrize("body,field", MALFORMED, ids=[str(i) for i in range(len(MALFORMED))])
def test_malformed_request_answers_4xx_naming_the_field(server, body, field):
    t0 = time.monotonic()
    r = _send(server, body)
    assert 400 <= r.status_code < 500, (r.status_code, r.text[:300])
    err = r.json()["error"]
    assert err["field"] == field, err
    msg = err["message"]
    assert msg.split(":")[0] == field.split(".")[-1] or msg.startswith(field), msg
    assert "\n" not in msg and "Traceback" not in msg and len(msg) < 600, msg
    assert time.monotonic() - t0 < 10  # refused before any (long) work
    _alive(server)


def test_every_route_refuses_a_malformed_request(server):
    for path in ("/api/report", "/api/export/design", "/api/export/scenario"):
        for body, field in MALFORMED[:3] + MALFORMED[-10:-8]:
            r = _send(server, body, path)
            assert r.status_code in (400, 422) and r.json()["error"]["field"] == field, path


def test_oversized_bodies_are_refused_and_the_bounds_are_published(server):
    limits = httpx.get(server + "/api/defaults", timeout=10).json()["limits"]
    assert limits["max_nesting"] == MAX_NESTING
    big = '{"design": {}, "pad": "' + "x" * limits["max_body"] + '"}'
    r = _send(server, big)
    assert r.status_code == 413 and r.json()["error"]["field"] == "body"
    r = _send(server, {"design": {"p": limits["max_horizon"] + 1, "m": 1}})
    assert r.status_code == 422 and r.json()["error"]["field"] == "design.p"
    _alive(server)


def test_bounded_request_is_refused_fast(server):
    """The issue's case: Ts = 1e-6 over 0.1 s grew the server to 24 GB; now the command
    line's size rule refuses it at once."""
    t0 = time.monotonic()
    r = _send(server, {"design": {"Ts": 1e-6}, "scenario": {"duration": 0.1}})
    assert time.monotonic() - t0 < 2.0
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["field"] == "design.Ts" and "closed-loop order" in err["message"], err
    _alive(server)


def test_200_concurrent_bounded_requests_all_succeed(server):
    bodies = [{"design": MANUAL, "baseline": {"method": "none"},
               "scenario": {"duration": 2.0, "step": 1.0 + (i % 50) / 10}} for i in range(200)]
    _send(server, bodies[0])  # the design once (cached), then 200 at once
    with httpx.Client(timeout=120, limits=httpx.Limits(max_connections=200)) as c, \
            ThreadPoolExecutor(200) as ex:
        codes = list(ex.map(lambda b: c.post(server + "/api/update", json=b).status_code,
                            bodies))
    assert codes == [200] * 200, sorted(set(codes))
    _alive(server)


# ---------------------------------------------------------------- shutdown
def _computing(url: str) -> tuple[threading.Thread, list[object]]:
    """A request computing in the background (its answer, or the error, in the list)."""
    answer: list[object] = []

    def ask() -> None:
        try:
            answer.append(_send(url, HEAVY).status_code)
        except httpx.HTTPError as err:
            answer.append(err)

    th = threading.Thread(target=ask, daemon=True)
    th.start()
    return th, answer


def _stops_within_5_s(proc: subprocess.Popen, sig: int, th: threading.Thread,
                      answer: list[object]) -> None:
    time.sleep(2.0)  # the design is computing now
    assert not answer and proc.poll() is None
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(10)
    assert time.monotonic() - t0 < 5.0
    th.join(5)
    assert answer, "the client got neither an answer nor a closed connection"


def test_sigterm_stops_the_server_within_5_s_while_a_request_computes(server):
    """(the module's server, last: it ends it.)"""
    _stops_within_5_s(_PROCS[server], signal.SIGTERM, *_computing(server))


def test_time_limit_interrupts_the_work_then_sigint_stops_within_5_s(servers):
    """A request over its time limit answers 503 with the reason and its computation is
    interrupted; then, while a second one computes, SIGINT stops the server in 5 s."""
    url = servers[1]
    proc = _PROCS[url]
    try:
        t0 = time.monotonic()
        r = _send(url, HEAVY)
        assert r.status_code == 503, r.text[:300]
        err = r.json()["error"]
        assert err["field"] == "server" and "time limit of 3 s" in err["message"], err
        assert "\n" not in err["message"] and time.monotonic() - t0 < 3 + 3
        _alive(url)
        # the computation itself was interrupted (within one library call), not left running
        t1 = time.monotonic()
        while httpx.get(url + "/api/status", timeout=10).json()["busy"]:
            assert time.monotonic() - t1 < 10.0, "the computation went on after its limit"
            time.sleep(0.1)
        _stops_within_5_s(proc, signal.SIGINT, *_computing(url))
    finally:
        _stop(proc)
