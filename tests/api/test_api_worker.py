"""A worker prepares its planner once it is up (api.worker.prepare_planner)."""

from __future__ import annotations

from typing import Any

import pytest

from api.worker import prepare_planner


def test_a_plan_function_with_prepare_is_prepared_once() -> None:
    calls: list[str] = []

    def plan(*args: Any, **kwargs: Any) -> None: ...

    plan.prepare = lambda: calls.append("prepared")  # type: ignore[attr-defined]
    prepare_planner(plan)
    assert calls == ["prepared"]


def test_a_plan_function_without_prepare_is_left_as_it_is() -> None:
    def plan(*args: Any, **kwargs: Any) -> None: ...

    prepare_planner(plan)  # nothing to call, nothing raised


def test_a_failing_prepare_is_logged_and_left_for_the_first_job(
        caplog: pytest.LogCaptureFixture) -> None:
    def plan(*args: Any, **kwargs: Any) -> None: ...

    def prepare() -> None:
        raise RuntimeError("no cache")

    plan.prepare = prepare  # type: ignore[attr-defined]
    with caplog.at_level("WARNING", logger="gcs_planner.service"):
        prepare_planner(plan)
    assert [r.getMessage() for r in caplog.records] == ["the planner's prepare() failed"]
