"""Driving an ArduCopter SITL from the tests: commands, modes, arming, and the vehicle's
track from GLOBAL_POSITION_INT. Every wait has a deadline."""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.geo import GeoPoint, from_e7, offset_m, to_e7
from gcs_planner.mavlink import MissionClient

#: ArduCopter's flight modes (custom_mode).
GUIDED, AUTO, RTL, LAND = 4, 3, 6, 9


def command(client: MissionClient, cmd: int, *params: float, timeout_s: float = 10.0) -> int:
    """COMMAND_LONG, re-sent every second until its COMMAND_ACK; the MAV_RESULT."""
    assert client.target is not None
    values = [*params, *[0.0] * (7 - len(params))]
    deadline = time.monotonic() + timeout_s
    next_send = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_send:
            client.link.send(mavlink.MAVLink_command_long_message(
                client.target.system, client.target.component, cmd, 0, *values))
            next_send = time.monotonic() + 1.0
        msg = client.link.recv(0.1)
        if msg is not None and msg.get_type() == "COMMAND_ACK" and int(msg.command) == cmd:
            return int(msg.result)
    raise AssertionError(f"no COMMAND_ACK for command {cmd} within {timeout_s} s")


def set_home(client: MissionClient, point: GeoPoint | None, timeout_s: float = 10.0) -> None:
    """MAV_CMD_DO_SET_HOME at ``point`` (as COMMAND_INT: COMMAND_LONG's float32 parameters
    would move it by up to a metre), or where the vehicle is (None)."""
    if point is None:
        result = command(client, int(mavlink.MAV_CMD_DO_SET_HOME), 1.0)
        assert result == int(mavlink.MAV_RESULT_ACCEPTED), result
        return
    assert client.target is not None
    deadline = time.monotonic() + timeout_s
    next_send = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_send:
            client.link.send(mavlink.MAVLink_command_int_message(
                client.target.system, client.target.component, int(mavlink.MAV_FRAME_GLOBAL),
                int(mavlink.MAV_CMD_DO_SET_HOME), 0, 0, 0.0, 0.0, 0.0, 0.0, to_e7(point.lat),
                to_e7(point.lon), point.alt_amsl_m))
            next_send = time.monotonic() + 1.0
        msg = client.link.recv(0.1)
        if (msg is not None and msg.get_type() == "COMMAND_ACK"
                and int(msg.command) == int(mavlink.MAV_CMD_DO_SET_HOME)):
            assert int(msg.result) == int(mavlink.MAV_RESULT_ACCEPTED), int(msg.result)
            return
    raise AssertionError(f"no COMMAND_ACK for DO_SET_HOME within {timeout_s} s")


def set_mode(client: MissionClient, mode: int) -> None:
    result = command(client, int(mavlink.MAV_CMD_DO_SET_MODE),
                     float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode))
    assert result == int(mavlink.MAV_RESULT_ACCEPTED), (mode, result)


def stream(client: MissionClient, message_id: int, interval_s: float) -> None:
    """MAV_CMD_SET_MESSAGE_INTERVAL (in the vehicle's time: simulated time in SITL)."""
    command(client, int(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL), float(message_id),
            interval_s * 1e6)


def arm(client: MissionClient, timeout_s: float = 120.0) -> None:
    """Arm, retrying while the pre-arm checks still fail (EKF settling after boot)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = command(client, int(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), 1.0)
        if result == int(mavlink.MAV_RESULT_ACCEPTED):
            return
        time.sleep(0.5)
    raise AssertionError(f"SITL did not arm within {timeout_s} s")


@dataclass(frozen=True)
class Fix:
    """One GLOBAL_POSITION_INT: position, altitude above home, and whether armed then."""

    point: GeoPoint
    relative_alt_m: float
    armed: bool


def track(client: MissionClient, until: Any, timeout_s: float) -> list[Fix]:
    """Every GLOBAL_POSITION_INT until ``until(fixes)`` is true (or the deadline: then an
    AssertionError naming what was seen last)."""
    fixes: list[Fix] = []
    armed = True
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = client.link.recv(0.2)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(int(msg.base_mode) & int(mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
        elif kind == "GLOBAL_POSITION_INT":
            fixes.append(Fix(GeoPoint(from_e7(int(msg.lat)), from_e7(int(msg.lon)),
                                      int(msg.alt) / 1000.0), int(msg.relative_alt) / 1000.0,
                             armed))
            if until(fixes):
                return fixes
    last = fixes[-1] if fixes else None
    raise AssertionError(f"flight not over within {timeout_s} s; last fix {last}")


def closest_approach_m(fixes: list[Fix], target: GeoPoint, target_relative_alt_m: float,
                       home: GeoPoint) -> float:
    """The least 3-D distance between ``target`` and the track flown (straight between
    consecutive fixes), in metres east/north/up of home."""
    te, tn = offset_m(home, target)
    points = [(*offset_m(home, f.point), f.relative_alt_m) for f in fixes]
    best = math.inf
    for a, b in itertools.pairwise(points):
        d = [b[k] - a[k] for k in range(3)]
        rel = [(te, tn, target_relative_alt_m)[k] - a[k] for k in range(3)]
        span = sum(c * c for c in d)
        t = 0.0 if span == 0 else max(0.0, min(1.0, sum(rel[k] * d[k] for k in range(3)) / span))
        best = min(best, math.dist((a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]),
                                   (te, tn, target_relative_alt_m)))
    return best


def position_of(item: Any) -> GeoPoint:
    """A mission item's latitude/longitude (altitude as its z)."""
    return GeoPoint(from_e7(item.x), from_e7(item.y), item.z)


__all__ = ["AUTO", "GUIDED", "LAND", "RTL", "Fix", "arm", "closest_approach_m", "command",
           "position_of", "set_home", "set_mode", "stream", "to_e7", "track"]
