"""The dense terrain check over a DEM (a grid terrain): each piece of path is bounded by the
slope of the cells it crosses in its own direction, so a path can be proved clear as it leaves
the ground, where the map's steepest slope anywhere would exceed the slope limit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gcs_planner.evaluation import Problem
from gcs_planner.scenario import Scenario, load_scenario, resolve_point
from gcs_planner.terrain import Grid, terrain_from_spec
from gcs_planner.verification import terrain_resolution, verify_path, verify_paths

ROOT = Path(__file__).resolve().parents[2]


def test_on_a_plane_the_bound_along_a_piece_is_the_planes_slope_in_that_direction() -> None:
    xs = np.arange(6.0)
    heights = [[0.3 * x + 0.1 * y for x in xs] for y in xs]  # grad = (0.3, 0.1)
    res = terrain_resolution(Grid((0.0, 0.0), (1.0, 1.0), heights))
    p0 = np.array([[1.2, 1.3, 0.0], [2.5, 2.5, 0.0], [4.0, 0.5, 0.0]])
    p1 = np.array([[1.7, 1.3, 0.0], [2.5, 3.0, 0.0], [3.6, 0.8, 0.0]])
    u = (p1 - p0)[:, :2] / np.hypot(*(p1 - p0)[:, :2].T)[:, None]
    expected = np.abs(u @ np.array([0.3, 0.1]))
    np.testing.assert_allclose(res.slope_between(p0, p1), expected, rtol=1e-12)
    assert res.bound >= float(np.max(expected))


def test_a_cell_bound_holds_the_terrains_rise_along_pieces_of_a_rough_dem() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "dem-valley.json")
    terrain = terrain_from_spec(scenario.terrain)
    res = terrain_resolution(terrain)
    rng = np.random.default_rng(2)
    p0 = np.column_stack([rng.uniform(0, 10, 3000), rng.uniform(0, 10, 3000), np.zeros(3000)])
    angle = rng.uniform(0, 2 * np.pi, 3000)
    length = rng.uniform(0, 0.1, 3000)
    p1 = p0 + np.column_stack([length * np.cos(angle), length * np.sin(angle), np.zeros(3000)])
    p1[:, :2] = np.clip(p1[:, :2], 0, 10)
    slope = np.asarray(res.slope_between(p0, p1))
    assert (slope <= res.bound + 1e-12).all()
    t = np.linspace(0, 1, 41)[:, None, None]
    along = p0[None] + t * (p1 - p0)[None]
    h = terrain.height(along[..., 0], along[..., 1])
    dist = np.hypot(*(along - p0[None])[..., :2].transpose(2, 0, 1))
    rise = h - h[0]
    assert (rise <= slope[None] * dist + 1e-12).all()  # the bound holds at every sample
    assert float(np.median(slope)) < 0.5 * res.bound  # and is much tighter than the map's


def _climb_cruise_descend(scenario: Scenario, cruise: float, slope: float) -> np.ndarray:
    """Start -> climb at ``slope`` to ``cruise`` -> cruise -> descend at ``slope`` -> goal."""
    terrain = terrain_from_spec(scenario.terrain)
    start = np.array(resolve_point(scenario.start, terrain))
    goal = np.array(resolve_point(scenario.goal, terrain))
    u = (goal - start)[:2] / np.hypot(*(goal - start)[:2])
    up = (cruise - start[2]) / slope
    down = (cruise - goal[2]) / slope
    return np.array([start, [*(start[:2] + up * u), cruise], [*(goal[:2] - down * u), cruise],
                     goal])


def test_a_path_that_climbs_out_within_the_slope_limit_is_proved_clear_from_the_ground(
) -> None:
    scenario = load_scenario(ROOT / "scenarios" / "dem-valley.json")
    problem = Problem.from_scenario(scenario)
    path = _climb_cruise_descend(scenario, cruise=1.3, slope=0.95)
    verification = verify_path(problem, path)
    assert verification.collision_free
    assert verification.terrain_margin >= -1e-9
    # with the map's steepest slope (over 1: steeper than the climb) for every piece, leaving
    # the ground could never be proved clear
    res = terrain_resolution(problem.terrain)
    assert res.bound > 1.0
    crude = replace(res, cells=None)
    assert not verify_paths(problem, path[None], resolution=crude)[0]
    assert verify_paths(problem, path[None], resolution=res)[0]


def test_a_path_that_skims_the_ground_is_still_caught() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "dem-valley.json")
    problem = Problem.from_scenario(scenario)
    path = _climb_cruise_descend(scenario, cruise=1.3, slope=0.95)
    terrain = terrain_from_spec(scenario.terrain)
    # a waypoint 5 m above the ground halfway: under the 30 m clearance
    middle = (path[1] + path[2]) / 2
    middle[2] = terrain.height_at(middle[0], middle[1]) + 0.01
    low = np.array([path[0], path[1], middle, path[2], path[3]])
    verification = verify_path(problem, low)
    assert not verification.collision_free
    assert verification.terrain_margin < -0.04
