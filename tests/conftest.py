"""Shared by every test. Paths to the repository's files come from :mod:`repo_paths` (also as
the ``repo_root`` fixture), never from the current directory: the suite runs the same from any
directory (``cd /tmp && python -m pytest /path/to/repo/tests``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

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
