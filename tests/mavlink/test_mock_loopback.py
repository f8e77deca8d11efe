"""Uploads, downloads and clears over real loopback sockets, against the mock autopilot."""

from __future__ import annotations

import socket

import pytest
from mavlink_helpers import make_result, straight_path

from gcs_planner.errors import (
    HomeMismatch,
    LinkError,
    MissionError,
    TransferRejected,
    TransferTimeout,
)
from gcs_planner.geo import GeoPoint, horizontal_distance_m
from gcs_planner.mavlink import (
    Faults,
    MockAutopilot,
    clear_mission,
    compare_items,
    download_mission,
    upload_mission,
)
from gcs_planner.mavlink.firmware import ARDUPILOT
from gcs_planner.mission import build_mission
from gcs_planner.mission.items import Mission, MissionItem
from gcs_planner.net import free_port

pytestmark = pytest.mark.network


def start_of(mission: Mission) -> GeoPoint:
    assert mission.home is not None
    return mission.home


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_upload_is_accepted_and_the_read_back_matches(flavour: str) -> None:
    mission = build_mission(make_result(autopilot=flavour, speed_m_s=8.0))
    with MockAutopilot(flavour=flavour, home=start_of(mission)) as mock:  # type: ignore[arg-type]
        seen: list[str] = []
        outcome = upload_mission(mock.endpoint, mission, verify=True,
                                 progress=lambda p: seen.append(p.operation))
        stored = mock.mission()
        legacy_requests = mock.sent["MISSION_REQUEST"]
    assert (outcome.result, outcome.verified, outcome.item_count) == (
        "MAV_MISSION_ACCEPTED", True, len(mission.items))
    assert (outcome.target_system, outcome.target_component, outcome.vehicle) == (1, 1, flavour)
    assert seen[0] == "backup" and "upload" in seen and seen[-1] == "verify"
    assert compare_items(mission.items, stored, flavour=flavour) == []
    assert outcome.home is not None and outcome.home.distance_m == pytest.approx(0.0, abs=0.01)
    # ArduPilot requests with the legacy MISSION_REQUEST, PX4 with MISSION_REQUEST_INT
    assert (legacy_requests > 0) == (flavour == "ardupilot")


def test_the_ardupilot_mock_keeps_items_as_the_firmware_does() -> None:
    mission = build_mission(make_result(speed_m_s=8.0))
    with MockAutopilot(flavour="ardupilot", home=start_of(mission)) as mock:
        upload_mission(mock.endpoint, mission)
        back = download_mission(mock.endpoint)
    waypoint = back[3]
    assert (waypoint.command, waypoint.param2, waypoint.param4) == (16, 0.0, 0.0)
    assert back[-1].frame == 0   # NAV_RETURN_TO_LAUNCH reads back in frame 0
    assert [it.z for it in back[1:]] == [ARDUPILOT.stored(it).z for it in mission.items[1:]]
    assert (back[0].x, back[0].y) == (mission.items[0].x, mission.items[0].y)


def test_a_vehicle_whose_home_is_far_from_the_start_is_refused_before_anything_is_sent() -> None:
    mission = build_mission(make_result())
    elsewhere = GeoPoint(-35.3632610, 149.1652300, 584.0)   # the scenario origin
    with MockAutopilot(flavour="ardupilot", home=elsewhere) as mock:
        with pytest.raises(HomeMismatch) as info:
            upload_mission(mock.endpoint, mission, verify=True)
        assert mock.received["MISSION_COUNT"] == 0
    message = str(info.value)
    distance = horizontal_distance_m(start_of(mission), elsewhere)
    assert f"is {distance:.1f} m from the planned start" in message
    assert "0.0 m east, 0.0 m north of the scenario origin" in message   # the vehicle
    assert "50.0 m east, 50.0 m north;" in message                       # the start
    assert "more than the 25 m allowed" in message


def test_a_forced_upload_to_a_vehicle_elsewhere_goes_through_and_says_so() -> None:
    mission = build_mission(make_result())
    elsewhere = GeoPoint(-35.3632610, 149.1652300, 584.0)
    with MockAutopilot(flavour="ardupilot", home=elsewhere) as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True, force_home=True)
    assert outcome.verified and outcome.home is not None
    assert outcome.home.forced and not outcome.home.passed


def test_a_vehicle_without_a_gps_fix_takes_the_upload_and_home_is_not_checked() -> None:
    mission = build_mission(make_result())
    with MockAutopilot(flavour="ardupilot") as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True)
        back = download_mission(mock.endpoint)
    assert outcome.verified and outcome.home is not None and outcome.home.vehicle is None
    assert "not checked" in outcome.home.describe()
    assert (back[0].x, back[0].y, back[0].z) == (0, 0, 0.0)   # as ArduPilot before its fix


def test_a_failure_mid_upload_leaves_the_previous_mission_and_the_error_says_so() -> None:
    previous = build_mission(make_result(straight_path(5)))
    mission = build_mission(make_result(straight_path(12)))
    with MockAutopilot(flavour="ardupilot", home=start_of(mission),
                       faults=Faults(result="NO_SPACE", result_seq=6, result_times=1)) as mock:
        mock.set_mission(previous.items)
        with pytest.raises(TransferRejected) as info:
            upload_mission(mock.endpoint, mission, verify=True)
        held = mock.mission()
    assert info.value.result == "MAV_MISSION_NO_SPACE" and "at item 6" in str(info.value)
    assert info.value.vehicle_holds == "previous" and not info.value.partial
    assert f"its previous mission ({len(previous.items)} items) was restored" in str(info.value)
    assert compare_items(previous.items, held, flavour="ardupilot") == []


def test_a_failure_mid_upload_can_leave_the_vehicle_cleared_instead() -> None:
    mission = build_mission(make_result(straight_path(12)))
    with MockAutopilot(flavour="ardupilot", home=start_of(mission),
                       faults=Faults(result="NO_SPACE", result_seq=6)) as mock:
        mock.set_mission(build_mission(make_result()).items)
        with pytest.raises(TransferRejected) as info:
            upload_mission(mock.endpoint, mission, on_failure="clear")
        assert mock.mission() == []
    assert info.value.vehicle_holds == "cleared" and "was cleared" in str(info.value)


def test_a_failure_mid_upload_left_as_it_is_says_the_mission_may_be_partial() -> None:
    mission = build_mission(make_result(straight_path(8)))
    with MockAutopilot(flavour="ardupilot", faults=Faults(result="NO_SPACE", result_seq=4)) \
            as mock:
        with pytest.raises(TransferRejected) as info:
            upload_mission(mock.endpoint, mission, on_failure="leave")
        assert len(mock.mission()) == 4
    assert info.value.result == "MAV_MISSION_NO_SPACE"
    assert info.value.partial and info.value.vehicle_holds == "partial"
    assert "partial" in str(info.value)


def test_a_refusal_of_the_count_leaves_the_previous_mission_untouched() -> None:
    with MockAutopilot(flavour="px4", faults=Faults(result="DENIED")) as mock:
        mock.set_mission(build_mission(make_result(autopilot="px4")).items)
        with pytest.raises(TransferRejected, match="MAV_MISSION_DENIED") as info:
            upload_mission(mock.endpoint, build_mission(make_result(autopilot="px4")))
        assert mock.received["MISSION_COUNT"] == 1
    assert info.value.vehicle_holds == "previous"
    assert "still holds its previous mission" in str(info.value)


# a liveness bound only: the wait itself is measured on a fake clock in
# test_transfer_state_machine.py; here the error names it
@pytest.mark.timeout(60)
def test_a_dead_endpoint_fails_after_the_stall_timeout_with_a_clear_message() -> None:
    with pytest.raises(TransferTimeout, match=r"no autopilot heartbeat on udpout:.* within 0\.5 s"):
        upload_mission(f"udpout:127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
                       build_mission(make_result()), stall_timeout_s=0.5)


def test_a_refused_tcp_endpoint_is_a_link_error() -> None:
    port = free_port()
    with pytest.raises(LinkError, match="cannot open tcp"):
        upload_mission(f"tcp:127.0.0.1:{port}", build_mission(make_result()), timeout_s=0.2)


def test_a_malformed_endpoint_is_a_link_error_naming_the_accepted_forms() -> None:
    with pytest.raises(LinkError, match=r"is not one of udpout:HOST:PORT.* /dev/NAME:BAUD"):
        upload_mission("serial:/dev/null", build_mission(make_result()))


def test_a_mission_for_the_wrong_autopilot_is_refused_before_upload() -> None:
    with MockAutopilot(flavour="px4") as mock:
        with pytest.raises(MissionError, match="built for ardupilot"):
            upload_mission(mock.endpoint, build_mission(make_result()))
        assert mock.received["MISSION_COUNT"] == 0


def test_clear_mission_empties_the_vehicle() -> None:
    with MockAutopilot(flavour="px4") as mock:
        upload_mission(mock.endpoint, build_mission(make_result(autopilot="px4")))
        assert mock.mission()
        clear_mission(mock.endpoint)
        assert mock.mission() == []
        assert download_mission(mock.endpoint) == []


def test_fence_items_travel_with_their_mission_type_over_mavlink2() -> None:
    fence = [MissionItem(seq=k, frame=0, command=5004, current=0, autocontinue=0,
                         param1=50.0, param2=0.0, param3=0.0, param4=0.0,
                         x=-353632610 + k, y=1491652300, z=0.0, mission_type=1)
             for k in range(2)]
    with MockAutopilot(flavour="px4") as mock:
        upload_mission(mock.endpoint, fence, mission_type=1)
        assert mock.mission(1) == fence and mock.mission(0) == []
        back = download_mission(mock.endpoint, mission_type=1)
    assert compare_items(fence, back, flavour=None) == []


def test_tcp_transport_works_too() -> None:
    port = free_port()
    mission = build_mission(make_result(autopilot="px4"))
    with MockAutopilot(f"tcpin:127.0.0.1:{port}", flavour="px4") as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True)
    assert outcome.verified


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_uploads_through_30_percent_loss_duplicates_and_reordering_verify_with_defaults(
        flavour: str) -> None:
    """A short version of bench/upload_robustness.py, with the uploader's default settings
    and the mock's firmware timers."""
    mission = build_mission(make_result(straight_path(24 if flavour == "px4" else 23),
                                        autopilot=flavour))
    assert len(mission.items) == 25
    faults = Faults(loss=0.3, duplicate=0.1, reorder=0.1, seed=7)
    with MockAutopilot(flavour=flavour, faults=faults,  # type: ignore[arg-type]
                       home=start_of(mission)) as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True)
        assert outcome.result == "MAV_MISSION_ACCEPTED" and outcome.verified
        assert mock._inbound.dropped + mock._outbound.dropped > 10
