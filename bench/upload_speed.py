"""Speed benchmark: a 100-item mission uploaded and verified over clean loopback, to the mock
autopilot of each flavour and to ArduCopter SITL (speedup 1, when ../shared/sitl/arducopter is
there), three ways:

* **verified, whole**: ``upload_mission(..., verify=True)`` on a new connection (waiting for the
  vehicle's heartbeat, home check, download of the mission held, upload, read-back);
* **verified, connected**: the same ``MissionClient.replace(..., verify=True)`` on a connection
  that has seen the vehicle's heartbeat (what the transfers themselves take);
* **upload alone**, connected (no home check, no backup, no read-back): the baseline.

    python bench/upload_speed.py [--items 100] [--runs 10]

Pass: every verified upload under 0.5 s, connected for all, whole for the mocks. The mocks answer
a ground station's heartbeat at once; SITL heartbeats at 1 Hz and, as a UDP client of ours, cannot
be spoken to before its first heartbeat, so its whole figure holds a wait of up to 1 s for it
(reported, not judged). CPU times are this process's (the uploader, and the mock when it is one).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from upload_robustness import mission_of

from gcs_planner.mavlink import MissionClient, MockAutopilot, PymavlinkLink, upload_mission
from gcs_planner.mavlink.sitl import Sitl, find_binary
from gcs_planner.mission import Mission

REPOSITORY = Path(__file__).resolve().parents[1]
LIMIT_S = 0.5


def timed(runs: int, call: Callable[[], object]) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds per run."""
    times, cpu = [], []
    for _ in range(runs):
        started, cpu_started = time.monotonic(), time.process_time()
        call()
        times.append(time.monotonic() - started)
        cpu.append(time.process_time() - cpu_started)
    return times, cpu


def verified_whole(endpoint: str, mission: Mission) -> None:
    outcome = upload_mission(endpoint, mission, verify=True)
    assert outcome.verified and outcome.result == "MAV_MISSION_ACCEPTED"


def verified_connected(client: MissionClient, mission: Mission) -> None:
    outcome = client.replace(mission, verify=True)
    assert outcome.verified and outcome.result == "MAV_MISSION_ACCEPTED"


def line(name: str, times: list[float], cpu: list[float]) -> str:
    return (f"{name} median {statistics.median(times) * 1000:.0f} ms, max "
            f"{max(times) * 1000:.0f} ms (CPU median {statistics.median(cpu) * 1000:.0f} ms)")


def bench(label: str, endpoint: str, mission: Mission, runs: int) -> tuple[float, float]:
    """The slowest verified upload, (whole, connected)."""
    link = PymavlinkLink(endpoint)
    try:
        client = MissionClient(link, endpoint=endpoint)
        client.connect()
        base = timed(runs, lambda: client.upload(mission.items))
        connected = timed(runs, lambda: verified_connected(client, mission))
    finally:
        link.close()
    whole = timed(runs, lambda: verified_whole(endpoint, mission))
    print(f"{label}, {len(mission.items)} items: {line('verified, whole', *whole)}; "
          f"{line('verified, connected', *connected)}; {line('upload alone', *base)}")
    return max(whole[0]), max(connected[0])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--runs", type=int, default=10)
    args = parser.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    worst_whole = worst_connected = 0.0
    for flavour in ("px4", "ardupilot"):
        mission = mission_of(args.items, flavour)
        with MockAutopilot(flavour=flavour, home=mission.home) as mock:  # type: ignore[arg-type]
            whole, connected = bench(f"mock {flavour}", mock.endpoint, mission, args.runs)
        worst_whole, worst_connected = max(worst_whole, whole), max(worst_connected, connected)
    binary = find_binary(REPOSITORY)
    mission = mission_of(args.items)
    if binary is not None and mission.home is not None:
        with Sitl(binary, home=mission.home, speedup=1) as sitl:
            sitl.wait_ready(timeout_s=180)
            _, connected = bench("SITL (speedup 1)", sitl.endpoint, mission, args.runs)
        worst_connected = max(worst_connected, connected)
    else:
        print("SITL: skipped (no ../shared/sitl/arducopter)")
    good = worst_whole < LIMIT_S and worst_connected < LIMIT_S
    print(f"slowest verified upload: whole (mocks) {worst_whole * 1000:.0f} ms, connected "
          f"{worst_connected * 1000:.0f} ms (< {LIMIT_S * 1000:.0f} ms: "
          f"{'OK' if good else 'TOO SLOW'}); load {os.getloadavg()[0]:.2f} (1 min)")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
