"""Serial endpoints (a telemetry radio on /dev/ttyUSB0:57600) through pseudo-terminals: two
os.openpty() pairs whose master ends a thread joins back to back, so the uploader and the mock
autopilot each open a real tty device with pymavlink (pyserial) as they would a radio."""

from __future__ import annotations

import os
import select
import threading
import tty
from collections.abc import Iterator

import pytest
from mavlink_helpers import make_result, straight_path

from gcs_planner.errors import LinkError
from gcs_planner.mavlink import MockAutopilot, download_mission, parse_endpoint, upload_mission
from gcs_planner.mavlink.link import DEFAULT_BAUD
from gcs_planner.mission import build_mission

pytestmark = pytest.mark.network


class NullModem:
    """Two pseudo-terminals, their masters copied into each other: ``a`` and ``b`` are the
    slave devices' paths, a serial cable between them."""

    def __init__(self) -> None:
        self._masters: list[int] = []
        self._slaves: list[int] = []
        self.paths: list[str] = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self._masters.append(master)
            self._slaves.append(slave)
            self.paths.append(os.ttyname(slave))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def a(self) -> str:
        return self.paths[0]

    @property
    def b(self) -> str:
        return self.paths[1]

    def _run(self) -> None:
        a, b = self._masters
        while not self._stop.is_set():
            ready, _, _ = select.select([a, b], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                os.write(b if fd == a else a, data)

    def __enter__(self) -> NullModem:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for fd in self._masters + self._slaves:
            os.close(fd)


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
