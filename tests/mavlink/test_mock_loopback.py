"""Uploads, downloads and clears over real loopback sockets, against the mock autopilot."""

from __future__ import annotations

import socket

import pytest
from mavlink_helpers import make_result, straight_path

from gcs_planner.errors import (
    LinkError,
    MissionError,
    TransferRejected,
    TransferTimeout,
    VerifyMismatch,
)
from gcs_planner.geo import GeoPoint
from gcs_planner.mavlink import (
    Faults,
    MockAutopilot,
    clear_mission,
    compare_items,
    download_mission,
    upload_mission,
)
from gcs_planner.mission import build_mission
from gcs_planner.mission.items import MissionItem

pytestmark = pytest.mark.network


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_upload_is_accepted_and_the_read_back_matches(flavour: str) -> None:
    mission = build_mission(make_result(autopilot=flavour, speed_m_s=8.0))
    with MockAutopilot(flavour=flavour) as mock:  # type: ignore[arg-type]
        seen: list[str] = []
        outcome = upload_mission(mock.endpoint, mission, verify=True, timeout_s=1.0,
                                 progress=lambda p: seen.append(p.operation))
        stored = mock.mission()
        legacy_requests = mock.sent["MISSION_REQUEST"]
    assert (outcome.result, outcome.verified, outcome.item_count) == (
        "MAV_MISSION_ACCEPTED", True, len(mission.items))
    assert (outcome.target_system, outcome.target_component, outcome.vehicle) == (1, 1, flavour)
    assert "upload" in seen and "verify" in seen
    assert compare_items(mission.items, stored, ardupilot=flavour == "ardupilot") == []
    # ArduPilot requests with the legacy MISSION_REQUEST, PX4 with MISSION_REQUEST_INT
    assert (legacy_requests > 0) == (flavour == "ardupilot")


def test_ardupilot_rewrites_home_so_a_vehicle_elsewhere_fails_verification() -> None:
    mission = build_mission(make_result())
    with MockAutopilot(flavour="ardupilot", home=GeoPoint(-35.0, 149.0, 600.0)) as mock:
        with pytest.raises(VerifyMismatch, match="home"):
            upload_mission(mock.endpoint, mission, verify=True, timeout_s=1.0)
        items = download_mission(mock.endpoint, timeout_s=1.0)
    assert (items[0].x, items[0].y) == (-350000000, 1490000000)
    assert compare_items(mission.items[1:], items[1:], ardupilot=True) == []


def test_an_injected_nack_is_reported_by_name_and_leaves_ardupilot_partial() -> None:
    mission = build_mission(make_result(straight_path(8)))
    with MockAutopilot(flavour="ardupilot", faults=Faults(result="NO_SPACE", result_seq=4)) \
            as mock:
        with pytest.raises(TransferRejected) as info:
            upload_mission(mock.endpoint, mission, timeout_s=1.0)
        assert len(mock.mission()) == 4
    assert info.value.result == "MAV_MISSION_NO_SPACE"
    assert info.value.partial and "partial" in str(info.value)


def test_a_nack_on_the_count_is_reported_by_name() -> None:
    with MockAutopilot(flavour="px4", faults=Faults(result="DENIED")) as mock, \
            pytest.raises(TransferRejected, match="MAV_MISSION_DENIED"):
        upload_mission(mock.endpoint, build_mission(make_result(autopilot="px4")),
                       timeout_s=1.0)


# a liveness bound only: the wait itself is measured on a fake clock in
# test_transfer_state_machine.py (test_connect_times_out_with_a_clear_message)
@pytest.mark.timeout(60)
def test_a_dead_endpoint_fails_after_the_configured_wait_with_a_clear_message() -> None:
    with pytest.raises(TransferTimeout, match=r"no autopilot heartbeat on udpout:127\.0\.0\.1:"
                                              r"\d+ within 0\.4 s"):
        upload_mission(f"udpout:127.0.0.1:{free_udp_port()}", build_mission(make_result()),
                       timeout_s=0.2, retries=1)


def test_a_refused_tcp_endpoint_is_a_link_error() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(LinkError, match="cannot open tcp"):
        upload_mission(f"tcp:127.0.0.1:{port}", build_mission(make_result()), timeout_s=0.2)


def test_a_malformed_endpoint_is_a_link_error() -> None:
    with pytest.raises(LinkError, match="SCHEME:HOST:PORT"):
        upload_mission("serial:/dev/null", build_mission(make_result()))


def test_a_mission_for_the_wrong_autopilot_is_refused_before_upload() -> None:
    with MockAutopilot(flavour="px4") as mock:
        with pytest.raises(MissionError, match="built for ardupilot"):
            upload_mission(mock.endpoint, build_mission(make_result()), timeout_s=1.0)
        assert mock.received["MISSION_COUNT"] == 0


def test_clear_mission_empties_the_vehicle() -> None:
    with MockAutopilot(flavour="px4") as mock:
        upload_mission(mock.endpoint, build_mission(make_result(autopilot="px4")), timeout_s=1.0)
        assert mock.mission()
        clear_mission(mock.endpoint, timeout_s=1.0)
        assert mock.mission() == []
        assert download_mission(mock.endpoint, timeout_s=1.0) == []


def test_fence_items_travel_with_their_mission_type_over_mavlink2() -> None:
    fence = [MissionItem(seq=k, frame=0, command=5004, current=0, autocontinue=0,
                         param1=50.0, param2=0.0, param3=0.0, param4=0.0,
                         x=-353632610 + k, y=1491652300, z=0.0, mission_type=1)
             for k in range(2)]
    with MockAutopilot(flavour="px4") as mock:
        upload_mission(mock.endpoint, fence, timeout_s=1.0, mission_type=1)
        assert mock.mission(1) == fence and mock.mission(0) == []
        back = download_mission(mock.endpoint, timeout_s=1.0, mission_type=1)
    assert compare_items(fence, back, ardupilot=False) == []


def test_tcp_transport_works_too() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    mission = build_mission(make_result(autopilot="px4"))
    with MockAutopilot(f"tcpin:127.0.0.1:{port}", flavour="px4") as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True, timeout_s=1.0)
    assert outcome.verified


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_uploads_through_30_percent_loss_duplicates_and_reordering_verify(flavour: str) -> None:
    """A short version of bench/upload_robustness.py."""
    mission = build_mission(make_result(straight_path(24 if flavour == "px4" else 23),
                                        autopilot=flavour))
    assert len(mission.items) == 25
    faults = Faults(loss=0.3, duplicate=0.1, reorder=0.1, seed=7)
    with MockAutopilot(flavour=flavour, faults=faults,  # type: ignore[arg-type]
                       request_interval_s=0.03) as mock:
        outcome = upload_mission(mock.endpoint, mission, verify=True, timeout_s=0.15,
                                 retries=30, item_timeout_s=0.03)
        assert outcome.result == "MAV_MISSION_ACCEPTED" and outcome.verified
        assert mock._inbound.dropped + mock._outbound.dropped > 10
