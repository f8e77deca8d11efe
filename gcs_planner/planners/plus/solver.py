"""separate-jade-plus as a steppable solver (:class:`SeparateJADEPlus`) and its termination
(:func:`termination`); :func:`gcs_planner.planners.base.run` drives both.

Each step is one unit of work, so that the time budget can end the run between any two: while
seeding, the next seed candidate (its turns repaired) or the smoothing of the last one; then one
generation of the separate evolution of every leg around the kept path. The termination stops
at the budget (past it while no path succeeds, up to ``rescue_s``), restarts the evolution
around the kept path after ``patience`` generations without a better one and stops after the
next stall, or at ``planner.generations``. Polishing is the final smoothing of the kept path."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Preferences, Problem, evaluate_paths
from gcs_planner.planners.base import (
    AnyOf,
    MaxGenerations,
    Patience,
    Population,
    Requested,
    StopCallback,
    Termination,
    TimeBudget,
)
from gcs_planner.planners.plus.evolution import Evolution, can_evolve, evolution
from gcs_planner.planners.plus.geometry import Clearances, repair_turns, smooth
from gcs_planner.planners.plus.problems import LegProblems, Wholes
from gcs_planner.planners.plus.ranking import PlusSelection
from gcs_planner.planners.plus.seeding import SeedLattices, Seeds
from gcs_planner.planners.plus.settings import DEFAULT, PlusSettings
from gcs_planner.scenario import Scenario

FloatArray = NDArray[np.float64]

NO_EVOLUTION = "no evolution"
OBSTRUCTED = "obstructed"


class SeparateJADEPlus:
    """separate-jade-plus through the fixed points ``fixed_points`` (m + 2, 3; start and goal
    included; ``automatic[k]`` when point k is an automatic IF, which the turn repair may cut,
    not a user via) of ``problem``. With ``obstructions`` (the free-space analysis' proof that
    no flyable path exists, :func:`gcs_planner.fixed_points.obstructions`) it makes its first
    seed only, for inspection, and stops."""

    records_initial = True

    def __init__(self, problem: Problem, fixed_points: FloatArray, automatic: tuple[bool, ...],
                 scenario: Scenario, rng: np.random.Generator,
                 settings: PlusSettings = DEFAULT, *,
                 obstructions: tuple[str, ...] = ()) -> None:
        # the terrain clearance ramps from every fixed point of the route (SPEC §1)
        problem = problem.with_fixed_points(fixed_points[1:-1])
        self.problem = problem
        self.settings = settings
        self.rng = rng
        self.population_size = scenario.planner.population
        self.generations = scenario.planner.generations
        self.automatic = automatic
        self.obstructions = obstructions
        self.wholes = Wholes(problem, check_zone=settings.check_zone_margin,
                             check_terrain=settings.check_terrain_margin)
        self.selection = PlusSelection(self.wholes, Preferences.from_scenario(scenario))
        self.keep = Clearances.of(problem, zone=settings.chord_zone_margin,
                                  terrain=settings.chord_terrain_margin)
        self.seeds = Seeds(problem, SeedLattices(problem, fixed_points, settings, self.keep),
                           self.keep, settings)
        self.legs_of = LegProblems(problem, settings)
        self.generation = 0
        self._next_seed = 0
        self._unsmoothed: Population | None = None
        self._evolution: Evolution | None = None
        self._spread = settings.spread

    def initialize(self) -> Population:
        """The first seed candidate, always made."""
        return self._candidate()

    def step(self) -> Population:
        if self._unsmoothed is not None:
            pop, self._unsmoothed = self._unsmoothed, None
            path = pop.paths[0]
            return self._scored(smooth(self.wholes(path, pop.fixed), path, self.keep,
                                       fixed=pop.fixed), pop.fixed)
        if self._next_seed < len(self.seeds):
            return self._candidate()
        if self._evolution is None:
            best = self.selection.kept
            self._evolution = evolution(self.legs_of, self.wholes(best.path, best.fixed), best.path,
                                        best.fixed, self.population_size, self.generations,
                                        self.rng, self.settings, self._spread)
        pop = self._evolution.step()
        self.generation += 1
        return pop

    def finished(self) -> str | None:
        if self.obstructions:
            return OBSTRUCTED
        if self._unsmoothed is not None or self._next_seed < len(self.seeds):
            return None
        if self._evolution is not None:
            return None
        best = self.selection.kept
        if not self.settings.evolve or not can_evolve(best.path, best.fixed):
            return NO_EVOLUTION
        return None

    def restart(self) -> None:
        """The next step starts a new evolution around the kept path, twice as spread."""
        self._evolution = None
        self._spread = 2 * self.settings.spread

    def polish(self) -> None:
        """The final smoothing of the kept path, kept only if it ranks as well."""
        best = self.selection.kept
        self.selection.offer(self._scored(smooth(self.wholes(best.path, best.fixed), best.path,
                                                 self.keep, fixed=best.fixed), best.fixed))

    def problem_for(self, path: FloatArray, fixed: tuple[int, ...]) -> Problem:
        return self.wholes(path, fixed)

    def _candidate(self) -> Population:
        """Seed candidate ``_next_seed`` with its turns repaired (no path when it repeats an
        earlier one); its smoothing is the next step."""
        w = self._next_seed
        self._next_seed += 1
        candidate = self.seeds.get(w)
        if candidate is None:
            return Population(np.zeros((0, 0, 3)), np.zeros((0, 8)))
        path, ends = candidate
        vias = tuple(e for e, auto in zip(ends, self.automatic[1:-1], strict=True) if not auto)
        repaired, origin = repair_turns(self.problem, path, self.keep, protected=vias)
        fixed = tuple(int(k) for k in np.flatnonzero(np.isin(origin, ends)))
        pop = self._scored(repaired, fixed)
        self._unsmoothed = pop
        return pop

    def _scored(self, path: FloatArray, fixed: tuple[int, ...]) -> Population:
        paths = path[None]
        return Population(paths, evaluate_paths(self.wholes(path, fixed), paths), fixed)


def termination(scenario: Scenario, should_stop: StopCallback | None = None,
                settings: PlusSettings = DEFAULT) -> Termination:
    """planner.generations, a stop request, the time budget (``planner.time_budget_s``, else
    the settings'), then patience and restarts."""
    budget = float(scenario.planner.time_budget_s or settings.budget_s)
    parts: list[Termination] = [MaxGenerations(scenario.planner.generations)]
    if should_stop is not None:
        parts.append(Requested(should_stop))
    parts += [TimeBudget(budget, reserve_share=settings.final_share,
                         reserve_s=settings.final_reserve_s, rescue_s=settings.rescue_s),
              Patience(settings.patience, settings.restarts)]
    return AnyOf(*parts)
