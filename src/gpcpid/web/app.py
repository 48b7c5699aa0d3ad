"""The ``gpcpid serve`` ASGI application (Starlette) and its runner (uvicorn).

Routes (JSON in and out; every POST body is a JSON object of at most :data:`MAX_BODY` bytes):

=========================  ==================================================================
``GET /``                  the page
``GET /static/<name>``     the page's script, style and plotly.js (a fixed list of files that
                           ship with the package; no path from the request reaches the disk)
``GET /api/defaults``      defaults, presets, baselines and what this library's design accepts
``POST /api/update``       design + simulations of both controllers + frequency responses
                           (:func:`gpcpid.web.update.update`)
``POST /api/report``       the design's JSON (``gpcpid design --json`` shape)
``POST /api/export/design``    the same, as a download
``POST /api/export/scenario``  a scenario TOML for ``gpcpid simulate`` (``?which=baseline`` for
                           the baseline's)
=========================  ==================================================================

Answers: 200 with the result; 422 ``{"error": {"field", "message"}}`` for a bad value (the
library's one-line message, the page field it belongs to); 400 for a body that is not a JSON
object; 413 for a body over :data:`MAX_BODY`; 409 ``{"superseded": true}`` when a newer
request of the same kind from the same page (same ``client``, larger ``seq``) arrived first;
503 when the worker pool's queue is full.

The computation runs on a bounded pool of worker threads (:class:`Jobs`), never on the event
loop; a request waits for a free slot up to :data:`MAX_PENDING` deep, beyond that it is refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
import threading
import time
import webbrowser
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from gpcpid.defaults import DEFAULT_R
from gpcpid.plant import CONDITIONS
from gpcpid.version import VERSION
from gpcpid.web import exports, inputs, update

__all__ = ["MAX_BODY", "MAX_PENDING", "BusyError", "Jobs", "create_app", "serve", "warm_up"]

MAX_BODY = 64 * 1024
"""Largest accepted request body [bytes]."""
MAX_PENDING = 8
"""Most requests computed or waiting for a worker at once."""
MAX_CLIENTS = 1024

_STATIC = {"app.js": "text/javascript; charset=utf-8", "app.css": "text/css; charset=utf-8"}


def _asset(name: str) -> bytes:
    if name == "plotly.min.js":
        return (resources.files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    return (resources.files("gpcpid.web") / "static" / name).read_bytes()


class Jobs:
    """Bounded worker pool with supersession.

    ``run(kind, client, seq, fn)`` computes ``fn(check)`` on a worker thread; ``check()``
    raises :class:`~gpcpid.web.update.SupersededError` once a request of the same ``kind`` from
    the same ``client`` with a larger ``seq`` has arrived (the computation checks it between its
    stages and before it starts)."""

    def __init__(self, workers: int = 2, max_pending: int = MAX_PENDING) -> None:
        self.pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gpcpid-serve")
        # slow, non-interactive work (the design report, exports) has its own single worker:
        # it never holds up the live updates' queue
        self.slow = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gpcpid-serve-slow")
        self.max_pending = max_pending
        self.pending = 0
        self._latest: OrderedDict[tuple[str, str], int] = OrderedDict()
        self._lock = threading.Lock()

    def _note(self, key: tuple[str, str], seq: int) -> bool:
        with self._lock:
            last = self._latest.get(key)
            if last is not None and seq < last:
                return False
            self._latest[key] = seq
            self._latest.move_to_end(key)
            while len(self._latest) > MAX_CLIENTS:
                self._latest.popitem(last=False)
            return True

    def current(self, key: tuple[str, str], seq: int) -> bool:
        with self._lock:
            return self._latest.get(key, seq) <= seq

    async def run(self, kind: str, client: str | None, seq: int | None,
                  fn: Callable[[Callable[[], None]], Any], *, slow: bool = False) -> Any:
        key = (kind, client) if client is not None and seq is not None else None
        if key is not None and not self._note(key, seq):  # type: ignore[arg-type]
            raise update.SupersededError()
        if self.pending >= self.max_pending:
            raise BusyError()
        self.pending += 1

        def check() -> None:
            if key is not None and not self.current(key, seq):  # type: ignore[arg-type]
                raise update.SupersededError()

        def job() -> Any:
            check()
            t0 = time.thread_time()
            out = fn(check)
            if isinstance(out, Response):  # CPU time of this worker thread (load-independent)
                out.headers["X-Compute-CPU-Ms"] = f"{1000 * (time.thread_time() - t0):.1f}"
            return out

        try:
            pool = self.slow if slow else self.pool
            return await asyncio.get_running_loop().run_in_executor(pool, job)
        finally:
            self.pending -= 1

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.slow.shutdown(wait=False, cancel_futures=True)


class BusyError(Exception):
    """The pool has :data:`MAX_PENDING` requests in hand already."""


class _BodyError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


async def _read_json(request: Request) -> dict[str, Any]:
    cl = request.headers.get("content-length")
    if cl is not None:
        try:
            n = int(cl)
        except ValueError:
            raise _BodyError(400, "body: bad Content-Length") from None
        if n > MAX_BODY:
            raise _BodyError(413, f"body: must be at most {MAX_BODY} bytes (got {n})")
    buf = bytearray()
    async for chunk in request.stream():
        buf += chunk
        if len(buf) > MAX_BODY:
            raise _BodyError(413, f"body: must be at most {MAX_BODY} bytes")
    try:
        data = json.loads(buf.decode("utf-8")) if buf else {}
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise _BodyError(400, f"body: must be a JSON object ({err.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise _BodyError(400, "body: must be a JSON object")
    return data


def _client(data: dict[str, Any]) -> tuple[str | None, int | None]:
    c, s = data.get("client"), data.get("seq")
    if c is None or s is None:
        return None, None
    if not isinstance(c, str) or not 0 < len(c) <= 64 or isinstance(s, bool) \
            or not isinstance(s, int) or s < 0:
        raise inputs.FieldError("client", "client/seq: client must be a string of 1-64 "
                                 "characters and seq an integer >= 0")
    return c, s


def _error(field: str, message: str, status: int = 422) -> JSONResponse:
    return JSONResponse({"error": {"field": field, "message": message}}, status_code=status)


def create_app(*, workers: int = 2, max_pending: int = MAX_PENDING) -> Starlette:
    """The application: the routes of the module docstring on one :class:`Jobs` pool.

    Parameters
    ----------
    workers : int
        Threads computing the live updates (the report and exports have one more).
    max_pending : int
        Most requests in hand at once; beyond, 503.

    Returns
    -------
    starlette.applications.Starlette
    """
    jobs = Jobs(workers, max_pending)
    page = _asset("index.html")

    async def index(request: Request) -> Response:
        return Response(page, media_type="text/html; charset=utf-8",
                        headers={"Cache-Control": "no-store"})

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name == "plotly.min.js":
            return Response(_asset(name), media_type="text/javascript; charset=utf-8",
                            headers={"Cache-Control": "max-age=3600"})
        if name not in _STATIC:
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(_asset(name), media_type=_STATIC[name],
                        headers={"Cache-Control": "no-store"})

    async def defaults(request: Request) -> Response:
        return JSONResponse({
            "defaults": inputs.DEFAULTS, "capabilities": inputs.capabilities(),
            "conditions": {k: {"A1": v[0], "A2": v[1], "KA3": v[2], "R": DEFAULT_R[k]}
                           for k, v in CONDITIONS.items()},
            "baselines": inputs.BASELINES, "anti_windup": list(inputs.ANTI_WINDUP),
            "limits": {"max_duration": inputs.MAX_DURATION, "max_samples":
                       inputs.MAX_SAMPLES, "max_body": MAX_BODY},
            "version": _version()})

    def endpoint(kind: str, work: Callable[[inputs.Inputs, Callable[[], None],
                                            Request], Response]):
        async def handler(request: Request) -> Response:
            t0 = time.perf_counter()
            try:
                data = await _read_json(request)
                client, seq = _client(data)
                inp = inputs.parse_inputs(data)
                resp = await jobs.run(kind, client, seq,
                                      lambda check: work(inp, check, request),
                                      slow=kind != "update")
            except _BodyError as err:
                return _error("body", err.message, err.status)
            except inputs.FieldError as err:
                return _error(err.field, err.message)
            except update.SupersededError:
                return JSONResponse({"superseded": True}, status_code=409)
            except BusyError:
                return _error("server", "server: busy, too many requests in flight", 503)
            resp.headers["X-Compute-Ms"] = f"{1000 * (time.perf_counter() - t0):.1f}"
            return resp
        return handler

    def do_update(inp: inputs.Inputs, check: Callable[[], None], request: Request
                  ) -> Response:
        out = update.update(inp, check)
        return JSONResponse(out)

    def do_report(inp: inputs.Inputs, check: Callable[[], None], request: Request
                  ) -> Response:
        return JSONResponse(exports.design_report(inp))

    def do_export_design(inp: inputs.Inputs, check: Callable[[], None], request: Request
                         ) -> Response:
        body = json.dumps(exports.export_design(inp), indent=2, allow_nan=False) + "\n"
        return Response(body, media_type="application/json", headers={
            "Content-Disposition": 'attachment; filename="design.json"'})

    def do_export_scenario(inp: inputs.Inputs, check: Callable[[], None], request: Request
                           ) -> Response:
        which = request.query_params.get("which", "gpc")
        text = exports.export_scenario(inp, which)
        name = "scenario.toml" if which == "gpc" else "baseline.toml"
        return Response(text, media_type="application/toml; charset=utf-8", headers={
            "Content-Disposition": f'attachment; filename="{name}"'})

    routes = [
        Route("/", index),
        Route("/static/{name}", static),
        Route("/api/defaults", defaults),
        Route("/api/update", endpoint("update", do_update), methods=["POST"]),
        Route("/api/report", endpoint("report", do_report), methods=["POST"]),
        Route("/api/export/design", endpoint("export", do_export_design), methods=["POST"]),
        Route("/api/export/scenario", endpoint("export", do_export_scenario),
              methods=["POST"]),
    ]
    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette):
        yield
        jobs.close()

    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.jobs = jobs
    return app


def _version() -> str:
    return VERSION


def warm_up() -> None:
    """Compile and exercise the numerical code once (numba's first call), so the first page
    update is as fast as the others."""
    inp = inputs.parse_inputs({"scenario": {"duration": 2.0}})
    update.update(inp)
    update.update(inputs.parse_inputs({"scenario": {"duration": 2.0, "uncertainty": True}}))


def serve(host: str = "127.0.0.1", port: int = 8765, *, open_browser: bool = False,
          workers: int = 2, echo: Callable[[str], None] | None = None) -> None:
    """Run the page with uvicorn until interrupted.

    Parameters
    ----------
    host, port : str, int
        Where to listen; a ``host`` other than the loopback prints a warning first.
    open_browser : bool
        Open the page in the default browser.
    workers : int
        See :func:`create_app`.
    echo : callable, optional
        Where the URL and the warning go (default: stderr).
    """
    import scipy.linalg  # noqa: F401 - load scipy's BLAS so the limit below reaches it too
    import uvicorn  # heavy: the server, only to serve
    from threadpoolctl import threadpool_limits  # only to serve (the BLAS limit below)

    say = echo or (lambda s: print(s, file=sys.stderr, flush=True))
    # the page's matrices are tiny (8-16 states): multi-threaded BLAS only adds contention
    # (measured: scipy's expm of an 11 x 11 matrix 11.7 ms -> 0.02 ms, a plant change
    # 206 -> 48 ms median, on a busy 2-core machine)
    threadpool_limits(limits=1, user_api="blas")
    if host not in ("127.0.0.1", "localhost", "::1"):
        say(f"gpcpid: warning: serving on {host}: anyone who can reach this machine can use "
            "the page and its API (no authentication); use --host 127.0.0.1 to keep it local")
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{port}/"
    say("gpcpid serve: preparing the numerical code ...")
    warm_up()
    app = create_app(workers=workers)
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False)
    server = uvicorn.Server(config)
    say(f"gpcpid serve: {url}  (Ctrl+C to stop)")
    if open_browser:
        threading.Timer(0.5, lambda: webbrowser.open(url)).start()
    server.run()
