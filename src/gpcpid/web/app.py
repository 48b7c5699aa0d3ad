"""The ``gpcpid serve`` ASGI application (Starlette) and its runner (uvicorn).

Routes (JSON in and out; every POST body is a JSON object of at most :data:`MAX_BODY` bytes):

=========================  ==================================================================
``GET /``                  the page
``GET /static/<name>``     the page's script, style and plotly.js (a fixed list of files that
                           ship with the package; no path from the request reaches the disk)
``GET /api/defaults``      defaults, presets, baselines and what this library's design accepts
``GET /api/status``        ``{"busy": computations in hand, "closing", "version"}``
``POST /api/update``       design + simulations of both controllers + frequency responses
                           (:func:`gpcpid.web.update.update`)
``POST /api/report``       the design's JSON (``gpcpid design --json`` shape)
``POST /api/export/design``    the same, as a download
``POST /api/export/scenario``  a scenario TOML for ``gpcpid simulate`` (``?which=baseline`` for
                           the baseline's)
=========================  ==================================================================

Answers: 200 with the result; else ``{"error": {"field", "message"}}`` (one line): 422 for a
bad value (the library's one-line message, the request field it belongs to), 400 for a body
that is not a JSON object within the bounds (:mod:`gpcpid.web.schema`), 413 for a body over
:data:`MAX_BODY`, 503 when busy, over the time limit or stopping; 409 ``{"superseded": true}``
when a newer request of the same kind from the same page (same ``client``, larger ``seq``)
arrived first (docs/serve.md, "Bounds and errors").

The computation runs on a bounded pool of worker threads (:class:`Jobs`), never on the event
loop; at most :data:`MAX_PENDING` requests are in hand, each waits for a worker and computes
within the time limit (``timeout``).
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import os
import signal
import sys
import threading
import time
import webbrowser
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from gpcpid.defaults import DEFAULT_SERVE_GRACE, DEFAULT_SERVE_TIMEOUT
from gpcpid.errors import InputError
from gpcpid.gpc.law import MAX_HORIZON
from gpcpid.resources import MAX_NESTING
from gpcpid.version import VERSION
from gpcpid.web import exports, inputs, schema, update
from gpcpid.web.vehicle import PageVehicle, preset_conditions

__all__ = ["MAX_BODY", "MAX_PENDING", "BusyError", "Jobs", "create_app", "serve", "warm_up"]

MAX_BODY = 64 * 1024
"""Largest accepted request body [bytes]."""
MAX_PENDING = 256
"""Most requests computed or waiting for a worker at once (beyond: 503 busy)."""
MAX_CLIENTS = 1024

_STATIC = {"app.js": "text/javascript; charset=utf-8", "app.css": "text/css; charset=utf-8"}


def _asset(name: str) -> bytes:
    if name == "plotly.min.js":
        return (resources.files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    return (resources.files("gpcpid.web") / "static" / name).read_bytes()


class Jobs:
    """Bounded worker pool with supersession and a time limit.

    ``run(kind, client, seq, fn)`` computes ``fn(check)`` on a worker thread; ``check()``
    raises :class:`~gpcpid.web.update.SupersededError` once a request of the same ``kind`` from
    the same ``client`` with a larger ``seq`` has arrived, and :class:`TimeLimitError` once the
    request's time limit has passed or the server is stopping (the computation checks it
    between its stages and before it starts). The answer is given when the limit passes, and
    the computation is interrupted then, inside a stage too (:class:`_Run`)."""

    def __init__(self, workers: int = 2, max_pending: int = MAX_PENDING,
                 timeout: float = DEFAULT_SERVE_TIMEOUT) -> None:
        self.pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gpcpid-serve")
        # slow, non-interactive work (the design report, exports) has its own single worker:
        # it never holds up the live updates' queue
        self.slow = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gpcpid-serve-slow")
        self.max_pending = max_pending
        self.timeout = timeout
        self.pending = 0
        self.closing = False
        self._latest: OrderedDict[tuple[str, str], int] = OrderedDict()
        self._lock = threading.Lock()
        self._runs: set[_Run] = set()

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

    def _take(self) -> None:
        with self._lock:
            if self.closing:
                raise TimeLimitError("server: stopping")
            if self.pending >= self.max_pending:
                raise BusyError()
            self.pending += 1

    def _done(self) -> None:
        with self._lock:
            self.pending -= 1

    async def run(self, kind: str, client: str | None, seq: int | None,
                  fn: Callable[[Callable[[], None]], Any], *, slow: bool = False) -> Any:
        key = (kind, client) if client is not None and seq is not None else None
        if key is not None and not self._note(key, seq):  # type: ignore[arg-type]
            raise update.SupersededError()
        self._take()
        run = _Run()

        def check() -> None:
            if run.expired or self.closing:
                raise TimeLimitError(self.limit_message())
            if key is not None and not self.current(key, seq):  # type: ignore[arg-type]
                raise update.SupersededError()

        def job() -> Any:
            try:
                try:
                    run.begin()
                    check()
                    t0 = time.thread_time()
                    out = fn(check)
                    if isinstance(out, Response):  # CPU time of this thread (load-independent)
                        ms = 1000 * (time.thread_time() - t0)
                        out.headers["X-Compute-CPU-Ms"] = f"{ms:.1f}"
                    return out
                except Interrupted:
                    raise TimeLimitError(self.limit_message()) from None
            finally:
                run.finish()

        pool = self.slow if slow else self.pool
        try:
            cf = pool.submit(job)
        except RuntimeError:  # the pool is shut down: the server is stopping
            self._done()
            raise TimeLimitError("server: stopping") from None
        # counted until the work ends (or is dropped from the queue), not until the answer
        cf.add_done_callback(lambda _f: self._done())
        with self._lock:
            self._runs.add(run)
        cf.add_done_callback(lambda _f: self._forget(run))
        fut = asyncio.wrap_future(cf)
        # the limit runs from the start of the computation; the wait for a worker is bounded
        # by the same time (so an answer comes within twice the limit)
        wait = self.timeout
        try:
            while True:
                try:
                    return await asyncio.wait_for(asyncio.shield(fut), wait)
                except asyncio.TimeoutError:
                    if run.started is None:
                        raise BusyError() from None
                    wait = run.started + self.timeout - time.monotonic()
                    if wait <= 0:
                        raise TimeLimitError(self.limit_message()) from None
        except (BusyError, TimeLimitError, asyncio.CancelledError):
            # (cancelled: the server's shutdown cancelled the request)
            run.expire()
            fut.add_done_callback(_consume)
            raise

    def _forget(self, run: _Run) -> None:
        with self._lock:
            self._runs.discard(run)

    def limit_message(self) -> str:
        if self.closing:
            return "server: stopping"
        return (f"server: the request took longer than its time limit of {self.timeout:g} s "
                "(gpcpid serve --timeout); ask for less work (a larger Ts, a shorter "
                "duration, smaller horizons)")

    def busy(self) -> int:
        """Computations still running (or queued)."""
        with self._lock:
            return self.pending

    def close(self, wait: float = 0.0) -> int:
        """Stop: queued work is dropped, running work is interrupted (:class:`_Run`); waits up
        to ``wait`` seconds for it to end and returns how many computations are still busy."""
        self.closing = True
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.slow.shutdown(wait=False, cancel_futures=True)
        with self._lock:
            runs = list(self._runs)
        for run in runs:
            run.expire()
        end = time.monotonic() + wait
        while self.busy() and time.monotonic() < end:
            time.sleep(0.02)
        return self.busy()


class Interrupted(BaseException):
    """Raised inside a worker thread whose request ran out of time (or whose server is
    stopping), at the next Python instruction of its computation (:class:`_Run`). A
    ``BaseException``: the library's ``except Exception`` handlers let it through."""


class _Run:
    """One computation on a worker thread, interruptible from another thread.

    :meth:`expire` marks it out of time (its ``check()`` raises at the next stage) and, while
    it runs, raises :class:`Interrupted` in its thread (CPython's
    ``PyThreadState_SetAsyncExc``: delivered at the thread's next Python instruction, i.e.
    within one library call such as an eigenvalue decomposition; compiled numba kernels finish
    their call first). At most one is raised, and :meth:`finish` cancels it if not yet
    delivered, so it never reaches the pool's idle thread."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.tid: int | None = None
        self.started: float | None = None
        self.expired = False
        self.raised = False
        self.done = False

    def begin(self) -> None:
        with self.lock:
            self.tid = threading.get_ident()
            self.started = time.monotonic()
            if self.expired:
                self._raise()

    def expire(self) -> None:
        with self.lock:
            self.expired = True
            if self.tid is not None and not self.done:
                self._raise()

    def _raise(self) -> None:
        if not self.raised:
            self.raised = True
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.tid),
                                                       ctypes.py_object(Interrupted))

    def finish(self) -> None:
        while True:  # the interruption may arrive in here: retry until marked done
            try:
                with self.lock:
                    self.done = True
                    if self.raised and self.tid is not None:  # cancel one not yet delivered
                        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.tid),
                                                                   None)
                return
            except Interrupted:
                continue


def _consume(fut: Any) -> None:
    """Retrieve an abandoned computation's outcome (no "exception never retrieved")."""
    if not fut.cancelled():
        fut.exception()


class BusyError(Exception):
    """The pool has :data:`MAX_PENDING` requests in hand already, or no worker became free
    within the time limit."""


class TimeLimitError(Exception):
    """The request's time limit passed (or the server is stopping): answered 503."""


async def _read_json(request: Request) -> dict[str, Any]:
    cl = request.headers.get("content-length")
    if cl is not None:
        try:
            n = int(cl) if len(cl) <= 20 else MAX_BODY + 1
        except ValueError:
            raise schema.BodyError(400, "body", "body: bad Content-Length") from None
        if n > MAX_BODY:
            raise schema.BodyError(413, "body", f"body: must be at most {MAX_BODY} bytes "
                                                f"(got {n})")
    buf = bytearray()
    async for chunk in request.stream():
        buf += chunk
        if len(buf) > MAX_BODY:
            raise schema.BodyError(413, "body", f"body: must be at most {MAX_BODY} bytes")
    return schema.read_body(bytes(buf))


def _client(data: dict[str, Any]) -> tuple[str | None, int | None]:
    c, s = data.get("client"), data.get("seq")
    if c is None or s is None:
        return None, None
    if not isinstance(c, str) or not 0 < len(c) <= 64 or isinstance(s, bool) \
            or not isinstance(s, int) or s < 0:
        raise inputs.FieldError("client", "client/seq: client must be a string of 1-64 "
                                 "characters and seq an integer >= 0")
    return c, s


_NUMERICAL = (ArithmeticError, ValueError, MemoryError, np.linalg.LinAlgError, AssertionError)
"""What a computation raises on values the library's checks let through but its numerics cannot
handle (an overflow, a singular matrix, an internal invariant such as the realisation of a
derivative filter of ``tau_f = 1e308``): answered 422 naming the plant or the design."""


def _library_field(err: InputError, inp: inputs.Inputs | None) -> str:
    """The request field of an :class:`InputError` the library raised during the work."""
    if inp is not None and err.field in dict(inp.design_kw) \
            and err.field not in inputs.OWN_KEYWORDS:
        return f"design.options.{err.field}"
    own = {"p": "design.p", "m": "design.m", "Ts": "design.Ts", "ms": "design.ms",
           "actuators": "design.actuators", "R_fin": "design.R_fin",
           "R_thruster": "design.R_thruster", "duration": "scenario.duration",
           "noise_var": "scenario.noise_var", "seed": "scenario.seed"}
    if err.field in own:
        return own[err.field]
    # deeper in the library (a transfer function's coefficients, a model's order): the plant's
    # own values when the request gave them, else the design's settings
    return "plant" if inp is not None and inp.plant_mode != "preset" else "design"


def _error(field: str, message: str, status: int = 422) -> JSONResponse:
    return JSONResponse({"error": {"field": field, "message": message}}, status_code=status)


def _failure(err: Exception, inp: inputs.Inputs | None, jobs: Jobs) -> Response:
    """The one-line JSON answer to a request that failed (module docstring)."""
    if isinstance(err, schema.BodyError):
        return _error(err.field, err.message, err.status)
    if isinstance(err, inputs.FieldError):
        return _error(err.field, err.message)
    if isinstance(err, update.SupersededError):
        return JSONResponse({"superseded": True}, status_code=409)
    if isinstance(err, BusyError):
        return _error("server", f"server: busy (at most {jobs.max_pending} requests in hand, "
                      f"and a request waits at most {jobs.timeout:g} s for a worker); try "
                      "again", 503)
    if isinstance(err, TimeLimitError):
        return _error("server", str(err), 503)
    if isinstance(err, InputError):  # raised by the library outside a field's context
        field = _library_field(err, inp)
        last = field.rsplit(".", 1)[-1]
        return _error(field, str(err) if err.field == last else f"{field}: {err}")
    if isinstance(err, _NUMERICAL):
        field = "plant" if inp is not None and inp.plant_mode != "preset" else "design"
        first = (str(err).splitlines() or [""])[0][:160]
        return _error(field, f"{field}: cannot be computed for these values "
                             f"({err.__class__.__name__}: {first})")
    # a bug: one line, logged, never a traceback to the page
    print(f"gpcpid serve: internal error: {err!r}", file=sys.stderr, flush=True)
    return _error("server", f"server: internal error ({err.__class__.__name__})", 500)


def create_app(*, workers: int = 2, max_pending: int = MAX_PENDING,
               timeout: float = DEFAULT_SERVE_TIMEOUT,
               vehicle: PageVehicle | None = None) -> Starlette:
    """The application: the routes of the module docstring on one :class:`Jobs` pool.

    Parameters
    ----------
    workers : int
        Threads computing the live updates (the report and exports have one more).
    max_pending : int
        Most requests in hand at once (computing or waiting for a worker); beyond, 503.
    timeout : float
        Time limit [s] of one request (waiting and computing); beyond, 503.
    vehicle : PageVehicle, optional
        The vehicle of ``gpcpid serve --vehicle`` (:mod:`gpcpid.web.vehicle`): its points are
        the presets; None: the paper's three conditions.

    Returns
    -------
    starlette.applications.Starlette
    """
    jobs = Jobs(workers, max_pending, timeout)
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
            "defaults": inputs.DEFAULTS if vehicle is None else vehicle.defaults(
                inputs.DEFAULTS), "capabilities": inputs.capabilities(),
            "conditions": preset_conditions() if vehicle is None else vehicle.conditions(),
            "vehicle": None if vehicle is None else vehicle.info(),
            "baselines": inputs.BASELINES, "anti_windup": list(inputs.ANTI_WINDUP),
            "limits": {"max_duration": inputs.MAX_DURATION, "max_samples":
                       inputs.MAX_SAMPLES, "max_body": MAX_BODY, "max_nesting": MAX_NESTING,
                       "max_pending": jobs.max_pending, "timeout_s": jobs.timeout,
                       "max_horizon": MAX_HORIZON},
            "version": _version()})

    def endpoint(kind: str, work: Callable[[inputs.Inputs, Callable[[], None],
                                            Request], Response]):
        async def handler(request: Request) -> Response:
            t0 = time.perf_counter()
            inp = None
            try:
                data = await _read_json(request)
                # (its types first: they name the field)
                inp = inputs.parse_inputs(data, vehicle)
                client, seq = _client(data)
                resp = await jobs.run(kind, client, seq,
                                      lambda check: work(inp, check, request),
                                      slow=kind != "update")
            except Exception as err:  # every failure is answered in one line (_failure)
                return _failure(err, inp, jobs)
            except asyncio.CancelledError:  # the server stops: answered, not a traceback
                return _error("server", "server: stopping", 503)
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

    async def status(request: Request) -> Response:
        return JSONResponse({"busy": jobs.busy(), "closing": jobs.closing,
                             "version": _version()}, headers={"Cache-Control": "no-store"})

    routes = [
        Route("/", index),
        Route("/api/status", status),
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
          workers: int = 2, timeout: float = DEFAULT_SERVE_TIMEOUT,
          echo: Callable[[str], None] | None = None,
          vehicle: PageVehicle | None = None) -> None:
    """Run the page with uvicorn until SIGINT or SIGTERM.

    Parameters
    ----------
    host, port : str, int
        Where to listen; a ``host`` other than the loopback prints a warning first.
    open_browser : bool
        Open the page in the default browser.
    workers, timeout, vehicle : int, float, PageVehicle
        See :func:`create_app`.
    echo : callable, optional
        Where the URL and the warning go (default: stderr).

    On SIGINT or SIGTERM the server stops accepting, gives the requests in hand
    :data:`~gpcpid.defaults.DEFAULT_SERVE_GRACE` seconds, then cancels them and interrupts
    their computations (:class:`_Run`); one still inside a long compiled call a second later is
    abandoned: the process exits without waiting for its thread.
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
    app = create_app(workers=workers, timeout=timeout, vehicle=vehicle)
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False,
                            timeout_graceful_shutdown=DEFAULT_SERVE_GRACE)
    server = uvicorn.Server(config)
    say(f"gpcpid serve: {url}  (Ctrl+C to stop)")
    if open_browser:
        threading.Timer(0.5, lambda: webbrowser.open(url)).start()
    signum: int | None = None
    failure: BaseException | None = None
    try:
        server.run()  # (uvicorn re-raises the SIGINT/SIGTERM it caught once it has stopped)
    except KeyboardInterrupt:
        signum = signal.SIGINT
        raise
    except BaseException as exc:  # the signal, as the command line's handler raises it
        signum = getattr(exc, "signum", None)
        failure = None if signum is not None else exc
        raise
    finally:
        left = app.state.jobs.close(wait=1.0)  # interrupts the computations in hand
        if signum is not None or left:
            # leave now: the interpreter's teardown (joining a pool thread still inside a
            # compiled call, unloading numba and scipy) takes seconds nobody waits for
            why = signal.Signals(signum).name if signum is not None else (
                f"{failure.__class__.__name__}: {failure}" if failure is not None else "done")
            say(f"gpcpid serve: stopped ({why})"
                + (f", {left} computation(s) left behind" if left else ""))
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(128 + signum if signum is not None else int(failure is not None))
