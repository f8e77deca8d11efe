"""The paper's scenario files as SPEC §8 fixes them."""

import json

import pytest
from repo_paths import SCENARIOS

from gcs_planner.paper_scenarios import PAPER_WAYPOINTS, paper_scenario
from gcs_planner.scenario import Scenario


@pytest.mark.parametrize("missiles", sorted(PAPER_WAYPOINTS))
def test_the_paper_files_turn_up_to_75_degrees_and_keep_no_clearance(missiles: int) -> None:
    doc = json.loads((SCENARIOS / f"paper-{missiles}.json").read_text(encoding="utf-8"))
    assert doc["limits"] == {"max_turn_deg": 75, "clearance": {"terrain": 0, "zones": 0}}
    assert doc["planner"]["algorithm"] == "separate-jade"
    s = Scenario.from_dict(doc)
    assert (s.limits.clearance.terrain, s.limits.clearance.zones) == (0.0, 0.0)


@pytest.mark.parametrize("missiles", [30, 60, 120])
def test_the_flank_files_take_the_default_limits_and_name_no_algorithm(missiles: int) -> None:
    doc = json.loads((SCENARIOS / f"flank-{missiles}.json").read_text(encoding="utf-8"))
    assert doc == paper_scenario(missiles, shape="cylinder")
    assert "limits" not in doc and "algorithm" not in doc["planner"]
    s = Scenario.from_dict(doc)
    assert s.limits.max_turn_deg == 60 and s.planner.algorithm == "separate-jade-plus"
    assert (s.limits.clearance.terrain, s.limits.clearance.zones) == (0.1, 0.05)
