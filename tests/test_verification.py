import itertools
import json
import math
import warnings

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner import plan
from gcs_planner.evaluation import F2, G3, Problem, evaluate_paths
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario, load_scenario
from gcs_planner.terrain import Flat, Grid, Shekel
from gcs_planner.verification import (
    ROUNDING,
    Verification,
    terrain_check,
    terrain_resolution,
    verify_path,
    verify_paths,
)


def scenario(clearance: dict[str, float] | None = None, **changes: object) -> Scenario:
    doc: dict[str, object] = {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.0},
        "start": [0.0, 5.0], "goal": [10.0, 5.0],
        "planner": {"dividing_points": 4},
        "limits": {"clearance": clearance or {"terrain": 0.1, "zones": 0.05}},
    }
    doc.update(changes)
    return Scenario.from_dict(doc)


def problem_of(s: Scenario) -> Problem:
    return Problem.from_scenario(s)


# start and goal on flat ground at 0, climbing and descending at slope 1 to 0.5 between
# x = 0.5 and x = 9.5; the dividing points (N_d = 4) of the middle segment are at x = 2.75, 5,
# 7.25, 9.5
PATH = np.array([[0.0, 5.0, 0.0], [0.5, 5.0, 0.5], [9.5, 5.0, 0.5], [10.0, 5.0, 0.0]])
# the same at slope 0.25 (too shallow for the ramp s = 0.5 of the default slope limits)
SHALLOW = np.array([[0.0, 5.0, 0.0], [2.0, 5.0, 0.5], [8.0, 5.0, 0.5], [10.0, 5.0, 0.0]])
# 8 m above the ground where 10 m are required, climbing at slope 1
LOW = np.array([[0.0, 5.0, 0.0], [0.08, 5.0, 0.08], [9.92, 5.0, 0.08], [10.0, 5.0, 0.0]])
ANYWHERE = {"terrain": 0.0, "zones": 0.0}


# --- kill zones ------------------------------------------------------------------------------


def test_a_segment_through_a_kill_zone_between_dividing_points_is_caught() -> None:
    problem = problem_of(scenario(ANYWHERE, missiles=[{"at": [6.125, 5.0, 0.5]}]))
    metrics = evaluate_paths(problem, PATH[None])[0]
    assert metrics[F2] == 0  # no dividing point inside: the paper's functions see nothing
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == -0.25  # the segment runs through the centre
    assert (v.nearest_missile, v.nearest_missile_shape, v.kill_zone_segment) == (0, "ball", 1)
    assert v.kill_zone_point == pytest.approx((6.125, 5.0, 0.5), abs=1e-15)
    assert v.zones_violated == (0,)
    assert not v.collision_free


def test_a_cylinder_blocks_a_path_flying_far_above_its_centre() -> None:
    problem = problem_of(scenario(ANYWHERE,
                                  missiles=[{"at": [5.0, 5.2, 0.0], "shape": "cylinder"}]))
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == pytest.approx(-0.05, abs=1e-12)
    assert v.nearest_missile_shape == "cylinder"
    assert v.kill_zone_point == pytest.approx((5.0, 5.0, 0.5), abs=1e-12)
    assert not v.collision_free


@pytest.mark.parametrize(("zones", "kept"), [(0.0, True), (0.04, True), (0.06, False)])
def test_the_zones_clearance_is_kept_only_at_the_required_distance(zones: float,
                                                                   kept: bool) -> None:
    # the centre is 0.3 from the path: 0.05 from the surface of the zone of radius 0.25
    problem = problem_of(scenario({"terrain": 0.0, "zones": zones},
                                  missiles=[{"at": [5.0, 5.3, 0.0], "shape": "cylinder"}]))
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == pytest.approx(0.05, abs=1e-12)
    assert v.kill_zone_margin == pytest.approx(0.05 - zones, abs=1e-12)
    assert v.required_zone_clearance == zones
    assert v.collision_free is kept
    assert v.zones_violated == (() if kept else (0,))


def test_a_path_touching_a_kill_zone_is_inside_it_as_eq_4_counts() -> None:
    problem = problem_of(scenario(ANYWHERE, missiles=[{"at": [5.0, 5.25, 0.5], "radius": 0.25}]))
    v = verify_path(problem, PATH)
    assert v.kill_zone_clearance == 0.0
    assert not v.collision_free


def test_every_zone_too_near_is_listed_nearest_first() -> None:
    missiles = [{"at": [3.0, 5.3, 0.0], "shape": "cylinder"},  # 0.05 from the path
                {"at": [5.0, 6.0, 0.0], "shape": "cylinder"},  # 0.75
                {"at": [7.0, 5.26, 0.0], "shape": "cylinder"}]  # 0.01
    v = verify_path(problem_of(scenario(missiles=missiles)), PATH)
    assert v.zones_violated == (2, 0)
    assert v.nearest_missile == 2


# --- terrain: the clearance and its ramp (SPEC §1) ---------------------------------------------


def test_a_path_climbing_within_the_ramp_keeps_the_terrain_clearance() -> None:
    v = verify_path(problem_of(scenario()), PATH)
    # on the ground at the start and the goal (required 0 there), everywhere else above
    # min(0.1, 0.5 d): the least margin is the start's 0
    assert v.terrain_margin == pytest.approx(0.0, abs=1e-15)
    assert v.terrain_margin_segment == 0
    # beyond the ramps (d >= 0.2 from start and goal) the least height is where the climb
    # leaves the ramp, 0.2
    assert v.terrain_clearance == pytest.approx(0.2, abs=1e-15)
    assert v.terrain_clearance_point == pytest.approx((0.2, 5.0, 0.2), abs=1e-15)
    assert v.terrain_clearance_segment == 0
    assert (v.terrain_step, v.terrain_error_bound) == (math.inf, 0.0)
    assert v.collision_free


def test_a_path_climbing_slower_than_the_ramp_breaks_it_where_the_ramp_reaches_the_clearance(
) -> None:
    # height 0.25 d against min(0.1, 0.5 d): the margin is least, -0.05, at d = 0.2
    v = verify_path(problem_of(scenario()), SHALLOW)
    assert v.terrain_margin == pytest.approx(-0.05, abs=1e-15)
    assert v.terrain_margin_required == pytest.approx(0.1, abs=1e-15)
    assert v.terrain_margin_point == pytest.approx((0.2, 5.0, 0.05), abs=1e-15)
    assert v.terrain_margin_segment == 0
    assert not v.collision_free


def test_the_ramp_follows_the_slope_limits() -> None:
    # slope limits [-0.5, 0.5]: s = 0.25, so climbing at 0.25 is enough
    s = scenario(limits={"slope": [-0.5, 0.5]})
    v = verify_path(problem_of(s), SHALLOW)
    assert v.terrain_margin == pytest.approx(0.0, abs=1e-15)
    assert v.collision_free


def test_a_path_low_over_flat_ground_is_not_collision_free() -> None:
    low = LOW
    v = verify_path(problem_of(scenario()), low)
    assert v.terrain_clearance == pytest.approx(0.08, abs=1e-15)
    assert v.terrain_margin == pytest.approx(-0.02, abs=1e-15)
    assert not v.collision_free
    assert verify_path(problem_of(scenario({"terrain": 0.05, "zones": 0.0})),
                       low).collision_free


def test_the_ramp_starts_again_at_every_fixed_point() -> None:
    # a via on the ground at x = 5: the path lands on it and climbs again at slope 1 or 0.25
    steep = np.array([[0.0, 5.0, 0.0], [0.5, 5.0, 0.5], [4.5, 5.0, 0.5], [5.0, 5.0, 0.0],
                      [5.5, 5.0, 0.5], [9.5, 5.0, 0.5], [10.0, 5.0, 0.0]])
    base = problem_of(scenario(vias=[[5.0, 5.0]]))
    problem = base.with_fixed_points(steep[3:4], (3,))
    assert verify_path(problem, steep).collision_free
    shallow = steep.copy()
    shallow[4] = [7.0, 5.0, 0.5]
    v = verify_path(problem, shallow)
    assert v.terrain_margin == pytest.approx(-0.05, abs=1e-15)
    assert v.terrain_margin_point == pytest.approx((5.2, 5.0, 0.05), abs=1e-15)
    assert v.terrain_margin_segment == 3


def test_without_a_terrain_clearance_the_path_may_start_on_the_ground() -> None:
    v = verify_path(problem_of(scenario(ANYWHERE)), SHALLOW)
    assert v.terrain_margin == pytest.approx(0.0, abs=1e-15)
    assert v.required_terrain_clearance == 0.0
    assert v.collision_free


def test_a_start_below_the_terrain_breaks_the_clearance() -> None:
    s = scenario(ANYWHERE, terrain={"kind": "flat", "height": 0.1}, start=[0.0, 5.0, 0.0])
    path = np.array([[0.0, 5.0, 0.0], [5.0, 5.0, 0.5], [10.0, 5.0, 0.1]])
    v = verify_path(problem_of(s), path)
    assert v.terrain_margin == pytest.approx(-0.1, abs=1e-15)
    assert not v.collision_free


def test_a_segment_dipping_into_a_narrow_hill_between_dividing_points_is_caught() -> None:
    # a hill 1.0 high and about 0.1 wide at x = 6.125, between the dividing points 5 and 7.25
    hill = {"kind": "shekel", "scale": 0.01, "peaks": [[6.125, 5.0, 0.01]]}
    s = scenario(ANYWHERE, terrain=hill, start=[0.0, 5.0, 0.0], goal=[10.0, 5.0, 0.0])
    problem = problem_of(s)
    assert evaluate_paths(problem, PATH[None])[0, G3] == 0
    v = verify_path(problem, PATH)
    assert v.terrain_margin < -0.4
    assert v.terrain_margin_point[0] == pytest.approx(6.125, abs=v.terrain_step)
    assert not v.collision_free


# --- the sampling's error bound --------------------------------------------------------------


def test_the_shekel_step_comes_from_its_downward_bend() -> None:
    # one peak s / (r^2 + c): it bends downwards by at most 2 s / c^2 = 0.8, at its top
    res = terrain_resolution(Shekel([[5.0, 5.0, 0.5]], scale=0.1), tolerance=1e-3)
    assert res.bound == pytest.approx(0.8, rel=1e-15)
    assert res.step == pytest.approx(0.1, rel=1e-12)  # sqrt(8 tol / K)
    assert res.error_bound == pytest.approx(1e-3, rel=1e-12)
    pit = terrain_resolution(Shekel([[5.0, 5.0, 0.5]], scale=-0.1), tolerance=1e-3)
    assert pit.bound == pytest.approx(0.2, rel=1e-15)  # a pit bends down at most s / (2 c^2)


@pytest.mark.parametrize("scale", [0.1, -0.1])
def test_the_downward_bend_bound_holds_along_any_line(scale: float) -> None:
    bound = terrain_resolution(Shekel([[0.0, 0.0, 0.5]], scale=scale)).bound
    x = np.linspace(-3, 3, 600001)
    for offset in (0.0, 0.3, 0.7071, 1.5):
        h = scale / (x**2 + offset**2 + 0.5)
        second = np.diff(h, 2) / (x[1] - x[0]) ** 2
        assert second.min() >= -bound - 1e-6


def test_a_grid_step_comes_from_its_steepest_slope() -> None:
    grid = Grid((0.0, 0.0), (1.0, 1.0), [[0.0, 0.3], [0.4, 0.4]])  # slopes 0.3 in x, 0.4 in y
    res = terrain_resolution(grid, tolerance=1e-3)
    assert res.bound == pytest.approx(0.5, rel=1e-12)  # hypot(0.3, 0.4)
    assert res.step == pytest.approx(4e-3, rel=1e-12)  # 2 tol / L
    assert terrain_resolution(Flat(0.3)).step == math.inf


def brute_force(problem: Problem, path: np.ndarray, n: int = 5001) -> tuple[float, float, float]:
    """The least terrain margin, height above the terrain and zone clearance of ``path``
    sampled ``n`` times per segment."""
    t = np.linspace(0, 1, n)[:, None]
    fine = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(path)])
    height = fine[:, 2] - problem.ground(fine)
    margin = float((height - problem.required_clearance(fine)).min())
    m = problem.n_missiles
    if m == 0:
        return margin, float(height.min()), math.inf
    w = problem.threat_vertical_weight[:m]
    gap = fine[:, None, :] - problem.threat_centre[None, :m]
    dist = np.sqrt(gap[..., 0] ** 2 + gap[..., 1] ** 2 + w * gap[..., 2] ** 2)
    return margin, float(height.min()), float((dist - problem.threat_radius[:m]).min())


def random_paths(problem: Problem, rng: np.random.Generator, count: int,
                 low: float = 0.02, high: float = 0.4) -> list[np.ndarray]:
    """Paths from the start to the goal low over the terrain: climbing steeply out of the start,
    descending into the goal, waypoints ``low``..``high`` above the ground."""
    out = []
    for _ in range(count):
        xy = rng.uniform(1, 9, (6, 2))
        ground = problem.terrain.height(xy[:, 0], xy[:, 1])
        mid = np.column_stack([xy, ground + rng.uniform(low, high, 6)])
        out.append(np.vstack([problem.start, mid, problem.goal]))
    return out


@pytest.mark.parametrize("name", ["paper-60", "flank-30", "example"])
def test_the_reported_margins_are_safe_and_within_the_error_bound_of_a_fine_sampling(
        name: str) -> None:
    s = load_scenario_default(name)
    s = Scenario.from_dict({**s.model_dump(mode="json"),
                            "limits": {"clearance": {"terrain": 0.1, "zones": 0.05}}})
    problem = problem_of(s)
    rng = np.random.default_rng(5)
    for path in random_paths(problem, rng, 6):
        v = verify_path(problem, path)
        margin, height, zone = brute_force(problem, path)
        # never above the truth: the fine sampler finds no smaller margin than reported
        assert v.terrain_margin <= margin + 1e-12
        assert v.terrain_margin >= margin - v.terrain_error_bound - 1e-9
        # over the path beyond the ramps: no lower than the least height of all of it
        assert v.terrain_clearance >= height - v.terrain_error_bound - 1e-9
        assert v.kill_zone_clearance <= zone + 1e-12
        assert v.kill_zone_clearance >= zone - 1e-3  # the sampler's own resolution
        flyable = margin >= 0 and zone >= 0.05 and v.inside_bounds
        if v.collision_free:
            assert flyable


def test_on_a_grid_the_reported_margin_is_safe_and_within_its_error_bound() -> None:
    rng = np.random.default_rng(11)
    heights = rng.uniform(0.0, 0.3, (11, 11)).tolist()
    s = scenario(terrain={"kind": "grid", "origin": [0, 0], "spacing": [1, 1],
                          "heights": heights}, start=[0.5, 0.5], goal=[9.5, 9.5])
    problem = problem_of(s)
    for path in random_paths(problem, rng, 6, low=0.0, high=0.3):
        v = verify_path(problem, path)
        margin, _, _ = brute_force(problem, path)
        assert margin - v.terrain_error_bound - 1e-9 <= v.terrain_margin <= margin + 1e-12


def test_a_batch_gives_each_path_the_verdict_it_gets_alone() -> None:
    s = load_scenario_default("flank-30")
    problem = problem_of(s)
    paths = random_paths(problem, np.random.default_rng(2), 8, low=0.1, high=0.6)
    alone = [verify_path(problem, p).collision_free for p in paths]
    assert verify_paths(problem, np.array(paths)).tolist() == alone


def climbing_paths(problem: Problem, rng: np.random.Generator,
                   count: int) -> list[np.ndarray]:
    """Paths that climb out of the start and into the goal at slope 1 (inside the ramp), with
    three waypoints 0 to 0.8 above the ground between: some clear, some not."""
    out = []
    top = problem.bounds[2, 1]
    for _ in range(count):
        xy = rng.uniform(1, 9, (3, 2))
        xy = xy[np.argsort(xy.sum(axis=1))]
        ground = problem.terrain.height(xy[:, 0], xy[:, 1])
        mid = np.column_stack([xy, np.minimum(ground + rng.uniform(0.0, 0.8, 3), top)])
        ends = []
        for end, towards in ((problem.start, xy[0]), (problem.goal, xy[-1])):
            u = (towards - end[:2]) / np.hypot(*(towards - end[:2]))
            ends.append([*(end[:2] + 0.3 * u), end[2] + 0.3])
        out.append(np.vstack([problem.start, ends[0], mid, ends[1], problem.goal]))
    return out


@pytest.mark.parametrize("name", ["example", "paper-30", "dem-valley"])
def test_one_path_gets_the_same_verdict_and_terrain_margin_from_the_batch_check_as_alone(
        name: str) -> None:
    s = load_scenario_default(name)
    if name != "dem-valley":  # the DEM scenario sets its own clearance
        s = Scenario.from_dict({**s.model_dump(mode="json"),
                                "limits": {"clearance": {"terrain": 0.1, "zones": 0.05}}})
    problem = problem_of(s)
    res = terrain_resolution(problem.terrain)
    verdicts = []
    for path in climbing_paths(problem, np.random.default_rng(3), 24):
        alone = verify_path(problem, path)
        assert bool(verify_paths(problem, path[None])[0]) == alone.collision_free
        # verify_paths' terrain figure: the margin alone, without the heights beyond the ramps
        margin = terrain_check(problem, path[None], res, heights=False).margin[0]
        assert margin == pytest.approx(alone.terrain_margin, rel=0, abs=1e-12)
        verdicts.append(alone.collision_free)
    assert any(verdicts) and not all(verdicts)  # both verdicts are met


def load_scenario_default(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.json")


# --- bounds, units, the document --------------------------------------------------------------


def test_a_path_outside_the_bounds_is_not_collision_free() -> None:
    problem = problem_of(scenario())
    path = PATH.copy()
    path[2, 2] = 1.6  # above the ceiling
    v = verify_path(problem, path)
    assert not v.inside_bounds
    assert v.outside_point == 2
    assert not v.collision_free


def test_the_figures_are_reported_in_metres_with_the_scenarios_geo() -> None:
    s = scenario(missiles=[{"at": [5.0, 5.3, 0.0], "shape": "cylinder"}],
                 geo={"unit_m": 50.0, "vertical_unit_m": 20.0})
    low = LOW
    v = verify_path(problem_of(s), low).in_metres(s.geo)
    assert v.metres is not None
    assert v.metres["kill_zone_clearance"] == pytest.approx(0.05 * 50, abs=1e-9)  # horizontal
    assert v.metres["kill_zone_margin"] == pytest.approx(0.0, abs=1e-9)
    assert v.metres["terrain_clearance"] == pytest.approx(0.08 * 20, abs=1e-12)  # vertical
    assert v.metres["terrain_margin"] == pytest.approx(-0.02 * 20, abs=1e-12)
    assert v.metres["required_terrain_clearance"] == pytest.approx(2.0, abs=1e-12)
    ball = scenario(missiles=[{"at": [5.0, 5.3, 0.08]}], geo={"unit_m": 50.0,
                                                              "vertical_unit_m": 20.0})
    vb = verify_path(problem_of(ball), low).in_metres(ball.geo)
    assert vb.metres is not None  # a ball's distance is scaled by the smaller unit
    assert vb.metres["kill_zone_clearance"] == pytest.approx(0.05 * 20, abs=1e-9)


def test_the_verification_is_json_without_infinities() -> None:
    v = verify_path(problem_of(scenario()), PATH).to_dict()
    assert v["kill_zone_clearance"] is None and v["nearest_missile"] is None
    assert v["terrain_step"] is None and v["metres"] is None
    json.dumps(v, allow_nan=False)


def test_a_rounding_error_at_a_point_on_the_ground_is_not_a_violation() -> None:
    s = scenario(terrain={"kind": "flat", "height": 0.1}, start=[0.0, 5.0, 0.1 - ROUNDING / 2])
    path = PATH + np.array([0.0, 0.0, 0.1])
    path[0, 2] -= ROUNDING / 2
    assert verify_path(problem_of(s), path).collision_free


def test_every_plan_reports_the_verification_and_a_result_file_keeps_it() -> None:
    s = load_scenario_default("paper-7").with_planner(algorithm="separate-jade", generations=5)
    result = plan(s)
    assert result.verification is not None
    doc = json.loads(result.to_json())
    assert set(doc["verification"]) >= {
        "collision_free", "kill_zone_clearance", "nearest_missile", "terrain_clearance",
        "terrain_margin", "terrain_step", "terrain_error_bound", "terrain_samples",
        "inside_bounds"}
    assert PlanResult.from_dict(doc).verification == doc["verification"]
    assert isinstance(verify_path(problem_of(s), np.array(result.path)), Verification)


def test_a_path_that_never_leaves_the_ramps_reports_its_least_height() -> None:
    # start and goal 0.3 apart: every point is within 0.2 of one of them
    s = scenario(start=[0.0, 5.0], goal=[0.3, 5.0])
    path = np.array([[0.0, 5.0, 0.0], [0.15, 5.0, 0.15], [0.3, 5.0, 0.0]])
    v = verify_path(problem_of(s), path)
    assert v.terrain_clearance == pytest.approx(0.0, abs=1e-15)
    assert v.terrain_margin == pytest.approx(0.0, abs=1e-15)
    assert v.collision_free


def test_a_shallow_landing_the_coarse_sampling_cannot_prove_is_proved_clear_by_refining() -> None:
    # ground 1 / (x^2 + 1), convex beyond x = 0.58: a last segment 0.01 above the chord of the
    # ground from x = 4 down onto the goal at x = 5 keeps at least 0.01 (1 - t) above it, but
    # the bend bound of one sample step (K step / 2 = 0.063 per unit) is steeper than that
    hill = {"kind": "shekel", "scale": 1.0, "peaks": [[0.0, 0.0, 1.0]]}
    s = scenario(ANYWHERE, terrain=hill, start=[1.0, 0.0], goal=[5.0, 0.0],
                 bounds={"x": [0, 10], "y": [-5, 5], "z": [0, 1.5]})
    problem = problem_of(s)
    res = terrain_resolution(problem.terrain)
    assert res.bound * res.step / 2 > 0.01
    h = problem.terrain.height_at
    path = np.array([problem.start, [2.0, 0.0, h(2.0, 0.0) + 0.5], [4.0, 0.0, h(4.0, 0.0) + 0.01],
                     problem.goal])
    v = verify_path(problem, path)
    assert v.terrain_margin >= -ROUNDING
    assert v.collision_free
    margin, _, _ = brute_force(problem, path)
    assert margin - v.terrain_error_bound - 1e-9 <= v.terrain_margin <= margin + 1e-12


def test_a_piece_too_short_for_its_bend_term_is_bounded_at_its_ends_without_a_warning() -> None:
    from gcs_planner.verification import Resolution, _piece_bounds

    # a = K length^2 / 2 is ~1e-320 here: -b / (2a) overflows, as a division by zero would
    resolution = Resolution(step=0.1, error_bound=0.01, roughness="curvature", bound=2.0)
    p0, p1 = np.array([[0.0, 1.0, 0.5]]), np.array([[1e-160, 1.0, 0.5]])
    far = np.array([[3.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bound = _piece_bounds(p0, p1, np.array([0.1]), np.array([0.2]), far, far, 0.5, 0.1,
                              resolution)
    assert bound.height.tolist() == [0.1] and bound.t_height.tolist() == [0.0]
