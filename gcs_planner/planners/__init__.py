"""Planner registry and the one call that plans a scenario.

An :class:`Algorithm` builds a :class:`~gcs_planner.planners.base.Solver` for a scenario's
route (its fixed points) and the :class:`~gcs_planner.planners.base.Termination` that ends its
run; :func:`plan` runs the one with the other (:func:`~gcs_planner.planners.base.run`) and
reports the result. Algorithms that plan one leg at a time register an optimizer factory
(:func:`register`): the legs between fixed points are planned together by ``JoinedLegs``, the
best path kept by SPEC §2.11, for ``planner.generations`` generations."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs_planner.encoding import make_encoding
from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import Preferences, Problem, meets, metrics_dict
from gcs_planner.fixed_points import Route, plan_route
from gcs_planner.flyability import result_fields
from gcs_planner.planners.base import (
    AnyOf,
    Generational,
    MaxGenerations,
    PathOptimizer,
    Population,
    ProgressCallback,
    Requested,
    RunOutcome,
    Solver,
    StopCallback,
    Termination,
    run,
)
from gcs_planner.planners.legs import JoinedLegs
from gcs_planner.planners.separate_jade import SeparateJADE
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario

#: Builds an optimizer of one leg for (problem, scenario, rng).
OptimizerFactory = Callable[[Problem, Scenario, np.random.Generator], PathOptimizer]
#: Builds the solver of a whole route for (problem, route, scenario, rng).
SolverFactory = Callable[[Problem, Route, Scenario, np.random.Generator], Solver]
#: Builds the termination of a run for (scenario, should_stop).
TerminationFactory = Callable[[Scenario, StopCallback | None], Termination]


def generation_limit(scenario: Scenario, should_stop: StopCallback | None = None) -> Termination:
    """``planner.generations`` generations, or fewer when a stop is requested."""
    parts: list[Termination] = [MaxGenerations(scenario.planner.generations)]
    if should_stop is not None:
        parts.append(Requested(should_stop))
    return AnyOf(*parts)


@dataclass(frozen=True)
class Algorithm:
    name: str
    description: str
    solver: SolverFactory
    termination: TerminationFactory = generation_limit
    #: the optimizer of one leg, for algorithms planned leg by leg (None: the solver plans the
    #: whole route itself)
    factory: OptimizerFactory | None = None
    #: the result key under which the run's phases are reported (times, generations,
    #: restarts, what stopped it); None: not reported
    run_report: str | None = None


ALGORITHMS: dict[str, Algorithm] = {}


def legwise(factory: OptimizerFactory) -> SolverFactory:
    """The solver of a route planned leg by leg with ``factory``'s optimizers: one optimizer for
    a route of one leg; otherwise one per leg, each in its own rotated frame and encoding bounds
    with its share of N_w, joined at the fixed points."""

    def build(problem: Problem, route: Route, scenario: Scenario,
              rng: np.random.Generator) -> Solver:
        prefs = Preferences.from_scenario(scenario)
        if len(route.legs) == 1:
            return Generational(factory(problem, scenario, rng), problem, prefs)
        legs = [factory(leg, scenario.with_planner(waypoints=n), rng)
                for leg, n in zip(route.leg_problems(), route.legs, strict=True)]
        joined = JoinedLegs(route.problem, legs, backwards=route.backwards)
        return Generational(joined, route.problem, prefs, fixed=route.fixed_indices())

    return build


def register(name: str, description: str) -> Callable[[OptimizerFactory], OptimizerFactory]:
    """Decorator adding a leg-by-leg optimizer factory to :data:`ALGORITHMS` under ``name``."""

    def add(factory: OptimizerFactory) -> OptimizerFactory:
        ALGORITHMS[name] = Algorithm(name, description, legwise(factory), factory=factory)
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
         should_stop: StopCallback | None = None, rng: np.random.Generator | None = None,
         algorithm: Algorithm | None = None) -> PlanResult:
    """Plan ``scenario`` with its ``planner`` settings.

    ``rng`` defaults to ``numpy.random.default_rng(scenario.planner.seed)``; ``progress`` is
    called after every generation; ``should_stop`` is polled before every step and, when it
    answers true, the best path found so far is returned with ``stopped_early``.
    ``algorithm`` replaces the registry's ``planner.algorithm`` (e.g. separate-jade-plus with
    other settings, :func:`gcs_planner.planners.plus.algorithm`)."""
    t0 = time.perf_counter()
    settings = scenario.planner
    if algorithm is None:
        algorithm = get_algorithm(settings.algorithm)
    problem = Problem.from_scenario(scenario)
    prefs = Preferences.from_scenario(scenario)
    generator = np.random.default_rng(settings.seed) if rng is None else rng
    route = plan_route(scenario, problem)  # the vias, and the IFs a crowded start or goal needs
    route_s = time.perf_counter() - t0
    solver = algorithm.solver(problem, route, scenario, generator)
    outcome = run(solver, algorithm.termination(scenario, should_stop), progress=progress,
                  total_generations=settings.generations, started=t0)
    whole = solver.problem_for(outcome.best_path, outcome.fixed)
    constraints, _, success = meets(outcome.best_metrics, prefs)
    metrics = metrics_dict(outcome.best_metrics)
    # the dense check and flyable (SPEC §3); why no flyable path can exist leads the reasons
    safety = result_fields(scenario, whole, outcome.best_path, success=bool(success),
                           metrics=metrics, obstructions=route.obstructions)
    total_s = time.perf_counter() - t0
    return PlanResult(
        scenario=scenario,
        algorithm=algorithm.name,
        seed=settings.seed,
        parameters={
            "waypoints": len(outcome.best_path),
            "dividing_points": settings.dividing_points,
            "population": settings.population,
            # an algorithm that reports its run stops on its own (budget, stall): the
            # generations it ran; the others' planned count
            "generations": (outcome.generations_run if algorithm.run_report
                            else settings.generations),
        },
        success=bool(success),
        feasible=bool(constraints),
        path=outcome.best_path.tolist(),
        fixed_points=outcome.best_path[list(outcome.fixed)].tolist(),
        metrics=metrics,
        convergence=outcome.convergence,
        history=outcome.history,
        elapsed_s=total_s,
        stopped_early=outcome.stopped_early,
        **safety,
        extra=_run_report(algorithm, outcome, route_s, total_s),
    )


def _run_report(algorithm: Algorithm, outcome: RunOutcome, route_s: float,
                total_s: float) -> dict[str, object]:
    if algorithm.run_report is None:
        return {}
    return {algorithm.run_report: {
        "total_s": total_s, "route_s": route_s, "seed_s": outcome.initial_s,
        "evolution_s": outcome.steps_s, "generations_run": outcome.generations_run,
        "restarts": outcome.restarts, "stopped_by": outcome.stopped_by}}


__all__ = ["ALGORITHMS", "Algorithm", "PathOptimizer", "Population", "get_algorithm", "legwise",
           "plan", "register"]

# the paper's compared planners A-D register themselves on import, and so does the product's
from gcs_planner.planners import compared as _compared  # noqa: E402, F401
from gcs_planner.planners import plus as _plus  # noqa: E402, F401
