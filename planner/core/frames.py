"""Frame and angle conventions, in one place.

Inside skyform positions are local north/east/up (m) about a mission origin, headings are
clockwise from true north (rad), turn rate positive to the right. MAVLink uses NED (z down) and
degE7 lat/lon; JSBSim uses feet and degrees; matplotlib plots east (x) against north (y).
Geodesy (WGS-84) is delegated to pymap3d, imported only here; :class:`FastGeodesy` gives the
same conversions in scalar ``math`` for the paths that run per message and per vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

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

    @cached_property
    def fast(self) -> FastGeodesy:
        """This origin's :class:`FastGeodesy` (built once, for hot paths)."""
        return FastGeodesy(self)


#: WGS-84 semi-major axis (m), flattening, first eccentricity squared, semi-minor axis (m)
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)


class FastGeodesy:
    """Geodetic <-> local north/east/up about one :class:`LocalFrame` origin, in scalar ``math``.

    The same WGS-84 ECEF <-> ENU rotation as :meth:`LocalFrame.to_local` and
    :meth:`LocalFrame.to_geodetic` (pymap3d); ``to_local`` is exact, ``to_geodetic`` inverts
    ECEF with Bowring's closed form (one step: far below a millimetre up to tens of km of
    altitude).  Why: a pymap3d call on scalars costs 0.3-0.6 ms; the bridge converts every
    vehicle's telemetry and fallback loiter points, the SITL every vehicle's state, at stream
    rates (100 vehicles: most of a core).  Tested against pymap3d in ``tests/planner``.

    Args:
        origin: the local frame's origin.
    """

    def __init__(self, origin: LocalFrame) -> None:
        lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
        self._x0, self._y0, self._z0 = self._ecef(lat0, lon0, origin.alt_m)
        self._sf, self._cf = math.sin(lat0), math.cos(lat0)
        self._sl, self._cl = math.sin(lon0), math.cos(lon0)

    @staticmethod
    def _ecef(lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float, float]:
        s, c = math.sin(lat_rad), math.cos(lat_rad)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
        return (
            (n + h_m) * c * math.cos(lon_rad),
            (n + h_m) * c * math.sin(lon_rad),
            (n * (1.0 - WGS84_E2) + h_m) * s,
        )

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) -> (north_m, east_m, up_m)."""
        x, y, z = self._ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        dx, dy, dz = x - self._x0, y - self._y0, z - self._z0
        t = self._cl * dx + self._sl * dy
        east = -self._sl * dx + self._cl * dy
        north = -self._sf * t + self._cf * dz
        up = self._cf * t + self._sf * dz
        return north, east, up

    def to_geodetic(self, north_m: float, east_m: float, up_m: float) -> tuple[float, float, float]:
        """Local (north_m, east_m, up_m) -> (lat_deg, lon_deg, alt_m)."""
        sf, cf, sl, cl = self._sf, self._cf, self._sl, self._cl
        t = -sf * north_m + cf * up_m
        x = self._x0 + cl * t - sl * east_m
        y = self._y0 + sl * t + cl * east_m
        z = self._z0 + cf * north_m + sf * up_m
        p = math.hypot(x, y)
        ep2 = WGS84_E2 / (1.0 - WGS84_E2)
        th = math.atan2(z * WGS84_A_M, p * WGS84_B_M)
        st, ct = math.sin(th), math.cos(th)
        lat = math.atan2(z + ep2 * WGS84_B_M * st**3, p - WGS84_E2 * WGS84_A_M * ct**3)
        s = math.sin(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
        # h from the larger of cos/sin (well conditioned at every latitude)
        c = math.cos(lat)
        h = p / c - n if abs(c) > abs(s) else z / s - n * (1.0 - WGS84_E2)
        return math.degrees(lat), math.degrees(math.atan2(y, x)), h
