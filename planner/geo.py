"""Local ENU metres <-> geodetic coordinates (WGS-84), via pymap3d.

ENU is east, north, up relative to a geodetic origin; altitudes are metres above the
origin's ellipsoidal height, which for the short distances of a mission equals the
difference of AMSL altitudes to well below a millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class GeoPoint:
    """A WGS-84 position: degrees and metres above mean sea level."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


def enu_to_geodetic(enu_m: np.ndarray | tuple[float, float, float], origin: GeoPoint) -> GeoPoint:
    """Convert one ENU position (metres from `origin`) to a geodetic point."""
    e, n, u = (float(v) for v in enu_m)
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    return GeoPoint(float(lat), float(lon), float(alt))


def enu_to_geodetic_array(enu_m: np.ndarray, origin: GeoPoint) -> np.ndarray:
    """Convert (N, 3) ENU positions (metres from `origin`) to (N, 3) [lat_deg, lon_deg,
    alt_amsl_m]: the same numbers as `enu_to_geodetic` point by point, in one vectorised
    call (a map of 5000 users takes milliseconds, not seconds)."""
    enu = np.asarray(enu_m, dtype=np.float64).reshape(-1, 3)
    lat, lon, alt = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], origin.lat_deg,
                                         origin.lon_deg, origin.alt_amsl_m)
    return np.column_stack([lat, lon, alt]).astype(np.float64).reshape(-1, 3)


def geodetic_to_enu(point: GeoPoint, origin: GeoPoint) -> np.ndarray:
    """Convert a geodetic point to ENU metres from `origin`."""
    e, n, u = pymap3d.geodetic2enu(
        point.lat_deg,
        point.lon_deg,
        point.alt_amsl_m,
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_amsl_m,
    )
    return np.array([float(e), float(n), float(u)])
