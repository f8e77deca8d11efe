"""The link and the clock the transfer state machines are given (injected, so that their unit tests
need neither sockets nor sleeps), and the real ones over a pymavlink connection."""

from __future__ import annotations

import contextlib
import re
import time
from dataclasses import dataclass
from typing import Any, Protocol

from gcs_planner.errors import LinkError
from gcs_planner.mavlink.wire import Message  # sets MAVLINK20 before mavutil is imported

from pymavlink import mavutil  # isort: skip

#: SPEC §5 network endpoints, plus ``tcpin:`` (a TCP server) for the mock autopilot.
SCHEMES = ("udpout", "udpin", "udp", "tcp", "tcpin")
_NETWORK = re.compile(r"^(?P<scheme>[a-z]+):(?P<host>[A-Za-z0-9._-]+):(?P<port>\d{1,5})$")
#: A serial device (a telemetry radio): ``/dev/ttyUSB0:57600``, ``/dev/ttyUSB0,57600`` (pymavlink's
#: own spelling), ``COM3:57600``; without a baud rate, :data:`DEFAULT_BAUD`.
_SERIAL = re.compile(
    r"^(?P<device>/dev/[A-Za-z0-9._/+-]+|COM[0-9]{1,3})(?:[:,](?P<baud>\d{1,8}))?$")
#: SiK telemetry radios' factory rate.
DEFAULT_BAUD = 57600
#: The form every error message shows.
ENDPOINT_FORMS = ("udpout:HOST:PORT, udpin:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, "
                  "tcpin:HOST:PORT or a serial device /dev/NAME:BAUD")


@dataclass(frozen=True)
class Endpoint:
    """A parsed endpoint: a network one (``scheme``, ``host``, ``port``) or a serial device
    (``scheme`` "serial", ``device``, ``baud``). ``text`` is the string as given."""

    text: str
    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def is_serial(self) -> bool:
        return self.scheme == "serial"

    @property
    def key(self) -> str:
        """What two endpoints share when they reach the same peer: the device, or host:port."""
        return self.device if self.is_serial else f"{self.host.lower()}:{self.port}"

    def __str__(self) -> str:
        return self.text


def parse_endpoint(endpoint: str) -> Endpoint:
    """``"udpout:127.0.0.1:14550"`` or ``"/dev/ttyUSB0:57600"`` -> :class:`Endpoint`; LinkError
    naming the accepted forms if malformed. The only endpoint grammar of the project: what
    pymavlink can open (IPv4 addresses and host names; it has no IPv6)."""
    text = endpoint.strip() if isinstance(endpoint, str) else ""
    serial = _SERIAL.match(text)
    if serial is not None:
        baud = int(serial["baud"]) if serial["baud"] else DEFAULT_BAUD
        if not 50 <= baud <= 10_000_000:
            raise LinkError(f"endpoint {endpoint!r}: baud rate {baud} is out of range")
        return Endpoint(text, "serial", device=serial["device"], baud=baud)
    match = _NETWORK.match(text)
    if match is None or match["scheme"] not in SCHEMES:
        raise LinkError(f"endpoint {endpoint!r} is not one of {ENDPOINT_FORMS} "
                        "(e.g. udpout:127.0.0.1:14550)")
    port = int(match["port"])
    if not 0 <= port <= 65535:
        raise LinkError(f"endpoint {endpoint!r}: port {port} is out of range")
    return Endpoint(text, match["scheme"], host=match["host"], port=port)


#: MAV_COMP_ID_MISSIONPLANNER: a ground station's component id PX4 accepts as mission partner.
GCS_SYSTEM, GCS_COMPONENT = 255, 190


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic scale."""
        ...


class MonotonicClock:
    def now(self) -> float:
        return time.monotonic()


class Link(Protocol):
    """A MAVLink message pipe. ``recv`` waits at most ``timeout`` seconds (may return earlier
    with None)."""

    def send(self, msg: Message) -> None: ...

    def recv(self, timeout: float) -> Message | None: ...

    def close(self) -> None: ...


class PymavlinkLink:
    """A pymavlink connection (MAVLink 2) behind the :class:`Link` protocol."""

    def __init__(self, endpoint: str, *, source_system: int = GCS_SYSTEM,
                 source_component: int = GCS_COMPONENT) -> None:
        parsed = parse_endpoint(endpoint)
        self.endpoint = endpoint
        try:
            if parsed.is_serial:  # mavlink_connection would read DEVICE:BAUD as host:port
                self.conn: Any = mavutil.mavserial(
                    parsed.device, baud=parsed.baud, source_system=source_system,
                    source_component=source_component, autoreconnect=False)
            else:
                self.conn = mavutil.mavlink_connection(
                    parsed.text, source_system=source_system,
                    source_component=source_component, retries=0, autoreconnect=False)
        except (OSError, ValueError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise LinkError(f"cannot open {endpoint}: {reason}") from None

    @property
    def local_port(self) -> int:
        """The bound port (useful after binding port 0)."""
        sock = getattr(self.conn, "listen", None) or self.conn.port
        port: int = sock.getsockname()[1]
        return port

    def send(self, msg: Message) -> None:
        try:
            self.conn.mav.send(msg)
        except OSError as exc:
            raise LinkError(f"cannot send on {self.endpoint}: {exc.strerror or exc}") from None

    def recv(self, timeout: float) -> Message | None:
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            try:
                msg = self.conn.recv_msg()
            except OSError as exc:
                if isinstance(exc, ConnectionRefusedError):
                    msg = None  # ICMP port unreachable on UDP: the peer is not there (yet)
                else:
                    raise LinkError(f"cannot receive on {self.endpoint}: {exc}") from None
            if msg is not None and msg.get_type() != "BAD_DATA":
                return msg
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            if msg is None:
                self.conn.select(min(remaining, 0.05))

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()
