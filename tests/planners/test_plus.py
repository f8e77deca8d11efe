import json
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gcs_planner import ALGORITHMS, load_scenario, plan
from gcs_planner.cli import main
from gcs_planner.cli.plan import summary
from gcs_planner.evaluation import G1, Preferences, Problem, evaluate_paths
from gcs_planner.fixed_points import plan_route
from gcs_planner.planners.base import run
from gcs_planner.planners.plus import DEFAULT, SeparateJADEPlus, algorithm, rank_key, termination
from gcs_planner.planners.plus.geometry import Clearances, repair_turns, shortcut, smooth
from gcs_planner.planners.plus.lattice import build_lattice, cheapest_paths
from gcs_planner.result import Progress
from gcs_planner.scenario import Scenario
from gcs_planner.verification import verify_path

PLUS = "separate-jade-plus"
NO_EVOLUTION = algorithm(replace(DEFAULT, evolve=False))
ROOT = Path(__file__).resolve().parents[2]

def scenario(name: str, **planner: object) -> Scenario:
    settings: dict[str, object] = {"algorithm": PLUS, "time_budget_s": 60.0, **planner}
    return load_scenario(ROOT / f"scenarios/{name}.json").with_planner(**settings)


def test_separate_jade_plus_is_registered_as_a_solver_of_the_whole_route() -> None:
    s = scenario("crowded-start")
    problem = Problem.from_scenario(s)
    route = plan_route(s, problem)
    solver = ALGORITHMS[PLUS].solver(problem, route, s, np.random.default_rng(1))
    assert isinstance(solver, SeparateJADEPlus)
    assert ALGORITHMS[PLUS].factory is None  # not planned leg by leg
    assert len(route.points) == 3  # its IF is planned through by the solver itself


def test_stepping_the_solver_by_hand_under_its_termination_gives_the_planned_path() -> None:
    s = scenario("flank-30", seed=4)
    problem = Problem.from_scenario(s)
    solver = ALGORITHMS[PLUS].solver(problem, plan_route(s, problem), s,
                                     np.random.default_rng(4))
    outcome = run(solver, termination(s))
    planned = plan(s)
    assert outcome.best_path.tolist() == planned.path
    assert outcome.stopped_by == planned.extra["plus"]["stopped_by"] == "stall"
    assert outcome.restarts == planned.extra["plus"]["restarts"] == DEFAULT.restarts


@pytest.mark.parametrize("name", ["paper-30", "paper-120", "flank-60", "flank-120"])
def test_it_succeeds_with_a_path_that_is_collision_free_between_its_dividing_points(
        name: str) -> None:
    for seed in (1, 2):
        result = plan(scenario(name, seed=seed))
        assert result.algorithm == PLUS
        assert result.success
        assert result.verification is not None and result.verification["collision_free"]
        problem = Problem.from_scenario(result.scenario)
        assert verify_path(problem, np.array(result.path)).collision_free


def test_a_seeded_run_is_reproducible_when_the_budget_does_not_end_it() -> None:
    a, b = plan(scenario("flank-30", seed=4)), plan(scenario("flank-30", seed=4))
    assert a.extra["plus"]["stopped_by"] == "stall"
    assert a.path == b.path
    assert a.metrics == b.metrics


def test_the_time_budget_returns_the_best_path_found_so_far() -> None:
    result = plan(scenario("paper-60", time_budget_s=1e-9))
    assert result.extra["plus"]["stopped_by"] == "budget"
    assert result.extra["plus"]["generations_run"] == 0
    assert not result.stopped_early  # only a stop request is an early stop
    assert result.success  # the seed already flies
    # no generation ran, so none is the first to meet anything (SPEC §2.12 counts from 1)
    assert result.convergence == {"constraints": None, "primary": None, "all": None}
    assert "G_c, G_s, G_t: none (no generation ran)" in summary(result)


def test_the_plans_clock_starts_after_the_kernels_are_loaded(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs_planner.planners as planners

    order: list[str] = []
    real_clock = time.perf_counter

    def clock() -> float:
        order.append("clock")
        return real_clock()

    monkeypatch.setattr(planners, "load_kernels", lambda: order.append("kernels"))
    monkeypatch.setattr(planners, "time", SimpleNamespace(perf_counter=clock))
    plan(scenario("paper-7", time_budget_s=1e-9))
    assert order[0] == "kernels" and order.count("kernels") == 1


def test_a_stop_request_ends_the_evolution_and_progress_is_reported() -> None:
    seen: list[Progress] = []
    result = plan(scenario("paper-30"), progress=seen.append,
                  should_stop=lambda: len(seen) >= 2)
    assert result.extra["plus"]["stopped_by"] == "request"
    assert result.stopped_early
    assert [p.generation for p in seen] == [1, 2]
    assert result.success


def test_the_evolution_never_lengthens_the_seed_path_and_can_shorten_it() -> None:
    plr = {}
    for seed in (1, 2):
        seeded = plan(scenario("flank-60", seed=seed), algorithm=NO_EVOLUTION)
        assert seeded.extra["plus"]["stopped_by"] == "no evolution"
        evolved = plan(scenario("flank-60", seed=seed))
        plr[seed] = (seeded.metrics["path_length_ratio"], evolved.metrics["path_length_ratio"])
    assert all(after <= before for before, after in plr.values())
    assert plr[2][1] < plr[2][0]


def test_paths_that_meet_every_preference_rank_before_shorter_ones_that_do_not() -> None:
    prefs = Preferences()
    success = np.array([1.05, 0, 20.0, 0.2, 0, 0, 0, 0])
    too_risky = np.array([1.01, 0, 35.0, 0.2, 0, 0, 0, 0])
    killed = np.array([1.0, 0.5, 1.0, 0.2, 0, 0, 0, 0])
    broken = np.array([1.0, 0, 1.0, 0.2, 1, 0, 0, 0])
    keys = [rank_key(m, prefs, True) for m in (success, too_risky, killed, broken)]
    assert keys == sorted(keys)
    # a path that clips a zone between its dividing points never counts as a success
    assert rank_key(success, prefs, False) > rank_key(too_risky, prefs, True)


def test_the_lattice_seed_is_monotone_and_keeps_the_zone_clearance_and_its_margin() -> None:
    problem = Problem.from_scenario(load_scenario(ROOT / "scenarios/flank-120.json"))
    lattice = build_lattice(problem, problem.start, problem.goal, zone_margin=0.05, cruise=0.1)
    (path,) = cheapest_paths(lattice, problem.start, problem.goal, np.array([0.0]), 6.0)
    assert path is not None
    along = lattice.frame.to_frame(path[:, :2])[:, 0]
    assert np.all(np.diff(along) > 0)
    m = problem.n_missiles
    horizontal = np.hypot(*(path[1:-1, None, :2] - problem.threat_centre[None, :m, :2]).T)
    assert problem.zone_margin == 0.05  # flank-120's zones clearance
    assert horizontal.min() > 0.25 + 0.05 + 0.05 - 1e-12


def test_the_shortcut_keeps_few_waypoints_and_smoothing_breaks_no_constraint() -> None:
    problem = Problem.from_scenario(load_scenario(ROOT / "scenarios/flank-60.json"))
    lattice = build_lattice(problem, problem.start, problem.goal, zone_margin=0.05, cruise=0.1,
                            lift=0.1)
    (raw,) = cheapest_paths(lattice, problem.start, problem.goal, np.array([0.0]), 6.0)
    assert raw is not None
    keep = Clearances.of(problem, zone=0.02, terrain=0.02)
    way = shortcut(problem, raw, keep)
    assert len(way) < len(raw) / 10
    smoothed = smooth(problem, way, keep)
    before, after = evaluate_paths(problem, np.stack([way, smoothed]))
    assert after[G1:].sum() == 0
    assert after[0] <= before[0]
    assert verify_path(problem, smoothed).kill_zone_clearance > 0.02


def test_a_turn_beyond_the_limit_is_split_into_two_within_it() -> None:
    doc = {"bounds": {"x": [0, 10], "y": [0, 10]}, "terrain": {"kind": "flat", "height": 0.0},
           "start": [1.0, 1.0, 0.2], "goal": [1.0, 3.0, 0.2]}
    problem = Problem.from_scenario(Scenario.from_dict(doc))
    corner = np.array([[1.0, 1.0, 0.2], [3.0, 2.0, 0.2], [1.0, 3.0, 0.2]])  # turns 127 deg
    keep = Clearances.of(problem, zone=0.02, terrain=0.02)
    fixed, origin = repair_turns(problem, corner, keep)
    assert evaluate_paths(problem, corner[None])[0, G1] == 1
    assert evaluate_paths(problem, fixed[None])[0, G1] == 0
    assert origin[0] == 0 and origin[-1] == 2 and set(origin[1:-1]) == {-1}


def test_a_crowded_start_is_left_through_its_fixed_point_within_the_turn_limit() -> None:
    # the start is ringed by cylinders on the side of the goal: the way out goes backwards
    ring = [{"at": [2.5 + 1.2 * np.cos(a), 2.5 + 1.2 * np.sin(a)], "shape": "cylinder"}
            for a in np.radians(np.arange(-60, 151, 15))]
    doc = {"name": "ring", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [2.5, 2.5],
           "goal": [9.0, 9.0], "missiles": ring,
           "planner": {"algorithm": PLUS, "waypoints": 15, "time_budget_s": 60.0}}
    result = plan(Scenario.from_dict(json.loads(json.dumps(doc))))
    assert result.success
    assert result.metrics["turn_violations"] == 0
    assert result.verification is not None and result.verification["collision_free"]


def test_the_plan_command_takes_the_algorithm_and_the_budget(tmp_path: object,
                                                             capsys: pytest.CaptureFixture[str],
                                                             ) -> None:
    out = f"{tmp_path}/r.json"
    code = main(["plan", str(ROOT / "scenarios/paper-15.json"), "--algorithm", PLUS,
                 "--budget", "30", "-o", out, "--quiet"])
    assert code == 0
    doc = json.loads(Path(out).read_text(encoding="utf-8"))
    assert doc["algorithm"] == PLUS
    assert doc["input"]["planner"]["time_budget_s"] == 30
    assert doc["verification"]["collision_free"]
    assert "separate-jade-plus" in capsys.readouterr().out


def test_a_detour_wider_than_the_first_lattice_band_is_still_found() -> None:
    # a wall of cylinders across the start-goal line from y = 1.5 to 8.5: the way round passes
    # more than 3.5 units off the line, outside the 3-unit band the lattice tries first
    wall = [{"at": [5.0, 1.5 + 0.4 * k], "shape": "cylinder"} for k in range(18)]
    doc = {"bounds": {"x": [0, 10], "y": [0, 10]}, "terrain": {"kind": "flat", "height": 0.0},
           "start": [0.5, 5.0], "goal": [9.5, 5.0], "missiles": wall,
           "planner": {"algorithm": PLUS, "time_budget_s": 60.0}}
    result = plan(Scenario.from_dict(doc))
    assert result.success
    assert abs(np.array(result.path)[:, 1] - 5.0).max() > 3.5
