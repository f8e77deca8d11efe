"""The mock autopilot's vehicle side, driven directly (no thread, no sockets): what each flavour
does with a repeated MISSION_COUNT, with its own transfer timeout and with an item outside a
transfer, as PX4's mavlink_mission.cpp and ArduPilot's MissionItemProtocol do."""

from __future__ import annotations

import math
from typing import Any

import pytest
from mavlink_helpers import simple_items
from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.mavlink import MockAutopilot
from gcs_planner.mavlink.wire import count_message, item_message

GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def from_gcs(msg: Any) -> Any:
    return GCS.decode(bytearray(msg.pack(GCS)))


def replies(mock: MockAutopilot) -> list[tuple[str, int]]:
    """What the mock has sent since the last call: (type, seq or ack result)."""
    out = mock._outbound.due(math.inf)
    return [(m.get_type(), int(m.seq) if hasattr(m, "seq") else int(m.type)) for m in out]


ERROR = ("MISSION_ACK", int(mavlink.MAV_MISSION_ERROR))
ACCEPTED = ("MISSION_ACK", int(mavlink.MAV_MISSION_ACCEPTED))


def send_items(mock: MockAutopilot, seqs: range, now: float) -> None:
    items = simple_items(5)
    for seq in seqs:
        mock._handle(from_gcs(item_message(items[seq], 1, 1)), now)


def test_px4_answers_a_repeated_count_mid_transfer_with_mission_error_and_goes_on() -> None:
    mock = MockAutopilot(flavour="px4")
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.001)   # before item 0: asks again
    assert replies(mock) == [("MISSION_REQUEST_INT", 0)] * 2
    send_items(mock, range(2), 0.002)
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.003)   # a late copy: "busy"
    assert replies(mock) == [("MISSION_REQUEST_INT", 1), ("MISSION_REQUEST_INT", 2), ERROR]
    send_items(mock, range(2, 5), 0.004)
    assert replies(mock)[-1] == ACCEPTED and len(mock.mission()) == 5


def test_ardupilot_starts_over_on_a_repeated_count() -> None:
    mock = MockAutopilot(flavour="ardupilot")
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    send_items(mock, range(2), 0.001)
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.002)
    assert replies(mock)[-1] == ("MISSION_REQUEST", 0)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_a_receive_is_dropped_after_the_transfer_timeout(flavour: str) -> None:
    """PX4 drops it silently ("Operation timeout"), ArduPilot acks OPERATION_CANCELLED; either
    then acks a stray item MAV_MISSION_ERROR."""
    mock = MockAutopilot(flavour=flavour, transfer_timeout_s=1.0,  # type: ignore[arg-type]
                         request_interval_s=0.25)
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    send_items(mock, range(2), 0.001)
    replies(mock)
    for k in range(1, 6):
        mock._tick(0.25 * k + 0.001)
    assert mock._receiving is None
    acks = [r for r in replies(mock) if r[0] == "MISSION_ACK"]
    cancelled = ("MISSION_ACK", int(mavlink.MAV_MISSION_OPERATION_CANCELLED))
    assert acks == ([] if flavour == "px4" else [cancelled])
    send_items(mock, range(2, 3), 2.0)
    assert replies(mock) == [ERROR]


def test_px4_counts_any_item_of_the_transfer_as_heard() -> None:
    mock = MockAutopilot(flavour="px4", transfer_timeout_s=1.0, request_interval_s=0.25)
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    for k in range(1, 12):   # 2.75 s of items 3 (out of sequence): still receiving
        send_items(mock, range(3, 4), 0.25 * k)
        mock._tick(0.25 * k + 0.001)
    assert mock._receiving is not None


def test_px4_re_acks_a_repeated_last_item_and_acks_any_other_stray_item_with_error() -> None:
    mock = MockAutopilot(flavour="px4")
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    send_items(mock, range(5), 0.001)
    replies(mock)
    send_items(mock, range(4, 5), 0.002)
    send_items(mock, range(3, 4), 0.003)
    assert replies(mock) == [ACCEPTED, ERROR]


def test_ardupilot_acks_a_repeated_last_item_with_mission_error_as_the_firmware_does() -> None:
    """ArduCopter in SITL: its ACK goes out once; done receiving, any item draws ERROR."""
    mock = MockAutopilot(flavour="ardupilot")
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    send_items(mock, range(5), 0.001)
    assert replies(mock)[-1] == ACCEPTED
    send_items(mock, range(4, 5), 0.002)
    assert replies(mock) == [ERROR]


def test_ardupilot_re_requests_every_second_and_cancels_after_8_s_without_an_item() -> None:
    mock = MockAutopilot(flavour="ardupilot")
    mock._handle(from_gcs(count_message(1, 1, 3, 0)), 0.0)
    for k in range(1, 8):
        mock._tick(k + 0.0001)
    assert replies(mock) == [("MISSION_REQUEST", 0)] * 8
    mock._tick(8.0)
    assert replies(mock) == []
    mock._tick(8.01)
    assert replies(mock) == [("MISSION_ACK", int(mavlink.MAV_MISSION_OPERATION_CANCELLED))]


def test_ardupilot_appends_an_item_0_sent_to_an_empty_mission_after_its_home_slot() -> None:
    """What ArduCopter does (AP_Mission writes home into an empty mission first): a one-item
    mission uploaded onto an empty one reads back as two items."""
    mock = MockAutopilot(flavour="ardupilot")
    mock._handle(from_gcs(count_message(1, 1, 1, 0)), 0.0)
    send_items(mock, range(1), 0.001)
    assert [item.x for item in mock.mission()] == [0, simple_items(1)[0].x]
    mock._handle(from_gcs(count_message(1, 1, 1, 0)), 0.01)
    send_items(mock, range(1), 0.011)
    assert len(mock.mission()) == 1


def test_ardupilot_rewrites_part_of_its_mission_on_a_partial_write_as_sitl_does() -> None:
    """In SITL: MISSION_WRITE_PARTIAL_LIST(3, 5) draws requests for 3, 4, 5 and ACCEPTED; an end
    of -1 draws MAV_MISSION_ERROR; a second copy right after the first, MAV_MISSION_DENIED."""
    from gcs_planner.mavlink.wire import write_partial_message

    mock = MockAutopilot(flavour="ardupilot")
    mock._handle(from_gcs(count_message(1, 1, 5, 0)), 0.0)
    send_items(mock, range(5), 0.001)
    replies(mock)
    mock._handle(from_gcs(write_partial_message(1, 1, 3, 4, 0)), 0.01)
    send_items(mock, range(3, 5), 0.011)
    assert replies(mock) == [("MISSION_REQUEST", 3), ("MISSION_REQUEST", 4), ACCEPTED]
    mock._handle(from_gcs(write_partial_message(1, 1, 3, -1, 0)), 0.02)
    assert replies(mock) == [ERROR]
    assert len(mock.mission()) == 5
    # a second copy while the first is being received is denied, and the first goes on
    mock._handle(from_gcs(write_partial_message(1, 1, 3, 4, 0)), 0.03)
    mock._handle(from_gcs(write_partial_message(1, 1, 3, 4, 0)), 0.031)
    denied = ("MISSION_ACK", int(mavlink.MAV_MISSION_DENIED))
    assert replies(mock) == [("MISSION_REQUEST", 3), denied]
