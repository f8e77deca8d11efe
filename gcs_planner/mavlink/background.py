"""A loop on a daemon thread of its own, started and stopped as a peer is (the mock autopilot,
the lossy relay): ``start()`` / ``stop()``, or a ``with`` block."""

from __future__ import annotations

import threading
from types import TracebackType
from typing import Self


class BackgroundLoop:
    """Runs :meth:`_run` on a daemon thread named :attr:`THREAD_NAME` from ``start()`` until
    ``stop()``. A subclass writes ``_run`` (it returns once ``self._stop`` is set), may open what
    the loop needs in ``_open`` (before the thread starts) and closes it in ``_close`` (after the
    thread has ended, or if it never started)."""

    THREAD_NAME = "background-loop"
    #: Seconds ``stop()`` waits for the thread to end.
    JOIN_TIMEOUT_S = 5.0

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Self:
        """Start the loop (nothing if it runs already)."""
        if self._thread is None:
            self._open()
            self._thread = threading.Thread(target=self._run, name=self.THREAD_NAME, daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Ask the loop to end, wait for it, and close what it used."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.JOIN_TIMEOUT_S)
            self._thread = None
        self._close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def _open(self) -> None:
        """Before the thread starts."""

    def _close(self) -> None:
        """After the thread has ended."""

    def _run(self) -> None:
        raise NotImplementedError
