"""Seeded separate-jade runs are kept as regression fixtures, and the registry runs the very solver
that one steps by hand.

The fixtures (``fixtures/separate_jade/*.json`` beside this file) hold a run's path, fixed points,
metrics, convergence generations and history. A run on any machine must give them again: integers
(violation counts, generations) exactly, floats within ``RTOL`` relative and ``ATOL`` absolute.
Floats are not compared bit for bit because the last bits of a sum depend on the machine (the
BLAS kernel that OpenBLAS picks for the CPU computes the Shekel heights' matrix product); such
differences are about 1e-16 relative and stay far below ``RTOL`` through 100 generations, while
any change of a decision (one waypoint kept instead of another) moves the path by far more than
``ATOL``. A change that is meant to change the numbers regenerates the fixtures with one command:

    make fixtures

(that is, ``python -m pytest tests/planners/test_plus_keeps_separate_jade.py
--regenerate-fixtures``), and the diff of the JSON files goes into the same commit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from repo_paths import scenario_file

from gcs_planner import load_scenario, plan
from gcs_planner.encoding import make_encoding
from gcs_planner.evaluation import Problem, evaluate_paths, metrics_dict, select_final
from gcs_planner.planners.separate_jade import SeparateJADE
from gcs_planner.scenario import Scenario

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "separate_jade"
#: relative tolerance on floats: rounding differs in the last bits only (see the docstring)
RTOL = 1e-9
#: absolute tolerance, in the units of each number (scenario units, probabilities): for values
#: that are zero on one machine and a rounding residue on another
ATOL = 1e-12
#: the parts of a result document that a fixture keeps
KEPT = ("path", "fixed_points", "metrics", "convergence", "history")

#: (scenario, seed): a paper benchmark, a cylinder-zone benchmark, and a crowded start that
#: splits the route at an intermediate fixed point into two legs
RUNS = [("paper-60", 3), ("flank-30", 1), ("crowded-start", 3)]


def seeded(name: str, seed: int) -> Scenario:
    return load_scenario(scenario_file(name)).with_planner(algorithm="separate-jade", seed=seed)


def fixture_file(name: str, seed: int) -> Path:
    return FIXTURES / f"{name}-seed{seed}.json"


def run_document(name: str, seed: int) -> dict[str, Any]:
    doc = plan(seeded(name, seed)).to_dict()
    return {"scenario": name, "seed": seed, "algorithm": "separate-jade",
            **{key: doc[key] for key in KEPT}}


def format_fixture(doc: dict[str, Any]) -> str:
    """JSON with one line per path point and per history entry (readable diffs); floats as
    Python's repr, which reads back to the same float."""
    parts = []
    for key, value in doc.items():
        if isinstance(value, list) and value:
            rows = ",\n".join(f"  {json.dumps(row)}" for row in value)
            parts.append(f" {json.dumps(key)}: [\n{rows}\n ]")
        else:
            parts.append(f" {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def assert_matches(actual: Any, expected: Any, where: str = "") -> None:
    """``actual`` is ``expected``: the same keys and lengths, equal integers, booleans, strings
    and nulls, floats within RTOL / ATOL (numpy.testing.assert_allclose, which names the worst
    element)."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict), f"{where}: {actual!r} is not an object"
        assert sorted(actual) == sorted(expected), f"{where}: keys differ"
        for key in expected:
            assert_matches(actual[key], expected[key], f"{where}.{key}" if where else key)
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), \
            f"{where}: {len(actual)} items instead of {len(expected)}"
        if expected and all(isinstance(v, float) for v in np.ravel(expected)):
            np.testing.assert_allclose(np.asarray(actual, dtype=float), np.asarray(expected),
                                       rtol=RTOL, atol=ATOL, err_msg=where)
        else:
            for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
                assert_matches(a, e, f"{where}[{i}]")
    elif isinstance(expected, float) and not isinstance(actual, bool | str | None):
        assert isinstance(actual, int | float), f"{where}: {actual!r} is not a number"
        assert math.isclose(actual, expected, rel_tol=RTOL, abs_tol=ATOL), \
            f"{where}: {actual!r} != {expected!r} (rtol {RTOL}, atol {ATOL})"
    else:  # integers, booleans, strings, null: exactly, and of the same type
        assert type(actual) is type(expected) and actual == expected, \
            f"{where}: {actual!r} != {expected!r}"


@pytest.mark.parametrize(("name", "seed"), RUNS)
def test_a_seeded_separate_jade_run_gives_its_recorded_path_metrics_and_history(
        name: str, seed: int, request: pytest.FixtureRequest) -> None:
    doc = run_document(name, seed)
    path = fixture_file(name, seed)
    if request.config.getoption("--regenerate-fixtures"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(format_fixture(doc), encoding="utf-8")
        pytest.skip(f"regenerated {path.relative_to(Path(__file__).resolve().parents[2])}")
    assert path.exists(), f"no fixture {path}: run `make fixtures`"
    assert_matches(doc, json.loads(path.read_text(encoding="utf-8")))


def test_the_comparison_takes_rounding_but_not_a_changed_number_or_count() -> None:
    recorded = {"path": [[0.5, 0.5, 0.1], [1.0, 2.0, 0.0]], "metrics": {"kill": 0.0, "n": 3}}
    assert_matches({"path": [[0.5 * (1 + 1e-14), 0.5, 0.1], [1.0, 2.0, 1e-15]],
                    "metrics": {"kill": 1e-16, "n": 3}}, recorded)
    for changed in ({"path": [[0.5, 0.5, 0.1 + 1e-6], [1.0, 2.0, 0.0]], "metrics": {"kill": 0.0,
                                                                                   "n": 3}},
                    {"path": recorded["path"], "metrics": {"kill": 0.0, "n": 4}},
                    {"path": recorded["path"], "metrics": {"kill": 0.0, "n": 3.0}},
                    {"path": recorded["path"][:1], "metrics": {"kill": 0.0, "n": 3}}):
        with pytest.raises(AssertionError):
            assert_matches(changed, recorded)


def test_the_registrys_separate_jade_is_a_directly_stepped_solver_with_the_scenarios_settings(
        ) -> None:
    """plan() with ``separate-jade`` returns the best path over all generations (SPEC §2.11) of a
    SeparateJADE built from the scenario's planner settings and seeded with its seed."""
    scenario = seeded("paper-60", 3).with_planner(generations=40)
    settings = scenario.planner
    result = plan(scenario)

    problem = Problem.from_scenario(scenario)
    encoding = make_encoding(settings.coordinates, problem.start, problem.goal, problem.bounds,
                             settings.waypoints)
    solver = SeparateJADE(problem, encoding, n_waypoints=settings.waypoints,
                          population=settings.population, generations=settings.generations,
                          rng=np.random.default_rng(settings.seed))
    population = solver.initialize()
    k = select_final(population.metrics)
    kept, kept_metrics = population.paths[k], population.metrics[k]
    for _ in range(settings.generations):
        population = solver.step()
        k = select_final(np.vstack([kept_metrics[None], population.metrics]))
        if k > 0:  # a newcomer wins only when the rule picks it over the kept path
            kept, kept_metrics = population.paths[k - 1], population.metrics[k - 1]

    assert result.parameters["generations"] == settings.generations == len(result.history)
    assert result.fixed_points == []
    assert_matches(result.path, kept.tolist(), "path")
    assert_matches(result.metrics, metrics_dict(evaluate_paths(problem, kept[None])[0]),
                   "metrics")
