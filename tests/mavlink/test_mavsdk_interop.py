"""Interoperability with an implementation we did not write: MAVSDK 4 (C++ via ctypes).

* our uploader -> MAVSDK's MissionRawServer (an autopilot-side mission server)
* MAVSDK's MissionRaw client downloads (and uploads) against our mock autopilot
"""

from __future__ import annotations

import math
import socket
import struct
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from mavlink_helpers import make_result, straight_path

from gcs_planner.mavlink import MockAutopilot, compare_items, upload_mission
from gcs_planner.mavlink.firmware import storage_model
from gcs_planner.mission import build_mission
from gcs_planner.mission.items import FIELDS, MissionItem
from gcs_planner.net import free_port

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.mission_raw_server import MissionRawServer  # noqa: E402

pytestmark = pytest.mark.network


@pytest.fixture(autouse=True, scope="module")
def quiet_mavsdk() -> Iterator[None]:
    mavsdk.log_subscribe(lambda level, message, file, line: True)
    yield
    mavsdk.log_unsubscribe()


def same(ours: MissionItem, theirs: Any) -> list[str]:
    """Field-by-field, exactly (float32 on the wire, NaN == NaN)."""
    out = []
    for key in FIELDS:
        a, b = getattr(ours, key), getattr(theirs, key)
        if isinstance(a, float):
            a = struct.unpack("<f", struct.pack("<f", a))[0]
            if not ((math.isnan(a) and math.isnan(b)) or a == b):
                out.append(f"{key}: {a!r} != {b!r}")
        elif a != b:
            out.append(f"{key}: {a!r} != {b!r}")
    return out


def test_mavsdk_mission_raw_server_receives_every_field_of_every_item_exactly() -> None:
    mission = build_mission(make_result(straight_path(12), autopilot="px4", speed_m_s=7.5,
                                        end="land"))
    port = free_port(socket.SOCK_DGRAM)
    received: dict[str, Any] = {}
    got = threading.Event()

    def on_mission(result: Any, plan: Any, _user: Any) -> None:
        received.update(result=result, items=list(plan.mission_items))
        got.set()

    with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as sdk:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
        server = MissionRawServer(sdk.server_component())
        server.subscribe_incoming_mission(on_mission)
        outcome = upload_mission(f"udpout:127.0.0.1:{port}", mission, verify=True,
                                 timeout_s=1.0)
        assert got.wait(5.0)
        server.destroy()
    assert outcome.result == "MAV_MISSION_ACCEPTED" and outcome.verified
    assert received["result"].name == "SUCCESS"
    theirs = received["items"]
    assert len(theirs) == len(mission.items)
    for ours, item in zip(mission.items, theirs, strict=True):
        assert same(ours, item) == [], ours


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mavsdk_mission_raw_downloads_a_mission_from_our_mock_and_uploads_to_it(
        flavour: str) -> None:
    mission = build_mission(make_result(straight_path(6), autopilot=flavour))
    assert mission.home is not None
    port = free_port(socket.SOCK_DGRAM)
    with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
        with MockAutopilot(f"udpout:127.0.0.1:{port}", flavour=flavour,  # type: ignore[arg-type]
                           heartbeat_interval_s=0.2, home=mission.home) as mock:
            mock.set_mission(list(mission.items))
            system = sdk.first_autopilot(5.0)
            assert system is not None
            raw = MissionRaw(system)
            downloaded = raw.download_mission()
            # and the other way: MAVSDK uploads, our mock stores exactly what it sent
            items = [RawItem(seq=k, frame=3, command=16, current=int(k == 0), autocontinue=1,
                             param1=0.0, param2=2.0, param3=0.0, param4=float("nan"),
                             x=-353632610 + 100 * k, y=1491652300, z=10.0 + k, mission_type=0)
                     for k in range(3)]
            raw.upload_mission(items)
            stored = mock.mission()
            raw.destroy()
    back = [as_item(raw_item) for raw_item in downloaded]
    assert compare_items(mission.items, back, flavour=flavour) == []
    assert len(stored) == 3
    model = storage_model(flavour)
    for ours, theirs in zip(stored, items, strict=True):
        assert same(ours, model.stored(as_item(theirs))) == []


def as_item(raw: Any) -> MissionItem:
    return MissionItem(**{key: getattr(raw, key) for key in FIELDS})
