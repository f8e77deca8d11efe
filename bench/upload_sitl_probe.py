"""What ArduPilot keeps of a mission item: upload probe items to a real ArduCopter (SITL), read
them back, and record each pair (sent, stored) to a JSON file, from which
``gcs_planner.mavlink.firmware`` was written and against which its tests check it.

    python bench/upload_sitl_probe.py [-o tests/mavlink/data/arducopter-storage.json]

Each probe is one upload of home + the probe items of one command (every parameter pattern,
frame and altitude below), read back whole; a command whose batch is refused is probed item by
item, and a refused item is recorded with the MAV_MISSION_RESULT it drew. The record also holds
seq 0 before and after the simulated GPS fix, and the home the vehicle reports.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from gcs_planner.errors import TransferRejected
from gcs_planner.mavlink import MissionClient, PymavlinkLink
from gcs_planner.mavlink.sitl import Sitl, find_binary
from gcs_planner.mission.items import MissionItem

REPOSITORY = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPOSITORY / "tests" / "mavlink" / "data" / "arducopter-storage.json"
NAN = math.nan
LAT, LON = -353632610, 1491652300

#: Commands a Copter mission may hold, positional ones with their lat/lon/alt.
POSITIONAL = {16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS",
              19: "NAV_LOITER_TIME", 20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND",
              22: "NAV_TAKEOFF", 82: "NAV_SPLINE_WAYPOINT", 201: "DO_SET_ROI",
              189: "DO_LAND_START"}
OTHER = {93: "NAV_DELAY", 112: "CONDITION_DELAY", 114: "CONDITION_DISTANCE",
         115: "CONDITION_YAW", 177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 181: "DO_SET_RELAY",
         183: "DO_SET_SERVO", 206: "DO_SET_CAM_TRIGG_DIST"}
PARAMS = {
    "zero": (0.0, 0.0, 0.0, 0.0),
    "fraction": (1.7, 2.6, 3.4, 4.6),
    "negative": (-1.7, -2.6, -3.4, -4.6),
    "nan-yaw": (0.0, 5.0, 0.0, NAN),
    "large": (70000.7, 300.7, 256.2, 400.9),
    "nan-1": (NAN, 0.0, 0.0, 0.0),
    "nan-2": (0.0, NAN, 0.0, 0.0),
    "nan-3": (0.0, 0.0, NAN, 0.0),
}
FRAMES_POSITIONAL = (0, 2, 3, 5, 6, 10, 11)
FRAMES_OTHER = (2, 0, 3)
ALTITUDES = (25.1234, -0.0071, 0.29, 614.1299, -12.345, 0.079)


def item(seq: int, frame: int, command: int, params: tuple[float, float, float, float],
         x: int, y: int, z: float, autocontinue: int = 1) -> MissionItem:
    return MissionItem(seq=seq, frame=frame, command=command, current=1 if seq == 0 else 0,
                       autocontinue=autocontinue, param1=params[0], param2=params[1],
                       param3=params[2],
                       param4=params[3], x=x, y=y, z=z)


def probes(command: int) -> list[MissionItem]:
    out: list[MissionItem] = []
    positional = command in POSITIONAL
    for name, params in PARAMS.items():
        if command == 177:   # DO_JUMP: param1 is a target seq, which must exist
            params = (1.0 + params[0] % 1.0, *params[1:])
        if positional:
            for frame in FRAMES_POSITIONAL if not name.startswith("nan-") else (3,):
                for z in (ALTITUDES if name == "fraction" else ALTITUDES[:1]):
                    out.append(item(0, frame, command, params, LAT - 1000 * len(out),
                                    LON + 1000 * len(out), z))
        else:
            for frame in FRAMES_OTHER if not name.startswith("nan-") else (2,):
                out.append(item(0, frame, command, params, 5 if name != "zero" else 0,
                                6 if name != "zero" else 0, 7.0 if name != "zero" else 0.0))
    out.append(item(0, 3 if positional else 2, command, (0.0, 0.0, 0.0, 0.0),
                    LAT if positional else 0, LON if positional else 0,
                    10.0 if positional else 0.0, autocontinue=0))
    return out


def as_doc(it: MissionItem) -> dict[str, Any]:
    doc = it.to_dict()
    doc.pop("seq")
    doc.pop("current")
    return doc


def upload_and_read(client: MissionClient, home: MissionItem,
                    batch: list[MissionItem]) -> list[MissionItem]:
    items = [home] + [it.with_seq(k + 1) for k, it in enumerate(batch)]
    client.upload(items)
    return client.download()[1:]


def probe(client: MissionClient, home: MissionItem) -> list[dict[str, Any]]:
    cases: list[dict[str, Any]] = []
    for command in (*POSITIONAL, *OTHER):
        batch = probes(command)
        try:
            pairs: list[tuple[MissionItem, MissionItem | str]] = list(
                zip(batch, upload_and_read(client, home, batch), strict=True))
        except TransferRejected:
            pairs = []
            for one in batch:
                try:
                    pairs.append((one, upload_and_read(client, home, [one])[0]))
                except TransferRejected as exc:
                    pairs.append((one, str(exc.result)))
        for sent, got in pairs:
            case: dict[str, Any] = {"sent": as_doc(sent)}
            if isinstance(got, str):
                case["result"] = got
            else:
                case["stored"] = as_doc(got)
            cases.append(case)
        print(f"{POSITIONAL.get(command) or OTHER[command]}: {len(pairs)} probes", file=sys.stderr)
    return cases


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    binary = find_binary(REPOSITORY)
    if binary is None:
        print("no SITL binary (../shared/sitl/arducopter)", file=sys.stderr)
        return 2
    with Sitl(binary, speedup=10) as sitl:
        link = PymavlinkLink(sitl.endpoint)
        client = MissionClient(link, endpoint=sitl.endpoint)
        client.connect(timeout_s=30)
        home = item(0, 0, 16, (0.0, 0.0, 0.0, 0.0), LAT, LON, 584.0)
        started = time.monotonic()
        while True:   # the firmware's storage answers NO_SPACE for a moment after boot
            try:
                client.upload([home])
                break
            except TransferRejected:
                if time.monotonic() - started > 30:
                    raise
                time.sleep(0.2)
        before_fix = client.download()[0]
        vehicle_home = None
        while vehicle_home is None and time.monotonic() - started < 60:
            vehicle_home = client.vehicle_home(timeout_s=1.0)
        if vehicle_home is None:
            raise SystemExit("SITL got no GPS fix within 60 s")
        after_fix = client.download()[0]
        cases = probe(client, home)
        link.close()
    record = {
        "firmware": "ArduCopter 4.7.0 SITL (../shared/sitl/arducopter)",
        "recorded_with": "bench/upload_sitl_probe.py",
        "sitl_home": [sitl.home.lat, sitl.home.lon, sitl.home.alt_amsl_m],
        "seq0_uploaded": as_doc(home),
        "seq0_before_fix": as_doc(before_fix),
        "seq0_after_fix": as_doc(after_fix),
        "home_position": [vehicle_home.lat, vehicle_home.lon, vehicle_home.alt_amsl_m],
        "cases": cases,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    refused = sum("result" in c for c in cases)
    print(f"{len(cases)} probes ({refused} refused) -> {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
