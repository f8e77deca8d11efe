"""Geodetic points (WGS-84 degrees, metres) -> a SPEC §1 scenario in units: the part the GeoJSON
and QGroundControl imports share.

The frame: origin at the start (or given), rotation 0; bounds = the extent of every point and
every zone's circle, plus a margin; ``unit_m`` chosen so that the map spans about 10 units (its
larger side / 10, rounded up to two significant digits), ``vertical_unit_m`` = ``unit_m`` so a
ball stays a ball in metres. Positions go through :func:`gcs_planner.geo.geodetic_to_scenario`
(the inverse of the mission conversion), so a point written out by a mission export comes back
where it was. A point without an altitude lies on the terrain (``[x, y]``) where the mission
conversion would put a point at the terrain's height (SPEC §4: up = z * ``vertical_unit_m``).
``bounds.z`` spans the ground under the map up to 1.5 units above its highest point (or
``altitude_amsl_m``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pymap3d

from gcs_planner import dem
from gcs_planner.errors import ScenarioError
from gcs_planner.geo import GeoPoint, geodetic_to_scenario
from gcs_planner.scenario import Geo, GeoOrigin, Scenario

Role = Literal["start", "goal", "via", "missile", "radar"]
ROLES: tuple[Role, ...] = ("start", "goal", "via", "missile", "radar")
#: The map spans about this many units (SPEC §1's paper map is 10 x 10).
MAP_UNITS = 10.0
#: Default clearance in metres: SPEC §1's defaults (0.1 and 0.05 units) at its default 100 m unit.
DEFAULT_CLEARANCE_M = {"terrain": 10.0, "zones": 5.0}
#: Keys of SPEC §1 the importers pass through from their settings (the rest they compute).
PASSED_KEYS = ("terrain", "limits", "preferences", "planner", "mission")


@dataclass(frozen=True)
class GeoFeature:
    """One input point. ``where`` names it in errors (e.g. ``features.3``)."""

    role: Role
    lat: float
    lon: float
    where: str
    alt_amsl_m: float | None = None
    radius_m: float | None = None
    shape: str | None = None
    intensity: float | None = None


@dataclass
class ImportResult:
    """The scenario, and what the import decided or left out, one line each."""

    scenario: Scenario
    notes: list[str] = field(default_factory=list)


def read_json_file(path: str | Path) -> Any:
    """A JSON file's document; a missing file or bad JSON is one ScenarioError line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError("", f"cannot read {path}: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError("", f"{path} is not valid JSON: {exc}") from None


def nice_unit_m(span_m: float) -> float:
    """span / MAP_UNITS rounded up to two significant digits (a 4.66 km map: 470 m)."""
    raw = max(span_m, 1.0) / MAP_UNITS
    step = 10.0 ** (math.floor(math.log10(raw)) - 1)
    return round(math.ceil(raw / step - 1e-9) * step, 10)


def check_lat_lon(lat: Any, lon: Any, where: str) -> tuple[float, float]:
    for value, name, limit in ((lat, "latitude", 90.0), (lon, "longitude", 180.0)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value) or abs(value) > limit:
            raise ScenarioError(where, f"{name} must be a number in [-{limit:g}, {limit:g}], "
                                f"got {value!r}")
    return float(lat), float(lon)


def number(value: Any, where: str, *, positive: bool = False, allow_none: bool = True
           ) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(where, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(where, f"must be greater than 0, got {value!r}")
    return float(value)


def build_scenario(features: Sequence[GeoFeature], settings: dict[str, Any], *, name: str,
                   origin: dict[str, Any] | None = None, unit_m: float | None = None,
                   vertical_unit_m: float | None = None, margin_m: float | None = None,
                   clearance_m: dict[str, Any] | None = None,
                   altitude_amsl_m: Sequence[float] | None = None,
                   bounds_m: tuple[float, float, float, float] | None = None,
                   terrain_files: dem.TerrainFiles | None = None,
                   notes: list[str] | None = None) -> ImportResult:
    """The scenario of ``features`` with ``settings`` (SPEC §1 terrain, limits without
    clearance, preferences, planner, mission). ``bounds_m`` (east/north metres from the origin)
    replaces extent + margin, as a QGC inclusion fence does. Errors name the offending item."""
    notes = list(notes or [])
    starts = [f for f in features if f.role == "start"]
    goals = [f for f in features if f.role == "goal"]
    for role, found in (("start", starts), ("goal", goals)):
        if len(found) != 1:
            where = ", ".join(f.where for f in found) or "features"
            raise ScenarioError(where, f"needs exactly one {role}, found {len(found)}")
    start = starts[0]
    for f in features:
        if f.role in ("missile", "radar") and f.radius_m is None:
            raise ScenarioError(f"{f.where}.radius_m", f"a {f.role} needs its radius in metres")
    settings = dict(settings)
    limits = dict(settings.get("limits") or {})
    if "clearance" in limits:
        raise ScenarioError("limits.clearance", "give clearance in metres as clearance_m "
                            "({\"terrain\": m, \"zones\": m}); units depend on the map's size")

    geo_origin = _origin(start, origin, settings.get("terrain"), terrain_files)
    east, north = _enu(features, geo_origin)
    radii = np.array([f.radius_m or 0.0 for f in features])
    if bounds_m is None:
        lo_e, hi_e = float(np.min(east - radii)), float(np.max(east + radii))
        lo_n, hi_n = float(np.min(north - radii)), float(np.max(north + radii))
        span = max(hi_e - lo_e, hi_n - lo_n)
        margin = margin_m if margin_m is not None else max(0.1 * span, float(radii.max()), 50.0)
        bounds_m = (lo_e - margin, hi_e + margin, lo_n - margin, hi_n + margin)
        notes.append(f"bounds: the points' extent and a {margin:.0f} m margin")
    span_m = max(bounds_m[1] - bounds_m[0], bounds_m[3] - bounds_m[2])
    unit = unit_m if unit_m is not None else nice_unit_m(span_m)
    vertical = vertical_unit_m if vertical_unit_m is not None else unit
    geo = Geo(origin=geo_origin, unit_m=unit, vertical_unit_m=vertical, rotation_deg=0.0)
    chosen = "" if unit_m is not None else " (chosen: the map spans about 10 units)"
    notes.append(
        f"unit_m {unit:g} m{chosen}"
        f": bounds {(bounds_m[1] - bounds_m[0]) / unit:.2f} x "
        f"{(bounds_m[3] - bounds_m[2]) / unit:.2f} units "
        f"({(bounds_m[1] - bounds_m[0]) / 1000:.2f} x {(bounds_m[3] - bounds_m[2]) / 1000:.2f} km)"
        f"; origin {geo_origin.lat:.7f}, {geo_origin.lon:.7f}, {geo_origin.alt_amsl_m:.1f} m AMSL")

    doc: dict[str, Any] = {"version": 1, "name": name}
    for key in PASSED_KEYS:
        if key in settings and settings[key] is not None:
            doc[key] = settings[key]
    doc.setdefault("terrain", {"kind": "flat", "height": 0.0})
    clearance = dict(DEFAULT_CLEARANCE_M)
    for key, value in (clearance_m or {}).items():
        if key not in clearance:
            raise ScenarioError(f"clearance_m.{key}", "unknown key (terrain or zones)")
        checked = number(value, f"clearance_m.{key}", allow_none=False)
        assert checked is not None
        if checked < 0:
            raise ScenarioError(f"clearance_m.{key}", f"must be >= 0, got {value!r}")
        clearance[key] = checked
    limits["clearance"] = {"terrain": clearance["terrain"] / vertical,
                           "zones": clearance["zones"] / unit}
    doc["limits"] = limits
    doc["geo"] = geo.model_dump(mode="json")
    x0, x1, y0, y1 = (v / unit for v in bounds_m)
    doc["bounds"] = {"x": [_down(x0), _up(x1)], "y": [_down(y0), _up(y1)], "z": [0.0, 1.5]}
    points = [_point(f, geo) for f in features]
    for f, (x, y) in zip(features, points, strict=True):
        if not (doc["bounds"]["x"][0] <= x <= doc["bounds"]["x"][1]
                and doc["bounds"]["y"][0] <= y <= doc["bounds"]["y"][1]):
            raise ScenarioError(f.where, f"the {f.role} at {f.lat:.7f}, {f.lon:.7f} lies "
                                "outside the map's bounds (the inclusion fence's square)")
    doc.update(_placed(features, points, geo))
    # bounds.z: from the ground under the map (the terrain built once, with z = [0, 1.5]) to 1.5
    # units above its highest point, or as given
    ground = Scenario.from_dict(doc, terrain_files=terrain_files)
    if any(f.alt_amsl_m is None for f in features):
        # a point on the ground is where the mission conversion puts [x, y, h(x, y)] (SPEC §4:
        # up = z * vertical_unit_m), so invert that, now that the terrain is known
        points = _on_the_ground(features, points, ground, geo)
        doc.update(_placed(features, points, geo))
        ground = Scenario.from_dict(doc, terrain_files=terrain_files)
    doc["bounds"]["z"] = _vertical_bounds(ground, features, geo, altitude_amsl_m)
    if isinstance(doc["terrain"], dict) and doc["terrain"].get("kind") == "geotiff":
        doc["terrain"] = dict(doc["terrain"], path=ground.terrain.model_dump()["path"])
    scenario = Scenario.from_dict(doc, terrain_files=terrain_files)
    return ImportResult(scenario, notes)


def _origin(start: GeoFeature, given: dict[str, Any] | None, terrain: Any,
            terrain_files: dem.TerrainFiles | None) -> GeoOrigin:
    if given is not None:
        if not isinstance(given, dict):
            raise ScenarioError("origin", "must be {\"lat\", \"lon\", \"alt_amsl_m\"}")
        lat, lon = check_lat_lon(given.get("lat"), given.get("lon"), "origin")
        alt = number(given.get("alt_amsl_m"), "origin.alt_amsl_m")
        unknown = set(given) - {"lat", "lon", "alt_amsl_m"}
        if unknown:
            raise ScenarioError(f"origin.{sorted(unknown)[0]}", "unknown key")
        if alt is None:
            raise ScenarioError("origin.alt_amsl_m", "the origin needs its AMSL altitude")
        return GeoOrigin(lat=lat, lon=lon, alt_amsl_m=alt)
    if start.alt_amsl_m is not None:
        return GeoOrigin(lat=start.lat, lon=start.lon, alt_amsl_m=start.alt_amsl_m)
    if isinstance(terrain, dict) and terrain.get("kind") == "geotiff":
        located = dem.locate(str(terrain.get("path", "")), terrain_files)
        if located is None:
            raise ScenarioError("terrain.path", f"{terrain.get('path')!r} is relative and there "
                                "is no file it could be relative to")
        band = terrain.get("band", 1)
        try:
            ground = dem.elevations_at(located, band if isinstance(band, int) else 1,
                                       [start.lat], [start.lon], [start.where])
        except dem.DemError as exc:
            raise ScenarioError(exc.field, exc.message) from None
        return GeoOrigin(lat=start.lat, lon=start.lon, alt_amsl_m=round(float(ground[0]), 3))
    raise ScenarioError(start.where, "the start needs its ground's AMSL altitude (alt_m), a "
                        "geotiff terrain to read it from, or an origin with alt_amsl_m")


def _enu(features: Sequence[GeoFeature], origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray]:
    lat = np.array([f.lat for f in features])
    lon = np.array([f.lon for f in features])
    east, north, _ = pymap3d.geodetic2enu(lat, lon, np.full(lat.shape, origin.alt_amsl_m),
                                          origin.lat, origin.lon, origin.alt_amsl_m)
    return np.asarray(east, dtype=np.float64), np.asarray(north, dtype=np.float64)


def _point(f: GeoFeature, geo: Geo) -> tuple[float, float]:
    if f.alt_amsl_m is not None:
        x, y, _ = geodetic_to_scenario(GeoPoint(f.lat, f.lon, f.alt_amsl_m), geo)
        return x, y
    east, north, _ = pymap3d.geodetic2enu(f.lat, f.lon, geo.origin.alt_amsl_m, geo.origin.lat,
                                          geo.origin.lon, geo.origin.alt_amsl_m)
    # up = 0 (the tangent plane, as the DEM's nodes): the ellipsoidal height of that point
    for _ in range(3):
        _lat, _lon, h = pymap3d.enu2geodetic(float(east), float(north), 0.0, geo.origin.lat,
                                             geo.origin.lon, geo.origin.alt_amsl_m)
        east, north, _ = pymap3d.geodetic2enu(f.lat, f.lon, h, geo.origin.lat, geo.origin.lon,
                                              geo.origin.alt_amsl_m)
    return float(east) / geo.unit_m, float(north) / geo.unit_m


def _on_the_ground(features: Sequence[GeoFeature], points: Sequence[tuple[float, float]],
                   ground: Scenario, geo: Geo) -> list[tuple[float, float]]:
    from gcs_planner.terrain import terrain_from_spec

    terrain = terrain_from_spec(ground.terrain)
    placed = []
    for f, (x, y) in zip(features, points, strict=True):
        if f.alt_amsl_m is None:
            for _ in range(3):  # h varies slowly: each pass moves the point by millimetres
                alt = geo.origin.alt_amsl_m + terrain.height_at(x, y) * geo.vertical_unit_m
                x, y, _z = geodetic_to_scenario(GeoPoint(f.lat, f.lon, alt), geo)
        placed.append((x, y))
    return placed


def _placed(features: Sequence[GeoFeature], points: Sequence[tuple[float, float]],
            geo: Geo) -> dict[str, Any]:
    def at(f: GeoFeature, xy: tuple[float, float]) -> list[float]:
        # 1e-9 units: well under a millimetre at any unit_m a map of the Earth has
        x, y = round(xy[0], 9) + 0.0, round(xy[1], 9) + 0.0
        if f.alt_amsl_m is None:
            return [x, y]
        return [x, y, round((f.alt_amsl_m - geo.origin.alt_amsl_m) / geo.vertical_unit_m, 9)]

    placed: dict[str, Any] = {"missiles": [], "radars": [], "vias": []}
    for f, xy in zip(features, points, strict=True):
        if f.role in ("start", "goal"):
            placed[f.role] = at(f, xy)
        elif f.role == "via":
            placed["vias"].append(at(f, xy))
        else:
            zone: dict[str, Any] = {"at": at(f, xy), "radius": (f.radius_m or 0.0) / geo.unit_m}
            if f.shape is not None:
                zone["shape"] = f.shape
            if f.role == "radar" and f.intensity is not None:
                zone["intensity"] = f.intensity
            placed["missiles" if f.role == "missile" else "radars"].append(zone)
    return placed


def _vertical_bounds(ground: Scenario, features: Sequence[GeoFeature], geo: Geo,
                     altitude_amsl_m: Sequence[float] | None) -> list[float]:
    from gcs_planner.terrain import terrain_from_spec

    if altitude_amsl_m is not None:
        if len(altitude_amsl_m) != 2 or not altitude_amsl_m[0] < altitude_amsl_m[1]:
            raise ScenarioError("altitude_amsl_m", "must be [low, high] with low < high")
        low, high = ((a - geo.origin.alt_amsl_m) / geo.vertical_unit_m for a in altitude_amsl_m)
        return [low, high]
    terrain = terrain_from_spec(ground.terrain)
    # a DEM's own nodes, else a fine sample of the map
    xs = getattr(terrain, "xs", np.linspace(*ground.bounds.x, 201))
    ys = getattr(terrain, "ys", np.linspace(*ground.bounds.y, 201))
    heights = terrain.height(*np.meshgrid(xs, ys))
    alts = [(f.alt_amsl_m - geo.origin.alt_amsl_m) / geo.vertical_unit_m
            for f in features if f.alt_amsl_m is not None]
    low = min(float(heights.min()), *alts) if alts else float(heights.min())
    high = max(float(heights.max()) + 1.5, *(a + 0.1 for a in alts)) if alts else float(
        heights.max()) + 1.5
    return [_down(min(low, 0.0)), _up(high)]


def _down(value: float) -> float:
    return math.floor(value * 1000.0) / 1000.0


def _up(value: float) -> float:
    return math.ceil(value * 1000.0) / 1000.0
