"""A brute-force check of a planned path's clearances, written apart from
``gcs_planner.verification`` (no closed-form bounds, no shared code beyond the scenario's own
numbers): every segment sampled every ``step`` horizontally (and vertically), and at each sample
the distance to every kill zone's centre and the height above the terrain computed directly.

SPEC §1: a flyable path keeps ``limits.clearance.zones`` from every kill zone's surface (balls:
3-D distance, cylinders: horizontal) and, above the terrain, required(p) = min(terrain,
s d(p)), s = 0.5 min(beta, -alpha), d(p) the horizontal distance to the nearest of the start,
the goal and the fixed points."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_planner.scenario import Scenario
from gcs_planner.terrain import terrain_from_spec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Sampled:
    zone_clearance: float  # least distance to a kill zone's surface over every sample
    terrain_margin: float  # least height above the terrain minus required(p)
    samples: int


def sample_path(scenario: Scenario, path: FloatArray, fixed_points: FloatArray, *,
                step: float = 1e-3) -> Sampled:
    """The least clearances of ``path`` (N, 3) over samples ``step`` apart along every segment
    (at most ``step`` horizontally and vertically, both ends included); the terrain margin
    leaves out the path's own points that lie on the ground at the start, the goal or a fixed
    point (they touch the terrain on purpose)."""
    terrain = terrain_from_spec(scenario.terrain)
    pts = []
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.abs(b - a).max()) / step))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts.append(a + t * (b - a))
    samples = np.concatenate(pts)
    zone = math.inf
    for missile in scenario.missiles:
        c = np.array(missile.at if len(missile.at) == 3 else
                     [*missile.at, terrain.height_at(*missile.at)], dtype=np.float64)
        d = samples - c
        if missile.shape == "cylinder":
            dist = np.hypot(d[:, 0], d[:, 1])
        else:
            dist = np.sqrt((d * d).sum(axis=1))
        zone = min(zone, float((dist - missile.radius).min()))
    clearance = scenario.limits.clearance
    slope_lo, slope_hi = scenario.limits.slope
    s = 0.5 * min(slope_hi, -slope_lo)
    anchors = np.vstack([path[0], path[-1], np.asarray(fixed_points).reshape(-1, 3)])
    d_anchor = np.sqrt(((samples[:, None, :2] - anchors[None, :, :2]) ** 2).sum(axis=2)).min(1)
    required = np.minimum(clearance.terrain, s * d_anchor)
    height = samples[:, 2] - terrain.height(samples[:, 0], samples[:, 1])
    on_anchor = (d_anchor < 1e-12) & (np.abs(height) < 1e-9)
    margin = np.where(on_anchor, np.inf, height - required)
    return Sampled(zone, float(margin.min()), len(samples))
