"""separate-jade-plus keeps the scenario's limits.clearance (SPEC §1) in its lattice, chords and
shortcut; checked against hand-computed figures and the brute-force sampler."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from planners.brute_force import sample_path

from gcs_planner.evaluation import Problem
from gcs_planner.planners.plus.geometry import Clearances, chords_clear, shortcut
from gcs_planner.planners.plus.lattice import build_lattice, cheapest_paths
from gcs_planner.scenario import Scenario
from gcs_planner.verification import verify_paths


def flat(**extra: Any) -> Scenario:
    doc: dict[str, Any] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.0},
        "start": [1.0, 5.0], "goal": [9.0, 5.0],
        "missiles": [{"at": [5.0, 5.0], "radius": 0.5, "shape": "cylinder"}],
        "limits": {"clearance": {"terrain": 0.1, "zones": 0.05}},
        **extra,
    }
    return Scenario.from_dict(doc)


def test_lattice_nodes_keep_the_zone_clearance_and_fly_above_the_ramped_terrain_clearance(
        ) -> None:
    problem = Problem.from_scenario(flat())
    lattice = build_lattice(problem, problem.start, problem.goal, zone_margin=0.02, cruise=0.1,
                            lift=0.1)
    free = np.isfinite(lattice.altitude)
    xy = lattice.frame.to_xy(*np.meshgrid(lattice.xp, lattice.yp, indexing="ij"))
    distance = np.hypot(xy[..., 0] - 5.0, xy[..., 1] - 5.0)
    assert distance[free].min() > 0.5 + 0.05 + 0.02
    assert not free[distance < 0.5 + 0.05 + 0.02 - 1e-9].any()
    # far from the ends: required 0.1 plus the lift; 0.1 from the start: max(cruise, 0.05 + lift)
    d_end = np.minimum(np.hypot(xy[..., 0] - 1.0, xy[..., 1] - 5.0),
                       np.hypot(xy[..., 0] - 9.0, xy[..., 1] - 5.0))
    far = free & (d_end > 0.2)
    np.testing.assert_allclose(lattice.altitude[far], 0.2)
    near = free & (d_end > 0.05) & (d_end < 0.2)
    np.testing.assert_allclose(lattice.altitude[near], 0.1 + 0.5 * d_end[near])


@pytest.mark.parametrize(("height", "clear"), [(0.12, False), (0.13, True)])
def test_a_chord_must_keep_the_terrain_clearance_plus_its_margin(height: float,
                                                                  clear: bool) -> None:
    problem = Problem.from_scenario(flat(missiles=[]))
    keep = Clearances.of(problem, zone=0.01, terrain=0.02)
    a, b = np.array([[2.0, 3.0, height]]), np.array([[4.0, 3.0, height]])
    assert chords_clear(problem, a, b, keep).tolist() == [clear]


def test_a_chord_from_the_start_must_climb_faster_than_the_ramp() -> None:
    problem = Problem.from_scenario(flat(missiles=[]))
    keep = Clearances.of(problem, zone=0.01, terrain=0.02)
    start = problem.start[None]
    shallow, steep = np.array([[1.4, 5.0, 0.18]]), np.array([[1.3, 5.0, 0.18]])  # 0.45, 0.6
    assert not chords_clear(problem, start, shallow, keep)[0]
    assert chords_clear(problem, start, steep, keep)[0]


def cliff(**extra: Any) -> Scenario:
    """Flat ground at 0 up to x = 6, a cliff rising 0.9 over one 0.1 cell to x = 6.1 (slope 9,
    far beyond the slope limit), flat again behind it."""
    xs = np.arange(0.0, 10.01, 0.1)
    heights = np.where(xs >= 6.1, 0.9, 0.0)[None, :].repeat(len(xs), axis=0)
    doc: dict[str, Any] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "grid", "origin": [0.0, 0.0], "spacing": [0.1, 0.1],
                    "heights": heights.tolist()},
        "start": [1.0, 5.0], "goal": [9.0, 5.0],
        "limits": {"clearance": {"terrain": 0.1, "zones": 0.05}},
        **extra,
    }
    return Scenario.from_dict(doc)


def test_over_a_grid_a_chord_leaves_the_start_by_the_slope_of_the_ground_it_crosses() -> None:
    # the map's steepest slope (9) says nothing of the flat ground by the start: a chord that
    # climbs out of the ramp there at 0.8 is clear, as the dense check finds it
    problem = Problem.from_scenario(cliff())
    keep = Clearances.of(problem, zone=0.01, terrain=0.02)
    start = problem.start[None]
    climb = np.array([[1.25, 5.0, 0.2]])
    assert chords_clear(problem, start, climb, keep)[0]
    assert verify_paths(problem, np.vstack([start, climb])[None])[0]


@pytest.mark.parametrize(("z", "clear"), [(1.2, False), (1.3, True)])
def test_over_a_grid_a_chord_by_a_cliff_keeps_the_clearance_plus_the_cliffs_rise(
        z: float, clear: bool) -> None:
    # by the cliff the ground may rise 9 x 0.05 / 2 = 0.225 between samples 0.05 apart: the
    # chord keeps 0.1 + 0.02 + 0.225 above the top (0.9)
    problem = Problem.from_scenario(cliff())
    keep = Clearances.of(problem, zone=0.01, terrain=0.02)
    a, b = np.array([[4.0, 3.0, z]]), np.array([[8.0, 3.0, z]])
    assert chords_clear(problem, a, b, keep).tolist() == [clear]


def test_the_shortcut_keeps_every_clearance_by_the_brute_force_sampler() -> None:
    scenario = flat()
    problem = Problem.from_scenario(scenario)
    lattice = build_lattice(problem, problem.start, problem.goal, zone_margin=0.02, cruise=0.1,
                            lift=0.1)
    (raw,) = cheapest_paths(lattice, problem.start, problem.goal, np.array([0.0]), 6.0)
    assert raw is not None
    way = shortcut(problem, raw, Clearances.of(problem, zone=0.01, terrain=0.02))
    assert len(way) < 12
    sampled = sample_path(scenario, way, np.zeros((0, 3)))
    assert sampled.zone_clearance >= 0.05 + 0.01 - 1e-9
    assert sampled.terrain_margin >= 0.0
