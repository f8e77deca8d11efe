"""Flying an uploaded mission in ArduCopter SITL: the vehicle passes every waypoint within its
acceptance radius (from its GLOBAL_POSITION_INT track) and ends as the mission says."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_helpers import (
    AUTO,
    GUIDED,
    arm,
    closest_approach_m,
    command,
    position_of,
    set_home,
    set_mode,
    stream,
    track,
)

from gcs_planner.geo import GeoPoint, horizontal_distance_m
from gcs_planner.mavlink import MissionClient
from gcs_planner.mission import build_mission_from_path
from gcs_planner.mission.items import MAV_CMD_NAV_WAYPOINT
from gcs_planner.scenario import Scenario

pytestmark = [pytest.mark.network, pytest.mark.slow]


def small_flight(origin: GeoPoint, end: str) -> Scenario:
    """A scenario over flat ground at SITL's home: start at the origin, three legs of about
    40-60 m at 15-25 m up, fast (12 m/s)."""
    return Scenario.from_dict({
        "name": "sitl-flight", "bounds": {"x": [0, 1.5], "y": [0, 1.5], "z": [0, 1]},
        "terrain": {"kind": "flat", "height": 0.0}, "start": [0.0, 0.0], "goal": [0.9, 0.6],
        "geo": {"origin": {"lat": origin.lat, "lon": origin.lon,
                           "alt_amsl_m": origin.alt_amsl_m}, "unit_m": 100.0},
        "mission": {"altitude_frame": "relative", "takeoff_alt_m": 15.0,
                    "acceptance_radius_m": 5.0, "speed_m_s": 12.0, "end": end},
    })


@pytest.mark.parametrize("end", ["rtl", "land"])
def test_a_flown_mission_passes_every_waypoint_and_ends_as_it_says(
        sitl_client: MissionClient, end: str) -> None:
    client = sitl_client
    set_home(client, None)          # home where the vehicle stands (a flight before moved it)
    home = client.vehicle_home(position_fallback=False)
    assert home is not None
    path = [[0.0, 0.0, 0.0], [0.4, 0.1, 0.2], [0.7, 0.45, 0.25], [0.9, 0.6, 0.15]]
    mission = build_mission_from_path(small_flight(home, end), path)
    assert client.replace(mission, verify=True).verified
    waypoints = [it for it in mission.items[1:] if it.command == MAV_CMD_NAV_WAYPOINT]
    assert len(waypoints) == 3

    stream(client, int(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), 0.1)
    set_mode(client, GUIDED)
    arm(client)
    # the mission starts with NAV_TAKEOFF: AUTO takes off from the ground, once armed
    assert command(client, int(mavlink.MAV_CMD_MISSION_START), 0.0, 0.0) == 0
    set_mode(client, AUTO)
    fixes = track(client, lambda f: len(f) > 20 and not f[-1].armed, timeout_s=300)

    for item in waypoints:
        miss = closest_approach_m(fixes, position_of(item), item.z, home)
        assert miss <= item.param2, (item.seq, miss)    # param2: the acceptance radius
    assert max(f.relative_alt_m for f in fixes) > 14.0
    last = fixes[-1]
    assert last.relative_alt_m < 1.0 and not last.armed    # landed and disarmed
    where = home if end == "rtl" else position_of(mission.items[-1])
    assert horizontal_distance_m(where, last.point) < 5.0
