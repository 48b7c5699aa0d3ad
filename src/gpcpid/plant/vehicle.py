"""A vehicle: the airframe, its aerodynamic roll derivatives, its actuators, sensor and sample
time, and its named flight points; the roll plant at any flight condition (paper eq. 2-3, 9).

Units: SI for the airframe and the flight condition (area [m^2], length [m], inertia
[kg m^2], dynamic pressure [Pa], speed [m/s], altitude [m]); the aerodynamic derivatives are
dimensionless per radian; the roll channel itself is in degrees and seconds as everywhere in
gpcpid (``A1`` [1/s^2] maps a fin deflection in degrees to a roll acceleration in deg/s^2,
``A2`` [1/s] is the roll damping, ``KA3`` [deg/s^2 per unit valve command]).

The coefficients (the same expression order as :func:`gpcpid.plant.roll.from_physical`)::

    A1  = qbar * S * d * Cl_delta_a / Ixx
    A2  = -qbar * S * d**2 * Cl_p / (2 * V * Ixx)        (Cl_p w.r.t. p d / (2 V))
    KA3 = force_gain * arm / Ixx

A derivative is a constant or a :class:`Table` over Mach or altitude: linear interpolation
between the nodes, the end values held outside them. Mach is ``V / a(altitude)`` with the
speed of sound of :mod:`gpcpid.plant.atmosphere`; a flight condition given without altitude
takes the altitude whose density is ``2 qbar / V^2`` (only when a table needs it).

Examples
--------
>>> from gpcpid.plant.roll import Actuator, Sensor
>>> v = Vehicle(name="demo", S=0.0625, d=0.25, Ixx=8.0, Cl_delta_a=0.08, Cl_p=-26.976,
...             arm=0.35, force_gain=8.0,
...             fin=Actuator(w=60.0, eta=0.6, delay=0.01, limit=10.0, name="fin"),
...             thruster=Actuator(w=70.0, eta=0.75, delay=0.01, limit=3.0, name="thruster"),
...             sensor=Sensor(), sensor_noise=0.09, Ts=0.01,
...             points=(("low", FlightPoint(qbar=128000.0, speed=843.0)),))
>>> p = v.plant_at("low")
>>> p.A1, p.A2, p.KA3
(20.0, 1.0, 0.35)
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.plant import atmosphere
from gpcpid.plant.roll import Actuator, RollPlant, Sensor

__all__ = ["TABLE_AXES", "FlightPoint", "Table", "Vehicle"]

TABLE_AXES = ("mach", "altitude")
"""What a derivative table can be indexed by: Mach number or altitude [m]."""


@dataclass(frozen=True)
class Table:
    """A derivative tabulated over ``axis`` (``"mach"`` [-] or ``"altitude"`` [m]): nodes
    ``x`` (strictly increasing) and values ``y`` (per rad); linear interpolation between the
    nodes, the first / last value held outside them."""

    axis: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    field: str = "table"

    def __post_init__(self) -> None:
        if self.axis not in TABLE_AXES:
            raise InputError(f"{self.field}.axis", f"must be one of {list(TABLE_AXES)}",
                             self.axis)
        x = tuple(check_finite(f"{self.field}.x", v) for v in self.x)
        y = tuple(check_finite(f"{self.field}.y", v) for v in self.y)
        if not x:
            raise InputError(f"{self.field}.x", "must have at least one node")
        if len(y) != len(x):
            raise InputError(f"{self.field}.y", f"must have as many values as x ({len(x)})",
                             len(y))
        if any(b <= a for a, b in itertools.pairwise(x)):
            raise InputError(f"{self.field}.x", "must be strictly increasing", list(x))
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)

    def __call__(self, mach: object = None, altitude: object = None) -> np.ndarray:
        """The derivative at ``mach`` or ``altitude`` (whichever is the table's axis;
        arrays broadcast)."""
        v = mach if self.axis == "mach" else altitude
        if v is None:
            raise InputError(f"{self.field}.axis", f"a table over {self.axis} needs the "
                             f"{self.axis}")
        return np.interp(np.asarray(v, dtype=float), self.x, self.y)


@dataclass(frozen=True)
class FlightPoint:
    """A flight condition: dynamic pressure ``qbar`` [Pa], speed ``speed`` [m/s] and,
    optionally, altitude ``altitude`` [m] (``None``: from the density ``2 qbar / V^2``)."""

    qbar: float
    speed: float
    altitude: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "qbar", check_nonneg("qbar", self.qbar))
        object.__setattr__(self, "speed", check_positive("speed", self.speed))
        if self.altitude is not None:
            object.__setattr__(self, "altitude", check_finite("altitude", self.altitude))

    def to_dict(self) -> dict[str, float | None]:
        return {"qbar": self.qbar, "speed": self.speed, "altitude": self.altitude}


Derivative = float | Table


@dataclass(frozen=True)
class Vehicle:
    """A vehicle's roll channel.

    name : str
    S : float
        Reference area [m^2].
    d : float
        Reference length (diameter) [m].
    Ixx : float
        Roll inertia [kg m^2].
    Cl_delta_a : float or Table
        Roll moment derivative of the fin deflection [1/rad].
    Cl_p : float or Table
        Roll damping derivative [1/rad], w.r.t. the reduced rate ``p d / (2 V)``
        (``< 0``: damping, ``A2 > 0``).
    arm : float
        Thruster moment arm [m].
    force_gain : float
        Thruster force per unit valve command [N].
    fin, thruster : Actuator
        Natural frequency [rad/s], damping, delay [s], position limit [deg].
    sensor : Sensor
        Gain, natural frequency [rad/s], damping.
    sensor_noise : float
        Sensor noise variance [deg^2 per sample] the design must tolerate.
    Ts : float
        Sample time [s].
    points : tuple of (name, FlightPoint)
        The named flight points (at least one).
    rate_limit_fin, rate_limit_thruster : float or None
        Command rate limits [deg/s] of the PIDs (``None``: none).
    """

    name: str
    S: float
    d: float
    Ixx: float
    Cl_delta_a: Derivative
    Cl_p: Derivative
    arm: float
    force_gain: float
    fin: Actuator
    thruster: Actuator
    sensor: Sensor
    sensor_noise: float
    Ts: float
    points: tuple[tuple[str, FlightPoint], ...]
    rate_limit_fin: float | None = None
    rate_limit_thruster: float | None = None

    def __post_init__(self) -> None:
        for k in ("S", "d", "Ixx", "arm", "Ts"):
            object.__setattr__(self, k, check_positive(k, getattr(self, k)))
        object.__setattr__(self, "force_gain", check_finite("force_gain", self.force_gain))
        object.__setattr__(self, "sensor_noise", check_nonneg("sensor_noise",
                                                              self.sensor_noise))
        for k in ("Cl_delta_a", "Cl_p"):
            v = getattr(self, k)
            if not isinstance(v, Table):
                object.__setattr__(self, k, check_finite(k, v))
        for k in ("rate_limit_fin", "rate_limit_thruster"):
            if getattr(self, k) is not None:
                object.__setattr__(self, k, check_positive(k, getattr(self, k)))
        if not self.points:
            raise InputError("points", "at least one flight point is needed")
        names = [n for n, _ in self.points]
        if len(set(names)) != len(names):
            raise InputError("points", "point names must be unique", names)
        for n, pt in self.points:
            if not isinstance(pt, FlightPoint):
                raise InputError(f"points.{n}", "must be a FlightPoint", pt)

    # -- derived quantities -------------------------------------------------------------
    @property
    def point_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.points)

    @property
    def KA3(self) -> float:
        """Thruster effectiveness ``force_gain * arm / Ixx`` (independent of the flight)."""
        return self.force_gain * self.arm / self.Ixx

    @property
    def rate_limits(self) -> dict[str, float]:
        """The command rate limits given, by channel [deg/s]."""
        out = {"fin": self.rate_limit_fin, "thruster": self.rate_limit_thruster}
        return {k: v for k, v in out.items() if v is not None}

    def needs_altitude(self) -> bool:
        """Whether a derivative is a table (over altitude, or over Mach: the speed of sound)."""
        return isinstance(self.Cl_delta_a, Table) or isinstance(self.Cl_p, Table)

    def _derivative(self, v: Derivative, mach: np.ndarray | None,
                    alt: np.ndarray | None) -> np.ndarray | float:
        return v(mach, alt) if isinstance(v, Table) else v

    def coefficients(self, qbar: object, speed: object, altitude: object = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A1, A2, KA3)`` at the flight conditions ``qbar`` [Pa], ``speed`` [m/s] and
        ``altitude`` [m] (arrays broadcast; ``altitude`` ``None``: from the density
        ``2 qbar / V^2`` through the atmosphere, only when a table needs it)."""
        q = np.asarray(qbar, dtype=float)
        V = np.asarray(speed, dtype=float)
        if not np.all(np.isfinite(q)) or np.any(q < 0):
            raise InputError("qbar", "must be finite and >= 0 [Pa]", _first(q))
        if not np.all(np.isfinite(V)) or np.any(V <= 0):
            raise InputError("speed", "must be finite and > 0 [m/s]", _first(V))
        q, V = np.broadcast_arrays(q, V)
        alt = mach = None
        if self.needs_altitude():
            if altitude is None:
                alt = atmosphere.altitude_from_density(2.0 * q / (V * V), field="qbar")
            else:
                alt = np.broadcast_to(np.asarray(altitude, dtype=float), q.shape)
                atmosphere.density(alt)  # the range check of the atmosphere, naming altitude
            mach = V / atmosphere.speed_of_sound(alt)
        Cld = self._derivative(self.Cl_delta_a, mach, alt)
        Clp = self._derivative(self.Cl_p, mach, alt)
        S, d, Ixx = self.S, self.d, self.Ixx
        A1 = q * S * d * Cld / Ixx
        A2 = -q * S * d ** 2 * Clp / (2 * V * Ixx)
        KA3 = np.broadcast_to(np.asarray(self.KA3), q.shape)
        return (np.asarray(A1, dtype=float), np.asarray(A2, dtype=float),
                np.asarray(KA3, dtype=float))

    def plant(self, qbar: float, speed: float, altitude: float | None = None, *,
              name: str = "custom") -> RollPlant:
        """The :class:`RollPlant` at one flight condition (the vehicle's actuators and
        sensor)."""
        A1, A2, KA3 = self.coefficients(qbar, speed, altitude)
        if A1.ndim != 0:
            raise InputError("qbar", "plant() takes one flight condition (scalars)")
        return RollPlant(A1=float(A1), A2=float(A2), KA3=float(KA3), fin=self.fin,
                         thruster=self.thruster, sensor=self.sensor, name=name)

    def point(self, name: str) -> FlightPoint:
        """The flight point ``name``."""
        for n, pt in self.points:
            if n == name:
                return pt
        raise InputError("point", f"must be one of the vehicle's points {list(self.point_names)}",
                         name)

    def plant_at(self, name: str) -> RollPlant:
        """The plant at the flight point ``name`` (the plant is named after the point)."""
        pt = self.point(name)
        return self.plant(pt.qbar, pt.speed, pt.altitude, name=name)


def _first(a: np.ndarray) -> float:
    """The first non-finite entry of ``a``, else its smallest (the value an error quotes)."""
    flat = a.ravel()
    bad = flat[~np.isfinite(flat)]
    return float(bad[0]) if bad.size else float(flat.min())

