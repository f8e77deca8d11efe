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

import json
import math
from pathlib import Path
from typing import Any

import pymap3d

from gcs_planner import dem
from gcs_planner.errors import MissionError, ScenarioError
from gcs_planner.geo import GeoPoint, from_e7, geodetic_to_scenario
from gcs_planner.imports.geodetic import (
    GeoFeature,
    ImportResult,
    build_scenario,
    check_lat_lon,
    number,
)
from gcs_planner.mission.formats import import_qgc_plan as read_plan_items
from gcs_planner.mission.items import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
from gcs_planner.scenario import Scenario

#: MAV_CMD_NAV_* items that fly to a position: WAYPOINT, LOITER_UNLIM, LOITER_TURNS,
#: LOITER_TIME, LAND, TAKEOFF, LOITER_TO_ALT, SPLINE_WAYPOINT, VTOL_TAKEOFF, VTOL_LAND.
POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})
TAKEOFF = frozenset({22, 84})
AMSL_FRAMES = frozenset({MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})


def scenario_from_qgc_plan(doc: Any, *, vias: bool = False,
                           terrain_files: dem.TerrainFiles | None = None,
                           **options: Any) -> Scenario:
    """The scenario of a parsed .plan document; ScenarioError names the item."""
    return import_qgc_plan(doc, vias=vias, terrain_files=terrain_files, **options).scenario


def load_qgc_plan(path: str | Path, *, vias: bool = False, **options: Any) -> ImportResult:
    """Read a .plan file (a geotiff terrain's path is relative to it)."""
    file = Path(path)
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError("", f"cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError("", f"{path} is not valid JSON: {exc}") from None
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
    try:
        mission = read_plan_items(json.dumps(doc))
    except MissionError as exc:
        raise ScenarioError("mission", str(exc).removeprefix("plan: ")) from None
    notes: list[str] = []
    home = mission.home
    assert home is not None  # import_qgc_plan requires plannedHomePosition
    items = [i for i in mission.items if i.command in POSITIONAL and i.is_global
             and (i.x, i.y) != (0, 0)]
    if mission.autopilot == "ardupilot":
        items = items[1:]  # item 0 is the planned home itself
    if (home.lat, home.lon) == (0.0, 0.0):
        if not items:
            raise ScenarioError("mission.plannedHomePosition", "no home and no positional item")
        first = items.pop(0)
        home_lat, home_lon, home_alt = from_e7(first.x), from_e7(first.y), None
        notes.append("start: the first item (the plan has no planned home)")
    else:
        home_lat, home_lon, home_alt = home.lat, home.lon, home.alt_amsl_m
    if not [i for i in items if i.command not in TAKEOFF]:
        raise ScenarioError("mission.items", "no item with a position after the start (take-offs "
                            "aside): the plan has no goal")
    check_lat_lon(home_lat, home_lon, "mission.plannedHomePosition")
    last = [i for i in items if i.command not in TAKEOFF][-1]
    features = [
        GeoFeature("start", home_lat, home_lon, "mission.plannedHomePosition",
                   alt_amsl_m=home_alt),
        GeoFeature("goal", from_e7(last.x), from_e7(last.y), f"mission.items.{last.seq}"),
    ]
    notes.append(f"goal: item {last.seq} (command {last.command}), on the ground beneath it")
    between = [i for i in items[:items.index(last)] if i.command not in TAKEOFF]
    if vias:
        for item in between:
            features.append(GeoFeature("via", from_e7(item.x), from_e7(item.y),
                                       f"mission.items.{item.seq}"))
    elif between:
        notes.append(f"{len(between)} waypoint{'s' if len(between) != 1 else ''} between start "
                     "and goal not used (vias on request)")

    inclusion: list[tuple[float, float, float]] = []
    for k, circle in enumerate(mission.fence):
        where = f"geoFence.circles.{k}"
        check_lat_lon(circle.lat, circle.lon, where)
        number(circle.radius_m, f"{where}.circle.radius", positive=True)
        if circle.inclusion:
            inclusion.append((circle.lat, circle.lon, circle.radius_m))
        else:
            features.append(GeoFeature("missile", circle.lat, circle.lon, where,
                                       radius_m=circle.radius_m, shape="cylinder"))
    if len(inclusion) > 1:
        raise ScenarioError("geoFence.circles", f"{len(inclusion)} inclusion circles: the "
                            "intersection of several inclusion fences is not modelled yet")
    rally = (doc.get("rallyPoints") or {}).get("points") or []
    if rally:
        notes.append(f"{len(rally)} rally point{'s' if len(rally) != 1 else ''} not used")

    sections = dict(settings or {})
    sections.setdefault("mission", {"autopilot": mission.autopilot})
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
            alt = item.z
        elif item.frame in RELATIVE_FRAMES:
            alt = origin.alt_amsl_m + item.z
        elif item.frame in TERRAIN_FRAMES:
            alt = ground_m + item.z
        else:
            raise ScenarioError(feature.where, f"frame {item.frame} is not a global frame")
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
