"""Against a real autopilot: ArduCopter 4.7 in SITL (the session's ``sitl`` fixture; skipped,
with one reason, when ../shared/sitl/arducopter is absent)."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import pytest
from mavlink_helpers import make_result, straight_path
from repo_paths import SCENARIOS
from sitl_helpers import set_home

from gcs_planner.geo import GeoPoint
from gcs_planner.mavlink import (
    Faults,
    MissionClient,
    MockAutopilot,
    PymavlinkLink,
    compare_items,
    upload_mission,
)
from gcs_planner.mavlink.relay import LossyRelay
from gcs_planner.mavlink.sitl import Sitl
from gcs_planner.mission import build_mission, build_mission_from_path
from gcs_planner.mission.items import Mission, MissionItem
from gcs_planner.planners import plan
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario, load_scenario, resolve_point
from gcs_planner.terrain import terrain_from_spec

pytestmark = [pytest.mark.network, pytest.mark.slow]

FRAMES = ("amsl", "relative", "terrain")
SCENARIO_FILES = sorted(SCENARIOS.glob("*.json"))


def with_mission(scenario: Scenario, **settings: object) -> Scenario:
    return scenario.model_copy(update={"mission": scenario.mission.model_copy(update=settings)})


def straight_mission(scenario: Scenario) -> Mission:
    """The scenario's mission along a straight path from start to goal with its N_w points,
    each 0.3 units above the terrain (the conversion, the frames and the items are what is
    tested here, not the planner)."""
    terrain = terrain_from_spec(scenario.terrain)
    (x0, y0, _), (x1, y1, _) = (resolve_point(p, terrain) for p in (scenario.start,
                                                                     scenario.goal))
    n = max(3, scenario.planner.waypoints)
    path = []
    for k in range(n):
        x, y = x0 + (x1 - x0) * k / (n - 1), y0 + (y1 - y0) * k / (n - 1)
        path.append([x, y, terrain.height_at(x, y) + (0.0 if k in (0, n - 1) else 0.3)])
    return build_mission_from_path(scenario, path)


def start_of(mission: Mission) -> GeoPoint:
    assert mission.home is not None
    return mission.home


def put_home_at(client: MissionClient, point: GeoPoint) -> None:
    """Move the vehicle's home to the planned start (as an operator whose vehicle stands there
    would have it), so that the upload's home check passes unforced."""
    set_home(client, point)
    home = client.vehicle_home(position_fallback=False)
    assert home is not None and abs(home.lat - point.lat) < 2e-7


@functools.cache
def planned(path: Path) -> PlanResult:
    """The committed scenario planned as it says (its planner and settings; a few seconds for
    all of them), once per session."""
    return plan(load_scenario(path))


#: Every committed scenario in its own altitude frame, the paper's and the example in the others.
CASES = [(path, None) for path in SCENARIO_FILES] + [
    (path, frame) for path in SCENARIO_FILES
    if path.stem.startswith("paper-") or path.stem == "example"
    for frame in FRAMES if frame != load_scenario(path).mission.altitude_frame]


@pytest.mark.parametrize(("path", "frame"), CASES,
                         ids=[f"{p.stem}-{f or 'own'}" for p, f in CASES])
def test_every_committed_scenario_s_planned_mission_uploads_verifies_downloads_and_clears_on_sitl(
        sitl_client: MissionClient, path: Path, frame: str | None) -> None:
    """The mission of the scenario's own plan (flyable or not: the transfer is tested here,
    the refusal elsewhere), in its own frame or the one chosen at upload time."""
    mission = build_mission(planned(path), altitude_frame=frame)
    put_home_at(sitl_client, start_of(mission))
    outcome = sitl_client.replace(mission, verify=True)
    assert (outcome.result, outcome.verified) == ("MAV_MISSION_ACCEPTED", True)
    assert outcome.home is not None and outcome.home.passed
    back = sitl_client.download()
    assert compare_items(mission.items, back, flavour="ardupilot") == []
    sitl_client.clear()
    assert sitl_client.download() == []


def test_an_upload_replaces_the_mission_the_vehicle_holds(sitl_client: MissionClient) -> None:
    longer = build_mission(make_result(straight_path(20)))
    shorter = build_mission(make_result(straight_path(5), end="land"))
    put_home_at(sitl_client, start_of(longer))
    sitl_client.replace(longer, verify=True)
    outcome = sitl_client.replace(shorter, verify=True)
    assert outcome.verified and outcome.previous_items == len(longer.items)
    assert compare_items(shorter.items, sitl_client.download(), flavour="ardupilot") == []


def test_a_mission_of_300_items_uploads_and_verifies_on_sitl(sitl_client: MissionClient) -> None:
    mission = build_mission(make_result(straight_path(298)))
    assert len(mission.items) == 300
    put_home_at(sitl_client, start_of(mission))
    outcome = sitl_client.replace(mission, verify=True)
    assert outcome.verified and outcome.item_count == 300


def test_the_upload_refuses_sitl_when_its_home_is_far_from_the_planned_start(
        sitl_client: MissionClient) -> None:
    from gcs_planner.errors import HomeMismatch

    set_home(sitl_client, None)   # back where the vehicle stands: the scenarios' origin
    mission = build_mission(make_result())   # starts 50 m east and 50 m north of it
    with pytest.raises(HomeMismatch, match=r"is 70\.\d m from the planned start"):
        sitl_client.replace(mission)


# --- the mock must keep items as the firmware does ---

def probe_items() -> list[MissionItem]:
    """Home and one item per command a mission of ours (or an imported one) holds, with
    parameters the firmware converts, rounds or drops, in every frame."""
    nan = math.nan
    lat, lon = -353632610, 1491652300
    out = [MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, 584.0)]

    def add(frame: int, command: int, params: tuple[float, float, float, float], z: float,
            located: bool = True, autocontinue: int = 1) -> None:
        out.append(MissionItem(len(out), frame, command, 0, autocontinue, *params,
                               lat - 700 * len(out) if located else 0,
                               lon + 900 * len(out) if located else 0, z))

    for frame in (0, 3, 5, 6, 10, 11):
        add(frame, 22, (0.0, 0.0, 0.0, nan), 20.0 + frame * 0.0137)
        add(frame, 16, (2.6, 5.0, 1.5, nan), 31.249 - frame)
        add(frame, 16, (0.0, 5.0, 0.0, 45.0), -0.0071 * frame)
    add(2, 178, (1.0, 7.5, -1.0, 0.0), 0.0, located=False)
    add(3, 19, (12.7, 0.0, -3.0, 1.0), 15.555)
    add(3, 17, (0.0, 0.0, -25.5, nan), 12.345)
    add(3, 18, (2.0, 0.0, 300.0, 1.0), 40.0)
    add(2, 112, (4.5, 0.0, 0.0, 0.0), 0.0, located=False)
    add(2, 115, (90.0, 20.0, -1.0, 1.0), 0.0, located=False)
    add(2, 177, (2.0, 3.0, 0.0, 0.0), 0.0, located=False)
    add(2, 20, (0.0, 0.0, 0.0, 0.0), 0.0, located=False, autocontinue=0)
    add(3, 21, (0.0, 0.0, 0.0, nan), 0.079)
    return out


def test_the_ardupilot_mock_reads_back_every_item_as_sitl_does(
        sitl_client: MissionClient) -> None:
    """The same uploads, in the same order, to SITL and to the mock (standing at SITL's home):
    both read back the same items, field by field, seq 0 (the home) included."""
    set_home(sitl_client, None)
    vehicle_home = sitl_client.vehicle_home(position_fallback=False)
    assert vehicle_home is not None
    paper = straight_mission(load_scenario(SCENARIOS / "paper-30.json"))
    steps: list[list[MissionItem] | None] = [   # None: clear
        probe_items(), list(paper.items), list(paper.items[:3]), None, [probe_items()[0]],
        list(build_mission(make_result(speed_m_s=9.5, end="land")).items), None,
        list(straight_mission(with_mission(load_scenario(SCENARIOS / "example.json"),
                                           altitude_frame="terrain")).items),
    ]
    with MockAutopilot(flavour="ardupilot", home=vehicle_home, faults=Faults()) as mock:
        link = PymavlinkLink(mock.endpoint)
        mock_client = MissionClient(link, endpoint=mock.endpoint)
        mock_client.connect()
        try:
            for number, items in enumerate(steps):
                for client in (sitl_client, mock_client):
                    if items is None:
                        client.clear()
                    else:
                        client.upload(items)
                firmware, ours = sitl_client.download(), mock_client.download()
                assert len(ours) == len(firmware), number
                for kept, mocked in zip(firmware, ours, strict=True):
                    assert mocked.differences(kept) == [], (number, kept.seq)
        finally:
            link.close()


def test_an_upload_through_a_lossy_radio_link_to_sitl_is_verified(sitl: Sitl) -> None:
    """30 % loss each way, 50 ms each way with jitter, speedup 10 (so ArduPilot's own 1 s and
    8 s timers run ten times faster): the default settings get the mission there and back."""
    mission = build_mission(make_result(straight_path(8)))
    link = PymavlinkLink(sitl.endpoint)
    try:
        client = MissionClient(link, endpoint=sitl.endpoint)
        client.connect()
        put_home_at(client, start_of(mission))
    finally:
        link.close()
    # SITL sends to its port only: the relay takes that port and forwards to the ground station
    assert sitl.port is not None
    with LossyRelay(loss=0.3, delay_s=0.05, jitter_s=0.01, seed=3,
                    vehicle_port=sitl.port) as relay:
        outcome = upload_mission(relay.endpoint, mission, verify=True)
    assert outcome.verified and outcome.item_count == len(mission.items)
