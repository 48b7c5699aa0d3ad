"""Roll-channel models (paper eq. 1-13, Tables 1-2, eq. 26-28) and the vehicle
(:mod:`gpcpid.plant.vehicle`; its file: :mod:`gpcpid.plant.vehicle_file`)."""

from gpcpid.plant.roll import (
    ACTUATOR_SETS,
    CHANNELS,
    CONDITIONS,
    Actuator,
    RollPlant,
    Sensor,
    condition,
    from_physical,
    preset_name,
)
from gpcpid.plant.vehicle import FlightPoint, Table, Vehicle

__all__ = [
    "ACTUATOR_SETS",
    "CHANNELS",
    "CONDITIONS",
    "Actuator",
    "FlightPoint",
    "RollPlant",
    "Sensor",
    "Table",
    "Vehicle",
    "condition",
    "from_physical",
    "preset_name",
]
