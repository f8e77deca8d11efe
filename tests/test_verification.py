import itertools
import json
import math

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner import load_scenario, plan
from gcs_planner.evaluation import F2, G3, Problem, evaluate_paths
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario
from gcs_planner.terrain import Flat, Grid, Shekel
from gcs_planner.verification import terrain_resolution, verify_path


def scenario(**changes: object) -> Scenario:
    doc: dict[str, object] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.0},
        "start": [0.0, 5.0], "goal": [10.0, 5.0],
        "planner": {"dividing_points": 4},
    }
    doc.update(changes)
    return Scenario.from_dict(doc)


# start and goal on flat ground at 0, flying at 0.5 between x = 2 and x = 8: the dividing
# points (N_d = 4) of the middle segment are at x = 3.5, 5, 6.5, 8
PATH = np.array([[0.0, 5.0, 0.0], [2.0, 5.0, 0.5], [8.0, 5.0, 0.5], [10.0, 5.0, 0.0]])


def test_a_segment_through_a_kill_zone_between_dividing_points_is_caught() -> None:
    problem = Problem.from_scenario(scenario(missiles=[{"at": [5.75, 5.0, 0.5]}]))
    metrics = evaluate_paths(problem, PATH[None])[0]
    assert metrics[F2] == 0  # no dividing point inside: the paper's functions see nothing
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == -0.25  # the segment runs through the centre
    assert v.nearest_missile == 0
    assert not v.collision_free


def test_a_cylinder_blocks_a_path_flying_far_above_its_centre() -> None:
    problem = Problem.from_scenario(scenario(
        missiles=[{"at": [5.0, 5.3, 0.0], "shape": "cylinder"}]))
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == pytest.approx(0.05, abs=1e-12)
    assert v.collision_free
    problem = Problem.from_scenario(scenario(
        missiles=[{"at": [5.0, 5.2, 0.0], "shape": "cylinder"}]))
    assert verify_path(problem, PATH).kill_zone_clearance == pytest.approx(-0.05, abs=1e-12)


def test_flat_ground_needs_no_sample_between_path_points_and_is_exact() -> None:
    problem = Problem.from_scenario(scenario(terrain={"kind": "flat", "height": 0.1},
                                             start=[0.0, 5.0, 0.1], goal=[10.0, 5.0, 0.1]))
    res = terrain_resolution(problem.terrain)
    assert (res.step, res.error_bound) == (math.inf, 0.0)
    path = PATH.copy()
    path[[0, -1], 2] = 0.1
    v = verify_path(problem, path)
    # start and goal lie on the ground and are left out; the others are 0.4 above it
    assert v.terrain_clearance == pytest.approx(0.4, abs=1e-15)
    assert v.terrain_samples == 4
    assert v.collision_free


def test_the_shekel_step_comes_from_its_curvature_bound() -> None:
    # one peak s / (r^2 + c): its second derivative is at most 2 s / c^2 = 0.8
    res = terrain_resolution(Shekel([[5.0, 5.0, 0.5]], scale=0.1), tolerance=1e-3)
    assert res.bound == pytest.approx(0.8, rel=1e-15)
    assert res.step == pytest.approx(0.1, rel=1e-12)  # sqrt(8 tol / K)
    assert res.error_bound == pytest.approx(1e-3, rel=1e-12)


def test_a_grid_step_comes_from_its_steepest_slope() -> None:
    grid = Grid((0.0, 0.0), (1.0, 1.0), [[0.0, 0.3], [0.4, 0.4]])  # slopes 0.3 in x, 0.4 in y
    res = terrain_resolution(grid, tolerance=1e-3)
    assert res.bound == pytest.approx(0.5, rel=1e-12)  # hypot(0.3, 0.4)
    assert res.step == pytest.approx(4e-3, rel=1e-12)  # 2 tol / L
    assert terrain_resolution(Flat(0.3)).step == math.inf


def test_a_segment_dipping_into_a_narrow_hill_between_dividing_points_is_caught() -> None:
    # a hill 1.0 high and about 0.1 wide at x = 5.75, between the dividing points 5 and 6.5
    hill = {"kind": "shekel", "scale": 0.01, "peaks": [[5.75, 5.0, 0.01]]}
    s = scenario(terrain=hill, start=[0.0, 5.0, 0.0], goal=[10.0, 5.0, 0.0])
    problem = Problem.from_scenario(s)
    assert evaluate_paths(problem, PATH[None])[0, G3] == 0
    v = verify_path(problem, PATH)
    assert v.terrain_clearance < -0.4
    assert not v.collision_free


def test_the_true_terrain_clearance_is_within_the_error_bound_of_the_reported_one() -> None:
    problem = Problem.from_scenario(load_scenario(SCENARIOS / "paper-60.json"))
    rng = np.random.default_rng(5)
    for _ in range(5):
        path = np.vstack([problem.start, rng.uniform([1, 1, 0.5], [9, 9, 0.9], (6, 3)),
                          problem.goal])
        v = verify_path(problem, path)
        t = np.linspace(0, 1, 20001)[1:-1, None]
        fine = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(path)])
        true = float((fine[:, 2] - problem.ground(fine)).min())
        assert true >= v.terrain_clearance - v.terrain_error_bound - 1e-12


def test_a_path_outside_the_bounds_is_not_collision_free() -> None:
    problem = Problem.from_scenario(scenario())
    path = PATH.copy()
    path[1, 2] = 1.6  # above the ceiling
    v = verify_path(problem, path)
    assert not v.inside_bounds
    assert not v.collision_free


def test_the_verification_is_json_without_infinities() -> None:
    v = verify_path(Problem.from_scenario(scenario()), PATH).to_dict()
    assert v["kill_zone_clearance"] is None and v["nearest_missile"] is None
    assert v["terrain_step"] is None
    json.dumps(v, allow_nan=False)


def test_every_plan_reports_the_verification_and_a_result_file_keeps_it() -> None:
    s = load_scenario(SCENARIOS / "paper-7.json").with_planner(algorithm="separate-jade",
                                                            generations=5)
    result = plan(s)
    assert result.verification is not None
    doc = json.loads(result.to_json())
    assert set(doc["verification"]) == {
        "collision_free", "kill_zone_clearance", "nearest_missile", "terrain_clearance",
        "terrain_step", "terrain_error_bound", "terrain_samples", "inside_bounds"}
    assert PlanResult.from_dict(doc).verification == doc["verification"]
