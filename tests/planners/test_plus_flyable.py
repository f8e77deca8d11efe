"""separate-jade-plus returns flyable paths (SPEC §3: success and the dense verification with
limits.clearance) on the benchmarks with the default limits, and each is re-checked here by the
brute-force sampler (tests/planners/brute_force.py), which shares no code with
gcs_planner.verification. Runs are given a budget they never reach, so they end by stalling and
are the same on every machine (docs/plus.md). bench/plus_quality.py runs 25 seeds of each."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from planners.brute_force import sample_path
from repo_paths import scenario_file

from gcs_planner import load_scenario, plan
from gcs_planner.scenario import Scenario

PLUS = "separate-jade-plus"
#: the paper's scenarios with the default limits (60 deg, default clearance), SPEC §8's flank-*,
#: the crowded ends, the walls made of many zones (cups of stacked balls, rings of cylinders)
#: and a DEM (a real valley whose steepest slope exceeds the slope limit)
SCENARIOS = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120", "flank-30", "flank-60",
             "flank-120", "crowded-start", "crowded-goal", "wall-cup-start", "wall-ring-goal",
             "wall-both-ends", "vias", "dem-valley"]
SEEDS = (1, 2)
#: what the 1e-3 samples may miss between them: a zone's distance changes by at most the half
#: step, the terrain's height above the ramp by at most the curvature's K step^2 / 8
SAMPLING = 1e-3


def with_default_limits(name: str, **planner: Any) -> Scenario:
    doc = load_scenario(scenario_file(name)).model_dump(mode="json")
    if name.startswith("paper-"):
        del doc["limits"]  # the paper's files set 75 deg and no clearance
    doc["planner"].update({"algorithm": PLUS, "time_budget_s": 60.0, **planner})
    return Scenario.from_dict(doc)


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_path_is_flyable_and_keeps_every_clearance_sampled_every_thousandth_unit(
        name: str) -> None:
    for seed in SEEDS:
        scenario = with_default_limits(name, seed=seed)
        result = plan(scenario)
        assert result.flyable, result.unflyable_reasons
        assert result.extra["plus"]["stopped_by"] != "budget"
        sampled = sample_path(scenario, np.array(result.path), np.array(result.fixed_points),
                              step=SAMPLING)
        clearance = scenario.limits.clearance
        assert sampled.zone_clearance >= clearance.zones - SAMPLING
        assert sampled.terrain_margin >= -SAMPLING


@pytest.mark.parametrize(("name", "headline"), [
    ("enclosed-goal", "the goal is enclosed by kill zones"),
    ("start-in-zone", "the start is inside kill zone missiles[4]"),
])
def test_with_no_flyable_path_possible_it_returns_its_first_seed_and_says_why(
        name: str, headline: str) -> None:
    result = plan(load_scenario(scenario_file(name)).with_planner(algorithm=PLUS))
    assert result.extra["plus"]["stopped_by"] == "obstructed"
    assert result.extra["plus"]["generations_run"] == 0
    assert result.flyable is False
    assert result.unflyable_reasons is not None
    assert result.unflyable_reasons[0].startswith(headline)
    assert len(result.path) >= 3  # a path to look at all the same
