"""The one Earth model (fxt_offboard.base.earth): PX4's MapProjection on its sphere of 6371 km."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxt_offboard.base.earth import RADIUS_OF_EARTH_M, MapProjection

HOME = MapProjection(47.397742, 8.545594)  # PX4 SITL's default home


def test_a_known_distance_on_px4s_sphere():
    # Given PX4's radius, 0.001 deg of latitude is 111.19 m (WGS-84's equatorial radius: 111.32 m)
    assert RADIUS_OF_EARTH_M == 6_371_000.0
    north, east = HOME.project(HOME.ref_lat_deg + 0.001, HOME.ref_lon_deg)
    assert north == pytest.approx(111.195, abs=1e-3) and east == pytest.approx(0.0, abs=1e-9)
    assert north == pytest.approx(RADIUS_OF_EARTH_M * math.radians(0.001), rel=1e-9)
    # and the distance along any great circle through the reference is kept (azimuthal equidistant)
    for bearing in np.radians([0.0, 37.0, 90.0, 181.0, 300.0]):
        lat, lon = HOME.reproject(5000.0 * math.cos(bearing), 5000.0 * math.sin(bearing))
        assert _haversine_m(HOME.ref_lat_deg, HOME.ref_lon_deg, lat, lon) == pytest.approx(5000.0, abs=1e-6)


def test_project_and_reproject_are_each_others_inverse():
    # Given points up to 20 km away in every direction, as floats and as an array
    rng = np.random.default_rng(4)
    ne = rng.uniform(-20_000.0, 20_000.0, size=(500, 2))
    # When reprojected to latitude/longitude and projected back
    lat, lon = HOME.reproject(ne[:, 0], ne[:, 1])
    north, east = HOME.project(lat, lon)
    # Then the local coordinates come back to well under a micrometre
    assert np.max(np.abs(north - ne[:, 0])) < 1e-6 and np.max(np.abs(east - ne[:, 1])) < 1e-6
    # and a float gives floats, equal to the array's element
    n0, e0 = HOME.project(float(lat[7]), float(lon[7]))
    assert isinstance(n0, float) and isinstance(e0, float) and (n0, e0) == (north[7], east[7])
    # and the reference is the origin, both ways
    assert HOME.project(HOME.ref_lat_deg, HOME.ref_lon_deg) == (0.0, 0.0)
    assert HOME.reproject(0.0, 0.0) == (HOME.ref_lat_deg, HOME.ref_lon_deg)


def test_across_the_antimeridian():
    # Given a reference just west of the antimeridian and a point 0.002 deg east of it
    p = MapProjection(-17.0, 179.999)
    north, east = p.project(-17.0, -179.999)
    # Then it is ~213 m east, not most of the way round the world
    assert east == pytest.approx(RADIUS_OF_EARTH_M * math.radians(0.002) * math.cos(math.radians(17.0)), rel=1e-6)
    assert abs(north) < 0.01


def _haversine_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """PX4's ``get_distance_to_next_waypoint`` (great-circle distance on the same sphere)."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.sin(math.radians(lon2 - lon1) / 2) ** 2 * math.cos(p1) * math.cos(p2)
    return RADIUS_OF_EARTH_M * 2.0 * math.atan2(math.sqrt(a), math.sqrt(1.0 - a))
