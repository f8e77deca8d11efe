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
    """The whole path's problem for a path through fixed points at ``fixed``: those are exempt
    from the terrain check (they lie on the ground, SPEC §2.1) and, with the start and the goal,
    anchor the terrain clearance's ramp (SPEC §1; an IF that the turn repair cut anchors
    nothing). Built once per set of fixed points (building a Problem rebuilds its tables)."""

    def __init__(self, problem: Problem, *, check_zone: float, check_terrain: float) -> None:
        self.problem = problem
        self.check_zone, self.check_terrain = check_zone, check_terrain
        self._made: dict[tuple[tuple[int, ...], bytes], tuple[Problem, Problem]] = {}

    def __call__(self, path: FloatArray, fixed: tuple[int, ...]) -> Problem:
        return self._both(path, fixed)[0]

    def checked(self, path: FloatArray, fixed: tuple[int, ...]) -> Problem:
        """The problem of the dense check: the scenario's clearances plus the safety margins
        ``check_zone`` and ``check_terrain`` (where the scenario sets a clearance), so that what
        passes here keeps them for sure."""
        return self._both(path, fixed)[1]

    def _both(self, path: FloatArray, fixed: tuple[int, ...]) -> tuple[Problem, Problem]:
        points = path[list(fixed)]
        key = (fixed, points.tobytes())
        found = self._made.get(key)
        if found is None:
            whole = self.problem.with_fixed_points(points, fixed)
            # a clearance the scenario asks for gets the margin; the paper's model (no
            # clearance) keeps its own check: outside the zones, above the terrain
            zone, terrain = whole.zone_margin, whole.terrain_clearance
            check = replace(whole, zone_margin=zone + self.check_zone if zone > 0 else 0.0,
                            terrain_clearance=terrain + self.check_terrain if terrain > 0
                            else 0.0)
            found = self._made[key] = (whole, check)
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
