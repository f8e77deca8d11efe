"""Fixtures of the service tests; the helpers live in api_helpers.py (importable: this directory
is put on sys.path, as tests/mavlink does)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, os.path.dirname(__file__))  # for api_helpers and api_fakes

import pytest
from api_helpers import ServiceProcess


@pytest.fixture(scope="session", params=["sqlite", "postgresql"])
def store_kind(request: pytest.FixtureRequest) -> str:
    """Every test of the service that keeps jobs runs on both stores."""
    return str(request.param)


@pytest.fixture(scope="session")
def new_store_url(store_kind: str, request: pytest.FixtureRequest,
                  tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], str]:
    """``new_store_url(name)``: the URL of a new, empty store of the session's kind (a SQLite
    file, or a database of its own on the session's PostgreSQL server)."""
    if store_kind == "postgresql":
        server = request.getfixturevalue("postgres_server")
        return lambda name: str(server.new_database(name))
    return lambda name: f"sqlite:///{tmp_path_factory.mktemp(name) / 'jobs.sqlite3'}"


@pytest.fixture
def job_store(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    """A new, empty store of the session's kind."""
    from api.store import open_store

    store = open_store(new_store_url("store"))
    yield store
    store.close()


@pytest.fixture
def service_factory(tmp_path: Path, new_store_url: Callable[[str], str]) -> Iterator[Any]:
    started: list[ServiceProcess] = []

    def make(store: Path | str | None = None, *, args: tuple[str, ...] = (),
             **settings: Any) -> ServiceProcess:
        service = ServiceProcess(store or new_store_url("service"),
                                 log=tmp_path / f"service-{len(started)}.log", args=args,
                                 **settings)
        started.append(service)
        return service

    yield make
    for service in started:
        service.stop()
        if service.process is not None:  # leave no worker behind, whatever happened
            with contextlib.suppress(ProcessLookupError):
                os.killpg(service.process.pid, signal.SIGKILL)
