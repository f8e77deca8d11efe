"""separate-jade-plus: the paper's separate evolution of waypoints, seeded by a geometric
search and wrapped in what a ground station needs: a path that flies whenever one exists, fast,
and checked between its samples. docs/plus.md has the design and the measurements that chose it.

1. **Seed** (:mod:`.seeding`). For each leg between fixed points (the start, vias, automatic IFs
   of :mod:`gcs_planner.fixed_points`, the goal), dynamic programming on a lattice of the leg's
   rotated frame (:mod:`.lattice`) finds the cheapest monotone path through free space, for a
   few weights of radar risk against length at once.
2. **N_w.** A turn-aware shortcut (:func:`.geometry.shortcut`) keeps the fewest lattice points
   whose chords stay clear and whose turns keep the limit: few waypoints where the way is open,
   more where it bends through narrow passages. (RRD, eq. 5, is a sum over dividing points, so
   needless waypoints also cost risk.) Sharp turns are split (:func:`.geometry.repair_turns`).
3. **Smoothing.** Waypoints move towards their neighbours' midpoint wherever no constraint
   breaks (:func:`.geometry.smooth`).
4. **Separate evolution** (:mod:`.evolution`). Each leg's waypoints evolve as in the paper
   (Table I, JADE per waypoint, local evaluation), in boxes around the kept path instead of the
   equal slabs, on the leg's problem with kill zones and terrain inflated by a margin
   (:mod:`.problems`) so that the dividing points' verdict holds between them.
5. **Selection** (:mod:`.ranking`): paths that meet every preference first, then the shortest;
   a path counts only once the dense check (:mod:`gcs_planner.verification`) passes.
6. **Termination** (:mod:`.solver`): the time budget (anytime: the best path so far is always
   returned), restarts of the populations around the kept path when they stall, a stop at the
   next stall or after ``generations``; then the final smoothing of the kept path.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gcs_planner.evaluation import Problem
from gcs_planner.planners.base import StopCallback, Termination
from gcs_planner.planners.plus.ranking import rank_key
from gcs_planner.planners.plus.settings import DEFAULT, PlusSettings
from gcs_planner.planners.plus.solver import SeparateJADEPlus, termination
from gcs_planner.planners.registry import ALGORITHMS, Algorithm
from gcs_planner.scenario import Scenario

if TYPE_CHECKING:
    from gcs_planner.fixed_points import Route

ALGORITHM = "separate-jade-plus"
DESCRIPTION = ("separate evolution seeded by a lattice search through free space, N_w chosen by "
               "a turn-aware shortcut, smoothing, restarts, a time budget; every path checked "
               "densely")


def algorithm(settings: PlusSettings = DEFAULT) -> Algorithm:
    """separate-jade-plus with ``settings`` (the registry holds it with :data:`DEFAULT`)."""

    def solver(problem: Problem, route: Route, scenario: Scenario,
               rng: np.random.Generator) -> SeparateJADEPlus:
        return SeparateJADEPlus(problem, np.asarray(route.points, dtype=np.float64),
                                tuple(bool(a) for a in route.automatic), scenario, rng,
                                settings, obstructions=route.obstructions)

    def stop(scenario: Scenario, should_stop: StopCallback | None) -> Termination:
        return termination(scenario, should_stop, settings)

    return Algorithm(ALGORITHM, DESCRIPTION, solver, stop, run_report="plus")


ALGORITHMS[ALGORITHM] = algorithm()

__all__ = ["ALGORITHM", "DEFAULT", "PlusSettings", "SeparateJADEPlus", "algorithm", "rank_key",
           "termination"]
