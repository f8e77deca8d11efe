"""What every planner shares: the optimiser protocol, the run loop that keeps the best path over
all generations (SPEC §2.11), the per-generation history, progress and early stop."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import (
    F1,
    F2,
    F3,
    F4,
    G1,
    Preferences,
    Problem,
    evaluate_paths,
    meets,
    metrics_dict,
    select_final,
)
from gcs_planner.result import Progress

FloatArray = NDArray[np.float64]
ProgressCallback = Callable[[Progress], None]
StopCallback = Callable[[], bool]


@dataclass
class Population:
    """Whole Cartesian paths (P, N_w, 3), start and goal included, and their global
    evaluation (P, 8)."""

    paths: FloatArray
    metrics: FloatArray


class PathOptimizer(Protocol):
    """An algorithm stepped one generation at a time (like scipy's DifferentialEvolutionSolver)."""

    def initialize(self) -> Population:
        """Draw and evaluate the initial population."""
        ...

    def step(self) -> Population:
        """Run one generation; return the population it leaves."""
        ...


@dataclass
class RunOutcome:
    best_path: FloatArray  # (N_w, 3)
    best_metrics: FloatArray  # (8,), the global evaluation of best_path
    history: list[dict[str, float]]
    convergence: dict[str, int | None]
    generations_run: int
    elapsed_s: float
    stopped_early: bool


def history_entry(generation: int, metrics: FloatArray) -> dict[str, float]:
    """One row of a result's ``history`` (SPEC §3): the kept path's metrics (8,) after
    ``generation``."""
    return {
        "generation": generation,
        "path_length_ratio": float(metrics[F1]),
        "kill": float(metrics[F2]),
        "radar": float(metrics[F3]),
        "altitude": float(metrics[F4]),
        "violations": int(metrics[G1:].sum()),
    }


def run_optimizer(optimizer: PathOptimizer, problem: Problem, prefs: Preferences,
                  generations: int, *, progress: ProgressCallback | None = None,
                  should_stop: StopCallback | None = None,
                  generation_offset: int = 0, total_generations: int | None = None,
                  clock: Callable[[], float] = time.perf_counter) -> RunOutcome:
    """Run ``generations`` generations and keep the best path ever selected (SPEC §2.11): the
    initial population competes too, and a newcomer replaces the kept path only when the rule
    picks it over the kept one, so a run that found a successful path returns one. The
    convergence generations G_c, G_s, G_t follow the paper's own selection (§II.C, no success
    first), kept over the generations alike; history and progress follow the returned path."""
    t0 = clock()
    pop = optimizer.initialize()
    k = select_final(pop.metrics, prefs)
    best_path, best_metrics = pop.paths[k].copy(), pop.metrics[k].copy()
    paper_metrics = pop.metrics[select_final(pop.metrics)].copy()
    history: list[dict[str, float]] = []
    hits: dict[str, int | None] = {"constraints": None, "primary": None, "all": None}
    stopped = False
    run = 0
    for generation in range(1, generations + 1):
        if should_stop is not None and should_stop():
            stopped = True
            break
        pop = optimizer.step()
        run = generation
        k = select_final(np.vstack([best_metrics[None, :], pop.metrics]), prefs)
        if k > 0:
            best_path, best_metrics = pop.paths[k - 1].copy(), pop.metrics[k - 1].copy()
        k = select_final(np.vstack([paper_metrics[None, :], pop.metrics]))
        if k > 0:
            paper_metrics = pop.metrics[k - 1].copy()
        for name, hit in zip(("constraints", "primary", "all"), meets(paper_metrics, prefs),
                             strict=True):
            if hit and hits[name] is None:
                hits[name] = generation
        history.append(history_entry(generation + generation_offset, best_metrics))
        if progress is not None:
            c, _, a = meets(best_metrics, prefs)
            progress(Progress(
                generation=generation + generation_offset,
                generations=total_generations or generations,
                metrics=metrics_dict(best_metrics),
                success=bool(a),
                feasible=bool(c),
                elapsed_s=clock() - t0,
            ))
    # report the global functions recomputed on the kept path itself (SPEC §3)
    final = evaluate_paths(problem, best_path[None])[0]
    return RunOutcome(best_path, final, history, hits, run, clock() - t0, stopped)
