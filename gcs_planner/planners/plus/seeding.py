"""The seeds of separate-jade-plus: for each leg between fixed points, the cheapest lattice
paths through free space (:mod:`.lattice`), turned into waypoints by the turn-aware shortcut
(:func:`.geometry.shortcut`, which chooses N_w), the legs joined."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem
from gcs_planner.planners.plus.geometry import Clearances, chords_clear, shortcut, subdivide
from gcs_planner.planners.plus.lattice import Lattice, build_lattice, cheapest_paths, mark_ends
from gcs_planner.planners.plus.settings import PlusSettings

FloatArray = NDArray[np.float64]


class LatticePaths:
    """For each leg between fixed points, its cheapest lattice path for a radar weight (a
    straight line through the middle where the lattice has none): the lattices built once, the
    first weight's paths at once, the others' together when first asked for."""

    def __init__(self, whole: Problem, fixed_points: FloatArray, settings: PlusSettings,
                 keep: Clearances, margin: float, weights: tuple[float, ...]) -> None:
        self.whole = whole
        self.keep = keep
        self.margin = margin
        self.weights = np.asarray(weights, dtype=np.float64)
        self.ends = list(itertools.pairwise(fixed_points))
        self.settings = settings
        # a band around each leg's line first; the whole map where the band's path runs along
        # the band's edge (or there is none)
        self.lattices = [self._lattice(a, b, settings.lattice_band) for a, b in self.ends]
        self._paths: dict[int, list[FloatArray]] = {}
        self._solve(np.arange(1))
        wide = False
        for k, (a, b) in enumerate(self.ends):
            lattice = self.lattices[k]
            path = self._paths[0][k]
            across = np.abs(lattice.frame.to_frame(path[:, :2])[:, 1]).max()
            # the map reaches across farther than the band: RotatedFrame's y' half-width
            narrower = lattice.yp[-1] < lattice.frame.width
            if narrower and (len(path) == 3 or across > lattice.yp[-1] - settings.band_edge):
                self.lattices[k] = self._lattice(a, b, None)
                wide = True
        if wide:
            self._solve(np.arange(1))

    def _lattice(self, a: FloatArray, b: FloatArray, band: float | None) -> Lattice:
        s = self.settings
        lattice = build_lattice(self.whole, a, b, zone_margin=self.margin, cruise=s.cruise,
                                lift=s.lift, band=band)
        if self.whole.terrain_clearance > 0:
            # the path climbs out of the ramp of the terrain clearance at the leg's ends
            keep = self.keep
            mark_ends(lattice, a, b, lambda p, q: chords_clear(self.whole, p, q, keep),
                      s.end_reach)
        return lattice

    def __len__(self) -> int:
        return len(self.weights)

    def leg_paths(self, w: int) -> list[FloatArray]:
        if w not in self._paths:
            self._solve(np.arange(1, len(self.weights)))
        return self._paths[w]

    def _solve(self, which: NDArray[np.int64]) -> None:
        legs = []
        for (a, b), lattice in zip(self.ends, self.lattices, strict=True):
            found = cheapest_paths(lattice, a, b, self.weights[which],
                                   float(self.whole.n_dividing))
            legs.append([np.vstack([a, (a + b) / 2, b]) if p is None else p for p in found])
        for k, w in enumerate(which):
            self._paths[int(w)] = [leg[k] for leg in legs]


class SeedLattices:
    """The seeds' lattice paths in the order they are tried: each lattice margin with the
    shortest path (radar weight 0), then the other radar weights on the first margin's lattice;
    each margin's lattices built when first needed."""

    def __init__(self, whole: Problem, fixed_points: FloatArray, settings: PlusSettings,
                 keep: Clearances) -> None:
        self.whole, self.fixed_points, self.settings = whole, fixed_points, settings
        self.keep = keep
        self.variants = list(settings.seeds)
        self._weights: dict[float, tuple[float, ...]] = {}
        for m, w in self.variants:  # each margin's weights, in the order they are tried
            self._weights[m] = (*self._weights.get(m, ()), w)
        self._by_margin: dict[float, LatticePaths] = {}

    def __len__(self) -> int:
        return len(self.variants)

    def leg_paths(self, v: int) -> list[FloatArray]:
        margin, weight = self.variants[v]
        if margin not in self._by_margin:
            self._by_margin[margin] = LatticePaths(self.whole, self.fixed_points, self.settings,
                                                   self.keep, margin, self._weights[margin])
        return self._by_margin[margin].leg_paths(self._weights[margin].index(weight))


class Seeds:
    """Candidate paths, one per radar weight, made on demand: each leg's lattice path shortcut
    into waypoints (the turn at a fixed point seen from the leg before), the legs joined; with
    the index of each fixed point in the path. A leg's shortcut is made once per distinct
    lattice path and incoming heading."""

    def __init__(self, whole: Problem, lattice_paths: SeedLattices, keep: Clearances,
                 settings: PlusSettings) -> None:
        self.whole, self.raw, self.keep, self.settings = whole, lattice_paths, keep, settings
        self._made: list[tuple[FloatArray, FloatArray | None, FloatArray]] = []
        self.paths: list[FloatArray] = []

    def __len__(self) -> int:
        return len(self.raw)

    def get(self, w: int) -> tuple[FloatArray, list[int]] | None:
        """Candidate ``w``; None when it repeats an earlier one."""
        parts: list[FloatArray] = []
        heading: FloatArray | None = None
        for raw in self.raw.leg_paths(w):
            way = self._shortcut(raw, heading)
            heading = way[-1] - way[-2]
            parts.append(way)
        path = np.concatenate([parts[0], *(p[1:] for p in parts[1:])])
        if any(p.shape == path.shape and np.array_equal(p, path) for p in self.paths):
            return None
        self.paths.append(path)
        ends = np.cumsum([len(p) - 1 for p in parts])
        return path, [int(e) for e in ends[:-1]]

    def _shortcut(self, raw: FloatArray, heading: FloatArray | None) -> FloatArray:
        for p, h, way in self._made:
            if p.shape == raw.shape and np.array_equal(p, raw) and _same(h, heading):
                return way
        way = shortcut(self.whole, raw, self.keep, heading_in=heading)
        if len(way) < 2 + self.settings.min_waypoints:
            way = subdivide(way, 2 + self.settings.min_waypoints)
        self._made.append((raw, heading, way))
        return way


def _same(a: FloatArray | None, b: FloatArray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(a, b))
