"""Planner registry and the one call that plans a scenario."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs_planner.encoding import make_encoding
from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import Preferences, Problem, meets, metrics_dict
from gcs_planner.fixed_points import plan_route
from gcs_planner.planners.base import (
    PathOptimizer,
    Population,
    ProgressCallback,
    StopCallback,
    run_optimizer,
)
from gcs_planner.planners.legs import JoinedLegs
from gcs_planner.planners.separate_jade import SeparateJADE
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario
from gcs_planner.verification import verify_path

#: Builds an optimizer for (problem, scenario, rng).
OptimizerFactory = Callable[[Problem, Scenario, np.random.Generator], PathOptimizer]
#: Plans a whole scenario its own way: (scenario, progress=, should_stop=, rng=) -> PlanResult.
PlanDriver = Callable[..., PlanResult]


@dataclass(frozen=True)
class Algorithm:
    name: str
    description: str
    factory: OptimizerFactory
    #: when set, plan() hands the whole scenario to it instead of running ``factory``'s
    #: optimizer generation by generation
    driver: PlanDriver | None = None


ALGORITHMS: dict[str, Algorithm] = {}


def register(name: str, description: str, *, driver: PlanDriver | None = None,
             ) -> Callable[[OptimizerFactory], OptimizerFactory]:
    """Decorator adding an optimizer factory to :data:`ALGORITHMS` under ``name``."""

    def add(factory: OptimizerFactory) -> OptimizerFactory:
        ALGORITHMS[name] = Algorithm(name, description, factory, driver)
        return factory

    return add


@register("separate-jade", "the paper's planner: each waypoint evolved on its own with JADE")
def _separate_jade(problem: Problem, scenario: Scenario,
                   rng: np.random.Generator) -> PathOptimizer:
    s = scenario.planner
    encoding = make_encoding(s.coordinates, problem.start, problem.goal, problem.bounds,
                             s.waypoints)
    return SeparateJADE(problem, encoding, n_waypoints=s.waypoints, population=s.population,
                        generations=s.generations, rng=rng)


def get_algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except KeyError:
        known = ", ".join(sorted(ALGORITHMS))
        raise ScenarioError("planner.algorithm", f"unknown algorithm {name!r}; known: {known}") \
            from None


def plan(scenario: Scenario, *, progress: ProgressCallback | None = None,
         should_stop: StopCallback | None = None,
         rng: np.random.Generator | None = None) -> PlanResult:
    """Plan ``scenario`` with its ``planner`` settings.

    ``rng`` defaults to ``numpy.random.default_rng(scenario.planner.seed)``; ``progress`` is
    called after every generation; ``should_stop`` is polled before every generation and, when
    it answers true, the best path found so far is returned with ``stopped_early``."""
    t0 = time.perf_counter()
    settings = scenario.planner
    algorithm = get_algorithm(settings.algorithm)
    if algorithm.driver is not None:
        return algorithm.driver(scenario, progress=progress, should_stop=should_stop, rng=rng)
    problem = Problem.from_scenario(scenario)
    prefs = Preferences.from_scenario(scenario)
    generator = np.random.default_rng(settings.seed) if rng is None else rng
    route = plan_route(scenario, problem)  # the vias, and the IFs a crowded start or goal needs
    route_s = time.perf_counter() - t0
    optimizer: PathOptimizer
    if len(route.legs) == 1:
        optimizer = algorithm.factory(problem, scenario, generator)
    else:
        # each leg in its own rotated frame and encoding bounds, with its share of N_w
        problem = route.problem
        legs = [algorithm.factory(leg, scenario.with_planner(waypoints=n), generator)
                for leg, n in zip(route.leg_problems(), route.legs, strict=True)]
        optimizer = JoinedLegs(problem, legs, backwards=route.backwards)
    outcome = run_optimizer(optimizer, problem, prefs, settings.generations,
                            progress=progress, should_stop=should_stop)
    constraints, _, success = meets(outcome.best_metrics, prefs)
    return PlanResult(
        scenario=scenario,
        algorithm=algorithm.name,
        seed=settings.seed,
        parameters={
            "waypoints": route.n_waypoints,
            "dividing_points": settings.dividing_points,
            "population": settings.population,
            "generations": settings.generations,
        },
        success=bool(success),
        feasible=bool(constraints),
        path=outcome.best_path.tolist(),
        fixed_points=route.fixed_points.tolist(),
        metrics=metrics_dict(outcome.best_metrics),
        convergence=outcome.convergence,
        history=outcome.history,
        elapsed_s=route_s + outcome.elapsed_s,
        stopped_early=outcome.stopped_early,
        verification=verify_path(problem, outcome.best_path).to_dict(),
    )


__all__ = ["ALGORITHMS", "Algorithm", "PathOptimizer", "Population", "get_algorithm", "plan",
           "register"]

# the paper's compared planners A-D (issue 4) register themselves on import
from gcs_planner.planners import compared as _compared  # noqa: E402, F401
from gcs_planner.planners.plus import ALGORITHM as _PLUS  # noqa: E402
from gcs_planner.planners.plus import optimizer as _plus_optimizer  # noqa: E402
from gcs_planner.planners.plus import plan_plus as _plan_plus  # noqa: E402

register(_PLUS, "separate evolution seeded by a lattice search through free space, N_w chosen "
         "by a turn-aware shortcut, smoothing, restarts, a time budget; every path checked "
         "densely (issue 7)", driver=_plan_plus)(_plus_optimizer)
