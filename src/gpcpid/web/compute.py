"""What the ``gpcpid serve`` page computes: inputs, design, baseline, simulations, frequency
responses and the two exports. No web framework here: :mod:`gpcpid.web.app` only moves JSON.

The request (what the page sends, every key optional, unknown keys refused)::

    {"plant": {"mode": "preset" | "custom" | "physical", "condition": "high",
               "A1": .., "A2": .., "KA3": ..,                  # mode "custom"
               "physical": {"qbar": .., "S": .., "d": .., "V": .., "Ixx": .., "Cl_omega": ..,
                            "Cl_delta_a": .., "arm": .., "force_gain": ..},   # mode "physical"
               "fin": {"limit": 10, "delay": 0.01}, "thruster": {"limit": 3, "delay": 0.01}},
     "design": {"actuators": "both", "p": 30, "m": 6, "Ts": 0.01,
                "weights": "auto" | "manual", "ms": 1.6,
                "R_fin": 125, "R_thruster": 250, "q_integral": 1e-5, "kappa": 1e-5,
                "allocation": null, "options": {}},
     "controller": {"anti_windup": "design"},
     "baseline": {"method": "zn"},
     "scenario": {"step": 20, "duration": 200, "limits": true, "disturbance": false,
                  "noise_var": 0, "seed": 0, "uncertainty": false}}

Numbers may be sent as JSON numbers or as the text typed in a field; every value is checked
by the library's own checks (:mod:`gpcpid.errors`, the plant's and the design's validation),
and a bad one raises :class:`FieldError`: the page field it belongs to and the library's
one-line message. ``design.weights = "auto"``, ``design.allocation`` and the keys of
``design.options`` are passed to :func:`gpcpid.gpc.autopilot.design_autopilot` only when its
signature (or that of :func:`gpcpid.gpc.channel.design_siso`, which receives its extra keywords)
accepts them; the design's extra report keys (``tuning``, ``allocation``, ``time_optimal_s``,
``loop.ms``) are shown whenever the library provides them.

No request can name a file: the reference is always a step built from numbers, and nothing
here reads or writes files.
"""

from __future__ import annotations

import base64
import dataclasses
import inspect
import math
import re
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import numpy as np

from gpcpid.control.pid import DiscretePid, PidGains, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_MS, DEFAULT_R, DEFAULT_TS
from gpcpid.errors import InputError, check_finite, check_int_range, check_nonneg, check_positive
from gpcpid.gpc.autopilot import AutopilotDesign, design_autopilot
from gpcpid.gpc.channel import design_siso
from gpcpid.plant import ACTUATOR_SETS, CONDITIONS, RollPlant, condition, from_physical

__all__ = [
    "BASELINES",
    "DEFAULTS",
    "MAX_DURATION",
    "MAX_SAMPLES",
    "FieldError",
    "Inputs",
    "SupersededError",
    "capabilities",
    "decode_array",
    "design_report",
    "export_design",
    "export_scenario",
    "parse_inputs",
    "update",
]

MAX_DURATION = 1000.0
"""Longest simulated time [s] the page accepts (bounds the work of one request)."""
MAX_SAMPLES = 200_000
"""Most samples ``duration / Ts`` of one run the page accepts."""
N_GRID = 4000
"""Frequency grid of the margins (log-spaced from ``W_MIN`` to ``pi/Ts``, as the library's)."""
W_MIN = 1e-4
PLOT_STRIDE = 8
"""Every ``PLOT_STRIDE``-th grid frequency is sent for the Bode and Nyquist plots."""
TRACE_BUCKETS = 400
"""Traces are sent as the min and max of each of this many time buckets (an envelope that
keeps every peak) when they have more samples than ``2 * TRACE_BUCKETS``."""
UNCERTAINTY = 0.3

BASELINES: dict[str, str] = {
    "zn": "ZN PID, each actuator",
    "zn-pi": "ZN PI, each actuator",
    "zn-split": "ZN PID, each actuator, halved",
    "zn-fin": "ZN PID, fin alone",
    "gpc-paper": "GPC-PID, paper's weights",
    "none": "none",
}
"""Baselines (Ziegler–Nichols: the ultimate-gain rules on each actuator's full-order channel
with its exact delay, :func:`gpcpid.tuning.ziegler_nichols.zn_gains`; ``gpc-paper``: the
GPC-PID with the paper's Tables 3-4 weights, p = 30, m = 6)."""

PHYSICAL_DEFAULTS = {"qbar": 1000.0, "S": 0.05, "d": 0.25, "V": 300.0, "Ixx": 10.0,
                     "Cl_omega": -2.0, "Cl_delta_a": 0.004, "arm": 0.35, "force_gain": 10.0}

DEFAULTS: dict[str, Any] = {
    "plant": {"mode": "preset", "condition": "high", "A1": None, "A2": None, "KA3": None,
              "physical": dict(PHYSICAL_DEFAULTS),
              "fin": {"limit": 10.0, "delay": 0.01}, "thruster": {"limit": 3.0, "delay": 0.01}},
    "design": {"actuators": "both", "p": 30, "m": 6, "Ts": DEFAULT_TS, "weights": None,
               "ms": DEFAULT_MS,
               "R_fin": None, "R_thruster": None, "q_integral": None, "kappa": None,
               "allocation": None, "options": {}},
    "controller": {"anti_windup": "design"},
    "baseline": {"method": "zn"},
    "scenario": {"step": 20.0, "duration": 200.0, "limits": True, "disturbance": False,
                 "noise_var": 0.0, "seed": 0, "uncertainty": False},
}

ANTI_WINDUP = ("design", "back-calculation", "conditional", "none")
"""Anti-windup choices of the page; ``"design"``: the library's own (the design's: conditional
integration with automatic weights, back-calculation with manual weights and for the
Ziegler–Nichols baselines, as ``gpcpid simulate`` without ``controller.anti_windup``)."""
# design keywords the page sets itself (never through design.options)
_OWN = {"plant", "actuators", "p", "m", "Ts", "R_fin", "R_thruster", "q_integral", "kappa",
        "ms", "weights", "allocation", "num", "den", "delay", "name", "R", "Q", "kw"}


class FieldError(Exception):
    """A bad value: ``field`` is the page field (request key path, e.g. ``"design.m"``),
    ``message`` the library's one-line message."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class SupersededError(Exception):
    """A newer request from the same page arrived; this one's result would not be shown."""


@contextmanager
def _at(field: str, names: Mapping[str, str] | None = None) -> Iterator[None]:
    """Turn an :class:`InputError` raised inside into a :class:`FieldError` at ``field`` (or at
    ``names[err.field]`` when the library names one of a section's fields)."""
    try:
        yield
    except InputError as err:
        where = field
        if names:
            where = names.get(err.field, names.get(err.field.split(".")[-1], field))
        raise FieldError(where, str(err)) from None


# ------------------------------------------------------------------ library capabilities
@lru_cache(maxsize=1)
def _design_params() -> dict[str, inspect.Parameter]:
    out: dict[str, inspect.Parameter] = {}
    for fn in (design_siso, design_autopilot):
        for name, par in inspect.signature(fn).parameters.items():
            if par.kind in (par.VAR_KEYWORD, par.VAR_POSITIONAL):
                continue
            out[name] = par
    return out


def capabilities() -> dict[str, Any]:
    """What this library's design accepts: ``auto_weights`` (an ``ms`` keyword),
    ``allocation``, the scalar ``options`` the page may pass through (with their defaults) and
    the defaults of the manual weights ``q_integral`` and ``kappa``."""
    params = _design_params()
    opts = {}
    for name, par in params.items():
        if name in _OWN:
            continue
        d = par.default
        if d is inspect.Parameter.empty or isinstance(d, (str, bool, int, float)) or d is None:
            opts[name] = None if d is inspect.Parameter.empty else d
    manual = {k: params[k].default for k in ("q_integral", "kappa")
              if k in params and isinstance(params[k].default, (int, float))}
    return {"auto_weights": "ms" in params, "weights_keyword": "weights" in params,
            "allocation": "allocation" in params, "options": opts,
            "ms_default": _default("ms", DEFAULT_MS), "manual_defaults": manual}


def _default(name: str, fallback: Any) -> Any:
    par = _design_params().get(name)
    if par is None or par.default is inspect.Parameter.empty or par.default is None:
        return fallback
    return par.default


# ------------------------------------------------------------------ inputs
def _merge(defaults: dict[str, Any], given: Any, path: str) -> dict[str, Any]:
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise FieldError(path or "request", f"{path or 'request'}: must be a JSON object")
    out = {}
    for key, dv in defaults.items():
        v = given.get(key, dv)
        sub = f"{path}.{key}" if path else key
        if isinstance(dv, dict) and key != "options":
            out[key] = _merge(dv, v, sub)
        else:
            out[key] = v
    extra = sorted(set(given) - set(defaults) - ({"client", "seq"} if not path else set()))
    if extra:
        f = f"{path}.{extra[0]}" if path else extra[0]
        raise FieldError(f, f"{f}: unknown key; allowed: {sorted(defaults)}")
    return out


_INT = re.compile(r"^\s*[+-]?\d+\s*$")


def _num(field: str, v: Any, check: Callable[[str, Any], float] = check_finite) -> float:
    """``v`` checked by the library's ``check``; text typed in a field is read as a decimal
    number first (``float``, never evaluated), and a refusal names what was typed."""
    name = field.split(".")[-1]
    if isinstance(v, str):
        text = v
        try:
            x = float(text.strip())
        except ValueError:
            with _at(field):
                raise InputError(name, "must be a finite number", text) from None
        try:
            return check(name, x)
        except InputError as err:
            raise FieldError(field, str(InputError(err.field, err.allowed, text))) from None
    with _at(field):
        return check(name, v)


def _int(field: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, str) and _INT.match(v):
        v = int(v)
    with _at(field):
        return check_int_range(field.split(".")[-1], v, lo, hi)


def _choice(field: str, v: Any, allowed: Any) -> str:
    if v not in allowed:
        raise FieldError(field, str(InputError(field.split(".")[-1],
                                               f"must be one of {list(allowed)}", v)))
    return str(v)


def _bool(field: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise FieldError(field, str(InputError(field.split(".")[-1], "must be true or false",
                                               v)))
    return v


@dataclasses.dataclass(frozen=True)
class Inputs:
    """A checked request: the plant, the design keywords, the scenario."""

    plant: RollPlant
    base: str
    plant_mode: str
    actuators: str
    design_kw: tuple[tuple[str, Any], ...]
    weights: str
    ms_target: float
    anti_windup: str
    baseline: str
    step: float
    duration: float
    limits: bool
    disturbance: bool
    noise_var: float
    seed: int
    uncertainty: bool

    @property
    def Ts(self) -> float:
        return float(dict(self.design_kw)["Ts"])

    @property
    def channels(self) -> tuple[str, ...]:
        return ACTUATOR_SETS[self.actuators]


def _plant(pl: dict[str, Any]) -> tuple[RollPlant, str, str]:
    base = _choice("plant.condition", pl["condition"], CONDITIONS)
    mode = _choice("plant.mode", pl["mode"], ("preset", "custom", "physical"))
    p0 = condition(base)
    top: dict[str, Any] = {}
    if mode == "custom":
        for k in ("A1", "A2", "KA3"):
            v = pl[k] if pl[k] is not None else getattr(p0, k)
            top[k] = _num(f"plant.{k}", v)
    elif mode == "physical":
        ph = pl["physical"]
        vals = {k: _num(f"plant.physical.{k}", ph[k]) for k in PHYSICAL_DEFAULTS}
        with _at("plant.physical", {k: f"plant.physical.{k}" for k in PHYSICAL_DEFAULTS}):
            q = from_physical(**vals)
        top.update(A1=q.A1, A2=q.A2, KA3=q.KA3)
    for part in ("fin", "thruster"):
        spec = pl[part]
        lim = _num(f"plant.{part}.limit", spec["limit"], check_positive) \
            if not (isinstance(spec["limit"], str) and spec["limit"].strip().lower() == "inf") \
            else math.inf
        dl = _num(f"plant.{part}.delay", spec["delay"], check_nonneg)
        with _at(f"plant.{part}", {f"{part}.limit": f"plant.{part}.limit",
                                    f"{part}.delay": f"plant.{part}.delay"}):
            top[part] = dataclasses.replace(getattr(p0, part), limit=lim, delay=dl)
    with _at("plant.A1", {"A1": "plant.A1", "A2": "plant.A2", "KA3": "plant.KA3",
                          "A1/KA3": "plant.A1"}):
        return p0.replace(**top), base, mode


def parse_inputs(req: Any) -> Inputs:
    """Check a request with the library's checks.

    Parameters
    ----------
    req : dict
        The page's form (module docstring); missing keys take :data:`DEFAULTS`, ``client``
        and ``seq`` are ignored here.

    Returns
    -------
    Inputs

    Raises
    ------
    FieldError
        The first bad value: its page field and the library's one-line message.
    """
    r = _merge(DEFAULTS, req, "")
    plant, base, mode = _plant(r["plant"])
    d = r["design"]
    caps = capabilities()
    actuators = _choice("design.actuators", d["actuators"], ACTUATOR_SETS)
    p = _int("design.p", d["p"], 1, 2000)
    m = _int("design.m", d["m"], 1, 2000)
    if m > p:
        raise FieldError("design.m", str(InputError(
            "m", f"control horizon must be <= prediction horizon p={p}", m)))
    Ts = _num("design.Ts", d["Ts"], check_positive)
    kw: dict[str, Any] = {"p": p, "m": m, "Ts": Ts}
    if d["weights"] is not None:
        weights = _choice("design.weights", d["weights"], ("auto", "manual"))
    else:  # as the library: giving a weight implies manual weights
        given = any(d[k] is not None for k in ("R_fin", "R_thruster", "q_integral", "kappa"))
        weights = "manual" if given or not caps["auto_weights"] else "auto"
    # the Ms target: the Nyquist plot's circle, and the design's target in auto mode (where the
    # library checks it)
    ms = _num("design.ms", d["ms"] if d["ms"] is not None else caps["ms_default"],
              check_positive)
    names = _design_params()
    if weights == "manual":
        Rd = DEFAULT_R.get(plant.name, DEFAULT_R["custom"])
        for ch in ("fin", "thruster"):
            v = d[f"R_{ch}"] if d[f"R_{ch}"] is not None else Rd[ch]
            kw[f"R_{ch}"] = _num(f"design.R_{ch}", v, check_positive)
        for k in ("q_integral", "kappa"):  # optional: empty means the library's default
            v = d[k]
            if isinstance(v, str) and not v.strip():
                v = None
            if v is not None and k in names:
                kw[k] = _num(f"design.{k}", v, check_nonneg if k == "q_integral"
                             else check_positive)
        if caps["weights_keyword"]:
            kw["weights"] = "manual"
    else:
        if not caps["auto_weights"]:
            raise FieldError("design.weights", "weights: automatic weights (Ms target) need a "
                             "gpcpid whose design takes ms; this one does not: use manual")
        kw["ms"] = ms
        if caps["weights_keyword"]:
            kw["weights"] = "auto"
    if d["allocation"] is not None:
        if not caps["allocation"]:
            raise FieldError("design.allocation", "allocation: this gpcpid's design has no "
                             "allocation option")
        if not isinstance(d["allocation"], str):
            raise FieldError("design.allocation", "allocation: must be a string")
        kw["allocation"] = d["allocation"]
    opts = d["options"]
    if not isinstance(opts, dict):
        raise FieldError("design.options", "options: must be a JSON object")
    for k, v in opts.items():
        f = f"design.options.{k}"
        if k not in caps["options"]:
            raise FieldError(f, f"{k}: unknown design option; allowed: "
                             f"{sorted(caps['options'])}")
        if not isinstance(v, (str, int, float, bool)) or (isinstance(v, str) and len(v) > 64):
            raise FieldError(f, f"{k}: must be a number, a short string or true/false")
        kw[k] = v
    aw = _choice("controller.anti_windup", r["controller"]["anti_windup"], ANTI_WINDUP)
    bl = _choice("baseline.method", r["baseline"]["method"], BASELINES)
    s = r["scenario"]
    step = _num("scenario.step", s["step"])
    duration = _num("scenario.duration", s["duration"], check_positive)
    if duration > MAX_DURATION:
        raise FieldError("scenario.duration", str(InputError(
            "duration", f"must be at most {MAX_DURATION:g} s in the web app", duration)))
    if duration / Ts > MAX_SAMPLES:
        raise FieldError("scenario.duration", str(InputError(
            "duration", f"duration / Ts must be at most {MAX_SAMPLES} samples in the web app",
            duration)))
    noise = _num("scenario.noise_var", s["noise_var"], check_nonneg)
    seed = _int("scenario.seed", s["seed"], 0, 2**63 - 1)
    return Inputs(plant=plant, base=base, plant_mode=mode, actuators=actuators,
                  design_kw=tuple(sorted(kw.items())), weights=weights, ms_target=ms,
                  anti_windup=aw, baseline=bl, step=step, duration=duration,
                  limits=_bool("scenario.limits", s["limits"]),
                  disturbance=_bool("scenario.disturbance", s["disturbance"]),
                  noise_var=noise, seed=seed,
                  uncertainty=_bool("scenario.uncertainty", s["uncertainty"]))


# ------------------------------------------------------------------ design and baseline
_DESIGN_FIELDS = {"p": "design.p", "m": "design.m", "Ts": "design.Ts", "R": "design.R_fin",
                  "q_integral": "design.q_integral", "kappa": "design.kappa", "ms": "design.ms",
                  "allocation": "design.allocation", "weights": "design.weights",
                  "actuators": "design.actuators"}


@lru_cache(maxsize=64)
def _design(plant: RollPlant, actuators: str, kw: tuple[tuple[str, Any], ...]
            ) -> AutopilotDesign:
    return design_autopilot(plant, actuators, **dict(kw))


def design_of(inp: Inputs) -> AutopilotDesign:
    """The GPC-PID design of the request (cached: same inputs, same object)."""
    names = dict(_DESIGN_FIELDS)
    names.update({k: f"design.options.{k}" for k, _ in inp.design_kw if k not in names})
    with _at("design", names):
        return _design(inp.plant, inp.actuators, inp.design_kw)


@dataclasses.dataclass(frozen=True)
class Controller:
    """A named set of per-channel discrete PIDs (what runs) and where they come from."""

    name: str
    pids: dict[str, DiscretePid]
    info: dict[str, Any]
    reference_model: Any = None  # the design's (gpcpid.control.reference_model), None for none

    def feedback(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``Cy(z)`` of each channel (``u = Cr r - Cy y``), descending powers of z."""
        return {ch: tuple(np.asarray(c, dtype=float) for c in pid_tf_coefficients(
            p.gains, p.Ts, derivative_on=p.derivative_on, post=p.post)[1])
            for ch, p in self.pids.items()}


def _anti_windup_kw(anti_windup: str) -> dict[str, str]:
    """``{"anti_windup": ...}`` for the PIDs and the scenario's ``[controller]``, empty for
    ``"design"`` (the library's own default then applies)."""
    return {} if anti_windup == "design" else {"anti_windup": anti_windup}


def _design_pids(d: AutopilotDesign, anti_windup: str) -> dict[str, DiscretePid]:
    """The PIDs that run the design (``design.pids()`` where the library has it: it sets the
    pair's shared integral), with the page's anti-windup (``"design"``: the design's own)."""
    kw = _anti_windup_kw(anti_windup)
    pids = getattr(d, "pids", None)
    if callable(pids):
        return dict(pids(**kw))
    return {ch: cd.pid(**kw) for ch, cd in d.channels.items()}


def gpc_controller(inp: Inputs) -> tuple[Controller, AutopilotDesign]:
    """The GPC-PID as the library runs it: the design's PIDs and its reference model (the
    2-DOF autopilot of the automatic weights; none with manual weights)."""
    d = design_of(inp)
    return Controller("GPC-PID", _design_pids(d, inp.anti_windup), {"weights": inp.weights},
                      getattr(d, "reference_model", None)), d


@lru_cache(maxsize=64)
def _zn(plant: RollPlant, ch: str, kind: str) -> tuple[PidGains, float, float]:
    from gpcpid.tuning.ziegler_nichols import zn_gains

    z = zn_gains(*plant.channel(ch), kind, tf=0.01, field=f"{ch} channel")
    return z.gains, z.ultimate.ku, z.ultimate.tu


def baseline_controller(inp: Inputs) -> Controller | None:
    """The baseline of ``inp.baseline`` (:data:`BASELINES`), run like the GPC-PID (same anti-
    windup, the actuators' limits applied by the simulator)."""
    method = inp.baseline
    if method == "none":
        return None
    Ts = inp.Ts
    with _at("baseline.method"):
        if method == "gpc-paper":
            Rd = DEFAULT_R.get(inp.base, DEFAULT_R["custom"])
            kw: dict[str, Any] = {"p": 30, "m": 6, "Ts": Ts, "R_fin": Rd["fin"],
                                  "R_thruster": Rd["thruster"]}
            if capabilities()["weights_keyword"]:
                kw["weights"] = "manual"
            d = _design(inp.plant, inp.actuators, tuple(sorted(kw.items())))
            return Controller("GPC-PID (paper weights)", _design_pids(d, inp.anti_windup),
                              {"R": Rd, "design_kw": kw}, getattr(d, "reference_model", None))
        chans = ("fin",) if method == "zn-fin" else inp.channels
        kind = "pi" if method == "zn-pi" else "pid"
        scale = 0.5 if method == "zn-split" else 1.0
        pids, info = {}, {}
        for ch in chans:
            g, ku, tu = _zn(inp.plant, ch, kind)
            g = PidGains(kp=g.kp * scale, ki=g.ki * scale, kd=g.kd * scale, tf=g.tf)
            pids[ch] = DiscretePid(g, Ts, **_anti_windup_kw(inp.anti_windup))
            info[ch] = {"ku": ku, "tu": tu}
        label = {"zn": "ZN-PID", "zn-pi": "ZN-PI", "zn-split": "ZN-PID (halved)",
                 "zn-fin": "ZN-PID (fin only)"}[method]
        return Controller(label, pids, info)


# ------------------------------------------------------------------ frequency responses
class PlantResponse:
    """Exact ZOH frequency response ``Gd_i(e^{j w Ts})`` from each actuator command to the
    sensor reading of the full-order plant (8 states, both delays as exact shift registers:
    :func:`gpcpid.lti.zoh.delayed_ss_mimo`, the realisation the library's closed-loop
    analysis uses), for both actuators with one linear solve per frequency."""

    def __init__(self, plant: RollPlant, Ts: float) -> None:
        from gpcpid.lti.zoh import delayed_ss_mimo

        A, B, C, _ = plant.state_space()
        self.Ts = Ts
        self.Ap, self.Bp, self.Cp = delayed_ss_mimo(
            A, B[:, :2], C[:1], Ts, [plant.fin.delay, plant.thruster.delay])
        self.grid = np.geomspace(W_MIN, math.pi / Ts, N_GRID)
        self.z_grid = _z(self.grid, Ts)
        self.on_grid = self(self.grid)

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """``(2, len(w))``: fin and thruster responses."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = _z(w, self.Ts)
        n = self.Ap.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.Ap[None]
        x = np.linalg.solve(M, np.broadcast_to(self.Bp, (z.size, *self.Bp.shape)))
        return np.einsum("j,wjk->kw", self.Cp[0], x)

    def at(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(z, Gd)`` at ``w`` (the grid's are computed once)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.shape == self.grid.shape and np.array_equal(w, self.grid):
            return self.z_grid, self.on_grid
        return _z(w, self.Ts), self(w)

    def closed_loop_poles(self, fb: Mapping[str, tuple[np.ndarray, np.ndarray]]
                          ) -> np.ndarray:
        """Eigenvalues of the sampled loop ``u_i = -Cy_i(z) y_m`` on the full-order plant,
        assembled as :func:`gpcpid.analysis.closed_loop.closed_loop_matrix` does (one shared
        integrator,
        :func:`gpcpid.analysis.closed_loop.simo_realization`) from the cached discretisation."""
        from gpcpid.analysis.closed_loop import simo_realization

        chans = [ch for ch in ("fin", "thruster") if ch in fb]
        Ac, Bc, Cc, Dc = simo_realization([fb[ch] for ch in chans])
        Bsel = np.column_stack([self.Bp[:, 0 if ch == "fin" else 1] for ch in chans])
        n, nc = self.Ap.shape[0], Ac.shape[0]
        Acl = np.zeros((n + nc, n + nc))
        Acl[:n, :n] = self.Ap - Bsel @ Dc @ self.Cp
        Acl[:n, n:] = -Bsel @ Cc
        Acl[n:, :n] = Bc @ self.Cp
        Acl[n:, n:] = Ac
        return np.linalg.eigvals(Acl)


_PR_LOCK = threading.Lock()
_PR_CACHE: OrderedDict[tuple[RollPlant, float], PlantResponse] = OrderedDict()


def plant_response(plant: RollPlant, Ts: float) -> PlantResponse:
    """Cached :class:`PlantResponse` (the plant's response does not change with the tuning)."""
    key = (plant, float(Ts))
    with _PR_LOCK:
        hit = _PR_CACHE.get(key)
        if hit is not None:
            _PR_CACHE.move_to_end(key)
            return hit
    pr = PlantResponse(plant, Ts)
    with _PR_LOCK:
        _PR_CACHE[key] = pr
        while len(_PR_CACHE) > 32:
            _PR_CACHE.popitem(last=False)
    return pr


def _z(w: np.ndarray, Ts: float) -> np.ndarray:
    """``e^{j w Ts}``, exactly -1 at the Nyquist frequency (as :mod:`gpcpid.analysis.margins`)."""
    x = w * Ts
    z = np.exp(1j * x)
    nyq = np.abs(x - math.pi) <= 1e-14 * math.pi
    if np.any(nyq):
        z = np.where(nyq, -1.0 + 0j, z)
    return z


def loop_analysis(plant: RollPlant, ctl: Controller, Ts: float, ms_target: float
                  ) -> dict[str, Any]:
    """Loop broken at the sensor, ``L = sum_i Cy_i Gd_i``: margins (the library's
    :func:`~gpcpid.analysis.margins.margins_from_function` on the exact response), ``Ms =
    max|1/(1+L)|``
    and ``Mt = max|L/(1+L)|`` (grid maximum refined by a parabola, checked on the exact
    response), closed-loop
    spectral radius on the full-order plant, and the plot data."""
    from gpcpid.analysis.closed_loop import spectral_radius
    from gpcpid.analysis.margins import margins_from_function

    pr = plant_response(plant, Ts)
    fb = ctl.feedback()
    idx = {"fin": 0, "thruster": 1}

    def L(w: np.ndarray) -> np.ndarray:
        z, G = pr.at(w)
        out = np.zeros(z.shape, dtype=complex)
        for ch, (num, den) in fb.items():
            out += np.polyval(num, z) / np.polyval(den, z) * G[idx[ch]]
        return out

    mg = margins_from_function(L, Ts, w_min=W_MIN, n=N_GRID)
    w = pr.grid
    Lg = L(w)

    def peak(f: Callable[[np.ndarray], np.ndarray]) -> tuple[float, float]:
        # grid maximum, refined by the vertex of the parabola through it and its neighbours
        # in log w (the grid is 0.4 % wide), checked on the exact response
        vals = f(Lg)
        k = int(np.argmax(vals))
        best, wbest = float(vals[k]), float(w[k])
        if 0 < k < w.size - 1:
            x = np.log(w[k - 1:k + 2])
            y = vals[k - 1:k + 2]
            den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
            a2 = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
            a1 = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0])
                  + x[0] ** 2 * (y[1] - y[2])) / den
            if a2 < 0:
                xv = float(np.clip(-a1 / (2 * a2), x[0], x[2]))
                v = float(f(L(np.array([math.exp(xv)])))[0])
                if v > best:
                    best, wbest = v, math.exp(xv)
        return best, wbest

    ms, w_ms = peak(lambda x: 1.0 / np.abs(1.0 + x))
    mt, _ = peak(lambda x: np.abs(x / (1.0 + x)))
    rho = float(spectral_radius(pr.closed_loop_poles(fb)))
    sl = slice(None, None, PLOT_STRIDE)
    Lp = Lg[sl]
    return {
        "margins": mg.to_dict(), "ms": ms, "w_ms": w_ms, "mt": mt,
        "ms_ok": bool(ms <= ms_target), "spectral_radius": rho, "stable": bool(rho < 1.0),
        "freq": {"w": _arr(w[sl]), "mag_db": _arr(20 * np.log10(np.maximum(np.abs(Lp),
                                                                            1e-300))),
                 "phase_deg": _arr(np.degrees(np.unwrap(np.angle(Lp)))),
                 "re": _arr(Lp.real), "im": _arr(Lp.imag)},
    }


# ------------------------------------------------------------------ simulation
def _arr(a: np.ndarray) -> str:
    """Little-endian float32, base64 (NaN and inf survive; see :func:`decode_array`)."""
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def decode_array(s: str) -> np.ndarray:
    """Inverse of the arrays in the API's answers (base64 of little-endian float32)."""
    return np.frombuffer(base64.b64decode(s), dtype="<f4").astype(float)


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = TRACE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """A trace reduced for plotting, every peak kept.

    Parameters
    ----------
    t, y : numpy.ndarray
        Sample times and values (NaN after a divergence is allowed).
    buckets : int
        Number of equal buckets of samples.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The samples at the min and the max of each bucket, in time order; ``(t, y)``
        unchanged when there are at most ``2 * buckets`` samples.
    """
    n = y.size
    if n <= 2 * buckets:
        return t, y
    k = -(-n // buckets)
    nb = -(-n // k)
    pad = np.full(nb * k, np.nan)
    pad[:n] = y
    Y = pad.reshape(nb, k)
    bad = ~np.isfinite(Y)
    lo = np.where(bad, np.inf, Y).argmin(axis=1)
    hi = np.where(bad, -np.inf, Y).argmax(axis=1)
    base = np.arange(nb) * k
    idx = np.stack([base + np.minimum(lo, hi), base + np.maximum(lo, hi)], axis=1).ravel()
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _disturbances(inp: Inputs):
    from gpcpid.sim.signals import Disturbances

    return Disturbances.paper() if inp.disturbance else Disturbances()


def _family(inp: Inputs) -> list[tuple[str, RollPlant]]:
    out = [("nominal", inp.plant)]
    if inp.uncertainty:
        u = UNCERTAINTY
        for f1 in (1 - u, 1 + u):
            for f2 in (1 - u, 1 + u):
                out.append((f"A1×{f1:g}, A2×{f2:g}",
                            inp.plant.replace(A1=inp.plant.A1 * f1, A2=inp.plant.A2 * f2)))
    return out


def simulate_controller(inp: Inputs, ctl: Controller) -> dict[str, Any]:
    """The scenario run with ``ctl`` on the nominal plant (and the ±30 % corners of A1, A2
    when asked): metrics of every run, decimated traces."""
    from gpcpid.sim.metrics import MetricOptions
    from gpcpid.sim.signals import Step
    from gpcpid.sim.simulate import simulate

    fam = _family(inp)
    with _at("scenario"):
        res = simulate([p for _, p in fam], [ctl.pids] * len(fam), duration=inp.duration,
                       reference=Step(inp.step), disturbances=_disturbances(inp),
                       noise_var=inp.noise_var, seed=inp.seed, limits=inp.limits,
                       metric_options=MetricOptions(),
                       reference_model=(False if ctl.reference_model is None
                                        else ctl.reference_model))
    t = res.t
    runs = []
    for i, (label, _) in enumerate(fam):
        tr: dict[str, Any] = {}
        for sig in ("roll", "u_fin", "u_thruster"):
            if i > 0 and sig != "roll":
                continue
            te, ye = envelope(t, res.signal(sig)[i])
            tr[sig] = {"t": _arr(te), "y": _arr(ye)}
        runs.append({"label": label, "metrics": res.metrics.run(i), "trace": tr})
    return {"runs": runs}


# ------------------------------------------------------------------ the update
def _pids_key(ctl: Controller) -> tuple[Any, ...]:
    return (*sorted(ctl.pids.items()), ("reference_model", ctl.reference_model))


def _scenario_key(inp: Inputs) -> tuple[Any, ...]:
    return (inp.plant, inp.step, inp.duration, inp.limits, inp.disturbance, inp.noise_var,
            inp.seed, inp.uncertainty)


_RESULTS_LOCK = threading.Lock()
_RESULTS: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()


def _memo(key: tuple[Any, ...], make: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Results of a controller on a scenario, kept for the last 64 (the baseline does not
    change while a GPC-PID slider moves, and moving back reuses the earlier answer)."""
    with _RESULTS_LOCK:
        hit = _RESULTS.get(key)
        if hit is not None:
            _RESULTS.move_to_end(key)
            return hit
    out = make()
    with _RESULTS_LOCK:
        _RESULTS[key] = out
        while len(_RESULTS) > 64:
            _RESULTS.popitem(last=False)
    return out


def _cached_loop(plant: RollPlant, pk: tuple[Any, ...], Ts: float, ms_target: float,
                 ctl: Controller) -> dict[str, Any]:
    return _memo(("loop", plant, pk, Ts, ms_target),
                 lambda: loop_analysis(plant, ctl, Ts, ms_target))


def _cached_sim(sk: tuple[Any, ...], pk: tuple[Any, ...], inp: Inputs, ctl: Controller
                ) -> dict[str, Any]:
    return _memo(("sim", sk, pk), lambda: simulate_controller(inp, ctl))


def _design_extras(d: AutopilotDesign, step: float) -> dict[str, Any]:
    """What the design reports beyond its gains, read from the design object when this
    library provides it: ``tuning`` (weights found, Ms, Mt, ki), ``allocation``, ``integral``
    and ``time_optimal_s``, the physical lower bound on the time of the page's step
    (``design.time_optimal(step)``)."""
    out: dict[str, Any] = {}
    for key in ("tuning", "allocation", "integral", "time_optimal_s"):
        v = getattr(d, key, None)
        if v is None or callable(v):
            continue
        if hasattr(v, "to_dict"):
            v = v.to_dict()
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            v = dataclasses.asdict(v)
        out[key] = v
    bound = getattr(d, "time_optimal", None)
    if callable(bound) and step != 0:
        try:
            r = bound(abs(step))
            out["time_optimal_s"] = float(getattr(r, "time_s", r))
        except (InputError, TypeError, ValueError):
            pass
    return out


def _controller_info(ctl: Controller) -> dict[str, Any]:
    return {"name": ctl.name, "info": ctl.info,
            "gains": {ch: p.gains.to_dict() for ch, p in ctl.pids.items()}}


def update(inp: Inputs, check: Callable[[], None] = lambda: None) -> dict[str, Any]:
    """Everything the page redraws for ``inp``.

    Parameters
    ----------
    inp : Inputs
    check : callable
        Called between the stages (design, baseline, each loop analysis, each simulation);
        raises :class:`SupersededError` to stop.

    Returns
    -------
    dict
        JSON-ready: ``controllers.gpc`` and ``controllers.baseline`` (when one is chosen), each
        with ``gains``, :func:`loop_analysis`'s keys and :func:`simulate_controller`'s
        ``runs``; ``design_extras`` (:func:`_design_extras`), the plant, limits, step and
        duration. Non-finite numbers are null; arrays are base64 float32
        (:func:`decode_array`).
    """
    from gpcpid.files.jsonio import jsonable

    gpc, d = gpc_controller(inp)
    check()
    bl = baseline_controller(inp)
    out: dict[str, Any] = {"Ts": inp.Ts, "ms_target": inp.ms_target,
                           "channels": list(inp.channels),
                           "plant": inp.plant.to_dict() | {"condition": inp.base},
                           "limits": {"fin": inp.plant.fin.limit,
                                      "thruster": inp.plant.thruster.limit,
                                      "on": inp.limits},
                           "step": inp.step, "duration": inp.duration,
                           "design_extras": _design_extras(d, inp.step), "controllers": {}}
    for key, ctl in (("gpc", gpc), ("baseline", bl)):
        if ctl is None:
            continue
        check()
        with _at("baseline.method" if key == "baseline" else "design"):
            la = _cached_loop(inp.plant, _pids_key(ctl), inp.Ts, inp.ms_target, ctl)
        check()
        sim = _cached_sim(_scenario_key(inp), _pids_key(ctl), inp, ctl)
        out["controllers"][key] = _controller_info(ctl) | la | sim
    return jsonable(out)


def design_report(inp: Inputs) -> dict[str, Any]:
    """The design's JSON.

    Parameters
    ----------
    inp : Inputs

    Returns
    -------
    dict
        :meth:`AutopilotDesign.to_dict` (the ``gpcpid design --json`` shape) with non-finite
        numbers as null (:func:`gpcpid.files.jsonio.jsonable`).
    """
    from gpcpid.files.jsonio import jsonable

    d = design_of(inp)
    with _at("design"):
        return jsonable(d.to_dict())


export_design = design_report


# ------------------------------------------------------------------ scenario TOML
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):
        import json

        return json.dumps(v)  # a TOML basic string (JSON escapes are TOML escapes)
    raise TypeError(type(v).__name__)


def _toml(doc: dict[str, Any], comments: list[str]) -> str:
    lines = [f"# {c}" for c in comments]
    top = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in top.items():
        lines.append(f"{k} = {_toml_value(v)}")

    def table(prefix: str, d: dict[str, Any]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        lines.append("")
        lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}", v)

    for k, v in doc.items():
        if isinstance(v, dict):
            table(k, v)
    return "\n".join(lines) + "\n"


def _design_section(kw: dict[str, Any], actuators: str) -> dict[str, Any] | None:
    """The ``[design]`` table that makes ``gpcpid simulate`` design the same controller, or
    None when the scenario schema has no key for one of the settings in use. The schema's
    design passes ``R_fin``/``R_thruster`` when given (which, for the library, means manual
    weights) and nothing else beyond its own keys, so ``weights = "manual"`` is expressed by
    the R values and ``weights = "auto"`` by their absence."""
    from gpcpid.scenarios.schema import DesignSpec

    schema_keys = set(DesignSpec.model_fields)
    params = _design_params()
    design: dict[str, Any] = {"actuators": actuators}
    has_r = "R_fin" in kw or "R_thruster" in kw
    for k, v in kw.items():
        if k in schema_keys:
            design[k] = v
            continue
        if k == "weights" and ((v == "manual") == has_r):
            continue
        par = params.get(k)
        if par is not None and par.default is not inspect.Parameter.empty and \
                par.default == v:
            continue
        return None
    return design


def _gains_section(pids: Mapping[str, DiscretePid]) -> dict[str, Any]:
    from gpcpid.scenarios.schema import GainsSpec

    keys = set(GainsSpec.model_fields)
    out: dict[str, Any] = {}
    for ch, pid in pids.items():
        g: dict[str, Any] = {"kp": pid.gains.kp, "ki": pid.gains.ki, "kd": pid.gains.kd,
                             "tf": pid.gains.tf, "post": pid.post}
        overflow = float(getattr(pid, "overflow", 0.0) or 0.0)
        if overflow:
            if "overflow" not in keys:
                raise FieldError("export", "export: this controller (a shared integral held "
                                 f"by the {ch}) has no scenario-gains form in this gpcpid; "
                                 "choose settings the scenario's [design] can express")
            g["overflow"] = overflow
        out[ch] = g
    return out


def export_scenario(inp: Inputs, which: str = "gpc") -> str:
    """A scenario TOML that ``gpcpid simulate`` accepts, running the page's nominal case.

    A GPC-PID is written as its ``[design]`` settings when the scenario schema can express
    every design setting in use (so ``gpcpid simulate`` designs the same controller), otherwise
    as its gains (``[controller.gains.*]``); a Ziegler–Nichols baseline as its gains. The text
    is validated with the scenario schema before it is returned.

    Parameters
    ----------
    inp : Inputs
    which : {"gpc", "baseline"}

    Returns
    -------
    str
        The TOML text.

    Raises
    ------
    FieldError
        ``which`` unknown, no baseline chosen, or a controller the schema cannot express.
    """
    import sys

    from gpcpid.scenarios.schema import parse_scenario

    if which not in ("gpc", "baseline"):
        raise FieldError("which", str(InputError("which", "must be 'gpc' or 'baseline'", which)))
    p = inp.plant
    plant: dict[str, Any] = {"condition": inp.base}
    if inp.plant_mode != "preset":
        plant.update(A1=p.A1, A2=p.A2, KA3=p.KA3)
    plant["fin"] = {"limit": p.fin.limit, "delay": p.fin.delay}
    plant["thruster"] = {"limit": p.thruster.limit, "delay": p.thruster.delay}
    doc: dict[str, Any] = {}
    comments = ["scenario written by gpcpid serve; run it with: gpcpid simulate FILE --out DIR"]
    kw = dict(inp.design_kw)
    # "design": no key, so that gpcpid simulate takes the design's own (explicit gains:
    # back-calculation), as the page does
    ctl: dict[str, Any] = dict(_anti_windup_kw(inp.anti_windup))
    where = "custom plant" if inp.plant_mode != "preset" else f"{inp.base} altitude"
    pids: Mapping[str, DiscretePid] | None
    if which == "gpc":
        doc["name"] = f"GPC-PID, {where}"
        design = _design_section(kw, inp.actuators)
        pids = None
        if design is None:
            gpc, _ = gpc_controller(inp)
            pids = gpc.pids
            design = {"actuators": inp.actuators, "Ts": kw["Ts"]}
            comments.append("gains of the GPC-PID designed by gpcpid serve with "
                            + ", ".join(f"{k}={v!r}" for k, v in kw.items()))
    else:
        bl = baseline_controller(inp)
        if bl is None:
            raise FieldError("baseline.method", "baseline: none is selected")
        doc["name"] = f"{bl.name}, {where}"
        comments.append(f"baseline: {BASELINES[inp.baseline]} (gpcpid serve)")
        pids = bl.pids
        bkw = bl.info.get("design_kw")
        design = _design_section(dict(bkw), inp.actuators) if bkw else None
        if design is not None:
            pids = None
        else:
            design = {"actuators": {frozenset(("fin", "thruster")): "both",
                                    frozenset(("fin",)): "fin",
                                    frozenset(("thruster",)): "thruster"}[frozenset(pids)],
                      "Ts": kw["Ts"]}
    if pids is not None:
        first = next(iter(pids.values()))
        ctl["derivative_on"] = first.derivative_on
        ctl["gains"] = _gains_section(pids)
    doc["plant"] = plant
    doc["design"] = design
    doc["controller"] = ctl
    doc["simulation"] = {"duration": inp.duration, "reference": f"step:{inp.step!r}",
                         "limits": inp.limits, "noise_var": inp.noise_var, "seed": inp.seed}
    doc["disturbance"] = {"paper": inp.disturbance}
    if inp.uncertainty:
        comments.append("nominal plant only: the page's ±30 % A1/A2 runs are not part of it")
    text = _toml(doc, comments)
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    with _at("export"):
        parse_scenario(tomllib.loads(text))
    return text
