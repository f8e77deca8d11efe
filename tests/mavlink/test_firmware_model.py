"""The model of what ArduPilot keeps of an item, held to what ArduCopter 4.7 in SITL read back
(``data/arducopter-storage.json``, recorded by bench/upload_sitl_probe.py), and the read-back
comparison built on it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from mavlink_helpers import simple_items

from gcs_planner.mavlink import compare_items
from gcs_planner.mavlink.firmware import ARDUPILOT, PX4, ardupilot_altitude, storage_model
from gcs_planner.mavlink.wire import result_name
from gcs_planner.mission.items import MissionItem

RECORD = json.loads((Path(__file__).parent / "data" / "arducopter-storage.json").read_text())
CASES: list[dict[str, Any]] = RECORD["cases"]


def item(doc: dict[str, Any]) -> MissionItem:
    return MissionItem.from_dict({**doc, "seq": 1, "current": 0})


def label(case: dict[str, Any]) -> str:
    s = case["sent"]
    return f"cmd{s['command']}-frame{s['frame']}-p{s['param1']}-z{s['z']}"


def test_the_record_covers_the_commands_and_frames_of_our_missions() -> None:
    commands = {c["sent"]["command"] for c in CASES}
    frames = {c["sent"]["frame"] for c in CASES}
    assert {16, 20, 21, 22, 178} <= commands and {0, 3, 5, 6, 10, 11, 2} <= frames
    assert len(CASES) > 800


@pytest.mark.parametrize("case", [c for c in CASES if "stored" in c],
                         ids=label)
def test_the_model_reads_back_each_recorded_item_exactly_as_the_firmware_did(
        case: dict[str, Any]) -> None:
    sent, kept = item(case["sent"]), item(case["stored"])
    assert ARDUPILOT.refusal(sent) is None
    assert ARDUPILOT.stored(sent).differences(kept) == []


@pytest.mark.parametrize("case", [c for c in CASES if "result" in c], ids=label)
def test_the_model_refuses_each_recorded_item_the_firmware_refused(case: dict[str, Any]) -> None:
    refusal = ARDUPILOT.refusal(item(case["sent"]))
    assert refusal is not None and result_name(refusal) == case["result"]


@pytest.mark.parametrize("case", [c for c in CASES if "stored" in c][::7], ids=label)
def test_storing_a_stored_item_again_changes_nothing(case: dict[str, Any]) -> None:
    """So that a mission read back from the vehicle uploads back exactly (a restore)."""
    once = ARDUPILOT.stored(item(case["sent"]))
    assert ARDUPILOT.stored(once).differences(once) == []


def test_ardupilot_keeps_altitudes_in_whole_centimetres_truncated_toward_zero() -> None:
    # read back as float32(cm) * 0.01f, the values ArduCopter sent back in SITL
    assert ardupilot_altitude(25.1234) == 25.119998931884766
    assert ardupilot_altitude(-0.0071) == 0.0
    assert ardupilot_altitude(-12.345) == -12.34000015258789
    assert ardupilot_altitude(0.29) == 0.28999999165534973   # float32 0.29 * 100 is 29.0


def test_ardupilot_keeps_only_the_hold_time_of_a_waypoint_in_whole_seconds() -> None:
    waypoint = simple_items(2)[1]   # param2 5 (acceptance radius), param4 NaN (yaw)
    kept = ARDUPILOT.stored(MissionItem(**{**waypoint.__dict__, "param1": 2.9, "frame": 6}))
    assert (kept.param1, kept.param2, kept.param3, kept.param4, kept.frame) == (
        2.0, 0.0, 0.0, 0.0, 3)


def test_px4_is_modelled_as_keeping_items_as_sent() -> None:
    sent = simple_items(3)
    assert [PX4.stored(it) for it in sent] == sent and storage_model("px4") is PX4


def test_a_read_back_compares_with_what_the_firmware_keeps_and_names_item_field_and_values(
        ) -> None:
    sent = simple_items(3)
    kept = [ARDUPILOT.stored(it) for it in sent]
    assert compare_items(sent, kept, flavour="ardupilot") == []
    assert compare_items(sent, kept, flavour="px4") != []
    wrong = [*kept[:2], MissionItem(**{**kept[2].__dict__, "z": 25.0})]
    assert compare_items(sent, wrong, flavour="ardupilot") == [
        "item 2 (MAV_CMD_NAV_WAYPOINT) z: expected 22, vehicle 25"]
    assert compare_items(sent, kept[:2], flavour="ardupilot") == [
        "the vehicle holds 2 items, 3 were uploaded"]


def test_a_changed_parameter_is_named_with_what_was_sent_when_the_firmware_converts_it() -> None:
    sent = [MissionItem(**{**it.__dict__, "param1": 2.7}) for it in simple_items(2)]
    kept = [ARDUPILOT.stored(it) for it in sent]
    wrong = [kept[0], MissionItem(**{**kept[1].__dict__, "param1": 3.0})]
    assert compare_items(sent, wrong, flavour="ardupilot") == [
        "item 1 (MAV_CMD_NAV_WAYPOINT) param1: expected 2 (sent 2.70000005), vehicle 3"]


def test_ardupilot_s_home_is_compared_by_distance_and_not_before_a_gps_fix() -> None:
    sent = simple_items(2)
    home = sent[0]
    near = MissionItem(**{**home.__dict__, "x": home.x + 10, "z": 590.0})    # 1 m, other alt
    far = MissionItem(**{**home.__dict__, "x": home.x + 3000})               # 33 m
    unset = MissionItem(**{**home.__dict__, "x": 0, "y": 0, "z": 0.0})
    rest = [ARDUPILOT.stored(sent[1])]
    assert compare_items(sent, [near, *rest], flavour="ardupilot") == []
    assert compare_items(sent, [unset, *rest], flavour="ardupilot") == []
    [message] = compare_items(sent, [far, *rest], flavour="ardupilot")
    assert message.startswith("item 0 (home): the vehicle's home") and "is 33.3 m from" in message
    assert compare_items(sent, [far, *rest], flavour="ardupilot", home_tolerance_m=None) == []


def test_the_record_shows_home_as_zeros_before_the_gps_fix_and_rewritten_after() -> None:
    before, after = RECORD["seq0_before_fix"], RECORD["seq0_after_fix"]
    assert (before["x"], before["y"], before["z"]) == (0, 0, 0.0)
    assert after["x"] == RECORD["seq0_uploaded"]["x"] and not math.isclose(
        after["z"], RECORD["seq0_uploaded"]["z"])
