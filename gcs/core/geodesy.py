"""Geodetic points (lat, lon, alt) and their offsets in metres, as PX4 maps GPS into its local frame.

PX4's EKF2 puts its local NED origin at its first GPS fix and maps latitude/longitude to metres with
an azimuthal equidistant projection on a sphere of radius 6371000 m (PX4 lib/geo, MapProjection);
altitude maps to -down one to one. The offsets here use the same projection, so that a vehicle's
LOCAL_POSITION_NED plus the offset of its EKF origin from the world origin is where PX4 would put
it had its origin been the world origin (to within d^2 / R: 0.02 mm for origins 100 m apart).
One degE7 step (1e-7 deg, the wire's resolution) is 1.11 cm of latitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6371000.0  # PX4's CONSTANTS_RADIUS_OF_EARTH
ALT_RANGE_M = (-1000.0, 100000.0)  # accepted altitudes (AMSL): below any shore to above any aircraft


@dataclass(frozen=True)
class GeoPoint:
    """A point on the earth: latitude and longitude (deg, WGS-84 as GPS reports them), altitude (m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


def lla_problem(lat_deg: float, lon_deg: float, alt_m: float) -> str | None:
    """Why (lat, lon, alt) is not a usable point (None if it is): finite, |lat| <= 90, |lon| <= 180,
    altitude within ``ALT_RANGE_M``."""
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lat_deg, lon_deg, alt_m)):
        return "latitude, longitude and altitude must be numbers"
    if not all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_m)):
        return "latitude, longitude and altitude must be finite"
    if abs(lat_deg) > 90.0:
        return f"latitude {lat_deg:g} deg is outside [-90, 90]"
    if abs(lon_deg) > 180.0:
        return f"longitude {lon_deg:g} deg is outside [-180, 180]"
    if not ALT_RANGE_M[0] <= alt_m <= ALT_RANGE_M[1]:
        return f"altitude {alt_m:g} m is outside [{ALT_RANGE_M[0]:g}, {ALT_RANGE_M[1]:g}]"
    return None


def offset_neu_m(origin: GeoPoint, point: GeoPoint) -> tuple[float, float, float]:
    """``point`` relative to ``origin``: (north, east, up) in metres on the plane tangent at ``origin``
    (PX4's projection: the distance along the sphere is kept, in the direction of ``point``)."""
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    lat, lon = math.radians(point.lat_deg), math.radians(point.lon_deg)
    s0, c0, s, c = math.sin(lat0), math.cos(lat0), math.sin(lat), math.cos(lat)
    dlon = lon - lon0
    n_raw = c0 * s - s0 * c * math.cos(dlon)  # sin(distance) times the direction's north part
    e_raw = c * math.sin(dlon)
    sin_d = math.hypot(n_raw, e_raw)
    d = math.atan2(sin_d, s0 * s + c0 * c * math.cos(dlon))  # the angular distance, exact near zero too
    k = d / sin_d if sin_d > 0.0 else 1.0
    return k * n_raw * EARTH_RADIUS_M, k * e_raw * EARTH_RADIUS_M, point.alt_m - origin.alt_m


def displaced(origin: GeoPoint, north_m: float, east_m: float, up_m: float) -> GeoPoint:
    """The point at (north, east, up) metres from ``origin``: the inverse of ``offset_neu_m``
    (PX4's MapProjection::reproject)."""
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
    d = math.hypot(x, y)
    if d == 0.0:
        return GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m + up_m)
    s0, c0, sd, cd = math.sin(lat0), math.cos(lat0), math.sin(d), math.cos(d)
    lat = math.asin(max(-1.0, min(1.0, cd * s0 + x * sd * c0 / d)))
    lon = lon0 + math.atan2(y * sd, d * c0 * cd - x * s0 * sd)
    lon_deg = (math.degrees(lon) + 180.0) % 360.0 - 180.0
    return GeoPoint(math.degrees(lat), lon_deg, origin.alt_m + up_m)
