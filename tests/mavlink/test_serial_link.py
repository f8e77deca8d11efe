"""Serial endpoints (a telemetry radio on /dev/ttyUSB0:57600) through pseudo-terminals: two
os.openpty() pairs whose master ends a thread joins back to back, so the uploader and the mock
autopilot each open a real tty device with pymavlink (pyserial) as they would a radio."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from mavlink_helpers import make_result, straight_path
from null_modem import NullModem

from gcs_planner.errors import LinkError
from gcs_planner.mavlink import MockAutopilot, download_mission, parse_endpoint, upload_mission
from gcs_planner.mavlink.link import DEFAULT_BAUD
from gcs_planner.mission import build_mission

pytestmark = pytest.mark.network


@pytest.fixture
def cable() -> Iterator[NullModem]:
    with NullModem() as modem:
        yield modem


def test_serial_endpoints_parse_in_either_spelling_with_a_default_baud_rate() -> None:
    for text in ("/dev/ttyUSB0:57600", "/dev/ttyUSB0,57600"):
        endpoint = parse_endpoint(text)
        assert (endpoint.scheme, endpoint.device, endpoint.baud) == ("serial", "/dev/ttyUSB0",
                                                                     57600)
        assert endpoint.is_serial and endpoint.key == "/dev/ttyUSB0"
    assert parse_endpoint("/dev/serial/by-id/usb-3DR_Radio-if00").baud == DEFAULT_BAUD
    assert parse_endpoint("COM3:115200").device == "COM3"
    with pytest.raises(LinkError, match="baud rate 9 is out of range"):
        parse_endpoint("/dev/ttyUSB0:9")


def test_a_missing_serial_device_is_a_link_error_naming_it() -> None:
    with pytest.raises(LinkError, match="cannot open /dev/ttyNOSUCH0:57600"):
        upload_mission("/dev/ttyNOSUCH0:57600", build_mission(make_result()))


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_an_upload_over_a_serial_link_is_accepted_and_verified(cable: NullModem,
                                                               flavour: str) -> None:
    mission = build_mission(make_result(straight_path(10), autopilot=flavour))
    with MockAutopilot(f"{cable.a}:57600", flavour=flavour,  # type: ignore[arg-type]
                       home=mission.home) as mock:
        outcome = upload_mission(f"{cable.b}:57600", mission, verify=True)
        back = download_mission(f"{cable.b},57600")
        assert mock.received["MISSION_COUNT"] >= 1
    assert outcome.verified and outcome.item_count == len(mission.items) == len(back)
