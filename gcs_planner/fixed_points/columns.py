"""Columns of the mission space and their usable altitudes.

A column is the vertical line over a point (x, y) of the map. An altitude z of it is unusable when
it lies inside a kill zone widened by ``limits.clearance.zones`` (any shape: a cylinder takes the
whole column, a ball the chord through it), below the terrain plus its clearance, below the
floor or above the ceiling of ``bounds``. What is left of the column is a union of disjoint
closed intervals, the *free intervals*; SPEC §2.13 calls the column blocked when none is left.
A wall may so be built of many overlapping zones none of which spans the column alone.

This module works on a raster of nodes (x0 + i dx, y0 + j dy) and each node's *cell*, the closed
rectangle of half a spacing around it. ``widen`` shifts every zone's radius (and the terrain
bound) so that one node answers for its whole cell: with ``widen = -half_diagonal`` an altitude
is taken as blocked only where it is blocked over the whole cell (the free intervals then hold
every point's free altitudes: a superset, used to prove that no path exists), with
``+half_diagonal`` wherever it is blocked anywhere in the cell (a subset, used to prove that
one does).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem
from gcs_planner.geometry import point_zone_distance
from gcs_planner.scenario import Scenario
from gcs_planner.terrain import Flat, Grid, Shekel, Terrain

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class KillZones:
    """The scenario's kill zones as a flyable path must avoid them (SPEC §1): ``centre`` (K, 3)
    resolved on the terrain, ``radius`` (K,) the zone's radius plus ``limits.clearance.zones``,
    ``cylinder`` (K,) whether the distance is horizontal. Index k is ``missiles[k]``."""

    centre: FloatArray
    radius: FloatArray
    cylinder: BoolArray

    @classmethod
    def of(cls, scenario: Scenario, problem: Problem) -> KillZones:
        margin = scenario.limits.clearance.zones
        radius = np.array([m.radius + margin for m in scenario.missiles], dtype=np.float64)
        cylinder = np.array([m.shape == "cylinder" for m in scenario.missiles], dtype=bool)
        centre = np.asarray(problem.threat_centre[:problem.n_missiles], dtype=np.float64)
        return cls(centre.reshape(-1, 3), radius, cylinder)

    def __len__(self) -> int:
        return len(self.radius)

    def distance(self, points: FloatArray) -> FloatArray:
        """Distance of each point (n, 3) from each zone's centre (n, K): 3-D for balls,
        horizontal for cylinders."""
        return point_zone_distance(points, self.centre, (~self.cylinder).astype(np.float64))


@dataclass(frozen=True)
class Raster:
    """Nodes (x0 + i dx, y0 + j dy), i < nx, j < ny, covering ``bounds``' x and y."""

    x0: float
    y0: float
    dx: float
    dy: float
    nx: int
    ny: int

    @classmethod
    def over(cls, bounds: FloatArray, step: float) -> Raster:
        width, height = float(bounds[0, 1] - bounds[0, 0]), float(bounds[1, 1] - bounds[1, 0])
        nx, ny = max(round(width / step), 1) + 1, max(round(height / step), 1) + 1
        return cls(float(bounds[0, 0]), float(bounds[1, 0]), width / (nx - 1), height / (ny - 1),
                   nx, ny)

    @property
    def xs(self) -> FloatArray:
        out: FloatArray = self.x0 + self.dx * np.arange(self.nx, dtype=np.float64)
        return out

    @property
    def ys(self) -> FloatArray:
        out: FloatArray = self.y0 + self.dy * np.arange(self.ny, dtype=np.float64)
        return out

    @property
    def size(self) -> int:
        return self.nx * self.ny

    @property
    def half_diagonal(self) -> float:
        """The farthest a point of a node's cell lies from the node."""
        return 0.5 * math.hypot(self.dx, self.dy)

    def node_of(self, xy: FloatArray) -> IntArray:
        """Flat index j nx + i of the node nearest each point (..., >= 2), clipped to the map."""
        i = np.clip(np.rint((xy[..., 0] - self.x0) / self.dx), 0, self.nx - 1).astype(np.int64)
        j = np.clip(np.rint((xy[..., 1] - self.y0) / self.dy), 0, self.ny - 1).astype(np.int64)
        out: IntArray = j * self.nx + i
        return out

    def nodes_xy(self, cells: IntArray) -> FloatArray:
        j, i = np.divmod(cells, self.nx)
        out: FloatArray = np.stack([self.x0 + i * self.dx, self.y0 + j * self.dy], axis=-1)
        return out


@dataclass(frozen=True)
class ZoneSpans:
    """Open altitude intervals (lo, hi) each zone takes from the columns of the nodes in its
    footprint: ``cell`` (n,) node index, ``zone`` (n,) index into the zones."""

    cell: IntArray
    zone: IntArray
    lo: FloatArray
    hi: FloatArray


def zone_spans(raster: Raster, zones: KillZones, *, widen: float = 0.0,
               cells: IntArray | None = None) -> ZoneSpans:
    """What each zone, its radius changed by ``widen``, takes from each node's column: all of it
    for a cylinder, the chord (c_z - w, c_z + w), w = sqrt(R^2 - rho^2), for a ball (rho: the
    node's horizontal distance from the centre). Only the nodes strictly inside a footprint
    (rho < R) count; ``cells``: only these nodes (flat indices), else every node."""
    radius = zones.radius + widen
    if cells is not None:
        xy = raster.nodes_xy(cells)
        rho = np.hypot(xy[:, None, 0] - zones.centre[None, :, 0],
                       xy[:, None, 1] - zones.centre[None, :, 1])
        at, zone = np.nonzero(rho < radius[None, :])
        return _spans(cells[at], zone, rho[at, zone], zones, radius)
    found_cell, found_zone, found_rho = [], [], []
    xs, ys = raster.xs, raster.ys
    live = np.flatnonzero(radius > 0)
    # zones with the same window of nodes around their centre's node at once
    half_x = np.ceil(radius[live] / raster.dx).astype(np.int64) + 1
    half_y = np.ceil(radius[live] / raster.dy).astype(np.int64) + 1
    for hx, hy in {(int(x), int(y)) for x, y in zip(half_x, half_y, strict=True)}:
        group = live[(half_x == hx) & (half_y == hy)]
        c = zones.centre[group]
        ci = np.rint((c[:, 0] - raster.x0) / raster.dx).astype(np.int64)
        cj = np.rint((c[:, 1] - raster.y0) / raster.dy).astype(np.int64)
        ii = ci[:, None, None] + np.arange(-hx, hx + 1)[None, None, :]
        jj = cj[:, None, None] + np.arange(-hy, hy + 1)[None, :, None]
        ii, jj = np.broadcast_arrays(ii, jj)
        on_map = (ii >= 0) & (ii < raster.nx) & (jj >= 0) & (jj < raster.ny)
        rho = np.hypot(xs[np.clip(ii, 0, raster.nx - 1)] - c[:, 0, None, None],
                       ys[np.clip(jj, 0, raster.ny - 1)] - c[:, 1, None, None])
        k, jw, iw = np.nonzero(on_map & (rho < radius[group][:, None, None]))
        found_cell.append(jj[k, jw, iw] * raster.nx + ii[k, jw, iw])
        found_zone.append(group[k])
        found_rho.append(rho[k, jw, iw])
    if not found_cell:
        empty = np.empty(0, dtype=np.int64)
        return ZoneSpans(empty, empty, np.empty(0), np.empty(0))
    return _spans(np.concatenate(found_cell), np.concatenate(found_zone),
                  np.concatenate(found_rho), zones, radius)


def _spans(cell: IntArray, zone: IntArray, rho: FloatArray, zones: KillZones,
           radius: FloatArray) -> ZoneSpans:
    half = np.sqrt(np.maximum(radius[zone] ** 2 - rho**2, 0.0))
    cz = zones.centre[zone, 2]
    cyl = zones.cylinder[zone]
    lo = np.where(cyl, -np.inf, cz - half)
    hi = np.where(cyl, np.inf, cz + half)
    return ZoneSpans(cell.astype(np.int64), zone.astype(np.int64), lo, hi)


@dataclass(frozen=True)
class FreeIntervals:
    """The free intervals [lo, hi] of every node's column: sorted by ``cell``, then by ``lo``;
    within a cell they are disjoint."""

    cell: IntArray
    lo: FloatArray
    hi: FloatArray

    def count(self, n_cells: int) -> IntArray:
        out: IntArray = np.bincount(self.cell, minlength=n_cells)
        return out


def free_intervals(n_cells: int, spans: ZoneSpans, floor: FloatArray, z_lo: float,
                   z_hi: float | FloatArray, *, touching_free: bool) -> FreeIntervals:
    """The complement, within [max(floor, z_lo), z_hi], of the union of the zones' open spans
    (``floor`` (n_cells,): the lowest usable altitude of each column, terrain plus clearance;
    ``z_hi``: the ceiling, or each column's).

    ``touching_free``: two spans that touch (or overlap by less than 1e-9) leave the point
    between them free, so that nothing is taken as blocked that is not; otherwise only gaps
    longer than 1e-9 count."""
    cells = np.arange(n_cells, dtype=np.int64)
    top = np.broadcast_to(np.asarray(z_hi, dtype=np.float64), (n_cells,))
    below, above = z_lo - 1.0, float(top.max(initial=z_lo)) + 1.0
    bottom = np.clip(np.maximum(floor, z_lo), below, above)
    cell = np.concatenate([cells, spans.cell, cells])
    lo = np.clip(np.concatenate([np.full(n_cells, below), spans.lo, top]), below, above)
    hi = np.clip(np.concatenate([bottom, spans.hi, np.full(n_cells, above)]), below, above)
    order = np.lexsort((lo, cell))
    cell, lo, hi = cell[order], lo[order], hi[order]
    width = above - below + 1.0
    reach = np.maximum.accumulate((hi - below) + cell * width) - cell * width + below
    tol = -1e-9 if touching_free else 1e-9
    gap = (cell[1:] == cell[:-1]) & (lo[1:] > reach[:-1] + tol)
    start = np.minimum(reach[:-1][gap], lo[1:][gap])
    return FreeIntervals(cell[1:][gap], start, lo[1:][gap])


def terrain_bounds(terrain: Terrain, raster: Raster, radius: float
                   ) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds (ny * nx,) of the terrain's height over the disc of ``radius``
    around each node: the node's height -+ the steepest slope over the disc times ``radius``.
    The slope bound is exact for the terrains of SPEC §1 (Shekel: :func:`shekel_slope_bound`;
    grid: bilinear, so no steeper than the steepest difference between neighbouring heights;
    flat: 0). Another terrain is bounded by its steepest slope between nodes, doubled."""
    gx, gy = np.meshgrid(raster.xs, raster.ys)
    if isinstance(terrain, Flat):
        level = np.full(raster.size, terrain.level)
        return level, level
    height = terrain.height_clamped(gx, gy).reshape(-1)
    slope: FloatArray | float
    if isinstance(terrain, Shekel):
        slope = shekel_slope_bound(terrain, raster, radius)
    elif isinstance(terrain, Grid):
        slope = _grid_summary(terrain)[1]
    else:
        grid = height.reshape(raster.ny, raster.nx)
        slope = 2.0 * math.hypot(np.abs(np.diff(grid, axis=1)).max(initial=0.0) / raster.dx,
                                 np.abs(np.diff(grid, axis=0)).max(initial=0.0) / raster.dy)
    return height - slope * radius, height + slope * radius


_GRID_SUMMARIES: WeakKeyDictionary[Grid, tuple[float, float]] = WeakKeyDictionary()


def _grid_summary(terrain: Grid) -> tuple[float, float]:
    """The highest node of a grid terrain and its steepest slope (bilinear: no steeper than the
    steepest differences between neighbouring nodes along x and along y, combined), read once
    per terrain."""
    if terrain not in _GRID_SUMMARIES:
        table = terrain.height(*np.meshgrid(terrain.xs, terrain.ys))
        slope_x = np.abs(np.diff(table, axis=1)).max(initial=0.0) / np.diff(terrain.xs).min(
            initial=np.inf)
        slope_y = np.abs(np.diff(table, axis=0)).max(initial=0.0) / np.diff(terrain.ys).min(
            initial=np.inf)
        _GRID_SUMMARIES[terrain] = (float(table.max()), math.hypot(slope_x, slope_y))
    return _GRID_SUMMARIES[terrain]


def shekel_slope_bound(terrain: Shekel, raster: Raster, radius: float,
                       coarse_cells: int = 32) -> FloatArray:
    """An upper bound (ny * nx,) of |grad h| of eq. (26) over the disc of ``radius`` around each
    node. A peak's term s / (r^2 + c) has slope f(r) = 2 s r / (r^2 + c)^2, which rises up to
    r = sqrt(c / 3) and falls after, so its largest value over distances [r0, r1] is at r0, r1 or
    that point; the sum over peaks is taken on a coarse raster, each coarse disc holding the
    discs of the nodes nearest to it."""
    width = max(raster.nx * raster.dx, raster.ny * raster.dy)
    coarse = Raster.over(np.array([[raster.x0, raster.x0 + (raster.nx - 1) * raster.dx],
                                   [raster.y0, raster.y0 + (raster.ny - 1) * raster.dy]]),
                         width / coarse_cells)
    reach = coarse.half_diagonal + radius
    cx, cy = np.meshgrid(coarse.xs, coarse.ys)
    r = np.hypot(cx.reshape(-1, 1) - terrain.a1, cy.reshape(-1, 1) - terrain.a2)
    peak = np.clip(np.sqrt(terrain.c / 3.0), np.maximum(r - reach, 0.0), r + reach)
    bound = (2 * terrain.scale * peak / (peak**2 + terrain.c) ** 2).sum(axis=1)
    ci = np.clip(np.rint((raster.xs - coarse.x0) / coarse.dx), 0, coarse.nx - 1).astype(np.int64)
    cj = np.clip(np.rint((raster.ys - coarse.y0) / coarse.dy), 0, coarse.ny - 1).astype(np.int64)
    out: FloatArray = bound[(cj[:, None] * coarse.nx + ci[None, :]).reshape(-1)]
    return out


def terrain_may_reach(problem: Problem, level: float) -> bool:
    """Whether the terrain may reach ``level`` somewhere on the map: an exact bound for the
    terrains of SPEC §1 (for Shekel, each peak's term is bounded over coarse cells), so that a
    map without high ground is never rasterised."""
    terrain, b = problem.terrain, problem.bounds
    if isinstance(terrain, Flat):
        return terrain.level >= level
    if isinstance(terrain, Grid):
        return _grid_summary(terrain)[0] >= level  # bilinear: the maximum is at a node
    if isinstance(terrain, Shekel):
        table = np.concatenate([terrain.a1, terrain.a2, terrain.c, [terrain.scale],
                                np.asarray(b[:2], dtype=np.float64).reshape(-1)])
        return _shekel_ceiling(table.tobytes()) >= level
    return True  # unknown terrain: look at the raster


@functools.lru_cache(maxsize=64)
def _shekel_ceiling(key: bytes) -> float:
    """An upper bound of a Shekel terrain over a map: the peaks' (a1, a2, c), the scale and
    the map's x, y bounds as float64 bytes (each term bounded over coarse cells). Cached: a
    plan asks twice, and the plans of one scenario ask again (3 ms each on the paper's map)."""
    values = np.frombuffer(key, dtype=np.float64)
    n = (len(values) - 5) // 3
    a1, a2, c, scale = values[:n], values[n:2 * n], values[2 * n:3 * n], values[3 * n]
    b = values[3 * n + 1:].reshape(2, 2)
    coarse = Raster.over(b, max(b[0, 1] - b[0, 0], b[1, 1] - b[1, 0]) / 40)
    gx, gy = np.meshgrid(coarse.xs, coarse.ys)
    r = np.hypot(gx.reshape(-1, 1) - a1, gy.reshape(-1, 1) - a2)
    near = np.maximum(r - coarse.half_diagonal, 0.0)
    upper = (scale / (near**2 + c)).sum(axis=-1)
    return float(upper.max())


def connected_components(n: int, a: IntArray, b: IntArray) -> IntArray:
    """Component label (n,) of every node of the undirected graph with edges a[k] - b[k]: the
    least node of its component. Roots hook onto the least root across an edge, then every node
    jumps to its root, until no edge joins two roots (numpy only: scipy's csgraph costs a second
    to import, and most plans never need it)."""
    parent = np.arange(n, dtype=np.int64)
    while True:
        ra, rb = parent[a], parent[b]
        differ = ra != rb
        if not differ.any():
            return parent
        a, b = a[differ], b[differ]
        lo, hi = np.minimum(ra[differ], rb[differ]), np.maximum(ra[differ], rb[differ])
        parent[hi] = lo  # any of several lower roots will do: each is lower
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def expand(first: IntArray, count: IntArray) -> tuple[IntArray, IntArray]:
    """The ranges first[q] .. first[q] + count[q] - 1 laid end to end: (owner q, index) of each
    element."""
    total = int(count.sum())
    owner = np.repeat(np.arange(len(count), dtype=np.int64), count)
    start = np.cumsum(count) - count
    index: IntArray = first[owner] + np.arange(total, dtype=np.int64) - start[owner]
    return owner, index
