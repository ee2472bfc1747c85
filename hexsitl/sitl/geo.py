"""NED <-> WGS-84 latitude/longitude/altitude around the home position (local tangent plane).

The world frame is NED with its origin at home, at ground level. Positions convert with the
radii of curvature of the WGS-84 ellipsoid at the home latitude (meridian radius M for north,
prime-vertical radius N cos(lat) for east), which is exact to first order and, for the
kilometre-sized worlds of the simulator, to well below a millimetre of what ground stations
plot. Altitudes are metres above mean sea level (AMSL) = home altitude - z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexsitl.errors import ConfigError

WGS84_A = 6378137.0  # m, semi-major axis
WGS84_E2 = 6.69437999014e-3  # first eccentricity squared

#: the default home: a real place (ground stations ignore 0/0), Amsterdam Nieuw-West.
DEFAULT_HOME = (52.334, 4.865, 0.0)


@dataclass(frozen=True)
class Home:
    """The home position: origin of the NED world frame, on the ground.

    lat, lon: degrees (WGS-84); alt: metres AMSL of the ground at home.
    """

    lat: float = DEFAULT_HOME[0]
    lon: float = DEFAULT_HOME[1]
    alt: float = DEFAULT_HOME[2]

    def __post_init__(self):
        for name, value, limit in (("latitude", self.lat, 89.0), ("longitude", self.lon, 180.0)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and abs(value) <= limit):
                raise ConfigError(f"home {name} must be a number in [-{limit:g}, {limit:g}] degrees, got {value!r}")
        if not (math.isfinite(self.alt) and -500.0 <= self.alt <= 9000.0):
            raise ConfigError(f"home altitude must be in [-500, 9000] m AMSL, got {self.alt!r}")
        object.__setattr__(self, "lat", float(self.lat))
        object.__setattr__(self, "lon", float(self.lon))
        object.__setattr__(self, "alt", float(self.alt))

    @classmethod
    def parse(cls, text: str) -> Home:
        """Parse "LAT,LON,ALT" (degrees, degrees, m AMSL) or "LAT,LON" (altitude 0)."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) not in (2, 3):
            raise ConfigError(f"home must be LAT,LON[,ALT] (degrees, degrees, metres), got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"home must be LAT,LON[,ALT] with numbers, got {text!r}") from None
        return cls(*values)

    @property
    def radii(self) -> tuple[float, float]:
        """(M, N cos lat): metres per radian of latitude and of longitude at home."""
        s = math.sin(math.radians(self.lat))
        w = 1.0 - WGS84_E2 * s * s
        meridian = WGS84_A * (1.0 - WGS84_E2) / w**1.5
        prime = WGS84_A / math.sqrt(w)
        return meridian, prime * math.cos(math.radians(self.lat))

    def to_global(self, ned) -> np.ndarray:
        """(..., 3) NED metres -> (..., 3) (lat deg, lon deg, alt m AMSL)."""
        ned = np.asarray(ned, dtype=float)
        m, n = self.radii
        out = np.empty_like(ned)
        out[..., 0] = self.lat + np.degrees(ned[..., 0] / m)
        out[..., 1] = self.lon + np.degrees(ned[..., 1] / n)
        out[..., 2] = self.alt - ned[..., 2]
        return out

    def to_ned(self, lat, lon, alt) -> np.ndarray:
        """(lat deg, lon deg, alt m AMSL), scalars or arrays -> (..., 3) NED metres."""
        m, n = self.radii
        lat, lon, alt = (np.asarray(v, dtype=float) for v in (lat, lon, alt))
        dlon = (lon - self.lon + 180.0) % 360.0 - 180.0
        return np.stack([np.radians(lat - self.lat) * m, np.radians(dlon) * n, self.alt - alt], axis=-1)

    def to_int(self, ned) -> tuple[int, int, int]:
        """MAVLink integers (lat 1e-7 deg, lon 1e-7 deg, alt mm AMSL) of one NED point (3,)."""
        lat, lon, alt = self.to_global(ned)
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0))
