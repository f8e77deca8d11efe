"""Where the SITL tests find ArduCopter: ``shared/sitl/arducopter`` beside the checkout (CI
clones the repository next to ``shared/``), or beside a git worktree one level further down, or
``$GCS_SITL_BINARY``; nothing (the tests skip) when there is none."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_planner.mavlink.sitl import BINARY_ENV, find_binary


def executable(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n")
    path.chmod(0o755)
    return path


@pytest.fixture(autouse=True)
def no_override(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(BINARY_ENV, raising=False)


def test_the_binary_beside_a_clone_is_found(tmp_path: Path) -> None:
    binary = executable(tmp_path / "shared" / "sitl" / "arducopter")
    (tmp_path / "repo").mkdir()
    assert find_binary(tmp_path / "repo") == binary


def test_the_binary_beside_the_worktrees_directory_is_found(tmp_path: Path) -> None:
    binary = executable(tmp_path / "shared" / "sitl" / "arducopter")
    (tmp_path / "wt" / "sitl").mkdir(parents=True)
    assert find_binary(tmp_path / "wt" / "sitl") == binary


def test_the_environment_overrides_the_search_and_a_missing_binary_is_none(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    executable(tmp_path / "shared" / "sitl" / "arducopter")
    (tmp_path / "repo").mkdir()
    other = executable(tmp_path / "elsewhere" / "arducopter")
    monkeypatch.setenv(BINARY_ENV, str(other))
    assert find_binary(tmp_path / "repo") == other
    monkeypatch.setenv(BINARY_ENV, str(tmp_path / "nosuch"))
    assert find_binary(tmp_path / "repo") is None


def test_a_file_that_is_not_executable_is_not_taken(tmp_path: Path) -> None:
    executable(tmp_path / "shared" / "sitl" / "arducopter").chmod(0o644)
    (tmp_path / "repo").mkdir()
    assert find_binary(tmp_path / "repo") is None
