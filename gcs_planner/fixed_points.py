"""Fixed points of a path: user vias and automatic Intermediate Fixed points (IF, paper §III.C).

The rotated frame's external restriction (SPEC §2.7) makes every planned path monotone along x',
the start -> goal direction: it can never go backwards. When the start (or the goal) is crowded,
every way out of it within +-90 deg of that direction is blocked (the paper's eta_1 > 90 deg) and
no path can satisfy the restriction. The paper remedies this by hand with an IF; here it is placed
automatically, and the user's vias are handled the same way: the path is cut at every fixed point
into legs, each planned in its own rotated frame (see :mod:`gcs_planner.planners`, ``plan``).

The geometry works on a raster of *columns* (x, y) of the map. A column is blocked when no
altitude in the mission space is usable there: a kill zone covers it from the terrain to the
ceiling (every cylinder, and a ball tall enough), or the terrain itself reaches the ceiling, or it
lies outside the map. Radars are never obstacles (their risk is a preference, not a constraint),
and neither are balls the UAV can fly over.

- :func:`restriction_met`: some path monotone along a -> b joins a and b through free columns.
- :func:`is_crowded`: every path leaving a monotone along a -> b is blocked before it reaches the
  line through b perpendicular to a -> b ("every way out within +-90 deg is blocked").
- :func:`automatic_points`: where the restriction fails and an end is crowded, the shortest
  free path from a to b (:func:`shortest_free_path`: Dijkstra on the raster, obstacles inflated
  by a clearance, then pulled taut) is cut at IFs (:func:`split_points`) so that each piece is
  monotone along its own chord (every heading within :data:`MAX_HEADING_DEG` of it): the paper's
  eta_2 < 90 deg, with a margin.
- :func:`plan_route`: the fixed points of a scenario (vias and IFs), N_w shared among the legs
  (:func:`allocate_waypoints`), and each leg's problem (:meth:`Route.leg_problems`).
- :class:`JoinedLegs`: the legs' optimizers stepped together, their paths joined into whole
  paths evaluated globally.

The geometry runs once at the start of a plan; without obstacles that reach the ceiling it costs
a terrain bound and nothing else. docs/fixed-points.md has the rules and a figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gcs_planner.errors import ScenarioError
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
from gcs_planner.scenario import Scenario, resolve_point
from gcs_planner.terrain import Flat, Grid, Shekel

if TYPE_CHECKING:
    from gcs_planner.planners.base import PathOptimizer as PathOptimizerLike
    from gcs_planner.planners.base import Population as PopulationLike

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Raster cells across the longer side of the map; more (up to MAX_RASTER_CELLS) when a blocking
#: zone would be less than 4 cells across.
RASTER_CELLS = 200
MAX_RASTER_CELLS = 800
#: Clearances tried, in turn, for the shortest path (scenario units): an IF keeps at least the
#: one that worked from every blocked column.
CLEARANCES = (0.3, 0.15, 0.08, 0.0)
#: The headings of each piece of the shortest path stay within this angle of the piece's chord,
#: which leaves the planned path room around it (the restriction itself allows < 90 deg).
MAX_HEADING_DEG = 75.0
#: Height of an IF above the terrain (scenario units), within the bounds' z.
IF_HEIGHT = 0.15
#: A leg cut at IFs searches the bounding box of its piece of the shortest path widened by this
#: fraction of the piece's length, and at least by REGION_MIN of the map's size.
REGION_MARGIN = 0.5
REGION_MIN = 0.1
#: Share of the turning limit by which a leg arriving at a fixed point, as it is planned, may
#: deviate from the fixed point's heading (the leg leaving it gets the rest).
ARRIVAL_SHARE = 0.75
#: Candidate IFs along the shortest path, and the shortest piece it may be cut into (a fraction
#: of its length).
CUT_CANDIDATES = 200
MIN_PIECE = 0.05
#: At most this many IFs are inserted on one leg.
MAX_IFS_PER_LEG = 6


@dataclass(frozen=True)
class FreeSpace:
    """Blocked columns of the map on a regular raster of nodes (x_lo + i dx, y_lo + j dy)."""

    x0: float
    y0: float
    dx: float
    dy: float
    blocked: BoolArray  # (ny, nx), [j, i]

    @classmethod
    def from_problem(cls, problem: Problem, *, cells: int = RASTER_CELLS) -> FreeSpace:
        """Rasterise ``problem``'s hard obstacles (kill zones that reach the ceiling, terrain at
        the ceiling). A map without any has no blocked column, found without a raster."""
        b = problem.bounds
        width, height = b[0, 1] - b[0, 0], b[1, 1] - b[1, 0]
        z_lo, z_hi = float(b[2, 0]), float(b[2, 1])
        missiles = slice(0, problem.n_missiles)
        centre = problem.threat_centre[missiles]
        radius = problem.threat_radius[missiles]
        cylinder = problem.threat_vertical_weight[missiles] == 0
        # a ball can block a column only if it reaches the ceiling
        hard = cylinder | (centre[:, 2] + radius >= z_hi)
        terrain_high = _terrain_may_reach(problem, z_hi)
        step = max(width, height) / cells
        if hard.any():  # 4 cells across the smallest zone, within MAX_RASTER_CELLS
            step = max(min(step, float(radius[hard].min()) / 4),
                       max(width, height) / MAX_RASTER_CELLS)
        nx = round(width / step) + 1
        ny = round(height / step) + 1
        dx, dy = width / (nx - 1), height / (ny - 1)
        blocked = np.zeros((ny, nx), dtype=bool)
        if not (hard.any() or terrain_high):
            return cls(float(b[0, 0]), float(b[1, 0]), dx, dy, blocked)
        xs = b[0, 0] + dx * np.arange(nx)
        ys = b[1, 0] + dy * np.arange(ny)
        ground = None
        if terrain_high or (hard & ~cylinder).any():
            ground = problem.terrain.height_clamped(*np.meshgrid(xs, ys))
            if terrain_high:
                blocked |= ground >= z_hi
        if hard.any():
            c, r, cyl = centre[hard], radius[hard], cylinder[hard]
            # each zone's window of nodes, all zones at once
            half = math.ceil(float(r.max()) / min(dx, dy)) + 1
            offsets = np.arange(-half, half + 1)
            ci = np.rint((c[:, 0] - b[0, 0]) / dx).astype(np.int64)
            cj = np.rint((c[:, 1] - b[1, 0]) / dy).astype(np.int64)
            ii = np.clip(ci[:, None, None] + offsets[None, None, :], 0, nx - 1)
            jj = np.clip(cj[:, None, None] + offsets[None, :, None], 0, ny - 1)
            ii, jj = np.broadcast_arrays(ii, jj)
            rho2 = (xs[ii] - c[:, 0, None, None]) ** 2 + (ys[jj] - c[:, 1, None, None]) ** 2
            inside = rho2 <= (r**2)[:, None, None]
            if ground is not None:
                # a ball blocks a column when its chord there spans the terrain to the ceiling
                half_chord = np.sqrt(np.maximum(r[:, None, None] ** 2 - rho2, 0.0))
                floor = np.maximum(ground[jj, ii], z_lo)
                spans = ((c[:, 2, None, None] - half_chord <= floor)
                         & (c[:, 2, None, None] + half_chord >= z_hi))
                inside &= cyl[:, None, None] | spans
            blocked[jj[inside], ii[inside]] = True
        return cls(float(b[0, 0]), float(b[1, 0]), dx, dy, blocked)

    @cached_property
    def clearance_map(self) -> FloatArray:
        """Distance from each node to the nearest blocked one (the map's edge is not blocked)."""
        if self.open:
            return np.full(self.blocked.shape, np.inf)
        from scipy import ndimage  # scipy's imports cost ~0.3 s; most plans never get here

        out: FloatArray = ndimage.distance_transform_edt(~self.blocked,
                                                         sampling=(self.dy, self.dx))
        return out

    @property
    def open(self) -> bool:
        """No column of the map is blocked."""
        return not bool(self.blocked.any())

    def nodes(self, points: FloatArray) -> tuple[IntArray, IntArray, BoolArray]:
        """Nearest node (i, j) of each point (..., >= 2) and whether the point is on the map."""
        ny, nx = self.blocked.shape
        fi = (points[..., 0] - self.x0) / self.dx
        fj = (points[..., 1] - self.y0) / self.dy
        eps = 1e-9
        on_map: BoolArray = ((fi >= -eps) & (fi <= nx - 1 + eps)
                             & (fj >= -eps) & (fj <= ny - 1 + eps))
        i = np.clip(np.rint(fi), 0, nx - 1).astype(np.int64)
        j = np.clip(np.rint(fj), 0, ny - 1).astype(np.int64)
        return i, j, on_map

    def blocked_at(self, points: FloatArray) -> BoolArray:
        """Whether the column under each point (..., >= 2) is blocked (outside the map: yes)."""
        i, j, on_map = self.nodes(points)
        out: BoolArray = ~on_map | self.blocked[j, i]
        return out

    def point(self, i: IntArray, j: IntArray) -> FloatArray:
        out: FloatArray = np.stack([self.x0 + i * self.dx, self.y0 + j * self.dy], axis=-1)
        return out


def _terrain_may_reach(problem: Problem, z_hi: float) -> bool:
    """Whether the terrain may reach the ceiling somewhere on the map: an exact bound for the
    terrains of SPEC §1 (for Shekel, each peak's term is bounded over coarse cells), so that a
    map without high ground is never rasterised."""
    terrain, b = problem.terrain, problem.bounds
    if isinstance(terrain, Flat):
        return terrain.level >= z_hi
    if isinstance(terrain, Grid):
        heights = terrain.height(*np.meshgrid(terrain.xs, terrain.ys))
        return float(heights.max()) >= z_hi  # bilinear: the maximum is at a node
    if isinstance(terrain, Shekel):
        n = 41
        xs = np.linspace(b[0, 0], b[0, 1], n)
        ys = np.linspace(b[1, 0], b[1, 1], n)
        gx, gy = np.meshgrid(xs, ys)
        half_diagonal = math.hypot(xs[1] - xs[0], ys[1] - ys[0]) / 2
        r = np.hypot(gx[..., None] - terrain.a1, gy[..., None] - terrain.a2)
        near = np.maximum(r - half_diagonal, 0.0)
        bound = (terrain.scale / (near**2 + terrain.c)).sum(axis=-1)
        return float(bound.max()) >= z_hi
    return True  # unknown terrain: look at the raster


@dataclass(frozen=True)
class _Sweep:
    reaches_target: bool
    reaches_line: bool


def _monotone_sweep(space: FreeSpace, a: FloatArray, b: FloatArray) -> _Sweep:
    """Free columns reachable from ``a`` by paths whose x' (along a -> b) never decreases, on a
    raster aligned with a -> b (cells sampled from the map's raster; off the map is blocked):
    column by column, a free run of cells across the column is reached when it holds a cell
    whose neighbour in the previous column was reached. Stops at b's column."""
    a2, b2 = np.asarray(a[:2], dtype=np.float64), np.asarray(b[:2], dtype=np.float64)
    length = float(np.hypot(*(b2 - a2)))
    u = (b2 - a2) / length
    v = np.array([-u[1], u[0]])
    h = min(space.dx, space.dy)
    ny, nx = space.blocked.shape
    corners = np.array([[space.x0, space.y0], [space.x0 + (nx - 1) * space.dx, space.y0],
                        [space.x0, space.y0 + (ny - 1) * space.dy],
                        [space.x0 + (nx - 1) * space.dx, space.y0 + (ny - 1) * space.dy]])
    s, t = (corners - a2) @ u, (corners - a2) @ v
    col = np.arange(math.floor(s.min() / h), math.ceil(s.max() / h) + 1)
    row = np.arange(math.floor(t.min() / h), math.ceil(t.max() / h) + 1)
    target_col = round(length / h)
    col = col[col >= 0]  # x' < 0 is behind a, never reached
    pts = a2 + (col[:, None, None] * h) * u + (row[None, :, None] * h) * v
    free = ~space.blocked_at(pts)  # (columns, rows)
    r0 = int(np.flatnonzero(row == 0)[0])
    free[0, r0] = True
    if target_col < len(col):
        free[target_col, r0] = True
    reach = np.zeros(len(row), dtype=bool)
    reach[r0] = True
    reaches_line = False
    reaches_target = False
    for k in range(len(col)):
        f = free[k]
        seeds = reach & f
        if not seeds.any():
            break
        run = np.cumsum(~f)
        seeded = np.bincount(run[seeds], minlength=len(row) + 1) > 0
        reach = f & seeded[run]
        if k >= target_col:
            reaches_line = True
            if k == target_col:
                reaches_target = bool(reach[r0])
            break
    return _Sweep(reaches_target, reaches_line)


def restriction_met(space: FreeSpace, a: FloatArray, b: FloatArray) -> bool:
    """Whether some path monotone along a -> b (the external restriction of a frame from a to b)
    joins a to b through free columns."""
    return space.open or _monotone_sweep(space, a, b).reaches_target


def is_crowded(space: FreeSpace, a: FloatArray, b: FloatArray) -> bool:
    """Whether ``a`` is crowded with respect to ``b``: every path that leaves ``a`` with x'
    (along a -> b) never decreasing, i.e. every way out within +-90 deg of a -> b, is blocked
    before the line through ``b`` perpendicular to a -> b (eta_1 > 90 deg). ``b`` crowded with
    respect to ``a`` is the same test from the other end."""
    return not space.open and not _monotone_sweep(space, a, b).reaches_line


@dataclass(frozen=True)
class Detour:
    """The shortest free path from a to b, pulled taut (vertices (n, 2)), and its clearance."""

    vertices: FloatArray
    clearance: float

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.vertices, axis=0).T).sum())

    def heading_at(self, arc: float) -> FloatArray:
        """The unit direction (x, y) of the path ``arc`` along it."""
        seg = np.diff(self.vertices, axis=0)
        length = np.hypot(*seg.T)
        seg, length = seg[length > 0], length[length > 0]
        k = min(int(np.searchsorted(np.cumsum(length), arc)), len(seg) - 1)
        out: FloatArray = seg[k] / length[k]
        return out

    def region(self, arc0: float, arc1: float, bounds: FloatArray) -> FloatArray:
        """Where a leg following the path from ``arc0`` to ``arc1`` searches: the piece's
        bounding box widened by :data:`REGION_MARGIN` of its length (at least
        :data:`REGION_MIN` of the map's size) on every side, within ``bounds`` (2, 2)."""
        ends = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.vertices, axis=0).T))])
        inner = self.vertices[(ends > arc0) & (ends < arc1)]
        pts = np.vstack([self.at(arc0)[None], inner, self.at(arc1)[None]])
        size = float(np.max(bounds[:, 1] - bounds[:, 0]))
        pad = max(REGION_MARGIN * (arc1 - arc0), REGION_MIN * size)
        lo = np.maximum(pts.min(axis=0) - pad, bounds[:, 0])
        hi = np.minimum(pts.max(axis=0) + pad, bounds[:, 1])
        out: FloatArray = np.column_stack([lo, hi])
        return out

    def at(self, arc: float) -> FloatArray:
        """The point ``arc`` along the path from its start."""
        seg = np.diff(self.vertices, axis=0)
        ends = np.cumsum(np.hypot(*seg.T))
        k = min(int(np.searchsorted(ends, arc)), len(seg) - 1)
        start = ends[k] - float(np.hypot(*seg[k]))
        t = 0.0 if ends[k] == start else (arc - start) / (ends[k] - start)
        out: FloatArray = self.vertices[k] + min(max(t, 0.0), 1.0) * seg[k]
        return out


def shortest_free_path(space: FreeSpace, a: FloatArray, b: FloatArray) -> Detour | None:
    """Dijkstra over the raster's free nodes (8 neighbours), obstacles inflated by the first
    clearance of :data:`CLEARANCES` that lets a reach b; then each vertex is joined to the
    farthest later one in sight. None when no clearance does."""
    nx = space.blocked.shape[1]
    distance = space.clearance_map
    ia, ja, _ = space.nodes(np.asarray(a[:2])[None])
    ib, jb, _ = space.nodes(np.asarray(b[:2])[None])
    src, dst = int(ja[0] * nx + ia[0]), int(jb[0] * nx + ib[0])
    for clearance in CLEARANCES:
        free = distance > clearance
        free.flat[[src, dst]] = True
        order = _grid_path(free, src, dst, space.dx, space.dy)
        if order is None:
            continue
        j, i = np.divmod(order, nx)
        raw = space.point(i, j)
        raw[0], raw[-1] = a[:2], b[:2]
        return Detour(_pull_taut(space, free, raw), clearance)
    return None


def _grid_path(free: BoolArray, src: int, dst: int, dx: float, dy: float) -> IntArray | None:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    ny, nx = free.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    weights: list[FloatArray] = []
    diagonal = math.hypot(dx, dy)
    for (sj, si), w in (((0, 1), dx), ((1, 0), dy), ((1, 1), diagonal), ((1, -1), diagonal)):
        a_sl = (slice(0, ny - sj), slice(max(0, -si), nx - max(0, si)))
        b_sl = (slice(sj, ny), slice(max(0, si), nx - max(0, -si)) if si >= 0 else
                slice(0, nx + si))
        ok = free[a_sl] & free[b_sl]
        if sj and si:  # no corner cutting: both side neighbours free too
            ok &= free[(slice(0, ny - sj), b_sl[1])] & free[(slice(sj, ny), a_sl[1])]
        rows.append(index[a_sl][ok])
        cols.append(index[b_sl][ok])
        weights.append(np.full(int(ok.sum()), w))
    r, c, w_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    graph = coo_matrix((w_all, (r, c)), shape=(ny * nx, ny * nx)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True,
                          min_only=False)
    if not np.isfinite(dist[dst]):
        return None
    order = [dst]
    while order[-1] != src:
        order.append(int(pred[order[-1]]))
    return np.array(order[::-1], dtype=np.int64)


def _pull_taut(space: FreeSpace, free: BoolArray, raw: FloatArray) -> FloatArray:
    """Greedy line-of-sight shortcuts along the raster path ``raw`` (n, 2): from each kept
    vertex, on to the farthest later vertex whose segment crosses only free nodes."""
    step = min(space.dx, space.dy) / 2
    kept = [0]
    n = len(raw)
    while kept[-1] < n - 1:
        k = kept[-1]
        later = raw[k + 1:]
        span = np.hypot(*(later - raw[k]).T)
        samples = math.ceil(float(span.max()) / step) + 1
        t = np.linspace(0.0, 1.0, samples)
        pts = raw[k] + t[None, :, None] * (later - raw[k])[:, None, :]
        i, j, _ = space.nodes(pts)
        seen = np.asarray(free[j, i].all(axis=1))
        seen[0] = True  # the next raster node is always in sight
        kept.append(k + 1 + int(np.flatnonzero(seen).max()))
    out: FloatArray = raw[kept]
    return out


def split_points(detour: Detour, *, max_heading_deg: float = MAX_HEADING_DEG,
                 keep_out: tuple[FloatArray, FloatArray] | None = None,
                 max_splits: int = MAX_IFS_PER_LEG) -> list[float]:
    """Where to cut the taut path (arc lengths from its start) into pieces each monotone along
    its own chord, with every heading within ``max_heading_deg`` of it; [] when the whole path
    already is, or when no ``max_splits`` cuts do. ``keep_out`` (centres (K, 2), radii (K,)):
    discs a cut may not fall in.

    Candidate cuts lie every 1/:data:`CUT_CANDIDATES` of the length. The cuts are the fewest
    candidates that do it, and among those the ones with the largest margin: the least, over the
    pieces, of the cos between a piece's chord and its headings, so that the pieces share the
    heading change the detour needs about evenly. No piece is shorter than
    :data:`MIN_PIECE` of the length. (A dynamic programme over the candidates.)"""
    v = detour.vertices
    seg = np.diff(v, axis=0)
    seg_len = np.hypot(*seg.T)
    keep = seg_len > 0
    v = np.vstack([v[:1], v[1:][keep]])
    seg, seg_len = seg[keep], seg_len[keep]
    heading = seg / seg_len[:, None]
    limit = math.cos(math.radians(max_heading_deg))
    if _worst_cos(heading, v[-1] - v[0]) >= limit:
        return []
    total = float(seg_len.sum())
    arc_at_vertex = np.concatenate([[0.0], np.cumsum(seg_len)])
    n = CUT_CANDIDATES
    arc = np.concatenate([[0.0], (np.arange(n) + 0.5) * total / n, [total]])  # a, cuts, b
    which = np.clip(np.searchsorted(arc_at_vertex, arc, side="right") - 1, 0, len(seg) - 1)
    pts = v[which] + (arc - arc_at_vertex[which])[:, None] * heading[which]
    pts[-1] = v[-1]
    allowed = np.ones(len(pts), dtype=bool)
    if keep_out is not None and len(keep_out[1]):
        centres, radii = keep_out
        d = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
        allowed = ~(d <= radii[None, :]).any(axis=1)
    allowed[[0, -1]] = True
    # margin[i, j] of the piece from node i to node j > i: its chord against its headings
    chord = pts[None, :, :] - pts[:, None, :]
    norm = np.hypot(chord[..., 0], chord[..., 1])
    unit = chord / np.where(norm > 0, norm, 1.0)[..., None]
    cos = unit @ heading.T  # [i, j, segment]
    k = np.arange(len(seg))
    covered = (k >= which[:, None, None]) & (k <= which[None, :, None])
    margin = np.where(covered, cos, np.inf).min(axis=-1)
    ok = (np.triu(np.ones(margin.shape, dtype=bool), 1) & (norm >= MIN_PIECE * total)
          & allowed[None, :] & (margin >= limit))
    margin = np.where(ok, margin, -np.inf)
    # score[j]: the best least margin of pieces from a to node j; one more piece per round
    score = np.full(len(pts), -np.inf)
    score[0] = np.inf
    back: list[IntArray] = []
    for _ in range(max_splits + 1):
        both = np.minimum(score[:, None], margin)  # [i, j]
        best_i = np.argmax(both, axis=0)
        score = both[best_i, np.arange(len(pts))]
        back.append(best_i)
        if score[-1] > -np.inf:
            node = len(pts) - 1
            cuts = []
            for step_back in reversed(back[1:]):
                node = int(step_back[node])
                cuts.append(float(arc[node]))
            return cuts[::-1]
    return []


def piece_margin(polyline: FloatArray) -> float:
    """The least cos between a polyline's chord and its headings (n, >= 2) -> float: above 0
    when it is monotone along its chord, above cos 75 deg when every heading is within 75 deg."""
    return _worst_cos(np.diff(polyline[:, :2], axis=0), polyline[-1, :2] - polyline[0, :2])


def _worst_cos(headings: FloatArray, chord: FloatArray) -> float:
    """The least cos between the chord and the (non-zero) segment vectors."""
    n = np.hypot(*headings.T)
    h = headings[n > 0] / n[n > 0, None]
    c = chord / np.hypot(*chord)
    return float((h @ c).min())


def _piece_cos(heading: FloatArray, which: IntArray, chord: FloatArray, *,
               upto: bool) -> FloatArray:
    """For each candidate (on segment which[m], chord[m] its piece's chord): the least cos
    between the chord and the headings of the segments of its piece (up to and including its own
    segment, or from it on)."""
    norm = np.hypot(*chord.T)
    unit = chord / np.where(norm > 0, norm, 1.0)[:, None]
    cos = unit @ heading.T  # (m, segments)
    k = np.arange(heading.shape[0])[None, :]
    mask = k <= which[:, None] if upto else k >= which[:, None]
    out: FloatArray = np.where(mask, cos, np.inf).min(axis=1)
    out[norm == 0] = -1.0
    return out


@dataclass(frozen=True)
class Route:
    """The fixed points of a plan, start and goal included, in path order.

    ``points`` (m + 2, 3); ``headings`` (m + 2, 3) the horizontal direction the path should keep
    through each fixed point (NaN: none; always so at start and goal); ``automatic[k]`` tells
    whether point k is an IF (start, goal and vias: False); ``legs[l]`` is the number of points
    of leg l (both its ends included); ``problem`` is the whole path's problem, its fixed points
    exempt from the terrain check."""

    points: FloatArray
    headings: FloatArray
    automatic: tuple[bool, ...]
    legs: tuple[int, ...]
    problem: Problem
    #: (legs, 2, 2) x and y bounds each leg searches in (NaN: the map's)
    regions: FloatArray | None = None
    #: per leg: planned from its end towards its start (the legs into a crowded goal)
    backwards: tuple[bool, ...] = ()

    @property
    def fixed_points(self) -> FloatArray:
        """The fixed points between start and goal, (m, 3)."""
        out: FloatArray = self.points[1:-1]
        return out

    @property
    def n_waypoints(self) -> int:
        """Points of the joined path: every leg's, each fixed point counted once."""
        return sum(self.legs) - (len(self.legs) - 1)

    def leg_problems(self) -> list[Problem]:
        """Each leg's problem, as it is planned: its own end points, its search region, and the
        headings of the fixed points at its ends.

        A leg into a crowded goal is planned backwards, from the goal (the mirror image of a
        crowded start, so that the waypoints near the obstacle evolve first): its problem runs
        from its end to its start, with the slope bounds mirrored. At a fixed point the turning
        limit is shared between the two legs meeting there: a leg that arrives there, as it is
        planned, may deviate from the heading by :data:`ARRIVAL_SHARE` of the limit, one that
        leaves by the rest (waypoints evolve in order, so the last one of an arriving leg has
        the least room to adapt); two arriving or two leaving legs share it equally."""
        n = len(self.legs)
        back = self.backwards or (False,) * n
        turn = self.problem.max_turn_rad
        # share[k][0]: of leg k at its start (as a path, a -> b), share[k][1]: at its end
        share = [[0.0, 0.0] for _ in range(n)]
        for k in range(1, n):
            arrives = not back[k - 1]  # leg k - 1 arrives at point k as planned
            leaves = not back[k]  # leg k leaves point k as planned
            first = ARRIVAL_SHARE if arrives and leaves else (
                1 - ARRIVAL_SHARE if not arrives and not leaves else 0.5)
            share[k - 1][1], share[k][0] = first, 1.0 - first
        out = []
        for k in range(n):
            a, b = self.points[k], self.points[k + 1]
            ha, hb = self.headings[k], self.headings[k + 1]
            bounds = self.problem.bounds
            if self.regions is not None and not np.isnan(self.regions[k]).any():
                bounds = np.vstack([self.regions[k], bounds[2:]])
            start_h = None if np.isnan(ha).any() else ha
            goal_h = None if np.isnan(hb).any() else hb
            tol_a, tol_b = turn * share[k][0], turn * share[k][1]
            if back[k]:
                leg = replace(self.problem.leg(b, a), bounds=bounds,
                              slope_lo=-self.problem.slope_hi, slope_hi=-self.problem.slope_lo,
                              start_heading=None if goal_h is None else -goal_h,
                              goal_heading=None if start_h is None else -start_h,
                              start_tolerance=tol_b, goal_tolerance=tol_a)
            else:
                leg = replace(self.problem.leg(a, b), bounds=bounds, start_heading=start_h,
                              goal_heading=goal_h, start_tolerance=tol_a, goal_tolerance=tol_b)
            out.append(leg)
        return out

    def fixed_indices(self) -> tuple[int, ...]:
        """Index of each fixed point in the joined path."""
        ends = np.cumsum([n - 1 for n in self.legs])
        return tuple(int(k) for k in ends[:-1])


def allocate_waypoints(lengths: Sequence[float], n_waypoints: int) -> list[int]:
    """Intermediate waypoints of each leg when a path of ``n_waypoints`` points (SPEC's N_w:
    start, fixed points and goal included) is cut into legs of these ``lengths``.

    The K = N_w - (legs + 1) intermediate waypoints are shared in proportion to length, each leg
    keeping at least one: every leg starts with one and each further waypoint goes to the leg
    furthest below its share K * length / total (ties: the earlier leg). When N_w is too small
    for one each, each leg gets one (the path then has 2 legs + 1 points)."""
    n_legs = len(lengths)
    if n_legs == 0:
        raise ValueError("no legs")
    total_int = max(n_waypoints - (n_legs + 1), n_legs)
    d = np.asarray(lengths, dtype=np.float64)
    share = total_int * d / d.sum() if d.sum() > 0 else np.full(n_legs, total_int / n_legs)
    count = np.ones(n_legs, dtype=np.int64)
    for _ in range(total_int - n_legs):
        count[int(np.argmax(share - count))] += 1
    return [int(c) for c in count]


def user_points(scenario: Scenario, problem: Problem) -> FloatArray:
    """Start, the resolved vias, goal (n, 3); a via that coincides horizontally with the point
    before it is rejected, naming it (a leg needs a direction)."""
    vias = [resolve_point(v, problem.terrain) for v in scenario.vias]
    points = np.vstack([problem.start, np.array(vias, dtype=np.float64).reshape(-1, 3),
                        problem.goal])
    last = len(points) - 1
    for k in range(1, len(points)):
        if np.hypot(*(points[k, :2] - points[k - 1, :2])) == 0:
            if k < last:
                before = "the start" if k == 1 else f"vias.{k - 2}"
                raise ScenarioError(f"vias.{k - 1}", f"{scenario.vias[k - 1]} coincides "
                                    f"horizontally with {before}")
            raise ScenarioError(f"vias.{k - 2}", f"{scenario.vias[k - 2]} coincides "
                                "horizontally with the goal")
    return points


@dataclass(frozen=True)
class Cuts:
    """IFs for one leg between two fixed points: ``points`` (k, 3), their ``headings`` (k, 3),
    the shortest free path's direction through each, and the ``lengths`` of the k + 1 pieces
    the leg is cut into."""

    points: FloatArray
    headings: FloatArray
    lengths: list[float]
    #: (k + 1, 2, 2) [[x_lo, x_hi], [y_lo, y_hi]] the search region of each piece's leg; NaN:
    #: the whole map
    regions: FloatArray
    #: per piece: planned from b towards a (the pieces that lead into a crowded b)
    from_goal: tuple[bool, ...] = (False,)


def automatic_points(problem: Problem, a: FloatArray, b: FloatArray,
                     space: FreeSpace) -> Cuts:
    """The IFs to insert between fixed points ``a`` and ``b``: none when the leg a -> b meets the
    restriction, none when neither end is crowded (nothing an IF at an end is meant to fix),
    otherwise the cuts of :func:`split_points` on the shortest free path, each
    :data:`IF_HEIGHT` above the terrain, headed along that path. The pieces that lead into a
    crowded b are to be planned from b (``from_goal``): all of them when only b is crowded, those
    of the second half of the path when both ends are."""
    none = Cuts(np.empty((0, 3)), np.empty((0, 3)), [float(np.hypot(*(b[:2] - a[:2])))],
                np.full((1, 2, 2), np.nan))
    if space.open or restriction_met(space, a, b):
        return none
    if not (is_crowded(space, a, b) or is_crowded(space, b, a)):
        return none
    detour = shortest_free_path(space, a, b)
    if detour is None:
        return none
    m = slice(0, problem.n_missiles)
    keep_out = (problem.threat_centre[m, :2], problem.threat_radius[m] + detour.clearance / 2)
    cuts = split_points(detour, keep_out=keep_out)
    if not cuts:
        return none
    xy = np.array([detour.at(arc) for arc in cuts])
    heading = np.array([detour.heading_at(arc) for arc in cuts])
    z_lo, z_hi = problem.bounds[2]
    ground = problem.terrain.height(xy[:, 0], xy[:, 1])
    points = np.column_stack([xy, np.clip(ground + IF_HEIGHT, z_lo, z_hi)])
    headings = np.column_stack([heading, np.zeros(len(heading))])
    ends = [0.0, *cuts, detour.length]
    pieces = np.diff(ends)
    regions = np.array([detour.region(ends[k], ends[k + 1], problem.bounds[:2])
                        for k in range(len(cuts) + 1)])
    if not is_crowded(space, a, b):
        from_goal = (True,) * len(pieces)
    elif is_crowded(space, b, a):
        middle = (np.array(ends[:-1]) + np.array(ends[1:])) / 2
        from_goal = tuple(bool(m > detour.length / 2) for m in middle)
    else:
        from_goal = (False,) * len(pieces)
    return Cuts(points, headings, [float(x) for x in pieces], regions, from_goal)


def through_heading(before: FloatArray, point: FloatArray, after: FloatArray) -> FloatArray:
    """The direction a path should keep through a via: the bisector of the horizontal
    directions from the point before and to the point after; NaN when they are opposite."""
    u = point[:2] - before[:2]
    v = after[:2] - point[:2]
    w = u / np.hypot(*u) + v / np.hypot(*v)
    n = float(np.hypot(*w))
    if n < 1e-9:
        return np.full(3, np.nan)
    return np.array([w[0] / n, w[1] / n, 0.0])


def plan_route(scenario: Scenario, problem: Problem) -> Route:
    """The fixed points of ``scenario``: its vias, and where ``planner.auto_fixed_points`` is on,
    the IFs each leg between them needs; then N_w shared among the legs by their lengths (the
    shortest free path's pieces for legs cut at IFs, the straight distance for the others)."""
    user = user_points(scenario, problem)
    points = [user[0]]
    headings = [np.full(3, np.nan)]
    automatic = [False]
    lengths: list[float] = []
    regions: list[FloatArray] = []
    backwards: list[bool] = []
    space = FreeSpace.from_problem(problem) if scenario.planner.auto_fixed_points else None
    for k in range(1, len(user)):
        if space is None:
            lengths.append(float(np.hypot(*(user[k, :2] - user[k - 1, :2]))))
            regions.append(np.full((2, 2), np.nan))
            backwards.append(False)
        else:
            cuts = automatic_points(problem, user[k - 1], user[k], space)
            points.extend(cuts.points)
            headings.extend(cuts.headings)
            automatic.extend([True] * len(cuts.points))
            lengths.extend(cuts.lengths)
            regions.extend(cuts.regions)
            backwards.extend(cuts.from_goal)
        points.append(user[k])
        headings.append(np.full(3, np.nan))
        automatic.append(False)
    pts = np.array(points)
    for k in range(1, len(pts) - 1):
        if not automatic[k]:
            headings[k] = through_heading(pts[k - 1], pts[k], pts[k + 1])
    legs = tuple(k + 2 for k in allocate_waypoints(lengths, scenario.planner.waypoints))
    route = Route(pts, np.array(headings), tuple(automatic), legs, problem, np.array(regions),
                  tuple(backwards))
    if len(legs) == 1:
        return route
    return replace(route, problem=replace(problem, terrain_exempt=route.fixed_indices()))


class JoinedLegs:
    """One optimizer per leg, stepped together, whose populations are joined into whole paths at
    the fixed points, so that :func:`~gcs_planner.planners.base.run_optimizer` keeps the best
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

    def __init__(self, problem: Problem, legs: Sequence[PathOptimizerLike], *,
                 backwards: Sequence[bool] = ()) -> None:
        self.problem = problem
        self.legs = list(legs)
        self.backwards = list(backwards) or [False] * len(self.legs)

    def initialize(self) -> PopulationLike:
        return self._join([leg.initialize() for leg in self.legs])

    def step(self) -> PopulationLike:
        return self._join([leg.step() for leg in self.legs])

    def _join(self, planned: list[PopulationLike]) -> PopulationLike:
        from gcs_planner.planners.base import Population  # planners import this module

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

    def _best_chains(self, pops: list[PopulationLike]) -> IntArray:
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
