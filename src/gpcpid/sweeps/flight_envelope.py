"""The sweep of a vehicle over a trajectory's envelope (``gpcpid sweep --vehicle F
--trajectory T``): the grid's axes from the trajectory, the vehicle's plant at each point.

Axes: the trajectory's dynamic pressure from its smallest positive to its largest value,
spaced geometrically (``nx`` points), and its speed from the smallest to the largest value,
spaced linearly (``ny`` points): the rectangle that holds the whole flight in the schedule's
``(qbar, speed)`` plane, so the schedule never clamps along the flight (its corners are points
the flight does not reach).

**The schedule along the trajectory** (:func:`schedule_along`): a schedule's nodes meet the
specification, but the gains it interpolates between them need not (a bilinear blend of two
designs that sit on their constraints is not one). The sweep therefore checks the schedule it
wrote where the flight will use it: the frozen-time loop (:func:`gpcpid.flight.along.
along_flight`) of the vehicle's nominal plant and the scheduled gains at the analysed samples
of the nominal trajectory, against the sweep's specification (``schedule_along.csv``, the
summary under ``along_trajectory`` in ``sweep.json``). Where it misses, a denser grid
(``--grid-size``: the interpolation error shrinks with the square of the cell) and nodes
designed with a reserve (``--spec-reserve``) close the gaps (docs/flight.md).

The plant at a grid point is :meth:`gpcpid.plant.vehicle.Vehicle.plant` (the vehicle's
actuators, sensor and aerodynamic derivatives). A vehicle whose derivatives are tables over
altitude or Mach needs the altitude: it is the atmosphere's altitude of the density
``2 qbar / V^2`` (as the vehicle computes it), clipped to the atmosphere's range
(:data:`gpcpid.plant.atmosphere.ALTITUDE_RANGE`) at the corners of the rectangle that no
atmosphere holds (the vehicle's tables are held outside their nodes anyway).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gpcpid.control.schedule import read_schedule
from gpcpid.errors import InputError
from gpcpid.flight.along import write_along_csv
from gpcpid.flight.fly import flight_conditions, schedule_controllers
from gpcpid.flight.trajectory import read_trajectory
from gpcpid.flight.write import analyse_conditions
from gpcpid.plant.atmosphere import ALTITUDE_RANGE, altitude_from_density, density
from gpcpid.plant.roll import RollPlant

__all__ = ["point_altitude", "schedule_along", "trajectory_axes", "vehicle_plant"]


def point_altitude(vehicle: Any, qbar: float, speed: float) -> float | None:
    """The altitude [m] the vehicle's tables are read at for ``(qbar, speed)`` (module
    docstring), or None when its derivatives are constants."""
    if not vehicle.needs_altitude():
        return None
    rho = 2.0 * float(qbar) / (float(speed) ** 2)
    lo, hi = (float(v) for v in density(np.array([ALTITUDE_RANGE[1], ALTITUDE_RANGE[0]])))
    if rho <= lo:
        return float(ALTITUDE_RANGE[1])
    if rho >= hi:
        return float(ALTITUDE_RANGE[0])
    return float(altitude_from_density(rho, field="qbar"))


def vehicle_plant(vehicle: Any, qbar: float, speed: float) -> RollPlant:
    """The vehicle's :class:`RollPlant` at the grid point ``(qbar, speed)``."""
    return vehicle.plant(float(qbar), float(speed), point_altitude(vehicle, qbar, speed))


def trajectory_axes(traj: Any, nx: int, ny: int) -> tuple[str, str]:
    """The axes ``"LO:HI:N:log"`` (qbar) and ``"LO:HI:N"`` (speed) that hold the trajectory
    ``traj`` (:class:`gpcpid.flight.trajectory.Trajectory`)."""
    q = np.asarray(traj.qbar, dtype=float)
    v = np.asarray(traj.speed, dtype=float)
    qp = q[q > 0]
    if qp.size == 0:
        raise InputError("--trajectory", "has no row with qbar > 0 (nothing to schedule)")
    qa = f"{float(qp.min())!r}:{float(qp.max())!r}:{nx if qp.max() > qp.min() else 1}:log"
    va = f"{float(v.min())!r}:{float(v.max())!r}:{ny if v.max() > v.min() else 1}"
    return qa, va


def schedule_along(schedule_csv: Any, vehicle: Any, trajectory_file: str, spec: Any,
                   out_csv: Any, *, stride: int | None = None) -> dict[str, Any]:
    """The frozen-time loop of the schedule ``schedule_csv`` along the nominal trajectory
    (module docstring): writes ``out_csv`` (:func:`gpcpid.flight.along.write_along_csv`) and
    returns the summary (:meth:`~gpcpid.flight.along.AlongFlight.summary` and ``pass_share``,
    the share of analysed samples meeting the whole specification)."""
    sched = read_schedule(schedule_csv, Ts=vehicle.Ts, allow_failing_points=True)
    cond = flight_conditions(vehicle, read_trajectory(trajectory_file, field="--trajectory"))
    a = analyse_conditions(cond, schedule_controllers(sched, cond), spec, stride=stride)
    write_along_csv(a, out_csv)
    return {**a.summary(), "pass_share": float(np.mean(a.passes))}
