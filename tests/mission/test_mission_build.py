"""Mission building (SPEC §4): layouts, frames, altitudes, validation."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pymap3d
import pytest

from gcs_planner.errors import MissionError
from gcs_planner.geo import scenario_to_geodetic
from gcs_planner.mission import build_mission, validate_items
from gcs_planner.mission.items import MissionItem

WAYPOINT, TAKEOFF, LAND, RTL, SPEED = 16, 22, 21, 20, 178


def commands(mission: Any) -> list[int]:
    return [item.command for item in mission.items]


def test_ardupilot_layout_is_home_takeoff_waypoints_rtl(result: Any) -> None:
    mission = build_mission(result)
    assert commands(mission) == [WAYPOINT, TAKEOFF, WAYPOINT, WAYPOINT, WAYPOINT, RTL]
    home = mission.items[0]
    assert (home.frame, home.current) == (0, 1)
    assert home.z == pytest.approx(584.0 + 10.0)
    assert [item.current for item in mission.items[1:]] == [0] * 5
    assert [item.seq for item in mission.items] == list(range(6))


def test_px4_layout_has_no_home_and_the_takeoff_is_current(result_factory: Any) -> None:
    mission = build_mission(result_factory(autopilot="px4"))
    assert commands(mission) == [TAKEOFF, WAYPOINT, WAYPOINT, WAYPOINT, RTL]
    assert mission.items[0].current == 1


def test_speed_item_follows_the_takeoff(result_factory: Any) -> None:
    mission = build_mission(result_factory(speed_m_s=12.5))
    speed = mission.items[2]
    assert speed.command == SPEED
    assert (speed.param1, speed.param2, speed.param3) == (1.0, 12.5, -1.0)


def test_land_end_lands_at_the_goal_and_none_ends_with_the_last_waypoint(
        result_factory: Any) -> None:
    land = build_mission(result_factory(end="land"))
    assert land.items[-1].command == LAND
    assert (land.items[-1].x, land.items[-1].y) == (land.items[-2].x, land.items[-2].y)
    none = build_mission(result_factory(end="none"))
    assert none.items[-1].command == WAYPOINT


def test_waypoints_carry_the_acceptance_radius_and_a_nan_yaw(result_factory: Any) -> None:
    mission = build_mission(result_factory(acceptance_radius_m=7.5))
    for item in mission.items[2:-1]:
        assert item.param2 == 7.5
        assert math.isnan(item.param4)


@pytest.mark.parametrize(("frame_name", "frame", "altitudes"), [   # the goal lifted to 20 m
    ("relative", 3, [30.0, 40.0, 20.0]),
    ("amsl", 0, [624.0, 634.0, 614.0]),
    ("terrain", 10, [30.0, 40.0, 20.0]),
])
def test_altitude_frames(result_factory: Any, frame_name: str, frame: int,
                         altitudes: list[float]) -> None:
    mission = build_mission(result_factory(altitude_frame=frame_name))
    waypoints = mission.items[2:-1]
    assert {item.frame for item in waypoints} == {frame}
    assert [item.z for item in waypoints] == pytest.approx(altitudes)
    takeoff = mission.items[1]
    assert takeoff.z == pytest.approx(594.0 + 20.0 if frame_name == "amsl" else 20.0)


@pytest.mark.parametrize("end", ["rtl", "none"])
def test_a_ground_level_goal_is_lifted_to_final_alt_m_when_the_mission_does_not_land_there(
        result_factory: Any, end: str) -> None:
    """The planned goal lies on the ground (8 cm above it in paper-30's plan); flying there
    before RTL would skim the terrain, so the last waypoint is at final_alt_m above it."""
    mission = build_mission(result_factory(end=end, final_alt_m=35.0))
    last = [it for it in mission.items if it.command == WAYPOINT][-1]
    assert last.z == pytest.approx(35.0)           # relative to the start, both on the ground
    assert mission.path[-1].alt_amsl_m == pytest.approx(594.0)   # the path drawn: as planned


def test_a_goal_already_above_final_alt_m_keeps_its_altitude(result_factory: Any) -> None:
    mission = build_mission(result_factory([[0.5, 0.5, 0.1], [5.0, 5.0, 0.6], [9.5, 9.5, 0.5]],
                                           final_alt_m=15.0))
    assert mission.items[-2].z == pytest.approx(40.0)


def test_a_mission_that_lands_at_the_goal_descends_to_it_as_planned(result_factory: Any) -> None:
    mission = build_mission(result_factory(end="land"))
    assert [mission.items[-2].z, mission.items[-1].z] == pytest.approx([0.0, 0.0])


def test_terrain_frame_is_height_above_the_scenario_terrain(result_factory: Any) -> None:
    mission = build_mission(result_factory(
        [[0.5, 0.5, 0.1], [5.0, 2.0, 0.35], [9.5, 9.5, 0.1]], altitude_frame="terrain"))
    assert mission.items[2].z == pytest.approx((0.35 - 0.1) * 100.0)


def test_waypoint_positions_come_from_the_geodetic_conversion(result: Any) -> None:
    mission = build_mission(result)
    g = result.scenario.geo
    point = scenario_to_geodetic(6.0, 7.0, 0.5, g)
    item = mission.items[3]
    assert (item.x, item.y) == (round(point.lat * 1e7), round(point.lon * 1e7))
    east, north, _ = pymap3d.geodetic2enu(item.x / 1e7, item.y / 1e7, point.alt_amsl_m,
                                          g.origin.lat, g.origin.lon, g.origin.alt_amsl_m)
    assert (east, north) == (pytest.approx(600.0, abs=0.02), pytest.approx(700.0, abs=0.02))


def test_kill_zones_become_exclusion_fence_circles(result: Any) -> None:
    mission = build_mission(result)
    assert len(mission.fence) == 1
    assert mission.fence[0].radius_m == 50.0 and not mission.fence[0].inclusion
    assert [t.kind for t in mission.threats] == ["missile", "radar"]


def test_px4_with_a_terrain_frame_is_refused_before_it_leaves(result_factory: Any) -> None:
    with pytest.raises(MissionError, match="PX4"):
        build_mission(result_factory(autopilot="px4", altitude_frame="terrain"))


def _items(result: Any) -> list[MissionItem]:
    return list(build_mission(result).items)


@pytest.mark.parametrize(("change", "message"), [
    ({"x": 900_000_001}, "latitude"),
    ({"y": -1_800_000_001}, "longitude"),
    ({"z": math.inf}, "altitude"),
    ({"z": math.nan}, "altitude"),
    ({"param1": math.nan}, "param1"),
    ({"seq": 7}, "seq"),
    ({"current": 1}, "exactly one"),
    ({"frame": 1}, "frame"),
])
def test_invalid_items_are_refused_with_a_message(result: Any, change: dict[str, Any],
                                                  message: str) -> None:
    items = _items(result)
    items[2] = replace(items[2], **change)
    with pytest.raises(MissionError, match=message):
        validate_items(items, "ardupilot")


def test_a_mission_without_any_current_item_is_refused(result: Any) -> None:
    items = _items(result)
    items[0] = replace(items[0], current=0)
    with pytest.raises(MissionError, match="exactly one"):
        validate_items(items)


def test_the_flavour_frame_and_end_are_chosen_at_export_time_over_the_scenario_s(
        result: Any) -> None:
    assert result.scenario.mission.autopilot == "ardupilot"
    mission = build_mission(result, autopilot="px4", altitude_frame="amsl", end="land")
    assert mission.autopilot == "px4" and mission.items[0].command == TAKEOFF
    assert mission.items[-1].command == LAND and {it.frame for it in mission.items} == {0}
    assert build_mission(result).items == build_mission(result, autopilot=None).items


def test_a_choice_that_is_not_a_mission_setting_is_refused(result: Any) -> None:
    from gcs_planner.mission import with_mission_settings

    with pytest.raises(MissionError, match="speed_m_s: not a mission setting one may choose"):
        with_mission_settings(result.scenario, speed_m_s="3")
