"""Local east/north/up frame around the mission origin <-> WGS84, via pymap3d (ellipsoid math)."""

from __future__ import annotations

import pymap3d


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
