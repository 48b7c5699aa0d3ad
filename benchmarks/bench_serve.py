"""Latency of ``gpcpid serve``: one update = GPC-PID design + 200-s simulation of the GPC-PID
and of the baseline (ZN) + both loops' frequency responses, margins, Ms and stability.

Starts ``gpcpid serve`` in its own process, then measures

* ``api``: an HTTP client posting updates one after the other, each with inputs the server has
  not seen (so no cached design): moving the fin's R (manual weights; the plant's
  discretisation is reused), changing the plant (A1, so everything is recomputed), with the
  ±30 % A1/A2 runs on, and (where the library has them) moving the Ms target of the automatic
  weights or changing the plant under them, which runs the library's weight search (the
  API's Ms values lie off the page slider's 0.01 grid, so the page's are not cached);
* ``page``: headless Chromium (the system's, via Playwright) on the page, moving the Ms target
  slider under the automatic weights, then the R slider under manual weights, to a new value
  and waiting for the redraw; reports the time from the input event to the
  answer and to the finished redraw (four plotly charts and the table).

    python benchmarks/bench_serve.py [--n 60] [--json out.json] [--no-page]

Prints a markdown table (median, 95th percentile, max, in ms; for the API cases also the
server's compute time and the CPU time of the worker thread per update, which does not grow
with the machine's load) and the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(port: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "gpcpid.cli", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    t0 = time.monotonic()
    assert proc.stdout is not None
    for line in proc.stdout:
        if "http://" in line:
            return proc
        if time.monotonic() - t0 > 120:
            break
    proc.kill()
    raise SystemExit("gpcpid serve did not start")


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, dtype=float)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def bench_api(url: str, n: int) -> dict[str, dict[str, float]]:
    import httpx

    out = {}
    cases = {
        "api: move R fin (same plant)": lambda i: {"design": {"weights": "manual",
                                                              "R_fin": 40.0 + 3.7 * i}},
        "api: change the plant (A1)": lambda i: {"plant": {"mode": "custom",
                                                           "A1": 0.02 + 0.0013 * i},
                                                 "design": {"weights": "manual"}},
        "api: R fin, ±30 % A1/A2 runs on (10 simulations)": lambda i: {
            "design": {"weights": "manual", "R_fin": 41.1 + 3.3 * i},
            "scenario": {"uncertainty": True}},
    }
    auto = httpx.get(url + "/api/defaults").json()["capabilities"]["auto_weights"]
    if auto:
        cases["api: Ms target, automatic weights (the library's weight search)"] = \
            lambda i: {"design": {"weights": "auto", "ms": 1.3005 + 0.011 * i}}
        cases["api: change the plant (A1), automatic weights"] = lambda i: {
            "plant": {"mode": "custom", "A1": 0.021 + 0.00023 * i},
            "design": {"weights": "auto"}}
    with httpx.Client(base_url=url, timeout=120) as c:
        c.post("/api/update", json={})  # the server's own warm-up already ran; one more
        for name, body in cases.items():
            ts, server, cpu = [], [], []
            for i in range(n):
                t0 = time.perf_counter()
                r = c.post("/api/update", json=body(i))
                ts.append(1000 * (time.perf_counter() - t0))
                assert r.status_code == 200, r.text
                server.append(float(r.headers["x-compute-ms"]))
                cpu.append(float(r.headers["x-compute-cpu-ms"]))
            out[name] = _stats(ts) | {"server_p95": _stats(server)["p95"],
                                      "cpu_p50": _stats(cpu)["p50"],
                                      "cpu_p95": _stats(cpu)["p95"]}
    return out


def bench_page(url: str, n: int) -> dict[str, dict[str, float]]:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync"]
    with sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        ctx = pw.chromium.launch_persistent_context(profile, executable_path=chromium,
                                                    headless=True, args=flags,
                                                    viewport={"width": 1600, "height": 1000})
        pg = ctx.new_page()
        pg.goto(url + "/")
        pg.wait_for_function("Number(document.body.dataset.drawn) > 0", timeout=60_000)
        out: dict[str, dict[str, float]] = {}
        if pg.locator('[id="design.weights"]').input_value() == "auto":
            # the Ms target slider under automatic weights: each move is a weight search
            for i in range(n + 3):
                drawn = int(pg.evaluate("Number(document.body.dataset.drawn)"))
                pg.locator("#slider-ms").fill(f"{1.35 + 0.011 * i:.3f}")
                pg.wait_for_function(f"Number(document.body.dataset.drawn) > {drawn}",
                                     timeout=60_000)
            lat = pg.evaluate("window.__gpcpid.latencies")[-n:]
            out["page: move the Ms slider (automatic weights), until the answer"] = _stats(
                [x["answer"] for x in lat])
            out["page: move the Ms slider (automatic weights), until redrawn"] = _stats(
                [x["drawn"] for x in lat])
        if pg.locator('[id="design.weights"]').input_value() != "manual":
            drawn = int(pg.evaluate("Number(document.body.dataset.drawn)"))
            pg.locator('[id="design.weights"]').select_option("manual")  # the R sliders
            pg.wait_for_function(f"Number(document.body.dataset.drawn) > {drawn}",
                                 timeout=60_000)
        for i in range(n + 3):
            drawn = int(pg.evaluate("Number(document.body.dataset.drawn)"))
            pg.locator("#slider-R_fin").fill(f"{1.2 + 0.013 * i:.3f}")
            pg.wait_for_function(f"Number(document.body.dataset.drawn) > {drawn}",
                                 timeout=60_000)
        lat = pg.evaluate("window.__gpcpid.latencies")[-n:]  # the first 3 are warm-up
        ctx.close()
    out["page: move the R slider, until the answer"] = _stats([x["answer"] for x in lat])
    out["page: move the R slider, until redrawn"] = _stats([x["drawn"] for x in lat])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="updates per case")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--no-page", action="store_true", help="skip the browser")
    args = ap.parse_args()
    port = _free_port()
    proc = _start_server(port)
    url = f"http://127.0.0.1:{port}"
    try:
        load0 = os.getloadavg()
        res = bench_api(url, args.n)
        if not args.no_page:
            res |= bench_page(url, args.n)
        load1 = os.getloadavg()
    finally:
        proc.terminate()
        proc.wait(10)
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f}; "
          f"{os.cpu_count()} cores; n = {args.n} per case")
    print("| case | median [ms] | p95 [ms] | max [ms] | CPU per update, median / p95 [ms] |")
    print("|---|---:|---:|---:|---:|")
    for k, v in res.items():
        extra = f" (server {v['server_p95']:.0f})" if "server_p95" in v else ""
        cpu = f"{v['cpu_p50']:.0f} / {v['cpu_p95']:.0f}" if "cpu_p50" in v else ""
        print(f"| {k} | {v['p50']:.0f} | {v['p95']:.0f}{extra} | {v['max']:.0f} | {cpu} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"load": [load0, load1], "cases": res}, fh, indent=2)


if __name__ == "__main__":
    main()
