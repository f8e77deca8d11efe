"""The result document (SPEC §3) as the library's pydantic model: what to_dict writes is what
from_dict reads, with every non-finite number written as null."""

from __future__ import annotations

import math

import pytest

from gcs_planner.errors import ResultError
from gcs_planner.result import METRIC_KEYS, Metrics, PlanResult, Progress, ResultDocument
from gcs_planner.scenario import Scenario

SCENARIO = Scenario.from_dict({"name": "doc", "bounds": {"x": [0, 10], "y": [0, 10]},
                               "terrain": {"kind": "flat"}, "start": [1, 1], "goal": [9, 9]})
METRICS = {"path_length_ratio": 1.02, "kill": 0.0, "radar": 3.5, "altitude": 0.2,
           "turn_violations": 0, "slope_violations": 0, "terrain_violations": 0,
           "map_violations": 0}


def result(**changes: object) -> PlanResult:
    values: dict[str, object] = dict(
        scenario=SCENARIO, algorithm="separate-jade", seed=3,
        parameters={"waypoints": 3, "dividing_points": 6, "population": 10, "generations": 2},
        success=True, feasible=True, path=[[1, 1, 0], [5, 5, 0.3], [9, 9, 0]], fixed_points=[],
        metrics=dict(METRICS), convergence={"constraints": 1, "primary": 1, "all": 2},
        history=[{"generation": 1, "path_length_ratio": 1.1, "kill": 0.0, "radar": 4.0,
                  "altitude": 0.3, "violations": 0}],
        elapsed_s=0.5,
    )
    values.update(changes)
    return PlanResult(**values)  # type: ignore[arg-type]


def test_the_metric_names_are_the_fields_of_the_metrics_model_in_column_order() -> None:
    assert METRIC_KEYS == ("path_length_ratio", "kill", "radar", "altitude", "turn_violations",
                           "slope_violations", "terrain_violations", "map_violations")
    assert tuple(Metrics.model_fields) == METRIC_KEYS


def test_a_result_survives_its_document_unchanged() -> None:
    verification = {"collision_free": True, "kill_zone_clearance": None,
                    "nearest_missile": None, "terrain_clearance": 0.3, "terrain_step": None,
                    "terrain_error_bound": 0.0, "terrain_samples": 2, "inside_bounds": True}
    original = result(verification=verification,
                      flyable=True, unflyable_reasons=[], extra={"plus": {"restarts": 1}})
    doc = original.to_dict()
    assert doc["version"] == 1 and doc["input"]["name"] == "doc"
    assert doc["flyable"] is True and doc["unflyable_reasons"] == []
    assert doc["plus"] == {"restarts": 1}
    again = PlanResult.from_dict(doc)
    assert again == original


def test_an_overflowing_metric_is_written_as_null_and_read_back_as_missing() -> None:
    doc = result(metrics=dict(METRICS, radar=math.inf, kill=math.nan)).to_dict()
    assert doc["metrics"]["radar"] is None and doc["metrics"]["kill"] is None
    assert ResultDocument.model_validate(doc).metrics.radar is None


def test_a_result_without_verification_or_flyability_leaves_them_out() -> None:
    doc = result().to_dict()
    assert "verification" not in doc and "flyable" not in doc
    assert "unflyable_reasons" not in doc


@pytest.mark.parametrize("change,message", [
    ({"path": [[1, 1, 0]]}, "path: List should have at least 2 items after validation, not 1"),
    ({"metrics": "fast"}, "metrics: Input should be a valid dictionary or instance of Metrics"),
    ({"input": {"bounds": {"x": [0, 1], "y": [0, 1]}, "start": [0.5, 0.5]}},
     "input.goal: Field required"),
    ({"algorithm": None}, "algorithm: Input should be a valid string"),
])
def test_a_malformed_document_is_refused_naming_the_field(change: dict[str, object],
                                                          message: str) -> None:
    doc = {**result().to_dict(), **change}
    with pytest.raises(ResultError) as error:
        PlanResult.from_dict(doc)
    assert str(error.value) == message


def test_a_progress_report_is_a_document_of_its_own() -> None:
    report = Progress(generation=2, generations=5, metrics=METRICS, success=False,
                      feasible=True, elapsed_s=0.25)
    assert report.metrics.radar == 3.5
    assert Progress.model_validate_json(report.model_dump_json()) == report
