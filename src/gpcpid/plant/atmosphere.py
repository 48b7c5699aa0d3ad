"""The standard atmosphere of the flight conditions: the ICAO 1993 atmosphere (identical to the
ISA / US 1976 up to 32 km) of the maintained `ambiance` package, never a hand-written table.

All functions take and return SI units (altitude: geometric height above mean sea level [m],
density [kg/m^3], speed of sound [m/s]) and accept scalars or arrays. Altitudes outside the
model's range (-5004 m .. 81020 m, :data:`ALTITUDE_RANGE`) are refused with an
:class:`~gpcpid.errors.InputError` naming the field.

Examples
--------
>>> round(float(density(0.0)), 3), round(float(speed_of_sound(0.0)), 2)
(1.225, 340.29)
>>> round(float(altitude_from_density(density(11000.0))))
11000
"""

from __future__ import annotations

import numpy as np

from gpcpid.errors import InputError

__all__ = ["ALTITUDE_RANGE", "altitude_from_density", "density", "dynamic_pressure",
           "speed_of_sound"]

ALTITUDE_RANGE = (-5004.0, 81020.0)
"""The altitudes [m] the ICAO 1993 model of ``ambiance`` covers."""


def _heights(h: object, field: str) -> np.ndarray:
    a = np.asarray(h, dtype=float)
    lo, hi = ALTITUDE_RANGE
    if not np.all(np.isfinite(a)) or np.any(a < lo) or np.any(a > hi):
        bad = a[~(np.isfinite(a) & (a >= lo) & (a <= hi))].ravel()
        raise InputError(field, f"must be within {lo:g} .. {hi:g} m (the ICAO 1993 atmosphere)",
                         float(bad[0]))
    return a


def _atmosphere(h: np.ndarray):
    from ambiance import Atmosphere  # optional-weight dependency, loaded where it is used

    return Atmosphere(h.ravel())


def density(h: object, *, field: str = "altitude") -> np.ndarray:
    """Air density [kg/m^3] at the altitudes ``h`` [m]."""
    a = _heights(h, field)
    return _atmosphere(a).density.reshape(a.shape)


def speed_of_sound(h: object, *, field: str = "altitude") -> np.ndarray:
    """Speed of sound [m/s] at the altitudes ``h`` [m]."""
    a = _heights(h, field)
    return _atmosphere(a).speed_of_sound.reshape(a.shape)


def dynamic_pressure(h: object, speed: object, *, field: str = "altitude") -> np.ndarray:
    """``qbar = rho(h) V^2 / 2`` [Pa] at altitudes ``h`` [m] and speeds ``speed`` [m/s]."""
    v = np.asarray(speed, dtype=float)
    return 0.5 * density(h, field=field) * v * v


def altitude_from_density(rho: object, *, field: str = "density") -> np.ndarray:
    """The altitude [m] at which the atmosphere's density is ``rho`` [kg/m^3] (the density
    decreases monotonically with altitude, so the answer is unique)."""
    from ambiance import Atmosphere  # optional-weight dependency, loaded where it is used

    r = np.asarray(rho, dtype=float)
    lo, hi = (float(density(ALTITUDE_RANGE[1])), float(density(ALTITUDE_RANGE[0])))
    if not np.all(np.isfinite(r)) or np.any(r < lo) or np.any(r > hi):
        raise InputError(field, f"must be within {lo:.3g} .. {hi:.3g} kg/m^3 (the ICAO 1993 "
                                "atmosphere between -5 and 81 km)",
                         float(r.ravel()[0]))
    return np.asarray(Atmosphere.from_density(r.ravel()).h, dtype=float).reshape(r.shape)
