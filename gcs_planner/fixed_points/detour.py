"""The shortest free path between two fixed points, and where to cut it into pieces each
monotone along its own chord (the paper's eta_2 < 90 deg at every IF, with a margin)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs_planner.fixed_points.space import BoolArray, FloatArray, FreeSpace, IntArray

#: Clearances tried, in turn, for the shortest path (scenario units): an IF keeps at least the
#: one that worked from every blocked column.
CLEARANCES = (0.3, 0.15, 0.08, 0.0)
#: The headings of each piece of the shortest path stay within this angle of the piece's chord,
#: which leaves the planned path room around it (the restriction itself allows < 90 deg).
MAX_HEADING_DEG = 75.0
#: A leg cut at IFs searches the bounding box of its piece of the shortest path widened by this
#: fraction of the piece's length, and at least by REGION_MIN of the map's size.
REGION_MARGIN = 0.5
REGION_MIN = 0.1
#: Candidate IFs along the shortest path, and the shortest piece it may be cut into (a fraction
#: of its length).
CUT_CANDIDATES = 200
MIN_PIECE = 0.05
#: At most this many IFs are inserted on one leg.
MAX_IFS_PER_LEG = 6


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


def _pull_taut(space: FreeSpace, free: BoolArray, raw: FloatArray, *,
               chunk: int = 32) -> FloatArray:
    """Greedy line-of-sight shortcuts along the raster path ``raw`` (n, 2): from each kept
    vertex, on to the farthest later vertex whose segment crosses only free nodes (sampled at
    the same parameters for all of them). The later vertices are looked at ``chunk`` at a time
    from the far end: the first chunk with one in sight holds the farthest."""
    step = min(space.dx, space.dy) / 2
    kept = [0]
    n = len(raw)
    while kept[-1] < n - 1:
        k = kept[-1]
        later = raw[k + 1:]
        span = np.hypot(*(later - raw[k]).T)
        samples = math.ceil(float(span.max()) / step) + 1
        t = np.linspace(0.0, 1.0, samples)
        farthest = 0  # the next raster node is always in sight
        for stop in range(len(later), 1, -chunk):
            start = max(stop - chunk, 1)
            pts = raw[k] + t[None, :, None] * (later[start:stop] - raw[k])[:, None, :]
            i, j, _ = space.nodes(pts)
            seen = np.flatnonzero(free[j, i].all(axis=1))
            if seen.size:
                farthest = start + int(seen.max())
                break
        kept.append(k + 1 + farthest)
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

