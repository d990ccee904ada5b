"""Frame and angle conventions, in one place.

Inside skyform positions are local north/east/up (m) about a mission origin, headings are
clockwise from true north (rad), turn rate positive to the right. MAVLink uses NED (z down) and
degE7 lat/lon; JSBSim uses feet and degrees; matplotlib plots east (x) against north (y).
Geodesy (WGS-84) is delegated to pymap3d, imported only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FT_M = 0.3048
KT_MPS = 1852.0 / 3600.0


def wrap_pi(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi)."""
    x = np.asarray(a, dtype=float)
    return (x + math.pi) % (2 * math.pi) - math.pi


def wrap_2pi(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to [0, 2 pi)."""
    return np.asarray(a, dtype=float) % (2 * math.pi)


@dataclass(frozen=True)
class LocalFrame:
    """Local tangent plane at a geodetic origin.

    Attributes:
        lat_deg: origin latitude, deg.
        lon_deg: origin longitude, deg.
        alt_m: origin altitude above mean sea level (treated as ellipsoid height), m.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_geodetic(self, north_m: float, east_m: float, up_m: float) -> tuple[float, float, float]:
        """Local north/east/up (m) -> (lat_deg, lon_deg, alt_m)."""
        import pymap3d

        lat, lon, alt = pymap3d.ned2geodetic(
            north_m, east_m, -up_m, self.lat_deg, self.lon_deg, self.alt_m
        )
        return float(lat), float(lon), float(alt)

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) -> local north/east/up (m)."""
        import pymap3d

        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m
        )
        return float(n), float(e), float(-d)
