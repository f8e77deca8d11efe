"""Shared by every test. Paths to the repository's files come from :mod:`repo_paths` (also as
the ``repo_root`` fixture), never from the current directory: the suite runs the same from any
directory (``cd /tmp && python -m pytest /path/to/repo/tests``)."""

from __future__ import annotations

from pathlib import Path

import pytest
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
