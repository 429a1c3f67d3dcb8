"""Local NED metres and geodetic coordinates about one origin, on a flat earth.

    lat, lon, alt = ned_to_geodetic((30.0, 20.0, -10.0), origin=(47.397742, 8.545594, 0.0))
    north, east, down = geodetic_to_ned(lat, lon, alt, origin=(47.397742, 8.545594, 0.0))

The simulator's vehicles, their GLOBAL_POSITION_INT and the missions written for them all use
this one projection (a sphere of radius :data:`EARTH_RADIUS_M`, flat about the origin: exact
enough over a few kilometres), so a point goes out and comes back to the same metres.
``origin`` is (lat_deg, lon_deg, alt_m AMSL).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

EARTH_RADIUS_M = 6_378_137.0


def ned_to_geodetic(ned_m: Sequence[float], origin: Sequence[float]) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of a local NED point (metres)."""
    lat0, lon0, alt0 = origin
    lat = lat0 + math.degrees(float(ned_m[0]) / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(float(ned_m[1]) / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon, alt0 - float(ned_m[2])


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float,
                    origin: Sequence[float]) -> tuple[float, float, float]:
    """The inverse of :func:`ned_to_geodetic`; NaN in, NaN out, per coordinate."""
    lat0, lon0, alt0 = origin
    north = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east, alt0 - alt_m
