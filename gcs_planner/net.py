"""Loopback ports for peers that a process starts itself (SITL, mock autopilots, test servers)."""

from __future__ import annotations

import socket


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port of ``kind`` (``socket.SOCK_STREAM`` for TCP, ``socket.SOCK_DGRAM`` for UDP) that
    is free on 127.0.0.1 now: the system's choice for a socket bound to port 0, then closed."""
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])
