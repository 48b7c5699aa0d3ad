"""``gpcpid serve --vehicle FILE``: the page on a vehicle file's plant (docs/serve.md, "A vehicle
file").

:class:`PageVehicle` is the vehicle the page was started with (read once, at start): its named
flight points are the page's presets (``plant.condition``), the plant of a point is
:meth:`gpcpid.plant.vehicle.Vehicle.plant_at` (the file's actuators, delays, limits, sensor),
the physical mode's plant is :meth:`~gpcpid.plant.vehicle.Vehicle.plant` at the ``qbar``,
``V`` (and optional ``altitude``) typed on the page, and the design's defaults are the file's
(``Ts``, ``sensor_noise``). A point named after one of the paper's conditions whose plant is
not that condition's is renamed ``custom`` (as ``gpcpid design --vehicle`` does), so the
paper's manual weights are never taken for another plant.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

from gpcpid.defaults import DEFAULT_R
from gpcpid.plant import CONDITIONS, RollPlant, preset_name
from gpcpid.plant.vehicle import Vehicle
from gpcpid.plant.vehicle_file import check_point_qbar

__all__ = ["PHYSICAL_KEYS", "PageVehicle", "preset_conditions"]

PHYSICAL_KEYS = ("qbar", "V", "altitude")
"""The physical mode's fields with a vehicle (the rest of the airframe is the file's)."""

_LABELS = {"high": "high altitude", "middle": "middle altitude", "low": "low altitude"}


def preset_conditions() -> dict[str, dict[str, Any]]:
    """``GET /api/defaults``' ``conditions`` without a vehicle: the paper's three."""
    return {k: {"A1": v[0], "A2": v[1], "KA3": v[2], "R": DEFAULT_R[k],
                "label": _LABELS.get(k, k)} for k, v in CONDITIONS.items()}


@dataclasses.dataclass(frozen=True)
class PageVehicle:
    """The vehicle of ``gpcpid serve --vehicle FILE`` and the file it came from."""

    vehicle: Vehicle
    file: str

    @property
    def names(self) -> tuple[str, ...]:
        """The flight points' names, in the file's order (the page's presets)."""
        return self.vehicle.point_names

    def preset(self, name: str) -> str:
        """The paper condition whose defaults (manual weights) apply at point ``name``: the
        name when the point's plant is that condition's, else ``"custom"``."""
        return preset_name(self.vehicle.plant_at(name))

    def plant_at(self, name: str) -> RollPlant:
        """The plant at point ``name`` (named ``custom`` when :meth:`preset` says so)."""
        plant = self.vehicle.plant_at(name)
        return plant.replace(name=preset_name(plant))

    def physical_plant(self, qbar: float, speed: float, altitude: float | None) -> RollPlant:
        """The plant at the flight condition ``qbar`` [Pa], ``speed`` [m/s], ``altitude`` [m]
        (``None``: from the density, where a table needs it); with an altitude, ``qbar`` must
        agree with the atmosphere there (as ``--qbar/--speed/--altitude``)."""
        if altitude is not None:
            check_point_qbar(qbar, speed, altitude, "qbar", "altitude")
        return self.vehicle.plant(qbar, speed, altitude, name="custom")

    def conditions(self) -> dict[str, dict[str, Any]]:
        """``GET /api/defaults``' ``conditions``: every point with its ``qbar`` [Pa],
        ``speed`` [m/s], ``altitude`` [m] (or null), ``A1``, ``A2``, ``KA3``, the manual
        weights' defaults ``R`` and a ``label``."""
        out = {}
        for name in self.names:
            pt = self.vehicle.point(name)
            p = self.plant_at(name)
            label = f"{name} (q̄ {pt.qbar:g} Pa, V {pt.speed:g} m/s)"
            out[name] = {"A1": p.A1, "A2": p.A2, "KA3": p.KA3,
                         "R": DEFAULT_R.get(self.preset(name), DEFAULT_R["custom"]),
                         "qbar": pt.qbar, "speed": pt.speed, "altitude": pt.altitude,
                         "label": label}
        return out

    def defaults(self, base: dict[str, Any]) -> dict[str, Any]:
        """The page's defaults (``base``: :data:`gpcpid.web.inputs.DEFAULTS`) with the
        vehicle's: the first point, the file's actuator limits and delays, its ``Ts``, and the
        first point's ``qbar``/``V``/``altitude`` for the physical mode."""
        out = copy.deepcopy(base)
        first = self.names[0]
        p0 = self.plant_at(first)
        pt = self.vehicle.point(first)
        out["plant"]["condition"] = first
        out["plant"]["physical"] = dict(zip(PHYSICAL_KEYS, (pt.qbar, pt.speed, pt.altitude),
                                            strict=True))
        for part in ("fin", "thruster"):
            act = getattr(p0, part)
            out["plant"][part] = {"limit": act.limit, "delay": act.delay}
        out["design"]["Ts"] = self.vehicle.Ts
        return out

    def info(self) -> dict[str, Any]:
        """``GET /api/defaults``' ``vehicle``: its name, file, ``Ts`` [s], ``sensor_noise``
        [deg^2 per sample] and points' names."""
        v = self.vehicle
        return {"name": v.name, "file": self.file, "Ts": v.Ts, "sensor_noise": v.sensor_noise,
                "points": list(self.names)}

    def record(self, point: str | None, qbar: float | None = None, speed: float | None = None,
               altitude: float | None = None) -> tuple[tuple[str, Any], ...]:
        """The design report's ``vehicle`` (as ``gpcpid design --vehicle``'s, as pairs):
        ``file``, ``point`` (null in the physical mode), ``qbar``, ``speed``, ``altitude``."""
        if point is not None:
            pt = self.vehicle.point(point)
            qbar, speed, altitude = pt.qbar, pt.speed, pt.altitude
        return (("file", self.file), ("point", point), ("qbar", qbar), ("speed", speed),
                ("altitude", altitude))

