"""The one Earth model: PX4's local projection between latitude/longitude and a local north/east
plane, so that what the SITL streams and what the replay reads back agree to the millimetre.

PX4 ``src/lib/geo/geo.cpp``, ``MapProjection::project`` and ``MapProjection::reproject``: the
azimuthal equidistant projection around a reference point on a sphere of radius
``CONSTANTS_RADIUS_OF_EARTH`` = 6 371 000 m (not WGS-84's 6 378 137 m equatorial radius: the two
differ by 0.11 %). The distance from the reference along any great circle through it is kept
exactly. With ``c`` the angular distance from the reference (lat0, lon0) to (lat, lon),

    cos c = sin lat0 sin lat + cos lat0 cos lat cos(lon - lon0),   k = c / sin c,
    north = k R (cos lat0 sin lat - sin lat0 cos lat cos(lon - lon0)),
    east  = k R cos lat sin(lon - lon0),

and back, with ``c = hypot(north, east) / R``,

    lat = asin(cos c sin lat0 + north sin c cos lat0 / (R c)),
    lon = lon0 + atan2(east sin c, R c cos lat0 cos c - north sin lat0 sin c).

PX4 rounds the local coordinates to float32; here they stay float64. Pure (numpy only); takes
floats or numpy arrays (floats in, floats out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["RADIUS_OF_EARTH_M", "MapProjection"]

#: PX4's ``CONSTANTS_RADIUS_OF_EARTH`` [m] (``src/lib/geo/geo.h``)
RADIUS_OF_EARTH_M = 6_371_000.0


def _out(a: np.ndarray) -> float | np.ndarray:
    """A float for a 0-d result, the array otherwise."""
    return float(a) if np.ndim(a) == 0 else a


@dataclass(frozen=True)
class MapProjection:
    """PX4's ``MapProjection`` initialised at a reference point ``ref_lat_deg``, ``ref_lon_deg``
    (``initReference``): :meth:`project` and :meth:`reproject` between latitude/longitude [deg]
    and north/east [m] from the reference."""

    ref_lat_deg: float
    ref_lon_deg: float
    _sin_lat0: float = field(init=False, repr=False, compare=False)
    _cos_lat0: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat0 = math.radians(self.ref_lat_deg)
        object.__setattr__(self, "_sin_lat0", math.sin(lat0))
        object.__setattr__(self, "_cos_lat0", math.cos(lat0))

    def project(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[float | np.ndarray, float | np.ndarray]:
        """North, east [m] from the reference of latitude, longitude [deg] (``MapProjection::project``)."""
        lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
        dlon = np.radians(np.asarray(lon_deg, dtype=np.float64)) - math.radians(self.ref_lon_deg)
        sin_lat, cos_lat, cos_dlon = np.sin(lat), np.cos(lat), np.cos(dlon)
        c = np.arccos(np.clip(self._sin_lat0 * sin_lat + self._cos_lat0 * cos_lat * cos_dlon, -1.0, 1.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(c > 0.0, c / np.sin(c), 1.0)
        north = k * (self._cos_lat0 * sin_lat - self._sin_lat0 * cos_lat * cos_dlon) * RADIUS_OF_EARTH_M
        east = k * cos_lat * np.sin(dlon) * RADIUS_OF_EARTH_M
        return _out(north), _out(east)

    def reproject(self, north_m: ArrayLike,
                  east_m: ArrayLike) -> tuple[float | np.ndarray, float | np.ndarray]:
        """Latitude, longitude [deg] of the point ``north_m``, ``east_m`` [m] from the reference
        (``MapProjection::reproject``; the reference itself at distance 0)."""
        x = np.asarray(north_m, dtype=np.float64) / RADIUS_OF_EARTH_M
        y = np.asarray(east_m, dtype=np.float64) / RADIUS_OF_EARTH_M
        c = np.hypot(x, y)
        sin_c, cos_c = np.sin(c), np.cos(c)
        away = c > 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            arg = np.where(away, cos_c * self._sin_lat0 + x * sin_c * self._cos_lat0 / c, self._sin_lat0)
        lat = np.arcsin(np.clip(arg, -1.0, 1.0))
        lon = math.radians(self.ref_lon_deg) + np.where(
            away, np.arctan2(y * sin_c, c * self._cos_lat0 * cos_c - x * self._sin_lat0 * sin_c), 0.0)
        lat_deg = np.where(away, np.degrees(lat), self.ref_lat_deg)
        lon_deg = np.where(away, np.degrees(lon), self.ref_lon_deg)
        return _out(lat_deg), _out(lon_deg)
