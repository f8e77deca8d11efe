"""Geodesy of SPEC §4: scenario units -> local east/north/up metres -> WGS-84.

The scenario plane is rotated by ``geo.rotation_deg`` (counter-clockwise from east) and scaled by
``geo.unit_m`` into east/north metres around ``geo.origin``; heights scale by
``geo.vertical_unit_m``. East/north/up -> latitude/longitude is pymap3d's ``enu2geodetic`` on the
WGS-84 ellipsoid (no flat-earth shortcut). The AMSL altitude of a point is
``origin.alt_amsl_m + z * vertical_unit_m`` (z is a height on the terrain's datum, not above the
tangent plane), so the altitude is never taken from the ellipsoidal height pymap3d returns.

MAVLink's MISSION_ITEM_INT carries latitude and longitude as int32 degrees * 1e7: rounded to the
nearest integer here (:func:`to_e7`), never truncated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from gcs_planner.scenario import Geo

#: MISSION_ITEM_INT.x/y scale for global frames.
E7 = 10_000_000


@dataclass(frozen=True)
class GeoPoint:
    """A WGS-84 position: degrees, and metres above mean sea level."""

    lat: float
    lon: float
    alt_amsl_m: float


def scenario_to_enu(x: float, y: float, z: float, geo: Geo) -> tuple[float, float, float]:
    """Scenario units -> (east, north, up) metres around the scenario origin."""
    theta = math.radians(geo.rotation_deg)
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    east = (x * cos_t - y * sin_t) * geo.unit_m
    north = (x * sin_t + y * cos_t) * geo.unit_m
    return east, north, z * geo.vertical_unit_m


def enu_to_scenario(east: float, north: float, up: float, geo: Geo) -> tuple[float, float, float]:
    """The inverse of :func:`scenario_to_enu`."""
    theta = math.radians(geo.rotation_deg)
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    xr, yr = east / geo.unit_m, north / geo.unit_m
    return xr * cos_t + yr * sin_t, -xr * sin_t + yr * cos_t, up / geo.vertical_unit_m


def enu_to_latlon(east: float, north: float, up: float, geo: Geo) -> tuple[float, float]:
    """Latitude and longitude (degrees) of an east/north/up offset from ``geo.origin``."""
    origin = geo.origin
    lat, lon, _h = pymap3d.enu2geodetic(east, north, up, origin.lat, origin.lon,
                                        origin.alt_amsl_m)
    return float(lat), float(lon)


def scenario_to_geodetic(x: float, y: float, z: float, geo: Geo) -> GeoPoint:
    """A scenario point as a WGS-84 position with its SPEC §4 AMSL altitude."""
    east, north, up = scenario_to_enu(x, y, z, geo)
    lat, lon = enu_to_latlon(east, north, up, geo)
    return GeoPoint(lat, lon, geo.origin.alt_amsl_m + z * geo.vertical_unit_m)


def geodetic_to_scenario(point: GeoPoint, geo: Geo) -> tuple[float, float, float]:
    """The inverse of :func:`scenario_to_geodetic` (within the rounding of the inputs)."""
    origin = geo.origin
    z = (point.alt_amsl_m - origin.alt_amsl_m) / geo.vertical_unit_m
    up = z * geo.vertical_unit_m
    height = point.alt_amsl_m
    for _ in range(3):  # the ellipsoidal height the forward conversion gave this point
        east, north, _u = pymap3d.geodetic2enu(point.lat, point.lon, height,
                                               origin.lat, origin.lon, origin.alt_amsl_m)
        _lat, _lon, height = pymap3d.enu2geodetic(east, north, up, origin.lat, origin.lon,
                                                  origin.alt_amsl_m)
    x, y, _ = enu_to_scenario(float(east), float(north), 0.0, geo)
    return x, y, z


def offset_m(origin: GeoPoint, point: GeoPoint) -> tuple[float, float]:
    """(east, north) metres of ``point`` from ``origin`` on the WGS-84 ellipsoid."""
    east, north, _up = pymap3d.geodetic2enu(point.lat, point.lon, point.alt_amsl_m,
                                            origin.lat, origin.lon, origin.alt_amsl_m)
    return float(east), float(north)


def horizontal_distance_m(a: GeoPoint, b: GeoPoint) -> float:
    """The horizontal distance between two positions, metres (local tangent plane at ``a``;
    exact to well under a millimetre over a mission area)."""
    east, north = offset_m(a, b)
    return math.hypot(east, north)


def to_e7(degrees: float) -> int:
    """Degrees -> int32 degrees * 1e7, rounded half away from zero (never truncated)."""
    if not math.isfinite(degrees):
        raise ValueError(f"not a finite angle: {degrees!r}")
    scaled = degrees * E7
    return math.floor(scaled + 0.5) if scaled >= 0 else -math.floor(-scaled + 0.5)


def from_e7(value: int) -> float:
    """int32 degrees * 1e7 -> degrees."""
    return value / E7
