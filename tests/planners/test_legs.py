"""Planning leg by leg: split at fixed points, join, evaluate globally."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner import load_scenario, plan
from gcs_planner.evaluation import G1, Problem, evaluate_paths
from gcs_planner.fixed_points import plan_route
from gcs_planner.planners import get_algorithm
from gcs_planner.planners.legs import JoinedLegs
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario, resolve_point


def via_scenario(**planner: Any) -> Scenario:
    doc: dict[str, Any] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "shekel"},
        "start": [0.5, 0.5], "goal": [9.6, 9.6],
        "missiles": [{"at": [3.0, 5.0], "radius": 0.25}],
        "vias": [[5.0, 2.5], [6.0, 6.0, 0.6]],
        "planner": {"algorithm": "separate-jade", "waypoints": 12, "generations": 20, **planner},
    }
    return Scenario.from_dict(doc)


def legs_of(scenario: Scenario, generations: int) -> tuple[JoinedLegs, Problem]:
    problem = Problem.from_scenario(scenario)
    route = plan_route(scenario, problem)
    algorithm = get_algorithm(scenario.planner.algorithm)
    rng = np.random.default_rng(5)
    legs = [algorithm.factory(leg, scenario.with_planner(waypoints=n, generations=generations),
                              rng)
            for leg, n in zip(route.leg_problems(), route.legs, strict=True)]
    return JoinedLegs(route.problem, legs, backwards=route.backwards), route.problem


def test_the_joined_path_keeps_start_vias_and_goal_exactly_in_order() -> None:
    scenario = via_scenario()
    result = plan(scenario)
    path = np.array(result.path)
    terrain_z = resolve_point([5.0, 2.5], Problem.from_scenario(scenario).terrain)[2]
    expected = [[0.5, 0.5], [5.0, 2.5, terrain_z], [6.0, 6.0, 0.6], [9.6, 9.6]]
    assert result.fixed_points == expected[1:3]
    route = plan_route(scenario, Problem.from_scenario(scenario))
    assert route.legs == (5, 4, 5)  # 8 intermediate waypoints, shares 2.88, 2.13, 2.98
    a, b = route.fixed_indices()
    assert path[a].tolist() == expected[1] and path[b].tolist() == expected[2]
    assert path[0, :2].tolist() == expected[0] and path[-1, :2].tolist() == expected[3]
    assert len(path) == result.parameters["waypoints"] == 12


def test_the_joined_metrics_are_the_global_functions_of_the_joined_paths() -> None:
    joined, problem = legs_of(via_scenario(), generations=8)
    pops = [joined.initialize()] + [joined.step() for _ in range(8)]
    for pop in pops:
        np.testing.assert_allclose(pop.metrics, evaluate_paths(problem, pop.paths),
                                   rtol=1e-12, atol=1e-12)


def test_legs_planned_backwards_from_a_crowded_goal_join_in_path_order() -> None:
    scenario = load_scenario(SCENARIOS / "crowded-goal.json")
    joined, problem = legs_of(scenario, generations=3)
    assert joined.backwards == [True, True]
    pop = joined.initialize()
    pop = joined.step()
    np.testing.assert_array_equal(pop.paths[:, 0], np.broadcast_to(problem.start, (10, 3)))
    np.testing.assert_array_equal(pop.paths[:, -1], np.broadcast_to(problem.goal, (10, 3)))
    np.testing.assert_allclose(pop.metrics, evaluate_paths(problem, pop.paths), rtol=1e-12)


def test_the_turn_at_a_fixed_point_counts_against_the_limit() -> None:
    scenario = via_scenario()
    problem = plan_route(scenario, Problem.from_scenario(scenario)).problem
    # start -> via 0 -> via 1 -> goal with nothing in between: a 50 deg and a 29 deg turn
    v0 = resolve_point([5.0, 2.5], problem.terrain)
    straight = np.array([[problem.start, [2.75, 1.5, 0.4], v0, [5.5, 4.25, 0.5],
                          [6.0, 6.0, 0.6], problem.goal]])
    sharp = straight.copy()
    sharp[0, 3] = [4.0, 3.5, 0.5]  # leaves via 0 backwards (a 111 deg turn), then 84 deg
    terrain_exempt = (2, 4)
    whole = replace(problem, terrain_exempt=terrain_exempt)
    assert evaluate_paths(whole, straight)[0, G1] == 0
    assert evaluate_paths(whole, sharp)[0, G1] == 2  # at via 0 and at the waypoint after it


def test_a_crowded_start_is_planned_through_an_automatic_if() -> None:
    result = plan(load_scenario(SCENARIOS / "crowded-start.json").with_planner(seed=3))
    assert result.success
    assert len(result.fixed_points) == 1
    assert result.fixed_points[0] in result.path
    assert result.metrics["turn_violations"] == 0


def test_a_start_walled_in_by_stacked_balls_is_planned_through_an_automatic_if() -> None:
    # no ball spans a column of the wall: only their union blocks it (SPEC §2.13)
    scenario = load_scenario(SCENARIOS / "wall-cup-start.json")
    result = plan(scenario.with_planner(algorithm="separate-jade", seed=0))
    assert result.success and result.metrics["kill"] == 0
    (fixed,) = result.fixed_points
    assert fixed in result.path
    data = scenario.model_dump(mode="json")
    data["planner"].update(algorithm="separate-jade", seed=0, auto_fixed_points=False)
    assert not plan(Scenario.from_dict(data)).success


def test_without_automatic_ifs_a_crowded_start_cannot_avoid_the_wall() -> None:
    scenario = load_scenario(SCENARIOS / "crowded-start.json")
    data = scenario.model_dump(mode="json")
    data["planner"].update(auto_fixed_points=False, seed=3)
    result = plan(Scenario.from_dict(data))
    assert result.fixed_points == []
    assert not result.success and result.metrics["kill"] > 0


def test_a_paper_scenario_plans_exactly_as_without_automatic_ifs() -> None:
    scenario = load_scenario(SCENARIOS / "paper-15.json").with_planner(generations=30, seed=4)
    data = scenario.model_dump(mode="json")
    data["planner"]["auto_fixed_points"] = False
    on, off = plan(scenario), plan(Scenario.from_dict(data))
    assert on.fixed_points == off.fixed_points == []
    assert on.path == off.path
    assert on.metrics == off.metrics


def test_progress_and_early_stop_work_through_the_legs() -> None:
    seen: list[int] = []
    result = plan(via_scenario(generations=10), progress=lambda p: seen.append(p.generation),
                  should_stop=lambda: len(seen) >= 4)
    assert seen == [1, 2, 3, 4]
    assert result.stopped_early and len(result.history) == 4
    assert len(result.path) == 12


def test_a_result_with_fixed_points_round_trips_through_json() -> None:
    result = plan(via_scenario(generations=5))
    again = PlanResult.from_dict(result.to_dict())
    assert again.fixed_points == result.fixed_points
    assert again.path == result.path


@pytest.mark.parametrize("name", ["de-rand-1-bin", "jade-whole"])
def test_other_registered_planners_plan_leg_by_leg_too(name: str) -> None:
    result = plan(via_scenario(algorithm=name, generations=10))
    path = np.array(result.path)
    assert result.algorithm == name
    assert path.shape == (12, 3)
    for fixed in result.fixed_points:
        assert fixed in result.path
    problem = plan_route(via_scenario(algorithm=name),
                         Problem.from_scenario(via_scenario(algorithm=name))).problem
    np.testing.assert_allclose(list(result.metrics.values()),
                               evaluate_paths(problem, path[None])[0], rtol=1e-12)
