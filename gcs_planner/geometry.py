"""Distances from path segments to threat zones: the one implementation every check uses.

A zone is a ball or a cylinder around a centre (SPEC §1). For a ball the distance is 3-D (eqs. 3
and 6); a cylinder stands from the ground to the top of the mission space, so its distance is
the horizontal one. Both are written as one formula with a vertical ``weight`` per zone: 1 for
balls, 0 for cylinders, which scales the vertical components before the Euclidean norm.

The distance from a segment a -> b to a centre c is exact: the segment's point a + t (b - a)
nearest to c (t clipped to [0, 1]); a point is the segment with a = b.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def vertical_weight(shape: str) -> float:
    """The ``weight`` of a zone of ``shape`` ("ball" or "cylinder")."""
    return 0.0 if shape == "cylinder" else 1.0


def segment_zone_closest(a: ArrayLike, b: ArrayLike, centre: ArrayLike,
                         weight: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Distance from each segment a -> b (..., 3) to each zone centre (K, 3), and the parameter t
    in [0, 1] of the segment's point nearest to it -> (..., K), (..., K).

    ``weight`` (K,) is 1 for a ball (3-D distance), 0 for a cylinder (horizontal distance)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.asarray(centre, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(weight, dtype=np.float64).reshape(-1)
    scale = np.stack([np.ones_like(w), np.ones_like(w), w], axis=-1)  # (K, 3)
    d = (b - a)[..., None, :] * scale  # (..., K, 3)
    ap = (c - a[..., None, :]) * scale
    dd = np.einsum("...i,...i->...", d, d)
    t = np.einsum("...i,...i->...", ap, d) / np.where(dd > 0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    gap = ap - t[..., None] * d
    distance: FloatArray = np.sqrt(np.einsum("...i,...i->...", gap, gap))
    return distance, t


def segment_zone_distance(a: ArrayLike, b: ArrayLike, centre: ArrayLike,
                          weight: ArrayLike) -> FloatArray:
    """Exact distance from each segment a -> b (..., 3) to each zone centre (K, 3) -> (..., K):
    3-D where ``weight`` is 1 (balls), horizontal where it is 0 (cylinders)."""
    return segment_zone_closest(a, b, centre, weight)[0]


def point_zone_distance(points: ArrayLike, centre: ArrayLike, weight: ArrayLike) -> FloatArray:
    """Distance from each point (..., 3) to each zone centre (K, 3) -> (..., K)."""
    p = np.asarray(points, dtype=np.float64)
    return segment_zone_closest(p, p, centre, weight)[0]


def segments_clear_of_zones(a: ArrayLike, b: ArrayLike, centre: ArrayLike, weight: ArrayLike,
                            reach: ArrayLike) -> BoolArray:
    """Whether each segment a -> b (n, 3) stays farther than ``reach`` (K,) (a zone's radius plus
    any margin) from every zone centre (K, 3) -> (n,). Only the zones that reach the horizontal
    box around all the segments are measured."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centre, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(weight, dtype=np.float64).reshape(-1)
    r = np.broadcast_to(np.asarray(reach, dtype=np.float64), w.shape)
    if len(a) == 0 or len(c) == 0:
        return np.ones(len(a), dtype=bool)
    lo = np.minimum(a[:, :2].min(axis=0), b[:, :2].min(axis=0))
    hi = np.maximum(a[:, :2].max(axis=0), b[:, :2].max(axis=0))
    near = np.flatnonzero(np.all((c[:, :2] >= lo - r[:, None]) & (c[:, :2] <= hi + r[:, None]),
                                 axis=1))
    if near.size == 0:
        return np.ones(len(a), dtype=bool)
    # the formula of segment_zone_closest written out per component and squared: this check
    # runs on every chord separate-jade-plus tries, where the (n, K, 3) temporaries cost 3x
    cn, wn = c[near], w[near][None, :]
    d = b - a
    apx = cn[None, :, 0] - a[:, None, 0]
    apy = cn[None, :, 1] - a[:, None, 1]
    apz = (cn[None, :, 2] - a[:, None, 2]) * wn
    dz = d[:, None, 2] * wn
    dd = (d[:, 0] ** 2 + d[:, 1] ** 2)[:, None] + dz * dz
    t = np.clip((apx * d[:, None, 0] + apy * d[:, None, 1] + apz * dz)
                / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    gx, gy, gz = apx - t * d[:, None, 0], apy - t * d[:, None, 1], apz - t * dz
    out: BoolArray = np.all(gx * gx + gy * gy + gz * gz > (r[near] ** 2)[None, :], axis=1)
    return out
