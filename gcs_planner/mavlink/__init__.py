"""MAVLink mission transfer (SPEC §5) with pymavlink: upload, download and clear as explicit state
machines over an injected link and clock, and a loopback mock autopilot.

This layer knows missions (:mod:`gcs_planner.mission`), not plans or scenarios.
"""

from __future__ import annotations

from gcs_planner.mavlink.client import (
    MissionClient,
    UploadOutcome,
    VehicleInfo,
    clear_mission,
    compare_items,
    download_mission,
    upload_mission,
)
from gcs_planner.mavlink.link import (
    Clock,
    Endpoint,
    Link,
    MonotonicClock,
    PymavlinkLink,
    parse_endpoint,
)
from gcs_planner.mavlink.mock import Faults, MockAutopilot
from gcs_planner.mavlink.transfer import (
    ClearOperation,
    DownloadOperation,
    Driver,
    Target,
    TransferProgress,
    TransferSettings,
    UploadOperation,
)
from gcs_planner.mavlink.wire import RESULT_NAMES, result_code, result_name

__all__ = [
    "RESULT_NAMES",
    "ClearOperation",
    "Clock",
    "DownloadOperation",
    "Driver",
    "Endpoint",
    "Faults",
    "Link",
    "MissionClient",
    "MockAutopilot",
    "MonotonicClock",
    "PymavlinkLink",
    "Target",
    "TransferProgress",
    "TransferSettings",
    "UploadOperation",
    "UploadOutcome",
    "VehicleInfo",
    "clear_mission",
    "compare_items",
    "download_mission",
    "parse_endpoint",
    "result_code",
    "result_name",
    "upload_mission",
]
