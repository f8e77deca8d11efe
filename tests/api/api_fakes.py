"""Stand-in planners for the service tests, loaded by the worker processes through
GCS_PLAN_FUNCTION / Settings.plan_function (``api_fakes:fake_plan``).

The scenario's name says how to behave: ``fake`` (fast), ``slow-S`` (S seconds a generation),
``fail`` (a PlanningError), ``crash`` (the worker process dies), ``stubborn-S`` (ignores
should_stop, S seconds a generation)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from gcs_planner.errors import PlanningError
from gcs_planner.result import PlanResult, Progress
from gcs_planner.scenario import Scenario

METRICS = {"path_length_ratio": 1.01, "kill": 0.0, "radar": 3.0, "altitude": 0.1,
           "turn_violations": 0, "slope_violations": 0, "terrain_violations": 0,
           "map_violations": 0}


def _delay(name: str) -> float:
    kind, _, value = name.partition("-")
    if kind not in ("slow", "stubborn"):
        return 0.0
    try:
        return float(value)
    except ValueError:
        return 0.0


def fake_plan(scenario: Scenario, *, progress: Callable[[Progress], None] | None = None,
              should_stop: Callable[[], bool] | None = None) -> PlanResult:
    name = scenario.name
    if name == "fail":
        raise PlanningError("the fake planner was told to fail")
    if name == "crash":
        os._exit(3)
    stubborn = name.startswith("stubborn")
    delay = _delay(name)
    generations = scenario.planner.generations
    started = time.monotonic()
    stopped = False
    done = 0
    for generation in range(1, generations + 1):
        if should_stop is not None and should_stop() and not stubborn:
            stopped = True
            break
        if delay:
            time.sleep(delay)
        done = generation
        if progress is not None:
            progress(Progress(generation=generation, generations=generations,
                              metrics=dict(METRICS, radar=3.0 + 1.0 / generation),
                              success=True, feasible=True,
                              elapsed_s=time.monotonic() - started))
    (x0, y0, *_), (x1, y1, *_) = scenario.start, scenario.goal
    n = scenario.planner.waypoints
    path = [[x0 + (x1 - x0) * k / (n - 1), y0 + (y1 - y0) * k / (n - 1), 1.3]
            for k in range(n)]
    return PlanResult(
        scenario=scenario, algorithm="fake", seed=scenario.planner.seed,
        parameters={"waypoints": n, "dividing_points": scenario.planner.dividing_points,
                    "population": scenario.planner.population, "generations": generations},
        success=True, feasible=True, path=path, fixed_points=[], metrics=dict(METRICS),
        convergence={"constraints": 1, "primary": 1, "all": 1},
        history=[{"generation": g, "path_length_ratio": 1.01, "kill": 0.0, "radar": 3.0,
                  "altitude": 0.1, "violations": 0} for g in range(1, done + 1)],
        elapsed_s=time.monotonic() - started, stopped_early=stopped,
    )
