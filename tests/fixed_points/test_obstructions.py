"""The free-space analysis that says why no flyable path can exist: enclosed ends, ends in zones
or below the terrain; and never a reason where a flyable path exists."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner.evaluation import Problem
from gcs_planner.fixed_points import obstructions, plan_route
from gcs_planner.geometry import segment_zone_distance
from gcs_planner.planners import plan
from gcs_planner.scenario import Scenario, load_scenario

SOLVABLE = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120", "flank-30", "flank-60",
            "flank-120", "crowded-start", "crowded-goal", "vias", "example", "wall-cup-start",
            "wall-ring-goal", "wall-both-ends"]


def scenario_of(missiles: list[dict[str, Any]], **extra: Any) -> Scenario:
    doc: dict[str, Any] = {"bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
                           "terrain": {"kind": "flat", "height": 0.1},
                           "start": [1.0, 1.0], "goal": [7.0, 7.0], "missiles": missiles}
    doc.update(extra)
    return Scenario.from_dict(doc)


def reasons(scenario: Scenario) -> list[str]:
    return obstructions(scenario, Problem.from_scenario(scenario))


def circle(centre: list[float], radius: float, n: int, skip: int = 0) -> list[list[float]]:
    """n points on a circle round ``centre``, the first ``skip`` of them left out (a gap at
    angle 0, towards +x)."""
    return [[centre[0] + radius * math.cos(2 * math.pi * k / n),
             centre[1] + radius * math.sin(2 * math.pi * k / n)] for k in range(skip, n)]


def cylinders(centres: list[list[float]], radius: float = 0.25) -> list[dict[str, Any]]:
    return [{"at": c, "radius": radius, "shape": "cylinder"} for c in centres]


def ball_stacks(centres: list[list[float]], heights: tuple[float, ...] = (0.3, 0.7, 1.1, 1.5),
                radius: float = 0.3) -> list[dict[str, Any]]:
    """A ball of ``radius`` at each height over each centre: every ball 0.7 tall with the zone
    clearance, the stack a wall from the ground past the ceiling."""
    return [{"at": [x, y, z], "radius": radius} for x, y in centres for z in heights]


# --- enclosed ends ----------------------------------------------------------------------------


def test_a_goal_in_a_closed_ring_of_overlapping_cylinders_is_enclosed_by_them() -> None:
    ring = cylinders(circle([7.0, 7.0], 1.0, 24))
    assert reasons(scenario_of(ring)) == [
        "the goal is enclosed by kill zones missiles[0] to missiles[23] (widened by "
        "limits.clearance.zones = 0.05): no flyable path reaches it"]


def test_a_start_walled_in_by_stacked_balls_none_of_which_spans_a_column_is_enclosed() -> None:
    wall = ball_stacks(circle([1.0, 1.0], 0.7, 16))
    (reason,) = reasons(scenario_of(wall))
    assert reason.startswith("the start is enclosed by kill zones missiles[")
    assert reason.endswith(": no flyable path leaves it")
    named = {int(k) for k in reason.split("missiles[")[1:] for k in [k.split("]")[0]]}
    assert named <= set(range(len(wall)))


def test_only_the_zones_of_the_enclosing_wall_are_named() -> None:
    ring = cylinders(circle([7.0, 7.0], 1.0, 24))
    elsewhere = cylinders([[3.0, 5.0], [5.0, 2.0]])
    inside = cylinders([[6.6, 7.0]], radius=0.1)  # within the ring, not part of its wall
    assert reasons(scenario_of(elsewhere + ring + inside)) == [
        "the goal is enclosed by kill zones missiles[2] to missiles[25] (widened by "
        "limits.clearance.zones = 0.05): no flyable path reaches it"]


def test_a_ring_with_a_gap_encloses_nothing() -> None:
    assert reasons(scenario_of(cylinders(circle([7.0, 7.0], 1.2, 26, skip=3)))) == []
    assert reasons(scenario_of(ball_stacks(circle([7.0, 7.0], 1.2, 26, skip=3)))) == []


def test_a_ring_of_balls_the_uav_can_fly_over_encloses_nothing() -> None:
    low = ball_stacks(circle([7.0, 7.0], 1.0, 24), heights=(0.3, 0.7, 1.0))
    assert reasons(scenario_of(low)) == []


def test_a_lid_of_balls_over_a_ring_of_balls_the_uav_could_fly_over_encloses_too() -> None:
    ring = ball_stacks(circle([1.0, 1.0], 0.6, 14), heights=(0.3, 0.7, 1.1))  # up to 1.45
    lid = [{"at": [1.0, 1.0, 1.5], "radius": 0.85}]
    sky = {"x": [0, 10], "y": [0, 10], "z": [0, 3.0]}
    assert reasons(scenario_of(ring, bounds=sky)) == []
    (reason,) = reasons(scenario_of(ring + lid, bounds=sky))
    assert reason.startswith("the start is enclosed by kill zones ")
    assert "missiles[42]" in reason  # the lid


def test_a_via_walled_in_is_named_as_the_via() -> None:
    ring = cylinders(circle([5.0, 5.0], 1.0, 24))
    assert reasons(scenario_of(ring, vias=[[5.0, 5.0, 0.6]])) == [
        "vias[0] is enclosed by kill zones missiles[0] to missiles[23] (widened by "
        "limits.clearance.zones = 0.05): no flyable path reaches it"]


def test_a_wall_from_edge_to_edge_encloses_the_end_on_its_smaller_side() -> None:
    wall = cylinders([[x, 6.0] for x in np.arange(0.0, 10.01, 0.4)])
    assert reasons(scenario_of(wall)) == [
        "the goal is enclosed by kill zones missiles[0] to missiles[25] (widened by "
        "limits.clearance.zones = 0.05) and the map's edge: no flyable path reaches it"]


def test_a_goal_walled_in_by_the_map_corner_names_the_edge() -> None:
    arc = cylinders([[10 - 1.2 * math.cos(a), 10 - 1.2 * math.sin(a)]
                     for a in np.linspace(0, math.pi / 2, 9)])
    assert reasons(scenario_of(arc, goal=[9.6, 9.6])) == [
        "the goal is enclosed by kill zones missiles[0] to missiles[8] (widened by "
        "limits.clearance.zones = 0.05) and the map's edge: no flyable path reaches it"]


def test_terrain_that_reaches_the_ceiling_walls_in_with_the_zones() -> None:
    heights = [[0.1] * 11 for _ in range(11)]
    for c in range(11):
        heights[6][c] = 2.0  # a ridge along y = 6 from edge to edge, above the ceiling
    ridge = {"kind": "grid", "origin": [0, 0], "spacing": [1, 1], "heights": heights}
    assert reasons(scenario_of([], terrain=ridge)) == [
        "the goal is enclosed by the terrain (plus limits.clearance.terrain = 0.1) and the "
        "map's edge: no flyable path reaches it"]


# --- the ends themselves ----------------------------------------------------------------------


def test_a_start_inside_a_kill_zone_is_said_so() -> None:
    zones = [*cylinders([[5.0, 5.0], [1.1, 1.0]]), {"at": [1.0, 1.3, 0.1], "radius": 0.5}]
    assert reasons(scenario_of(zones)) == ["the start is inside kill zones missiles[1] and "
                                           "missiles[2]"]


def test_an_end_nearer_a_zone_than_the_clearance_is_said_so() -> None:
    near = cylinders([[7.28, 7.0]])
    assert reasons(scenario_of(near)) == ["the goal is 0.03 from kill zone missiles[0], less "
                                          "than limits.clearance.zones = 0.05"]


def test_a_goal_below_the_terrain_is_said_so() -> None:
    assert reasons(scenario_of([], goal=[7.0, 7.0, 0.05])) == [
        "the goal lies below the terrain (z = 0.05, ground 0.1)"]


def test_a_start_above_the_ceiling_is_said_so() -> None:
    assert reasons(scenario_of([], start=[1.0, 1.0, 1.6])) == [
        "the start lies above the ceiling (z = 1.6 > bounds.z[1] = 1.5)"]


# --- no false alarm ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", SOLVABLE)
def test_no_reason_is_given_for_a_committed_scenario_that_can_be_flown(name: str) -> None:
    assert reasons(load_scenario(SCENARIOS / f"{name}.json")) == []


@pytest.mark.parametrize(("name", "expected"), [
    ("enclosed-goal", "the goal is enclosed by kill zones missiles["),
    ("start-in-zone", "the start is inside kill zone missiles[4]"),
])
def test_the_committed_unflyable_scenarios_get_their_reason(name: str, expected: str) -> None:
    (reason,) = reasons(load_scenario(SCENARIOS / f"{name}.json"))
    assert reason.startswith(expected)


def test_the_route_carries_the_reasons_and_places_no_if_for_an_enclosed_goal() -> None:
    scenario = load_scenario(SCENARIOS / "enclosed-goal.json")
    route = plan_route(scenario, Problem.from_scenario(scenario))
    assert len(route.obstructions) == 1 and route.fixed_points.shape == (0, 3)
    solvable = load_scenario(SCENARIOS / "wall-cup-start.json")
    assert plan_route(solvable, Problem.from_scenario(solvable)).obstructions == ()


def witnessed(rng: np.random.Generator, n_zones: int) -> tuple[Scenario, np.ndarray]:
    """A random scenario and a flyable path through it: the path first (a climb out of the start
    within the terrain clearance's ramp, a random cruise, a descent into the goal), then balls
    and cylinders of random sizes wherever they keep their clearance from it, so that the zones
    crowd round the one corridor the path proves open."""
    ground = 0.1
    start, goal = rng.uniform(0.5, 2.5, 2), rng.uniform(7.5, 9.5, 2)
    direction = (goal - start) / np.hypot(*(goal - start))
    inner = [start + 0.4 * direction, *rng.uniform(1.0, 9.0, (3, 2)), goal - 0.4 * direction]
    cruise = rng.uniform(ground + 0.3, 1.4, len(inner))
    cruise[[0, -1]] = ground + 0.25  # 0.25 over 0.4: within the ramp's 0.5 slope
    path = np.vstack([[*start, ground], np.column_stack([inner, cruise]), [*goal, ground]])
    zones: list[dict[str, Any]] = []
    while len(zones) < n_zones:
        cylinder = rng.random() < 0.5
        at = [*rng.uniform(0.0, 10.0, 2), rng.uniform(0.0, 1.5)]
        radius = float(rng.uniform(0.1, 0.6))
        weight = np.array([0.0 if cylinder else 1.0])
        gap = segment_zone_distance(path[:-1], path[1:], np.array([at]), weight).min()
        if gap > radius + 0.05 + 1e-3:
            zones.append({"at": at[:2] if cylinder else at, "radius": radius,
                          "shape": "cylinder" if cylinder else "ball"})
    scenario = scenario_of(zones, start=start.tolist(), goal=goal.tolist())
    return scenario, path


@pytest.mark.parametrize("seed", range(12))
def test_no_reason_is_given_where_a_flyable_path_is_known(seed: int) -> None:
    scenario, path = witnessed(np.random.default_rng(seed), n_zones=150)
    problem = Problem.from_scenario(scenario)
    np.testing.assert_allclose(path[[0, -1]], [problem.start, problem.goal])
    assert obstructions(scenario, problem) == []


@pytest.mark.parametrize("algorithm", ["separate-jade", "separate-jade-plus"])
def test_a_plan_that_cannot_be_flown_says_why_first(algorithm: str) -> None:
    scenario = load_scenario(SCENARIOS / "enclosed-goal.json").with_planner(
        algorithm=algorithm, generations=5)
    result = plan(scenario)
    assert result.flyable is False
    assert result.unflyable_reasons is not None
    assert result.unflyable_reasons[0].startswith("the goal is enclosed by kill zones missiles[")
    assert result.path[0][:2] == scenario.start[:2] and result.path[-1][:2] == scenario.goal[:2]
