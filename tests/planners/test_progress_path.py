"""Progress reports carry the best path so far, so that a ground station can draw the path as the
run improves it (the operator's page does)."""

from __future__ import annotations

from typing import Any

import pytest

from gcs_planner import plan
from gcs_planner.result import Progress
from gcs_planner.scenario import Scenario


def scenario(algorithm: str, **extra: Any) -> Scenario:
    return Scenario.from_dict({
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "start": [0.5, 0.5, 0.2], "goal": [9.6, 9.6, 0.3],
        "missiles": [{"at": [5.0, 5.0], "radius": 0.5}],
        "planner": {"algorithm": algorithm, "waypoints": 7, "generations": 8, "seed": 3},
        **extra,
    })


@pytest.mark.parametrize("algorithm", ["separate-jade", "jade-whole", "ga-besada"])
def test_every_progress_report_carries_the_kept_path_from_start_to_goal(algorithm: str) -> None:
    seen: list[Progress] = []
    result = plan(scenario(algorithm), progress=seen.append)
    assert seen
    for report in seen:
        assert report.path is not None
        assert report.path[0] == [0.5, 0.5, 0.2]
        assert report.path[-1] == [9.6, 9.6, 0.3]
        assert all(len(point) == 3 for point in report.path)
    # the paper's planner has no polish step: the last report is the result's path
    if algorithm == "separate-jade":
        assert seen[-1].path == result.path


def test_the_path_of_a_route_with_a_via_passes_through_it_in_every_report() -> None:
    seen: list[Progress] = []
    plan(scenario("separate-jade", vias=[[5.0, 2.0, 0.6]]), progress=seen.append)
    assert seen
    for report in seen:
        assert report.path is not None and [5.0, 2.0, 0.6] in report.path


def test_a_progress_report_with_its_path_round_trips_through_json() -> None:
    seen: list[Progress] = []
    plan(scenario("separate-jade"), progress=seen.append)
    again = Progress.model_validate_json(seen[-1].model_dump_json())
    assert again == seen[-1]
    assert Progress.model_validate({k: v for k, v in seen[-1].model_dump().items()
                                    if k != "path"}).path is None
