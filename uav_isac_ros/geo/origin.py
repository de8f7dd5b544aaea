"""The plan's origin and the ENU tangent plane at it (CONTRACT section 5, REP-103: x east, y north).

A horizontal plan position (x, y) is the point (x, y, 0) of the tangent plane at the origin; its
latitude and longitude are those of that point (``to_geodetic``). The inverse (``to_enu``) takes the
ellipsoid normal through (lat, lon) and intersects it with the tangent plane, so the two are exact
inverses of each other (not only to the curvature drop of the plane below the ellipsoid, d^2 / 2R,
about 0.08 m at 1 km). The geodesy is pymap3d's ``geodetic2enu`` / ``enu2geodetic`` on WGS84.

Heights: ``alt_m`` is the origin's altitude above mean sea level (the contract's ``origin_alt_m``);
pymap3d is given it as the ellipsoidal height. The geoid separation N (tens of metres) then scales
horizontal distances by N / R (e.g. 48 m: 7.5e-6, 4 mm at 500 m), the same both ways.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ORIGIN_KEYS = ("origin_lat_deg", "origin_lon_deg", "origin_alt_m")
MAX_DISTANCE_M = 50_000.0  # beyond this the tangent plane no longer serves (CONTRACT section 5)


@dataclass(frozen=True)
class Origin:
    """WGS84 latitude and longitude [deg] and altitude AMSL [m] of the plan frame's (0, 0)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"origin {name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"origin lat_deg must be in (-90, 90) (no tangent plane at a pole), got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"origin lon_deg must be in [-180, 180], got {self.lon_deg!r}")

    def to_dict(self) -> dict[str, float]:
        """PLAN.json's ``origin``: ``{lat_deg, lon_deg, alt_m}``."""
        return {"lat_deg": self.lat_deg, "lon_deg": self.lon_deg, "alt_m": self.alt_m}

    def to_scenario_keys(self) -> dict[str, float]:
        """The scenario keys ``origin_lat_deg``, ``origin_lon_deg``, ``origin_alt_m``."""
        return dict(zip(ORIGIN_KEYS, (self.lat_deg, self.lon_deg, self.alt_m)))

    def to_enu(self, lat_deg, lon_deg) -> np.ndarray:
        """Plan positions (k, 2) [m] of ground points (lat, lon) [deg]: where the ellipsoid normal
        through each point meets the tangent plane (exact inverse of ``to_geodetic``)."""
        lat = np.atleast_1d(np.asarray(lat_deg, float))
        lon = np.atleast_1d(np.asarray(lon_deg, float))
        import pymap3d  # here: a scenario without an origin never loads it

        e0, n0, u0 = pymap3d.geodetic2enu(lat, lon, self.alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        e1, n1, u1 = pymap3d.geodetic2enu(lat, lon, self.alt_m + 1.0, self.lat_deg, self.lon_deg, self.alt_m)
        t = -np.asarray(u0) / (np.asarray(u1) - np.asarray(u0))  # the normal's parameter at u = 0
        return np.column_stack((e0 + t * (e1 - e0), n0 + t * (n1 - n0)))

    def to_geodetic(self, xy_m) -> np.ndarray:
        """(lat, lon) [deg], (k, 2), of plan positions (k, 2) [m]: the tangent-plane points (x, y, 0)."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        import pymap3d

        lat, lon, _ = pymap3d.enu2geodetic(xy[:, 0], xy[:, 1], 0.0, self.lat_deg, self.lon_deg, self.alt_m)
        return np.column_stack((np.asarray(lat, float), np.asarray(lon, float)))

    def flat_earth_error_m(self, xy_m) -> np.ndarray:
        """How far a flat-earth shortcut puts each plan position [m], per point: the error this module
        avoids. The shortcut is the best local one, x = N cos(lat0) dlon, y = M dlat with WGS84's
        radii of curvature at the origin (M meridional, N prime vertical)."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        latlon = self.to_geodetic(xy)
        a_m, e2 = 6_378_137.0, 6.69437999014e-3  # WGS84 semi-major axis and first eccentricity squared
        s2 = math.sin(math.radians(self.lat_deg)) ** 2
        n_m = a_m / math.sqrt(1.0 - e2 * s2)
        m_m = a_m * (1.0 - e2) / (1.0 - e2 * s2) ** 1.5
        x = n_m * math.cos(math.radians(self.lat_deg)) * np.radians(latlon[:, 1] - self.lon_deg)
        y = m_m * np.radians(latlon[:, 0] - self.lat_deg)
        return np.hypot(x - xy[:, 0], y - xy[:, 1])
