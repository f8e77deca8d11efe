"""separate-jade-plus's order of paths and the selection that keeps its best path: a path
counts as a success only when the dense check (:mod:`gcs_planner.verification`) passes too."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import F1, F2, F3, F4, G1, Preferences, meets
from gcs_planner.planners.base import Population
from gcs_planner.planners.plus.problems import Wholes
from gcs_planner.verification import verify_paths

FloatArray = NDArray[np.float64]


def rank_key(metrics: FloatArray, prefs: Preferences, collision_free: bool) -> tuple[float, ...]:
    """separate-jade-plus's order of paths (lower is better): collision-free paths meeting every
    preference by length; then feasible, PKill-free, collision-free ones by how far they miss
    the preferences; then feasible ones by PKill then length; then the rest by violations,
    PKill, length."""
    constraints, _, success = meets(metrics, prefs)
    violations = float(metrics[G1:].sum())
    f1, f2, f3, f4 = (float(metrics[k]) for k in (F1, F2, F3, F4))
    if bool(success) and collision_free:
        return (0.0, f1, 0.0)
    if bool(constraints) and f2 <= prefs.kill and collision_free:
        excess = (max(0.0, f1 / prefs.path_length_ratio - 1.0)
                  + max(0.0, f3 / max(prefs.radar, 1e-12) - 1.0)
                  + max(0.0, f4 / max(prefs.altitude, 1e-12) - 1.0))
        return (1.0, excess, f1)
    if bool(constraints):
        return (2.0, f2, f1)
    return (3.0 + violations, f2, f1)


@dataclass
class Incumbent:
    """The best path so far, its global metrics, its rank key and the indices of its fixed
    points in ``path``."""

    path: FloatArray
    metrics: FloatArray
    key: tuple[float, ...]
    fixed: tuple[int, ...] = ()


class PlusSelection:
    """Keeps the best path by :func:`rank_key`: candidates of a population ranked as if
    collision-free, the best few that would win checked densely (a path that fails the check
    competes with the rank it really has; the check is :meth:`Wholes.checked`'s)."""

    def __init__(self, wholes: Wholes, prefs: Preferences, *, checks: int = 3) -> None:
        self.wholes = wholes
        self.prefs = prefs
        self.checks = checks
        self.best: Incumbent | None = None

    @property
    def kept(self) -> Incumbent:
        assert self.best is not None, "nothing offered yet"
        return self.best

    @property
    def path(self) -> FloatArray:
        return self.kept.path

    @property
    def metrics(self) -> FloatArray:
        return self.kept.metrics

    @property
    def fixed(self) -> tuple[int, ...]:
        return self.kept.fixed

    def offer(self, pop: Population) -> bool:
        if len(pop.paths) == 0:
            return False
        check = self.wholes.checked(pop.paths[0], pop.fixed)
        keys = [rank_key(m, self.prefs, True) for m in pop.metrics]
        order = sorted(range(len(keys)), key=keys.__getitem__)
        for j in order[:self.checks]:
            if self.best is not None and not keys[j] < self.best.key:
                break
            key = keys[j]
            if not bool(verify_paths(check, pop.paths[j][None])[0]):
                key = rank_key(pop.metrics[j], self.prefs, False)
            if self.best is None or key < self.best.key:
                self.best = Incumbent(pop.paths[j].copy(), pop.metrics[j].copy(), key,
                                      pop.fixed)
                return True
        return False

    def meets(self) -> tuple[bool, bool, bool]:
        """SPEC §2.12, primary and every preference counted only for a collision-free path."""
        c, p, a = meets(self.kept.metrics, self.prefs)
        clear = self.kept.key[0] < 2.0
        return bool(c), bool(p) and clear, bool(a) and clear

    def converged(self) -> tuple[bool, bool, bool]:
        """G_c, G_s, G_t follow the kept path itself."""
        return self.meets()
