"""MAVLink 2 messages of the mission micro-service, built with pymavlink.

pymavlink chooses MAVLink 1 or 2 when ``mavutil`` is first imported (``MAVLINK20`` in the
environment, any value): this module sets it first, and re-selects the dialect if someone imported
``mavutil`` earlier, so that ``mission_type`` (a MAVLink 2 extension) is always on the wire.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.errors import TransferError
from gcs_planner.geo import from_e7, to_e7
from gcs_planner.mission.items import GLOBAL_FRAMES, MissionItem

if not str(getattr(mavutil.mavlink, "__name__", "")).startswith("pymavlink.dialects.v20."):
    mavutil.set_dialect(mavutil.current_dialect)

#: A pymavlink message object (MAVLink_*_message).
Message = Any

MAV_MISSION_ACCEPTED = int(mavlink.MAV_MISSION_ACCEPTED)
MAV_MISSION_ERROR = int(mavlink.MAV_MISSION_ERROR)
MAV_MISSION_DENIED = int(mavlink.MAV_MISSION_DENIED)
MAV_MISSION_INVALID_SEQUENCE = int(mavlink.MAV_MISSION_INVALID_SEQUENCE)
MAV_MISSION_OPERATION_CANCELLED = int(mavlink.MAV_MISSION_OPERATION_CANCELLED)
MAV_MISSION_TYPE_ALL = int(mavlink.MAV_MISSION_TYPE_ALL)

RESULT_NAMES: dict[int, str] = {
    code: str(entry.name) for code, entry in mavlink.enums["MAV_MISSION_RESULT"].items()
    if not str(entry.name).endswith("_ENUM_END")
}

HOME_POSITION_ID = int(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
GLOBAL_POSITION_INT_ID = int(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)

AUTOPILOT_NAMES = {int(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA): "ardupilot",
                   int(mavlink.MAV_AUTOPILOT_PX4): "px4"}


def result_name(code: int) -> str:
    """``14`` -> ``"MAV_MISSION_DENIED"``."""
    return RESULT_NAMES.get(code, f"MAV_MISSION_RESULT {code}")


def result_code(name: str | int) -> int:
    """``"DENIED"``, ``"MAV_MISSION_DENIED"`` or ``14`` -> 14."""
    if isinstance(name, int):
        if name in RESULT_NAMES:
            return name
        raise ValueError(f"unknown MAV_MISSION_RESULT {name}")
    text = name.strip().upper()
    if text.isdigit():
        return result_code(int(text))
    if not text.startswith("MAV_MISSION_"):
        text = "MAV_MISSION_" + text
    for code, known in RESULT_NAMES.items():
        if known == text:
            return code
    raise ValueError(f"unknown MAV_MISSION_RESULT {name!r}; one of "
                     + ", ".join(n.removeprefix("MAV_MISSION_") for n in RESULT_NAMES.values()))


def item_message(item: MissionItem, target_system: int, target_component: int) -> Message:
    """The MISSION_ITEM_INT carrying ``item``."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
        item.z, item.mission_type)


def legacy_item_message(item: MissionItem, target_system: int, target_component: int) -> Message:
    """The deprecated float MISSION_ITEM (what ArduPilot and PX4 answer a MISSION_REQUEST with)."""
    x: float = from_e7(item.x) if item.frame in GLOBAL_FRAMES else float(item.x)
    y: float = from_e7(item.y) if item.frame in GLOBAL_FRAMES else float(item.y)
    return mavlink.MAVLink_mission_item_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, x, y, item.z,
        item.mission_type)


def item_from_message(msg: Message) -> MissionItem:
    """A MISSION_ITEM_INT (or legacy MISSION_ITEM, lat/lon rounded to 1e-7 deg) as an item."""
    kind = msg.get_type()
    if kind == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    elif kind == "MISSION_ITEM":
        if int(msg.frame) in GLOBAL_FRAMES:
            x, y = to_e7(float(msg.x)), to_e7(float(msg.y))
        else:
            x, y = round(float(msg.x)), round(float(msg.y))
    else:
        raise TransferError(f"not a mission item: {kind}")
    return MissionItem(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                       current=int(msg.current), autocontinue=int(msg.autocontinue),
                       param1=float(msg.param1), param2=float(msg.param2),
                       param3=float(msg.param3), param4=float(msg.param4), x=x, y=y,
                       z=float(msg.z), mission_type=int(getattr(msg, "mission_type", 0)))


def count_message(target_system: int, target_component: int, count: int,
                  mission_type: int) -> Message:
    return mavlink.MAVLink_mission_count_message(target_system, target_component, count,
                                                 mission_type)


def request_int_message(target_system: int, target_component: int, seq: int,
                        mission_type: int) -> Message:
    return mavlink.MAVLink_mission_request_int_message(target_system, target_component, seq,
                                                       mission_type)


def request_message(target_system: int, target_component: int, seq: int,
                    mission_type: int) -> Message:
    """The legacy MISSION_REQUEST (ArduPilot still sends it during uploads)."""
    return mavlink.MAVLink_mission_request_message(target_system, target_component, seq,
                                                   mission_type)


def write_partial_message(target_system: int, target_component: int, start: int, end: int,
                          mission_type: int) -> Message:
    """MISSION_WRITE_PARTIAL_LIST: rewrite items ``start``..``end`` of the stored mission."""
    return mavlink.MAVLink_mission_write_partial_list_message(target_system, target_component,
                                                             start, end, mission_type)


def request_list_message(target_system: int, target_component: int,
                         mission_type: int) -> Message:
    return mavlink.MAVLink_mission_request_list_message(target_system, target_component,
                                                        mission_type)


def ack_message(target_system: int, target_component: int, result: int,
                mission_type: int) -> Message:
    return mavlink.MAVLink_mission_ack_message(target_system, target_component, result,
                                               mission_type)


def clear_all_message(target_system: int, target_component: int, mission_type: int) -> Message:
    return mavlink.MAVLink_mission_clear_all_message(target_system, target_component,
                                                     mission_type)


def request_message_command(target_system: int, target_component: int,
                            message_id: int) -> Message:
    """COMMAND_LONG MAV_CMD_REQUEST_MESSAGE: send ``message_id`` once."""
    return mavlink.MAVLink_command_long_message(
        target_system, target_component, int(mavlink.MAV_CMD_REQUEST_MESSAGE), 0,
        float(message_id), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def heartbeat_message(mav_type: int, autopilot: int, *, base_mode: int = 0,
                      system_status: int = 0) -> Message:
    return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, base_mode, 0, system_status, 3)


def gcs_heartbeat() -> Message:
    return heartbeat_message(int(mavlink.MAV_TYPE_GCS), int(mavlink.MAV_AUTOPILOT_INVALID))
