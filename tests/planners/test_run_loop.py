"""The run loop keeps the best path over all generations (SPEC §2.11) and reports G_c, G_s, G_t
by the paper's per-generation selection."""

import numpy as np

from gcs_planner.evaluation import Preferences, Problem
from gcs_planner.planners.base import Generational, MaxGenerations, Population, RunOutcome, run
from gcs_planner.scenario import Scenario

PROBLEM = Problem.from_scenario(Scenario.from_dict({
    "bounds": {"x": [0, 10], "y": [0, 10]}, "terrain": {"kind": "flat", "height": 0.0},
    "start": [1.0, 1.0, 0.2], "goal": [9.0, 1.0, 0.2]}))


def metrics(f1: float, f3: float, violations: int = 0) -> list[float]:
    return [f1, 0.0, f3, 0.1, violations, 0, 0, 0]


class Scripted:
    """An optimizer whose generations are given: each a list of metrics rows, one path each
    (the path's middle point tells the rows apart)."""

    def __init__(self, generations: list[list[list[float]]]) -> None:
        self.generations = generations
        self.t = 0

    def _population(self) -> Population:
        rows = np.array(self.generations[self.t], dtype=np.float64)
        paths = np.array([[PROBLEM.start, [5.0, 1.0 + self.t + 0.1 * k, 0.2], PROBLEM.goal]
                          for k in range(len(rows))])
        return Population(paths, rows)

    def initialize(self) -> Population:
        return self._population()

    def step(self) -> Population:
        self.t += 1
        return self._population()


def run_script(script: Scripted, generations: int) -> RunOutcome:
    return run(Generational(script, PROBLEM, Preferences()), MaxGenerations(generations))


def test_a_run_that_found_a_successful_path_returns_it_over_a_shorter_failing_one() -> None:
    # generation 1 has a success (f3 = 20 < 30); generation 2 a shorter path with f3 = 40
    script = Scripted([[metrics(1.4, 50, 1)], [metrics(1.2, 20)], [metrics(1.1, 40)]])
    outcome = run_script(script, 2)
    assert outcome.best_path[1, 1] == 2.0  # generation 1's path
    assert outcome.history[-1]["radar"] == 20


def test_convergence_follows_the_papers_selection_which_is_unchanged() -> None:
    # §II.C picks the shorter safe path of generation 1 (f3 = 40), so the paper's selected path
    # meets every preference only at generation 2, when a shorter success appears
    script = Scripted([[metrics(1.4, 50, 1)], [metrics(1.1, 40), metrics(1.2, 20)],
                       [metrics(1.05, 25)]])
    outcome = run_script(script, 2)
    assert outcome.convergence == {"constraints": 1, "primary": 1, "all": 2}
    assert outcome.history[0]["radar"] == 20  # the returned path was a success already
