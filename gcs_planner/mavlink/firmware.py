"""What a firmware keeps of a mission item, so that a read-back can be compared with what the
vehicle was sent the way the vehicle keeps it, and the mock autopilot can store items the same way.

The ArduPilot model was learned from ArduCopter 4.7.0 running in SITL by
``bench/upload_sitl_probe.py``; its record (``tests/mavlink/data/arducopter-storage.json``, 800+
pairs of sent and read-back items) is what the tests hold this model to, and a SITL test compares
the mock's read-back with the firmware's, item by item. What ArduPilot does:

* Every parameter is converted to the type its command keeps it in (``AP_Mission``): the float as
  C converts it, truncated toward zero through int32 and wrapped to the field's width (so -1.7
  kept as uint16 reads back 65535), or dropped (reads back 0). NAV_WAYPOINT keeps only the hold
  time (param1, whole seconds): its acceptance radius, pass radius and yaw read back 0.
* Commands with a location keep latitude and longitude as sent and the altitude in whole
  centimetres, truncated toward zero (25.1234 m -> 25.12 m, -0.0071 -> 0.0), read back as a
  float32; their frame comes back without ``_INT`` (GLOBAL_INT 5 -> GLOBAL 0,
  RELATIVE_ALT_INT 6 -> 3, TERRAIN_ALT_INT 11 -> 10; MISSION 2 -> GLOBAL 0).
* Commands without a location (DO_*, CONDITION_*, NAV_DELAY, and NAV_RETURN_TO_LAUNCH) read back
  in frame GLOBAL (0) with x, y, z = 0.
* ``autocontinue`` is not kept (reads back 1), nor ``current`` (0 on a vehicle not flying the
  mission).
* Seq 0 is the vehicle's home, not what was uploaded there: 0, 0, 0 until the GPS has a fix,
  then the home position (latitude/longitude rounded by its own arithmetic, e.g. 149.1652300 ->
  149.1652299, and the altitude its EKF found). It is compared by position, not by this model.
* It refuses NaN in param1-3 (INVALID_PARAM1..3), NaN in param4 except for NAV_WAYPOINT,
  NAV_LOITER_UNLIM, NAV_LAND and NAV_TAKEOFF (INVALID_PARAM4), and a DO_JUMP to seq 0
  (MAV_MISSION_ERROR).

PX4 is modelled as keeping every item as sent (no PX4 firmware was available to learn from).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.mission.items import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_FRAME_MISSION,
    MissionItem,
    float32,
)

Conversion = Callable[[float], float]


def _c_int(value: float) -> int:
    """A float32 converted to int32 as x86 C does: truncated toward zero, INT32_MIN when out
    of range."""
    v = float32(value)
    if not math.isfinite(v) or not -(2.0**31) <= v < 2.0**31:
        return -(2**31)
    return math.trunc(v)


def _wrap(bits: int, signed: bool) -> Conversion:
    def convert(value: float) -> float:
        n = _c_int(value) & ((1 << bits) - 1)
        if signed and n >= 1 << (bits - 1):
            n -= 1 << bits
        return float(n)
    return convert


def _zero(value: float) -> float:
    return 0.0


def _float(value: float) -> float:
    return float32(value)


def _sign(value: float) -> float:
    """A direction kept as one bit: -1 for a negative value, else 1 (NaN too)."""
    return -1.0 if value < 0 else 1.0


def _positive(value: float) -> float:
    return 1.0 if value > 0 else 0.0


def _signed_radius(value: float) -> float:
    """|value| as uint16 metres, with the direction bit."""
    return _sign(value) * _wrap(16, False)(abs(value))


U8, I8, U16, I16 = _wrap(8, False), _wrap(8, True), _wrap(16, False), _wrap(16, True)
ZERO, FLOAT, SIGN, POSITIVE = _zero, _float, _sign, _positive

C = mavlink
#: (param1, param2, param3, param4) conversions per command (ArduCopter 4.7 AP_Mission).
ARDUPILOT_PARAMS: dict[int, tuple[Conversion, Conversion, Conversion, Conversion]] = {
    int(C.MAV_CMD_NAV_WAYPOINT): (U16, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_NAV_LOITER_UNLIM): (ZERO, ZERO, _signed_radius, ZERO),
    int(C.MAV_CMD_NAV_LOITER_TIME): (U16, ZERO, SIGN, POSITIVE),
    int(C.MAV_CMD_NAV_RETURN_TO_LAUNCH): (ZERO, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_NAV_LAND): (U16, ZERO, ZERO, SIGN),
    int(C.MAV_CMD_NAV_TAKEOFF): (U16, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_NAV_SPLINE_WAYPOINT): (U16, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_DO_SET_ROI): (U16, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_DO_LAND_START): (ZERO, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_NAV_DELAY): (FLOAT, I8, I8, I8),
    int(C.MAV_CMD_CONDITION_DELAY): (FLOAT, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_CONDITION_DISTANCE): (FLOAT, ZERO, ZERO, ZERO),
    int(C.MAV_CMD_CONDITION_YAW): (FLOAT, FLOAT, I8, U8),
    int(C.MAV_CMD_DO_JUMP): (U16, I16, ZERO, ZERO),
    int(C.MAV_CMD_DO_CHANGE_SPEED): (U8, FLOAT, FLOAT, ZERO),
    int(C.MAV_CMD_DO_SET_RELAY): (U8, U8, ZERO, ZERO),
    int(C.MAV_CMD_DO_SET_SERVO): (U8, U16, ZERO, ZERO),
    int(C.MAV_CMD_DO_SET_CAM_TRIGG_DIST): (FLOAT, ZERO, U8, ZERO),
}
#: Commands stored with a location (the rest read back in frame 0 with x, y, z = 0).
ARDUPILOT_LOCATED = frozenset({
    int(C.MAV_CMD_NAV_WAYPOINT), int(C.MAV_CMD_NAV_LOITER_UNLIM), int(C.MAV_CMD_NAV_LOITER_TURNS),
    int(C.MAV_CMD_NAV_LOITER_TIME), int(C.MAV_CMD_NAV_LAND), int(C.MAV_CMD_NAV_TAKEOFF),
    int(C.MAV_CMD_NAV_SPLINE_WAYPOINT), int(C.MAV_CMD_DO_SET_ROI), int(C.MAV_CMD_DO_LAND_START),
})
#: Commands whose param4 may be NaN.
ARDUPILOT_NAN_PARAM4 = frozenset({
    int(C.MAV_CMD_NAV_WAYPOINT), int(C.MAV_CMD_NAV_LOITER_UNLIM), int(C.MAV_CMD_NAV_LAND),
    int(C.MAV_CMD_NAV_TAKEOFF),
})
#: ``_INT`` and MISSION frames -> the frame a located item reads back in.
ARDUPILOT_FRAMES = {
    MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL, MAV_FRAME_MISSION: MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: MAV_FRAME_GLOBAL_TERRAIN_ALT,
}


def ardupilot_altitude(z: float) -> float:
    """An altitude as ArduPilot keeps it: int32 centimetres of float32(z) * 100 (in float32),
    read back as float32(cm) * 0.01 (in float32)."""
    cm = _c_int(float(np.float32(z) * np.float32(100.0)))
    return float(np.float32(cm) * np.float32(0.01))


def _loiter_turns(p1: float, p3: float) -> tuple[float, float]:
    """NAV_LOITER_TURNS packs turns (low byte, at most 255) and the radius (high byte: metres up
    to 255, else tens of metres) into one uint16; the turns limit compares signed (so negative
    turns fill both bytes, as the firmware shows)."""
    turns = min(255, _c_int(p1))
    radius_m = abs(float32(p3))
    scaled = radius_m > 255
    high = min(255, int(radius_m / 10)) if scaled else int(radius_m)
    packed = (turns & 0xFFFF) | (high << 8)
    low, high = packed & 0xFF, (packed >> 8) & 0xFF
    return float(low), _sign(p3) * high * (10.0 if scaled else 1.0)


class StorageModel(Protocol):
    """How a firmware stores mission items."""

    name: str

    def stored(self, item: MissionItem) -> MissionItem:
        """The item as the vehicle will read it back (seq 0 of an ArduPilot mission aside)."""
        ...

    def refusal(self, item: MissionItem) -> int | None:
        """The MAV_MISSION_RESULT with which the firmware refuses the item, or None."""
        ...


class ArduPilotStorage:
    """ArduCopter 4.7's AP_Mission, as learned in SITL."""

    name = "ardupilot"

    def stored(self, item: MissionItem) -> MissionItem:
        if item.mission_type != 0:
            return item
        command = item.command
        conversions = ARDUPILOT_PARAMS.get(command)
        params = (item.param1, item.param2, item.param3, item.param4)
        if command == int(C.MAV_CMD_NAV_LOITER_TURNS):
            p1, p3 = _loiter_turns(item.param1, item.param3)
            params = (p1, 0.0, p3, POSITIVE(item.param4))
        elif conversions is not None:
            params = tuple(f(p) for f, p in zip(conversions, params, strict=True))  # type: ignore[assignment]
        else:
            return item   # a command not learned: compared as sent
        if command in ARDUPILOT_LOCATED:
            frame, x, y = ARDUPILOT_FRAMES.get(item.frame, item.frame), item.x, item.y
            z = ardupilot_altitude(item.z)
        else:
            frame, x, y, z = MAV_FRAME_GLOBAL, 0, 0, 0.0
        return replace(item, frame=frame, current=0, autocontinue=1, param1=params[0],
                       param2=params[1], param3=params[2], param4=params[3], x=x, y=y, z=z)

    def refusal(self, item: MissionItem) -> int | None:
        for n, value in enumerate((item.param1, item.param2, item.param3), start=1):
            if math.isnan(value):
                return int(getattr(C, f"MAV_MISSION_INVALID_PARAM{n}"))
        if math.isnan(item.param4) and item.command not in ARDUPILOT_NAN_PARAM4:
            return int(C.MAV_MISSION_INVALID_PARAM4)
        if item.command == int(C.MAV_CMD_DO_JUMP) and U16(item.param1) == 0:
            return int(C.MAV_MISSION_ERROR)
        return None


class AsSent:
    """A firmware modelled as keeping every item exactly as sent."""

    def __init__(self, name: str) -> None:
        self.name = name

    def stored(self, item: MissionItem) -> MissionItem:
        return item

    def refusal(self, item: MissionItem) -> int | None:
        return None


ARDUPILOT = ArduPilotStorage()
PX4 = AsSent("px4")
GENERIC = AsSent("generic")


def storage_model(flavour: str | None) -> StorageModel:
    """The model of ``"ardupilot"``, ``"px4"`` or another autopilot (None)."""
    if flavour == "ardupilot":
        return ARDUPILOT
    if flavour == "px4":
        return PX4
    return GENERIC
