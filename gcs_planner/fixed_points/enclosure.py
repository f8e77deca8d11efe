"""Why no flyable path can exist, found before any evolution (a free-space analysis).

:func:`obstructions` answers, in plain sentences, the cases where every path fails the dense check
of SPEC §3 whatever a planner does: an end (start, goal or via) inside a kill zone or within the
zone clearance of one, an end below the terrain or outside the mission space's altitudes, and an
end enclosed by kill zones (and the terrain), possibly walls built of many overlapping zones none
of which spans a column alone. An empty list says nothing of the kind was found, not that a path
exists.

**The free space** is read column by column (:mod:`.columns`): the free altitude intervals of each
node of a raster, left by the union of the kill zones (each widened by
``limits.clearance.zones``), the terrain plus the clearance a path needs there (the ramp of
SPEC §1: min(terrain, s d) with d the horizontal distance to the nearest anchor) and the floor
and ceiling of ``bounds``. Two intervals of neighbouring nodes that overlap are joined; the
connected components of that graph are the pieces of free space.

**No false alarm.** A reason of enclosure is given only when it is proved: on the *optimistic*
raster (every zone shrunk by the cell's half-diagonal, the terrain bounded from below over the
cell, 4 neighbours) each cell's free intervals hold the free altitudes of every point of the
cell, so a continuous path between two points crosses only intervals that are joined, and two
ends in different components cannot be joined by any path clear of the zones and the terrain.
The slope and turning limits are ignored (they only remove paths). A *pessimistic* raster (zones
grown, terrain bounded from above, 8 neighbours) that joins the ends proves that free space
connects them, and ends the analysis; otherwise the raster is refined (:data:`LEVELS`), and
what neither raster decides at the finest level gives no reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs_planner.evaluation import Problem
from gcs_planner.fixed_points.columns import (
    BoolArray,
    FloatArray,
    FreeIntervals,
    IntArray,
    KillZones,
    Raster,
    ZoneSpans,
    connected_components,
    expand,
    free_intervals,
    terrain_bounds,
    terrain_may_reach,
    zone_spans,
)
from gcs_planner.scenario import Scenario, resolve_point

#: Raster cells across the longer side of the map, coarse to fine: most scenarios are decided at
#: the first (their ends are joined by free space); the last bounds the time of those that none
#: decides (a corridor or a neck of a wall narrower than about 0.03 of the map).
LEVELS = (64, 128, 256)
#: Altitudes closer than this count as touching (scenario units).
EPS = 1e-9


@dataclass(frozen=True)
class _End:
    name: str  # "the start", "vias[0]", "the goal"
    point: FloatArray  # (3,)


def obstructions(scenario: Scenario, problem: Problem) -> list[str]:
    """One line per reason why no path of ``scenario`` can be flyable; [] when none is found.

    Zones are named by their index in the scenario's ``missiles`` list, from 0
    (``missiles[3]``)."""
    zones = KillZones.of(scenario, problem)
    ends = _ends(scenario, problem)
    reasons = _end_reasons(scenario, problem, zones, ends)
    if reasons:
        return reasons
    clearance = scenario.limits.clearance.terrain
    if not len(zones) and not terrain_may_reach(problem, float(problem.bounds[2, 1]) - clearance):
        return []
    space = _Space(scenario, problem, zones, ends)
    if space.over_the_top():
        return []
    longer = float(np.diff(problem.bounds[:2], axis=1).max())
    for cells in LEVELS:
        raster = Raster.over(problem.bounds, longer / cells)
        if space.plane_joined(raster):
            return []
        if space.columns_only:  # the plane decides; the columns explain
            if space.plane_separated(raster):
                return space.separated(raster)
            continue
        # the first raster looks for the common answer first (the ends are joined); once it
        # could not tell, an enclosure is the likelier answer
        for check in ("joined", "separated") if cells == LEVELS[0] else ("separated", "joined"):
            if check == "joined" and space.joined(raster):
                return []
            if check == "separated" and (proof := space.separated(raster)):
                return proof
    return []


def _ends(scenario: Scenario, problem: Problem) -> list[_End]:
    vias = [_End(f"vias[{k}]", np.array(resolve_point(v, problem.terrain), dtype=np.float64))
            for k, v in enumerate(scenario.vias)]
    return [_End("the start", np.asarray(problem.start, dtype=np.float64)), *vias,
            _End("the goal", np.asarray(problem.goal, dtype=np.float64))]


def _zone_list(indices: Sequence[int]) -> str:
    """``missiles[3], missiles[5] to missiles[9] and missiles[12]``: runs of three or more
    consecutive indices shortened."""
    parts: list[str] = []
    ordered = sorted(indices)
    k = 0
    while k < len(ordered):
        end = k
        while end + 1 < len(ordered) and ordered[end + 1] == ordered[end] + 1:
            end += 1
        if end - k >= 2:
            parts.append(f"missiles[{ordered[k]}] to missiles[{ordered[end]}]")
        else:
            parts.extend(f"missiles[{ordered[m]}]" for m in range(k, end + 1))
        k = end + 1
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def _end_reasons(scenario: Scenario, problem: Problem, zones: KillZones,
                 ends: list[_End]) -> list[str]:
    """An end inside a kill zone (or nearer to one than the zone clearance), below the terrain,
    or outside ``bounds.z``: no path through it can be flyable."""
    reasons = []
    margin = scenario.limits.clearance.zones
    z_lo, z_hi = (float(v) for v in problem.bounds[2])
    raw = zones.radius - margin
    points = np.array([e.point for e in ends])
    distance = zones.distance(points) if len(zones) else np.empty((len(ends), 0))
    for end, d in zip(ends, distance, strict=True):
        inside = np.flatnonzero(d < raw)
        near = np.flatnonzero((d >= raw) & (d < zones.radius))
        if inside.size:
            word = "zone" if inside.size == 1 else "zones"
            reasons.append(f"{end.name} is inside kill {word} {_zone_list(inside.tolist())}")
        for k in near:
            reasons.append(f"{end.name} is {d[k] - raw[k]:.3g} from kill zone missiles[{k}], "
                           f"less than limits.clearance.zones = {margin:g}")
        x, y, z = (float(v) for v in end.point)
        ground = problem.terrain.height_at(x, y)
        if z < ground - EPS:
            reasons.append(f"{end.name} lies below the terrain (z = {z:.4g}, ground "
                           f"{ground:.4g})")
        if z > z_hi + EPS:
            reasons.append(f"{end.name} lies above the ceiling (z = {z:.4g} > bounds.z[1] = "
                           f"{z_hi:g})")
        elif z < z_lo - EPS:
            reasons.append(f"{end.name} lies below the floor (z = {z:.4g} < bounds.z[0] = "
                           f"{z_lo:g})")
    return reasons


class _Space:
    """The free space of one scenario on rasters of any resolution."""

    def __init__(self, scenario: Scenario, problem: Problem, zones: KillZones,
                 ends: list[_End]) -> None:
        self.problem = problem
        self.zones = zones
        self.ends = ends
        self.clearance = scenario.limits.clearance.terrain
        self.zone_margin = scenario.limits.clearance.zones
        self.ramp = max(0.5 * min(problem.slope_hi, -problem.slope_lo), 0.0)
        anchors = getattr(problem, "anchors", None)
        points = np.array([e.point for e in ends]) if anchors is None else np.asarray(anchors)
        self.anchors = np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, :2]
        self.z_lo, self.z_hi = (float(v) for v in problem.bounds[2])
        self.terrain_high = terrain_may_reach(problem, self.z_hi - self.clearance)
        #: the free space is that of the ceiling plane: cylinders only, low terrain
        self.columns_only = bool(zones.cylinder.all()) and not self.terrain_high
        #: the terrain's bounds over the cells of the last raster (both passes use them)
        self._terrain: dict[Raster, tuple[FloatArray, FloatArray]] = {}

    def _floor(self, raster: Raster, widen: float) -> FloatArray:
        """The lowest usable altitude of each node's cell: the terrain plus the required
        clearance, bounded from below over the cell (``widen`` < 0) or from above (> 0)."""
        if raster not in self._terrain:
            self._terrain = {raster: terrain_bounds(self.problem.terrain, raster, abs(widen))}
        lower, upper = self._terrain[raster]
        xy = raster.nodes_xy(np.arange(raster.size))
        d = np.hypot(xy[:, None, 0] - self.anchors[None, :, 0],
                     xy[:, None, 1] - self.anchors[None, :, 1]).min(axis=1)
        need = np.minimum(self.clearance, self.ramp * np.maximum(d + widen, 0.0))
        out: FloatArray = (lower if widen < 0 else upper) + need
        return out

    def _free(self, raster: Raster, widen: float) -> tuple[FreeIntervals, FloatArray]:
        floor = self._floor(raster, widen)
        spans = zone_spans(raster, self.zones, widen=widen)
        free = free_intervals(raster.size, spans, floor, self.z_lo, self.z_hi,
                              touching_free=widen < 0)
        return free, floor

    def joined(self, raster: Raster) -> bool:
        """Whether the pessimistic raster joins every end to the next: then free space does."""
        delta = raster.half_diagonal
        free, _ = self._free(raster, +delta)
        labels = _components(raster, free, diagonal=True, tol=-EPS)
        found = [self._attach_pessimistic(raster, free, end) for end in self.ends]
        if any(k is None for k in found):
            return False
        return len({int(labels[k]) for k in found if k is not None}) == 1

    def _attach_pessimistic(self, raster: Raster, free: FreeIntervals, end: _End) -> int | None:
        """The interval of the end's node that the end reaches by climbing straight up through
        free altitudes (on an anchor no terrain clearance is needed), or None."""
        cell = int(raster.node_of(end.point[None, :2])[0])
        at = np.flatnonzero((free.cell == cell) & (free.hi >= end.point[2]))
        if at.size == 0:
            return None
        k = int(at[0])
        top = max(float(free.lo[k]), float(end.point[2]))
        return k if self._climbs(end.point, top) else None

    def _climbs(self, point: FloatArray, top: float) -> bool:
        """Whether the vertical segment from ``point`` up to altitude ``top`` is clear of every
        kill zone (widened); above an anchor the terrain needs no clearance."""
        if top <= point[2] or not len(self.zones):
            return True
        c, r = self.zones.centre, self.zones.radius
        rho = np.hypot(c[:, 0] - point[0], c[:, 1] - point[1])
        half = np.sqrt(np.maximum(r**2 - rho**2, 0.0))
        hit = (rho < r) & (self.zones.cylinder | ((c[:, 2] - half < top)
                                                  & (c[:, 2] + half > point[2])))
        return not hit.any()

    def plane_joined(self, raster: Raster) -> bool:
        """Whether the ceiling plane joins the ends on the pessimistic raster: when the terrain
        plus its clearance stays below the ceiling, every altitude just under it is free but
        for the zones (grown by the cell's half-diagonal) that reach it, and every end that
        climbs straight up to it there is joined to the others through its free cells
        (8 neighbours)."""
        if self.terrain_high or not all(self._climbs(e.point, self.z_hi) for e in self.ends):
            return False
        return self._plane_joins(raster, +raster.half_diagonal)

    def plane_separated(self, raster: Raster) -> bool:
        """Whether the ceiling plane proves the ends apart on the optimistic raster, where it
        may: with cylinders only and the terrain plus its clearance below the ceiling, every
        column outside the (shrunk) cylinders is free just under the ceiling, so the columns
        are joined exactly where they are neighbours (4) in the plane."""
        return self.columns_only and not self._plane_joins(raster, -raster.half_diagonal)

    def _plane_joins(self, raster: Raster, widen: float) -> bool:
        spans = zone_spans(raster, self.zones, widen=widen)
        free = np.ones(raster.size, dtype=bool)
        free[spans.cell[(spans.lo <= self.z_hi) & (spans.hi >= self.z_hi)]] = False
        cells = raster.node_of(np.array([e.point[:2] for e in self.ends]))
        if not free[cells].all():
            return False
        labels = grid_labels(raster, free, diagonal=widen > 0)
        return len(set(labels[cells].tolist())) == 1

    def over_the_top(self) -> bool:
        """Whether the ceiling plane joins the ends, without a raster: no cylinder, the terrain
        plus its clearance below the ceiling everywhere, the discs that balls cut from the
        ceiling plane apart from each other and from the map's edge (the plane minus such discs
        is connected), and every end climbs straight up to the ceiling."""
        zones, b = self.zones, self.problem.bounds
        if zones.cylinder.any() or self.terrain_high:
            return False
        poke = np.abs(zones.centre[:, 2] - self.z_hi) < zones.radius
        centre = zones.centre[poke, :2]
        radius = np.sqrt(zones.radius[poke] ** 2 - (zones.centre[poke, 2] - self.z_hi) ** 2)
        apart = np.hypot(centre[:, None, 0] - centre[None, :, 0],
                         centre[:, None, 1] - centre[None, :, 1]) >= radius[:, None] + radius
        np.fill_diagonal(apart, True)
        off_edge = ((centre - radius[:, None] > b[:2, 0]) & (centre + radius[:, None] < b[:2, 1]))
        return bool(apart.all() and off_edge.all()
                    and all(self._climbs(e.point, self.z_hi) for e in self.ends))

    def separated(self, raster: Raster) -> list[str]:
        """Reasons proved on the optimistic raster: the ends that free space cannot join."""
        delta = raster.half_diagonal
        free, floor = self._free(raster, -delta)
        labels = _components(raster, free, diagonal=False, tol=EPS)
        found = []
        for end in self.ends:
            cell = int(raster.node_of(end.point[None, :2])[0])
            z = float(end.point[2])
            at = np.flatnonzero((free.cell == cell) & (free.lo <= z + EPS) & (free.hi >= z - EPS))
            if at.size == 0:  # cannot be: the end is free (checked before)
                return []
            found.append(int(labels[at[0]]))
        if len(set(found)) == 1:
            return []
        return self._explain(raster, free, floor, labels, found, delta)

    def _explain(self, raster: Raster, free: FreeIntervals, floor: FloatArray, labels: IntArray,
                 found: list[int], delta: float) -> list[str]:
        """One reason per piece of free space holding ends, but the largest: its ends are
        enclosed by the wall round the piece."""
        pieces = list(dict.fromkeys(found))
        volume = {c: float((free.hi - free.lo)[labels == c].sum()) for c in pieces}
        largest = max(pieces, key=lambda c: volume[c])
        reasons = []
        margin = f"(widened by limits.clearance.zones = {self.zone_margin:g})"
        for c in pieces:
            if c == largest:
                continue
            wall = _wall(raster, free, floor, labels, c, self.zones, delta, self.z_hi)
            names = [e.name for e, k in zip(self.ends, found, strict=True) if k == c]
            who = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
            verb, them = ("is", "it") if len(names) == 1 else ("are", "them")
            way = "leaves" if "the start" in names else "reaches"
            reasons.append(f"{who} {verb} enclosed by {wall.describe(margin, self.clearance)}: "
                           f"no flyable path {way} {them}")
        return reasons


@dataclass(frozen=True)
class _Wall:
    zones: list[int]
    terrain: bool
    edge: bool

    def describe(self, margin: str, clearance: float) -> str:
        parts = []
        if self.zones:
            word = "zone" if len(self.zones) == 1 else "zones"
            parts.append(f"kill {word} {_zone_list(self.zones)} {margin}")
        if self.terrain:
            parts.append(f"the terrain (plus limits.clearance.terrain = {clearance:g})")
        if self.edge:
            parts.append("the map's edge")
        return " and ".join(parts)


def _components(raster: Raster, free: FreeIntervals, *, diagonal: bool, tol: float) -> IntArray:
    """Connected components of the free intervals: two intervals of neighbouring nodes (4
    neighbours, or 8 with ``diagonal``) are joined when they overlap by more than -``tol``."""
    n = len(free.cell)
    if n == 0:
        return np.empty(0, dtype=np.int64)
    base = float(free.lo.min()) - 1.0
    width = float(free.hi.max()) - base + 2.0  # more than any interval's offset from base
    key_lo = free.cell * width + (free.lo - base)
    key_hi = free.cell * width + (free.hi - base)
    j, i = np.divmod(free.cell, raster.nx)
    steps = [(1, 0), (0, 1)] + ([(1, 1), (-1, 1)] if diagonal else [])
    src_all, dst_all = [], []
    for di, dj in steps:
        ok = (i + di >= 0) & (i + di < raster.nx) & (j + dj < raster.ny)
        src = np.flatnonzero(ok)
        target = (j[src] + dj) * raster.nx + (i[src] + di)
        first = np.searchsorted(key_hi, target * width + (free.lo[src] - base) - tol, "left")
        last = np.searchsorted(key_lo, target * width + (free.hi[src] - base) + tol, "right")
        owner, index = expand(first, np.maximum(last - first, 0))
        src_all.append(src[owner])
        dst_all.append(index)
    if not src_all:
        return np.arange(n, dtype=np.int64)
    return connected_components(n, np.concatenate(src_all), np.concatenate(dst_all))


def _wall(raster: Raster, free: FreeIntervals, floor: FloatArray, labels: IntArray,
          component: int, zones: KillZones, delta: float, z_hi: float) -> _Wall:
    """What bounds one piece of free space: the zones (and the terrain) that take the altitudes
    of its intervals from the neighbouring columns outside it (holes inside it filled, so that
    an obstacle it surrounds is not named), and the zones that cap it from above; whether it
    reaches the map's edge."""
    mine = labels == component
    cells = free.cell[mine]
    footprint = np.zeros(raster.size, dtype=bool)
    footprint[cells] = True
    grid = footprint.reshape(raster.ny, raster.nx)
    edge = bool(grid[0].any() or grid[-1].any() or grid[:, 0].any() or grid[:, -1].any())
    outside = _reaches_border(raster, ~footprint)
    j, i = np.divmod(cells, raster.nx)
    lo, hi = free.lo[mine], free.hi[mine]
    touch_cell, touch_lo, touch_hi = [], [], []
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ok = (i + di >= 0) & (i + di < raster.nx) & (j + dj >= 0) & (j + dj < raster.ny)
        nb = (j[ok] + dj) * raster.nx + (i[ok] + di)
        out = outside[nb]
        touch_cell.append(nb[out])
        touch_lo.append(lo[ok][out])
        touch_hi.append(hi[ok][out])
    ring = np.concatenate(touch_cell)
    ring_lo, ring_hi = np.concatenate(touch_lo), np.concatenate(touch_hi)
    # caps: intervals that end below the ceiling end at a zone
    capped = hi < z_hi - EPS
    cap_cell, cap_z = cells[capped], hi[capped]
    side, terrain = _zones_over(raster, zones, delta, ring, ring_lo, ring_hi)
    caps, _ = _zones_over(raster, zones, delta, cap_cell, cap_z - EPS, cap_z + EPS)
    named = side | caps
    return _Wall(sorted(named), terrain, edge)


def grid_labels(raster: Raster, mask: BoolArray, *, diagonal: bool) -> IntArray:
    """Component labels (ny * nx,) of the nodes of ``mask`` joined through ``mask`` (4
    neighbours, or 8 with ``diagonal``); nodes outside it keep labels of their own."""
    grid = np.arange(raster.size, dtype=np.int64).reshape(raster.ny, raster.nx)
    m = mask.reshape(raster.ny, raster.nx)
    pairs = [(grid[:, :-1], grid[:, 1:], m[:, :-1] & m[:, 1:]),
             (grid[:-1], grid[1:], m[:-1] & m[1:])]
    if diagonal:
        pairs += [(grid[:-1, :-1], grid[1:, 1:], m[:-1, :-1] & m[1:, 1:]),
                  (grid[:-1, 1:], grid[1:, :-1], m[:-1, 1:] & m[1:, :-1])]
    a = np.concatenate([u[ok] for u, _, ok in pairs])
    b = np.concatenate([v[ok] for _, v, ok in pairs])
    return connected_components(raster.size, a, b)


def _reaches_border(raster: Raster, mask: BoolArray) -> BoolArray:
    """The nodes of ``mask`` (ny * nx,) joined to the raster's border through ``mask`` (4
    neighbours): the outside of the complement, its holes left out."""
    labels = grid_labels(raster, mask, diagonal=False)
    border = np.zeros((raster.ny, raster.nx), dtype=bool)
    border[[0, -1], :] = border[:, [0, -1]] = True
    touching = np.unique(labels[(border.reshape(-1) & mask)])
    out: BoolArray = mask & np.isin(labels, touching)
    return out


def _zones_over(raster: Raster, zones: KillZones, delta: float, cells: IntArray,
                lo: FloatArray, hi: FloatArray) -> tuple[set[int], bool]:
    """The zones (shrunk as on the optimistic raster) whose span at node ``cells[q]`` meets the
    altitudes (lo[q], hi[q]), and whether their union leaves any of some [lo[q], hi[q]] open
    (then something else, the terrain, closes it)."""
    if cells.size == 0:
        return set(), False
    unique, back = np.unique(cells, return_inverse=True)
    spans = zone_spans(raster, zones, widen=-delta, cells=unique)
    order = np.argsort(spans.cell, kind="stable")
    s_cell, s_zone = spans.cell[order], spans.zone[order]
    s_lo, s_hi = spans.lo[order], spans.hi[order]
    first = np.searchsorted(s_cell, unique, "left")[back]
    last = np.searchsorted(s_cell, unique, "right")[back]
    query, pick = expand(first, last - first)
    meets = (s_lo[pick] < hi[query]) & (s_hi[pick] > lo[query])
    query, pick = query[meets], pick[meets]
    taken = ZoneSpans(query, s_zone[pick], s_lo[pick], s_hi[pick])
    left = free_intervals(len(cells), taken, lo, float(lo.min()), hi, touching_free=False)
    return {int(k) for k in np.unique(s_zone[pick])}, bool((left.hi - left.lo > 1e-6).any())


__all__ = ["LEVELS", "obstructions"]
