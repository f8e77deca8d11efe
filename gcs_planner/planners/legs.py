"""Planning leg by leg: one optimizer per leg between fixed points (see
:mod:`gcs_planner.fixed_points`), stepped together, their paths joined into whole paths that are
evaluated globally."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import (
    F1,
    F2,
    F4,
    G1,
    G2,
    G3,
    G4,
    Problem,
    evaluate_paths,
    turn_violated,
)
from gcs_planner.planners.base import PathOptimizer, Population

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class JoinedLegs:
    """One optimizer per leg, stepped together, whose populations are joined into whole paths at
    the fixed points, so that :func:`~gcs_planner.planners.base.run` keeps the best
    whole path as it does for one leg.

    Any path of one leg joins any path of the next, so the P whole paths of a generation are
    chosen among all P^legs combinations: for each path of the last leg, the best chain of paths
    of the legs before it (fewest violations, then least f2, then least f1, the order of §II.C;
    a dynamic programme over the legs, the turn at each fixed point joining two of them).

    The joined metrics are the global functions (eqs. 2-14) of the joined paths: f2, f3, g2 and
    g3 add up over legs (each leg's goal, a fixed point, is exempt from the terrain check as the
    whole problem's fixed points are); f1, f4 (eq. 7 divides by the whole N_w), g1 (the turn at
    each fixed point counts) and g4 are computed on the joined paths. ``backwards[l]``: leg l
    is planned from its end (its paths are reversed here); the joined paths are then evaluated
    afresh, as they are flown."""

    def __init__(self, problem: Problem, legs: Sequence[PathOptimizer], *,
                 backwards: Sequence[bool] = ()) -> None:
        self.problem = problem
        self.legs = list(legs)
        self.backwards = list(backwards) or [False] * len(self.legs)

    def initialize(self) -> Population:
        return self._join([leg.initialize() for leg in self.legs])

    def step(self) -> Population:
        return self._join([leg.step() for leg in self.legs])

    def _join(self, planned: list[Population]) -> Population:
        pops = [Population(p.paths[:, ::-1], p.metrics) if back else p
                for p, back in zip(planned, self.backwards, strict=True)]
        chains = self._best_chains(pops)  # (P, legs)
        paths = np.concatenate([pops[0].paths[chains[:, 0]],
                                *(p.paths[chains[:, k + 1], 1:] for k, p in
                                  enumerate(pops[1:]))], axis=1)
        if any(self.backwards):  # a path planned backwards samples other dividing points
            return Population(paths, evaluate_paths(self.problem, paths))
        metrics = np.sum([p.metrics[chains[:, k]] for k, p in enumerate(pops)], axis=0)
        metrics[:, [F1, F4, G1, G4]] = path_terms(self.problem, paths)
        return Population(paths, metrics)

    def _best_chains(self, pops: list[Population]) -> IntArray:
        """Indices (P, legs): for each path of the last leg, the best paths of the others."""
        problem = self.problem
        direct = float(np.linalg.norm(problem.goal - problem.start))
        keys = []
        for pop in pops:
            m = pop.metrics
            paths = pop.paths
            seg = paths[:, 1:] - paths[:, :-1]
            length = np.linalg.norm(seg, axis=-1).sum(axis=1) / direct
            inner = turn_violated(seg[:, :-1], seg[:, 1:], problem.max_turn_rad).sum(axis=1)
            outside = problem.outside_map(paths[:, 1:-1]).sum(axis=1)
            violations = inner + outside + m[:, G2] + m[:, G3]
            keys.append(_VIOLATION * violations + _KILL * m[:, F2] + length)
        best = keys[0]
        back = []
        for k in range(1, len(pops)):
            before = pops[k - 1].paths[:, -1] - pops[k - 1].paths[:, -2]  # into the fixed point
            after = pops[k].paths[:, 1] - pops[k].paths[:, 0]  # out of it
            joint = turn_violated(before[:, None, :], after[None, :, :], problem.max_turn_rad)
            total = best[:, None] + _VIOLATION * joint  # [i of leg k-1, j of leg k]
            back.append(np.argmin(total, axis=0))
            best = total[back[-1], np.arange(total.shape[1])] + keys[k]
        chains = np.empty((len(best), len(pops)), dtype=np.int64)
        chains[:, -1] = np.arange(len(best))
        for k in range(len(pops) - 1, 0, -1):
            chains[:, k - 1] = back[k - 1][chains[:, k]]
        return chains


#: weights making one scalar of (violations, f2, f1) ordered as §II.C orders them
_VIOLATION = 1e9
_KILL = 1e4


def path_terms(problem: Problem, paths: FloatArray) -> FloatArray:
    """f1, f4, g1, g4 of whole paths (P, N_w, 3) -> (P, 4): the global functions that depend on
    waypoints only (eqs. 2, 7, 8-9, 13-14), without any dividing point."""
    n_w = paths.shape[1]
    seg = paths[:, 1:] - paths[:, :-1]
    out = np.empty((len(paths), 4))
    direct = np.linalg.norm(paths[:, -1] - paths[:, 0], axis=-1)
    out[:, 0] = np.linalg.norm(seg, axis=-1).sum(axis=1) / direct
    after = paths[:, 1:]
    out[:, 1] = (np.maximum(after[..., 2] - problem.ground(after), 0.0) / n_w).sum(axis=1)
    out[:, 2] = turn_violated(seg[:, :-1], seg[:, 1:], problem.max_turn_rad).sum(axis=1)
    out[:, 3] = problem.outside_map(paths[:, 1:-1]).sum(axis=1)
    return out
