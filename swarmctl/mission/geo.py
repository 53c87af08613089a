"""Local east/north/up frame around the mission origin <-> WGS84, via pymap3d (ellipsoid math)."""

from __future__ import annotations

import math

import pymap3d

EARTH_RADIUS_M = 6_371_008.8
"""Mean radius: the drop of the ground below the frame's plane, to well under a metre at
100 km (the ellipsoid's curvature there differs from it by under 0.5 %)."""


def enu_to_geodetic(
    east_m: float, north_m: float, up_m: float, lat0: float, lon0: float, alt0: float = 0.0
) -> tuple[float, float, float]:
    """Return (lat_deg, lon_deg, alt_m) of a point given in the local ENU frame of (lat0, lon0)."""
    lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, up_m, lat0, lon0, alt0)
    return float(lat), float(lon), float(alt)


def geodetic_to_enu(
    lat: float, lon: float, alt: float, lat0: float, lon0: float, alt0: float = 0.0
) -> tuple[float, float, float]:
    """Return (east_m, north_m, up_m) of a WGS84 point in the local ENU frame of (lat0, lon0)."""
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, lat0, lon0, alt0)
    return float(e), float(n), float(u)


def ground_to_geodetic(east_m: float, north_m: float, lat0: float, lon0: float,
                       alt0: float = 0.0) -> tuple[float, float]:
    """(lat_deg, lon_deg) of the ground point whose east/north in the frame of (lat0, lon0)
    are these: the plane point dropped to the surface, so a target given in lat/lon and
    turned into east/north comes back where it was (at 100 km, the plane point itself lies
    12 m off)."""
    away = min(east_m * east_m + north_m * north_m, EARTH_RADIUS_M ** 2)
    drop = math.sqrt(EARTH_RADIUS_M ** 2 - away) - EARTH_RADIUS_M
    lat, lon, _ = enu_to_geodetic(east_m, north_m, drop, lat0, lon0, alt0)
    return lat, lon
