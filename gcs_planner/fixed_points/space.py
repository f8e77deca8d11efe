"""Free space of the mission space by columns (x, y), and the sweeps that ask whether a path
monotone along a direction gets through it.

A column is blocked (SPEC §2.13) when the union of all kill zones there, each widened by
``limits.clearance.zones``, together with the terrain plus ``limits.clearance.terrain``, leaves no
usable altitude below the ceiling (:mod:`.columns`): a wall may be built of many overlapping zones,
cylinders or balls, none of which spans the column alone. Radars are never obstacles (their risk
is a preference, not a constraint), and neither are balls the UAV can fly over or under.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import Problem
from gcs_planner.fixed_points.columns import (
    KillZones,
    Raster,
    free_intervals,
    terrain_may_reach,
    zone_spans,
)
from gcs_planner.scenario import Scenario

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Raster cells across the longer side of the map; more (up to MAX_RASTER_CELLS) when a blocking
#: zone would be less than 4 cells across.
RASTER_CELLS = 200
MAX_RASTER_CELLS = 800


@dataclass(frozen=True)
class FreeSpace:
    """Blocked columns of the map on a regular raster of nodes (x_lo + i dx, y_lo + j dy)."""

    x0: float
    y0: float
    dx: float
    dy: float
    blocked: BoolArray  # (ny, nx), [j, i]

    @classmethod
    def of(cls, scenario: Scenario, problem: Problem, *, cells: int = RASTER_CELLS) -> FreeSpace:
        """The blocked columns of ``scenario`` (SPEC §2.13): its kill zones widened by
        ``limits.clearance.zones``, its terrain plus ``limits.clearance.terrain``."""
        return cls.build(problem, KillZones.of(scenario, problem),
                         scenario.limits.clearance.terrain, cells=cells)

    @classmethod
    def build(cls, problem: Problem, zones: KillZones, terrain_clearance: float, *,
              cells: int = RASTER_CELLS) -> FreeSpace:
        """Rasterise the columns that the union of ``zones`` and the terrain plus
        ``terrain_clearance`` leave no usable altitude below the ceiling. A column is blocked
        only when its top is taken, by a cylinder, a ball reaching above the ceiling, or the
        terrain: a map without any of these has no blocked column, found without a raster."""
        b = problem.bounds
        longer = float(max(b[0, 1] - b[0, 0], b[1, 1] - b[1, 0]))
        z_lo, z_hi = float(b[2, 0]), float(b[2, 1])
        takes_top = zones.cylinder | (zones.centre[:, 2] + zones.radius > z_hi)
        terrain_high = terrain_may_reach(problem, z_hi - terrain_clearance)
        step = longer / cells
        if takes_top.any():  # 4 cells across the smallest zone, within MAX_RASTER_CELLS
            step = max(min(step, float(zones.radius.min()) / 4), longer / MAX_RASTER_CELLS)
        raster = Raster.over(b, step)
        shape = (raster.ny, raster.nx)
        space = cls(raster.x0, raster.y0, raster.dx, raster.dy, np.zeros(shape, dtype=bool))
        if not (takes_top.any() or terrain_high):
            return space
        ground = problem.terrain.height_clamped(*np.meshgrid(raster.xs, raster.ys))
        free = free_intervals(raster.size, zone_spans(raster, zones),
                              ground.reshape(-1) + terrain_clearance, z_lo, z_hi,
                              touching_free=False)
        return replace(space, blocked=(free.count(raster.size) == 0).reshape(shape))

    @cached_property
    def clearance_map(self) -> FloatArray:
        """Distance from each node to the nearest blocked one (the map's edge is not blocked)."""
        if self.open:
            return np.full(self.blocked.shape, np.inf)
        from scipy import ndimage  # scipy's imports cost ~0.3 s; most plans never get here

        out: FloatArray = ndimage.distance_transform_edt(~self.blocked,
                                                         sampling=(self.dy, self.dx))
        return out

    @cached_property
    def sweeps(self) -> dict[tuple[float, float, float, float], _Sweep]:
        """The sweeps made so far, by (a_x, a_y, b_x, b_y): a route asks the same ones again."""
        return {}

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


@dataclass(frozen=True)
class _Sweep:
    reaches_target: bool
    reaches_line: bool


def _monotone_sweep(space: FreeSpace, a: FloatArray, b: FloatArray) -> _Sweep:
    """Free columns reachable from ``a`` by paths whose x' (along a -> b) never decreases, on a
    raster aligned with a -> b (cells sampled from the map's raster; off the map is blocked):
    column by column, a free run of cells across the column is reached when it holds a cell
    whose neighbour in the previous column was reached. Stops at b's column."""
    key = (float(a[0]), float(a[1]), float(b[0]), float(b[1]))
    if key not in space.sweeps:
        space.sweeps[key] = _sweep(space, a, b)
    return space.sweeps[key]


def _sweep(space: FreeSpace, a: FloatArray, b: FloatArray) -> _Sweep:
    ny, nx = space.blocked.shape
    x1, y1 = space.x0 + (nx - 1) * space.dx, space.y0 + (ny - 1) * space.dy
    bounds = np.array([[space.x0, x1], [space.y0, y1], [0.0, 0.0]])
    frame = RotatedFrame(a, b, bounds, 3)  # x' along a -> b, y' to its left
    h = min(space.dx, space.dy)
    corners = np.array([[x, y, 0.0] for x in bounds[0] for y in bounds[1]])
    s, t = frame.encode(corners)[:, :2].T
    col = np.arange(math.floor(s.min() / h), math.ceil(s.max() / h) + 1)
    row = np.arange(math.floor(t.min() / h), math.ceil(t.max() / h) + 1)
    target_col = round(frame.length / h)
    col = col[col >= 0]  # x' < 0 is behind a, never reached
    cells = np.stack(np.broadcast_arrays(col[:, None] * h, row[None, :] * h, 0.0), axis=-1)
    pts = frame.decode(cells)  # (columns, rows, 3)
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

