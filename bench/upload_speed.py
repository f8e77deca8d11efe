"""Speed benchmark: a 100-item mission uploaded and verified over clean loopback, the whole
``upload_mission(..., verify=True)`` (heartbeat, home check, download of the mission held,
upload, read-back), to the mock autopilot of each flavour and to ArduCopter SITL (speedup 1,
when ../shared/sitl/arducopter is there). Pass: every verified upload under 0.5 s.

    python bench/upload_speed.py [--items 100] [--runs 10]

Baseline in the same run: the upload alone (no home check, no backup, no read-back).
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


def timed(runs: int, call: Callable[[], object]) -> list[float]:
    times = []
    for _ in range(runs):
        started = time.monotonic()
        call()
        times.append(time.monotonic() - started)
    return times


def upload_only(endpoint: str, mission: Mission) -> None:
    link = PymavlinkLink(endpoint)
    try:
        client = MissionClient(link, endpoint=endpoint)
        client.connect()
        client.upload(mission.items)
    finally:
        link.close()


def verified(endpoint: str, mission: Mission) -> None:
    outcome = upload_mission(endpoint, mission, verify=True)
    assert outcome.verified and outcome.result == "MAV_MISSION_ACCEPTED"


def bench(label: str, endpoint: str, mission: Mission, runs: int) -> float:
    base = timed(runs, lambda: upload_only(endpoint, mission))
    full = timed(runs, lambda: verified(endpoint, mission))
    print(f"{label}: {len(mission.items)} items; upload alone median "
          f"{statistics.median(base) * 1000:.0f} ms; verified upload median "
          f"{statistics.median(full) * 1000:.0f} ms, max {max(full) * 1000:.0f} ms "
          f"({statistics.median(full) / statistics.median(base):.1f}x the upload alone)")
    return max(full)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--runs", type=int, default=10)
    args = parser.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    worst = 0.0
    for flavour in ("px4", "ardupilot"):
        mission = mission_of(args.items, flavour)
        with MockAutopilot(flavour=flavour, home=mission.home) as mock:  # type: ignore[arg-type]
            worst = max(worst, bench(f"mock {flavour}", mock.endpoint, mission, args.runs))
    binary = find_binary(REPOSITORY)
    mission = mission_of(args.items)
    if binary is not None and mission.home is not None:
        with Sitl(binary, home=mission.home, speedup=1) as sitl:
            sitl.wait_ready(timeout_s=180)
            worst = max(worst, bench("SITL (speedup 1)", sitl.endpoint, mission, args.runs))
    verdict = "OK" if worst < 0.5 else "TOO SLOW"
    print(f"slowest verified upload: {worst * 1000:.0f} ms (< 500 ms: {verdict})")
    return 0 if worst < 0.5 else 1


if __name__ == "__main__":
    sys.exit(main())
