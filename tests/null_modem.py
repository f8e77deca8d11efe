"""A serial cable on one machine: two pseudo-terminals (os.openpty) whose master ends a thread
copies into each other, so that two programs each open a real tty device, as they would the two
ends of a telemetry radio link (the uploader on one, the mock autopilot on the other)."""

from __future__ import annotations

import os
import select
import threading
import tty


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
