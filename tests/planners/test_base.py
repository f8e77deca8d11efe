"""The run loop and the terminations, driven by a scripted solver and a fake clock."""

from __future__ import annotations

import numpy as np

from gcs_planner.evaluation import Preferences, Problem
from gcs_planner.planners.base import (
    AnyOf,
    FinalSelection,
    MaxGenerations,
    Patience,
    Population,
    Requested,
    RunState,
    TimeBudget,
    run,
)

SUCCESS = [1.1, 0, 1.0, 0.1, 0, 0, 0, 0]
FEASIBLE_LONG = [1.6, 0, 1.0, 0.1, 0, 0, 0, 0]
BROKEN = [1.0, 0, 1.0, 0.1, 2, 0, 0, 0]


def pop(*rows: list[float]) -> Population:
    metrics = np.array(rows, dtype=np.float64)
    paths = np.tile([[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [1.0, 0.0, 0.5]], (len(rows), 1, 1))
    paths[:, 1, 1] = metrics[:, 0]  # tells the paths apart
    return Population(paths, metrics)


class Scripted:
    """A solver whose steps return the populations of ``script``: (generations the step runs,
    population); ``records_initial`` as given."""

    def __init__(self, script: list[tuple[int, Population]], *, records_initial: bool = False,
                 clock: list[float] | None = None, tick: float = 0.0) -> None:
        self.script = list(script)
        self.selection = FinalSelection(Preferences())
        self.generation = 0
        self.records_initial = records_initial
        self.restarts = 0
        self.polished = False
        self.clock, self.tick = clock, tick

    def initialize(self) -> Population:
        return pop(BROKEN)

    def step(self) -> Population:
        if self.clock is not None:
            self.clock[0] += self.tick
        runs, population = self.script.pop(0)
        self.generation += runs
        return population

    def finished(self) -> str | None:
        return None if self.script else "script over"

    def restart(self) -> None:
        self.restarts += 1

    def polish(self) -> None:
        self.polished = True

    def problem_for(self, path: np.ndarray, fixed: tuple[int, ...]) -> Problem:
        return PROBLEM


def flat_problem() -> Problem:
    from gcs_planner.scenario import Scenario

    doc = {"bounds": {"x": [0, 10], "y": [0, 10]}, "terrain": {"kind": "flat", "height": 0.0},
           "start": [0.0, 0.0, 0.5], "goal": [1.0, 0.0, 0.5]}
    return Problem.from_scenario(Scenario.from_dict(doc))


PROBLEM = flat_problem()


def test_the_kept_path_is_replaced_only_when_the_final_selection_picks_the_newcomer() -> None:
    selection = FinalSelection(Preferences())
    assert selection.offer(pop(BROKEN))
    assert selection.offer(pop(FEASIBLE_LONG, BROKEN))
    assert not selection.offer(pop(FEASIBLE_LONG))  # a tie keeps the kept path
    assert selection.offer(pop(SUCCESS))
    assert selection.metrics.tolist() == SUCCESS
    assert selection.meets() == (True, True, True)


def test_every_generation_is_recorded_and_the_run_ends_at_the_generation_limit() -> None:
    solver = Scripted([(1, pop(BROKEN)), (1, pop(FEASIBLE_LONG)), (1, pop(SUCCESS)),
                       (1, pop(SUCCESS))])
    outcome = run(solver, MaxGenerations(3))
    assert [h["generation"] for h in outcome.history] == [1, 2, 3]
    assert outcome.convergence == {"constraints": 2, "primary": 3, "all": 3}
    assert outcome.stopped_by == "generations" and not outcome.stopped_early
    assert solver.polished


def test_steps_of_generation_0_make_one_history_row_with_the_state_at_their_end() -> None:
    solver = Scripted([(0, pop(FEASIBLE_LONG)), (0, pop(SUCCESS)), (1, pop(SUCCESS))],
                      records_initial=True)
    outcome = run(solver, MaxGenerations(5))
    assert [h["generation"] for h in outcome.history] == [0, 1]
    assert outcome.history[0]["path_length_ratio"] == 1.1
    # generations count from 1 (SPEC §2.12): the seeds' success shows at the first generation
    assert outcome.convergence == {"constraints": 1, "primary": 1, "all": 1}
    assert outcome.stopped_by == "script over"


def test_a_run_that_ends_before_its_first_generation_has_no_convergence_generation() -> None:
    solver = Scripted([(0, pop(FEASIBLE_LONG)), (0, pop(SUCCESS))], records_initial=True)
    outcome = run(solver, MaxGenerations(5))
    assert outcome.generations_run == 0
    assert [h["generation"] for h in outcome.history] == [0]
    assert outcome.convergence == {"constraints": None, "primary": None, "all": None}


def test_patience_restarts_after_stalled_generations_then_stops_at_the_next_stall() -> None:
    script = [(0, pop(SUCCESS))] + [(1, pop(BROKEN))] * 10
    solver = Scripted(script)
    outcome = run(solver, Patience(patience=2, restarts=1))
    assert solver.restarts == outcome.restarts == 1
    assert outcome.generations_run == 4 and outcome.stopped_by == "stall"


def test_a_generation_that_improves_the_kept_path_resets_the_patience() -> None:
    patience = Patience(patience=2, restarts=0)
    patience.start(0.0)
    verdicts = [patience.after_step(RunState(0.0, g, False, improved))
                for g, improved in [(1, False), (1, False), (2, True), (3, False), (4, False)]]
    assert verdicts == [None, None, None, None, "stall"]


def test_the_budget_ends_a_successful_run_but_a_failing_one_goes_on_to_the_rescue_time() -> None:
    budget = TimeBudget(1.0, reserve_share=0.2, reserve_s=0.1, rescue_s=3.0)
    budget.start(10.0)
    assert budget.before_step(RunState(10.85, 1, True)) is None
    assert budget.before_step(RunState(10.95, 1, True)) == "budget"  # past 1 s - 0.1 s
    assert budget.before_step(RunState(12.9, 1, False)) is None
    assert budget.before_step(RunState(13.1, 1, False)) == "budget"


def test_the_run_loop_reads_the_injected_clock_for_the_budget() -> None:
    now = [0.0]
    solver = Scripted([(1, pop(SUCCESS))] * 20, clock=now, tick=0.25)
    outcome = run(solver, TimeBudget(1.0), clock=lambda: now[0])
    assert outcome.stopped_by == "budget"
    assert outcome.generations_run == 5  # the steps beginning at 0, 0.25, ..., 1.0


def test_a_stop_request_ends_the_run_before_the_next_step() -> None:
    solver = Scripted([(1, pop(SUCCESS))] * 10)
    outcome = run(solver, AnyOf(MaxGenerations(10), Requested(lambda: solver.generation >= 3)))
    assert outcome.generations_run == 3
    assert outcome.stopped_by == "request" and outcome.stopped_early
