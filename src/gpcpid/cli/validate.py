"""Up-front checks of each command's whole input (flags, files, sizes, what they imply),
run before any work and before the first byte is written (``docs/reliability.md``).

The functions raise :class:`~gpcpid.errors.InputError` naming the command-line flag. They are
called by the command modules of :mod:`gpcpid.cli`; :func:`flag_names` renames the fields of
errors raised deeper in the library to the flags the user typed.
"""

from __future__ import annotations

import contextlib
import functools
import math
import re
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import click
import numpy as np

from gpcpid.defaults import (
    DEFAULT_TS,
    MAX_CONTROL_HORIZON,
    MAX_FULL_ORDER_STATES,
    MAX_PREDICTION_HORIZON,
)
from gpcpid.errors import (
    InputError,
    check_finite,
    check_int_range,
    check_nonneg,
    check_positive,
)
from gpcpid.files.outputs import check_out
from gpcpid.resources import (
    MAX_GRID_POINTS,
    MAX_RUN_SAMPLES,
    MAX_TRACE_SAMPLES,
    TRACE_CSV_BYTES_PER_SAMPLE,
    check_design_size,
    check_free_space,
    check_full_order_size,
    check_samples,
    check_siso_size,
    samples,
)

# (the library modules that compile numba code or load pydantic are imported inside the
# checks that need them, so that gpcpid --help stays fast)

__all__ = [
    "DESIGN_CONTROLLERS",
    "DESIGN_FLAGS",
    "GPC_PID_FLAGS",
    "TUNE_FLAGS",
    "TUNE_METHOD_FLAGS",
    "VEHICLE_FLAGS",
    "check_actuators",
    "check_campaign",
    "check_campaign_flags",
    "check_cluster",
    "check_controller",
    "check_controller_design",
    "check_design",
    "check_design_flags",
    "check_design_plant",
    "check_horizons",
    "check_reference",
    "check_reproduce",
    "check_simulate",
    "check_sweep",
    "check_tune",
    "check_vehicle_ts",
    "check_workers",
    "flag_errors",
    "flag_names",
    "plant_condition",
    "read_vehicle",
    "resolve_vehicle",
    "unread_flags_line",
    "usage_line",
    "vehicle_plant",
]

F = TypeVar("F", bound=Callable[..., Any])

#: library field -> flag, for errors raised while designing / tuning
DESIGN_FLAGS = {"Ts": "--ts", "p": "--p", "m": "--m", "R": "--r", "R_fin": "--r-fin",
                "R_thruster": "--r-thruster", "condition": "--condition",
                "actuators": "--actuators", "reduction": "--reduction",
                "numerator": "--numerator", "duration": "--duration", "KA3": "--ka3",
                "step": "--step", "workers": "--workers", "out": "--out",
                "reference": "--reference", "noise": "--noise", "noise_var": "--noise",
                "uncertainty": "--uncertainty", "seed": "--seed", "runs": "--runs",
                "chunk_size": "--chunk-size", "only": "--only", "zn_mode": "--zn-mode",
                "anti_windup": "--anti-windup", "energy": "--energy", "weights": "--weights",
                "ms": "--ms", "allocation": "--allocation", "integral": "--integral",
                "q_integral": "--q-integral", "kappa": "--kappa", "q_scale": "--q-scale",
                "reference_authority": "--reference-model", "Q": "--q-integral",
                "A1": "--a1", "A2": "--a2", "qbar": "--qbar", "speed": "--speed",
                "sensor_noise": "--sensor-noise", "noise_cap": "--noise-cap",
                "margins": "--margins", "overshoot": "--overshoot", "filter_tf": "--filter-tf",
                "reserve": "--spec-reserve"}
TUNE_FLAGS = {**DESIGN_FLAGS, "tf": "--tf", "delay": "--delay", "method": "--method",
              "kind": "--kind", "tau_c": "--tau-c", "u_limit": "--u-limit"}
#: flags that only one tuning method reads (a flag given for another method is refused)
TUNE_METHOD_FLAGS = {"gpc": {"p", "m", "r"}, "zn": {"kind"}, "simc": {"tau_c"},
                     "amigo": {"kind"}, "migo": set()}
_TUNE_FLAG_SPELLING = {"p": "--p", "m": "--m", "r": "--r", "kind": "--kind",
                       "tau_c": "--tau-c"}
#: the controllers ``gpcpid design`` / ``simulate --controller`` build (docs/controllers.md)
DESIGN_CONTROLLERS = ("gpc-pid", "incremental", "full-gpc", "mpc")


@contextlib.contextmanager
def flag_names(mapping: Mapping[str, str]) -> Iterator[None]:
    """Re-raise an :class:`InputError` whose field is a key of ``mapping`` with the flag name
    (``InputError("Ts", ...)`` -> ``InputError("--ts", ...)``)."""
    try:
        yield
    except InputError as err:
        new = mapping.get(err.field)
        if new is None:
            raise
        raise InputError(new, err.allowed, err.got) from None


def flag_errors(mapping: Mapping[str, str]) -> Callable[[F], F]:
    """Decorator form of :func:`flag_names` (for a click command function)."""

    def deco(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            with flag_names(mapping):
                return fn(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return deco


def usage_line(err: Any) -> str:
    """A click usage error as ``<flag>: <what is allowed>`` (one line)."""
    msg = " ".join(str(err.format_message()).split())
    param = getattr(err, "param", None)
    flag = None
    if param is not None:
        opts = getattr(param, "opts", None) or []
        flag = max(opts, key=len) if opts else getattr(param, "human_readable_name", None)
    if isinstance(err, click.MissingParameter) and flag:
        return f"{flag}: is required"
    if isinstance(err, click.BadParameter) and flag:
        detail = _shorten(" ".join(str(err.message).split()))
        return f"{flag}: {detail}"
    if isinstance(err, click.NoSuchOption):
        return f"usage: no such option {err.option_name} (see gpcpid COMMAND --help)"
    return f"usage: {msg}"


def _shorten(text: str, keep: int = 40) -> str:
    """A message quoting a huge value (a 5000-digit integer) as a readable line: each word
    longer than ``2 * keep`` characters is cut to its first ``keep`` and its length."""
    return " ".join(w if len(w) <= 2 * keep else f"{w[:keep]}...({len(w)} characters)"
                    for w in text.split(" "))


def plant_condition(condition: str) -> Any:
    """The :class:`~gpcpid.plant.roll.RollPlant` of ``--condition``."""
    from gpcpid.plant import condition as make_condition

    try:
        return make_condition(condition)
    except InputError as err:
        raise InputError("--condition", err.allowed, err.got) from None


def check_actuators(actuators: str) -> None:
    """``--actuators``: one of the actuator sets."""
    from gpcpid.plant import ACTUATOR_SETS

    if actuators not in ACTUATOR_SETS:
        raise InputError("--actuators", f"must be one of {list(ACTUATOR_SETS)}", actuators)


def check_controller(kind: str | None) -> str:
    """``--controller`` of ``design`` / ``simulate`` (``None``: ``gpc-pid``)."""
    k = "gpc-pid" if kind is None else kind
    if k not in DESIGN_CONTROLLERS:
        raise InputError("--controller", f"must be one of {list(DESIGN_CONTROLLERS)}", kind)
    return k


def check_design(condition: str, actuators: str, ts: float, r_fin: Any = None,
                 r_thruster: Any = None) -> None:
    """``gpcpid design``: move weights given are finite and > 0; the closed-loop order /
    delay-buffer bound (``--ts``)."""
    for flag, r in (("--r-fin", r_fin), ("--r-thruster", r_thruster)):
        if r is not None:
            check_positive(flag, r)
    check_design_size(plant_condition(condition), actuators, ts, "--ts")


def check_design_plant(plant: Any, actuators: str, ts: float, r_fin: Any = None,
                       r_thruster: Any = None) -> None:
    """:func:`check_design` for a given plant (``--vehicle``) instead of ``--condition``."""
    for flag, r in (("--r-fin", r_fin), ("--r-thruster", r_thruster)):
        if r is not None:
            check_positive(flag, r)
    check_design_size(plant, actuators, ts, "--ts")


#: ``gpcpid design`` flags that only the GPC-PID reads (another --controller designs with its
#: own settings, docs/controllers.md): checked like the GPC-PID's, then reported as unread
GPC_PID_FLAGS = {"p": "--p", "m": "--m", "r_fin": "--r-fin", "r_thruster": "--r-thruster",
                 "reduction": "--reduction", "numerator": "--numerator", "weights": "--weights",
                 "ms": "--ms", "allocation": "--allocation", "integral": "--integral",
                 "q_integral": "--q-integral", "kappa": "--kappa", "q_scale": "--q-scale",
                 "reference_model": "--reference-model"}


def check_horizons(p: Any, m: Any) -> None:
    """``--p`` / ``--m`` (``None``: the default) within the design's size bounds
    (:data:`gpcpid.defaults.MAX_PREDICTION_HORIZON`, :data:`~gpcpid.defaults.MAX_CONTROL_HORIZON`)
    and ``m <= p``."""
    if p is not None:
        check_int_range("--p", p, 1, MAX_PREDICTION_HORIZON)
    if m is not None:
        check_int_range("--m", m, 1, MAX_CONTROL_HORIZON)
    if p is not None and m is not None and m > p:
        raise InputError("--m", f"control horizon must be <= prediction horizon p={p}", m)


def check_design_flags(opts: Mapping[str, Any]) -> None:
    """Every value of ``gpcpid design``'s GPC-PID flags (:data:`GPC_PID_FLAGS`), whichever
    ``--controller`` runs: horizons, move weights > 0, ``--ms`` > 1, the manual weights and
    the choices."""
    from gpcpid.control.reference_model import parse_reference_authority
    from gpcpid.gpc.law import NUMERATOR_MODES
    from gpcpid.gpc.spec import ALLOCATIONS, INTEGRAL_MODES, WEIGHT_MODES
    from gpcpid.lti.reduction import REDUCTION_METHODS

    check_horizons(opts.get("p"), opts.get("m"))
    for name in ("r_fin", "r_thruster", "kappa"):
        if opts.get(name) is not None:
            check_positive(GPC_PID_FLAGS[name], opts[name])
    if opts.get("q_integral") is not None:
        check_nonneg("--q-integral", opts["q_integral"])
    ms = opts.get("ms")
    if ms is not None and not (isinstance(ms, (int, float)) and math.isfinite(ms) and ms > 1):
        raise InputError("--ms", "must be a finite number > 1 (maximum sensitivity target)", ms)
    for name, choices in (("reduction", REDUCTION_METHODS), ("numerator", NUMERATOR_MODES),
                          ("weights", WEIGHT_MODES), ("allocation", ALLOCATIONS),
                          ("integral", INTEGRAL_MODES),
                          ("q_scale", ("normalized", "absolute"))):
        v = opts.get(name)
        if v is not None and v not in choices:
            raise InputError(GPC_PID_FLAGS[name], f"must be one of {list(choices)}", v)
    if opts.get("reference_model") is not None:
        parse_reference_authority(opts["reference_model"], "--reference-model",
                                  "must be auto, none or a number in (0, 1]")


def check_controller_design(kind: str, plant: Any, actuators: str, ts: Any) -> None:
    """The size bound of ``--controller KIND`` at sample time ``ts`` (``--ts``), before any
    computation: the closed-loop order of every controller, and the full-order model of
    ``full-gpc`` / ``mpc`` (:data:`gpcpid.defaults.MAX_FULL_ORDER_STATES`)."""
    check_design_size(plant, actuators, ts, "--ts")
    if kind in ("full-gpc", "mpc"):
        check_full_order_size(plant, actuators, ts, "--ts", MAX_FULL_ORDER_STATES)


def unread_flags_line(kind: str, given: Mapping[str, Any]) -> str | None:
    """The one warning line for GPC-PID flags given on the command line that ``--controller
    KIND`` does not read (``None`` when there are none)."""
    names = [flag for name, flag in GPC_PID_FLAGS.items() if given.get(name) is not None]
    if not names:
        return None
    return (f"gpcpid: warning: {', '.join(names)}: not read by --controller {kind} (it designs "
            "with its own settings, docs/controllers.md)")


def check_cluster(workers: Any, scheduler: Any) -> None:
    """``gpcpid campaign``: ``--workers`` / ``--scheduler`` (before the design is computed)."""
    if workers is not None:
        check_int_range("--workers", workers, 1, 1024)
    if scheduler is not None:
        if workers is not None:
            raise InputError("--workers", "give --workers or --scheduler, not both")
        if not isinstance(scheduler, str) or not re.match(r"^(tcp|tls|inproc|ws|wss)://\S+$",
                                                          scheduler):
            raise InputError("--scheduler", "must be an address like tcp://HOST:PORT",
                             scheduler)


def check_tune(ctx: Any, tf_expr: str, method: str, delay: float, ts: float) -> None:
    """``gpcpid tune``: a plant with at least one pole, the size bound (``--ts``), and no flag
    of another method given explicitly."""
    from gpcpid.lti.expr import parse_tf

    if not isinstance(ts, float) or not math.isfinite(ts) or ts <= 0:
        raise InputError("--ts", "must be a finite number > 0", ts)
    if not math.isfinite(delay) or delay < 0:
        raise InputError("--delay", "must be a finite number >= 0", delay)
    _num, den = parse_tf(tf_expr, field="--tf")
    if len(den) < 2:
        raise InputError("--tf", "must have at least one pole (a static gain has no dynamics "
                         "to tune)", tf_expr)
    check_siso_size(len(den) - 1, delay, ts, "--ts")
    own = TUNE_METHOD_FLAGS.get(method)
    if own is None or ctx is None:
        return  # a method this table does not know checks its own flags
    for name, flag in _TUNE_FLAG_SPELLING.items():
        if name in own:
            continue
        src = ctx.get_parameter_source(name)
        if src is not None and src.name in ("COMMANDLINE", "ENVIRONMENT"):
            users = [m for m, fl in TUNE_METHOD_FLAGS.items() if name in fl]
            raise InputError(flag, f"applies to --method {' or '.join(users)} only, not "
                             f"{method}")


def check_simulate(sc: Any, out: str, given: Mapping[str, Any]) -> None:
    """``gpcpid simulate``: output rule, design size, samples, trace size and free disk."""
    from gpcpid.scenarios.schema import design_plant, perturbed_plant

    check_out(out, "simulate")
    dp = design_plant(sc)
    field_ts = "design.Ts"
    check_design_size(dp, sc.design.actuators, sc.design.Ts, field_ts)
    check_design_size(perturbed_plant(sc, dp), sc.design.actuators, sc.design.Ts, field_ts)
    dfield = "--duration" if given.get("simulation.duration") is not None \
        else "simulation.duration"
    n = check_samples(sc.simulation.duration, sc.design.Ts, MAX_TRACE_SAMPLES, dfield)
    min_on = getattr(sc.thruster, "min_on", None)
    if sc.thruster.model == "pwpf" and min_on is not None and min_on > sc.simulation.duration:
        raise InputError("thruster.min_on", f"valve minimum on-time must be <= the run's "
                         f"duration ({sc.simulation.duration:g} s)", min_on)
    rfield = "--reference" if given.get("simulation.reference") is not None \
        else "simulation.reference"
    check_reference(sc.simulation.reference, sc.simulation.duration, sc.design.Ts, rfield,
                    dfield)
    check_free_space(Path(out).absolute().parent, n * TRACE_CSV_BYTES_PER_SAMPLE + (4 << 20),
                     "--out")


def check_reference(reference: Any, duration: float, Ts: float, field: str,
                    duration_field: str = "--duration") -> Any:
    """Parse the reference and sample it on the run's time grid: every sample must be finite
    (``ramp:1e308`` overflows; a non-finite reference is an input error, not a diverged
    run). The duration is checked first (at most :data:`MAX_RUN_SAMPLES` samples)."""
    from gpcpid.sim.signals import parse_reference

    check_samples(duration, Ts, MAX_RUN_SAMPLES, duration_field)
    try:
        ref = parse_reference(reference)
    except InputError as err:
        if err.field.startswith("reference"):
            raise InputError(field, err.allowed, err.got) from None
        raise
    t = np.arange(samples(duration, Ts)) * Ts
    with np.errstate(all="ignore"):
        v = np.asarray(ref.sample(t), dtype=float)
    bad = ~np.isfinite(v)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(field, f"every sample must be a finite number (t = {t[k]:g} s gives "
                         f"{v[k]})", getattr(ref, "spec", reference))
    return ref


def check_campaign_flags(runs: int, chunk_size: int, seed: int, actuators: str,
                         uncertainty: float, noise: float, duration: float, reference: str,
                         out: str, workers: Any, scheduler: Any) -> Any:
    """``gpcpid campaign``: the flags, the output rule, the reference on the run's time grid
    and the cluster, before the design is computed; returns the parsed reference."""
    from gpcpid.campaign.run import MAX_RUNS
    from gpcpid.sim.signals import parse_reference

    check_int_range("--runs", runs, 1, MAX_RUNS)
    check_int_range("--chunk-size", chunk_size, 1, MAX_RUNS)
    check_int_range("--seed", seed, 0, 2**64 - 1)
    check_actuators(actuators)
    if not 0.0 <= uncertainty < 1.0:
        raise InputError("--uncertainty", "must be a relative dispersion in [0, 1)",
                         uncertainty)
    if not noise >= 0.0 or noise == float("inf"):
        raise InputError("--noise", "variance must be a finite number >= 0", noise)
    if not 0.0 < duration < float("inf"):
        raise InputError("--duration", "must be a finite number > 0", duration)
    try:
        ref = parse_reference(reference)
    except InputError as err:
        raise InputError("--reference", err.allowed, err.got) from None
    check_out(out, "campaign")
    check_reference(ref, duration, DEFAULT_TS, "--reference")  # before the design (seconds)
    check_cluster(workers, scheduler)
    return ref


def check_campaign(spec: Any, out: str) -> None:
    """``gpcpid campaign``: output rule, samples per run, free disk (about 400 bytes per run),
    then one run of the campaign in this process (whatever a worker would refuse is refused
    here, before the directory is created)."""
    from gpcpid.campaign.run import run_chunk_columns

    check_out(out, "campaign")
    Ts = next(iter(spec.controllers.values())).Ts
    check_samples(spec.duration, Ts, MAX_RUN_SAMPLES, "--duration")
    check_free_space(Path(out).absolute().parent, spec.runs * 400 + (1 << 20), "--out")
    with flag_names({"duration": "--duration", "reference": "--reference",
                     "noise_var": "--noise", "noise": "--noise", "seed": "--seed"}):
        run_chunk_columns(spec, 0, 1)


def check_sweep(out: str, ts: float, p: int | None, m: int | None, r_fin: float | None,
                r_thruster: float | None,
                ka3: float, duration: float, npoints: int) -> None:
    """``gpcpid sweep``: output rule, design settings (refused once, not recorded as an error
    at every grid point), size bounds."""
    from gpcpid.plant.roll import RollPlant

    check_out(out, "sweep")
    check_positive("--ts", ts)
    check_horizons(p, m)  # (None: the design's default)
    for flag, r in (("--r-fin", r_fin), ("--r-thruster", r_thruster)):
        if r is not None:
            check_positive(flag, r)
    k = check_finite("--ka3", ka3)
    if k <= 0:
        raise InputError("--ka3", "must be a finite number > 0", ka3)
    check_design_size(RollPlant(A1=1.0, A2=1.0, KA3=k), "both", ts, "--ts")
    check_samples(duration, ts, 1_000_000, "--duration")
    if npoints > MAX_GRID_POINTS:
        raise InputError("grid", f"at most {MAX_GRID_POINTS} points", npoints)
    check_free_space(Path(out).absolute().parent, npoints * 4096 + (4 << 20), "--out")


def check_workers(workers: Any) -> int:
    """``gpcpid sweep --workers``: processes in [1, 256] (both sweeps)."""
    return check_int_range("--workers", workers, 1, 256)


def check_reproduce(out: str, duration: float | None) -> None:
    """``gpcpid reproduce``: output rule and the samples bound of ``--duration``."""
    check_out(out, "reproduce")
    if duration is not None:
        check_samples(duration, DEFAULT_TS, MAX_RUN_SAMPLES, "--duration")
    check_free_space(Path(out).absolute().parent, 64 << 20, "--out")


#: the vehicle flags (:func:`gpcpid.cli.options.vehicle_options`): option name -> flag
VEHICLE_FLAGS = {"vehicle": "--vehicle", "point": "--point", "qbar": "--qbar",
                 "speed": "--speed", "altitude": "--altitude"}


def read_vehicle(path: str) -> Any:
    """The :class:`~gpcpid.plant.vehicle.Vehicle` of ``--vehicle FILE``; an error in the file
    names its dotted TOML path (``vehicle.fin.delay``), one about the file itself
    ``--vehicle``."""
    from gpcpid.plant.vehicle_file import load_vehicle  # pydantic: loaded where it is used

    try:
        return load_vehicle(path)
    except InputError as err:
        if err.field == "vehicle_file":
            raise InputError("--vehicle", err.allowed, err.got) from None
        raise


def vehicle_plant(veh: Any, path: str, point: str | None, qbar: float | None,
                  speed: float | None, altitude: float | None) -> tuple[Any, dict[str, Any]]:
    """The plant of ``--vehicle`` at ``--point NAME`` or ``--qbar PA --speed MS
    [--altitude M]`` (a vehicle with one point: that point by default), and its record
    (``file``, ``point``, ``qbar``, ``speed``, ``altitude``) for the outputs."""
    from gpcpid.plant import CONDITIONS, preset_name
    from gpcpid.plant.vehicle_file import check_point_qbar  # pydantic: as above

    flat = qbar is not None or speed is not None or altitude is not None
    if point is not None and flat:
        raise InputError("--point", "give --point NAME or --qbar/--speed/--altitude, not both")
    if not flat:
        if point is None:
            if len(veh.points) != 1:
                raise InputError("--point", f"is required with --vehicle: one of "
                                 f"{list(veh.point_names)} (or give --qbar and --speed)")
            point = veh.point_names[0]
        with flag_names({"point": "--point"}):
            pt = veh.point(point)
        plant = veh.plant_at(point)
        if plant.name in CONDITIONS:  # a paper-named point with another plant: "custom"
            plant = plant.replace(name=preset_name(plant))
        return plant, {"file": path, "point": point, "qbar": pt.qbar, "speed": pt.speed,
                       "altitude": pt.altitude}
    for flag, v in (("--qbar", qbar), ("--speed", speed)):
        if v is None:
            raise InputError(flag, "is required with --vehicle unless --point is given")
    with flag_names({"qbar": "--qbar", "speed": "--speed", "altitude": "--altitude"}):
        if altitude is not None:
            check_point_qbar(qbar, speed, altitude, "--qbar", "--altitude")
        plant = veh.plant(qbar, speed, altitude, name="custom")
    return plant, {"file": path, "point": None, "qbar": float(qbar), "speed": float(speed),
                   "altitude": None if altitude is None else float(altitude)}


def check_vehicle_ts(veh: Any, ts: Any, ts_given: bool) -> float:
    """The sample time with ``--vehicle``: the vehicle's ``Ts``; an explicit ``--ts``
    different from it is refused (a sample-time mismatch)."""
    if ts_given and ts is not None and ts != veh.Ts:
        raise InputError("--ts", f"the vehicle file sets Ts = {veh.Ts:g}; drop --ts or edit "
                         "the file", ts)
    return float(veh.Ts)


def resolve_vehicle(opts: Mapping[str, Any], given: Any, *, noise_key: str | None =
                    "sensor_noise") -> tuple[dict[str, Any], Any, dict[str, Any] | None]:
    """``opts`` (a command's options by name) with ``--vehicle`` resolved: ``plant`` (the
    vehicle's plant at the point), ``condition`` (the plant's name), ``ts`` (the vehicle's
    Ts) and ``noise_key`` (the vehicle's sensor noise unless given) set. ``given``: the
    option names given on the command line. Returns ``(opts, vehicle, record)``; without
    ``--vehicle`` ``(opts, None, None)`` (a point flag without ``--vehicle`` is refused)."""
    out = dict(opts)
    path = out.pop("vehicle", None)
    point, qbar, speed, alt = (out.pop(k, None) for k in ("point", "qbar", "speed",
                                                           "altitude"))
    if path is None:
        for name, v in (("point", point), ("qbar", qbar), ("speed", speed),
                        ("altitude", alt)):
            if v is not None:
                raise InputError(VEHICLE_FLAGS[name], "needs --vehicle FILE")
        return out, None, None
    if "condition" in given:
        raise InputError("--vehicle", "give --vehicle FILE or --condition, not both")
    veh = read_vehicle(path)
    plant, rec = vehicle_plant(veh, path, point, qbar, speed, alt)
    out["plant"] = plant
    out["condition"] = plant.name
    if "ts" in out or "ts" in given:
        out["ts"] = check_vehicle_ts(veh, out.get("ts"), "ts" in given)
    if noise_key is not None and out.get(noise_key) is None:
        out[noise_key] = veh.sensor_noise
    return out, veh, rec
