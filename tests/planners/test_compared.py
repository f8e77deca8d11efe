"""The paper's compared planners A-D (gcs_planner.planners.compared) and E (separate-jade)."""

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner import load_scenario, plan
from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import Problem, evaluate_paths, waypoint_dominates
from gcs_planner.experiment.design import SPECS
from gcs_planner.planners import ALGORITHMS
from gcs_planner.planners.compared import (
    PARAMETERS,
    BesadaGA,
    WholePathJADE,
    dominance_matrix,
    parameter,
    priority_order,
)
from gcs_planner.scenario import Scenario

#: scenarios/example.json (3 missiles) with 5 waypoints: small enough for every planner
EXAMPLE = load_scenario(SCENARIOS / "example.json").with_planner(waypoints=5)


@pytest.mark.parametrize("label", ["A", "B", "C", "D", "E"])
def test_each_compared_planner_solves_the_small_example(label: str) -> None:
    spec = SPECS[label]
    outcomes = []
    for seed in (3, 4, 5):
        result = plan(spec.configure(EXAMPLE, seed=seed, generations=60))
        outcomes.append(result.success)
        if result.success:
            assert result.algorithm == spec.algorithm
            assert result.feasible and result.metrics["kill"] == 0
            break
    assert any(outcomes), f"{label} found no successful path in 3 seeds"


@pytest.mark.parametrize("name", ["ga-besada", "umda-rotated", "de-rand-1-bin", "jade-whole"])
def test_a_compared_planner_is_selected_by_name_and_repeats_itself_with_the_same_seed(
        name: str) -> None:
    assert name in ALGORITHMS
    scenario = EXAMPLE.with_planner(algorithm=name, generations=5, population=12, seed=9)
    first, second = plan(scenario), plan(scenario)
    assert first.algorithm == name
    assert first.path == second.path
    assert first.metrics == second.metrics


def random_paths(problem: Problem, n: int, n_w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    inner = rng.random((n, n_w - 2, 3)) * [10.0, 10.0, 1.5]
    return np.concatenate([np.broadcast_to(problem.start, (n, 1, 3)), inner,
                           np.broadcast_to(problem.goal, (n, 1, 3))], axis=1)


def test_the_dominance_matrix_is_the_priority_dominance_of_every_pair() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(2, 25))
        objectives = rng.integers(0, 3, (n, 4)).astype(float)
        violations = rng.integers(0, 3, (n, 4)) * (rng.random((n, 4)) < 0.4)
        metrics = np.column_stack([objectives, violations.astype(float)])
        expected = waypoint_dominates(metrics[:, None, :], metrics[None, :, :])
        np.testing.assert_array_equal(dominance_matrix(metrics), expected)


def test_the_priority_order_puts_every_feasible_path_before_every_infeasible_one() -> None:
    problem = Problem.from_scenario(load_scenario(SCENARIOS / "paper-15.json"))
    metrics = evaluate_paths(problem, random_paths(problem, 60, 5, seed=2))
    metrics[::7, 4:] = 0  # make some feasible
    order = priority_order(metrics)
    feasible = metrics[order, 4:].sum(axis=1) == 0
    assert feasible.any() and not feasible.all()
    assert not np.any(feasible[1:] & ~feasible[:-1])  # no feasible path after an infeasible one
    first = metrics[order[0]]
    assert not waypoint_dominates(metrics, np.broadcast_to(first, metrics.shape)).any()


def test_polar_initial_paths_keep_within_the_turn_and_slope_limits_before_the_goal() -> None:
    problem = Problem.from_scenario(load_scenario(SCENARIOS / "paper-60.json"))
    ga = BesadaGA(problem, n_waypoints=15, population=30, generations=1,
                  rng=np.random.default_rng(4))
    paths = ga._decode(ga.polar_paths(200))
    seg = paths[:, 1:-1] - paths[:, :-2]  # every segment but the last one, into the goal
    horizontal = np.hypot(seg[..., 0], seg[..., 1])
    assert np.all(np.abs(seg[..., 2]) <= horizontal + 1e-12)  # slope limits [-1, 1]
    heading = np.arctan2(seg[..., 1], seg[..., 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=1))))
    inner = paths[:, 1:-1, :2]
    edge = np.any((inner <= 0.0) | (inner >= 10.0), axis=-1)  # clipped at the map's edge
    clear = ~(edge[:, 1:] | edge[:, :-1])[:, :turn.shape[1]]
    assert clear.mean() > 0.5
    assert np.all(turn[clear] <= problem.max_turn_rad + 1e-9)  # 75 deg on the paper's files


def test_whole_path_jade_keeps_its_waypoints_inside_the_external_restriction() -> None:
    scenario = load_scenario(SCENARIOS / "paper-30.json")
    problem = Problem.from_scenario(scenario)
    frame = RotatedFrame(problem.start, problem.goal, problem.bounds, 12)
    jade = WholePathJADE(problem, frame, n_waypoints=12, population=10, generations=15,
                         rng=np.random.default_rng(1))
    jade.initialize()
    for _ in range(15):
        pop = jade.step()
    encoded = jade.x.reshape(10, 10, 3)
    assert np.all(encoded >= frame.lower) and np.all(encoded <= frame.upper)
    np.testing.assert_allclose(pop.metrics, evaluate_paths(problem, pop.paths), atol=1e-12)
    assert 0 < jade.mu_f[0] <= 1 and 0 <= jade.mu_cr[0] <= 1


def test_every_setting_in_the_parameter_table_has_a_source() -> None:
    assert all(p.source for p in PARAMETERS)
    assert parameter("A", "P_c") == 0.75 and parameter("A", "P_m") == 0.008
    assert parameter("A", "C_ms") == 0.1 and parameter("A", "C_mb") == 0.5
    assert SPECS["A"].population == 30 and SPECS["B"].population == 200
    assert SPECS["D"].population == SPECS["E"].population == 10
    with pytest.raises(KeyError):
        parameter("A", "nonsense")


@pytest.mark.parametrize("name", ["ga-besada", "umda-rotated", "de-rand-1-bin", "jade-whole"])
def test_a_compared_planner_scores_its_paths_with_the_scenarios_clearance(name: str) -> None:
    # a kill zone's clearance widens it in eqs. (3)-(4): the same path scores more kill risk, and
    # the result's metrics and verification are those of the model with the clearance
    doc = EXAMPLE.model_dump(mode="json")
    doc["limits"]["clearance"] = {"terrain": 0.1, "zones": 0.3}
    wide = Scenario.from_dict(doc).with_planner(algorithm=name, generations=5, seed=9)
    result = plan(wide)
    path = np.array(result.path)
    with_clearance = evaluate_paths(Problem.from_scenario(wide), path[None])[0]
    np.testing.assert_allclose(list(result.metrics.values()), with_clearance, rtol=1e-12)
    assert result.verification is not None
    assert result.verification["required_zone_clearance"] == 0.3
    doc["limits"]["clearance"] = {"terrain": 0.0, "zones": 0.0}
    bare = evaluate_paths(Problem.from_scenario(Scenario.from_dict(doc)), path[None])[0]
    assert with_clearance[1] >= bare[1]  # PKill: the widened zones reach farther
