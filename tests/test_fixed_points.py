"""Fixed points: the crowdedness test, IF placement, the N_w allocation, bad vias."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import G1, G3, Problem, evaluate_paths, evaluate_waypoints
from gcs_planner.fixed_points import (
    Detour,
    FreeSpace,
    allocate_waypoints,
    is_crowded,
    piece_margin,
    plan_route,
    restriction_met,
    shortest_free_path,
    split_points,
    through_heading,
)
from gcs_planner.planners import plan
from gcs_planner.scenario import Scenario, load_scenario

START, GOAL = [2.5, 5.0], [8.5, 5.0]  # the start-goal direction is +x


def ring(centre: list[float], facing_deg: float, span_deg: float, *, radius: float = 1.0,
         spacing: float = 0.3) -> list[list[float]]:
    """Zone centres on an arc around ``centre``, +-span_deg about the direction facing_deg."""
    n = math.ceil(2 * math.radians(span_deg) * radius / spacing) + 1
    angles = np.radians(facing_deg + np.linspace(-span_deg, span_deg, n))
    return [[centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a)] for a in angles]


def flat(missiles: list[dict[str, Any]], **extra: Any) -> Scenario:
    doc: dict[str, Any] = {"bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
                           "terrain": {"kind": "flat", "height": 0.1},
                           "start": START, "goal": GOAL, "missiles": missiles,
                           "planner": {"algorithm": "separate-jade"}}
    doc.update(extra)
    return Scenario.from_dict(doc)


def walls(centres: list[list[float]], shape: str = "cylinder",
          radius: float = 0.25) -> list[dict[str, Any]]:
    return [{"at": c, "radius": radius, "shape": shape} for c in centres]


def space_of(scenario: Scenario) -> tuple[FreeSpace, Problem]:
    problem = Problem.from_scenario(scenario)
    return FreeSpace.of(scenario, problem), problem


# --- the crowdedness test ------------------------------------------------------------------


def test_a_start_walled_in_on_its_goal_side_by_zones_up_to_the_ceiling_is_crowded() -> None:
    space, p = space_of(flat(walls(ring(START, 0, 100))))
    assert is_crowded(space, p.start, p.goal)
    assert not is_crowded(space, p.goal, p.start)
    assert not restriction_met(space, p.start, p.goal)


def test_a_goal_walled_in_on_its_start_side_is_crowded_from_the_goal_end() -> None:
    space, p = space_of(flat(walls(ring(GOAL, 180, 100))))
    assert is_crowded(space, p.goal, p.start)
    assert not is_crowded(space, p.start, p.goal)
    assert not restriction_met(space, p.start, p.goal)


def test_a_wall_that_spans_less_than_90_degrees_each_side_leaves_a_way_out_forwards() -> None:
    space, p = space_of(flat(walls(ring(START, 0, 60))))
    assert not is_crowded(space, p.start, p.goal)
    assert restriction_met(space, p.start, p.goal)


def test_a_single_zone_on_the_direct_line_is_passed_forwards() -> None:
    space, p = space_of(flat(walls([[5.5, 5.0]], radius=0.8)))
    assert not is_crowded(space, p.start, p.goal)
    assert restriction_met(space, p.start, p.goal)


def test_a_wall_behind_the_start_does_not_crowd_it() -> None:
    space, p = space_of(flat(walls(ring(START, 180, 100))))
    assert not is_crowded(space, p.start, p.goal)
    assert restriction_met(space, p.start, p.goal)


def test_balls_the_uav_can_fly_over_block_nothing() -> None:
    space, p = space_of(flat(walls(ring(START, 0, 100), shape="ball")))
    assert space.open
    assert not is_crowded(space, p.start, p.goal)


def test_a_ball_that_reaches_the_ceiling_blocks_the_columns_it_spans() -> None:
    space, _ = space_of(flat(walls([[5.0, 5.0, 0.1]], shape="ball", radius=1.6)))
    # blocked where the chord reaches from the ground (0.1) to the ceiling (1.5)
    assert space.blocked_at(np.array([[5.0, 5.0], [5.5, 5.0]])).tolist() == [True, True]
    assert space.blocked_at(np.array([[6.4, 5.0], [5.0, 2.0]])).tolist() == [False, False]


def test_terrain_that_reaches_the_ceiling_blocks_like_a_wall() -> None:
    heights = [[0.1] * 11 for _ in range(11)]
    for r in range(2, 9):
        heights[r][4] = 2.0  # a ridge x = 4 from y = 2 to 8
    for c in range(2, 5):
        heights[2][c] = heights[8][c] = 2.0  # closed towards the start's sides
    scenario = flat([], terrain={"kind": "grid", "origin": [0, 0], "spacing": [1, 1],
                                 "heights": heights}, start=[3.0, 5.0], goal=[8.0, 5.0])
    space, p = space_of(scenario)
    assert is_crowded(space, p.start, p.goal)


def test_the_map_edge_does_not_count_as_crowding() -> None:
    scenario = load_scenario(SCENARIOS / "paper-30.json")
    space, p = space_of(scenario)
    assert space.open and restriction_met(space, p.start, p.goal)


# --- placement ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["crowded-start", "crowded-goal"])
def test_the_if_lies_in_free_space_and_both_legs_satisfy_the_restriction(name: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    problem = Problem.from_scenario(scenario)
    route = plan_route(scenario, problem)
    space = FreeSpace.of(scenario, problem)
    assert route.automatic == (False, True, False)
    (fixed,) = route.fixed_points
    centres = problem.threat_centre[:problem.n_missiles, :2]
    clearance = np.hypot(*(centres - fixed[:2]).T) - problem.threat_radius[:problem.n_missiles]
    assert clearance.min() > 0.1
    assert fixed[2] == pytest.approx(problem.terrain.height_at(fixed[0], fixed[1]) + 0.15)
    assert restriction_met(space, problem.start, fixed)
    assert restriction_met(space, fixed, problem.goal)
    assert not restriction_met(space, problem.start, problem.goal)
    assert route.backwards == ((False, False) if name == "crowded-start" else (True, True))


@pytest.mark.parametrize("name", ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120",
                                  "flank-30", "flank-60", "flank-120"])
def test_no_if_is_inserted_where_the_restriction_is_met(name: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    route = plan_route(scenario, Problem.from_scenario(scenario))
    assert route.legs == (scenario.planner.waypoints,)
    assert route.fixed_points.shape == (0, 3)


def test_no_if_is_inserted_when_automatic_fixed_points_are_off() -> None:
    scenario = load_scenario(SCENARIOS / "crowded-start.json")
    data = scenario.model_dump(mode="json")
    data["planner"]["auto_fixed_points"] = False
    off = Scenario.from_dict(data)
    assert plan_route(off, Problem.from_scenario(off)).legs == (15,)


def test_the_shortest_free_path_goes_out_behind_a_crowded_start() -> None:
    space, p = space_of(flat(walls(ring(START, 0, 100))))
    detour = shortest_free_path(space, p.start, p.goal)
    assert detour is not None
    assert detour.vertices[0].tolist() == START and detour.vertices[-1].tolist() == GOAL
    assert detour.vertices[:, 0].min() < START[0] - 0.5  # backwards along x'
    assert detour.length > 6.0


# --- sharing N_w ----------------------------------------------------------------------------


@pytest.mark.parametrize(("lengths", "n_waypoints", "expected"), [
    ([5.0], 20, [18]),
    ([1.0, 1.0], 20, [9, 8]),  # 17 to share: 8.5 each, the tie to the earlier leg
    ([3.0, 1.0], 20, [13, 4]),  # 12.75 and 4.25
    ([10.0, 0.1], 10, [6, 1]),  # 6.93 and 0.07: the short leg keeps one
    ([0.1, 10.0, 0.1], 12, [1, 6, 1]),
    ([1.0, 1.0, 1.0], 4, [1, 1, 1]),  # too few for one each: each gets one anyway
])
def test_waypoints_are_shared_by_length_and_every_leg_keeps_one(
        lengths: list[float], n_waypoints: int, expected: list[int]) -> None:
    assert allocate_waypoints(lengths, n_waypoints) == expected


def test_a_route_counts_its_fixed_points_once_in_the_waypoint_budget() -> None:
    scenario = flat([], vias=[[5.5, 6.0]])
    route = plan_route(scenario, Problem.from_scenario(scenario))
    assert route.n_waypoints == 20
    assert sum(route.legs) == 21
    assert route.fixed_indices() == (route.legs[0] - 1,)


# --- vias -----------------------------------------------------------------------------------


def test_a_via_inside_a_kill_zone_is_rejected_naming_it() -> None:
    scenario = flat(walls([[6.0, 6.0]], radius=0.5), vias=[[4.0, 4.0], [6.2, 6.1]])
    with pytest.raises(ScenarioError) as err:
        plan_route(scenario, Problem.from_scenario(scenario))
    assert err.value.field == "vias.1"


def test_a_via_inside_a_cylinder_above_its_top_is_still_rejected() -> None:
    scenario = flat(walls([[6.0, 6.0]], radius=0.5), vias=[[6.0, 6.3, 1.4]])
    with pytest.raises(ScenarioError) as err:
        plan_route(scenario, Problem.from_scenario(scenario))
    assert err.value.field == "vias.0"


def test_a_via_outside_the_map_is_rejected_naming_it() -> None:
    with pytest.raises(ScenarioError) as err:
        flat([], vias=[[4.0, 4.0], [5.0, 5.0], [10.5, 5.0]])
    assert err.value.field == "vias.2"


def test_a_via_on_top_of_the_point_before_it_is_rejected_naming_it() -> None:
    with pytest.raises(ScenarioError) as err:
        plan(flat([], vias=[[4.0, 4.0], [4.0, 4.0, 0.8]]).with_planner(generations=1))
    assert err.value.field == "vias.1"
    with pytest.raises(ScenarioError) as err:
        plan(flat([], vias=[GOAL]).with_planner(generations=1))
    assert err.value.field == "vias.0"


def test_a_via_outside_every_zone_is_accepted() -> None:
    scenario = flat(walls([[6.0, 6.0]], radius=0.5), vias=[[6.6, 6.0]])
    assert scenario.vias == [[6.6, 6.0]]


# --- what the legs are told -----------------------------------------------------------------


def test_a_via_is_flown_through_along_the_bisector_of_its_legs() -> None:
    h = through_heading(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                        np.array([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(h, [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    reverse = through_heading(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                              np.array([0.0, 0.0, 0.0]))
    assert np.isnan(reverse).all()


def test_fixed_points_are_exempt_from_the_terrain_check_like_the_goal() -> None:
    # the paper's model: no clearance (tests/test_evaluation.py has the ramp from fixed points)
    scenario = flat([], limits={"clearance": {"terrain": 0, "zones": 0}})
    problem = Problem.from_scenario(scenario)
    path = np.array([[[2.5, 5.0, 0.1], [4.0, 5.0, 0.5], [5.0, 5.0, 0.1], [6.5, 5.0, 0.5],
                      [8.5, 5.0, 0.1]]])  # point 2 on the ground
    assert evaluate_paths(problem, path)[0, G3] == 1
    exempt = Problem.from_scenario(scenario).leg(problem.start, problem.goal)
    assert evaluate_paths(replace(exempt, terrain_exempt=(2,)), path)[0, G3] == 0


def test_a_leg_counts_a_first_or_last_waypoint_off_its_fixed_points_heading_as_a_turn() -> None:
    problem = Problem.from_scenario(flat([]))
    east = np.array([1.0, 0.0, 0.0])
    leg = replace(problem, start_heading=east, goal_heading=east,
                  start_tolerance=math.radians(20), goal_tolerance=math.radians(40))
    start = problem.start  # (2.5, 5, 0.1); goal (8.5, 5, 0.1)
    # first waypoints 30 deg and 10 deg off east, both pointing at the goal within 60 deg
    first = np.array([[2.5 + math.cos(math.radians(30)), 5 + math.sin(math.radians(30)), 0.5],
                      [2.5 + math.cos(math.radians(10)), 5 + math.sin(math.radians(10)), 0.5]])
    out = evaluate_waypoints(leg, np.tile(start, (2, 1)), first, last=False, n_waypoints=5)
    assert out[:, G1].tolist() == [1.0, 0.0]
    # last waypoints 30 deg and 50 deg off east as the path arrives at the goal
    last = np.array([[8.5 - math.cos(math.radians(30)), 5 + math.sin(math.radians(30)), 0.5],
                     [8.5 - math.cos(math.radians(50)), 5 + math.sin(math.radians(50)), 0.5]])
    previous = np.array([[6.0, 5.5, 0.5], [6.5, 6.5, 0.5]])
    out = evaluate_waypoints(leg, previous, last, last=True, n_waypoints=5)
    assert out[:, G1].tolist() == [0.0, 1.0]
    plain = evaluate_waypoints(problem, previous, last, last=True, n_waypoints=5)
    assert plain[:, G1].tolist() == [0.0, 0.0]


# --- cutting the shortest path ----------------------------------------------------------------


def test_a_path_monotone_along_its_chord_is_not_cut() -> None:
    bump = Detour(np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]]), 0.1)
    assert split_points(bump) == []


def test_a_path_turning_back_by_135_degrees_is_cut_once_where_both_legs_turn_alike() -> None:
    # west, then north, then north-east: a single cut can leave both pieces within 75 deg
    hook = Detour(np.array([[0.0, 0.0], [-1.0, 0.0], [-1.0, 1.0], [3.0, 5.0]]), 0.1)
    (cut,) = split_points(hook)
    x, y = hook.at(cut)
    assert x == pytest.approx(-1.0) and 0.0 < y <= 1.0  # on the northward stretch
    first = np.array([[0.0, 0.0], [-1.0, 0.0], [x, y]])
    second = np.array([[x, y], [-1.0, 1.0], [3.0, 5.0]])
    assert piece_margin(hook.vertices) < 0  # backwards along the chord as it is
    assert min(piece_margin(first), piece_margin(second)) >= math.cos(math.radians(75))


def test_a_u_turn_needs_two_cuts() -> None:
    u_turn = Detour(np.array([[0.0, 0.0], [-1.0, 0.0], [-1.0, 1.0], [5.0, 1.0]]), 0.1)
    cuts = split_points(u_turn)
    assert len(cuts) == 2
    assert cuts[1] - cuts[0] >= 0.05 * u_turn.length  # no piece is a sliver


def test_no_cut_falls_inside_a_keep_out_disc() -> None:
    hook = Detour(np.array([[0.0, 0.0], [-1.0, 0.0], [-1.0, 1.0], [3.0, 5.0]]), 0.1)
    free = split_points(hook)
    centre = np.array([hook.at(free[0])])
    (moved,) = split_points(hook, keep_out=(centre, np.array([0.2])))
    assert np.hypot(*(hook.at(moved) - centre[0])) > 0.2


def test_a_leg_crowded_at_both_ends_gets_an_if_at_each_and_plans_its_last_half_backwards() -> None:
    scenario = flat(walls(ring(START, 0, 100) + ring(GOAL, 180, 100)))
    problem = Problem.from_scenario(scenario)
    route = plan_route(scenario, problem)
    space = FreeSpace.of(scenario, problem)
    first, second = route.fixed_points
    assert np.hypot(*(first[:2] - START)) < 2.0 and np.hypot(*(second[:2] - GOAL)) < 2.0
    for a, b in zip(route.points[:-1], route.points[1:], strict=True):
        assert restriction_met(space, a, b)
    assert route.backwards[0] is False and route.backwards[-1] is True


# --- columns blocked by unions of zones (SPEC §2.13) ------------------------------------------


def balls(*centres: list[float], radius: float = 0.4) -> list[dict[str, Any]]:
    return [{"at": c, "radius": radius} for c in centres]


def column_blocked(scenario: Scenario, x: float, y: float) -> bool:
    space, _ = space_of(scenario)
    return bool(space.blocked_at(np.array([[x, y]]))[0])


def no_clearance(**zones_and_terrain: float) -> dict[str, Any]:
    return {"clearance": {"terrain": 0.0, "zones": 0.0, **zones_and_terrain}}


def test_a_column_is_blocked_by_stacked_balls_none_of_which_spans_it_alone() -> None:
    # ground 0.1, ceiling 1.5: balls of radius 0.4 (0.8 tall) at 0.3, 0.9 and 1.4 overlap
    stack = balls([5.0, 5.0, 0.3], [5.0, 5.0, 0.9], [5.0, 5.0, 1.4])
    assert column_blocked(flat(stack), 5.0, 5.0)
    for k in range(3):
        assert not column_blocked(flat(stack[:k] + stack[k + 1:]), 5.0, 5.0)
        assert not column_blocked(flat([stack[k]]), 5.0, 5.0)


def test_a_column_stays_open_where_stacked_balls_leave_a_gap_between_them() -> None:
    # 0.4 + 0.4 < 1.0: a 0.2 gap between the balls at 0.3 and 1.3 (0.1 once widened by 0.05)
    assert not column_blocked(flat(balls([5.0, 5.0, 0.3], [5.0, 5.0, 1.3])), 5.0, 5.0)


def test_the_zone_clearance_closes_a_gap_narrower_than_twice_itself() -> None:
    # balls at 0.3 and 1.28 leave 0.18 between them: open without clearance, closed by 2 x 0.1
    stack = balls([5.0, 5.0, 0.3], [5.0, 5.0, 1.28])
    assert not column_blocked(flat(stack, limits=no_clearance()), 5.0, 5.0)
    assert column_blocked(flat(stack, limits=no_clearance(zones=0.1)), 5.0, 5.0)


def test_the_terrain_clearance_closes_the_gap_under_a_ball() -> None:
    # ground 0.1; a ball from 0.15 up past the ceiling: 0.05 free above the ground, less than
    # a terrain clearance of 0.1
    hanging = balls([5.0, 5.0, 0.95], radius=0.8)
    assert not column_blocked(flat(hanging, limits=no_clearance()), 5.0, 5.0)
    assert column_blocked(flat(hanging, limits=no_clearance(terrain=0.1)), 5.0, 5.0)


def test_staggered_balls_block_the_columns_between_their_centres() -> None:
    # a low ball west of x = 5 and a high one east of it (radius 0.6 once widened): at x = 5
    # the low one takes up to 0.97, the high one from 0.68 to past the ceiling; x = 4.3 and
    # 5.7 lie in one ball's footprint only
    pair = balls([4.8, 5.0, 0.4], [5.2, 5.0, 1.25], radius=0.55)
    assert column_blocked(flat(pair), 5.0, 5.0)
    assert not column_blocked(flat(pair), 4.3, 5.0)
    assert not column_blocked(flat(pair), 5.7, 5.0)
    assert not column_blocked(flat(pair[:1]), 5.0, 5.0)
    assert not column_blocked(flat(pair[1:]), 5.0, 5.0)


def test_a_cup_of_stacked_balls_round_the_start_crowds_it_and_gets_an_if() -> None:
    cup = ring(START, 0, 100, radius=1.2, spacing=0.3)
    stacks = [[x, y, z] for x, y in cup for z in (0.3, 0.75, 1.2, 1.65)]
    scenario = flat(balls(*stacks, radius=0.3))
    space, p = space_of(scenario)
    assert is_crowded(space, p.start, p.goal)
    route = plan_route(scenario, p)
    assert route.automatic == (False, True, False)
    (fixed,) = route.fixed_points
    gap = np.hypot(*(np.array(cup) - fixed[:2]).T) - (0.3 + 0.05)
    assert gap.min() > 0.1  # the IF keeps half its path's clearance from every zone
    assert restriction_met(space, p.start, fixed) and restriction_met(space, fixed, p.goal)


@pytest.mark.parametrize("terrain", [
    {"kind": "shekel"},
    {"kind": "shekel", "scale": 0.3, "peaks": [[5.0, 5.0, 0.05], [2.0, 7.0, 0.5]]},
    {"kind": "grid", "origin": [0, 0], "spacing": [2.5, 2.5],
     "heights": [[0.1, 0.9, 0.2, 0.0, 0.4]] * 2 + [[1.4, 0.0, 1.2, 0.3, 0.1]] * 3},
    {"kind": "flat", "height": 0.3},
])
def test_the_terrain_bounds_hold_over_every_nodes_disc(terrain: dict[str, Any]) -> None:
    from gcs_planner.fixed_points.columns import Raster, terrain_bounds

    problem = Problem.from_scenario(flat([], terrain=terrain))
    raster = Raster.over(problem.bounds, 0.4)
    radius = raster.half_diagonal
    lower, upper = terrain_bounds(problem.terrain, raster, radius)
    rng = np.random.default_rng(0)
    angle, r = rng.uniform(0, 2 * math.pi, 400), radius * np.sqrt(rng.uniform(0, 1, 400))
    nodes = raster.nodes_xy(np.arange(raster.size))
    x = np.clip(nodes[:, None, 0] + r * np.cos(angle), 0, 10)
    y = np.clip(nodes[:, None, 1] + r * np.sin(angle), 0, 10)
    h = problem.terrain.height(x, y)
    assert (h.min(axis=1) >= lower - 1e-12).all() and (h.max(axis=1) <= upper + 1e-12).all()
