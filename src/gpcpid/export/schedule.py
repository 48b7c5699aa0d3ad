"""The gain schedule of ``gpcpid sweep`` (``schedule.csv``) as the flight code reads it: the
model, its reading and the Python reference of its interpolation live in
:mod:`gpcpid.control.schedule` (the flight simulation below this layer runs the same
interpolation); this module keeps their names where the flight code has always found them."""

from gpcpid.control.schedule import (
    SCHEDULE_PARAMS,
    Schedule,
    cell,
    constant_value,
    lerp2,
    read_schedule,
)

__all__ = ["SCHEDULE_PARAMS", "Schedule", "cell", "constant_value", "lerp2", "read_schedule"]
