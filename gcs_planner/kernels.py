"""Compiled kernels of the hot path (numba, ``@njit(cache=True)``).

A 100-generation separate-jade run makes thousands of small, dependent steps; in numpy each of
them is a few dozen array calls on arrays of tens of elements, so the run is dominated by call
overhead. Here the same arithmetic runs in compiled loops, one call per step:

- :func:`local_batch`: the local functions (eqs. 15-23) of a batch of candidate waypoints;
- :func:`global_batch`: the global functions (eqs. 2-14) of a batch of whole paths;
- :func:`jade_generation`: one generation of Table I (SPEC §2.8-2.10) for every waypoint of
  every path, with its evaluations, and :func:`population_metrics`, the paths it leaves.

The numpy code (``gcs_planner.evaluation``, ``gcs_planner.planners.separate_jade``) stays the
reference: the tests compare every kernel with it within 1e-9 relative. Each kernel computes one
point, one waypoint or one path at a time, so a result never depends on the batch it comes in.

A problem is handed to the kernels as plain arrays (:func:`pack`): its terrain (Shekel, grid,
flat, each possibly raised by a constant; a DEM is a grid), its threats' cell lists (the
:class:`~gcs_planner.evaluation.Threats` grid) and its limits. Problems whose terrain has no
packed form are evaluated by the numpy reference. ``GCS_PLANNER_KERNELS=numpy`` turns the
kernels off.

The compiled machine code is cached beside this module (or in numba's user cache when the
package directory is read-only; ``NUMBA_CACHE_DIR`` moves it): ``gcs-planner warmup`` fills the
cache after an install, and the first plan fills it otherwise.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray


def _import_numba_without_blas_probe() -> None:
    """Import numba's array library (``numba.np.arraymath``) with its BLAS probe answered "no".

    When that library first loads (as the first kernel comes out of the cache) it probes for
    BLAS by importing scipy.linalg: 0.2 s, a third of what a process's first plan paid for the
    kernels. The kernels call no BLAS routine; the probe's answer only decides whether numba
    compiles np.correlate and np.convolve with BLAS or as a loop, and numba's BLAS functions
    (np.dot, np.linalg) still import scipy when a function that calls them is compiled. The
    probe runs as usual when scipy.linalg is loaded already (nothing to save) or numba's layout
    differs from the one this was written for."""
    import numba.np.linalg as linalg

    probe = getattr(linalg, "ensure_blas", None)
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules or probe is None:
        return

    def not_probed() -> None:
        raise ImportError("BLAS not probed (gcs_planner.kernels)")

    linalg.ensure_blas = not_probed
    try:
        import numba.np.arraymath as arraymath
    finally:
        linalg.ensure_blas = probe
    if getattr(arraymath, "ensure_blas", None) is not_probed:
        arraymath.ensure_blas = probe  # type: ignore[attr-defined]


_import_numba_without_blas_probe()

from numba import njit  # noqa: E402

FloatArray = NDArray[np.float64]

#: the kernels are used unless the environment says ``GCS_PLANNER_KERNELS=numpy``
ENABLED = os.environ.get("GCS_PLANNER_KERNELS", "numba").lower() != "numpy"

SHEKEL, GRID, FLAT = 0, 1, 2
#: points per block of the Shekel sum (rows that stay in the first-level cache)
SHEKEL_BLOCK = 64
#: Floor on d^4 in eq. (5), as evaluation._MIN_D4.
MIN_D4 = 1e-24
#: JADE constants of SPEC §2.8, as separate_jade's.
ADAPTATION_C = 0.1
CR_SIGMA = 0.1
F_SCALE = 0.1
#: the smallest positive float64, the floor of F
TINY = float(np.finfo(np.float64).tiny)


# ---------------------------------------------------------------------------------------------
# packing a problem into arrays


_TERRAINS: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()
_THREATS: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()


def pack_terrain(terrain: Any) -> tuple[int, FloatArray, FloatArray, FloatArray,
                                        FloatArray] | None:
    """:func:`_pack_terrain`, once per terrain object (a grid's nodes are read once)."""
    try:
        return _TERRAINS[terrain]  # type: ignore[no-any-return]
    except (KeyError, TypeError):
        pass
    packed = _pack_terrain(terrain)
    with contextlib.suppress(TypeError):  # not weakly referenceable: not cached
        _TERRAINS[terrain] = packed
    return packed


def _pack_terrain(terrain: Any) -> tuple[int, FloatArray, FloatArray, FloatArray,
                                         FloatArray] | None:
    """(kind, scalars, table, xs, ys) of a terrain, or None when it has no packed form.

    Shekel: scalars [scale, offset], table rows a_i1, a_i2, c_i. Grid: scalars [offset],
    table the node heights [row, col], xs, ys the nodes. Flat: scalars [height]. A terrain
    with ``base`` and ``offset`` (a terrain raised by a constant) packs as its base, raised."""
    from gcs_planner.terrain import Flat, Grid, Shekel

    empty1 = np.zeros(0)
    empty2 = np.zeros((0, 0))
    if isinstance(terrain, Shekel):
        table = np.ascontiguousarray(np.vstack([terrain.a1, terrain.a2, terrain.c]))
        return SHEKEL, np.array([terrain.scale, 0.0]), table, empty1, empty1
    if isinstance(terrain, Grid):
        xs = np.ascontiguousarray(terrain.xs, dtype=np.float64)
        ys = np.ascontiguousarray(terrain.ys, dtype=np.float64)
        heights = np.ascontiguousarray(terrain.height(*np.meshgrid(xs, ys)), dtype=np.float64)
        return GRID, np.array([0.0]), heights, xs, ys
    if isinstance(terrain, Flat):
        return FLAT, np.array([terrain.level]), empty2, empty1, empty1
    base, offset = getattr(terrain, "base", None), getattr(terrain, "offset", None)
    if base is not None and isinstance(offset, int | float):
        packed = pack_terrain(base)
        if packed is None:
            return None
        kind, scalars, table, xs, ys = packed
        scalars = scalars.copy()
        scalars[-1] += float(offset)  # the last scalar of every kind is an additive constant
        return kind, scalars, table, xs, ys
    return None


def pack(problem: Any) -> tuple[Any, Any, Any] | None:
    """The arrays the kernels read for an evaluation.Problem: (terrain, threats, limits), or
    None when the kernels are off or its terrain has no packed form.

    limits = (spec, anchors (n, 2), terrain-exempt path indices); spec holds, at the offsets
    named ``S_*``: N_d, cos(theta_max), alpha, beta, the terrain clearance, its ramp s, whether
    the start and goal heading terms apply and the cos of their tolerances, the start, the
    goal, the bounds (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi) and the two headings."""
    if not ENABLED:
        return None
    terrain = pack_terrain(problem.terrain)
    if terrain is None:
        return None
    threats = pack_threats(problem.threats)
    no_heading = np.zeros(3)
    spec = np.concatenate([
        [float(problem.n_dividing), math.cos(problem.max_turn_rad), problem.slope_lo,
         problem.slope_hi, problem.terrain_clearance, problem.ramp_slope,
         0.0 if problem.start_heading is None else 1.0,
         0.0 if problem.goal_heading is None else 1.0,
         math.cos(problem.start_tolerance), math.cos(problem.goal_tolerance)],
        problem.start, problem.goal, np.asarray(problem.bounds).reshape(-1),
        no_heading if problem.start_heading is None else problem.start_heading,
        no_heading if problem.goal_heading is None else problem.goal_heading,
    ]).astype(np.float64)
    limits = (np.ascontiguousarray(spec),
              np.ascontiguousarray(problem.anchors[:, :2], dtype=np.float64),
              np.array(problem.terrain_exempt, dtype=np.int64).reshape(-1))
    return terrain, threats, limits


S_ND, S_COS_TURN, S_ALPHA, S_BETA, S_CLEARANCE, S_RAMP = 0, 1, 2, 3, 4, 5
S_HAS_START_HEADING, S_HAS_GOAL_HEADING, S_COS_START_TOL, S_COS_GOAL_TOL = 6, 7, 8, 9
S_START, S_GOAL, S_BOUNDS, S_START_HEADING, S_GOAL_HEADING = 10, 13, 16, 22, 25


def pack_threats(th: Any) -> tuple[Any, ...]:
    """The cell lists of a :class:`~gcs_planner.evaluation.Threats` as (sites, grid, cells,
    cell_sites), once per object (the legs of a route share their threats): a row per site
    (x, y, z, vertical weight, reach^2, then the missile's r^2, numerator and offset and the
    radar's, as Threats.params), the grid (origin x, y, cell size, rows, columns), per cell
    its first entry and count in cell_sites."""
    found = _THREATS.get(th)
    if found is not None:
        return found  # type: ignore[no-any-return]
    sites = np.column_stack([th.x, th.y, th.z, th.weight, th.reach2,
                             np.asarray(th.params).reshape(-1, 6)]).reshape(-1, 11)
    grid = np.array([float(th.origin[0]), float(th.origin[1]), float(th.cell_size),
                     float(th.grid_shape[0]), float(th.grid_shape[1])])
    cells = np.column_stack([th.cell_first, th.cell_count]).astype(np.int64)
    packed = (np.ascontiguousarray(sites, dtype=np.float64), grid, np.ascontiguousarray(cells),
              np.ascontiguousarray(th.cell_sites, dtype=np.int64))
    _THREATS[th] = packed
    return packed


# ---------------------------------------------------------------------------------------------
# points. numba counts a reference for every array handed to a compiled function (an atomic
# increment and decrement), which costs more than the arithmetic of one point: so arrays go
# into a function once per batch of points, and the helpers called per point or per pair take
# scalars only.



@njit(cache=True, error_model="numpy")
def point_heights(kind: int, tsc: FloatArray, ttab: FloatArray, txs: FloatArray,
                  tys: FloatArray, pts: FloatArray,
                  out: FloatArray) -> None:  # pragma: no cover - compiled
    """map(x, y) under points (m, 3) into ``out`` (m,), clamped into a grid's extent as
    Terrain.height_clamped. Eq. (26) adds each point's terms in the peaks' order (no
    reassociation: the same sum on every CPU), peak by peak over blocks of points copied into
    contiguous rows, a loop the compiler vectorises over the points."""
    m = pts.shape[0]
    if kind == SHEKEL:
        a1, a2, c = ttab[0], ttab[1], ttab[2]
        scale, offset = tsc[0], tsc[1]
        xs = np.empty(SHEKEL_BLOCK)
        ys = np.empty(SHEKEL_BLOCK)
        acc = np.empty(SHEKEL_BLOCK)
        for first in range(0, m, SHEKEL_BLOCK):
            n = min(SHEKEL_BLOCK, m - first)
            for j in range(n):
                xs[j] = pts[first + j, 0]
                ys[j] = pts[first + j, 1]
                acc[j] = 0.0
            for k in range(a1.shape[0]):
                ak, bk, ck = a1[k], a2[k], c[k]
                for j in range(n):
                    dx = xs[j] - ak
                    dy = ys[j] - bk
                    acc[j] += scale / (dx * dx + dy * dy + ck)
            for j in range(n):
                out[first + j] = acc[j] + offset
    elif kind == GRID:
        nx, ny = txs.shape[0], tys.shape[0]
        for i in range(m):
            x = min(max(pts[i, 0], txs[0]), txs[nx - 1])
            y = min(max(pts[i, 1], tys[0]), tys[ny - 1])
            col = min(max(np.searchsorted(txs, x, side="right") - 1, 0), nx - 2)
            row = min(max(np.searchsorted(tys, y, side="right") - 1, 0), ny - 2)
            tx = (x - txs[col]) / (txs[col + 1] - txs[col])
            ty = (y - tys[row]) / (tys[row + 1] - tys[row])
            low = ttab[row, col] * (1.0 - tx) + ttab[row, col + 1] * tx
            high = ttab[row + 1, col] * (1.0 - tx) + ttab[row + 1, col + 1] * tx
            out[i] = low * (1.0 - ty) + high * ty + tsc[0]
    else:
        for i in range(m):
            out[i] = tsc[0]


@njit(cache=True, error_model="numpy")
def segment_risks(sites: FloatArray, grid: FloatArray, cells: NDArray[np.int64],
                  cell_sites: NDArray[np.int64], pts: FloatArray, nd: int,
                  out: FloatArray) -> None:  # pragma: no cover - compiled
    """PK (eq. 4) over the missiles and RD (eq. 5) over the radars, summed over each run of
    ``nd`` points (a segment's dividing points): pts (n nd, 3) -> out (n, 2). Each point is
    scored against the sites listed for its cell, in ascending order, and the terms are added
    in the order Threats.risk adds them."""
    n_seg = pts.shape[0] // nd
    for s in range(n_seg):
        out[s, 0] = 0.0
        out[s, 1] = 0.0
    if sites.shape[0] == 0:
        return
    n_y, n_x = grid[3], grid[4]
    # a point the rounded product puts in a neighbouring cell is listed there too (the cells
    # are grown by a hair, Threats._build_grid), and the terms it adds are the same
    per_cell = 1.0 / grid[2]
    for s in range(n_seg):
        kill = 0.0
        radar = 0.0
        for i in range(s * nd, (s + 1) * nd):
            x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
            col = min(max(math.floor((x - grid[0]) * per_cell) + 1.0, 0.0), n_x - 1.0)
            row = min(max(math.floor((y - grid[1]) * per_cell) + 1.0, 0.0), n_y - 1.0)
            cell = int(row) * int(n_x) + int(col)
            first = cells[cell, 0]
            for m in range(cells[cell, 1]):
                k = cell_sites[first + m]
                dx = x - sites[k, 0]
                dy = y - sites[k, 1]
                h2 = dx * dx + dy * dy
                if h2 <= sites[k, 4]:
                    dz = z - sites[k, 2]
                    d2 = h2 + sites[k, 3] * (dz * dz)
                    d4 = max(d2 * d2, MIN_D4)
                    kill += sites[k, 6] / (sites[k, 7] + d4) if d2 <= sites[k, 5] else 0.0
                    radar += sites[k, 9] / (sites[k, 10] + d4) if d2 <= sites[k, 8] else 0.0
        out[s, 0] = kill
        out[s, 1] = radar


@njit(cache=True, error_model="numpy")
def segment_terms(kind: int, tsc: FloatArray, ttab: FloatArray, txs: FloatArray,
                  tys: FloatArray, sites: FloatArray, grid: FloatArray,
                  cells: NDArray[np.int64], cell_sites: NDArray[np.int64], spec: FloatArray,
                  anchors: FloatArray, ends: FloatArray, exempt_end: NDArray[np.bool_],
                  out: FloatArray) -> None:  # pragma: no cover - compiled
    """The dividing points' terms of segments a -> b, ``ends`` (n, 6) rows (a, b): eq. (1)
    with j = 1..N_d, the last one b itself, into ``out`` (n, 4): PKill, RRD, terrain
    violations (SPEC §1: at most 0 above the terrain, or below min(clearance, s d), d from
    the nearest anchor; b's check left out where ``exempt_end``) and map(b)."""
    nd = int(spec[S_ND])
    n_seg = ends.shape[0]
    pts = np.empty((n_seg * nd, 3))
    for s in range(n_seg):
        for j in range(1, nd + 1):
            i = s * nd + j - 1
            if j == nd:
                for c in range(3):
                    pts[i, c] = ends[s, 3 + c]
            else:
                t = j / nd
                for c in range(3):
                    pts[i, c] = ends[s, c] + t * (ends[s, 3 + c] - ends[s, c])
    ground = np.empty(n_seg * nd)
    point_heights(kind, tsc, ttab, txs, tys, pts, ground)
    segment_risks(sites, grid, cells, cell_sites, pts, nd, out)
    clearance, ramp = spec[S_CLEARANCE], spec[S_RAMP]
    for s in range(n_seg):
        below = 0.0
        for j in range(nd):
            i = s * nd + j
            if j == nd - 1 and exempt_end[s]:
                continue
            above = pts[i, 2] - ground[i]
            if above <= 0.0:
                below += 1.0
            elif clearance > 0.0:
                d2 = math.inf
                for a in range(anchors.shape[0]):
                    dx = pts[i, 0] - anchors[a, 0]
                    dy = pts[i, 1] - anchors[a, 1]
                    d2 = min(d2, dx * dx + dy * dy)
                if above < min(clearance, ramp * math.sqrt(d2)):
                    below += 1.0
        out[s, 2] = below
        out[s, 3] = ground[s * nd + nd - 1]


@njit(cache=True, error_model="numpy")
def turn_violated(ux: float, uy: float, uz: float, vx: float, vy: float, vz: float,
                  cos_max: float) -> bool:  # pragma: no cover - compiled
    """evaluation.turn_violated for one pair of consecutive segments u then v."""
    dot = ux * vx + uy * vy
    norms = math.hypot(ux, uy) * math.hypot(vx, vy)
    if norms == 0.0:
        zero_length = (ux == 0.0 and uy == 0.0 and uz == 0.0) or (
            vx == 0.0 and vy == 0.0 and vz == 0.0)
        return not zero_length
    return dot < cos_max * norms


@njit(cache=True, error_model="numpy")
def slope_violated(dx: float, dy: float, dz: float, lo: float,
                   hi: float) -> bool:  # pragma: no cover - compiled
    h = math.hypot(dx, dy)
    return dz < lo * h or dz > hi * h


# ---------------------------------------------------------------------------------------------
# the local functions (eqs. 15-23)


@njit(cache=True, error_model="numpy")
def local_many(kind: int, tsc: FloatArray, ttab: FloatArray, txs: FloatArray,
               tys: FloatArray, sites: FloatArray, grid: FloatArray, cells: NDArray[np.int64],
               cell_sites: NDArray[np.int64], spec: FloatArray, anchors: FloatArray,
               prev: FloatArray, cand: FloatArray, last: bool, n_waypoints: int,
               out: FloatArray) -> None:  # pragma: no cover - compiled
    """The local functions of candidate waypoints ``cand`` (m, 3) after ``prev`` (m, 3) into
    ``out`` (m, 8), as evaluation.evaluate_waypoints computes them; ``last``: they are
    waypoint N_w - 1, and carry the segment to the goal too."""
    m = cand.shape[0]
    segs = 2 if last else 1
    gx0, gy0, gz0 = spec[S_GOAL], spec[S_GOAL + 1], spec[S_GOAL + 2]
    ends = np.empty((m * segs, 6))
    exempt = np.zeros(m * segs, dtype=np.bool_)
    for k in range(m):
        for c in range(3):
            ends[k * segs, c] = prev[k, c]
            ends[k * segs, 3 + c] = cand[k, c]
        if last:  # on to the goal, which is exempt from the terrain check
            for c in range(3):
                ends[k * segs + 1, c] = cand[k, c]
            ends[k * segs + 1, 3], ends[k * segs + 1, 4], ends[k * segs + 1, 5] = gx0, gy0, gz0
            exempt[k * segs + 1] = True
    terms = np.empty((m * segs, 4))
    segment_terms(kind, tsc, ttab, txs, tys, sites, grid, cells, cell_sites, spec, anchors,
                  ends, exempt, terms)
    lo, hi, cos_turn = spec[S_ALPHA], spec[S_BETA], spec[S_COS_TURN]
    b = S_BOUNDS
    for k in range(m):
        px, py, pz = prev[k, 0], prev[k, 1], prev[k, 2]
        cx, cy, cz = cand[k, 0], cand[k, 1], cand[k, 2]
        sx, sy, sz = cx - px, cy - py, cz - pz
        ox, oy, oz = gx0 - cx, gy0 - cy, gz0 - cz
        row = k * segs
        kill, radar, below = terms[row, 0], terms[row, 1], terms[row, 2]
        altitude = max(cz - terms[row, 3], 0.0) / n_waypoints
        slopes = 1.0 if slope_violated(sx, sy, sz, lo, hi) else 0.0
        if last:
            kill += terms[row + 1, 0]
            radar += terms[row + 1, 1]
            below += terms[row + 1, 2]
            altitude += max(gz0 - terms[row + 1, 3], 0.0) / n_waypoints
            if slope_violated(ox, oy, oz, lo, hi):
                slopes += 1.0
        gx, gy, gz = gx0 - px, gy0 - py, gz0 - pz
        to_goal = math.sqrt(gx * gx + gy * gy + gz * gz)
        length = math.sqrt(sx * sx + sy * sy + sz * sz) + math.sqrt(ox * ox + oy * oy + oz * oz)
        turns = 1.0 if turn_violated(sx, sy, sz, ox, oy, oz, cos_turn) else 0.0
        st, h = S_START, S_START_HEADING
        if (spec[S_HAS_START_HEADING] > 0 and px == spec[st] and py == spec[st + 1]
                and pz == spec[st + 2]
                and turn_violated(spec[h], spec[h + 1], spec[h + 2], sx, sy, sz,
                                  spec[S_COS_START_TOL])):
            turns += 1.0
        h = S_GOAL_HEADING
        if last and spec[S_HAS_GOAL_HEADING] > 0 and turn_violated(
                ox, oy, oz, spec[h], spec[h + 1], spec[h + 2], spec[S_COS_GOAL_TOL]):
            turns += 1.0
        out[k, 0] = length / (to_goal if to_goal > 0 else 1.0)
        out[k, 1] = kill
        out[k, 2] = radar
        out[k, 3] = altitude
        out[k, 4] = turns
        out[k, 5] = slopes
        out[k, 6] = below
        outside = cx < spec[b] or cx > spec[b + 1] or cy < spec[b + 2] or cy > spec[b + 3]
        out[k, 7] = 1.0 if outside else 0.0


@njit(cache=True, error_model="numpy")
def local_batch(terrain: Any, threats: Any, limits: Any, previous: FloatArray,
                candidates: FloatArray, last: NDArray[np.bool_],
                n_waypoints: int) -> FloatArray:  # pragma: no cover - compiled
    """evaluation.evaluate_waypoints: previous, candidates (g, n, 3), last (g,) -> (g, n, 8)."""
    kind, tsc, ttab, txs, tys = terrain
    sites, grid, cells, cell_sites = threats
    spec, anchors = limits[0], limits[1]
    n_g, n = candidates.shape[0], candidates.shape[1]
    out = np.empty((n_g, n, 8))
    for g in range(n_g):
        local_many(kind, tsc, ttab, txs, tys, sites, grid, cells, cell_sites, spec, anchors,
                   previous[g], candidates[g], last[g], n_waypoints, out[g])
    return out


# ---------------------------------------------------------------------------------------------
# the global functions (eqs. 2-14)


@njit(cache=True, error_model="numpy")
def global_batch(terrain: Any, threats: Any, limits: Any,
                 paths: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """evaluation.evaluate_paths: paths (P, N_w, 3) -> (P, 8)."""
    kind, tsc, ttab, txs, tys = terrain
    sites, grid, cells, cell_sites = threats
    spec, anchors, exempt_points = limits
    lo, hi, cos_turn = spec[S_ALPHA], spec[S_BETA], spec[S_COS_TURN]
    b = S_BOUNDS
    n_paths, n_w = paths.shape[0], paths.shape[1]
    n_seg = n_w - 1
    ends = np.empty((n_paths * n_seg, 6))
    exempt = np.zeros(n_paths * n_seg, dtype=np.bool_)
    for p in range(n_paths):
        for i in range(1, n_w):
            row = p * n_seg + i - 1
            for c in range(3):
                ends[row, c] = paths[p, i - 1, c]
                ends[row, 3 + c] = paths[p, i, c]
            exempt[row] = i == n_w - 1  # the goal lies on the ground, and the fixed points
            for e in range(exempt_points.shape[0]):
                if exempt_points[e] == i:
                    exempt[row] = True
    terms = np.empty((n_paths * n_seg, 4))
    segment_terms(kind, tsc, ttab, txs, tys, sites, grid, cells, cell_sites, spec, anchors,
                  ends, exempt, terms)
    out = np.zeros((n_paths, 8))
    for p in range(n_paths):
        length = 0.0
        for i in range(1, n_w):
            row = p * n_seg + i - 1
            dx = paths[p, i, 0] - paths[p, i - 1, 0]
            dy = paths[p, i, 1] - paths[p, i - 1, 1]
            dz = paths[p, i, 2] - paths[p, i - 1, 2]
            length += math.sqrt(dx * dx + dy * dy + dz * dz)
            out[p, 1] += terms[row, 0]
            out[p, 2] += terms[row, 1]
            out[p, 3] += max(paths[p, i, 2] - terms[row, 3], 0.0) / n_w
            out[p, 5] += 1.0 if slope_violated(dx, dy, dz, lo, hi) else 0.0
            out[p, 6] += terms[row, 2]
            if i < n_w - 1:
                bx, by, bz = paths[p, i, 0], paths[p, i, 1], paths[p, i, 2]
                if turn_violated(dx, dy, dz, paths[p, i + 1, 0] - bx, paths[p, i + 1, 1] - by,
                                 paths[p, i + 1, 2] - bz, cos_turn):
                    out[p, 4] += 1.0
                if bx < spec[b] or bx > spec[b + 1] or by < spec[b + 2] or by > spec[b + 3]:
                    out[p, 7] += 1.0
        fx = paths[p, n_w - 1, 0] - paths[p, 0, 0]
        fy = paths[p, n_w - 1, 1] - paths[p, 0, 1]
        fz = paths[p, n_w - 1, 2] - paths[p, 0, 2]
        out[p, 0] = length / math.sqrt(fx * fx + fy * fy + fz * fz)
    return out


# ---------------------------------------------------------------------------------------------
# one generation of Table I


@njit(cache=True, error_model="numpy")
def _pareto2(a0: float, a1: float, b0: float, b1: float) -> bool:  # pragma: no cover
    """(a0, a1) Pareto-dominates (b0, b1)."""
    return a0 <= b0 and a1 <= b1 and (a0 < b0 or a1 < b1)


@njit(cache=True, error_model="numpy")
def dominates(a: FloatArray, b: FloatArray) -> bool:  # pragma: no cover - compiled
    """evaluation.waypoint_dominates for one pair of rows (8,)."""
    a_ok = not (a[4] > 0 or a[5] > 0 or a[6] > 0 or a[7] > 0)
    b_ok = not (b[4] > 0 or b[5] > 0 or b[6] > 0 or b[7] > 0)
    if a_ok and not b_ok:
        return True
    if a_ok != b_ok:
        return False
    if not a_ok:  # both infeasible: Pareto on g1..g4
        no_worse = a[4] <= b[4] and a[5] <= b[5] and a[6] <= b[6] and a[7] <= b[7]
        return bool(no_worse and (a[4] < b[4] or a[5] < b[5] or a[6] < b[6] or a[7] < b[7]))
    if _pareto2(a[0], a[1], b[0], b[1]):
        return True
    return not _pareto2(b[0], b[1], a[0], a[1]) and _pareto2(a[2], a[3], b[2], b[3])


@njit(cache=True, error_model="numpy")
def _pick(u: float, n: int) -> int:  # pragma: no cover - compiled
    return min(int(u * n), n - 1)


@njit(cache=True, error_model="numpy")
def jade_generation(terrain: Any, threats: Any, limits: Any, encoded: FloatArray,
                    points: FloatArray, fitness: FloatArray, won: NDArray[np.bool_],
                    mu_cr: FloatArray, mu_f: FloatArray, normal: FloatArray,
                    uniform: FloatArray, lower: FloatArray, upper: FloatArray,
                    to_cartesian: FloatArray, origin: FloatArray, q_count: int,
                    n_waypoints: int) -> None:  # pragma: no cover - compiled
    """One generation of Table I (SeparateJADE.step), in place.

    ``encoded`` (n_int, N_p, 3), ``points`` (N_w, N_p, 3), ``fitness`` (n_int, N_p, 8) and
    ``won`` (n_int, N_p) hold the previous generation and receive this one; ``mu_cr``,
    ``mu_f`` (n_int,) are updated. The random numbers are the generation's draw of
    SeparateJADE._draw: ``normal`` (n_int, N_p) and ``uniform`` (8, n_int, N_p). Waypoints
    evolve in ascending order (SPEC §2.9): waypoint i's previous neighbour is waypoint i - 1 of
    this generation, and its parent is re-scored against it when that moved."""
    kind, tsc, ttab, txs, tys = terrain
    sites, grid, cells, cell_sites = threats
    spec, anchors = limits[0], limits[1]
    n_int, n_pop = encoded.shape[0], encoded.shape[1]
    order = np.empty(n_pop, dtype=np.int64)
    keys = np.empty((n_pop, 5))
    trial = np.empty((n_pop, 3))
    # the batch scored at once: the offspring, then the parents behind a moved neighbour
    before = np.empty((2 * n_pop, 3))
    after = np.empty((2 * n_pop, 3))
    scored = np.empty((2 * n_pop, 8))
    stale = np.empty(n_pop, dtype=np.int64)
    cr = np.empty(n_pop)
    f = np.empty(n_pop)
    for i in range(n_int):
        # Table I line 8, from mu^i as it is now
        below = 0.5 + math.atan(-mu_f[i] / F_SCALE) / math.pi
        for j in range(n_pop):
            cr[j] = min(max(mu_cr[i] + CR_SIGMA * normal[i, j], 0.0), 1.0)
            p = below + (1.0 - uniform[0, i, j]) * (1.0 - below)
            f[j] = min(max(mu_f[i] + F_SCALE * math.tan(math.pi * (p - 0.5)), TINY), 1.0)
        # x_qbest among the best q of the previous generation's i-th waypoints: fewest
        # violations, then least f2, f1, f3, f4 (separate_jade.best_first), a stable sort
        for j in range(n_pop):
            order[j] = j
            keys[j, 0] = fitness[i, j, 4] + fitness[i, j, 5] + fitness[i, j, 6] + fitness[i, j, 7]
            keys[j, 1] = fitness[i, j, 1]
            keys[j, 2] = fitness[i, j, 0]
            keys[j, 3] = fitness[i, j, 2]
            keys[j, 4] = fitness[i, j, 3]
        for j in range(1, n_pop):
            k = order[j]
            m = j - 1
            while m >= 0:
                o = order[m]
                less = False
                for c in range(5):
                    if keys[k, c] != keys[o, c]:
                        less = keys[k, c] < keys[o, c]
                        break
                if not less:
                    break
                order[m + 1] = o
                m -= 1
            order[m + 1] = k
        for j in range(n_pop):  # mutation (line 12), bounds, crossover (lines 13-20)
            r1 = (j + 1 + _pick(uniform[1, i, j], n_pop - 1)) % n_pop
            lo_r, hi_r = min(j, r1), max(j, r1)
            r2 = _pick(uniform[2, i, j], n_pop - 2)
            if r2 >= lo_r:
                r2 += 1
            if r2 >= hi_r:
                r2 += 1
            q = order[_pick(uniform[3, i, j], q_count)]
            forced = _pick(uniform[4, i, j], 3)
            for c in range(3):
                x = encoded[i, j, c]
                v = x + f[j] * (encoded[i, q, c] - x) + f[j] * (encoded[i, r1, c]
                                                                 - encoded[i, r2, c])
                if v < lower[i, c]:
                    v = (lower[i, c] + x) / 2
                if v > upper[i, c]:
                    v = (upper[i, c] + x) / 2
                trial[j, c] = v if (uniform[5 + c, i, j] < cr[j] or c == forced) else x
            for c in range(3):
                before[j, c] = points[i, j, c]  # waypoint i - 1 of this generation
                after[j, c] = (trial[j, 0] * to_cartesian[0, c] + trial[j, 1] * to_cartesian[1, c]
                               + trial[j, 2] * to_cartesian[2, c]) + origin[c]
        n_stale = 0
        if i > 0:  # SPEC §2.9: parents behind a moved neighbour are scored against it
            for j in range(n_pop):
                if won[i - 1, j]:
                    stale[n_stale] = j
                    for c in range(3):
                        before[n_pop + n_stale, c] = points[i, j, c]
                        after[n_pop + n_stale, c] = points[i + 1, j, c]
                    n_stale += 1
        m_all = n_pop + n_stale
        local_many(kind, tsc, ttab, txs, tys, sites, grid, cells, cell_sites, spec, anchors,
                   before[:m_all], after[:m_all], i == n_int - 1, n_waypoints, scored[:m_all])
        for s in range(n_stale):
            for k in range(8):
                fitness[i, stale[s], k] = scored[n_pop + s, k]
        wins = 0
        sum_cr = 0.0
        sum_f = 0.0
        sum_f2 = 0.0
        for j in range(n_pop):  # line 21; an offspring on its parent's spot never wins
            same = (after[j, 0] == points[i + 1, j, 0] and after[j, 1] == points[i + 1, j, 1]
                    and after[j, 2] == points[i + 1, j, 2])
            wins_here = not same and dominates(scored[j], fitness[i, j])
            won[i, j] = wins_here
            if wins_here:
                for c in range(3):
                    encoded[i, j, c] = trial[j, c]
                    points[i + 1, j, c] = after[j, c]
                for k in range(8):
                    fitness[i, j, k] = scored[j, k]
                wins += 1
                sum_cr += cr[j]
                sum_f += f[j]
                sum_f2 += f[j] * f[j]
        if wins > 0:  # lines 29-30
            mu_cr[i] = (1 - ADAPTATION_C) * mu_cr[i] + ADAPTATION_C * (sum_cr / wins)
            mu_f[i] = (1 - ADAPTATION_C) * mu_f[i] + ADAPTATION_C * (sum_f2 / sum_f)


@njit(cache=True, error_model="numpy")
def population_metrics(points: FloatArray, fitness: FloatArray,
                       cos_turn: float) -> tuple[FloatArray, FloatArray]:  # pragma: no cover
    """SeparateJADE.population: the paths (N_p, N_w, 3) of ``points`` (N_w, N_p, 3) and their
    global evaluation: the sums of the waypoints' local values, with f1 and g1 of the paths."""
    n_w, n_pop = points.shape[0], points.shape[1]
    paths = np.empty((n_pop, n_w, 3))
    metrics = np.zeros((n_pop, 8))
    for j in range(n_pop):
        for i in range(n_w):
            for c in range(3):
                paths[j, i, c] = points[i, j, c]
        for i in range(fitness.shape[0]):
            for k in range(8):
                metrics[j, k] += fitness[i, j, k]
        length = 0.0
        turns = 0.0
        for i in range(1, n_w):
            dx = paths[j, i, 0] - paths[j, i - 1, 0]
            dy = paths[j, i, 1] - paths[j, i - 1, 1]
            dz = paths[j, i, 2] - paths[j, i - 1, 2]
            length += math.sqrt(dx * dx + dy * dy + dz * dz)
            if i < n_w - 1 and turn_violated(
                    dx, dy, dz, paths[j, i + 1, 0] - paths[j, i, 0],
                    paths[j, i + 1, 1] - paths[j, i, 1], paths[j, i + 1, 2] - paths[j, i, 2],
                    cos_turn):
                turns += 1.0
        fx = paths[j, n_w - 1, 0] - paths[j, 0, 0]
        fy = paths[j, n_w - 1, 1] - paths[j, 0, 1]
        fz = paths[j, n_w - 1, 2] - paths[j, 0, 2]
        metrics[j, 0] = length / math.sqrt(fx * fx + fy * fy + fz * fz)
        metrics[j, 4] = turns
    return paths, metrics


# ---------------------------------------------------------------------------------------------
# the final selection


@njit(cache=True, error_model="numpy")
def select_index(metrics: FloatArray, prefs: FloatArray, use_prefs: bool,
                 v: float) -> int:  # pragma: no cover - compiled
    """evaluation.select_final: the row SPEC §2.11 selects among ``metrics`` (n, 8) (the
    lowest index among equals); ``prefs`` (PLR, PKill, RRD, FA) when ``use_prefs``."""
    n = metrics.shape[0]
    if use_prefs:  # successes first, the shortest of them
        best = -1
        for i in range(n):
            m = metrics[i]
            ok = (not (m[4] > 0 or m[5] > 0 or m[6] > 0 or m[7] > 0) and m[0] < prefs[0]
                  and m[1] <= prefs[1] and m[2] < prefs[2] and m[3] < prefs[3])
            if ok and (best < 0 or m[0] < metrics[best, 0]):
                best = i
        if best >= 0:
            return best
    least_f2 = math.inf
    feasible = 0
    for i in range(n):
        if metrics[i, 4] + metrics[i, 5] + metrics[i, 6] + metrics[i, 7] == 0:
            feasible += 1
            least_f2 = min(least_f2, metrics[i, 1])
    best = -1
    if feasible:  # no kill risk, else within V of the least; then the shortest
        for i in range(n):
            m = metrics[i]
            if m[4] + m[5] + m[6] + m[7] != 0:
                continue
            ok = m[1] == 0 if least_f2 == 0 else m[1] / least_f2 < v
            if ok and (best < 0 or m[0] < metrics[best, 0]):
                best = i
        return best
    for i in range(n):  # fewest violations, then least f2, then least f1
        if best < 0:
            best = i
            continue
        a, b = metrics[i], metrics[best]
        va, vb = a[4] + a[5] + a[6] + a[7], b[4] + b[5] + b[6] + b[7]
        if va < vb or (va == vb and (a[1] < b[1] or (a[1] == b[1] and a[0] < b[0]))):
            best = i
    return best


@njit(cache=True, error_model="numpy")
def dominance_counts(metrics: FloatArray) -> NDArray[np.int64]:  # pragma: no cover - compiled
    """How many rows of ``metrics`` (P, 8) dominate each one under the priority levels of
    §III.B (evaluation.waypoint_dominates for every pair), O(P^2) without the (P, P) arrays."""
    n = metrics.shape[0]
    out = np.zeros(n, dtype=np.int64)
    ok = np.empty(n, dtype=np.bool_)
    for i in range(n):
        m = metrics[i]
        ok[i] = not (m[4] > 0 or m[5] > 0 or m[6] > 0 or m[7] > 0)
    for i in range(n):
        a0, a1, a2, a3 = metrics[i, 0], metrics[i, 1], metrics[i, 2], metrics[i, 3]
        g0, g1, g2, g3 = metrics[i, 4], metrics[i, 5], metrics[i, 6], metrics[i, 7]
        for j in range(n):
            if i == j:
                continue
            b0, b1, b2, b3 = metrics[j, 0], metrics[j, 1], metrics[j, 2], metrics[j, 3]
            if ok[i] and not ok[j]:
                wins = True
            elif ok[i]:
                primary = _pareto2(a0, a1, b0, b1)
                wins = primary or (not _pareto2(b0, b1, a0, a1) and _pareto2(a2, a3, b2, b3))
            elif not ok[j]:
                h0, h1, h2, h3 = metrics[j, 4], metrics[j, 5], metrics[j, 6], metrics[j, 7]
                wins = (g0 <= h0 and g1 <= h1 and g2 <= h2 and g3 <= h3
                        and (g0 < h0 or g1 < h1 or g2 < h2 or g3 < h3))
            else:
                wins = False
            if wins:
                out[j] += 1
    return out
