"""Fixtures of the tests beyond one machine: a PostgreSQL database of their own on the session's
server, service instances sharing it, and the service tests' helpers (tests/api is put on
sys.path, as tests/mavlink does, and this directory for scale_fakes)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, os.path.dirname(__file__))  # for scale_fakes
sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "api"))  # api_helpers

import pytest
from api_helpers import ServiceProcess

HERE = os.path.dirname(__file__)


@pytest.fixture
def database(postgres_server: Any) -> str:
    """The URL of a new, empty database on the session's PostgreSQL server."""
    return str(postgres_server.new_database("scale"))


@pytest.fixture
def instances(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
              ) -> Iterator[Callable[..., ServiceProcess]]:
    """``instances(store_url, **settings)``: a service instance (``python -m api``) on a free
    loopback port, not started yet; every one is stopped (and its process group killed) at
    the end. Its workers can import scale_fakes."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([HERE, os.environ.get("PYTHONPATH", "")]))
    made: list[ServiceProcess] = []

    def make(store: str, **settings: Any) -> ServiceProcess:
        service = ServiceProcess(store, log=tmp_path / f"instance-{len(made)}.log", **settings)
        made.append(service)
        return service

    yield make
    for service in made:
        service.stop()
        if service.process is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(service.process.pid, signal.SIGKILL)
