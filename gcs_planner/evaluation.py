"""The paper's evaluation functions, vectorised over batches.

Global functions (eqs. 1-14) score whole paths; local functions (eqs. 15-23) score candidate
waypoints against their previous neighbour (and the goal, for the terms that need a successor).
Both return an ``(n, 8)`` array whose columns are :data:`COLUMNS`: objectives f1..f4 then
constraint violation counts g1..g4. Every choice the paper leaves open is made as SPEC §2 fixes it.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.scenario import Scenario, resolve_point
from gcs_planner.terrain import Terrain, terrain_from_spec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Columns of an evaluation array.
COLUMNS = (
    "path_length_ratio", "kill", "radar", "altitude",
    "turn_violations", "slope_violations", "terrain_violations", "map_violations",
)
F1, F2, F3, F4, G1, G2, G3, G4 = range(8)
N_CRITERIA = 8

#: Floor on d^4 in eq. (5), so that a point exactly on a radar scores a huge but finite risk.
_MIN_D4 = 1e-24
#: V of §II.C: paths with f2 / min f2 >= V are discarded in the final selection.
SELECTION_V = 1.05


class Threats:
    """Missiles and radars, arranged to score batches of points (eqs. 3-6).

    Threats are kept by site: a missile and a radar with the same centre and shape (as in the
    paper's scenarios) share one site and one distance computation. A grid of square cells over
    the zones' horizontal extent lists, for each cell, the sites whose zone reaches it (a point
    inside a ball or a cylinder is within R of its centre horizontally), so each point is scored
    only against the few sites listed for its cell, with exact float64 distances, and each point
    scores the same whatever batch it comes in."""

    #: cells per largest zone radius, and a cap on the number of cells
    CELLS_PER_REACH = 4
    MAX_CELLS = 1 << 18

    def __init__(self, centre: FloatArray, radius: FloatArray, vertical_weight: FloatArray,
                 numerator: FloatArray, offset: FloatArray, is_radar: NDArray[np.bool_]) -> None:
        # site of each threat: a radar joins the first unpaired missile of identical zone centre
        free_missile: dict[tuple[float, ...], list[int]] = {}
        site_of = np.empty(len(radius), dtype=np.int64)
        sites: list[tuple[float, ...]] = []
        for k in range(len(radius)):
            key = (*centre[k], vertical_weight[k])
            if is_radar[k] and free_missile.get(key):
                site_of[k] = free_missile[key].pop(0)
                continue
            site_of[k] = len(sites)
            sites.append(key)
            if not is_radar[k]:
                free_missile.setdefault(key, []).append(len(sites) - 1)
        n_sites = len(sites)
        table = np.array(sites, dtype=np.float64).reshape(n_sites, 4)
        self.count = n_sites
        self.x, self.y, self.z, self.weight = (table[:, k].copy() for k in range(4))
        # per site, column 0 the missile (eq. 4), column 1 the radar (eq. 5); -1: none
        radius2 = np.full((n_sites, 2), -1.0)
        numerators = np.zeros((n_sites, 2))
        offsets = np.ones((n_sites, 2))
        column = is_radar.astype(np.int64)
        radius2[site_of, column] = radius**2
        numerators[site_of, column] = numerator
        offsets[site_of, column] = offset
        self.reach2 = radius2.max(axis=1)
        #: per site: r^2, numerator and offset of the missile, then of the radar
        self.params = np.column_stack([radius2[:, 0], numerators[:, 0], offsets[:, 0],
                                       radius2[:, 1], numerators[:, 1], offsets[:, 1]])
        self._build_grid()

    def _build_grid(self) -> None:
        """The cell lists in CSR form: cell c lists ``cell_sites[cell_first[c]:][:cell_count[c]]``
        in ascending order, for cells c = row * n_x + col of ``grid_shape`` (n_y, n_x); cell
        (row, col) covers x from origin_x + (col - 1) size, and the outer ring lists none."""
        reach = np.sqrt(np.maximum(self.reach2, 0.0))
        if self.count == 0 or not np.any(reach > 0):
            self.origin, self.cell_size, self.grid_shape = np.zeros(2), 1.0, (1, 1)
            self.cell_sites = np.zeros(0, dtype=np.intp)
            self.cell_count = np.zeros(1, dtype=np.intp)
            self.cell_first = np.zeros(1, dtype=np.intp)
            return
        xy = np.column_stack([self.x, self.y])
        lo = (xy - reach[:, None]).min(axis=0)
        span = (xy + reach[:, None]).max(axis=0) - lo
        size = max(float(reach.max()) / self.CELLS_PER_REACH,
                   math.sqrt(float(span[0] * span[1]) / self.MAX_CELLS),
                   float(span.max()) / math.sqrt(self.MAX_CELLS), 1e-9)
        n_x, n_y = (np.ceil(span / size).astype(np.int64) + 1).tolist()
        self.origin, self.cell_size = lo, size
        # site s reaches cell (r, c) when its centre is within its reach of the cell's square,
        # grown by a hair so that a point the floor puts in a neighbouring cell is still covered;
        # each site is tested against the window of cells around it
        margin = 1e-9 * (size + float(np.abs(lo).max()))
        first = np.floor((xy - reach[:, None] - lo) / size).astype(np.int64) - 1  # (S, 2)
        steps = np.arange(int(np.ceil(2.0 * float(reach.max()) / size)) + 3)
        c_idx = np.clip(first[:, 0, None, None] + steps[None, None, :], 0, n_x - 1)  # (S, 1, w)
        r_idx = np.clip(first[:, 1, None, None] + steps[None, :, None], 0, n_y - 1)  # (S, w, 1)
        cell_x, cell_y = lo[0] + size * c_idx, lo[1] + size * r_idx
        sx, sy = self.x[:, None, None], self.y[:, None, None]
        dx = np.maximum(np.maximum(cell_x - margin - sx, sx - (cell_x + size + margin)), 0.0)
        dy = np.maximum(np.maximum(cell_y - margin - sy, sy - (cell_y + size + margin)), 0.0)
        hit = dx * dx + dy * dy <= (reach * reach)[:, None, None] * (1 + 1e-12)  # (S, w, w)
        # (row + 1, col + 1) in the grid with its empty outer ring; a window clipped at the edge
        # repeats cells, so each (cell, site) pair is kept once, sorted by cell then site
        cells = ((np.broadcast_to(r_idx, hit.shape)[hit] + 1) * (n_x + 2)
                 + np.broadcast_to(c_idx, hit.shape)[hit] + 1)
        pairs = np.unique(cells * self.count + np.nonzero(hit)[0])
        cell_of, self.cell_sites = np.divmod(pairs, self.count)
        self.grid_shape = (n_y + 2, n_x + 2)
        self.cell_count = np.bincount(cell_of, minlength=self.grid_shape[0] * self.grid_shape[1])
        self.cell_first = np.cumsum(self.cell_count) - self.cell_count

    def risk(self, points: FloatArray) -> FloatArray:
        """PK (eq. 4) summed over missiles and RD (eq. 5) summed over radars, and over the
        last-but-one axis: ``points`` (..., N_d, 3) -> (..., 2), e.g. per segment over its
        dividing points."""
        lead, nd = points.shape[:-2], points.shape[-2]
        size = math.prod(lead)
        if self.count == 0 or size == 0:
            return np.zeros((*lead, 2))
        pts = points.reshape(-1, 3)
        x, y = pts[:, 0], pts[:, 1]
        n_y, n_x = self.grid_shape
        col = np.clip(np.floor((x - self.origin[0]) / self.cell_size) + 1, 0, n_x - 1)
        row = np.clip(np.floor((y - self.origin[1]) / self.cell_size) + 1, 0, n_y - 1)
        cell = row.astype(np.intp) * n_x + col.astype(np.intp)
        # the (point, site) pairs of each point's cell, point by point, sites ascending
        count = np.take(self.cell_count, cell)
        point = np.repeat(np.arange(len(cell)), count)
        ends = np.cumsum(count)
        shift = np.take(self.cell_first, cell) - (ends - count)
        k = np.take(self.cell_sites, np.arange(int(ends[-1])) + np.take(shift, point))
        dx = np.take(x, point) - np.take(self.x, k)
        dy = np.take(y, point) - np.take(self.y, k)
        h2 = dx * dx + dy * dy
        inside = np.flatnonzero(h2 <= np.take(self.reach2, k))
        k, point = np.take(k, inside), np.take(point, inside)
        dz = np.take(pts[:, 2], point) - np.take(self.z, k)
        d2 = np.take(h2, inside) + np.take(self.weight, k) * (dz * dz)  # 3-D or horizontal
        p = np.take(self.params, k, axis=0)  # (pairs, 6)
        d4 = np.maximum(d2 * d2, _MIN_D4)
        kill = np.where(d2 <= p[:, 0], p[:, 1] / (p[:, 2] + d4), 0.0)  # eq. (4)
        radar = np.where(d2 <= p[:, 3], p[:, 4] / (p[:, 5] + d4), 0.0)  # eq. (5)
        segment = point // nd
        summed = np.empty((size, 2))
        summed[:, 0] = np.bincount(segment, weights=kill, minlength=size)
        summed[:, 1] = np.bincount(segment, weights=radar, minlength=size)
        return summed.reshape(*lead, 2)


@dataclass(frozen=True, eq=False)
class Problem:
    """A scenario resolved into arrays: what every evaluation needs, in scenario units/radians.

    Threats are kept as columns, missiles first, then radars."""

    start: FloatArray  # (3,)
    goal: FloatArray  # (3,)
    bounds: FloatArray  # (3, 2): [[x_lo, x_hi], [y_lo, y_hi], [z_lo, z_hi]]
    terrain: Terrain
    n_missiles: int
    threat_centre: FloatArray  # (K, 3)
    threat_radius: FloatArray  # (K,)
    threat_vertical_weight: FloatArray  # (K,) 1 for balls, 0 for cylinders
    threat_numerator: FloatArray  # (K,) R^4 for missiles (eq. 4), delta^4 for radars (eq. 5)
    threat_offset: FloatArray  # (K,) R^4 for missiles, 0 for radars
    max_turn_rad: float
    slope_lo: float
    slope_hi: float
    n_dividing: int
    #: indices of path points, besides the goal, exempt from the terrain check: the fixed points
    #: a path must pass through (vias, IFs), on the ground like the goal (SPEC §2.1)
    terrain_exempt: tuple[int, ...] = ()
    #: for one leg of a path cut at fixed points: horizontal directions the path should keep
    #: through its start and its goal (when they are fixed points), and how far off them it may
    #: go (radians). The local evaluation then also counts, as a turn violation, a first
    #: waypoint whose segment from the start, or a last waypoint whose segment to the goal, is
    #: further off, so that the turn at a fixed point, which no leg sees, stays within the limit
    #: when the tolerances of the two legs meeting there add up to it. None: no such term.
    start_heading: FloatArray | None = None
    goal_heading: FloatArray | None = None
    start_tolerance: float = 0.0
    goal_tolerance: float = 0.0
    #: SPEC §1 ``limits.clearance`` (scenario units). Every kill zone reaches ``zone_margin``
    #: beyond its radius in eqs. (3)-(4) (``threat_radius`` keeps the zone's own radius; the
    #: missiles' ``threat_numerator`` and ``threat_offset`` are (R + zone_margin)^4); radars are
    #: unchanged. A dividing point violates the terrain constraint when its height above the
    #: terrain is <= 0 or below min(terrain_clearance, s d), s = 0.5 min(beta, -alpha), d its
    #: horizontal distance to the nearest of :attr:`anchors`.
    zone_margin: float = 0.0
    terrain_clearance: float = 0.0
    #: the points (n, 3) the terrain clearance ramps up from: the whole route's start, goal and
    #: fixed points, which a leg keeps (:meth:`leg`); None: this problem's start and goal
    route_anchors: FloatArray | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, n_dividing: int | None = None) -> Problem:
        """Resolve ``scenario``: points on the terrain get their heights, degrees become radians."""
        terrain = terrain_from_spec(scenario.terrain)
        clearance = scenario.limits.clearance
        radii, weights, numerators, offsets = [], [], [], []
        for missile in scenario.missiles:
            radii.append(missile.radius)
            weights.append(0.0 if missile.shape == "cylinder" else 1.0)
            numerators.append((missile.radius + clearance.zones)**4)
            offsets.append((missile.radius + clearance.zones)**4)
        for radar in scenario.radars:
            radii.append(radar.radius)
            weights.append(0.0 if radar.shape == "cylinder" else 1.0)
            numerators.append(radar.intensity**4)
            offsets.append(0.0)
        centres = _resolve_points([m.at for m in scenario.missiles]
                                  + [r.at for r in scenario.radars], terrain)
        b = scenario.bounds
        start = np.array(resolve_point(scenario.start, terrain))
        goal = np.array(resolve_point(scenario.goal, terrain))
        vias = [resolve_point(v, terrain) for v in scenario.vias]
        return cls(
            start=start,
            goal=goal,
            bounds=np.array([b.x, b.y, b.z], dtype=np.float64),
            terrain=terrain,
            n_missiles=len(scenario.missiles),
            threat_centre=centres,
            threat_radius=np.array(radii, dtype=np.float64),
            threat_vertical_weight=np.array(weights, dtype=np.float64),
            threat_numerator=np.array(numerators, dtype=np.float64),
            threat_offset=np.array(offsets, dtype=np.float64),
            max_turn_rad=math.radians(scenario.limits.max_turn_deg),
            slope_lo=scenario.limits.slope[0],
            slope_hi=scenario.limits.slope[1],
            n_dividing=scenario.planner.dividing_points if n_dividing is None else n_dividing,
            zone_margin=clearance.zones,
            terrain_clearance=clearance.terrain,
            route_anchors=np.vstack([start, goal, np.array(vias).reshape(-1, 3)]),
        )

    @cached_property
    def threats(self) -> Threats:
        """The threats arranged for scoring (built once; legs share their parent's); kill zones
        reach ``zone_margin`` beyond their radius."""
        every = np.arange(len(self.threat_radius))
        is_radar = every >= self.n_missiles
        reach = self.threat_radius + np.where(is_radar, 0.0, self.zone_margin)
        return Threats(self.threat_centre, reach, self.threat_vertical_weight,
                       self.threat_numerator, self.threat_offset, is_radar)

    @cached_property
    def packed(self) -> tuple[Any, Any, Any] | None:
        """This problem as the compiled kernels read it (gcs_planner.kernels.pack); None: the
        numpy functions evaluate it."""
        if not kernels_enabled():
            return None
        from gcs_planner import kernels

        return kernels.pack(self)

    @property
    def anchors(self) -> FloatArray:
        """The start, goal and fixed points (n, 3) from which the terrain clearance ramps up."""
        if self.route_anchors is None:
            return np.vstack([self.start, self.goal])
        return self.route_anchors

    @property
    def ramp_slope(self) -> float:
        """s of SPEC §1: the terrain clearance needed at horizontal distance d from the nearest
        anchor is min(terrain_clearance, s d), s = 0.5 min(beta, -alpha), so that a path can
        climb out of a fixed point and descend into one within its slope limit."""
        return 0.5 * min(self.slope_hi, -self.slope_lo)

    def required_clearance(self, points: FloatArray) -> FloatArray:
        """required(p) of SPEC §1 for points (..., 3) -> (...): min(terrain_clearance, s d(p))."""
        anchors = self.anchors
        d2 = ((points[..., None, 0] - anchors[:, 0]) ** 2
              + (points[..., None, 1] - anchors[:, 1]) ** 2).min(axis=-1)
        out: FloatArray = np.minimum(self.terrain_clearance, self.ramp_slope * np.sqrt(d2))
        return out

    def below_terrain(self, points: FloatArray, ground: FloatArray) -> BoolArray:
        """The terrain constraint of eqs. (11)-(12) (SPEC §1) for points (..., 3) over ground
        heights (...): the height above the terrain is <= 0 or below required(p)."""
        above = points[..., 2] - ground
        out: BoolArray = above <= 0
        if self.terrain_clearance > 0:
            out |= above < self.required_clearance(points)
        return out

    def leg(self, start: FloatArray, goal: FloatArray) -> Problem:
        """The same problem between other end points (one leg of a path with fixed points); the
        terrain clearance still ramps from every anchor of the whole route, and from the leg's
        own ends (fixed points too)."""
        start = np.asarray(start, dtype=np.float64)
        goal = np.asarray(goal, dtype=np.float64)
        anchors = self.anchors
        new = [p for p in (start, goal) if not np.any(np.all(anchors == p, axis=1))]
        leg = replace(self, start=start, goal=goal, terrain_exempt=(),
                      start_heading=None, goal_heading=None, start_tolerance=0.0,
                      goal_tolerance=0.0, route_anchors=np.vstack([anchors, *new]))
        leg.__dict__["threats"] = self.threats  # the same threats: share their cell lists
        return leg

    def with_fixed_points(self, points: FloatArray, indices: tuple[int, ...] = ()) -> Problem:
        """The whole path's problem when the path passes through fixed points ``points``
        (m, 3), at path ``indices`` when known: those are exempt from the terrain check (they
        lie on the ground, as the goal does, SPEC §2.1) and, with the start and the goal,
        anchor the terrain clearance's ramp."""
        out = replace(self, terrain_exempt=tuple(int(k) for k in indices),
                      route_anchors=np.vstack([self.start, self.goal,
                                               np.asarray(points, dtype=np.float64).reshape(-1,
                                                                                            3)]))
        if "threats" in self.__dict__:
            out.__dict__["threats"] = self.threats
        return out

    def ground(self, points: FloatArray) -> FloatArray:
        """map(x, y) under each point, (..., 3) -> (...)."""
        return self.terrain.height_clamped(points[..., 0], points[..., 1])

    def outside_map(self, points: FloatArray) -> BoolArray:
        """Not InRange (eq. 14) for each point, (..., 3) -> (...)."""
        b = self.bounds
        x, y = points[..., 0], points[..., 1]
        out: BoolArray = (x < b[0, 0]) | (x > b[0, 1]) | (y < b[1, 0]) | (y > b[1, 1])
        return out


def kernels_enabled() -> bool:
    """Whether the compiled kernels (gcs_planner.kernels) are on: not when the environment says
    ``GCS_PLANNER_KERNELS=numpy`` (decided without importing numba) or ``kernels.ENABLED`` is
    false."""
    if os.environ.get("GCS_PLANNER_KERNELS", "numba").lower() == "numpy":
        return False
    return bool(_kernels_module().ENABLED)


@functools.cache
def _kernels_module() -> Any:
    """gcs_planner.kernels, imported on first use (it imports numba)."""
    from gcs_planner import kernels

    return kernels


def _resolve_points(points: list[list[float]], terrain: Terrain) -> FloatArray:
    """resolve_point for many points at once (n, 3): those given as [x, y] lie on the terrain,
    their heights read in one call."""
    out = np.zeros((len(points), 3))
    on_ground = np.array([len(p) == 2 for p in points], dtype=bool)
    for k, p in enumerate(points):
        out[k, :len(p)] = p
    if on_ground.any():
        out[on_ground, 2] = terrain.height(out[on_ground, 0], out[on_ground, 1])
    return out


def _norm(v: FloatArray) -> FloatArray:
    """Euclidean norm over the last axis."""
    out: FloatArray = np.sqrt(np.einsum("...i,...i->...", v, v))
    return out


def dividing_points(a: FloatArray, b: FloatArray, n_dividing: int) -> FloatArray:
    """Eq. (1): the points j = 1..N_d of each segment a -> b; (..., 3) -> (..., N_d, 3).

    The N_d-th point is b exactly (not a rounded a + (b - a))."""
    a, b = np.broadcast_arrays(a, b)
    j = np.arange(1, n_dividing + 1, dtype=np.float64)[:, None] / n_dividing
    pts = a[..., None, :] + j * (b - a)[..., None, :]
    pts[..., -1, :] = b
    return pts


def turn_violated(u: FloatArray, v: FloatArray, max_turn_rad: float) -> BoolArray:
    """Eq. (9) > theta_max for consecutive 3-D segments ``u`` then ``v`` (..., 3), on their
    horizontal projections: theta > theta_max <=> u.v < cos(theta_max) |u| |v|. A segment with no
    horizontal length violates unless it has no length at all (SPEC §2.3)."""
    dot = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    norms = np.hypot(u[..., 0], u[..., 1]) * np.hypot(v[..., 0], v[..., 1])
    out: BoolArray = dot < math.cos(max_turn_rad) * norms
    degenerate = norms == 0
    if degenerate.any():
        zero_length = ~np.any(u != 0, axis=-1) | ~np.any(v != 0, axis=-1)
        out = np.where(degenerate, ~zero_length, out)
    return out


def slope_violated(seg: FloatArray, lo: float, hi: float) -> BoolArray:
    """Eqs. (10)-(11): r = dz / horizontal length outside [alpha, beta], for segments (..., 3).
    Written as dz < alpha h or dz > beta h, which also makes a vertical segment (h = 0, dz != 0)
    a violation and a zero-length one not (SPEC §2.3)."""
    h = np.hypot(seg[..., 0], seg[..., 1])
    dz = seg[..., 2]
    out: BoolArray = (dz < lo * h) | (dz > hi * h)
    return out


def _flight_altitude(points: FloatArray, ground: FloatArray, n_waypoints: int) -> FloatArray:
    """FA_i of eq. (7) (SPEC §2.5): max(0, z - map) / N_w."""
    return np.maximum(points[..., 2] - ground, 0.0) / n_waypoints


def evaluate_paths(problem: Problem, paths: FloatArray) -> FloatArray:
    """Global functions f1-f4, g1-g4 (eqs. 2-14) of whole paths ``(P, N_w, 3)`` -> ``(P, 8)``:
    compiled (gcs_planner.kernels) where the problem has a packed form, else
    :func:`evaluate_paths_numpy`."""
    packed = problem.packed
    if packed is None:
        return evaluate_paths_numpy(problem, paths)
    from gcs_planner.kernels import global_batch

    out: FloatArray = global_batch(*packed, np.ascontiguousarray(paths, dtype=np.float64))
    return out


def evaluate_paths_numpy(problem: Problem, paths: FloatArray) -> FloatArray:
    """:func:`evaluate_paths` in numpy, the reference of the compiled kernel."""
    paths = np.asarray(paths, dtype=np.float64)
    n_paths, n_w, _ = paths.shape
    nd = problem.n_dividing
    seg = paths[:, 1:] - paths[:, :-1]  # (P, N_w - 1, 3)
    out = np.empty((n_paths, N_CRITERIA))
    direct = np.linalg.norm(paths[:, -1] - paths[:, 0], axis=-1)
    out[:, F1] = np.linalg.norm(seg, axis=-1).sum(axis=1) / direct  # eq. (2)
    pts = dividing_points(paths[:, :-1], paths[:, 1:], nd)  # (P, N_w-1, N_d, 3)
    risk = problem.threats.risk(pts.reshape(1, -1, nd, 3))
    risk = risk.reshape(n_paths, n_w - 1, 2).sum(axis=1)
    out[:, F2] = risk[:, 0]  # eq. (4)
    out[:, F3] = risk[:, 1]  # eq. (5)
    ground = problem.ground(pts)
    below = problem.below_terrain(pts, ground)  # eq. (12), with the clearance of SPEC §1
    below[:, -1, -1] = False  # the goal lies on the ground (SPEC §2.1)
    if problem.terrain_exempt:  # and so may fixed points: point i ends segment i - 1
        below[:, np.asarray(problem.terrain_exempt) - 1, -1] = False
    out[:, G3] = below.sum(axis=(1, 2))
    # waypoints 2..N_w are the segments' last dividing points
    out[:, F4] = _flight_altitude(pts[:, :, -1], ground[:, :, -1], n_w).sum(axis=1)
    out[:, G1] = turn_violated(seg[:, :-1], seg[:, 1:], problem.max_turn_rad).sum(axis=1)
    out[:, G2] = slope_violated(seg, problem.slope_lo, problem.slope_hi).sum(axis=1)
    out[:, G4] = problem.outside_map(paths[:, 1:-1]).sum(axis=1)  # eqs. (13)-(14)
    return out


def evaluate_waypoints(problem: Problem, previous: FloatArray, candidates: FloatArray, *,
                       last: NDArray[np.bool_] | bool, n_waypoints: int) -> FloatArray:
    """Local functions (eqs. 15-23) of groups of candidate waypoints, compiled where the
    problem has a packed form; :func:`evaluate_waypoints_numpy` says what they are."""
    packed = problem.packed
    if packed is None:
        return evaluate_waypoints_numpy(problem, previous, candidates, last=last,
                                        n_waypoints=n_waypoints)
    from gcs_planner.kernels import local_batch

    one = candidates.ndim == 2
    prev = np.ascontiguousarray(previous[None] if one else previous, dtype=np.float64)
    cand = np.ascontiguousarray(candidates[None] if one else candidates, dtype=np.float64)
    ends = np.zeros(cand.shape[0], dtype=np.bool_)
    ends[np.flatnonzero(last)] = True
    prev = np.ascontiguousarray(np.broadcast_to(prev, cand.shape))
    out: FloatArray = local_batch(*packed, prev, cand, ends, n_waypoints)
    return out[0] if one else out


def evaluate_waypoints_numpy(problem: Problem, previous: FloatArray, candidates: FloatArray, *,
                             last: NDArray[np.bool_] | bool, n_waypoints: int) -> FloatArray:
    """Local functions (eqs. 15-23) for groups of candidate waypoints: ``candidates`` (g, n, 3)
    (or (n, 3), one group), ``candidates[g, k]`` following ``previous[g, k]`` -> (g, n, 8).

    Each group is one waypoint index of a batch of paths. The successor of every candidate is
    taken to be the goal (rule 2 of §III.A). Where ``last[g]``, the candidates are waypoint
    N_w - 1 and the last segment's terms (to the goal, which is exempt from the terrain check)
    are laid on them too (end of §III.A), so that the local values of a path's waypoints add up
    to the global f2, f3, f4, g2, g3 and g4."""
    if candidates.ndim == 2:
        one: FloatArray = evaluate_waypoints_numpy(
            problem, previous[None], candidates[None], last=np.atleast_1d(last),
            n_waypoints=n_waypoints)[0]
        return one
    goal = problem.goal
    nd = problem.n_dividing
    n_g, n, _ = candidates.shape
    ends = np.flatnonzero(last)
    # one batch of segments: into each candidate, then (for the last waypoint) on to the goal
    seg_a = np.concatenate([previous, candidates[ends]])
    seg_b = np.concatenate([candidates, np.broadcast_to(goal, (len(ends), n, 3))])
    pts = dividing_points(seg_a, seg_b, nd)  # (g + l, n, N_d, 3)
    risk = problem.threats.risk(pts)
    ground = problem.ground(pts)
    below = problem.below_terrain(pts, ground)  # eq. (22), with the clearance of SPEC §1
    below[n_g:, :, -1] = False  # the goal is exempt
    seg = seg_b - seg_a
    slope = slope_violated(seg, problem.slope_lo, problem.slope_hi)  # eq. (21)
    fa = _flight_altitude(seg_b, ground[..., -1], n_waypoints)  # eq. (18)
    # columns F2, F3, F4, G1 (filled below), G2, G3 of each segment
    terms = np.stack([risk[..., 0], risk[..., 1], fa, slope, slope, below.sum(axis=-1)], axis=-1)
    summed = terms[:n_g]
    if ends.size:
        summed[ends] += terms[n_g:]
    out = np.empty((n_g, n, N_CRITERIA))
    out[..., F2:G4] = summed
    seg_in, seg_out = seg[:n_g], goal - candidates
    to_goal = _norm(goal - previous)
    length = _norm(seg_in) + _norm(seg_out)
    out[..., F1] = length / np.where(to_goal > 0, to_goal, 1.0)  # eq. (15)
    out[..., G1] = turn_violated(seg_in, seg_out, problem.max_turn_rad)  # eqs. (19)-(20)
    out[..., G4] = problem.outside_map(candidates)  # eq. (23)
    if problem.start_heading is not None:  # the first waypoints follow the start itself
        first = np.all(previous == problem.start, axis=-1)
        out[..., G1] += first & turn_violated(problem.start_heading, seg_in,
                                              problem.start_tolerance)
    if problem.goal_heading is not None and ends.size:
        out[ends, :, G1] += turn_violated(seg_out[ends], problem.goal_heading,
                                          problem.goal_tolerance)
    return out


def _level_mask(columns: tuple[int, ...]) -> np.uint64:
    """The 8 criteria of a row of booleans read as one 64-bit word (byte k = column k): the
    word that keeps the bytes of ``columns``."""
    mask: np.uint64 = np.isin(np.arange(N_CRITERIA), columns).view(np.uint64)[0]
    return mask


#: the priority levels of §III.B over the 8 criteria: g1-g4, (f1, f2), (f3, f4)
_CONSTRAINT_MASK = _level_mask((G1, G2, G3, G4))
_PRIMARY_MASK = _level_mask((F1, F2))
_SECONDARY_MASK = _level_mask((F3, F4))


def _words(mask: BoolArray) -> NDArray[np.uint64]:
    """Each row of 8 booleans as one 64-bit word, (..., 8) -> (...)."""
    words: NDArray[np.uint64] = np.ascontiguousarray(mask).view(np.uint64)[..., 0]
    return words


def waypoint_dominates(a: FloatArray, b: FloatArray) -> BoolArray:
    """The priority-level dominance of §III.B (SPEC §2.10), row by row: (..., 8), (..., 8) ->
    (...). a dominates b when both are feasible and a Pareto-dominates b on (f1, f2), or neither
    does and a Pareto-dominates b on (f3, f4); when a is feasible and b is not; or when both are
    infeasible and a Pareto-dominates b on (g1, g2, g3, g4)."""
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    better, worse = _words(a < b), _words(a > b)
    a_ok = (_words(a > 0) & _CONSTRAINT_MASK) == 0
    b_ok = (_words(b > 0) & _CONSTRAINT_MASK) == 0

    def pareto(first: NDArray[np.uint64], second: NDArray[np.uint64],
               level: np.uint64) -> BoolArray:
        out: BoolArray = ((second & level) == 0) & ((first & level) != 0)
        return out

    primary_ab = pareto(better, worse, _PRIMARY_MASK)
    primary_ba = pareto(worse, better, _PRIMARY_MASK)
    secondary_ab = pareto(better, worse, _SECONDARY_MASK)
    constraint_ab = pareto(better, worse, _CONSTRAINT_MASK)
    result: BoolArray = (
        (a_ok & b_ok & (primary_ab | (~primary_ba & secondary_ab)))
        | (a_ok & ~b_ok)
        | (~a_ok & ~b_ok & constraint_ab)
    )
    return result


def select_final(metrics: FloatArray, prefs: Preferences | None = None) -> int:
    """Index of the path SPEC §2.11 selects among ``metrics`` (n, 8); ties go to the lowest
    index, so a best-so-far path placed first is kept against an equal newcomer.

    With ``prefs``, paths that meet every constraint and preference (a success, SPEC §2.12)
    come first, the least f1 among them. Otherwise, and without ``prefs`` (the paper's own
    per-generation selection behind G_c, G_s, G_t), §II.C's rule: among feasible paths those
    with f2 = 0 by least f1, else those with f2 / min f2 < V by least f1; with no feasible path,
    fewest violations, then least f2, then least f1. Compiled (kernels.select_index) unless
    the kernels are off; :func:`select_final_numpy` is the reference."""
    if not kernels_enabled():
        return select_final_numpy(metrics, prefs)
    kernels = _kernels_module()
    rows = metrics if (metrics.dtype == np.float64 and metrics.flags.c_contiguous
                       and metrics.flags.writeable) else np.require(
        metrics, dtype=np.float64, requirements=["C", "W"])
    limits = _NO_PREFERENCES if prefs is None else prefs.as_array
    return int(kernels.select_index(rows, limits, prefs is not None, SELECTION_V))


def select_final_numpy(metrics: FloatArray, prefs: Preferences | None = None) -> int:
    """:func:`select_final` in numpy."""
    if prefs is not None:
        _, _, success = meets(metrics, prefs)
        winners = np.flatnonzero(success)
        if winners.size:
            return int(winners[np.argmin(metrics[winners, F1])])
    violations = metrics[:, G1:].sum(axis=1)
    feasible = np.flatnonzero(violations == 0)
    if feasible.size:
        f2 = metrics[feasible, F2]
        safe = feasible[f2 == 0]
        pool = safe if safe.size else feasible[f2 / f2.min() < SELECTION_V]
        return int(pool[np.argmin(metrics[pool, F1])])
    order = np.lexsort((metrics[:, F1], metrics[:, F2], violations))
    return int(order[0])


_NO_PREFERENCES = np.zeros(4)


@dataclass(frozen=True)
class Preferences:
    """Table III thresholds (SPEC §2.12)."""

    path_length_ratio: float = 1.5
    kill: float = 0.0
    radar: float = 30.0
    altitude: float = 0.5

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Preferences:
        p = scenario.preferences
        return cls(p.path_length_ratio, p.kill, p.radar, p.altitude)

    @cached_property
    def as_array(self) -> FloatArray:
        """(PLR, PKill, RRD, FA) thresholds, as the compiled selection reads them."""
        return np.array([self.path_length_ratio, self.kill, self.radar, self.altitude])


def meets(metrics: FloatArray, prefs: Preferences) -> tuple[BoolArray, BoolArray, BoolArray]:
    """(constraints, primary, all) of SPEC §2.12 for metrics (..., 8): constraints all zero;
    also PLR and PKill; also RRD and FA. ``all`` is a successful run."""
    if metrics.ndim == 1:  # one path: plain floats are faster than array operations
        c, p, a = meets_one(metrics, prefs)
        return np.array(c), np.array(p), np.array(a)
    constraints: BoolArray = ~np.any(metrics[..., G1:] > 0, axis=-1)
    primary: BoolArray = (
        constraints
        & (metrics[..., F1] < prefs.path_length_ratio)
        & (metrics[..., F2] <= prefs.kill)
    )
    success: BoolArray = (
        primary & (metrics[..., F3] < prefs.radar) & (metrics[..., F4] < prefs.altitude)
    )
    return constraints, primary, success


def meets_one(row: FloatArray, prefs: Preferences) -> tuple[bool, bool, bool]:
    """:func:`meets` of one path's metrics (8,), as plain booleans (the run loop asks after
    every step)."""
    f1, f2, f3, f4, *g = row.tolist()
    c = not any(v > 0 for v in g)
    p = c and f1 < prefs.path_length_ratio and f2 <= prefs.kill
    a = p and f3 < prefs.radar and f4 < prefs.altitude
    return c, p, a


def metrics_dict(row: FloatArray) -> dict[str, float]:
    """One evaluation row as the result's ``metrics`` mapping (violation counts as ints)."""
    out: dict[str, float] = {}
    for k, name in enumerate(COLUMNS):
        out[name] = int(row[k]) if k >= G1 else float(row[k])
    return out
