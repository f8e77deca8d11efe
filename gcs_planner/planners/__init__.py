"""The one call that plans a scenario, :func:`plan`, and the planners it knows: the registry
(:mod:`.registry`) holds the paper's planner, its compared planners A-D (:mod:`.compared`) and
separate-jade-plus (:mod:`.plus`); :func:`plan` runs the algorithm's solver under its
termination (:func:`~gcs_planner.planners.base.run`) and reports the result."""

from __future__ import annotations

import importlib
import time

import numpy as np

from gcs_planner.encoding import make_encoding
from gcs_planner.evaluation import Preferences, Problem, meets, metrics_dict
from gcs_planner.fixed_points import plan_route
from gcs_planner.flyability import result_fields
from gcs_planner.planners import compared as _compared  # noqa: F401  (registers A-D)
from gcs_planner.planners import plus as _plus  # noqa: F401  (registers separate-jade-plus)
from gcs_planner.planners.base import (
    PathOptimizer,
    Population,
    ProgressCallback,
    RunOutcome,
    StopCallback,
    run,
)
from gcs_planner.planners.registry import (
    ALGORITHMS,
    Algorithm,
    get_algorithm,
    legwise,
    register,
)
from gcs_planner.planners.separate_jade import SeparateJADE, load_kernels
from gcs_planner.result import PlanResult, dem_source
from gcs_planner.scenario import Scenario


@register("separate-jade", "the paper's planner: each waypoint evolved on its own with JADE")
def _separate_jade(problem: Problem, scenario: Scenario,
                   rng: np.random.Generator) -> PathOptimizer:
    s = scenario.planner
    encoding = make_encoding(s.coordinates, problem.start, problem.goal, problem.bounds,
                             s.waypoints)
    return SeparateJADE(problem, encoding, n_waypoints=s.waypoints, population=s.population,
                        generations=s.generations, rng=rng)


def plan(scenario: Scenario, *, progress: ProgressCallback | None = None,
         should_stop: StopCallback | None = None, rng: np.random.Generator | None = None,
         algorithm: Algorithm | None = None) -> PlanResult:
    """Plan ``scenario`` with its ``planner`` settings.

    ``rng`` defaults to ``numpy.random.default_rng(scenario.planner.seed)``; ``progress`` is
    called after every generation; ``should_stop`` is polled before every step and, when it
    answers true, the best path found so far is returned with ``stopped_early``.
    ``algorithm`` replaces the registry's ``planner.algorithm`` (e.g. separate-jade-plus with
    other settings, :func:`gcs_planner.planners.plus.algorithm`). The compiled kernels are
    loaded before the clock starts (once per process, :func:`.separate_jade.load_kernels`), so
    ``elapsed_s`` and a time budget count the planning only."""
    load_kernels()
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
        dem=dem_source(scenario),
        extra=_run_report(algorithm, outcome, route_s, total_s),
    )


def prepare_process() -> None:
    """Load, once per process, what a first plan would otherwise pay for: the compiled kernels
    (outside a plan's clock anyway) and the scipy modules of the free-space analysis that a
    crowded start or goal needs (about 0.4 s of imports, inside that plan's clock and budget).
    A long-lived worker calls it while it waits for its first job (``plan.prepare``)."""
    load_kernels()
    for module in ("scipy.ndimage", "scipy.sparse.csgraph"):  # fixed_points.space, .detour
        importlib.import_module(module)


#: A plan function may offer ``prepare()``: the service's workers call it once they are up.
plan.prepare = prepare_process  # type: ignore[attr-defined]


def _run_report(algorithm: Algorithm, outcome: RunOutcome, route_s: float,
                total_s: float) -> dict[str, object]:
    if algorithm.run_report is None:
        return {}
    return {algorithm.run_report: {
        "total_s": total_s, "route_s": route_s, "seed_s": outcome.initial_s,
        "evolution_s": outcome.steps_s, "generations_run": outcome.generations_run,
        "restarts": outcome.restarts, "stopped_by": outcome.stopped_by}}


__all__ = ["ALGORITHMS", "Algorithm", "PathOptimizer", "Population", "get_algorithm", "legwise",
           "plan", "prepare_process", "register"]
