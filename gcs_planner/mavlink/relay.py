"""A loopback UDP relay that makes a link radio-like: it forwards datagrams between a ground
station and a vehicle, dropping a seeded fraction each way and delaying each by a fixed latency
plus jitter (independently per datagram, so jitter can reorder them, as netem does).

    relay = LossyRelay(vehicle=("127.0.0.1", 14550), loss=0.3, delay_s=0.1, jitter_s=0.02)
    with relay:
        upload_mission(relay.endpoint, mission)        # udpout:127.0.0.1:<relay port>

With ``vehicle=None`` the relay also listens for the vehicle (a SITL whose SERIAL0 is a UDP
client: ``--serial0 udpclient:127.0.0.1:<relay.vehicle_port>``) and answers whoever wrote last.
Every socket is bound to 127.0.0.1.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import random
import selectors
import socket
import time
from dataclasses import dataclass

from gcs_planner.mavlink.background import BackgroundLoop


@dataclass
class RelayStats:
    forwarded: int = 0
    dropped: int = 0


class LossyRelay(BackgroundLoop):
    """Forward UDP datagrams ground station <-> vehicle with loss, delay and jitter."""

    THREAD_NAME = "lossy-relay"

    def __init__(self, *, vehicle: tuple[str, int] | None = None, loss: float = 0.0,
                 loss_up: float | None = None, loss_down: float | None = None,
                 delay_s: float = 0.0, jitter_s: float = 0.0, seed: int | None = None,
                 gcs_port: int = 0, vehicle_port: int = 0) -> None:
        for name, value in (("loss", loss), ("loss_up", loss_up), ("loss_down", loss_down)):
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if delay_s < 0 or jitter_s < 0:
            raise ValueError("delay_s and jitter_s must be >= 0")
        super().__init__()
        self.loss_up = loss if loss_up is None else loss_up        # ground station -> vehicle
        self.loss_down = loss if loss_down is None else loss_down  # vehicle -> ground station
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.rng = random.Random(seed)
        self.up, self.down = RelayStats(), RelayStats()
        self._gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_sock.bind(("127.0.0.1", gcs_port))
        self._vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._vehicle_sock.bind(("127.0.0.1", vehicle_port))
        self._vehicle_addr = vehicle
        self._gcs_addr: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._order = itertools.count()

    @property
    def endpoint(self) -> str:
        """Where a ground station connects: ``udpout:127.0.0.1:<port>``."""
        return f"udpout:127.0.0.1:{self._gcs_sock.getsockname()[1]}"

    @property
    def vehicle_port(self) -> int:
        """The port a vehicle that is a UDP client sends to."""
        port: int = self._vehicle_sock.getsockname()[1]
        return port

    # start, stop and the with block: BackgroundLoop's
    def _close(self) -> None:
        self._gcs_sock.close()
        self._vehicle_sock.close()

    def _delay(self) -> float:
        jitter = self.rng.gauss(0.0, self.jitter_s) if self.jitter_s else 0.0
        return max(0.0, self.delay_s + jitter)

    def _push(self, data: bytes, out: socket.socket, to: tuple[str, int] | None, loss: float,
              stats: RelayStats) -> None:
        if to is None:
            return
        if loss and self.rng.random() < loss:
            stats.dropped += 1
            return
        stats.forwarded += 1
        heapq.heappush(self._queue, (time.monotonic() + self._delay(), next(self._order), out,
                                     data, to))

    def _run(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self._gcs_sock, selectors.EVENT_READ, "gcs")
        selector.register(self._vehicle_sock, selectors.EVENT_READ, "vehicle")
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                while self._queue and self._queue[0][0] <= now:
                    _due, _n, out, data, to = heapq.heappop(self._queue)
                    with contextlib.suppress(OSError):   # no peer (yet): nobody is told
                        out.sendto(data, to)
                wait = min(0.05, max(0.0, self._queue[0][0] - now)) if self._queue else 0.05
                for key, _ in selector.select(wait):
                    sock: socket.socket = key.fileobj  # type: ignore[assignment]
                    try:
                        data, source = sock.recvfrom(65536)
                    except OSError:
                        continue
                    if key.data == "gcs":
                        self._gcs_addr = source
                        self._push(data, self._vehicle_sock, self._vehicle_addr, self.loss_up,
                                   self.up)
                    else:
                        self._vehicle_addr = source
                        self._push(data, self._gcs_sock, self._gcs_addr, self.loss_down,
                                   self.down)
        finally:
            selector.close()
