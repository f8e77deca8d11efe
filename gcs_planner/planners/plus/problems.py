"""The problems separate-jade-plus evaluates on: the whole path's, with its fixed points exempt
from the terrain check, and each leg's for the evolution, with the kill zones and the terrain
inflated by a margin so that what the dividing points say holds between them."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem
from gcs_planner.planners.plus.settings import PlusSettings

FloatArray = NDArray[np.float64]


def inflated(problem: Problem, zone: float, terrain: float) -> Problem:
    """``problem`` with every kill zone's radius grown by ``zone`` and the terrain raised by
    ``terrain`` (the ends of the path stay exempt as they are)."""
    radius = problem.threat_radius.copy()
    radius[:problem.n_missiles] += zone
    return replace(problem, threat_radius=radius, terrain=Raised(problem.terrain, terrain))


class Raised:
    """A terrain raised by a constant."""

    def __init__(self, base: Any, offset: float) -> None:
        self.base = base
        self.offset = offset

    def height(self, x: Any, y: Any) -> FloatArray:
        out: FloatArray = self.base.height(x, y) + self.offset
        return out

    def height_clamped(self, x: FloatArray, y: FloatArray) -> FloatArray:
        out: FloatArray = self.base.height_clamped(x, y) + self.offset
        return out

    def height_at(self, x: float, y: float) -> float:
        return float(self.base.height_at(x, y)) + self.offset


class Wholes:
    """The whole path's problem for each set of fixed-point indices (exempt from the terrain
    check, SPEC §2.1), built once per plan (building a Problem rebuilds its threat tables)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self._made: dict[tuple[int, ...], Problem] = {}

    def __call__(self, fixed: tuple[int, ...]) -> Problem:
        found = self._made.get(fixed)
        if found is None:
            found = self.problem if not fixed else replace(self.problem, terrain_exempt=fixed)
            self._made[fixed] = found
        return found


class LegProblems:
    """The inflated problem of each leg (a, b), built once per plan."""

    def __init__(self, problem: Problem, settings: PlusSettings) -> None:
        self.problem, self.settings = problem, settings
        self._grown: Problem | None = None
        self._made: dict[bytes, Problem] = {}

    def __call__(self, a: FloatArray, b: FloatArray) -> Problem:
        if self._grown is None:  # built when the evolution first needs it
            self._grown = inflated(self.problem, self.settings.evolution_zone_margin,
                                   self.settings.evolution_terrain_margin)
        g = self._grown
        if np.array_equal(a, g.start) and np.array_equal(b, g.goal):
            return g
        key = np.concatenate([a, b]).tobytes()
        found = self._made.get(key)
        if found is None:
            found = self._made[key] = g.leg(a, b)
        return found
