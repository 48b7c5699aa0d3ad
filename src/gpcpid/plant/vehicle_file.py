"""The vehicle file (TOML): :func:`load_vehicle` reads and validates it into a
:class:`~gpcpid.plant.vehicle.Vehicle` (docs/vehicle.md describes every field).

.. code-block:: toml

    [vehicle]
    name = "paper"
    S = 0.0625              # reference area [m^2]
    d = 0.25                # reference length [m]
    Ixx = 8.0               # roll inertia [kg m^2]
    Cl_delta_a = 0.08       # [1/rad]; a number or a table
    arm = 0.35              # thruster moment arm [m]
    force_gain = 8.0        # thruster force per unit valve command [N]
    sensor_noise = 0.09     # [deg^2 per sample]
    Ts = 0.01               # sample time [s]
    [vehicle.Cl_p]          # [1/rad] w.r.t. p d / (2 V); a number or a table
    axis = "altitude"       # altitude [m] or mach
    x = [11000.0, 27630.0, 45450.0]
    y = [-26.976, -44.608000000000004, -1198.4]
    [vehicle.fin]           # w [rad/s], eta, delay [s], limit [deg], rate_limit [deg/s]
    w = 60.0
    eta = 0.6
    delay = 0.01
    limit = 10.0
    [vehicle.thruster]
    w = 70.0
    eta = 0.75
    delay = 0.01
    limit = 3.0
    [vehicle.sensor]        # k, wn [rad/s], xi
    k = 1.0
    wn = 628.3185307179587
    xi = 0.7
    [points.high]           # qbar [Pa], speed [m/s], altitude [m] (optional)
    qbar = 128.0
    speed = 374.5
    altitude = 45450.0

Every error is one :class:`~gpcpid.errors.InputError` whose field is the dotted TOML path
(``vehicle.fin.delay``, ``points.high.qbar``) or ``vehicle_file`` for the file itself.
"""

from __future__ import annotations

import itertools
import re
import sys
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from gpcpid.errors import InputError
from gpcpid.files.tomlfile import read_toml
from gpcpid.plant import atmosphere
from gpcpid.plant.roll import Actuator, Sensor
from gpcpid.plant.vehicle import FlightPoint, Table, Vehicle
from gpcpid.resources import MAX_NAME_CHARS, check_nesting

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

__all__ = ["QBAR_TOLERANCE", "VehicleFile", "check_point_qbar", "load_vehicle", "parse_vehicle"]

QBAR_TOLERANCE = 0.05
"""Largest relative difference between a point's ``qbar`` and ``0.5 rho(altitude) V^2``."""

_POINT_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}$")
# strict: a boolean is not a number, "0.5" is not a number (an integer is a valid float)
_CFG = ConfigDict(extra="forbid", frozen=True, strict=True)


def _num(desc: str, **kw: Any) -> Any:
    return Field(..., description=desc, allow_inf_nan=False, **kw)


class _Base(BaseModel):
    model_config = _CFG


class TableSpec(_Base):
    """A derivative table: linear interpolation in ``x``, the end values held outside."""

    axis: Literal["mach", "altitude"] = Field(
        ..., description="what the table is indexed by: mach [-] or altitude [m]")
    x: list[float] = Field(..., min_length=1, max_length=10_000,
                           description="nodes, strictly increasing [-] or [m]")
    y: list[float] = Field(..., min_length=1, max_length=10_000,
                           description="the derivative at the nodes [1/rad]")


class ActuatorSpec(_Base):
    w: float = _num("natural frequency [rad/s]", gt=0)
    eta: float = _num("damping ratio [-]", gt=0)
    delay: float = _num("transport delay [s]", ge=0)
    limit: float = _num("position limit [deg]", gt=0)
    rate_limit: float | None = Field(None, gt=0, allow_inf_nan=False,
                                     description="command rate limit of the PID [deg/s] "
                                                 "(default: none)")


class SensorSpec(_Base):
    k: float = _num("gain [-], non-zero")
    wn: float = _num("natural frequency [rad/s]", gt=0)
    xi: float = _num("damping ratio [-]", gt=0)


class VehicleSpec(_Base):
    name: str | None = Field(None, min_length=1, max_length=MAX_NAME_CHARS,
                             description="the vehicle's name (default: the file's stem)")
    S: float = _num("reference area [m^2]", gt=0)
    d: float = _num("reference length [m]", gt=0)
    Ixx: float = _num("roll inertia [kg m^2]", gt=0)
    Cl_delta_a: float | TableSpec = Field(
        ..., description="fin roll-moment derivative [1/rad]: a number or a table "
                         "{axis, x, y}")
    Cl_p: float | TableSpec = Field(
        ..., description="roll damping derivative [1/rad] w.r.t. p d/(2V): a number or a "
                         "table {axis, x, y}")
    arm: float = _num("thruster moment arm [m]", gt=0)
    force_gain: float = _num("thruster force per unit valve command [N]")
    sensor_noise: float = _num("sensor noise variance [deg^2 per sample]", ge=0)
    Ts: float = _num("sample time [s]", gt=0)
    fin: ActuatorSpec = Field(..., description="the fin servo")
    thruster: ActuatorSpec = Field(..., description="the thruster valve")
    sensor: SensorSpec = Field(..., description="the roll sensor")


class PointSpec(_Base):
    qbar: float = _num("dynamic pressure [Pa]", ge=0)
    speed: float = _num("airspeed [m/s]", gt=0)
    altitude: float | None = Field(None, allow_inf_nan=False,
                                   description="altitude [m] (default: from the density "
                                               "2 qbar / V^2)")


class VehicleFile(_Base):
    """The whole file: ``[vehicle]`` and at least one ``[points.NAME]``."""

    vehicle: VehicleSpec = Field(..., description="the [vehicle] table")
    points: dict[str, PointSpec] = Field(..., min_length=1, max_length=1000,
                                         description="the flight points [points.NAME]")


_UNION_TAGS = {"float", "int", "TableSpec"}


def _describe(loc: tuple[str, ...]) -> str | None:
    """The description (with its unit) of the field at ``loc``, walking the models."""
    model: Any = VehicleFile
    desc = None
    for i, part in enumerate(loc):
        if model != "point" and (model is None or not hasattr(model, "model_fields")):
            return desc
        if model is VehicleFile and part == "points" and i + 1 < len(loc):
            desc = "a flight point [points.NAME]"
            model = "point"
            continue
        if model == "point":  # the point's name, then its fields
            model = PointSpec
            continue
        f = model.model_fields.get(part)
        if f is None:
            return desc
        desc = f.description
        ann = f.annotation
        model = next((a for a in getattr(ann, "__args__", (ann,))
                      if isinstance(a, type) and issubclass(a, BaseModel)), None)
    return desc


def _loc(err: dict[str, Any]) -> tuple[str, ...]:
    loc = [str(x) for x in err.get("loc", ()) if str(x) not in _UNION_TAGS]
    # points.NAME: a dict key, then the point's field
    return tuple(loc)


def _message(err: dict[str, Any], loc: tuple[str, ...]) -> str:
    typ = err.get("type", "")
    ctx = err.get("ctx") or {}
    desc = _describe(loc)
    if typ == "extra_forbidden":
        return "unknown field (see docs/vehicle.md for the format)"
    if typ == "missing":
        return f"is required: {desc}" if desc else "is required"
    what = {"greater_than": f"must be > {ctx.get('gt')}",
            "greater_than_equal": f"must be >= {ctx.get('ge')}",
            "finite_number": "must be a finite number",
            "float_type": "must be a number", "int_type": "must be an integer",
            "string_type": "must be a string", "model_type": "must be a table",
            "dict_type": "must be a table", "list_type": "must be an array",
            "too_short": "must not be empty", "too_long": "has too many entries",
            "string_too_short": "must not be empty",
            "string_too_long": f"must have at most {ctx.get('max_length')} characters"}.get(typ)
    if typ in ("float_type", "float_parsing") and isinstance(err.get("input"), int) \
            and not isinstance(err.get("input"), bool):
        what = "must be a finite number (this integer is too large for one)"
    if typ == "literal_error":
        what = str(err.get("msg", "")).replace("Input should be", "must be")
    if what is None:
        what = str(err.get("msg", "invalid")).replace("Input should be", "must be")
    return f"{what} ({desc})" if desc else what


def _pick(errs: list[dict[str, Any]]) -> dict[str, Any]:
    """The error to report: for a number-or-table field given a table, the table's error."""
    first = errs[0]
    raw = [str(x) for x in first.get("loc", ())]
    if "float" in raw and isinstance(first.get("input"), dict):
        for e in errs:
            if "TableSpec" in [str(x) for x in e.get("loc", ())]:
                return e
    return first


def parse_vehicle(data: Any, source: str = "vehicle", name: str = "vehicle") -> Vehicle:
    """Validate a vehicle mapping (the parsed TOML) into a :class:`Vehicle`."""
    if not isinstance(data, dict):
        raise InputError("vehicle_file", "must be a TOML table")
    check_nesting(data, "vehicle_file")
    try:
        spec = VehicleFile.model_validate(data)
    except ValidationError as e:
        errs = e.errors()
        err = _pick(errs)
        loc = _loc(err)
        typ = err.get("type", "")
        got = err.get("input") if typ not in ("extra_forbidden", "missing") else None
        if isinstance(got, (dict, list)):
            got = None
        if typ in ("float_type", "model_type") and loc[-1:] in (("Cl_p",), ("Cl_delta_a",)):
            raise InputError(".".join(loc), "must be a number [1/rad] or a table "
                             "{axis, x, y}", got) from None
        raise InputError(".".join(loc) or "vehicle_file", _message(err, loc), got) from None
    return _build(spec, name)


def check_point_qbar(qbar: float, speed: float, altitude: float, qbar_field: str = "qbar",
                     altitude_field: str = "altitude") -> None:
    """Refuse a flight condition whose ``qbar`` [Pa] differs from ``0.5 rho(altitude) V^2``
    (the ICAO atmosphere) by more than :data:`QBAR_TOLERANCE`."""
    q = float(atmosphere.dynamic_pressure(altitude, speed, field=altitude_field))
    if abs(qbar - q) > QBAR_TOLERANCE * q:
        raise InputError(qbar_field, f"must be within {QBAR_TOLERANCE:.0%} of "
                         f"0.5 rho(altitude) V^2 = {q:.6g} Pa (the ICAO atmosphere at "
                         f"{altitude:g} m, {speed:g} m/s)", qbar)


def _derivative(v: float | TableSpec, field: str) -> float | Table:
    if isinstance(v, TableSpec):
        if len(v.y) != len(v.x):
            raise InputError(f"{field}.y", f"must have as many values as x ({len(v.x)})",
                             len(v.y))
        if any(b <= a for a, b in itertools.pairwise(v.x)):
            raise InputError(f"{field}.x", "must be strictly increasing", v.x)
        if v.axis == "mach" and v.x[0] < 0:
            raise InputError(f"{field}.x", "Mach nodes must be >= 0", v.x[0])
        return Table(v.axis, tuple(v.x), tuple(v.y), field=field)
    return float(v)


def _actuator(a: ActuatorSpec, name: str) -> Actuator:
    return Actuator(w=a.w, eta=a.eta, delay=a.delay, limit=a.limit, name=name)


def _build(spec: VehicleFile, default_name: str) -> Vehicle:
    v = spec.vehicle
    if v.sensor.k == 0:
        raise InputError("vehicle.sensor.k", "must be non-zero (sensor gain [-])", 0.0)
    points = []
    for pname, p in spec.points.items():
        if not _POINT_NAME.match(pname):
            raise InputError("points", "a point name is 1-64 letters, digits, '_', '-', '.' "
                             "(not starting with '-' or '.')", pname)
        if p.altitude is not None:
            check_point_qbar(p.qbar, p.speed, p.altitude, f"points.{pname}.qbar",
                             f"points.{pname}.altitude")
        points.append((pname, FlightPoint(qbar=p.qbar, speed=p.speed, altitude=p.altitude)))
    veh = Vehicle(name=v.name or default_name, S=v.S, d=v.d, Ixx=v.Ixx,
                  Cl_delta_a=_derivative(v.Cl_delta_a, "vehicle.Cl_delta_a"),
                  Cl_p=_derivative(v.Cl_p, "vehicle.Cl_p"), arm=v.arm,
                  force_gain=v.force_gain, fin=_actuator(v.fin, "fin"),
                  thruster=_actuator(v.thruster, "thruster"),
                  sensor=Sensor(k=v.sensor.k, wn=v.sensor.wn, xi=v.sensor.xi),
                  sensor_noise=v.sensor_noise, Ts=v.Ts, points=tuple(points),
                  rate_limit_fin=v.fin.rate_limit, rate_limit_thruster=v.thruster.rate_limit)
    for pname, _ in points:  # every point gives a valid plant (altitude range, effectiveness)
        try:
            veh.plant_at(pname)
        except InputError as err:
            field = err.field if err.field.startswith(("vehicle.", "points.")) else \
                f"points.{pname}.{err.field.split('/')[0]}"
            raise InputError(field, err.allowed, err.got) from None
    return veh


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle TOML file (the vehicle's name defaults to the file's
    stem)."""
    data = read_toml(path, field="vehicle_file",
                     not_found="file not found (a vehicle TOML file, docs/vehicle.md)",
                     directory="is a directory, not a vehicle TOML file")
    return parse_vehicle(data, source=str(path), name=Path(path).stem)


