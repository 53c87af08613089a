"""ENU <-> WGS84 against points worked out by hand from the WGS84 ellipsoid."""

from __future__ import annotations

import math

import pytest

from swarmctl.mission.geo import enu_to_geodetic, geodetic_to_enu

A = 6378137.0
"""WGS84 semi-major axis."""
E2 = 6.69437999014e-3
"""WGS84 first eccentricity squared."""


def test_east_at_the_equator_is_an_angle_of_the_semi_major_axis() -> None:
    lat, lon, alt = enu_to_geodetic(100.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert lon == pytest.approx(math.degrees(math.atan2(100.0, A)), abs=1e-12)
    assert lat == pytest.approx(0.0, abs=1e-12)
    assert alt == pytest.approx(math.hypot(A, 100.0) - A, abs=1e-6)


def test_north_at_the_equator_uses_the_meridian_radius() -> None:
    meridian = A * (1 - E2)
    lat, lon, _ = enu_to_geodetic(0.0, 10.0, 0.0, 0.0, 0.0, 0.0)
    assert lat == pytest.approx(math.degrees(10.0 / meridian), rel=1e-6)
    assert lon == pytest.approx(0.0, abs=1e-12)


def test_px4_home_round_trip_and_scale() -> None:
    lat0, lon0 = 47.397742, 8.545594
    lat, lon, _ = enu_to_geodetic(1200.0, -3400.0, 0.0, lat0, lon0, 0.0)
    e, n, _ = geodetic_to_enu(lat, lon, 0.0, lat0, lon0, 0.0)
    assert (e, n) == pytest.approx((1200.0, -3400.0), abs=0.5)
    phi = math.radians(lat0)
    prime = A / math.sqrt(1 - E2 * math.sin(phi) ** 2)
    east_per_deg = math.radians(1) * prime * math.cos(phi)
    lat1, lon1, _ = enu_to_geodetic(100.0, 0.0, 0.0, lat0, lon0, 0.0)
    assert (lon1 - lon0) * east_per_deg == pytest.approx(100.0, rel=1e-6)
    assert lat1 == pytest.approx(lat0, abs=1e-7)
