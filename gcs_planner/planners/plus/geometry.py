"""Chord checks, the turn-aware shortcut that turns a lattice path into waypoints (choosing N_w),
and the smoothing pass of separate-jade-plus."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Problem, turn_violated
from gcs_planner.geometry import segments_clear_of_zones
from gcs_planner.verification import Resolution, terrain_resolution

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Clearances:
    """What a chord must keep: ``zone`` from every kill zone's surface (exact distance: the
    scenario's zone clearance plus a margin), ``terrain`` above the terrain clearance the
    scenario requires (SPEC §1) at samples every ``step``, plus the terrain's ``bend`` between
    samples and the ``ramp`` by which the requirement can rise between them; ``slope`` the
    share of the slope limits a chord may use, ``turn_rad`` the turn a waypoint may make."""

    zone: float
    terrain: float
    step: float
    bend: float  # how far the terrain may rise between samples (from its curvature)
    ramp: float  # how far required(p) may rise between samples (s step / 2; 0 without)
    #: near an end on the ground, where the path climbs out of the ramp of required(p), samples
    #: every ``fine_step`` (whose bend is ``fine_bend``) within ``takeoff`` of the end
    fine_step: float
    fine_bend: float
    takeoff: float
    slope_lo: float
    slope_hi: float
    turn_rad: float
    #: the terrain's roughness bound: over a grid (a DEM) the bend at a sample comes from the
    #: slope of the cells around it, not from the map's steepest (which on a real DEM exceeds
    #: the slope limit, so that no chord could leave an end on the ground)
    resolution: Resolution | None = field(default=None, compare=False, repr=False)

    def bend_at(self, points: FloatArray, direction: FloatArray, fine: BoolArray) -> FloatArray:
        """How far the terrain may rise between the samples ``points`` (n, 3) of chords running
        along ``direction`` (n, 2, unit horizontal) and their neighbours, ``fine`` (n,) for the
        samples every ``fine_step`` near an end on the ground (else every ``step``, at most)."""
        res = self.resolution
        constant = np.where(fine, self.fine_bend, self.bend)
        if res is None or res.cells is None:
            return constant
        # grid: the slope bound of the pieces either side of each sample, along the chord
        step = np.where(fine, self.fine_step, self.step)
        back, ahead = points.copy(), points.copy()
        back[:, :2] -= direction * step[:, None]
        ahead[:, :2] += direction * step[:, None]
        slope = np.maximum(res.slope_between(back, points), res.slope_between(points, ahead))
        out: FloatArray = np.minimum(constant, slope * step / 2.0)
        return out

    @classmethod
    def of(cls, problem: Problem, *, zone: float, terrain: float, step: float = 0.05,
           slope_share: float = 0.95, turn_share: float = 0.97) -> Clearances:
        """``zone`` and ``terrain`` are margins beyond the scenario's clearances."""
        res = terrain_resolution(problem.terrain)

        def bend(step: float) -> float:
            if res.roughness == "curvature":
                return res.bound * step * step / 8.0
            return res.bound * step / 2.0  # grid: bound by the slope

        ramp = problem.ramp_slope * step / 2.0 if problem.terrain_clearance > 0 else 0.0
        fine = step / 5.0
        return cls(problem.zone_margin + zone, terrain, step, bend(step), ramp, fine,
                   bend(fine), 0.3, problem.slope_lo * slope_share,
                   problem.slope_hi * slope_share, problem.max_turn_rad * turn_share,
                   resolution=res if res.cells is not None else None)


def chords_clear(problem: Problem, a: FloatArray, b: FloatArray, keep: Clearances, *,
                 terrain: bool = True) -> BoolArray:
    """Whether each chord a -> b (n, 3) keeps the clearances: slope, map, zones and (unless
    ``terrain`` is false) terrain, away from an end that lies on the ground, where the terrain
    only has to stay below."""
    n = len(a)
    if n == 0:
        return np.zeros(0, dtype=bool)
    seg = b - a
    h = np.hypot(seg[:, 0], seg[:, 1])
    ok = (seg[:, 2] >= keep.slope_lo * h) & (seg[:, 2] <= keep.slope_hi * h)
    bounds = problem.bounds
    ok &= np.all((b[:, :2] >= bounds[:2, 0]) & (b[:, :2] <= bounds[:2, 1]), axis=1)
    m = problem.n_missiles
    if m and ok.any():
        idx = np.flatnonzero(ok)
        ok[idx[~zones_clear(problem, a[idx], b[idx], keep.zone)]] = False
    if terrain and ok.any():
        idx = np.flatnonzero(ok)
        ok[idx[~_terrain_clear(problem, a[idx], b[idx], h[idx], keep)]] = False
    return ok


def zones_clear(problem: Problem, a: FloatArray, b: FloatArray, margin: float) -> BoolArray:
    """Whether each chord a -> b (n, 3) keeps ``margin`` from every kill zone, by the exact
    point-to-segment distance (3-D for balls, horizontal for cylinders)."""
    m = problem.n_missiles
    return segments_clear_of_zones(a, b, problem.threat_centre[:m],
                                   problem.threat_vertical_weight[:m],
                                   problem.threat_radius[:m] + margin)


def _terrain_clear(problem: Problem, a: FloatArray, b: FloatArray, h: FloatArray,
                   keep: Clearances) -> BoolArray:
    if problem.terrain_clearance > 0:
        return _clearance_kept(problem, a, b, h, keep)
    pieces = np.maximum(np.ceil(h / keep.step), 1).astype(np.int64)
    top = int(pieces.max())
    t = np.arange(1, top) / np.maximum(pieces[:, None], 1)  # (n, top - 1), t < 1 where used
    used = np.arange(1, top)[None, :] < pieces[:, None]
    pts = a[:, None, :] + np.minimum(t, 1.0)[..., None] * (b - a)[:, None, :]
    clearance = pts[..., 2] - problem.ground(pts)
    ends = np.stack([a, b], axis=1)
    end_clear = ends[..., 2] - problem.ground(ends)  # (n, 2)
    on_ground = end_clear <= 1e-9
    # within `takeoff` of an end on the ground the path is taking off or landing: there it
    # only has to be above the terrain (the dense check has the last word)
    s = t * h[:, None]
    near = (on_ground[:, :1] & (s < keep.takeoff)) | (on_ground[:, 1:]
                                                       & ((h[:, None] - s) < keep.takeoff))
    if keep.resolution is None:
        bend: FloatArray | float = keep.bend
    else:
        direction = _directions(a, b, h)
        bend = keep.bend_at(pts.reshape(-1, 3), np.repeat(direction, pts.shape[1], axis=0),
                            np.zeros(pts.shape[0] * pts.shape[1], dtype=bool)).reshape(t.shape)
    need = np.where(near, 0.0, keep.terrain + bend)
    inner = np.all(~used | (clearance > need), axis=1)
    ends_ok = np.all(on_ground | (end_clear > keep.terrain), axis=1)
    out: BoolArray = inner & ends_ok
    return out


def _clearance_kept(problem: Problem, a: FloatArray, b: FloatArray, h: FloatArray,
                    keep: Clearances) -> BoolArray:
    """The terrain check of chords a -> b (n, 3) of horizontal lengths ``h`` against the
    scenario's terrain clearance (SPEC §1): above required(p) plus the margin ``keep.terrain``,
    and near an end on the ground, where the path climbs out of (or into) the ramp of
    required(p), above required(p) alone, sampled finer (``keep.fine_step``). Only the samples
    in use are evaluated, as one flat batch."""
    n = len(h)
    ends = np.stack([a, b], axis=1)
    end_clear = ends[..., 2] - problem.ground(ends)  # (n, 2)
    on_ground = end_clear <= 1e-9
    # regular samples every keep.step, but not within `takeoff` of an end on the ground
    pieces = np.maximum(np.ceil(h / keep.step), 1).astype(np.int64)
    k = np.arange(1, int(pieces.max()))[None, :]
    dist = k * (h / pieces)[:, None]  # (n, K) from a
    use = (k < pieces[:, None]) & ~((on_ground[:, :1] & (dist < keep.takeoff))
                                     | (on_ground[:, 1:] & ((h[:, None] - dist) < keep.takeoff)))
    chord, piece = np.nonzero(use)
    along = [dist[chord, piece]]
    fine = [np.zeros(len(chord), dtype=bool)]
    owners = [chord]
    # fine samples within `takeoff` of each end on the ground
    steps = np.arange(1, math.ceil(keep.takeoff / keep.fine_step) + 1) * keep.fine_step
    for side in (0, 1):
        grounded = np.flatnonzero(on_ground[:, side])
        if grounded.size == 0:
            continue
        ok = steps[None, :] < h[grounded, None]
        c, j = np.nonzero(ok)
        owner = grounded[c]
        x: FloatArray = steps[j].astype(np.float64)
        along.append(x if side == 0 else h[owner] - x)
        fine.append(np.ones(len(owner), dtype=bool))
        owners.append(owner)
    owner = np.concatenate(owners)
    x = np.concatenate(along)
    is_fine = np.concatenate(fine)
    t = x / np.where(h[owner] > 0, h[owner], 1.0)
    pts = a[owner] + t[:, None] * (b - a)[owner]
    clearance = pts[:, 2] - problem.ground(pts)
    required = problem.required_clearance(pts)
    # between samples required(p) rises above their interpolation only where it bends down:
    # where its ramp meets the full clearance (near one anchor alone it is convex)
    big_t = problem.terrain_clearance
    kink = (required > big_t - 2.0 * keep.ramp) & (required < big_t)
    if keep.resolution is None:
        bend: FloatArray = np.where(is_fine, keep.fine_bend, keep.bend)
    else:
        bend = keep.bend_at(pts, _directions(a, b, h)[owner], is_fine)
    need = required + bend + np.where(
        is_fine, np.where(kink, keep.ramp * keep.fine_step / keep.step, 0.0),
        np.where(kink, keep.ramp, 0.0) + keep.terrain)
    failed = np.bincount(owner[clearance <= need], minlength=n) > 0
    end_need = problem.required_clearance(ends) + keep.terrain
    ends_ok = np.all(on_ground | (end_clear > end_need), axis=1)
    out: BoolArray = ~failed & ends_ok
    return out


def _directions(a: FloatArray, b: FloatArray, h: FloatArray) -> FloatArray:
    """The unit horizontal direction of each chord a -> b (n, 3) of horizontal length h."""
    out: FloatArray = (b[:, :2] - a[:, :2]) / np.where(h > 0, h, 1.0)[:, None]
    return out


def shortcut(problem: Problem, points: FloatArray, keep: Clearances, *,
             heading_in: FloatArray | None = None, look: int = 5, exit_share: float = 0.7,
             reach: float = 3.0, thin: int = 2) -> FloatArray:
    """Waypoints along a path ``points`` (n, 3), start and goal its ends: from each waypoint the
    farthest later point the chord reaches clear, among those the turn limit allows there; the
    farthest clear one when none does; the next point when none is clear. The result has the
    fewest waypoints this greedy finds: many where the path bends around obstacles, few where it
    runs straight. A candidate is preferred when the chord to it also leaves room for the next
    turn: it is within ``exit_share`` of the turn limit of the way the path goes on from it
    (towards the point ``look`` further). A chord is at most ``reach`` long horizontally (a
    long chord rarely clears a crowded map). Every ``thin``-th point is a candidate (and the
    goal)."""
    keep_idx = np.unique(np.append(np.arange(0, len(points), thin), len(points) - 1))
    if problem.terrain_clearance > 0:
        # near an anchor the path climbs out of (or into) the ramp of required(p): a chord from
        # it is clear only to a point near it, so every lattice point there is a candidate
        anchors = problem.anchors
        d = np.hypot(points[:, None, 0] - anchors[:, 0], points[:, None, 1] - anchors[:, 1])
        close = np.flatnonzero(d.min(axis=1) <= 2.0 * keep.takeoff)
        keep_idx = np.unique(np.concatenate([keep_idx, close]))
    pts = points[keep_idx]
    n = len(pts)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[:, :2], axis=0).T))])
    # the chords i -> j (i < j) within reach, plus i -> i + 1 always
    last = np.maximum(np.searchsorted(along, along + reach, side="right"), np.arange(n) + 2)
    last = np.minimum(last, n)
    onward = pts[np.minimum(np.arange(n) + max(1, look // thin), n - 1)] - pts
    out = [0]
    i = 0
    previous_dir = heading_in
    while i < n - 1:
        js = np.arange(i + 1, int(last[i]))
        a = np.broadcast_to(pts[i], (len(js), 3))
        c = chords_clear(problem, a, pts[js], keep)
        ch = pts[js] - pts[i]
        e = ~turn_violated(ch, onward[js], keep.turn_rad * exit_share) | (js == n - 1)
        tiers = [c & e, c]
        if previous_dir is not None:
            t = ~turn_violated(np.broadcast_to(previous_dir, ch.shape), ch, keep.turn_rad)
            tiers = [c & t & e, c & t, c]
        choice = -1
        for tier in tiers:
            hit = np.flatnonzero(tier)
            if hit.size:
                choice = int(js[hit[-1]])
                break
        if choice < 0:  # nothing clear: follow the lattice path itself to the next candidate
            choice = i + 1
            out.extend(range(int(keep_idx[i]) + 1, int(keep_idx[choice])))
        previous_dir = points[keep_idx[choice]] - points[out[-1]]
        out.append(int(keep_idx[choice]))
        i = choice
    way: FloatArray = points[np.array(out)]
    return way


def path_length(paths: FloatArray) -> FloatArray:
    out: FloatArray = np.linalg.norm(np.diff(paths, axis=-2), axis=-1).sum(axis=-1)
    return out


def subdivide(path: FloatArray, n_points: int) -> FloatArray:
    """``path`` with points added on its longest segments until it has ``n_points``."""
    pts = [p for p in path]
    while len(pts) < n_points:
        arr = np.array(pts)
        k = int(np.argmax(np.linalg.norm(np.diff(arr, axis=0), axis=1)))
        pts.insert(k + 1, (arr[k] + arr[k + 1]) / 2)
    return np.array(pts)


def smooth(problem: Problem, path: FloatArray, keep: Clearances, *, rounds: int = 12,
           fixed: tuple[int, ...] = (), tolerance: float = 1e-4) -> FloatArray:
    """Shorten ``path`` (N, 3) without breaking a constraint: each round moves every third
    intermediate waypoint (so that the moves are independent) towards the midpoint of its
    neighbours, by the largest of a few fractions of the way that keeps both its chords clear
    and the turns at it and at its neighbours within the limit and shortens the path. Stops when
    a round gains less than ``tolerance`` of the length."""
    p = path.copy()
    n = len(p)
    if n < 3:
        return p
    fractions = np.array([1.0, 0.5, 0.25])
    n_f = len(fractions)
    for _ in range(rounds):
        gained = 0.0
        for colour in range(3):
            k = np.arange(1 + colour, n - 1, 3)
            k = k[~np.isin(k, fixed)]
            if k.size == 0:
                continue
            target = (p[k - 1] + p[k + 1]) / 2
            kk = np.tile(k, n_f)
            f = np.repeat(fractions, len(k))[:, None]
            cand = p[kk] + f * (np.tile(target, (n_f, 1)) - p[kk])
            gain = (np.linalg.norm(p[kk] - p[kk - 1], axis=1)
                    + np.linalg.norm(p[kk + 1] - p[kk], axis=1)
                    - np.linalg.norm(cand - p[kk - 1], axis=1)
                    - np.linalg.norm(p[kk + 1] - cand, axis=1))
            ok = gain > 1e-12
            ok &= _turns_ok(problem, p, kk, cand, keep)
            idx = np.flatnonzero(ok)
            if idx.size:
                both = chords_clear(problem, np.concatenate([p[kk[idx] - 1], cand[idx]]),
                                    np.concatenate([cand[idx], p[kk[idx] + 1]]), keep)
                ok[idx] = both[:idx.size] & both[idx.size:]
            ok = ok.reshape(n_f, len(k))
            pick = np.argmax(ok, axis=0)  # the largest fraction that fits
            move = ok[pick, np.arange(len(k))]
            if move.any():
                rows = pick[move] * len(k) + np.flatnonzero(move)
                p[k[move]] = cand[rows]
                gained += float(gain.reshape(n_f, len(k))[pick[move], np.flatnonzero(move)].sum())
        if gained < tolerance * float(path_length(p)):
            break
    return p


def _turns_ok(problem: Problem, p: FloatArray, k: IntArray, cand: FloatArray,
              keep: Clearances) -> BoolArray:
    """Turns at waypoint k (moved to ``cand``) and at its neighbours k - 1, k + 1 within the
    limit (the path's ends make no turn)."""
    n = len(p)
    prev, nxt = p[k - 1], p[k + 1]
    ok = ~turn_violated(cand - prev, nxt - cand, keep.turn_rad)
    has_before = k - 2 >= 0
    kb = np.maximum(k - 2, 0)
    ok &= ~has_before | ~turn_violated(prev - p[kb], cand - prev, keep.turn_rad)
    has_after = k + 2 <= n - 1
    ka = np.minimum(k + 2, n - 1)
    ok &= ~has_after | ~turn_violated(nxt - cand, p[ka] - nxt, keep.turn_rad)
    return ok


def repair_turns(problem: Problem, path: FloatArray, keep: Clearances, *,
                 protected: tuple[int, ...] = (), rounds: int = 12,
                 cuts: tuple[float, ...] = (0.5, 0.35, 0.2, 0.1)) -> tuple[FloatArray, IntArray]:
    """Split the sharpest turns of ``path`` (N, 3) that break the limit: the corner point is
    replaced by two points at the same distance back and ahead along its segments, a share
    ``cut`` of the shorter one (each new turn is about half the old one), the largest cut whose
    chords stay clear and whose corners turn less than the old one; again until every turn
    keeps the limit or the sharpest cannot be split. Points in
    ``protected`` (user vias) are never cut. Returns the path and, for each of its points, the
    index of the original point it comes from (-1 for new points)."""
    p = path.copy()
    origin = np.arange(len(p))
    for _ in range(rounds):
        seg = np.diff(p, axis=0)
        bad = turn_violated(seg[:-1], seg[1:], problem.max_turn_rad)
        cand = [k + 1 for k in np.flatnonzero(bad) if int(origin[k + 1]) not in protected]
        if not cand:
            break
        # the sharpest first
        u, v = seg[:-1], seg[1:]
        cos = (u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]) / np.maximum(
            np.hypot(u[:, 0], u[:, 1]) * np.hypot(v[:, 0], v[:, 1]), 1e-300)
        k = min(cand, key=lambda j: float(cos[j - 1]))
        done = False
        back, ahead = p[k - 1] - p[k], p[k + 1] - p[k]
        lb, la = float(np.linalg.norm(back)), float(np.linalg.norm(ahead))
        for cut in cuts:
            # the same distance back and ahead, so that the two new turns are equal
            d = cut * min(lb, la)
            v1 = p[k] + d / lb * back
            v2 = p[k] + d / la * ahead
            trial = np.vstack([p[:k], v1, v2, p[k + 1:]])
            a = np.vstack([p[k - 1], v1, v2])
            b = np.vstack([v1, v2, p[k + 1]])
            if not chords_clear(problem, a, b, keep).all():
                continue
            # accepted when the two new corners each turn less than the old one (another round
            # splits them again if need be); the neighbours' turns do not change, the new
            # points lying on their segments
            if _turn_angles(trial[k - 1:k + 3]).max() >= _turn_angles(p[k - 1:k + 2])[0] - 1e-9:
                continue
            p = trial
            origin = np.concatenate([origin[:k], [-1, -1], origin[k + 1:]])
            done = True
            break
        if not done:  # the sharpest turn cannot be split: leave the rest as it is
            break
    return p, origin


def _turn_angles(points: FloatArray) -> FloatArray:
    """Horizontal turning angle (radians) at each inner point of ``points`` (n, 3)."""
    seg = np.diff(points, axis=0)[:, :2]
    u, v = seg[:-1], seg[1:]
    cos = (u * v).sum(axis=1) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1),
                                           1e-300)
    out: FloatArray = np.arccos(np.clip(cos, -1.0, 1.0))
    return out
