"""Roll-channel models (paper eq. 1-13, Tables 1-2, eq. 26-28)."""

from gpcpid.plant.roll import (
    ACTUATOR_SETS,
    CHANNELS,
    CONDITIONS,
    Actuator,
    RollPlant,
    Sensor,
    condition,
    from_physical,
)

__all__ = [
    "ACTUATOR_SETS",
    "CHANNELS",
    "CONDITIONS",
    "Actuator",
    "RollPlant",
    "Sensor",
    "condition",
    "from_physical",
]
