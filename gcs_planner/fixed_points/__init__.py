"""Fixed points of a path: user vias and automatic Intermediate Fixed points (IF, paper §III.C).

The rotated frame's external restriction (SPEC §2.7) makes every planned path monotone along x',
the start -> goal direction: it can never go backwards. When the start (or the goal) is crowded,
every way out of it within +-90 deg of that direction is blocked (the paper's eta_1 > 90 deg) and
no path can satisfy the restriction. The paper remedies this by hand with an IF; here it is placed
automatically, and the user's vias are handled the same way: the path is cut at every fixed point
into legs, each planned in its own rotated frame (:mod:`gcs_planner.planners.legs` joins them).

- :mod:`.space`: the blocked columns of the map (:class:`FreeSpace`), :func:`restriction_met`
  (some path monotone along a -> b joins a and b through free columns) and :func:`is_crowded`
  (every path leaving a monotone along a -> b is blocked before the line through b perpendicular
  to a -> b: "every way out within +-90 deg is blocked").
- :mod:`.detour`: the shortest free path from a to b (:func:`shortest_free_path`: Dijkstra on the
  raster, obstacles inflated by a clearance, then pulled taut) and its cuts
  (:func:`split_points`) into pieces each monotone along its own chord, every heading within
  :data:`MAX_HEADING_DEG` of it (the paper's eta_2 < 90 deg, with a margin).
- :mod:`.columns`: the free altitude intervals of each column, left by the union of the kill
  zones (widened by the zone clearance) and the terrain plus its clearance (SPEC §2.13).
- :mod:`.enclosure`: :func:`obstructions`, the free-space analysis that says when no flyable
  path can exist, and why ("the goal is enclosed by kill zones missiles[3], ...").
- :mod:`.route`: :func:`plan_route`, the fixed points of a scenario (vias and, where the
  restriction fails and an end is crowded, IFs), N_w shared among the legs
  (:func:`allocate_waypoints`), and each leg's problem (:meth:`Route.leg_problems`).

The geometry runs once at the start of a plan; without obstacles that reach the ceiling it costs
a terrain bound and nothing else. docs/fixed-points.md has the rules and a figure.
"""

from gcs_planner.fixed_points.detour import (
    CLEARANCES,
    MAX_HEADING_DEG,
    Detour,
    piece_margin,
    shortest_free_path,
    split_points,
)
from gcs_planner.fixed_points.enclosure import obstructions
from gcs_planner.fixed_points.route import (
    IF_HEIGHT,
    Cuts,
    Route,
    allocate_waypoints,
    automatic_points,
    plan_route,
    through_heading,
    user_points,
)
from gcs_planner.fixed_points.space import FreeSpace, is_crowded, restriction_met

__all__ = ["CLEARANCES", "IF_HEIGHT", "MAX_HEADING_DEG", "Cuts", "Detour", "FreeSpace", "Route",
           "allocate_waypoints", "automatic_points", "is_crowded", "obstructions", "piece_margin",
           "plan_route",
           "restriction_met", "shortest_free_path", "split_points", "through_heading",
           "user_points"]
