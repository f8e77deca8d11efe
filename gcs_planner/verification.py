"""Dense verification of a path between its dividing points.

The paper's functions (eqs. 3-12) look at N_d dividing points per segment only: a segment can cut
through a kill zone between two of them, or dip into a hill. This module checks the whole
polyline:

- **Kill zones, exactly.** The distance from each segment to each missile's centre is the exact
  point-to-segment distance, in 3-D for balls and on the horizontal projections for cylinders
  (SPEC §1: a cylinder stands from the ground to the top of the mission space). The clearance is
  that distance minus the zone's radius; eq. (4) counts a point at distance <= R as inside, so a
  path is clear of the kill zones when every clearance is > 0.
- **Terrain, at a resolution tied to its roughness.** Along a segment the clearance z - h(x, y)
  is a linear function minus the terrain's profile. Sampled every ``step`` horizontally, the true
  minimum between two samples lies at most ``error_bound`` below the lower of them, where

  - for a terrain with curvature at most K (second directional derivative, per horizontal unit):
    error_bound = K step^2 / 8, so step = sqrt(8 tolerance / K). Shekel (eq. 26) has
    K <= sum_i 2 s / c_i^2 (each peak's term s / (r^2 + c) bends at most 2 s / c^2); flat ground
    has K = 0 and needs no sample between waypoints;
  - for a grid (bilinear, with kinks on the grid lines) with slope at most L:
    error_bound = L step / 2, so step = 2 tolerance / L.

  Path points that lie on the ground (the start, the goal, vias given as [x, y]) are where the
  path meets the terrain on purpose; they are left out of the terrain samples, every other point
  of the path is sampled.
- **Bounds.** Every path point inside the map's x, y (then so is every segment: the map is
  convex) and within its z.

``collision_free`` is all three. The result of every plan carries this as ``"verification"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem
from gcs_planner.geometry import segment_zone_distance
from gcs_planner.terrain import Flat, Grid, Shekel, Terrain

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Default bound on how far the terrain may rise above the sampled clearance between samples
#: (scenario units; 1e-3 is 0.1 m at the default 100 m per unit).
TOLERANCE = 1e-3
#: No sampling step finer than this (scenario units), whatever the terrain.
MIN_STEP = 1e-4
#: A path point this close above the ground (or below it) counts as lying on the ground.
ON_GROUND = 1e-9


@dataclass(frozen=True)
class Resolution:
    """Horizontal sampling ``step`` of the terrain check and the ``error_bound`` it gives."""

    step: float
    error_bound: float
    roughness: str  # how the terrain's roughness was bounded: "curvature K" or "slope L"
    bound: float  # K or L


def terrain_resolution(terrain: Terrain, tolerance: float = TOLERANCE) -> Resolution:
    """The sampling step that keeps the terrain check's error within ``tolerance``."""
    if isinstance(terrain, Flat):
        return Resolution(math.inf, 0.0, "curvature", 0.0)
    if isinstance(terrain, Shekel):
        k = float(np.sum(2.0 * abs(terrain.scale) / terrain.c**2))
        step = max(math.sqrt(8.0 * tolerance / k), MIN_STEP) if k > 0 else math.inf
        return Resolution(step, k * step * step / 8.0 if k > 0 else 0.0, "curvature", k)
    if isinstance(terrain, Grid):
        heights = terrain.height(*np.meshgrid(terrain.xs, terrain.ys))
        sx = np.abs(np.diff(heights, axis=1)).max() / np.diff(terrain.xs).min()
        sy = np.abs(np.diff(heights, axis=0)).max() / np.diff(terrain.ys).min()
        slope = float(math.hypot(sx, sy))
        step = max(2.0 * tolerance / slope, MIN_STEP) if slope > 0 else math.inf
        return Resolution(step, slope * step / 2.0 if slope > 0 else 0.0, "slope", slope)
    raise TypeError(f"no roughness bound for terrain {terrain!r}")


def kill_zone_clearance(problem: Problem, paths: FloatArray) -> tuple[FloatArray, IntArray]:
    """Least clearance of each path (P, N, 3) from every kill zone (distance minus radius, exact)
    and the missile that sets it -> (P,), (P,); +inf and -1 without missiles."""
    m = problem.n_missiles
    n_paths = paths.shape[0]
    if m == 0:
        return np.full(n_paths, np.inf), np.full(n_paths, -1, dtype=np.int64)
    dist = segment_zone_distance(paths[:, :-1], paths[:, 1:], problem.threat_centre[:m],
                                 problem.threat_vertical_weight[:m])  # (P, N-1, M)
    clearance = (dist - problem.threat_radius[:m]).min(axis=1)  # (P, M)
    which = np.argmin(clearance, axis=1)
    return clearance[np.arange(n_paths), which], which.astype(np.int64)


def terrain_samples(paths: FloatArray, step: float) -> tuple[FloatArray, IntArray]:
    """Points every ``step`` (at most) horizontally along each segment of paths (P, N, 3), their
    ends included, as (P, S, 3) with the same S for every path (the paths' segments are split
    alike, by the longest), and for each sample its position: 2 k for path point k, 2 k + 1 for
    a point inside segment k."""
    seg = paths[:, 1:] - paths[:, :-1]
    horizontal = np.hypot(seg[..., 0], seg[..., 1]).max(axis=0)  # (N-1,)
    if math.isinf(step):
        pieces = np.ones(len(horizontal), dtype=np.int64)
    else:
        pieces = np.maximum(np.ceil(horizontal / step), 1).astype(np.int64)
    # parameters: t = 0 of every segment, j / n inside it, and t = 1 of the last one
    seg_index = np.repeat(np.arange(len(pieces)), pieces)
    starts = np.cumsum(pieces) - pieces
    j = np.arange(int(pieces.sum())) - np.repeat(starts, pieces)
    t = j / np.repeat(pieces, pieces)
    seg_index = np.append(seg_index, len(pieces) - 1)
    t = np.append(t, 1.0)
    pts = paths[:, seg_index] + t[None, :, None] * seg[:, seg_index]
    pts[:, -1] = paths[:, -1]
    position = np.where(t == 0, 2 * seg_index, 2 * seg_index + 1)
    position[-1] = 2 * (paths.shape[1] - 1)
    return pts, position.astype(np.int64)


def terrain_clearance(problem: Problem, paths: FloatArray,
                      resolution: Resolution) -> tuple[FloatArray, int]:
    """Least sampled clearance above the terrain of each path (P, N, 3), leaving out path points
    on the ground -> (P,), and the number of samples per path."""
    pts, position = terrain_samples(paths, resolution.step)
    clearance = pts[..., 2] - problem.ground(pts)
    point = position % 2 == 0
    on_ground = point[None, :] & (clearance <= ON_GROUND)
    on_ground &= _is_end_or_fixed(problem, paths, position)
    masked = np.where(on_ground, np.inf, clearance)
    out: FloatArray = masked.min(axis=1)
    return out, int(pts.shape[1])


def _is_end_or_fixed(problem: Problem, paths: FloatArray, position: IntArray) -> BoolArray:
    """Which samples are path points that may lie on the ground: the start, the goal and the
    fixed points (``problem.terrain_exempt``)."""
    k = position // 2
    allowed = (k == 0) | (k == paths.shape[1] - 1)
    for index in problem.terrain_exempt:
        allowed |= k == index
    out: BoolArray = allowed[None, :] & (position % 2 == 0)[None, :]
    return out


def inside_bounds(problem: Problem, paths: FloatArray) -> BoolArray:
    """Every point of each path (P, N, 3) within the map's x, y and z -> (P,)."""
    b = problem.bounds
    lo, hi = b[:, 0], b[:, 1]
    out: BoolArray = np.all((paths >= lo - 1e-12) & (paths <= hi + 1e-12), axis=(1, 2))
    return out


@dataclass(frozen=True)
class Verification:
    """The dense check of one path (module docstring)."""

    collision_free: bool
    kill_zone_clearance: float  # +inf without missiles
    nearest_missile: int  # index into the scenario's missiles; -1 without missiles
    terrain_clearance: float
    terrain_step: float
    terrain_error_bound: float
    terrain_samples: int
    inside_bounds: bool

    def to_dict(self) -> dict[str, Any]:
        """The result's ``"verification"`` (JSON has no infinity: null for "no zone")."""
        finite = math.isfinite(self.kill_zone_clearance)
        return {
            "collision_free": self.collision_free,
            "kill_zone_clearance": self.kill_zone_clearance if finite else None,
            "nearest_missile": self.nearest_missile if finite else None,
            "terrain_clearance": self.terrain_clearance,
            "terrain_step": self.terrain_step if math.isfinite(self.terrain_step) else None,
            "terrain_error_bound": self.terrain_error_bound,
            "terrain_samples": self.terrain_samples,
            "inside_bounds": self.inside_bounds,
        }


def verify_paths(problem: Problem, paths: FloatArray, *,
                 resolution: Resolution | None = None) -> BoolArray:
    """collision_free for each path of a batch (P, N, 3) -> (P,)."""
    res = resolution or terrain_resolution(problem.terrain)
    kill, _ = kill_zone_clearance(problem, paths)
    ground, _ = terrain_clearance(problem, paths, res)
    out: BoolArray = (kill > 0) & (ground > 0) & inside_bounds(problem, paths)
    return out


def verify_path(problem: Problem, path: FloatArray, *,
                tolerance: float = TOLERANCE) -> Verification:
    """The dense check of one path (N, 3), start first and goal last."""
    paths = np.asarray(path, dtype=np.float64)[None]
    res = terrain_resolution(problem.terrain, tolerance)
    kill, which = kill_zone_clearance(problem, paths)
    ground, samples = terrain_clearance(problem, paths, res)
    inside = bool(inside_bounds(problem, paths)[0])
    k, g = float(kill[0]), float(ground[0])
    return Verification(
        collision_free=bool(k > 0 and g > 0 and inside),
        kill_zone_clearance=k,
        nearest_missile=int(which[0]),
        terrain_clearance=g,
        terrain_step=res.step,
        terrain_error_bound=res.error_bound,
        terrain_samples=samples,
        inside_bounds=inside,
    )
