"""QGroundControl ``.plan`` -> a SPEC §1 scenario.

- The start is the planned home position (the launch point), the goal the mission's last item
  with a position (on the ground beneath it: the model's goal lies on the terrain); with
  ``vias=True`` the positional items in between become vias at their altitudes (relative to
  home, AMSL, or above the terrain, by their frame). Take-off items are not vias.
- Geofence circles: an exclusion circle is a cylinder kill zone of its radius; one inclusion
  circle gives the bounds: the largest square inside it, so every planned path stays inside the
  fence. Polygon fences, and more than one inclusion circle, are refused: they are not modelled
  yet, and a fence is never dropped silently.
- Rally points are not used (the import says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pymap3d

from gcs_planner import dem
from gcs_planner.errors import ScenarioError
from gcs_planner.geo import GeoPoint, geodetic_to_scenario
from gcs_planner.imports.geodetic import (
    GeoFeature,
    ImportResult,
    build_scenario,
    check_lat_lon,
    number,
    read_json_file,
)
from gcs_planner.scenario import Scenario

#: MAV_CMD_NAV_* items that fly to a position: WAYPOINT, LOITER_UNLIM, LOITER_TURNS,
#: LOITER_TIME, LAND, TAKEOFF, LOITER_TO_ALT, SPLINE_WAYPOINT, VTOL_TAKEOFF, VTOL_LAND.
POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})
TAKEOFF = frozenset({22, 84})
#: MAV_FRAME numbers (the file's own, read without MAVLink's tables): GLOBAL(_INT) is AMSL,
#: GLOBAL_RELATIVE_ALT(_INT) above home, GLOBAL_TERRAIN_ALT(_INT) above the ground.
AMSL_FRAMES = frozenset({0, 5})
RELATIVE_FRAMES = frozenset({3, 6})
TERRAIN_FRAMES = frozenset({10, 11})
GLOBAL_FRAMES = AMSL_FRAMES | RELATIVE_FRAMES | TERRAIN_FRAMES
#: QGC's firmwareType: MAV_AUTOPILOT_PX4 (ArduPilot's is 3; anything else is taken as it)
PX4 = 12


@dataclass(frozen=True)
class _Item:
    """A positional SimpleItem of the plan: where, at which altitude in which frame."""

    index: int
    command: int
    frame: int
    lat: float
    lon: float
    alt: float


def scenario_from_qgc_plan(doc: Any, *, vias: bool = False,
                           terrain_files: dem.TerrainFiles | None = None,
                           **options: Any) -> Scenario:
    """The scenario of a parsed .plan document; ScenarioError names the item."""
    return import_qgc_plan(doc, vias=vias, terrain_files=terrain_files, **options).scenario


def load_qgc_plan(path: str | Path, *, vias: bool = False, **options: Any) -> ImportResult:
    """Read a .plan file (a geotiff terrain's path is relative to it)."""
    file = Path(path)
    doc = read_json_file(file)
    options.setdefault("name", file.stem)
    return import_qgc_plan(doc, vias=vias,
                           terrain_files=dem.TerrainFiles(file.absolute().parent), **options)


def import_qgc_plan(doc: Any, *, vias: bool = False,
                    terrain_files: dem.TerrainFiles | None = None, name: str = "qgc-plan",
                    settings: dict[str, Any] | None = None,
                    clearance_m: dict[str, Any] | None = None, unit_m: float | None = None,
                    margin_m: float | None = None) -> ImportResult:
    """The scenario of a parsed .plan document, and the import's notes. ``settings`` are SPEC
    §1 sections (terrain, limits, preferences, planner, mission) to use as they are."""
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise ScenarioError("fileType", "a QGroundControl plan has fileType 'Plan'")
    fence = doc.get("geoFence") or {}
    if not isinstance(fence, dict):
        raise ScenarioError("geoFence", "must be an object")
    polygons = fence.get("polygons") or []
    if polygons:
        kind = "an inclusion" if isinstance(polygons[0], dict) and polygons[0].get(
            "inclusion", True) else "an exclusion"
        raise ScenarioError("geoFence.polygons.0", f"{kind} polygon fence: polygon fences are "
                            "not modelled yet (circles are: an exclusion circle is a cylinder "
                            "kill zone, an inclusion circle the bounds); draw it as circles or "
                            "remove it")
    mission_doc = doc.get("mission")
    if not isinstance(mission_doc, dict):
        raise ScenarioError("mission", "the plan has no mission")
    autopilot = "px4" if mission_doc.get("firmwareType") == PX4 else "ardupilot"
    home_doc = mission_doc.get("plannedHomePosition")
    if not (isinstance(home_doc, list) and len(home_doc) == 3):
        raise ScenarioError("mission.plannedHomePosition", "must be [lat, lon, alt]")
    home_lat, home_lon = check_lat_lon(home_doc[0], home_doc[1], "mission.plannedHomePosition")
    home_alt = number(home_doc[2], "mission.plannedHomePosition")
    items = _positional_items(mission_doc.get("items"))
    notes: list[str] = []
    if (home_lat, home_lon) == (0.0, 0.0) or home_alt is None:
        if not items:
            raise ScenarioError("mission.plannedHomePosition", "no home and no positional item")
        first = items.pop(0)
        home_lat, home_lon, home_alt = first.lat, first.lon, None
        notes.append("start: the first item (the plan has no planned home)")
    if not [i for i in items if i.command not in TAKEOFF]:
        raise ScenarioError("mission.items", "no item with a position after the start (take-offs "
                            "aside): the plan has no goal")
    last = [i for i in items if i.command not in TAKEOFF][-1]
    features = [
        GeoFeature("start", home_lat, home_lon, "mission.plannedHomePosition",
                   alt_amsl_m=home_alt),
        GeoFeature("goal", last.lat, last.lon, f"mission.items.{last.index}"),
    ]
    notes.append(f"goal: item {last.index} (command {last.command}), on the ground beneath it")
    between = [i for i in items[:items.index(last)] if i.command not in TAKEOFF]
    if vias:
        for item in between:
            features.append(GeoFeature("via", item.lat, item.lon,
                                       f"mission.items.{item.index}"))
    elif between:
        notes.append(f"{len(between)} waypoint{'s' if len(between) != 1 else ''} between start "
                     "and goal not used (vias on request)")

    inclusion: list[tuple[float, float, float]] = []
    circles = fence.get("circles") or []
    if not isinstance(circles, list):
        raise ScenarioError("geoFence.circles", "must be a list")
    for k, entry in enumerate(circles):
        where = f"geoFence.circles.{k}"
        circle = entry.get("circle") if isinstance(entry, dict) else None
        centre = circle.get("center") if isinstance(circle, dict) else None
        if not (isinstance(circle, dict) and isinstance(centre, list) and len(centre) == 2):
            raise ScenarioError(where, "must be {\"circle\": {\"center\": [lat, lon], "
                                "\"radius\": m}, \"inclusion\": bool}")
        lat, lon = check_lat_lon(centre[0], centre[1], f"{where}.circle.center")
        radius = number(circle.get("radius"), f"{where}.circle.radius", positive=True,
                        allow_none=False)
        assert radius is not None
        if entry.get("inclusion", False) is True:
            inclusion.append((lat, lon, radius))
        else:
            features.append(GeoFeature("missile", lat, lon, where, radius_m=radius,
                                       shape="cylinder"))
    if len(inclusion) > 1:
        raise ScenarioError("geoFence.circles", f"{len(inclusion)} inclusion circles: the "
                            "intersection of several inclusion fences is not modelled yet")
    rally = (doc.get("rallyPoints") or {}).get("points") or []
    if rally:
        notes.append(f"{len(rally)} rally point{'s' if len(rally) != 1 else ''} not used")

    sections = dict(settings or {})
    sections.setdefault("mission", {"autopilot": autopilot})
    first_pass = build_scenario(features, sections, name=name, unit_m=unit_m,
                                margin_m=margin_m, clearance_m=clearance_m,
                                bounds_m=_inscribed_square(inclusion[0], features[0],
                                                           home_alt) if inclusion else None,
                                terrain_files=terrain_files, notes=notes)
    if not (vias and between):
        if inclusion:
            first_pass.notes.append("bounds: the largest square inside the inclusion circle")
        return first_pass
    # vias at their altitudes: relative to home, AMSL, or above the ground (now known)
    origin = first_pass.scenario.geo.origin
    ground = _ground_m(first_pass.scenario, [f for f in features if f.role == "via"])
    placed = []
    for feature, item, ground_m in zip([f for f in features if f.role == "via"], between,
                                       ground, strict=True):
        if item.frame in AMSL_FRAMES:
            alt = item.alt
        elif item.frame in RELATIVE_FRAMES:
            alt = origin.alt_amsl_m + item.alt
        else:
            alt = ground_m + item.alt
        placed.append(GeoFeature("via", feature.lat, feature.lon, feature.where,
                                 alt_amsl_m=alt))
    features = [f for f in features if f.role != "via"] + placed
    result = build_scenario(features, sections, name=name, unit_m=unit_m, margin_m=margin_m,
                            clearance_m=clearance_m,
                            origin=first_pass.scenario.geo.origin.model_dump(),
                            bounds_m=_inscribed_square(inclusion[0], features[0], home_alt)
                            if inclusion else None, terrain_files=terrain_files, notes=notes)
    if inclusion:
        result.notes.append("bounds: the largest square inside the inclusion circle")
    return result


def _positional_items(items: Any) -> list[_Item]:
    """The plan's SimpleItems that fly to a position in a global frame, in order."""
    if not isinstance(items, list):
        raise ScenarioError("mission.items", "must be a list")
    found = []
    for k, entry in enumerate(items):
        where = f"mission.items.{k}"
        if not isinstance(entry, dict):
            raise ScenarioError(where, "must be an object")
        if entry.get("type") != "SimpleItem":
            raise ScenarioError(where, f"a {entry.get('complexItemType') or entry.get('type')!r} "
                                "item is not modelled yet: only SimpleItems are")
        command, frame, params = entry.get("command"), entry.get("frame"), entry.get("params")
        if not isinstance(command, int) or not isinstance(frame, int):
            raise ScenarioError(where, "command and frame must be integers")
        if not (isinstance(params, list) and len(params) == 7):
            raise ScenarioError(f"{where}.params", "must have 7 values")
        if command not in POSITIONAL or frame not in GLOBAL_FRAMES:
            continue
        if params[4] in (0, None) and params[5] in (0, None):
            continue  # QGC writes 0, 0 for "here" (a take-off at home)
        lat, lon = check_lat_lon(params[4], params[5], f"{where}.params")
        alt = number(params[6], f"{where}.params", allow_none=False)
        assert alt is not None
        found.append(_Item(k, command, frame, lat, lon, alt))
    return found


def _inscribed_square(circle: tuple[float, float, float], start: GeoFeature,
                      home_alt: float | None) -> tuple[float, float, float, float]:
    """East/north metres, from the start, of the largest axis-aligned square in the circle."""
    lat, lon, radius = circle
    h = home_alt if home_alt is not None else 0.0
    east, north, _ = pymap3d.geodetic2enu(lat, lon, h, start.lat, start.lon, h)
    half = radius / math.sqrt(2.0)
    return (float(east) - half, float(east) + half, float(north) - half, float(north) + half)


def _ground_m(scenario: Scenario, features: list[GeoFeature]) -> list[float]:
    """The AMSL altitude of the scenario's terrain (the DEM's, when it has one) under each
    feature."""
    from gcs_planner.terrain import terrain_from_spec

    terrain = terrain_from_spec(scenario.terrain)
    geo = scenario.geo
    heights = []
    for f in features:
        x, y, _ = geodetic_to_scenario(GeoPoint(f.lat, f.lon, geo.origin.alt_amsl_m), geo)
        heights.append(geo.origin.alt_amsl_m + terrain.height_at(x, y) * geo.vertical_unit_m)
    return heights
