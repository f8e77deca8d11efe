"""SPEC §4: a planning result -> the MISSION_ITEM_INT list an ArduPilot or PX4 vehicle flies.

Altitudes (z) are rounded to the millimetre; lat/lon to the nearest 1e-7 degree."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Literal

from pydantic import ValidationError

from gcs_planner.errors import GcsPlannerError, MissionError
from gcs_planner.geo import GeoPoint, scenario_to_geodetic, to_e7
from gcs_planner.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_MISSION,
    FenceCircle,
    Mission,
    MissionItem,
    Threat,
    validate_items,
)
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Missile, Radar, Scenario, resolve_point
from gcs_planner.terrain import terrain_from_spec

#: altitude_frame -> MAV_FRAME (SPEC §4).
FRAMES = {
    "amsl": MAV_FRAME_GLOBAL,
    "relative": MAV_FRAME_GLOBAL_RELATIVE_ALT,
    "terrain": MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
#: DO_CHANGE_SPEED param1: 1 = ground speed (ArduPilot and PX4 agree on this one).
SPEED_TYPE_GROUND = 1.0


def _item(seq: int, frame: int, command: int, *, current: int = 0,
          params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
          point: GeoPoint | None = None, z: float = 0.0) -> MissionItem:
    x, y = (to_e7(point.lat), to_e7(point.lon)) if point is not None else (0, 0)
    return MissionItem(seq=seq, frame=frame, command=command, current=current, autocontinue=1,
                       param1=params[0], param2=params[1], param3=params[2], param4=params[3],
                       x=x, y=y, z=round(float(z), 3))


#: The mission settings an export or an upload may choose instead of the scenario's.
CHOICES = ("autopilot", "altitude_frame", "end")


def with_mission_settings(scenario: Scenario, **choices: str | None) -> Scenario:
    """The scenario with some of its ``mission`` settings replaced (None keeps the scenario's):
    ``autopilot``, ``altitude_frame``, ``end``; checked as the scenario's own are."""
    unknown = set(choices) - set(CHOICES)
    if unknown:
        raise MissionError(f"{sorted(unknown)[0]}: not a mission setting one may choose")
    chosen = {k: v for k, v in choices.items() if v is not None}
    if not chosen:
        return scenario
    doc = scenario.mission.model_dump()
    doc.update(chosen)
    try:
        settings = type(scenario.mission).model_validate(doc)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        raise MissionError(f"mission.{field}: {first['msg']}") from None
    return scenario.model_copy(update={"mission": settings})


def build_mission(result: PlanResult, *, autopilot: str | None = None,
                  altitude_frame: str | None = None, end: str | None = None) -> Mission:
    """The mission of a result: its scenario's ``geo`` and ``mission`` settings applied to its
    path (start first, goal last), with the autopilot flavour, altitude frame and mission end
    chosen here when given (the scenario's otherwise). Raises MissionError if the items would
    not be valid."""
    scenario = with_mission_settings(result.scenario, autopilot=autopilot,
                                     altitude_frame=altitude_frame, end=end)
    return build_mission_from_path(scenario, result.path)


def build_mission_from_path(scenario: Scenario, path: Sequence[Sequence[float]]) -> Mission:
    if len(path) < 2:
        raise MissionError("path: a mission needs at least a start and a goal")
    for k, p in enumerate(path):
        if len(p) != 3 or not all(math.isfinite(v) for v in p):
            raise MissionError(f"path.{k}: must be three finite numbers, got {list(p)}")
    geo, settings = scenario.geo, scenario.mission
    terrain = terrain_from_spec(scenario.terrain)
    vu = geo.vertical_unit_m
    frame = FRAMES[settings.altitude_frame]
    start_z = float(path[0][2])

    def ground(x: float, y: float) -> float:
        try:
            return terrain.height_at(x, y)
        except GcsPlannerError as exc:
            raise MissionError(f"terrain height at ({x}, {y}): {exc}") from None

    altitude: Callable[[float, float, float], float]
    if settings.altitude_frame == "amsl":
        def altitude(x: float, y: float, z: float) -> float:
            return geo.origin.alt_amsl_m + z * vu
    elif settings.altitude_frame == "relative":
        def altitude(x: float, y: float, z: float) -> float:
            return (z - start_z) * vu
    else:
        def altitude(x: float, y: float, z: float) -> float:
            return (z - ground(x, y)) * vu

    path = [[float(v) for v in p] for p in path]
    points = [scenario_to_geodetic(p[0], p[1], p[2], geo) for p in path]
    flown = [list(p) for p in path]
    if settings.end != "land":
        # the goal lies on the ground: a mission that returns (or ends hovering) from there
        # reaches it at final_alt_m above the terrain at least, not skimming it (the path the
        # exports draw stays the planned one)
        gx, gy, gz = flown[-1]
        flown[-1] = [gx, gy, max(gz, ground(gx, gy) + settings.final_alt_m / vu)]
    home = points[0]
    items: list[MissionItem] = []

    def add(frame_: int, command: int,
            params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
            point: GeoPoint | None = None, z: float = 0.0) -> None:
        items.append(_item(len(items), frame_, command, current=1 if not items else 0,
                           params=params, point=point, z=z))

    if settings.autopilot == "ardupilot":
        add(MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, point=home, z=home.alt_amsl_m)
    takeoff_z = settings.takeoff_alt_m + (home.alt_amsl_m if settings.altitude_frame == "amsl"
                                          else 0.0)
    add(frame, MAV_CMD_NAV_TAKEOFF, params=(0.0, 0.0, 0.0, math.nan), point=home, z=takeoff_z)
    if settings.speed_m_s is not None:
        add(MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED,
            params=(SPEED_TYPE_GROUND, float(settings.speed_m_s), -1.0, 0.0))
    for p, point in zip(flown[1:], points[1:], strict=True):
        add(frame, MAV_CMD_NAV_WAYPOINT,
            params=(0.0, float(settings.acceptance_radius_m), 0.0, math.nan),
            point=point, z=altitude(p[0], p[1], p[2]))
    if settings.end == "rtl":
        add(MAV_FRAME_MISSION, MAV_CMD_NAV_RETURN_TO_LAUNCH)
    elif settings.end == "land":
        gx, gy = float(path[-1][0]), float(path[-1][1])
        add(frame, MAV_CMD_NAV_LAND, params=(0.0, 0.0, 0.0, math.nan), point=points[-1],
            z=altitude(gx, gy, ground(gx, gy)))
    validate_items(items, settings.autopilot)

    threats: list[Threat] = []
    fence: list[FenceCircle] = []
    zones: list[tuple[Literal["missile", "radar"], Sequence[Missile | Radar]]] = [
        ("missile", scenario.missiles), ("radar", scenario.radars)]
    for kind, entries in zones:
        for index, zone in enumerate(entries):
            cx, cy, cz = resolve_point(zone.at, terrain)
            centre = scenario_to_geodetic(cx, cy, cz, geo)
            radius_m = zone.radius * geo.unit_m
            threats.append(Threat(kind=kind, index=index, lat=centre.lat, lon=centre.lon,
                                  alt_amsl_m=centre.alt_amsl_m, radius_m=radius_m,
                                  shape=zone.shape))
            if kind == "missile":
                fence.append(FenceCircle(centre.lat, centre.lon, radius_m, inclusion=False))
    origin = GeoPoint(geo.origin.lat, geo.origin.lon, geo.origin.alt_amsl_m)
    return Mission(items=items, autopilot=settings.autopilot, home=home, origin=origin,
                   altitude_frame=settings.altitude_frame, name=scenario.name, path=points,
                   threats=threats, fence=fence, speed_m_s=settings.speed_m_s)
