"""Local east-north-up metres around a home point <-> WGS84, with pyproj.

Horizontally the local frame is the azimuthal equidistant projection centred on home
(``+proj=aeqd`` on the WGS84 ellipsoid): a point's distance and bearing from home are the
geodesic ones, so a planned leg keeps its length on the ground to well under a millimetre per
kilometre near home. Vertically ``z`` is the altitude above home, ``alt_amsl = home + z``, as
the vehicle flies it, not the height above home's tangent plane (which falls below the curved
Earth by d^2 / 2R, 31 m at 20 km). The two directions are exact inverses to ~1e-9 m
(``tests/geo/test_frames.py`` checks under 1 mm within 20 km).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pyproj import Transformer

from ..errors import InputError


@dataclass(frozen=True)
class Home:
    """Origin of the local frame (z = 0 is the home altitude)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def __post_init__(self):
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise InputError(f"home latitude {self.lat_deg!r} is not in [-90, 90] degrees")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise InputError(f"home longitude {self.lon_deg!r} is not in [-180, 180] degrees")
        if not math.isfinite(self.alt_amsl_m):
            raise InputError(f"home altitude {self.alt_amsl_m!r} is not a finite number")


@dataclass(frozen=True)
class LocalFrame:
    """ENU metres around ``home`` <-> (latitude, longitude, altitude AMSL)."""

    home: Home

    @cached_property
    def _to_lonlat(self) -> Transformer:
        h = self.home
        # always_xy: (x, y) = (east, north) in, (lon, lat) out.
        return Transformer.from_crs(
            f"+proj=aeqd +lat_0={h.lat_deg!r} +lon_0={h.lon_deg!r} +ellps=WGS84 +units=m +no_defs",
            "EPSG:4326", always_xy=True)

    def to_wgs84(self, enu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 3) east, north, up metres -> (lat_deg, lon_deg, alt_amsl_m), each (N,)."""
        p = np.atleast_2d(np.asarray(enu, dtype=np.float64))
        lon, lat = self._to_lonlat.transform(p[:, 0], p[:, 1])
        return np.asarray(lat), np.asarray(lon), p[:, 2] + self.home.alt_amsl_m

    def to_enu(self, lat_deg, lon_deg, alt_amsl_m) -> np.ndarray:
        """Latitude, longitude (degrees) and altitude AMSL (m) -> (N, 3) east, north, up metres."""
        lat = np.atleast_1d(np.asarray(lat_deg, dtype=np.float64))
        lon = np.atleast_1d(np.asarray(lon_deg, dtype=np.float64))
        alt = np.atleast_1d(np.asarray(alt_amsl_m, dtype=np.float64))
        e, n = self._to_lonlat.transform(lon, lat, direction="INVERSE")
        return np.column_stack([np.asarray(e), np.asarray(n), np.broadcast_to(alt, lat.shape) - self.home.alt_amsl_m])
