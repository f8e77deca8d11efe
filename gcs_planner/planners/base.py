"""What every planner shares, kept apart as pymoo keeps problem, algorithm and termination:

- :class:`Solver`: an algorithm stepped one unit of work at a time (as scipy's
  ``DifferentialEvolutionSolver``), with the :class:`Selection` that keeps its best path over all
  steps. :class:`Generational` makes a solver of any :class:`PathOptimizer` (one generation per
  step, the best path chosen by SPEC §2.11, :class:`FinalSelection`).
- :class:`Termination`: when to stop (and when to restart), from the run's state alone:
  :class:`MaxGenerations`, :class:`Requested`, :class:`TimeBudget`, :class:`Patience`,
  combined by :class:`AnyOf`.
- :func:`run`: the loop that drives a solver until its termination says stop, then polishes,
  and records the per-generation history and convergence and reports progress.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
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
    meets_one,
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
    evaluation (P, 8); ``fixed``: the indices of the fixed points (vias, IFs) in the paths."""

    paths: FloatArray
    metrics: FloatArray
    fixed: tuple[int, ...] = ()


class PathOptimizer(Protocol):
    """An algorithm stepped one generation at a time (like scipy's DifferentialEvolutionSolver)."""

    def initialize(self) -> Population:
        """Draw and evaluate the initial population."""
        ...

    def step(self) -> Population:
        """Run one generation; return the population it leaves."""
        ...


class Selection(Protocol):
    """Keeps the best path over all steps of a run (SPEC §2.11 for the paper's planners)."""

    @property
    def path(self) -> FloatArray:
        """(N_w, 3) the kept path."""
        ...

    @property
    def metrics(self) -> FloatArray:
        """(8,) its global evaluation."""
        ...

    @property
    def fixed(self) -> tuple[int, ...]:
        """The indices of its fixed points."""
        ...

    def offer(self, pop: Population) -> bool:
        """Keep the best of ``pop`` if it beats the kept path; whether it did."""
        ...

    def meets(self) -> tuple[bool, bool, bool]:
        """Whether the kept path meets the constraints, also PLR and PKill, also every
        preference (SPEC §2.12, as this selection counts them)."""
        ...

    def converged(self) -> tuple[bool, bool, bool]:
        """The same for the path behind the convergence generations G_c, G_s, G_t."""
        ...


class FinalSelection:
    """SPEC §2.11: a newcomer replaces the kept path only when ``select_final`` (successes
    first) picks it over the kept one (ties keep the kept path). The convergence generations
    G_c, G_s, G_t follow the paper's own selection (§II.C, no success first), kept over the
    generations alike."""

    def __init__(self, prefs: Preferences) -> None:
        self.prefs = prefs
        self.path = np.zeros((0, 3))
        self.metrics = np.zeros(0)
        self.fixed: tuple[int, ...] = ()
        self._paper = np.zeros(0)  # the metrics of the path §II.C keeps

    def offer(self, pop: Population) -> bool:
        if self.path.size == 0:
            k = select_final(pop.metrics, self.prefs)
            self._paper = pop.metrics[select_final(pop.metrics)].copy()
        else:
            j = select_final(np.concatenate([self._paper[None, :], pop.metrics])) - 1
            if j >= 0:
                self._paper = pop.metrics[j].copy()
            k = select_final(np.concatenate([self.metrics[None, :], pop.metrics]),
                             self.prefs) - 1
            if k < 0:
                return False
        self.path, self.metrics, self.fixed = pop.paths[k].copy(), pop.metrics[k].copy(), pop.fixed
        return True

    def meets(self) -> tuple[bool, bool, bool]:
        return meets_one(self.metrics, self.prefs)

    def converged(self) -> tuple[bool, bool, bool]:
        return meets_one(self._paper, self.prefs)


class Solver(Protocol):
    """What :func:`run` drives: an algorithm stepped one unit of work at a time."""

    @property
    def selection(self) -> Selection:
        """Keeps the best path over all steps."""
        ...

    @property
    def generation(self) -> int:
        """Generations completed so far (a step may run none: separate-jade-plus's seeds)."""
        ...

    @property
    def records_initial(self) -> bool:
        """Record the state after the steps of generation 0 in the history."""
        ...

    def initialize(self) -> Population:
        """The initial population (the first step)."""
        ...

    def step(self) -> Population:
        """One more unit of work; the population it leaves."""
        ...

    def finished(self) -> str | None:
        """Why there is nothing more to do (the run stops), or None."""
        ...

    def restart(self) -> None:
        """Start the populations afresh around the kept path (asked for by a termination)."""
        ...

    def polish(self) -> None:
        """Improve the kept path once the steps are over (offered to :attr:`selection`)."""
        ...

    def problem_for(self, path: FloatArray, fixed: tuple[int, ...]) -> Problem:
        """The problem ``path``, with fixed points at ``fixed``, is evaluated on."""
        ...


class Generational:
    """A :class:`PathOptimizer` as a :class:`Solver`: each step one generation, the best path
    by SPEC §2.11, no restart, no polish. ``problem`` exempts the paths' fixed points, at
    ``fixed``, from the terrain check already."""

    records_initial = False

    def __init__(self, optimizer: PathOptimizer, problem: Problem, prefs: Preferences, *,
                 fixed: tuple[int, ...] = ()) -> None:
        self.optimizer = optimizer
        self.problem = problem
        self.fixed = fixed
        self.selection = FinalSelection(prefs)
        self.generation = 0

    def initialize(self) -> Population:
        return replace(self.optimizer.initialize(), fixed=self.fixed)

    def step(self) -> Population:
        pop = self.optimizer.step()
        self.generation += 1
        return replace(pop, fixed=self.fixed)

    def finished(self) -> str | None:
        return None

    def restart(self) -> None:
        raise NotImplementedError("a generational optimizer does not restart")

    def polish(self) -> None:
        return None

    def problem_for(self, path: FloatArray, fixed: tuple[int, ...]) -> Problem:
        return self.problem


# -------------------------------------------------------------------------------------------
# terminations


@dataclass(frozen=True)
class RunState:
    """What a termination sees: the clock, the generations completed and the kept path."""

    now: float
    generation: int
    success: bool  # the kept path meets every preference (as the selection counts it)
    improved: bool = False  # the last step replaced the kept path


class Termination(Protocol):
    """Decides, from the run's state, when a run stops (pymoo's termination objects)."""

    def start(self, t0: float) -> None:
        """The run's clock starts at ``t0`` (the plan's start, so budgets cover all of it)."""
        ...

    def before_step(self, state: RunState) -> str | None:
        """A reason to stop before the next step, or None."""
        ...

    def after_step(self, state: RunState) -> str | None:
        """After a step: ``"restart"``, a reason to stop, or None."""
        ...


class Criterion:
    """A termination that never says anything: the base of the criteria below, each of which
    overrides what it looks at."""

    def start(self, t0: float) -> None:
        return None

    def before_step(self, state: RunState) -> str | None:
        return None

    def after_step(self, state: RunState) -> str | None:
        return None


class MaxGenerations(Criterion):
    """Stop after ``generations`` generations (``"generations"``)."""

    def __init__(self, generations: int) -> None:
        self.generations = generations

    def before_step(self, state: RunState) -> str | None:
        return "generations" if state.generation >= self.generations else None


class Requested(Criterion):
    """Stop when ``should_stop()`` answers true (``"request"``), polled before every step."""

    def __init__(self, should_stop: StopCallback) -> None:
        self.should_stop = should_stop

    def before_step(self, state: RunState) -> str | None:
        return "request" if self.should_stop() else None


class TimeBudget(Criterion):
    """An anytime wall-clock budget (``"budget"``) of ``budget_s`` from the run's start: no step
    begins past ``budget_s`` less a reserve (``reserve_share`` of it, at most ``reserve_s``)
    kept for what follows the steps (polish, the dense check), except that while the kept path
    does not succeed the steps go on up to ``rescue_s`` from the start."""

    def __init__(self, budget_s: float, *, reserve_share: float = 0.0, reserve_s: float = 0.0,
                 rescue_s: float = 0.0) -> None:
        self.budget_s = budget_s
        self.reserve = min(reserve_share * budget_s, reserve_s)
        self.rescue_s = max(budget_s, rescue_s)
        self.deadline = self.rescue = float("inf")

    def start(self, t0: float) -> None:
        self.deadline = t0 + self.budget_s - self.reserve
        self.rescue = t0 + self.rescue_s

    def before_step(self, state: RunState) -> str | None:
        if state.now > self.deadline and (state.success or state.now > self.rescue):
            return "budget"
        return None


class Patience(Criterion):
    """After ``patience`` generations without a better kept path, restart (up to ``restarts``
    times), then stop (``"stall"``). Steps that run no generation do not count."""

    def __init__(self, patience: int, restarts: int) -> None:
        self.patience = patience
        self.restarts = restarts
        self.restarted = 0
        self._stalled = 0
        self._generation = 0

    def start(self, t0: float) -> None:
        self.restarted = self._stalled = self._generation = 0

    def after_step(self, state: RunState) -> str | None:
        if state.generation == self._generation:
            return None
        self._generation = state.generation
        self._stalled = 0 if state.improved else self._stalled + 1
        if self._stalled < self.patience:
            return None
        if self.restarted >= self.restarts:
            return "stall"
        self.restarted += 1
        self._stalled = 0
        return "restart"


class AnyOf:
    """The first of ``parts`` that has a verdict."""

    def __init__(self, *parts: Termination) -> None:
        self.parts = parts

    def start(self, t0: float) -> None:
        for part in self.parts:
            part.start(t0)

    def before_step(self, state: RunState) -> str | None:
        for part in self.parts:
            reason = part.before_step(state)
            if reason is not None:
                return reason
        return None

    def after_step(self, state: RunState) -> str | None:
        for part in self.parts:
            verdict = part.after_step(state)
            if verdict is not None:
                return verdict
        return None


# -------------------------------------------------------------------------------------------
# the run loop


@dataclass
class RunOutcome:
    best_path: FloatArray  # (N_w, 3)
    best_metrics: FloatArray  # (8,), the global evaluation of best_path
    fixed: tuple[int, ...]  # indices of its fixed points
    history: list[dict[str, float]]
    convergence: dict[str, int | None]
    generations_run: int
    restarts: int
    #: why the steps ended: "generations", "budget", "stall", "request" or the solver's reason
    stopped_by: str
    initial_s: float  # the steps of generation 0 (the initial population, seeds)
    steps_s: float  # the later steps
    elapsed_s: float  # the whole run, polish included

    @property
    def stopped_early(self) -> bool:
        """Only a stop request ends a run early; a budget ending one is the plan."""
        return self.stopped_by == "request"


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


def run(solver: Solver, termination: Termination, *, progress: ProgressCallback | None = None,
        total_generations: int | None = None, started: float | None = None,
        clock: Callable[[], float] = time.perf_counter) -> RunOutcome:
    """Drive ``solver`` until it is finished or ``termination`` ends it, then polish. The
    initial population competes for the kept path too. After every generation the kept path's
    metrics go into the history and the convergence generations (G_c, G_s, G_t: the first
    generation whose path, as :meth:`Selection.converged` keeps it, meets the constraints /
    also PLR and PKill / also every preference; 1-based as SPEC §2.12 counts them, so the
    initial population's row, generation 0, sets none: a run whose steps end before
    generation 1 has none), and ``progress`` is called with
    ``total_generations`` as the planned count. ``started``: the clock reading the budget counts
    from (default: now)."""
    t0 = clock() if started is None else started
    termination.start(t0)
    t_run = clock()
    selection = solver.selection
    selection.offer(solver.initialize())
    history: list[dict[str, float]] = []
    hits: dict[str, int | None] = {"constraints": None, "primary": None, "all": None}

    def record(generation: int) -> None:
        for name, hit in zip(hits, selection.converged(), strict=True):
            if hit and hits[name] is None and generation >= 1:  # 1-based (SPEC §2.12)
                hits[name] = generation
        history.append(history_entry(generation, selection.metrics))

    initial_pending = solver.records_initial
    initial_s: float | None = None
    restarts = 0
    stopped_by = ""
    while True:
        state = RunState(clock(), solver.generation, selection.meets()[2])
        reason = solver.finished() or termination.before_step(state)
        if reason is not None:
            stopped_by = reason
            break
        before = solver.generation
        pop = solver.step()
        if solver.generation > before and initial_s is None:
            initial_s = clock() - t_run
        if initial_pending and solver.generation > 0:
            record(0)
            initial_pending = False
        improved = selection.offer(pop)
        if solver.generation > before:
            record(solver.generation)
            if progress is not None:
                constraints, _, success = selection.meets()
                progress(Progress(
                    generation=solver.generation,
                    generations=total_generations or solver.generation,
                    metrics=metrics_dict(selection.metrics),
                    success=success,
                    feasible=constraints,
                    elapsed_s=clock() - t0,
                    path=selection.path.tolist(),
                ))
        verdict = termination.after_step(RunState(clock(), solver.generation,
                                                  selection.meets()[2], improved))
        if verdict == "restart":
            restarts += 1
            solver.restart()
        elif verdict is not None:
            stopped_by = verdict
            break
    if initial_pending:
        record(0)
    t_steps = clock()
    if initial_s is None:
        initial_s = t_steps - t_run
    solver.polish()
    # report the global functions recomputed on the kept path itself (SPEC §3)
    path = selection.path
    final = evaluate_paths(solver.problem_for(path, selection.fixed), path[None])[0]
    return RunOutcome(path, final, selection.fixed, history, hits, solver.generation, restarts,
                      stopped_by, initial_s, t_steps - t_run - initial_s, clock() - t_run)
