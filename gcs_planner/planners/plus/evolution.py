"""The separate evolution of separate-jade-plus: each leg's waypoints evolve with
:class:`~gcs_planner.planners.separate_jade.SeparateJADE` itself (Table I, JADE per waypoint,
the local evaluation), started from the kept path and 9 copies spread around it, in boxes
around its waypoints instead of the equal slabs of the external restriction, on the leg's
inflated problem (:mod:`.problems`); the legs' populations are joined into whole paths."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import Problem, evaluate_paths
from gcs_planner.planners.base import Population
from gcs_planner.planners.plus.problems import LegProblems
from gcs_planner.planners.plus.settings import PlusSettings
from gcs_planner.planners.separate_jade import SeparateJADE

FloatArray = NDArray[np.float64]


class SeededJADE(SeparateJADE):
    """Table I with a given initial population (encoded, (N_p, N_w - 2, 3)) instead of the
    uniform one; everything else is :class:`SeparateJADE` unchanged."""

    def __init__(self, *args: Any, initial: FloatArray, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._initial = initial

    def initialize(self) -> Population:
        return self.start_from(self._initial)


def corridor(problem: Problem, leg: FloatArray, settings: PlusSettings) -> RotatedFrame:
    """The leg's rotated frame with a box around each intermediate waypoint of ``leg`` (n, 3):
    x' up to halfway to its nearer neighbour (so monotone waypoints keep their order), y' and z
    within the settings' half-sizes (z inside the bounds)."""
    frame = RotatedFrame(leg[0], leg[-1], problem.bounds, len(leg))
    enc = frame.encode(leg)
    xs = enc[:, 0]
    mid = enc[1:-1]
    gap = np.minimum(np.abs(xs[1:-1] - xs[:-2]), np.abs(xs[2:] - xs[1:-1])) / 2
    lo_x, hi_x = xs[1:-1] - gap, xs[1:-1] + gap
    z_lo, z_hi = problem.bounds[2]
    frame.lower = np.column_stack([lo_x, mid[:, 1] - settings.box_across,
                                   np.maximum(mid[:, 2] - settings.box_up, z_lo)])
    frame.upper = np.column_stack([hi_x, mid[:, 1] + settings.box_across,
                                   np.minimum(mid[:, 2] + settings.box_up, z_hi)])
    return frame


def split_at(path: FloatArray, fixed: tuple[int, ...]) -> list[FloatArray]:
    """``path`` cut into its legs at the fixed points ``fixed`` (each leg keeps both ends)."""
    cuts = [0, *fixed, len(path) - 1]
    return [path[i:j + 1] for i, j in itertools.pairwise(cuts)]


class Evolution:
    """One seeded separate evolution per leg of ``path`` (cut at ``fixed``), stepped together;
    each step joins the legs' populations, path j of every leg into whole path j, scored by the
    whole path's problem ``whole``."""

    def __init__(self, solvers: list[SeededJADE], whole: Problem,
                 fixed: tuple[int, ...]) -> None:
        self.solvers = solvers
        self.whole = whole
        self.fixed = fixed
        for solver in solvers:
            solver.initialize()

    def step(self) -> Population:
        pops = [s.step() for s in self.solvers]
        paths = np.concatenate([pops[0].paths, *(p.paths[:, 1:] for p in pops[1:])], axis=1)
        return Population(paths, evaluate_paths(self.whole, paths), self.fixed)


def can_evolve(path: FloatArray, fixed: tuple[int, ...]) -> bool:
    """Whether every leg of ``path`` has an intermediate waypoint to move."""
    return all(len(leg) >= 3 for leg in split_at(path, fixed))


def evolution(legs_of: LegProblems, whole: Problem, path: FloatArray, fixed: tuple[int, ...],
              population: int, generations: int, rng: np.random.Generator,
              settings: PlusSettings, spread: float) -> Evolution:
    """The evolution around ``path`` (which :func:`can_evolve`): each leg on its inflated
    problem, in :func:`corridor` boxes, its initial population the leg's waypoints and
    ``population - 1`` copies moved by normal noise of ``spread`` times each box's half-size."""
    out = []
    for leg in split_at(path, fixed):
        leg_problem = legs_of(leg[0], leg[-1])
        frame = corridor(leg_problem, leg, settings)
        seed = frame.encode(leg[1:-1])  # (n_int, 3)
        half = (frame.upper - frame.lower) / 2
        noise = rng.standard_normal((population, *seed.shape)) * half * spread
        noise[0] = 0.0
        initial = np.clip(seed + noise, frame.lower, frame.upper)
        out.append(SeededJADE(leg_problem, frame, n_waypoints=len(leg), population=population,
                              generations=generations, rng=rng, fa_n_waypoints=len(path),
                              initial=initial))
    return Evolution(out, whole, fixed)
