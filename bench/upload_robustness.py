"""Robustness benchmark: verified uploads of a 14-item mission through a radio-like link (a
loopback UDP relay dropping 30 % of the datagrams each way, delaying each by 100 ms one way with
20 ms jitter), with the uploader's DEFAULT settings, to the ArduPilot mock and to ArduCopter SITL.
Each upload is the whole ``upload_mission(..., verify=True)``: heartbeat, home check, download of
the mission the vehicle holds, upload, read-back.

    python bench/upload_robustness.py [--mock-uploads 50] [--sitl-uploads 20] [--loss 0.3]
                                      [--delay-s 0.1] [--jitter-s 0.02] [--speedup 1]
                                      [--cpu-load N]

Pass: every upload verified, median <= 10 s, none over 30 s. SITL runs at speedup 1 by default
(its own 1 s re-request and 8 s cancel timers in real time, as on a vehicle); without
../shared/sitl/arducopter its part is skipped. Also checks that an injected NACK is reported by
name and that a dead endpoint fails after the stall timeout.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import socket
import statistics
import sys
import time
from pathlib import Path

from gcs_planner.errors import TransferError, TransferRejected
from gcs_planner.mavlink import Faults, MockAutopilot, upload_mission
from gcs_planner.mavlink.relay import LossyRelay
from gcs_planner.mavlink.sitl import Sitl, find_binary
from gcs_planner.mission import Mission, build_mission_from_path
from gcs_planner.scenario import Scenario

REPOSITORY = Path(__file__).resolve().parents[1]


def mission_of(n_items: int, autopilot: str = "ardupilot") -> Mission:
    """A straight mission with exactly ``n_items`` items (home/takeoff, waypoints, RTL)."""
    extra = 3 if autopilot == "ardupilot" else 2   # home?, takeoff, rtl
    n_points = n_items - extra + 1
    path = [[0.5 + 9.0 * k / (n_points - 1), 0.5 + 9.0 * k / (n_points - 1), 0.3]
            for k in range(n_points)]
    scenario = Scenario.from_dict({"name": "bench", "bounds": {"x": [0, 10], "y": [0, 10]},
                                   "terrain": {"kind": "flat", "height": 0.1},
                                   "start": [0.5, 0.5], "goal": [9.5, 9.5],
                                   "mission": {"autopilot": autopilot}})
    mission = build_mission_from_path(scenario, path)
    assert len(mission.items) == n_items, len(mission.items)
    return mission


def uploads_through(relay: LossyRelay, mission: Mission, count: int, label: str
                    ) -> dict[str, float]:
    ok, times, restarts, resends = 0, [], 0, 0
    cpu_started = time.process_time()
    for k in range(count):
        started = time.monotonic()
        try:
            outcome = upload_mission(relay.endpoint, mission, verify=True)
            ok += outcome.verified and outcome.result == "MAV_MISSION_ACCEPTED"
            restarts += outcome.restarts
            resends += outcome.resends
        except TransferError as exc:
            print(f"  {label} upload {k + 1}: FAILED after {time.monotonic() - started:.1f} s: "
                  f"{exc}", file=sys.stderr)
        times.append(time.monotonic() - started)
        print(f"  {label} {k + 1}/{count}: {times[-1]:.2f} s", file=sys.stderr)
    return {"ok": ok, "n": count, "median": statistics.median(times), "max": max(times),
            "cpu": (time.process_time() - cpu_started) / count,
            "p90": sorted(times)[int(0.9 * (len(times) - 1))], "restarts": restarts,
            "resends": resends / count,
            "dropped": relay.up.dropped + relay.down.dropped,
            "forwarded": relay.up.forwarded + relay.down.forwarded}


def report(label: str, r: dict[str, float]) -> bool:
    good = r["ok"] == r["n"] and r["median"] <= 10.0 and r["max"] <= 30.0
    print(f"{label}: {r['ok']:.0f}/{r['n']:.0f} verified; median {r['median']:.2f} s, p90 "
          f"{r['p90']:.2f} s, max {r['max']:.2f} s; {r['restarts']:.0f} restarts, "
          f"{r['resends']:.1f} resends/upload; {r['dropped']:.0f} of "
          f"{r['dropped'] + r['forwarded']:.0f} datagrams dropped; CPU {r['cpu']:.2f} s/upload "
          f"(this process: uploader, relay{' and mock' if 'mock' in label else ''}) -> "
          f"{'PASS' if good else 'FAIL'}")
    return good


def to_mock(args: argparse.Namespace, mission: Mission) -> bool:
    with MockAutopilot(flavour="ardupilot", home=mission.home) as mock, \
            LossyRelay(vehicle=("127.0.0.1", mock.port), loss=args.loss, delay_s=args.delay_s,
                       jitter_s=args.jitter_s, seed=args.seed) as relay:
        return report("mock (ardupilot)", uploads_through(relay, mission, args.mock_uploads,
                                                          "mock"))


def to_sitl(args: argparse.Namespace, mission: Mission) -> bool | None:
    binary = find_binary(REPOSITORY)
    if binary is None:
        print("SITL: skipped (no ../shared/sitl/arducopter)")
        return None
    assert mission.home is not None
    with Sitl(binary, home=mission.home, speedup=args.speedup) as sitl:
        sitl.wait_ready(timeout_s=180)
        assert sitl.port is not None
        # SITL's SERIAL0 sends to its port: the relay takes it over and forwards
        with LossyRelay(vehicle_port=sitl.port, loss=args.loss, delay_s=args.delay_s,
                        jitter_s=args.jitter_s, seed=args.seed) as relay:
            return report(f"SITL (ArduCopter 4.7, speedup {args.speedup:g})",
                          uploads_through(relay, mission, args.sitl_uploads, "sitl"))


def nack_by_name() -> str:
    mission = mission_of(25)
    with MockAutopilot(flavour="ardupilot", home=mission.home,
                       faults=Faults(result="DENIED", result_seq=7)) as mock:
        try:
            upload_mission(mock.endpoint, mission)
        except TransferRejected as exc:
            return f"{exc.result}: {exc}"
    return "NOT REJECTED"


def dead_endpoint() -> tuple[float, str]:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    started = time.monotonic()
    try:
        upload_mission(f"udpout:127.0.0.1:{port}", mission_of(25, "px4"))
    except TransferError as exc:
        return time.monotonic() - started, str(exc)
    return time.monotonic() - started, "NO ERROR"


def busy_loop() -> None:
    while True:
        pass


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mock-uploads", type=int, default=50)
    parser.add_argument("--sitl-uploads", type=int, default=20)
    parser.add_argument("--items", type=int, default=14)
    parser.add_argument("--loss", type=float, default=0.3, help="each way")
    parser.add_argument("--delay-s", type=float, default=0.1, help="one way")
    parser.add_argument("--jitter-s", type=float, default=0.02, help="standard deviation")
    parser.add_argument("--speedup", type=float, default=1.0, help="SITL's")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cpu-load", type=int, default=0, metavar="N",
                        help="busy-looping processes to run meanwhile")
    args = parser.parse_args()
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    load = [multiprocessing.Process(target=busy_loop, daemon=True) for _ in range(args.cpu_load)]
    for process in load:
        process.start()
    try:
        mission = mission_of(args.items)
        print(f"{args.items} items through {args.loss:.0%} loss each way, "
              f"{args.delay_s * 1000:.0f} ms one way, {args.jitter_s * 1000:.0f} ms jitter; "
              "default uploader settings")
        results = [to_mock(args, mission) if args.mock_uploads else None,
                   to_sitl(args, mission) if args.sitl_uploads else None]
        print(f"injected NACK: {nack_by_name()}")
        elapsed, message = dead_endpoint()
        print(f"dead endpoint: failed after {elapsed:.2f} s: {message}")
        print(f"load after: {os.getloadavg()[0]:.2f} (1 min)")
    finally:
        for process in load:
            process.terminate()
            process.join()
    return 0 if all(r is not False for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
