import json

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner import Progress, load_scenario, plan
from gcs_planner.encoding import RotatedFrame
from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import Preferences, Problem, evaluate_paths
from gcs_planner.planners.base import Generational, MaxGenerations, run
from gcs_planner.planners.separate_jade import (
    SeparateJADE,
    distinct_donors,
    jade_parameters,
)
from gcs_planner.result import PlanResult

SMALL = load_scenario(SCENARIOS / "paper-15.json").with_planner(generations=30)


def solver(scenario_name: str, schedule: str, seed: int = 3, generations: int = 25,
           engine: str | None = None) -> SeparateJADE:
    """The numpy schedules unless ``engine`` says otherwise (None: the default, compiled)."""
    scenario = load_scenario(SCENARIOS / f"{scenario_name}.json")
    problem = Problem.from_scenario(scenario)
    s = scenario.planner
    frame = RotatedFrame(problem.start, problem.goal, problem.bounds, s.waypoints)
    return SeparateJADE(problem, frame, n_waypoints=s.waypoints, population=s.population,
                        generations=generations, rng=np.random.default_rng(seed),
                        schedule=schedule, engine=engine)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["paper-30", "flank-30"])
def test_the_wavefront_schedule_evolves_exactly_the_paths_the_plain_loop_order_does(
        name: str) -> None:
    fast, plain = solver(name, "wavefront", engine="numpy"), solver(name, "sequential",
                                                                     engine="numpy")
    for a, b in zip([fast.initialize()] + [fast.step() for _ in range(25)],
                    [plain.initialize()] + [plain.step() for _ in range(25)], strict=True):
        np.testing.assert_array_equal(a.paths, b.paths)
        # the distance products of different batch shapes may round differently in BLAS
        np.testing.assert_allclose(a.metrics, b.metrics, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(fast.mu_cr, plain.mu_cr)
    np.testing.assert_array_equal(fast.mu_f, plain.mu_f)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_the_population_metrics_are_the_global_functions_of_its_paths(engine: str) -> None:
    jade = solver("paper-60", "wavefront", engine=engine)
    jade.initialize()
    for _ in range(10):
        pop = jade.step()
    np.testing.assert_allclose(pop.metrics, evaluate_paths(jade.problem, pop.paths),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_waypoints_stay_inside_their_boxes_of_the_external_restriction(engine: str) -> None:
    jade = solver("paper-60", "wavefront", engine=engine)
    jade.initialize()
    for _ in range(20):
        jade.step()
    enc = jade.encoded_generation(20)  # (N_w - 2, N_p, 3)
    assert np.all(enc >= jade.encoding.lower[:, None, :])
    assert np.all(enc <= jade.encoding.upper[:, None, :])


def test_the_same_seed_gives_a_byte_identical_result_whatever_the_global_random_state() -> None:
    np.random.seed(1)
    first = plan(SMALL).to_dict()
    np.random.seed(99)
    np.random.random(1000)
    second = plan(SMALL).to_dict()
    for doc in (first, second):
        doc.pop("elapsed_s")
    assert json.dumps(first) == json.dumps(second)


def test_different_seeds_give_different_paths() -> None:
    assert plan(SMALL).path != plan(SMALL.with_planner(seed=2)).path


def test_an_injected_generator_replaces_the_scenario_seed() -> None:
    a = plan(SMALL, rng=np.random.default_rng(5))
    b = plan(SMALL.with_planner(seed=5))
    assert a.path == b.path


def test_the_result_reports_the_global_functions_of_its_own_path() -> None:
    result = plan(SMALL)
    problem = Problem.from_scenario(SMALL)
    recomputed = evaluate_paths(problem, np.array([result.path]))[0]
    assert list(result.metrics.values()) == pytest.approx(recomputed.tolist(), rel=1e-12)
    assert result.path[0] == problem.start.tolist() and result.path[-1] == problem.goal.tolist()
    assert len(result.path) == SMALL.planner.waypoints


def test_the_result_never_gets_worse_than_a_path_the_run_already_found() -> None:
    result = plan(SMALL)
    violations = [h["violations"] for h in result.history]
    assert violations == sorted(violations, reverse=True)
    assert len(result.history) == 30 and result.history[-1]["generation"] == 30


def test_progress_is_reported_after_every_generation() -> None:
    seen: list[Progress] = []
    plan(SMALL, progress=seen.append)
    assert [p.generation for p in seen] == list(range(1, 31))
    assert {p.generations for p in seen} == {30}


def test_a_stop_request_returns_the_best_path_so_far() -> None:
    calls = iter(range(100))
    result = plan(SMALL, should_stop=lambda: next(calls) >= 5)
    assert result.stopped_early
    assert len(result.history) == 5


def test_convergence_generations_are_the_first_that_meet_each_level() -> None:
    result = plan(load_scenario(SCENARIOS / "paper-7.json"))
    c = result.convergence
    assert result.success
    assert c["constraints"] is not None and c["primary"] is not None and c["all"] is not None
    assert c["constraints"] <= c["primary"] <= c["all"]
    assert result.history[c["constraints"] - 1]["violations"] == 0
    if c["constraints"] > 1:
        assert result.history[c["constraints"] - 2]["violations"] > 0


def test_the_result_document_round_trips() -> None:
    result = plan(SMALL)
    again = PlanResult.from_dict(json.loads(result.to_json()))
    assert again.to_dict() == result.to_dict()


def test_an_unknown_algorithm_is_rejected_naming_the_field() -> None:
    with pytest.raises(ScenarioError, match=r"planner\.algorithm: unknown algorithm 'nope'"):
        plan(SMALL.with_planner(algorithm="nope"))


def test_donors_differ_from_each_other_and_from_their_target() -> None:
    rng = np.random.default_rng(0)
    r1, r2 = distinct_donors(rng.random((2000, 5)), rng.random((2000, 5)))
    j = np.arange(5)
    assert np.all(r1 != j) and np.all(r2 != j) and np.all(r1 != r2)
    assert set(np.unique(r1)) == set(range(5)) == set(np.unique(r2))


def test_jade_cr_lies_in_0_1_and_f_in_0_exclusive_to_1() -> None:
    rng = np.random.default_rng(0)
    cr, f = jade_parameters(np.full(50, 0.5), np.full(50, 0.05), rng.standard_normal((50, 200)),
                            1.0 - rng.random((50, 200)))
    assert cr.min() >= 0 and cr.max() <= 1
    assert f.min() > 0 and f.max() == 1.0


def test_f_is_the_cauchy_redrawn_while_not_positive() -> None:
    rng = np.random.default_rng(0)
    mu = 0.3
    _, f = jade_parameters(np.full(1, 0.5), np.full(1, mu), np.zeros((1, 200_000)),
                           1.0 - rng.random((1, 200_000)))
    rejection = mu + 0.1 * rng.standard_cauchy(2_000_000)
    rejection = np.minimum(rejection[rejection > 0][:200_000], 1.0)
    for q in (0.1, 0.25, 0.5, 0.75, 0.9):
        assert np.quantile(f, q) == pytest.approx(np.quantile(rejection, q), abs=4e-3)


def test_cr_is_the_normal_around_mu_clipped_to_0_1() -> None:
    cr, _ = jade_parameters(np.array([0.95]), np.array([0.5]), np.array([[-1.0, 0.0, 1.0]]),
                            np.full((1, 3), 0.5))
    assert cr.tolist() == [[pytest.approx(0.85), 0.95, 1.0]]


def test_the_run_loop_works_with_any_stepping_optimizer() -> None:
    jade = solver("paper-7", "wavefront", generations=5)
    outcome = run(Generational(jade, jade.problem, Preferences()), MaxGenerations(5))
    assert outcome.generations_run == 5 and len(outcome.history) == 5
    assert outcome.stopped_by == "generations"
