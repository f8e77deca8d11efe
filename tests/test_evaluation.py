import math
from dataclasses import replace

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner.evaluation import (
    COLUMNS,
    F1,
    F2,
    F3,
    F4,
    G1,
    G2,
    G3,
    G4,
    Preferences,
    Problem,
    evaluate_paths,
    evaluate_waypoints,
    meets,
    metrics_dict,
    select_final,
    waypoint_dominates,
)
from gcs_planner.scenario import Scenario, load_scenario

# A hand-computable case: flat ground at 0.1, a bent path P1 -> P2 -> P3 with N_d = 2.
P1, P2, P3 = (1.0, 1.0, 0.1), (4.0, 5.0, 0.6), (7.0, 1.0, 0.1)
# the first dividing point of P1 -> P2 is (2.5, 3, 0.35), of P2 -> P3 it is (5.5, 3, 0.35)
PK_NEAR = 0.25**4 / (0.25**4 + 0.1**4)  # eq. (4), a missile 0.1 above (2.5, 3, 0.35)
RD_NEAR = (0.25 / 0.2) ** 4  # eq. (5), a radar 0.2 below (5.5, 3, 0.35)
NO_CLEARANCE = {"terrain": 0.0, "zones": 0.0}


def hand_scenario(**changes: object) -> Scenario:
    doc: dict[str, object] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.1},
        "start": list(P1), "goal": list(P3),
        "missiles": [{"at": [2.5, 3.0, 0.45], "radius": 0.25}],
        "radars": [{"at": [5.5, 3.0, 0.15], "radius": 0.75, "intensity": 0.25}],
        "planner": {"waypoints": 3, "dividing_points": 2},
        "limits": {"clearance": NO_CLEARANCE},  # the paper's model; clearance has its own tests
    }
    doc.update(changes)
    return Scenario.from_dict(doc)


def hand_metrics(**changes: object) -> np.ndarray:
    problem = Problem.from_scenario(hand_scenario(**changes))
    out: np.ndarray = evaluate_paths(problem, np.array([[P1, P2, P3]]))[0]
    return out


def test_path_length_ratio_is_the_path_length_over_the_direct_distance() -> None:
    assert hand_metrics()[F1] == pytest.approx(2 * math.sqrt(25.25) / 6, rel=1e-14)


def test_pkill_sums_eq_4_over_the_dividing_points_inside_a_kill_zone() -> None:
    assert hand_metrics()[F2] == pytest.approx(PK_NEAR, rel=1e-12)


def test_radar_risk_sums_eq_5_over_the_dividing_points_inside_a_radar_zone() -> None:
    assert hand_metrics()[F3] == pytest.approx(RD_NEAR, rel=1e-12)


def test_a_cylinder_measures_horizontal_distance_so_it_reaches_any_altitude() -> None:
    missile = [{"at": [2.5, 3.0, 1.4], "radius": 0.25, "shape": "cylinder"}]
    assert hand_metrics(missiles=missile)[F2] == pytest.approx(1.0, rel=1e-12)
    ball = [{"at": [2.5, 3.0, 1.4], "radius": 0.25}]
    assert hand_metrics(missiles=ball)[F2] == 0.0


def test_flight_altitude_is_the_height_above_ground_of_waypoints_2_to_n_over_n() -> None:
    assert hand_metrics()[F4] == pytest.approx((0.6 - 0.1) / 3, rel=1e-14)


def test_the_turn_at_p2_of_106_degrees_violates_60_but_not_120() -> None:
    assert hand_metrics()[G1] == 1
    assert hand_metrics(limits={"max_turn_deg": 120, "clearance": NO_CLEARANCE})[G1] == 0


def test_slopes_of_plus_and_minus_0_1_violate_a_0_05_limit_twice() -> None:
    assert hand_metrics()[G2] == 0
    assert hand_metrics(limits={"slope": [-0.05, 0.05], "clearance": NO_CLEARANCE})[G2] == 2


def test_dividing_points_on_or_below_the_ground_violate_but_the_goal_does_not() -> None:
    assert hand_metrics()[G3] == 0  # P3 lies on the ground, exempt as the goal
    assert hand_metrics(terrain={"kind": "flat", "height": 0.4})[G3] == 2  # two points at 0.35


def test_a_waypoint_outside_the_map_violates_the_map_limit() -> None:
    problem = Problem.from_scenario(hand_scenario())
    out = evaluate_paths(problem, np.array([[P1, (4.0, 10.5, 0.6), P3]]))[0]
    assert out[G4] == 1


def test_a_vertical_segment_violates_slope_and_turn_but_a_zero_length_one_does_neither() -> None:
    problem = Problem.from_scenario(hand_scenario())
    vertical = evaluate_paths(problem, np.array([[P1, (1.0, 1.0, 0.5), P3]]))[0]
    assert (vertical[G1], vertical[G2]) == (1, 1)
    repeated = evaluate_paths(problem, np.array([[P1, P1, P3]]))[0]
    assert (repeated[G1], repeated[G2]) == (0, 0)


def test_the_local_functions_of_the_last_waypoint_carry_the_last_segment() -> None:
    problem = Problem.from_scenario(hand_scenario())
    local = evaluate_waypoints(problem, np.array([P1]), np.array([P2]), last=True,
                               n_waypoints=3)[0]
    np.testing.assert_allclose(local, hand_metrics(), rtol=1e-12)


def test_the_local_functions_of_an_inner_waypoint_see_only_its_incoming_segment() -> None:
    problem = Problem.from_scenario(hand_scenario())
    local = evaluate_waypoints(problem, np.array([P1]), np.array([P2]), last=False,
                               n_waypoints=3)[0]
    assert local[F1] == pytest.approx(2 * math.sqrt(25.25) / 6, rel=1e-14)  # eq. (15)
    assert local[F2] == pytest.approx(PK_NEAR, rel=1e-12)
    assert local[F3] == 0.0  # the radar is by the outgoing segment
    assert local[F4] == pytest.approx(0.5 / 3, rel=1e-14)
    assert (local[G1], local[G2], local[G3], local[G4]) == (1, 0, 0, 0)  # eq. (19): towards P3


@pytest.mark.parametrize("name", ["paper-120", "flank-60"])
def test_local_values_of_a_paths_waypoints_add_up_to_its_global_ones(name: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    problem = Problem.from_scenario(scenario)
    rng = np.random.default_rng(7)
    n_w = 12
    inner = rng.uniform([0, 0, 0], [10, 10, 1.5], size=(40, n_w - 2, 3))
    paths = np.concatenate([np.broadcast_to(problem.start, (40, 1, 3)), inner,
                            np.broadcast_to(problem.goal, (40, 1, 3))], axis=1)
    total = np.zeros((40, 8))
    for i in range(1, n_w - 1):
        total += evaluate_waypoints(problem, paths[:, i - 1], paths[:, i], last=i == n_w - 2,
                                    n_waypoints=n_w)
    glob = evaluate_paths(problem, paths)
    for col in (F2, F3, F4, G2, G3, G4):
        np.testing.assert_allclose(total[:, col], glob[:, col], rtol=1e-12, atol=1e-12)
    assert glob[:, F2].max() > 0 and glob[:, G3].max() > 0  # the case is not trivial


# --- the clearance of SPEC §1 (limits.clearance) ---------------------------------------------


def test_a_kill_zone_reaches_its_radius_plus_the_zone_clearance_in_eqs_3_and_4() -> None:
    zones = {"terrain": 0.0, "zones": 0.05}
    # the missile 0.1 above the first dividing point: eq. (4) with R = 0.25 + 0.05
    assert hand_metrics(limits={"clearance": zones})[F2] == pytest.approx(
        0.3**4 / (0.3**4 + 0.1**4), rel=1e-12)
    # 0.27 above it: outside the zone's own radius, inside its margin
    above = [{"at": [2.5, 3.0, 0.62], "radius": 0.25}]
    assert hand_metrics(missiles=above)[F2] == 0.0
    assert hand_metrics(missiles=above, limits={"clearance": zones})[F2] == pytest.approx(
        0.3**4 / (0.3**4 + 0.27**4), rel=1e-12)


def test_radars_are_not_widened_by_the_zone_clearance() -> None:
    widened = hand_metrics(limits={"clearance": {"terrain": 0.0, "zones": 0.05}})
    assert widened[F3] == pytest.approx(RD_NEAR, rel=1e-12)


def test_the_problem_keeps_the_zones_own_radius_and_exposes_the_margins() -> None:
    problem = Problem.from_scenario(hand_scenario(limits={"clearance": {"terrain": 0.1,
                                                                        "zones": 0.05}}))
    assert problem.threat_radius.tolist() == [0.25, 0.75]
    assert (problem.zone_margin, problem.terrain_clearance) == (0.05, 0.1)
    np.testing.assert_array_equal(problem.anchors, [P1, P3])
    assert problem.ramp_slope == 0.5


# flat ground at 0.1; start S, waypoint W 0.4 above it 2 units on, goal T; N_d = 4: the
# dividing points are 0.1, 0.2, 0.3 and 0.4 above the ground going up, 0.3, 0.2, 0.1 and the
# goal going down, 0.5, 1, 1.5, 2 (and 1.5, 1, 0.5, 0) from the nearest end
RAMP_PATH = np.array([[[1.0, 1.0, 0.1], [3.0, 1.0, 0.5], [5.0, 1.0, 0.1]]])


def ramp_problem(terrain: float, slope: tuple[float, float] = (-1.0, 1.0)) -> Problem:
    return Problem.from_scenario(hand_scenario(
        start=[1.0, 1.0, 0.1], goal=[5.0, 1.0, 0.1], missiles=[], radars=[],
        planner={"waypoints": 3, "dividing_points": 4},
        limits={"slope": list(slope), "clearance": {"terrain": terrain, "zones": 0.0}}))


def test_a_dividing_point_below_the_terrain_clearance_violates_eq_12() -> None:
    # required = min(0.15, 0.5 d): 0.15 from d = 0.3 on; the points 0.1 above the ground fail
    assert evaluate_paths(ramp_problem(0.15), RAMP_PATH)[0, G3] == 2
    assert evaluate_paths(ramp_problem(0.05), RAMP_PATH)[0, G3] == 0
    # min(0.35, 0.5 d): all but the point 0.4 above the ground fail
    assert evaluate_paths(ramp_problem(0.35), RAMP_PATH)[0, G3] == 6


def test_the_terrain_clearance_ramps_up_from_the_ends_with_half_the_least_slope_limit() -> None:
    # s = 0.5 min(0.3, 0.2) = 0.1: 0.05 needed 0.5 from the ends, 0.1 at 1, 0.15 from 1.5 on
    problem = ramp_problem(0.15, slope=(-0.2, 0.3))
    assert problem.ramp_slope == pytest.approx(0.1)
    np.testing.assert_allclose(problem.required_clearance(np.array(
        [[1.5, 1.0, 0.0], [2.0, 1.0, 0.0], [3.0, 1.0, 0.0], [4.5, 1.0, 0.0]])),
        [0.05, 0.1, 0.15, 0.05], rtol=1e-12)
    assert evaluate_paths(problem, RAMP_PATH)[0, G3] == 0


def test_a_point_on_the_ground_violates_whatever_the_ramp() -> None:
    problem = ramp_problem(0.15)
    path = np.array([[[1.0, 1.0, 0.1], [3.0, 1.0, 0.1], [5.0, 1.0, 0.1]]])
    # 0 above the ground: every dividing point but the goal, the waypoint too
    assert evaluate_paths(problem, path)[0, G3] == 7


def test_fixed_points_anchor_the_ramp_and_are_exempt_like_the_goal() -> None:
    problem = ramp_problem(0.15)
    # via F on the ground halfway, each half RAMP_PATH's shape at half the length (N_d = 4):
    # 0.1 above the ground 0.25 from S, F (both sides) and T, where min(0.15, 0.5 * 0.25) =
    # 0.125 is needed
    path = np.array([[[1.0, 1.0, 0.1], [2.0, 1.0, 0.5], [3.0, 1.0, 0.1], [4.0, 1.0, 0.5],
                      [5.0, 1.0, 0.1]]])
    fixed = path[0, 2:3]
    # not a fixed point: F itself (on the ground), the points by S and T, and those by F,
    # where 0.15 is needed
    assert evaluate_paths(problem, path)[0, G3] == 5
    through = problem.with_fixed_points(fixed, (2,))
    np.testing.assert_array_equal(through.anchors, [path[0, 0], path[0, -1], fixed[0]])
    # F exempt; by F as by S and T, 0.1 < 0.125
    assert evaluate_paths(through, path)[0, G3] == 4
    # with s = 0.2 (0.05 needed there) nothing violates
    gentle = ramp_problem(0.15, slope=(-0.4, 0.4)).with_fixed_points(fixed, (2,))
    assert evaluate_paths(gentle, path)[0, G3] == 0


def test_a_leg_keeps_the_anchors_of_the_whole_route() -> None:
    problem = ramp_problem(0.15)
    via = np.array([3.0, 1.0, 0.1])
    whole = problem.with_fixed_points(via[None], (2,))
    leg = whole.leg(via, whole.goal)
    np.testing.assert_array_equal(leg.anchors, whole.anchors)
    far = np.array([3.0, 4.0, 0.2])  # an end that is no anchor yet becomes one
    np.testing.assert_array_equal(whole.leg(far, whole.goal).anchors[-1], far)


def joined_route_problems(problem: Problem, via: np.ndarray) -> tuple[Problem, list[Problem]]:
    whole = problem.with_fixed_points(via[None], ())
    return whole, [whole.leg(whole.start, via), whole.leg(via, whole.goal)]


@pytest.mark.parametrize("clearance", [NO_CLEARANCE, {"terrain": 0.1, "zones": 0.05},
                                       {"terrain": 0.3, "zones": 0.2}])
def test_local_values_of_the_legs_waypoints_add_up_to_the_whole_paths_with_clearance(
        clearance: dict[str, float]) -> None:
    scenario = load_scenario(SCENARIOS / "flank-60.json")
    data = scenario.model_dump(mode="json")
    data["limits"]["clearance"] = clearance
    problem = Problem.from_scenario(Scenario.from_dict(data))
    via = np.array([6.0, 3.0, float(problem.terrain.height_at(6.0, 3.0))])
    whole, legs = joined_route_problems(problem, via)
    rng = np.random.default_rng(11)
    n_paths, n_leg = 30, 6  # points per leg, both ends included
    parts = []
    total = np.zeros((n_paths, 8))
    n_w = 2 * n_leg - 1
    for leg in legs:
        inner = rng.uniform([0, 0, 0], [10, 10, 1.5], size=(n_paths, n_leg - 2, 3))
        paths = np.concatenate([np.broadcast_to(leg.start, (n_paths, 1, 3)), inner,
                                np.broadcast_to(leg.goal, (n_paths, 1, 3))], axis=1)
        for i in range(1, n_leg - 1):
            total += evaluate_waypoints(leg, paths[:, i - 1], paths[:, i], last=i == n_leg - 2,
                                        n_waypoints=n_w)
        parts.append(paths)
    joined = np.concatenate([parts[0], parts[1][:, 1:]], axis=1)
    glob = evaluate_paths(replace(whole, terrain_exempt=(n_leg - 1,)), joined)
    for col in (F2, F3, F4, G2, G3, G4):
        np.testing.assert_allclose(total[:, col], glob[:, col], rtol=1e-12, atol=1e-12)
    assert glob[:, F2].max() > 0 and glob[:, G3].max() > 0  # the case is not trivial


def row(f: tuple[float, float, float, float],
        g: tuple[int, int, int, int] = (0, 0, 0, 0)) -> list[float]:
    return [*f, *g]


DOMINANCE_CASES = [
    # (a, b, a dominates b, why)
    (row((1, 0, 5, 0.1)), row((2, 0, 1, 0.0)), True, "both feasible, a better on level 2"),
    (row((2, 0, 1, 0.0)), row((1, 0, 5, 0.1)), False, "level 3 ignored when b wins level 2"),
    (row((1, 1, 1, 0.1)), row((2, 0, 5, 0.2)), True, "level 2 undecided, a better on level 3"),
    (row((1, 1, 1, 0.3)), row((2, 0, 5, 0.2)), False, "undecided on levels 2 and 3"),
    (row((1, 0, 1, 0.1)), row((1, 0, 1, 0.1)), False, "equal"),
    (row((9, 9, 9, 9)), row((1, 0, 0, 0), (0, 0, 1, 0)), True, "feasible beats infeasible"),
    (row((1, 0, 0, 0), (0, 0, 1, 0)), row((9, 9, 9, 9)), False, "infeasible never beats feasible"),
    (row((9, 9, 9, 9), (0, 1, 1, 0)), row((1, 0, 0, 0), (0, 1, 2, 0)), True,
     "both infeasible, a fewer violations"),
    (row((1, 0, 0, 0), (1, 0, 1, 0)), row((9, 9, 9, 9), (0, 0, 2, 0)), False,
     "both infeasible, incomparable violations"),
    (row((1, 0, 0, 0), (0, 0, 2, 0)), row((9, 9, 9, 9), (0, 0, 2, 0)), False,
     "both infeasible, equal violations: objectives do not count"),
]


@pytest.mark.parametrize(("a", "b", "expected", "why"), DOMINANCE_CASES,
                         ids=[c[3] for c in DOMINANCE_CASES])
def test_waypoint_dominance_follows_the_priority_levels(a: list[float], b: list[float],
                                                        expected: bool, why: str) -> None:
    assert bool(waypoint_dominates(np.array(a), np.array(b))) is expected


def test_waypoint_dominance_is_evaluated_row_by_row() -> None:
    a = np.array([c[0] for c in DOMINANCE_CASES])
    b = np.array([c[1] for c in DOMINANCE_CASES])
    assert waypoint_dominates(a, b).tolist() == [c[2] for c in DOMINANCE_CASES]


def test_final_selection_prefers_the_shortest_path_with_no_kill_risk() -> None:
    metrics = np.array([row((1.1, 0.2, 0, 0)), row((1.3, 0, 50, 0)), row((1.2, 0, 5, 0)),
                        row((1.0, 0, 0, 0), (1, 0, 0, 0))])
    assert select_final(metrics) == 2


def test_final_selection_keeps_paths_within_5_percent_of_the_least_pkill() -> None:
    metrics = np.array([row((2.0, 1.0, 0, 0)), row((1.5, 1.04, 0, 0)), row((1.0, 1.2, 0, 0))])
    assert select_final(metrics) == 1


def test_final_selection_without_feasible_paths_takes_fewest_violations_then_pkill() -> None:
    metrics = np.array([row((1.0, 0, 0, 0), (2, 0, 0, 0)), row((3.0, 0.5, 0, 0), (0, 1, 0, 0)),
                        row((2.0, 0.1, 0, 0), (0, 0, 1, 0))])
    assert select_final(metrics) == 2


def test_final_selection_puts_successful_paths_first_when_given_the_preferences() -> None:
    # the shorter safe path misses the radar preference (f3 < 30): §II.C would take it
    metrics = np.array([row((1.1, 0, 35, 0.1)), row((1.3, 0, 20, 0.1)), row((1.2, 0, 25, 0.6))])
    assert select_final(metrics) == 0
    assert select_final(metrics, Preferences()) == 1
    # without a success the preferences change nothing
    assert select_final(metrics[[0, 2]], Preferences()) == 0


def test_final_selection_breaks_ties_by_the_lowest_index() -> None:
    metrics = np.array([row((1.2, 0, 3, 0)), row((1.2, 0, 1, 0))])
    assert select_final(metrics) == 0


def test_success_needs_every_constraint_and_every_preference() -> None:
    prefs = Preferences()
    metrics = np.array([row((1.4, 0, 29, 0.4)), row((1.4, 0, 30, 0.4)), row((1.5, 0, 1, 0.1)),
                        row((1.0, 0.01, 1, 0.1)), row((1.0, 0, 1, 0.1), (0, 0, 0, 1))])
    constraints, primary, success = meets(metrics, prefs)
    assert constraints.tolist() == [True, True, True, True, False]
    assert primary.tolist() == [True, True, False, False, False]
    assert success.tolist() == [True, False, False, False, False]


def test_metrics_are_named_as_the_result_format_names_them() -> None:
    named = metrics_dict(np.array(row((1.5, 0.0, 2.0, 0.25), (1, 2, 3, 4))))
    assert list(named) == list(COLUMNS)
    assert named["turn_violations"] == 1 and isinstance(named["map_violations"], int)


def direct_risk(problem: Problem, points: np.ndarray) -> np.ndarray:
    """Eqs. (4) and (5) summed pair by pair in a plain loop: every point of a segment, every
    threat, in order, skipping the pairs outside the zone (they add 0)."""
    th = problem.threats
    out = np.zeros((len(points), 2))
    for s, segment in enumerate(points):
        for x, y, z in segment:
            for k in range(th.count):
                dx, dy, dz = x - th.x[k], y - th.y[k], z - th.z[k]
                d2 = dx * dx + dy * dy + th.weight[k] * (dz * dz)
                r2_kill, num_kill, off_kill, r2_radar, num_radar, off_radar = th.params[k]
                d4 = max(d2 * d2, 1e-24)
                if d2 <= r2_kill:
                    out[s, 0] += num_kill / (off_kill + d4)
                if d2 <= r2_radar:
                    out[s, 1] += num_radar / (off_radar + d4)
    return out


def mixed_threats_problem() -> Problem:
    rng = np.random.default_rng(5)
    sites = rng.uniform(1.0, 9.0, size=(40, 2)).round(3).tolist()
    doc = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "start": [0.5, 0.5], "goal": [9.6, 9.6],
        "missiles": [{"at": s, "radius": 0.2 + 0.01 * i,
                      "shape": "cylinder" if i % 3 == 0 else "ball"} for i, s in enumerate(sites)],
        "radars": [{"at": s, "radius": 0.75, "intensity": 0.25}
                   for s in sites[::2]] + [{"at": [5.0, 5.0, 0.3], "radius": 1.1}],
    }
    return Problem.from_scenario(Scenario.from_dict(doc))


def test_threat_risk_equals_the_plain_sum_over_every_threat_on_and_off_the_map() -> None:
    problem = mixed_threats_problem()
    rng = np.random.default_rng(6)
    points = np.column_stack([rng.uniform(-3.0, 13.0, (600, 2)), rng.uniform(0.0, 1.5, 600)])
    # and points on the cells' edges
    size, origin = problem.threats.cell_size, problem.threats.origin
    edges = np.column_stack([origin[0] + size * rng.integers(0, 40, 60),
                             origin[1] + size * rng.integers(0, 40, 60), np.full(60, 0.4)])
    segments = np.vstack([points, edges]).reshape(-1, 6, 3)
    risk = problem.threats.risk(segments)
    assert np.array_equal(risk, direct_risk(problem, segments))
    assert np.count_nonzero(risk[:, 0]) > 10 and np.count_nonzero(risk[:, 1]) > 10


def test_a_segment_scores_the_same_risk_in_any_batch() -> None:
    problem = mixed_threats_problem()
    rng = np.random.default_rng(7)
    segments = np.column_stack([rng.uniform(0, 10, (240, 2)), rng.uniform(0, 1, 240)]).reshape(
        4, 10, 6, 3)
    together = problem.threats.risk(segments)
    alone = np.array([[problem.threats.risk(seg[None])[0] for seg in row] for row in segments])
    assert np.array_equal(together, alone)
