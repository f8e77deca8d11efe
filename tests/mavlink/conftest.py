from __future__ import annotations

import os
import sys
from collections.abc import Iterator

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(__file__))  # for mavlink_helpers, sitl_helpers

import pytest
from mavlink_helpers import FakeClock
from repo_paths import REPO_ROOT

from gcs_planner.geo import GeoPoint
from gcs_planner.mavlink import MissionClient, PymavlinkLink
from gcs_planner.mavlink.sitl import BINARY_ENV, Sitl, find_binary
from gcs_planner.scenario import Geo

SITL_MISSING = (f"ArduCopter SITL not found: ../shared/sitl/arducopter beside the repository "
                f"(or ${BINARY_ENV})")


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture(scope="session")
def sitl_home() -> GeoPoint:
    """Where the simulated vehicle stands: the scenarios' default origin."""
    origin = Geo().origin
    return GeoPoint(origin.lat, origin.lon, origin.alt_amsl_m)


@pytest.fixture(scope="session")
def sitl(sitl_home: GeoPoint, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    """One ArduCopter SITL for the session: its own working directory and UDP port, ``-w``,
    speedup 10, standing at the scenarios' origin; ready (mission storage up, GPS fix, home
    set) before the first test; stopped by its PID at the end."""
    binary = find_binary(REPO_ROOT)
    if binary is None:
        pytest.skip(SITL_MISSING)
    vehicle = Sitl(binary, home=sitl_home, speedup=10,
                   workdir=tmp_path_factory.mktemp("sitl"))
    vehicle.start(timeout_s=60)
    try:
        vehicle.wait_ready(timeout_s=120)
        yield vehicle
    finally:
        vehicle.stop()


@pytest.fixture
def sitl_client(sitl: Sitl) -> Iterator[MissionClient]:
    """A ground station connected to the session's SITL (one at a time: they share its port)."""
    link = PymavlinkLink(sitl.endpoint)
    client = MissionClient(link, endpoint=sitl.endpoint)
    try:
        client.connect(timeout_s=30)
        yield client
    finally:
        link.close()
