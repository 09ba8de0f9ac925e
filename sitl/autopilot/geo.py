"""The autopilot's global frame: the local NED origin sits at PX4 SITL's default home
(47.397742 N, 8.545594 E, 488 m AMSL, docs/mavlink.md), and latitude/longitude map to local
north/east with PX4's projection around it (:class:`fxt_offboard.base.earth.MapProjection`, PX4's
``src/lib/geo/geo.cpp``). Pure."""

from __future__ import annotations

from fxt_offboard.base.earth import MapProjection

__all__ = ["ORIGIN_LAT", "ORIGIN_LON", "ORIGIN_ALT", "ORIGIN", "global_from_ne", "ne_from_global"]

ORIGIN_LAT, ORIGIN_LON, ORIGIN_ALT = 47.397742, 8.545594, 488.0  # deg, deg, m AMSL
ORIGIN = MapProjection(ORIGIN_LAT, ORIGIN_LON)


def ne_from_global(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """North, east [m] of a latitude/longitude [deg] from the origin."""
    north, east = ORIGIN.project(lat_deg, lon_deg)
    return float(north), float(east)


def global_from_ne(north: float, east: float) -> tuple[float, float]:
    """Latitude, longitude [deg] of a point ``north``, ``east`` [m] from the origin."""
    lat, lon = ORIGIN.reproject(north, east)
    return float(lat), float(lon)
