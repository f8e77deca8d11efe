"""MISSION_ITEM_INT items, the Mission that carries them, and the checks they pass before they
leave the ground station. Field names are MAVLink's, verbatim."""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.errors import MissionError
from gcs_planner.geo import GeoPoint

Autopilot = Literal["ardupilot", "px4"]

MAV_FRAME_GLOBAL = int(mavlink.MAV_FRAME_GLOBAL)
MAV_FRAME_MISSION = int(mavlink.MAV_FRAME_MISSION)
MAV_FRAME_GLOBAL_RELATIVE_ALT = int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)
MAV_FRAME_GLOBAL_INT = int(mavlink.MAV_FRAME_GLOBAL_INT)
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
MAV_FRAME_GLOBAL_TERRAIN_ALT = int(mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT)
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = int(mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)

MAV_CMD_NAV_WAYPOINT = int(mavlink.MAV_CMD_NAV_WAYPOINT)
MAV_CMD_NAV_RETURN_TO_LAUNCH = int(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
MAV_CMD_NAV_LAND = int(mavlink.MAV_CMD_NAV_LAND)
MAV_CMD_NAV_TAKEOFF = int(mavlink.MAV_CMD_NAV_TAKEOFF)
MAV_CMD_DO_CHANGE_SPEED = int(mavlink.MAV_CMD_DO_CHANGE_SPEED)

MAV_MISSION_TYPE_MISSION = int(mavlink.MAV_MISSION_TYPE_MISSION)

#: Frames whose x/y are latitude/longitude * 1e7.
GLOBAL_FRAMES = frozenset({
    MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
TERRAIN_FRAMES = frozenset({MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
SUPPORTED_FRAMES = GLOBAL_FRAMES | {MAV_FRAME_MISSION}
#: Commands whose param4 (yaw) may be NaN: "keep the current yaw mode".
NAN_YAW_COMMANDS = frozenset({MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND})
#: ArduPilot's LOCATION_ALT_MAX_M: it refuses |z| at or above this.
ALT_MAX_M = 83_000.0

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def command_name(command: int) -> str:
    """``16`` -> ``"MAV_CMD_NAV_WAYPOINT"`` (or ``"MAV_CMD 12345"`` if unknown)."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return str(entry.name) if entry is not None else f"MAV_CMD {command}"


def float32(value: float) -> float:
    """The value as it travels in a MAVLink float field."""
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def same_float(a: float, b: float) -> bool:
    """Equal on the wire: as float32, NaN equal to NaN."""
    fa, fb = float32(a), float32(b)
    return (math.isnan(fa) and math.isnan(fb)) or fa == fb


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT (without its target_system/target_component)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def name(self) -> str:
        return command_name(self.command)

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: NaN becomes null."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, doc: Any) -> MissionItem:
        if not isinstance(doc, dict):
            raise MissionError("a mission item must be a JSON object")
        unknown = set(doc) - set(FIELDS)
        if unknown:
            raise MissionError(f"{sorted(unknown)[0]}: unknown mission item field")
        try:
            values: dict[str, Any] = {}
            for key in FIELDS:
                if key == "mission_type" and key not in doc:
                    continue
                raw = doc[key]
                if key.startswith("param") or key == "z":
                    values[key] = math.nan if raw is None else float(raw)
                else:
                    if isinstance(raw, bool) or not isinstance(raw, int):
                        raise MissionError(f"{key}: must be an integer, got {raw!r}")
                    values[key] = raw
        except KeyError as exc:
            raise MissionError(f"{exc.args[0]}: missing from a mission item") from None
        except (TypeError, ValueError):
            raise MissionError(f"mission item fields must be numbers: {doc!r}") from None
        return cls(**values)

    def differences(self, other: MissionItem) -> list[str]:
        out: list[str] = []
        for key in FIELDS:
            a, b = getattr(self, key), getattr(other, key)
            equal = same_float(a, b) if isinstance(a, float) or isinstance(b, float) else a == b
            if not equal:
                out.append(f"{key} {a!r} != {b!r}")
        return out


@dataclass(frozen=True)
class FenceCircle:
    """A circular geofence (QGC ``geoFence.circles``); kill zones are exclusion circles."""

    lat: float
    lon: float
    radius_m: float
    inclusion: bool = False


@dataclass(frozen=True)
class Threat:
    """A missile kill zone or radar detection zone, for the map exports."""

    kind: Literal["missile", "radar"]
    index: int
    lat: float
    lon: float
    alt_amsl_m: float
    radius_m: float
    shape: str = "ball"


@dataclass
class Mission:
    """The items to upload, plus what the file formats need around them."""

    items: list[MissionItem]
    autopilot: Autopilot = "ardupilot"
    home: GeoPoint | None = None
    origin: GeoPoint | None = None
    altitude_frame: str = "relative"
    name: str = "mission"
    path: list[GeoPoint] = field(default_factory=list)
    threats: list[Threat] = field(default_factory=list)
    fence: list[FenceCircle] = field(default_factory=list)
    speed_m_s: float | None = None

    def __len__(self) -> int:
        return len(self.items)


def validate_items(items: list[MissionItem], autopilot: str | None = None) -> None:
    """Raise MissionError naming the first item an autopilot would refuse (or we would garble).

    Checks: seq == position; one mission_type; current and autocontinue 0/1 with exactly one
    ``current`` in a non-empty flight plan; a frame ArduPilot/PX4 accept (PX4: no terrain frames);
    lat/lon in range as int32 1e7; finite altitude below ArduPilot's limit; finite params, except
    a NaN yaw (param4) on waypoint, takeoff and land.
    """
    if not items:
        return
    kind = items[0].mission_type
    currents = 0
    for index, item in enumerate(items):
        where = f"item {index} ({item.name})"
        if item.seq != index:
            raise MissionError(f"{where}: seq is {item.seq}, must be {index}")
        if item.mission_type != kind:
            raise MissionError(f"{where}: mission_type {item.mission_type} differs from item 0's "
                               f"{kind}")
        if item.mission_type not in (0, 1, 2):
            raise MissionError(f"{where}: mission_type {item.mission_type} is not 0, 1 or 2")
        if item.current not in (0, 1):
            raise MissionError(f"{where}: current must be 0 or 1, got {item.current}")
        if item.autocontinue not in (0, 1):
            raise MissionError(f"{where}: autocontinue must be 0 or 1, got {item.autocontinue}")
        currents += item.current
        if not 0 <= item.command <= 0xFFFF:
            raise MissionError(f"{where}: command {item.command} is not a uint16")
        if item.frame not in SUPPORTED_FRAMES:
            raise MissionError(f"{where}: frame {item.frame} is not a global or mission frame")
        if autopilot == "px4" and item.frame in TERRAIN_FRAMES:
            raise MissionError(f"{where}: PX4 does not accept terrain-relative frames "
                               "(use altitude_frame 'relative' or 'amsl')")
        for key in ("x", "y"):
            if not isinstance(getattr(item, key), int):
                raise MissionError(f"{where}: {key} must be an integer")
        if item.is_global:
            if not -900_000_000 <= item.x <= 900_000_000:
                raise MissionError(f"{where}: latitude {item.x / 1e7} is outside [-90, 90]")
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                raise MissionError(f"{where}: longitude {item.y / 1e7} is outside [-180, 180]")
        elif not (-2**31 <= item.x < 2**31 and -2**31 <= item.y < 2**31):
            raise MissionError(f"{where}: x/y do not fit an int32")
        if not math.isfinite(item.z) or abs(item.z) >= ALT_MAX_M:
            raise MissionError(f"{where}: altitude z={item.z} must be finite and below "
                               f"{ALT_MAX_M:.0f} m")
        for key in ("param1", "param2", "param3", "param4"):
            value = getattr(item, key)
            if math.isnan(value) and key == "param4" and item.command in NAN_YAW_COMMANDS:
                continue
            if not math.isfinite(value):
                raise MissionError(f"{where}: {key} must be finite, got {value}")
    if kind == MAV_MISSION_TYPE_MISSION and currents != 1:
        raise MissionError(f"exactly one item must have current=1, found {currents}")
