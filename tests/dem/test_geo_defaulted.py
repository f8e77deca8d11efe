"""No silent origin: a scenario that gives no ``geo`` (or no ``geo.origin``) still plans in
units, but says so in every document, and its mission export warns."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcs_planner.cli import main
from gcs_planner.result import PlanResult, load_result
from gcs_planner.scenario import Scenario

BASE: dict[str, Any] = {"name": "units", "bounds": {"x": [0, 10], "y": [0, 10]},
                        "terrain": {"kind": "flat", "height": 0.1},
                        "start": [0.5, 0.5], "goal": [9.5, 9.5]}
ORIGIN = {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}


def _scenario(**changes: Any) -> Scenario:
    return Scenario.from_dict({**BASE, **changes})


def _result(scenario: Scenario) -> PlanResult:
    return PlanResult(scenario=scenario, algorithm="hand", seed=1, parameters={}, success=True,
                      feasible=True, path=[[0.5, 0.5, 0.1], [5, 5, 0.4], [9.5, 9.5, 0.1]],
                      fixed_points=[], metrics={}, convergence={}, history=[], elapsed_s=0.0)


@pytest.mark.parametrize(("geo", "defaulted"), [
    (None, True),
    ({"unit_m": 50.0}, True),
    ({"origin": ORIGIN}, False),
    ({"origin": ORIGIN, "unit_m": 50.0, "rotation_deg": 10.0}, False),
])
def test_a_scenario_knows_whether_its_origin_was_given(geo: dict[str, Any] | None,
                                                       defaulted: bool) -> None:
    scenario = _scenario() if geo is None else _scenario(geo=geo)
    assert scenario.geo_defaulted is defaulted


def test_a_defaulted_geo_is_left_out_of_the_document_so_reading_it_back_still_knows() -> None:
    scenario = _scenario()
    doc = scenario.model_dump(mode="json")
    assert "geo" not in doc and doc["mission"]["takeoff_alt_m"] == 20.0  # other defaults stay
    assert Scenario.from_dict(doc).geo_defaulted
    assert scenario.with_planner(seed=9).geo_defaulted
    assert json.loads(scenario.model_dump_json()).get("geo") is None
    partial = _scenario(geo={"unit_m": 50.0}).model_dump(mode="json")
    assert partial["geo"] == {"unit_m": 50.0, "vertical_unit_m": 100.0, "rotation_deg": 0.0}
    assert Scenario.from_dict(partial).geo_defaulted


def test_a_given_origin_is_written_out_whole() -> None:
    doc = _scenario(geo={"origin": ORIGIN}).model_dump(mode="json")
    assert doc["geo"] == {"origin": ORIGIN, "unit_m": 100.0, "vertical_unit_m": 100.0,
                          "rotation_deg": 0.0}
    assert not Scenario.from_dict(doc).geo_defaulted


def test_the_result_says_geo_defaulted_and_keeps_it_through_its_file(tmp_path: Path) -> None:
    for scenario, expected in ((_scenario(), True), (_scenario(geo={"origin": ORIGIN}), False)):
        doc = _result(scenario).to_dict()
        assert doc["geo_defaulted"] is expected
        path = tmp_path / "result.json"
        path.write_text(json.dumps(doc), encoding="utf-8")
        loaded = load_result(path)
        assert loaded.scenario.geo_defaulted is expected
        assert loaded.to_dict()["geo_defaulted"] is expected


def test_mission_export_of_a_defaulted_geo_warns_on_stderr(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    for scenario, warned in ((_scenario(), True), (_scenario(geo={"origin": ORIGIN}), False)):
        path = tmp_path / "result.json"
        path.write_text(_result(scenario).to_json(), encoding="utf-8")
        assert main(["mission", str(path), "--format", "qgc"]) == 0
        captured = capsys.readouterr()
        assert json.loads(captured.out)["fileType"] == "Plan"
        assert ("warning: the scenario gives no geo origin" in captured.err) is warned
