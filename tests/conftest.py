"""Shared by every test. Paths to the repository's files come from :mod:`repo_paths` (also as
the ``repo_root`` fixture), never from the current directory: the suite runs the same from any
directory (``cd /tmp && python -m pytest /path/to/repo/tests``)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from postgres_server import MISSING, PostgresServer, find_pg_ctl
from repo_paths import REPO_ROOT


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--regenerate-fixtures", action="store_true",
        help="rewrite the regression fixtures of seeded runs (tests/planners/fixtures/) from "
        "this tree instead of comparing with them (make fixtures)")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root directory."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """One private PostgreSQL server for the session (tests/postgres_server.py); each store a
    test needs is a database of its own on it."""
    pg_ctl = find_pg_ctl()
    if pg_ctl is None:
        pytest.skip(MISSING)
    server = PostgresServer(pg_ctl).start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def dask_scheduler() -> Iterator[str]:
    """The address of a Dask cluster for the session: ``distributed.LocalCluster`` on loopback
    with two worker processes of one thread each (the planners run one run per core), no
    dashboard. Its workers import the service tests' fake planners (tests/api, tests/scale)."""
    from distributed import LocalCluster

    fakes = [str(REPO_ROOT / "tests" / "api"), str(REPO_ROOT / "tests" / "scale")]
    with pytest.MonkeyPatch.context() as env:  # read by the worker processes as they spawn
        env.setenv("PYTHONPATH", os.pathsep.join([*fakes, os.environ.get("PYTHONPATH", "")]))
        # no dashboard; the scheduler's HTTP server (/health, /metrics) on a free port: its
        # default, 8787, may be another cluster's on a shared machine (the warning then fails
        # the session)
        cluster: Any = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                    host="127.0.0.1", dashboard_address=None,
                                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    with cluster:
        yield str(cluster.scheduler_address)
