"""The geometric seed of separate-jade-plus: a shortest path through free space on a lattice of
the leg's rotated frame, monotone along x' (the external restriction of SPEC §2.7, so that it can
be encoded as the paper's waypoints are).

The lattice has columns x' = c dx' and rows y' = r dy; each node flies at one altitude: ``cruise``
above the terrain, or higher where the scenario's terrain clearance (SPEC §1, required(p) =
min(terrain, s d(p)), ramping up from the start, the goal and the fixed points) needs it, or over
the top of a kill ball. A node is free when it is on the map, clear of every kill zone by the
scenario's zone clearance plus ``zone_margin`` (balls by their 3-D distance, cylinders by the
horizontal one) and below the ceiling. From column c the path moves to column c + 1, at most
``max_row_step`` rows across. A move costs its length
plus ``radar_weight`` times the radar risk it collects, in units of the risk the metric f3 would
count along that length (``risk_density`` dividing points per unit of length). Dynamic
programming over the columns finds the cheapest path from the start to the goal, for several
radar weights at once (one batch dimension), in a few array operations per column.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import Problem

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Lattice spacing along and across the start-goal line (scenario units).
STEP_ALONG = 0.1
STEP_ACROSS = 0.1
#: Rows a move may cross (2: headings up to atan(2 dy / dx') = 63 deg off x').
MAX_ROW_STEP = 2


@dataclass
class Lattice:
    """Nodes (column c, row r) with the altitude a path flies there and its radar risk."""

    problem: Problem
    frame: RotatedFrame
    xp: FloatArray  # (C + 1,) column x'
    yp: FloatArray  # (J,) row y'
    row0: int  # the row of y' = 0
    altitude: FloatArray  # (C + 1, J) flight altitude; inf where blocked
    _risk: FloatArray | None = None
    #: (C + 1, J): nodes the path may fly to straight from the start (``launch``) or from which
    #: it may fly straight to the goal (``landing``), besides the moves between columns; None:
    #: only those moves (see :func:`mark_ends`)
    launch: BoolArray | None = None
    landing: BoolArray | None = None

    @property
    def risk(self) -> FloatArray:
        """(C + 1, J) radar risk (eq. 5 summed over radars) at each node's altitude, computed
        when first needed (the shortest path needs none)."""
        if self._risk is None:
            risk = np.zeros(self.altitude.shape)
            if len(self.problem.threat_radius) > self.problem.n_missiles:
                _add_radar_risk(self.problem, self.frame, self.xp, self.yp,
                                np.where(np.isfinite(self.altitude), self.altitude, 0.0), risk)
            self._risk = risk
        return self._risk


def build_lattice(problem: Problem, start: FloatArray, goal: FloatArray, *, zone_margin: float,
                  cruise: float, lift: float = 0.0, step_along: float = STEP_ALONG,
                  step_across: float = STEP_ACROSS, band: float | None = None) -> Lattice:
    """The lattice of the leg ``start`` -> ``goal`` of ``problem``: each node flies
    max(``cruise``, required(p) + ``lift``) above the terrain (required(p) the problem's terrain
    clearance there), or the zone clearance plus ``zone_margin`` over the top of a kill ball
    there if that is higher; a node is blocked off the map, inside a cylinder (inflated alike)
    or where that altitude is above the ceiling."""
    b = problem.bounds
    frame = RotatedFrame(start, goal, b, 3)  # its boxes are not used
    n_col = max(2, math.ceil(frame.length / step_along))
    xp = np.linspace(0.0, frame.length, n_col + 1)
    half = math.ceil(frame.width / step_across)
    if band is not None:  # only rows within `band` of the start-goal line
        half = min(half, math.ceil(band / step_across))
    yp = step_across * np.arange(-half, half + 1, dtype=np.float64)
    xy = frame.to_xy(xp[:, None], yp[None, :])  # (C + 1, J, 2)
    on_map = ((xy[..., 0] >= b[0, 0]) & (xy[..., 0] <= b[0, 1])
              & (xy[..., 1] >= b[1, 0]) & (xy[..., 1] <= b[1, 1]))
    ground = np.full(on_map.shape, np.inf)
    ground[on_map] = problem.terrain.height_clamped(xy[on_map][:, 0], xy[on_map][:, 1])
    height = np.full(on_map.shape, cruise)
    if problem.terrain_clearance > 0:
        flat = np.column_stack([xy.reshape(-1, 2), np.zeros(xy.shape[0] * xy.shape[1])])
        required = problem.required_clearance(flat).reshape(on_map.shape)
        height = np.maximum(height, required + lift)
    altitude = ground + height
    blocked = ~on_map
    if problem.n_missiles:
        _raise_over_zones(problem, frame, xp, yp, problem.zone_margin + zone_margin, altitude,
                          blocked)
    blocked |= altitude > b[2, 1]
    return Lattice(problem, frame, xp, yp, half, np.where(blocked, np.inf, altitude))


def _windows(frame: RotatedFrame, xp: FloatArray, yp: FloatArray, centre: FloatArray,
             reach: FloatArray) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """(zone, column, row, horizontal distance^2) of every node within ``reach`` of a zone
    centre (K, 3), all zones at once."""
    cf = frame.to_frame(centre[:, :2])
    dxp, dyp = xp[1] - xp[0], yp[1] - yp[0]
    w_c = math.ceil(float(reach.max()) / dxp) + 1
    w_r = math.ceil(float(reach.max()) / dyp) + 1
    ci = np.rint(cf[:, 0] / dxp).astype(np.int64)
    ri = np.rint((cf[:, 1] - yp[0]) / dyp).astype(np.int64)
    cc = ci[:, None, None] + np.arange(-w_c, w_c + 1)[None, :, None]
    rr = ri[:, None, None] + np.arange(-w_r, w_r + 1)[None, None, :]
    cc, rr = np.broadcast_arrays(cc, rr)
    kk = np.broadcast_to(np.arange(len(reach))[:, None, None], cc.shape)
    ok = (cc >= 0) & (cc < len(xp)) & (rr >= 0) & (rr < len(yp))
    kk, cc, rr = kk[ok], cc[ok], rr[ok]
    rho2 = (xp[cc] - cf[kk, 0]) ** 2 + (yp[rr] - cf[kk, 1]) ** 2
    near = rho2 <= reach[kk] ** 2
    return kk[near], cc[near], rr[near], rho2[near]


def _raise_over_zones(problem: Problem, frame: RotatedFrame, xp: FloatArray, yp: FloatArray,
                      margin: float, altitude: FloatArray, blocked: BoolArray) -> None:
    m = problem.n_missiles
    centre, radius = problem.threat_centre[:m], problem.threat_radius[:m] + margin
    kk, cc, rr, rho2 = _windows(frame, xp, yp, centre, radius)
    cylinder = problem.threat_vertical_weight[kk] == 0
    blocked[cc[cylinder], rr[cylinder]] = True
    ball = ~cylinder
    top = centre[kk[ball], 2] + np.sqrt(radius[kk[ball]] ** 2 - rho2[ball])
    np.maximum.at(altitude, (cc[ball], rr[ball]), top)


def _add_radar_risk(problem: Problem, frame: RotatedFrame, xp: FloatArray, yp: FloatArray,
                    altitude: FloatArray, risk: FloatArray) -> None:
    m = problem.n_missiles
    centre, radius = problem.threat_centre[m:], problem.threat_radius[m:]
    kk, cc, rr, rho2 = _windows(frame, xp, yp, centre, radius)
    dz = altitude[cc, rr] - centre[kk, 2]
    d2 = rho2 + problem.threat_vertical_weight[m + kk] * dz * dz
    inside = d2 <= radius[kk] ** 2
    kk, cc, rr, d2 = kk[inside], cc[inside], rr[inside], d2[inside]
    value = problem.threat_numerator[m + kk] / (problem.threat_offset[m + kk]
                                                + np.maximum(d2 * d2, 1e-24))
    flat = np.ravel_multi_index((cc, rr), risk.shape)
    risk += np.bincount(flat, weights=value, minlength=risk.size).reshape(risk.shape)


def mark_ends(lattice: Lattice, start: FloatArray, goal: FloatArray,
              clear: Callable[[FloatArray, FloatArray], BoolArray], reach: float) -> None:
    """Mark the nodes within ``reach`` (horizontally) of the start whose chord from it is
    ``clear`` (a (n, 3), b (n, 3) -> (n,)) as launch nodes, and those near the goal whose chord
    to it is clear as landing nodes. Near an end on the ground the path has to climb out of the
    terrain clearance's ramp (SPEC §1) and keep the slope limit: the first move of the
    lattice (one column, at most two rows across) often can not, a longer chord in a better
    direction can."""
    xy = lattice.frame.to_xy(*np.meshgrid(lattice.xp, lattice.yp, indexing="ij"))
    pts = np.concatenate([xy, lattice.altitude[..., None]], axis=-1)  # (C + 1, J, 3)
    free = np.isfinite(lattice.altitude)
    free[0] = free[-1] = False
    for end, name in ((start, "launch"), (goal, "landing")):
        near = free & (np.hypot(xy[..., 0] - end[0], xy[..., 1] - end[1]) <= reach)
        cc, rr = np.nonzero(near)
        mark = np.zeros(free.shape, dtype=bool)
        if cc.size:
            nodes = pts[cc, rr]
            ends = np.broadcast_to(end, nodes.shape)
            ok = clear(ends, nodes) if name == "launch" else clear(nodes, ends)
            mark[cc[ok], rr[ok]] = True
        setattr(lattice, name, mark)


def cheapest_paths(lattice: Lattice, start: FloatArray, goal: FloatArray,
                   radar_weights: FloatArray, risk_density: float, *,
                   max_row_step: int = MAX_ROW_STEP) -> list[FloatArray | None]:
    """For each radar weight, the cheapest monotone lattice path start -> goal as Cartesian
    points (one per column it visits, at most C + 1, 3), the true start and goal at its ends;
    None where the lattice has none.

    A move from node (c - 1, r - a) to (c, r) costs its 3-D length times 1 + weight * density *
    the arrival node's risk; so does a chord from the start to a launch node or from a landing
    node to the goal (:func:`mark_ends`)."""
    xp, yp, alt = lattice.xp, lattice.yp, lattice.altitude
    n_col, n_row = alt.shape
    n_w = len(radar_weights)
    dxp, dyp = xp[1] - xp[0], yp[1] - yp[0]
    steps = np.arange(-max_row_step, max_row_step + 1)
    pad = max_row_step
    if np.any(radar_weights != 0):
        unit = 1.0 + radar_weights[:, None, None] * risk_density * lattice.risk[None]
    else:
        unit = np.ones((len(radar_weights), *alt.shape))  # (W, C + 1, J)
    horizontal2 = dxp**2 + (steps * dyp) ** 2  # (A,)
    z0 = alt.copy()
    z0[0, :] = np.inf
    z0[0, lattice.row0] = start[2]
    z0[-1, :] = np.where(np.arange(n_row) == lattice.row0, goal[2], np.inf)
    # the cost of every move at once: arriving at (c, r) from (c - 1, r - steps[a])
    idx = pad - steps[:, None] + np.arange(n_row)[None, :]  # (A, J)
    padded_z = np.full((n_col, n_row + 2 * pad), np.inf)
    padded_z[:, pad:pad + n_row] = z0
    z_from = padded_z[:-1][:, idx]  # (C, A, J)
    z_to = z0[1:, None, :]
    open_ = np.isfinite(z_from) & np.isfinite(z_to)
    dz = np.where(open_, z_to - np.where(open_, z_from, 0.0), 0.0)
    length = np.where(open_, np.sqrt(horizontal2[None, :, None] + dz * dz), np.inf)
    # (C, W, J, K) with K = A reversed: the move into row r from padded row r + k (k = 0..A-1,
    # i.e. from row r - steps[A - 1 - k]), so that a sliding window of the padded costs lines up
    move = (length[:, None, ::-1, :] * unit[:, 1:].transpose(1, 0, 2)[:, :, None, :]
            ).transpose(0, 1, 3, 2).copy()
    cost = np.full((n_w, n_row), np.inf)
    cost[:, lattice.row0] = 0.0
    back = np.empty((n_col, n_w, n_row), dtype=np.int64)
    padded_c = np.full((n_w, n_row + 2 * pad), np.inf)
    n_a = len(steps)
    window = np.lib.stride_tricks.sliding_window_view(padded_c, n_a, axis=1)  # (W, J, K)
    w_idx, r_idx = np.arange(n_w)[:, None], np.arange(n_row)[None, :]
    launch = landing = None
    if lattice.launch is not None and lattice.landing is not None:
        xy_all = lattice.frame.to_xy(*np.meshgrid(xp, yp, indexing="ij"))
        nodes = np.concatenate([xy_all, z0[..., None]], axis=-1)

        def chord(end: FloatArray, mask: BoolArray) -> FloatArray:
            out = np.full(mask.shape, np.inf)
            out[mask] = np.linalg.norm(nodes[mask] - end, axis=-1)
            return out

        launch = chord(start, lattice.launch) * unit  # (W, C + 1, J)
        landing = chord(goal, lattice.landing) * unit[:, -1, lattice.row0][:, None, None]
    best_landing = np.full(n_w, np.inf)
    landed_at = np.zeros((n_w, 2), dtype=np.int64)
    jumped = n_a  # a back pointer beyond the moves: arrived from the start by a launch chord
    for c in range(1, n_col):
        padded_c[:, pad:pad + n_row] = cost
        options = window + move[c - 1]
        k = np.argmin(options, axis=2)
        cost = options[w_idx, r_idx, k]
        back[c] = n_a - 1 - k
        if launch is not None and landing is not None:
            take = launch[:, c] < cost
            cost = np.where(take, launch[:, c], cost)
            back[c] = np.where(take, jumped, back[c])
            total = cost + landing[:, c]
            r_best = np.argmin(total, axis=1)
            better = total[np.arange(n_w), r_best] < best_landing
            best_landing = np.where(better, total[np.arange(n_w), r_best], best_landing)
            landed_at[better] = np.column_stack([np.full(int(better.sum()), c), r_best[better]])
    out: list[FloatArray | None] = []
    for w in range(n_w):
        final = cost[w, lattice.row0]
        if not np.isfinite(min(final, best_landing[w])):
            out.append(None)
            continue
        cols, rows_ = [], []
        if best_landing[w] < final:  # the last chord lands on the goal from a landing node
            c, r = int(landed_at[w, 0]), int(landed_at[w, 1])
            cols.append(n_col - 1)
            rows_.append(lattice.row0)
        else:
            c, r = n_col - 1, lattice.row0
        while c > 0:
            cols.append(c)
            rows_.append(r)
            b = int(back[c, w, r])
            if b == jumped:
                c, r = 0, lattice.row0
                break
            r -= int(steps[b])
            c -= 1
        cols.append(0)
        rows_.append(r)
        col_idx, row_idx = np.array(cols[::-1]), np.array(rows_[::-1])
        xy = lattice.frame.to_xy(xp[col_idx], yp[row_idx])
        out.append(np.column_stack([xy, z0[col_idx, row_idx]]))
    return out
