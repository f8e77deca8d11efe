"""The planner registry: an :class:`Algorithm` builds a
:class:`~gcs_planner.planners.base.Solver` for a scenario's route (its fixed points) and the
:class:`~gcs_planner.planners.base.Termination` that ends its run. Algorithms that plan one leg
at a time register an optimizer factory (:func:`register`): the legs between fixed points are
planned together by ``JoinedLegs``, the best path kept by SPEC §2.11, for
``planner.generations`` generations. Planners register themselves here; ``gcs_planner.planners``
imports them all."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import Preferences, Problem
from gcs_planner.fixed_points import Route
from gcs_planner.planners.base import (
    AnyOf,
    Generational,
    MaxGenerations,
    PathOptimizer,
    Requested,
    Solver,
    StopCallback,
    Termination,
)
from gcs_planner.planners.legs import JoinedLegs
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


def get_algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except KeyError:
        known = ", ".join(sorted(ALGORITHMS))
        raise ScenarioError("planner.algorithm", f"unknown algorithm {name!r}; known: {known}") \
            from None
