"""Dense verification of a path: every clearance of SPEC §1 along the whole polyline, not only at
the paper's dividing points.

The paper's functions (eqs. 3-12) look at N_d dividing points per segment only: a segment can cut
through a kill zone between two of them, or dip into a hill. This module checks the whole path
against the scenario's ``limits.clearance`` (the :class:`~gcs_planner.evaluation.Problem`'s
``zone_margin``, ``terrain_clearance`` and ``anchors``):

- **Kill zones, exactly.** The distance from each segment to each missile's centre is the exact
  point-to-segment distance (:mod:`gcs_planner.geometry`: 3-D for balls, horizontal for
  cylinders). A zone's clearance is that distance minus its radius; the path keeps the zones'
  clearance when every one is >= ``zone_margin`` (and > 0: eq. (4) counts a point at distance
  R as inside).
- **Terrain, conservatively.** Along a segment the height above the terrain g = z - h(x, y) is a
  linear function minus the terrain's profile, and the path must keep g >= required(p) =
  min(T, s d(p)) (SPEC §1: T the terrain clearance, s = 0.5 min(beta, -alpha), d the horizontal
  distance to the nearest anchor: start, goal, fixed points). The segment is sampled every
  ``step`` horizontally; between two samples (horizontal length l, parameter t in [0, 1]) the
  margin g - required is bounded below in closed form:

  - g >= its chord - K l^2 t (1 - t) / 2 where the terrain bends downwards (over a hilltop,
    rising above the chord of its samples) by at most K (the second directional derivative
    is >= -K; Shekel, eq. 26: K = sum_i 2 s / c_i^2 for peaks s > 0, each term s / (r^2 + c)
    bending downwards at most 2 s / c^2, at its top); so the error is at most K step^2 / 8;
    flat ground has K = 0 and needs no sample between path points;
  - for a grid (bilinear, kinks on the grid lines) with slope at most L, h <= min(h0 + L l t,
    h1 + L l (1 - t)), at most L step / 2 above the chord;
  - required(p) <= min(T, the chord of s d_j) for the anchor j nearest the samples, as the
    distance to a point is convex along a line.

  The least of the bound over each piece (a convex function of t) is found exactly, so the
  reported ``terrain_margin`` and ``terrain_clearance`` are never above the true ones and at
  most ``terrain_error_bound`` below them (plus the ramp's bend near an anchor off the path).
- **Bounds.** Every path point inside the map's x, y (then so is every segment: the map is
  convex) and within its z.

``collision_free`` is all three. The result of every plan carries this as ``"verification"``;
with ``geo`` given it also reports the margins in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem
from gcs_planner.geometry import segment_zone_closest, segments_clear_of_zones
from gcs_planner.terrain import Flat, Grid, Shekel, Terrain

if TYPE_CHECKING:
    from gcs_planner.scenario import Geo

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Default bound on how far the terrain may rise above the sampled clearance between samples
#: (scenario units; 1e-3 is 0.1 m at the default 100 m per unit).
TOLERANCE = 1e-3
#: No sampling step finer than this (scenario units), whatever the terrain.
MIN_STEP = 1e-4
#: Float rounding allowed in the terrain margin: a path point on the ground at an anchor has
#: margin 0 up to the rounding of the terrain's height function (scenario units).
ROUNDING = 1e-9


@dataclass(frozen=True)
class Resolution:
    """Horizontal sampling ``step`` of the terrain check and the ``error_bound`` it gives."""

    step: float
    error_bound: float
    roughness: str  # how the terrain's roughness was bounded: "curvature" K or "slope" L
    bound: float  # K (downward bend, per horizontal unit squared) or L (slope)
    #: a grid's gradients at the corners of each cell, (4, 2, rows, cols) (corner, (h_x, h_y)),
    #: with the grid's first node and spacing: a piece of path is bounded by the slope of the
    #: cells it crosses in its own direction, not by the whole map's steepest (which over a
    #: real DEM exceeds the slope limit, so no path could be proved clear as it leaves the
    #: ground at the start)
    cells: FloatArray | None = field(default=None, compare=False, repr=False)
    grid: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)  # x0, y0, dx, dy

    def slope_between(self, p0: FloatArray, p1: FloatArray) -> FloatArray | float:
        """The slope bound over pieces p0 -> p1 (..., 3) along each piece: over a grid the
        largest |grad h . u| (u the piece's direction) at the corners of the cells under its
        bounding box (grad h . u is linear over a cell, so its extremes are at corners; the
        map's steepest when the box spans more than 2 x 2 cells), else the terrain-wide
        ``bound``."""
        if self.cells is None:
            return self.bound
        x0, y0, dx, dy = self.grid
        rows, cols = self.cells.shape[2:]

        def index(v0: FloatArray, v1: FloatArray, origin: float, d: float,
                  n: int) -> tuple[IntArray, IntArray]:
            lo = np.clip(np.floor((np.minimum(v0, v1) - origin) / d), 0, n - 1).astype(np.int64)
            hi = np.clip(np.floor((np.maximum(v0, v1) - origin) / d), 0, n - 1).astype(np.int64)
            return lo, hi

        c0, c1 = index(p0[..., 0], p1[..., 0], x0, dx, cols)
        r0, r1 = index(p0[..., 1], p1[..., 1], y0, dy, rows)
        c1, r1 = np.minimum(c1, c0 + 1), np.minimum(r1, r0 + 1)
        ux, uy = p1[..., 0] - p0[..., 0], p1[..., 1] - p0[..., 1]
        norm = np.hypot(ux, uy)
        with np.errstate(divide="ignore", invalid="ignore"):
            ux, uy = np.where(norm > 0, ux / norm, 0.0), np.where(norm > 0, uy / norm, 0.0)
        local = np.zeros(np.shape(ux))
        for r, c in ((r0, c0), (r0, c1), (r1, c0), (r1, c1)):
            g = self.cells[:, :, r, c]  # (4, 2, ...)
            local = np.maximum(local, np.abs(g[:, 0] * ux + g[:, 1] * uy).max(axis=0))
        wide = (np.floor((np.maximum(p0[..., 0], p1[..., 0]) - x0) / dx) - c0 > 1) | (
            np.floor((np.maximum(p0[..., 1], p1[..., 1]) - y0) / dy) - r0 > 1)
        out: FloatArray = np.where(wide, self.bound, local)
        return out


def terrain_resolution(terrain: Terrain, tolerance: float = TOLERANCE) -> Resolution:
    """The sampling step that keeps the terrain check's error within ``tolerance``."""
    if isinstance(terrain, Flat):
        return Resolution(math.inf, 0.0, "curvature", 0.0)
    if isinstance(terrain, Shekel):
        # a peak s / (r^2 + c) (s > 0) bends downwards by at most 2 s / c^2 (at its top),
        # upwards by at most s / (2 c^2) (radially, at r^2 = c); a pit (s < 0) the other way
        s, c2 = terrain.scale, terrain.c**2
        k = float(np.sum(2.0 * s / c2)) if s >= 0 else float(np.sum(-s / (2.0 * c2)))
        step = max(math.sqrt(8.0 * tolerance / k), MIN_STEP) if k > 0 else math.inf
        return Resolution(step, k * step * step / 8.0 if k > 0 else 0.0, "curvature", k)
    if isinstance(terrain, Grid):
        heights = terrain.height(*np.meshgrid(terrain.xs, terrain.ys))
        sx = np.abs(np.diff(heights, axis=1)).max() / np.diff(terrain.xs).min()
        sy = np.abs(np.diff(heights, axis=0)).max() / np.diff(terrain.ys).min()
        slope = float(math.hypot(sx, sy))
        step = max(2.0 * tolerance / slope, MIN_STEP) if slope > 0 else math.inf
        return Resolution(step, slope * step / 2.0 if slope > 0 else 0.0, "slope", slope,
                          cells=_cell_slopes(heights, np.asarray(terrain.xs, dtype=np.float64),
                                             np.asarray(terrain.ys, dtype=np.float64)),
                          grid=(float(terrain.xs[0]), float(terrain.ys[0]),
                                float(terrain.xs[1] - terrain.xs[0]),
                                float(terrain.ys[1] - terrain.ys[0])))
    raise TypeError(f"no roughness bound for terrain {terrain!r}")


def _cell_slopes(heights: FloatArray, xs: FloatArray, ys: FloatArray) -> FloatArray:
    """grad h at the four corners of each cell of a bilinear grid, (4, 2, rows - 1, cols - 1):
    h_x is linear in y (its values on the cell's lower and upper edges) and h_y in x."""
    dx, dy = np.diff(xs)[None, :], np.diff(ys)[:, None]
    hx_low = (heights[:-1, 1:] - heights[:-1, :-1]) / dx  # along the cell's lower edge
    hx_high = (heights[1:, 1:] - heights[1:, :-1]) / dx
    hy_left = (heights[1:, :-1] - heights[:-1, :-1]) / dy
    hy_right = (heights[1:, 1:] - heights[:-1, 1:]) / dy
    out: FloatArray = np.stack([np.stack([hx, hy]) for hx in (hx_low, hx_high)
                                for hy in (hy_left, hy_right)])
    return out


def terrain_samples(paths: FloatArray, step: float) -> tuple[FloatArray, IntArray]:
    """Points every ``step`` (at most) horizontally along each segment of paths (P, N, 3), their
    ends included, as (P, S, 3) with the same S for every path (the paths' segments are split
    alike, by the longest), and for each sample its position: 2 k for path point k, 2 k + 1 for
    a point inside segment k. Consecutive samples lie on one segment."""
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


@dataclass(frozen=True)
class ZoneCheck:
    """Least clearance of each path (P,) from the kill zones, and where."""

    clearance: FloatArray  # (P,) least distance to a kill zone's surface; +inf without zones
    missile: IntArray  # (P,) the zone that sets it; -1 without zones
    segment: IntArray  # (P,) the segment nearest to it
    point: FloatArray  # (P, 3) the path's point nearest to it
    per_zone: FloatArray  # (P, M) each zone's least clearance


def kill_zone_check(problem: Problem, paths: FloatArray) -> ZoneCheck:
    """The exact least clearance of each path (P, N, 3) from every kill zone."""
    m = problem.n_missiles
    n_paths = paths.shape[0]
    if m == 0:
        return ZoneCheck(np.full(n_paths, np.inf), np.full(n_paths, -1, dtype=np.int64),
                         np.full(n_paths, -1, dtype=np.int64), np.full((n_paths, 3), np.nan),
                         np.zeros((n_paths, 0)))
    a, b = paths[:, :-1], paths[:, 1:]
    dist, t = segment_zone_closest(a, b, problem.threat_centre[:m],
                                   problem.threat_vertical_weight[:m])  # (P, N-1, M)
    clear = dist - problem.threat_radius[:m]
    seg_of_zone = np.argmin(clear, axis=1)  # (P, M)
    per_zone = np.take_along_axis(clear, seg_of_zone[:, None, :], axis=1)[:, 0]  # (P, M)
    which = np.argmin(per_zone, axis=1)
    rows = np.arange(n_paths)
    seg = seg_of_zone[rows, which]
    tt = t[rows, seg, which]
    point = a[rows, seg] + tt[:, None] * (b[rows, seg] - a[rows, seg])
    return ZoneCheck(per_zone[rows, which], which.astype(np.int64), seg.astype(np.int64),
                     point, per_zone)


@dataclass(frozen=True)
class TerrainCheck:
    """Conservative least terrain figures of each path (P,), and where."""

    margin: FloatArray  # (P,) least height above the terrain minus required(p)
    margin_segment: IntArray  # (P,)
    margin_point: FloatArray  # (P, 3)
    margin_required: FloatArray  # (P,) the requirement there
    clearance: FloatArray  # (P,) least height above the terrain beyond the anchors' ramps
    clearance_segment: IntArray  # (P,)
    clearance_point: FloatArray  # (P, 3)
    samples: int  # per path


def terrain_check(problem: Problem, paths: FloatArray, resolution: Resolution, *,
                  heights: bool = True) -> TerrainCheck:
    """The terrain margins of each path (P, N, 3), bounded below between samples (module
    docstring). Only the pieces between samples whose crude bound could hold a path's least
    figure are bounded exactly; without ``heights`` the least height beyond the ramps is not
    sought (the margin alone decides collision_free)."""
    pts, position = terrain_samples(paths, resolution.step)  # (P, S, 3)
    n_paths = pts.shape[0]
    ground = problem.ground(pts)
    g = pts[..., 2] - ground  # (P, S)
    anchors = np.asarray(problem.anchors, dtype=np.float64).reshape(-1, 3)
    d = np.hypot(pts[..., None, 0] - anchors[:, 0], pts[..., None, 1] - anchors[:, 1])  # (P,S,A)
    s, big_t = problem.ramp_slope, problem.terrain_clearance
    nearest = d.min(axis=-1)
    # each piece's least margin is at most its ends' (which are exact), and at least a crude
    # bound: the least end's height, less the most the terrain can rise between, less T
    at_ends = g - np.minimum(big_t, s * nearest)  # (P, S)
    length = np.hypot(*(pts[:, 1:, :2] - pts[:, :-1, :2]).transpose(2, 0, 1))  # (P, I)
    if resolution.roughness == "slope":
        # the terrain lies below min(h0 + L l t, h1 + L l (1 - t)), at most
        # max(h0, h1) + (L l - |h1 - h0|) / 2, and the path above min(z0, z1)
        slope_bound = resolution.slope_between(pts[:, :-1], pts[:, 1:])
        rise = slope_bound * length / 2.0 + np.abs(np.diff(ground, axis=1)) / 2.0
    else:
        rise = resolution.bound * length**2 / 8.0
    low = np.minimum(g[:, :-1], g[:, 1:]) - rise
    check = low - big_t <= at_ends.min(axis=1, keepdims=True)
    # the least height beyond the ramps: ends where the full clearance applies bound it above
    full_end = s * nearest >= big_t if big_t > 0 else nearest > ROUNDING
    beyond = np.where(full_end, g, np.inf)
    ceiling = np.minimum(beyond[:, :-1], beyond[:, 1:]).min(axis=1, keepdims=True)
    if heights:  # every piece of a path that never leaves the ramps (inf ceiling)
        check |= low <= ceiling
    rows, piece = np.nonzero(check)
    bound = _piece_bounds(pts[rows, piece], pts[rows, piece + 1], g[rows, piece],
                          g[rows, piece + 1], d[rows, piece], d[rows, piece + 1], s, big_t,
                          resolution)
    bound = _refine(problem, pts[rows, piece], pts[rows, piece + 1], bound,
                    np.minimum(at_ends[rows, piece], at_ends[rows, piece + 1]),
                    np.minimum(beyond[rows, piece], beyond[rows, piece + 1]) if heights
                    else None, anchors, resolution)
    segment = position[:-1] // 2

    def least(value: FloatArray) -> tuple[IntArray, FloatArray]:
        """The checked piece of each path with the least ``value``, and that value."""
        best = np.full(n_paths, np.inf)
        np.minimum.at(best, rows, value)
        k = np.full(n_paths, -1, dtype=np.int64)
        hit = np.flatnonzero(value == best[rows])
        k[rows[hit[::-1]]] = hit[::-1]  # the first piece along the path wins ties
        return k, best

    km, margin = least(bound.margin)
    kh, height = least(bound.height)
    if np.isinf(height).any():  # a path that never leaves the ramps: the least height of all
        kh_all, height_all = least(bound.height_all)
        kh = np.where(np.isinf(height), kh_all, kh)
        height = np.where(np.isinf(height), height_all, height)

    def where(k: IntArray, t: FloatArray) -> tuple[IntArray, FloatArray]:
        r, i = rows[k], piece[k]
        tt = t[k][:, None]
        return segment[i].astype(np.int64), pts[r, i] + tt * (pts[r, i + 1] - pts[r, i])

    margin_segment, margin_point = where(km, bound.t_margin)
    t_height = np.where(np.isinf(bound.height), bound.t_height_all, bound.t_height)
    height_segment, height_point = where(kh, t_height)
    return TerrainCheck(
        margin=margin, margin_segment=margin_segment, margin_point=margin_point,
        margin_required=bound.required[km], clearance=height,
        clearance_segment=height_segment, clearance_point=height_point,
        samples=int(pts.shape[1]))


#: Refinement of the pieces whose margin's bound is negative while their ends are not: each
#: round splits them into SPLIT, with the terrain sampled at the new ends, which shrinks the
#: bend term SPLIT^2 times; at most ROUNDS rounds and MAX_REFINED pieces at a time.
SPLIT = 8
ROUNDS = 5
MAX_REFINED = 4096


def _refine(problem: Problem, p0: FloatArray, p1: FloatArray, bound: _Bounds,
            ends: FloatArray, ends_height: FloatArray | None, anchors: FloatArray,
            resolution: Resolution) -> _Bounds:
    """``bound`` bounded again over finer pieces where it is undecided: the margin where its
    bound is negative but the pieces' ends (``ends``, exact) are not, the least height beyond
    the ramps where its bound is below the terrain clearance but the ends' (``ends_height``)
    are not (without ``ends_height``, the margin alone). So a path the coarse sampling cannot
    prove clear is proved clear, or its least figures found, whenever the terrain allows it
    within the rounds; the bounds stay safe where the refinement stops."""
    if resolution.bound == 0:
        return bound
    big_t = problem.terrain_clearance
    margin = _refined(problem, p0, p1, anchors, resolution, ends, 0.0,
                      (bound.margin, bound.t_margin, bound.required),
                      lambda b: (b.margin, b.t_margin, b.required), heights=False)
    if ends_height is None:
        return replace(bound, margin=margin[0], t_margin=margin[1], required=margin[2])
    height = _refined(problem, p0, p1, anchors, resolution, ends_height, big_t,
                      (bound.height, bound.t_height, bound.height),
                      lambda b: (b.height, b.t_height, b.height), heights=True)
    return replace(bound, margin=margin[0], t_margin=margin[1], required=margin[2],
                   height=height[0], t_height=height[1])


Figures = tuple[FloatArray, FloatArray, FloatArray]


def _refined(problem: Problem, p0: FloatArray, p1: FloatArray, anchors: FloatArray,
             resolution: Resolution, ends: FloatArray, threshold: float, figures: Figures,
             pick: Callable[[_Bounds], Figures], *, heights: bool) -> Figures:
    """One figure of :func:`_refine` (the margin, or with ``heights`` the least height beyond
    the ramps): ``figures`` (value, its t, what goes with it) per piece, the value refined
    where it is below ``threshold`` and below ``ends``."""
    if ROUNDS < 1:
        return figures
    s, big_t = problem.ramp_slope, problem.terrain_clearance
    value, t_value, extra = (f.copy() for f in figures)
    piece = np.flatnonzero((value < threshold - ROUNDING) & (ends > value + ROUNDING))
    lo, hi = np.zeros(len(piece)), np.ones(len(piece))
    value[piece] = np.inf  # from here on, each is the least over its finer pieces
    for last in range(ROUNDS, 0, -1):
        if piece.size == 0:
            break
        tt = lo[:, None] + (hi - lo)[:, None] * (np.arange(SPLIT + 1) / SPLIT)  # (m, SPLIT+1)
        pts = p0[piece, None] + tt[..., None] * (p1 - p0)[piece, None]
        g = pts[..., 2] - problem.ground(pts)
        d = np.hypot(pts[..., None, 0] - anchors[:, 0], pts[..., None, 1] - anchors[:, 1])
        n_a = d.shape[-1]
        sub = _piece_bounds(pts[:, :-1].reshape(-1, 3), pts[:, 1:].reshape(-1, 3),
                            g[:, :-1].ravel(), g[:, 1:].ravel(), d[:, :-1].reshape(-1, n_a),
                            d[:, 1:].reshape(-1, n_a), s, big_t, resolution)
        sub_value, sub_t, sub_extra = pick(sub)
        nearest = d.min(axis=-1)
        if heights:  # exact at the ends beyond the ramps
            at = np.where(s * nearest >= big_t if big_t > 0 else nearest > ROUNDING, g, np.inf)
        else:  # the margin, exact at the ends
            at = g - np.minimum(big_t, s * nearest)
        sub_ends = np.minimum(at[:, :-1], at[:, 1:]).ravel()
        owner = np.repeat(piece, SPLIT)
        t_lo, t_hi = tt[:, :-1].ravel(), tt[:, 1:].ravel()
        again = (sub_value < threshold - ROUNDING) & (sub_ends > sub_value + ROUNDING)
        if last == 1 or int(again.sum()) > MAX_REFINED:
            again[:] = False  # keep the bounds found so far: still safe
        done = np.flatnonzero(~again)
        best = np.full(len(value), np.inf)
        np.minimum.at(best, owner[done], sub_value[done])
        hit = done[sub_value[done] == best[owner[done]]]
        better = sub_value[hit] < value[owner[hit]]
        o, h = owner[hit][better], hit[better]
        value[o], t_value[o] = sub_value[h], t_lo[h] + (t_hi[h] - t_lo[h]) * sub_t[h]
        extra[o] = sub_extra[h]
        piece, lo, hi = owner[again], t_lo[again], t_hi[again]
    return value, t_value, extra


@dataclass(frozen=True)
class _Bounds:
    margin: FloatArray  # (n,) least of the margin's lower bound over each piece
    t_margin: FloatArray
    required: FloatArray  # the requirement's upper bound there
    height: FloatArray  # least of the height's lower bound where the full clearance applies
    t_height: FloatArray
    height_all: FloatArray  # ... over the whole piece
    t_height_all: FloatArray


def _piece_bounds(p0: FloatArray, p1: FloatArray, g0: FloatArray, g1: FloatArray,
                  d0: FloatArray, d1: FloatArray, s: float, big_t: float,
                  resolution: Resolution) -> _Bounds:
    """Lower bounds of the margin and the height above the terrain over pieces p0 -> p1 (n, 3)
    whose ends are g0, g1 (n,) above the terrain and d0, d1 (n, A) from the anchors (module
    docstring): each bound is convex in t, so its least is at one of a few candidates."""
    length = np.hypot(p1[:, 0] - p0[:, 0], p1[:, 1] - p0[:, 1])
    rows = np.arange(len(length))
    j = np.argmin(np.minimum(d0, d1), axis=1)  # the anchor nearest the piece
    r0 = s * d0[rows, j]
    dr = s * d1[rows, j] - r0
    slope = resolution.roughness == "slope" and resolution.bound > 0
    bend = (resolution.slope_between(p0, p1) if slope else resolution.bound) * length
    a = 0.5 * resolution.bound * length**2  # the t (1 - t) coefficient of a bend bound
    h0, h1 = p0[:, 2] - g0, p1[:, 2] - g1
    # a piece too short for its bend term (a ~ length^2 below 1e-308) overflows to +-inf,
    # which the clip below takes to an end, as it does the divisions by zero
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # the ends, where the ramp's chord reaches T, and the least of the height bound alone
        # and less the ramp's chord
        t_ramp = (big_t - r0) / dr
        if slope:
            inner = [0.5 * (1.0 + (h1 - h0) / bend)]  # where the two slope bounds cross
        else:
            b = g1 - g0 - a
            inner = [-b / (2 * a), -(b - dr) / (2 * a)]
    ts = np.stack([np.zeros_like(r0), np.ones_like(r0), t_ramp, *inner], axis=1)
    ts = np.clip(np.nan_to_num(ts, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)  # (n, C)
    z = p0[:, 2, None] + ts * (p1[:, 2] - p0[:, 2])[:, None]
    if slope:
        height = np.maximum(z - h0[:, None] - bend[:, None] * ts,
                            z - h1[:, None] - bend[:, None] * (1 - ts))
    else:
        height = g0[:, None] + ts * (g1 - g0)[:, None] - a[:, None] * ts * (1 - ts)
    chord = r0[:, None] + ts * dr[:, None]
    required = np.minimum(big_t, chord)
    margin = height - required
    km = np.argmin(margin, axis=1)
    # {t: required = T} is one end of the piece: its least height is at a candidate
    full = chord >= big_t if big_t > 0 else chord > ROUNDING
    beyond = np.where(full, height, np.inf)
    kh = np.argmin(beyond, axis=1)
    ka = np.argmin(height, axis=1)

    def at(values: FloatArray, k: IntArray) -> FloatArray:
        out: FloatArray = values[rows, k]
        return out

    return _Bounds(at(margin, km), at(ts, km), at(required, km), at(beyond, kh), at(ts, kh),
                   at(height, ka), at(ts, ka))


def outside_bounds(problem: Problem, paths: FloatArray) -> IntArray:
    """The first point of each path (P, N, 3) outside the map's x, y or z -> (P,), -1: none."""
    b = problem.bounds
    lo, hi = b[:, 0], b[:, 1]
    out_of = ~np.all((paths >= lo - 1e-12) & (paths <= hi + 1e-12), axis=2)  # (P, N)
    first = np.where(out_of.any(axis=1), np.argmax(out_of, axis=1), -1)
    return first.astype(np.int64)


def _zones_kept(problem: Problem, clearance: FloatArray) -> BoolArray:
    out: BoolArray = (clearance > 0) & (clearance >= problem.zone_margin)
    return out


@dataclass(frozen=True)
class Verification:
    """The dense check of one path (module docstring); lengths in scenario units."""

    collision_free: bool
    #: least distance to a kill zone's surface (+inf without missiles), the zone (index into
    #: the scenario's missiles, -1 without), its shape, the segment and the path's point there
    kill_zone_clearance: float
    nearest_missile: int
    nearest_missile_shape: str | None
    kill_zone_segment: int
    kill_zone_point: tuple[float, float, float] | None
    #: the missiles whose clearance is below the required one, nearest first
    zones_violated: tuple[int, ...]
    #: least height above the terrain beyond the start's, goal's and fixed points' ramps
    terrain_clearance: float
    terrain_clearance_segment: int
    terrain_clearance_point: tuple[float, float, float]
    #: least height above the terrain minus required(p), where, and required(p) there
    terrain_margin: float
    terrain_margin_segment: int
    terrain_margin_point: tuple[float, float, float]
    terrain_margin_required: float
    terrain_step: float
    terrain_error_bound: float
    terrain_samples: int
    inside_bounds: bool
    #: the first path point outside bounds, -1: none
    outside_point: int
    #: limits.clearance as checked
    required_zone_clearance: float
    required_terrain_clearance: float
    #: figures in metres when the scenario sets geo (:meth:`in_metres`)
    metres: dict[str, float | None] | None = field(default=None)

    @property
    def kill_zone_margin(self) -> float:
        """Least zone clearance minus the required one (negative: too close)."""
        return self.kill_zone_clearance - self.required_zone_clearance

    def in_metres(self, geo: Geo) -> Verification:
        """A copy that also reports the figures in metres: heights by ``vertical_unit_m``,
        distances to cylinders by ``unit_m``, to balls by the smaller of the two (a ball in
        scenario units is an ellipsoid in metres when they differ: the bound is safe)."""
        h, v = geo.unit_m, geo.vertical_unit_m
        zone_m = h if self.nearest_missile_shape == "cylinder" else min(h, v)
        zone = self.kill_zone_clearance if math.isfinite(self.kill_zone_clearance) else None
        metres: dict[str, float | None] = {
            "kill_zone_clearance": None if zone is None else zone * zone_m,
            "kill_zone_margin": None if zone is None else self.kill_zone_margin * zone_m,
            "required_zone_clearance": self.required_zone_clearance * zone_m,
            "terrain_clearance": self.terrain_clearance * v,
            "terrain_margin": self.terrain_margin * v,
            "terrain_margin_required": self.terrain_margin_required * v,
            "required_terrain_clearance": self.required_terrain_clearance * v,
            "terrain_error_bound": self.terrain_error_bound * v,
        }
        return replace(self, metres=metres)

    def to_dict(self) -> dict[str, Any]:
        """The result's ``"verification"`` (JSON has no infinity: null for "no zone")."""
        zone = math.isfinite(self.kill_zone_clearance)
        return {
            "collision_free": self.collision_free,
            "kill_zone_clearance": self.kill_zone_clearance if zone else None,
            "kill_zone_margin": self.kill_zone_margin if zone else None,
            "nearest_missile": self.nearest_missile if zone else None,
            "nearest_missile_shape": self.nearest_missile_shape if zone else None,
            "kill_zone_segment": self.kill_zone_segment if zone else None,
            "kill_zone_point": list(self.kill_zone_point) if self.kill_zone_point else None,
            "zones_violated": list(self.zones_violated),
            "terrain_clearance": self.terrain_clearance,
            "terrain_clearance_segment": self.terrain_clearance_segment,
            "terrain_clearance_point": list(self.terrain_clearance_point),
            "terrain_margin": self.terrain_margin,
            "terrain_margin_segment": self.terrain_margin_segment,
            "terrain_margin_point": list(self.terrain_margin_point),
            "terrain_margin_required": self.terrain_margin_required,
            "terrain_step": self.terrain_step if math.isfinite(self.terrain_step) else None,
            "terrain_error_bound": self.terrain_error_bound,
            "terrain_samples": self.terrain_samples,
            "inside_bounds": self.inside_bounds,
            "outside_point": self.outside_point if self.outside_point >= 0 else None,
            "required_zone_clearance": self.required_zone_clearance,
            "required_terrain_clearance": self.required_terrain_clearance,
            "metres": dict(self.metres) if self.metres is not None else None,
        }


def verify_paths(problem: Problem, paths: FloatArray, *,
                 resolution: Resolution | None = None) -> BoolArray:
    """collision_free for each path of a batch (P, N, 3) -> (P,). The verdict alone: zones
    out of reach of the paths are not measured (a zone at exactly the clearance counts as too
    near here), the terrain figures are not located."""
    paths = np.asarray(paths, dtype=np.float64)
    res = resolution or terrain_resolution(problem.terrain)
    out: BoolArray = outside_bounds(problem, paths) < 0
    m = problem.n_missiles
    if m:
        a, b = paths[:, :-1].reshape(-1, 3), paths[:, 1:].reshape(-1, 3)
        clear = segments_clear_of_zones(a, b, problem.threat_centre[:m],
                                        problem.threat_vertical_weight[:m],
                                        problem.threat_radius[:m] + problem.zone_margin)
        out &= clear.reshape(len(paths), -1).all(axis=1)
    if out.any():
        keep = np.flatnonzero(out)
        ground = terrain_check(problem, paths[keep], res, heights=False)
        out[keep] = ground.margin >= -ROUNDING
    return out


def verify_path(problem: Problem, path: FloatArray, *,
                tolerance: float = TOLERANCE) -> Verification:
    """The dense check of one path (N, 3), start first and goal last."""
    paths = np.asarray(path, dtype=np.float64)[None]
    res = terrain_resolution(problem.terrain, tolerance)
    zones = kill_zone_check(problem, paths)
    ground = terrain_check(problem, paths, res)
    outside = int(outside_bounds(problem, paths)[0])
    clearance = float(zones.clearance[0])
    missile = int(zones.missile[0])
    per_zone = zones.per_zone[0]
    order = np.argsort(per_zone, kind="stable")
    violated = tuple(int(k) for k in order[~_zones_kept(problem, per_zone[order])])
    kept = bool(_zones_kept(problem, zones.clearance)[0])
    margin = float(ground.margin[0])
    return Verification(
        collision_free=kept and margin >= -ROUNDING and outside < 0,
        kill_zone_clearance=clearance,
        nearest_missile=missile,
        nearest_missile_shape=None if missile < 0 else (
            "cylinder" if problem.threat_vertical_weight[missile] == 0 else "ball"),
        kill_zone_segment=int(zones.segment[0]),
        kill_zone_point=None if missile < 0 else _point(zones.point[0]),
        zones_violated=violated,
        terrain_clearance=float(ground.clearance[0]),
        terrain_clearance_segment=int(ground.clearance_segment[0]),
        terrain_clearance_point=_point(ground.clearance_point[0]),
        terrain_margin=margin,
        terrain_margin_segment=int(ground.margin_segment[0]),
        terrain_margin_point=_point(ground.margin_point[0]),
        terrain_margin_required=float(ground.margin_required[0]),
        terrain_step=res.step,
        terrain_error_bound=res.error_bound,
        terrain_samples=ground.samples,
        inside_bounds=outside < 0,
        outside_point=outside,
        required_zone_clearance=float(problem.zone_margin),
        required_terrain_clearance=float(problem.terrain_clearance),
    )


def _point(p: FloatArray) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))
