"""Routes: the fixed points of a plan (the user's vias and the automatic IFs), N_w shared among
the legs between them, and each leg's problem as it is planned."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from gcs_planner.errors import ScenarioError
from gcs_planner.evaluation import Problem
from gcs_planner.fixed_points.columns import KillZones
from gcs_planner.fixed_points.detour import shortest_free_path, split_points
from gcs_planner.fixed_points.enclosure import obstructions
from gcs_planner.fixed_points.space import FloatArray, FreeSpace, is_crowded, restriction_met
from gcs_planner.scenario import Scenario, check_vias, resolve_point

#: Height of an IF above the terrain (scenario units), within the bounds' z.
IF_HEIGHT = 0.15
#: Share of the turning limit by which a leg arriving at a fixed point, as it is planned, may
#: deviate from the fixed point's heading (the leg leaving it gets the rest).
ARRIVAL_SHARE = 0.75


@dataclass(frozen=True)
class Route:
    """The fixed points of a plan, start and goal included, in path order.

    ``points`` (m + 2, 3); ``headings`` (m + 2, 3) the horizontal direction the path should keep
    through each fixed point (NaN: none; always so at start and goal); ``automatic[k]`` tells
    whether point k is an IF (start, goal and vias: False); ``legs[l]`` is the number of points
    of leg l (both its ends included); ``problem`` is the whole path's problem, its fixed points
    exempt from the terrain check."""

    points: FloatArray
    headings: FloatArray
    automatic: tuple[bool, ...]
    legs: tuple[int, ...]
    problem: Problem
    #: (legs, 2, 2) x and y bounds each leg searches in (NaN: the map's)
    regions: FloatArray | None = None
    #: per leg: planned from its end towards its start (the legs into a crowded goal)
    backwards: tuple[bool, ...] = ()
    #: why no flyable path can exist (:func:`~gcs_planner.fixed_points.obstructions`); empty
    #: when nothing of the kind was found
    obstructions: tuple[str, ...] = ()

    @property
    def fixed_points(self) -> FloatArray:
        """The fixed points between start and goal, (m, 3)."""
        out: FloatArray = self.points[1:-1]
        return out

    @property
    def n_waypoints(self) -> int:
        """Points of the joined path: every leg's, each fixed point counted once."""
        return sum(self.legs) - (len(self.legs) - 1)

    def leg_problems(self) -> list[Problem]:
        """Each leg's problem, as it is planned: its own end points, its search region, and the
        headings of the fixed points at its ends.

        A leg into a crowded goal is planned backwards, from the goal (the mirror image of a
        crowded start, so that the waypoints near the obstacle evolve first): its problem runs
        from its end to its start, with the slope bounds mirrored. At a fixed point the turning
        limit is shared between the two legs meeting there: a leg that arrives there, as it is
        planned, may deviate from the heading by :data:`ARRIVAL_SHARE` of the limit, one that
        leaves by the rest (waypoints evolve in order, so the last one of an arriving leg has
        the least room to adapt); two arriving or two leaving legs share it equally."""
        n = len(self.legs)
        back = self.backwards or (False,) * n
        turn = self.problem.max_turn_rad
        # share[k][0]: of leg k at its start (as a path, a -> b), share[k][1]: at its end
        share = [[0.0, 0.0] for _ in range(n)]
        for k in range(1, n):
            arrives = not back[k - 1]  # leg k - 1 arrives at point k as planned
            leaves = not back[k]  # leg k leaves point k as planned
            first = ARRIVAL_SHARE if arrives and leaves else (
                1 - ARRIVAL_SHARE if not arrives and not leaves else 0.5)
            share[k - 1][1], share[k][0] = first, 1.0 - first
        out = []
        for k in range(n):
            a, b = self.points[k], self.points[k + 1]
            ha, hb = self.headings[k], self.headings[k + 1]
            bounds = self.problem.bounds
            if self.regions is not None and not np.isnan(self.regions[k]).any():
                bounds = np.vstack([self.regions[k], bounds[2:]])
            start_h = None if np.isnan(ha).any() else ha
            goal_h = None if np.isnan(hb).any() else hb
            tol_a, tol_b = turn * share[k][0], turn * share[k][1]
            if back[k]:
                leg = replace(self.problem.leg(b, a), bounds=bounds,
                              slope_lo=-self.problem.slope_hi, slope_hi=-self.problem.slope_lo,
                              start_heading=None if goal_h is None else -goal_h,
                              goal_heading=None if start_h is None else -start_h,
                              start_tolerance=tol_b, goal_tolerance=tol_a)
            else:
                leg = replace(self.problem.leg(a, b), bounds=bounds, start_heading=start_h,
                              goal_heading=goal_h, start_tolerance=tol_a, goal_tolerance=tol_b)
            out.append(leg)
        return out

    def fixed_indices(self) -> tuple[int, ...]:
        """Index of each fixed point in the joined path."""
        ends = np.cumsum([n - 1 for n in self.legs])
        return tuple(int(k) for k in ends[:-1])


def allocate_waypoints(lengths: Sequence[float], n_waypoints: int) -> list[int]:
    """Intermediate waypoints of each leg when a path of ``n_waypoints`` points (SPEC's N_w:
    start, fixed points and goal included) is cut into legs of these ``lengths``.

    The K = N_w - (legs + 1) intermediate waypoints are shared in proportion to length, each leg
    keeping at least one: every leg starts with one and each further waypoint goes to the leg
    furthest below its share K * length / total (ties: the earlier leg). When N_w is too small
    for one each, each leg gets one (the path then has 2 legs + 1 points)."""
    n_legs = len(lengths)
    if n_legs == 0:
        raise ValueError("no legs")
    total_int = max(n_waypoints - (n_legs + 1), n_legs)
    d = np.asarray(lengths, dtype=np.float64)
    share = total_int * d / d.sum() if d.sum() > 0 else np.full(n_legs, total_int / n_legs)
    count = np.ones(n_legs, dtype=np.int64)
    for _ in range(total_int - n_legs):
        count[int(np.argmax(share - count))] += 1
    return [int(c) for c in count]


def user_points(scenario: Scenario, problem: Problem) -> FloatArray:
    """Start, the resolved vias, goal (n, 3); a via that coincides horizontally with the point
    before it is rejected, naming it (a leg needs a direction), and so is one in a kill zone."""
    check_vias(scenario, problem.terrain)
    vias = [resolve_point(v, problem.terrain) for v in scenario.vias]
    points = np.vstack([problem.start, np.array(vias, dtype=np.float64).reshape(-1, 3),
                        problem.goal])
    last = len(points) - 1
    for k in range(1, len(points)):
        if np.hypot(*(points[k, :2] - points[k - 1, :2])) == 0:
            if k < last:
                before = "the start" if k == 1 else f"vias.{k - 2}"
                raise ScenarioError(f"vias.{k - 1}", f"{scenario.vias[k - 1]} coincides "
                                    f"horizontally with {before}")
            raise ScenarioError(f"vias.{k - 2}", f"{scenario.vias[k - 2]} coincides "
                                "horizontally with the goal")
    return points


@dataclass(frozen=True)
class Cuts:
    """IFs for one leg between two fixed points: ``points`` (k, 3), their ``headings`` (k, 3),
    the shortest free path's direction through each, and the ``lengths`` of the k + 1 pieces
    the leg is cut into."""

    points: FloatArray
    headings: FloatArray
    lengths: list[float]
    #: (k + 1, 2, 2) [[x_lo, x_hi], [y_lo, y_hi]] the search region of each piece's leg; NaN:
    #: the whole map
    regions: FloatArray
    #: per piece: planned from b towards a (the pieces that lead into a crowded b)
    from_goal: tuple[bool, ...] = (False,)


def automatic_points(problem: Problem, a: FloatArray, b: FloatArray, space: FreeSpace,
                     zones: KillZones) -> Cuts:
    """The IFs to insert between fixed points ``a`` and ``b``: none when the leg a -> b meets the
    restriction, none when neither end is crowded (nothing an IF at an end is meant to fix),
    otherwise the cuts of :func:`split_points` on the shortest free path, each
    :data:`IF_HEIGHT` above the terrain, headed along that path. The pieces that lead into a
    crowded b are to be planned from b (``from_goal``): all of them when only b is crowded, those
    of the second half of the path when both ends are."""
    none = Cuts(np.empty((0, 3)), np.empty((0, 3)), [float(np.hypot(*(b[:2] - a[:2])))],
                np.full((1, 2, 2), np.nan))
    if space.open or restriction_met(space, a, b):
        return none
    if not (is_crowded(space, a, b) or is_crowded(space, b, a)):
        return none
    detour = shortest_free_path(space, a, b)
    if detour is None:
        return none
    keep_out = (zones.centre[:, :2], zones.radius + detour.clearance / 2)
    cuts = split_points(detour, keep_out=keep_out)
    if not cuts:
        return none
    xy = np.array([detour.at(arc) for arc in cuts])
    heading = np.array([detour.heading_at(arc) for arc in cuts])
    z_lo, z_hi = problem.bounds[2]
    ground = problem.terrain.height(xy[:, 0], xy[:, 1])
    points = np.column_stack([xy, np.clip(ground + IF_HEIGHT, z_lo, z_hi)])
    headings = np.column_stack([heading, np.zeros(len(heading))])
    ends = [0.0, *cuts, detour.length]
    pieces = np.diff(ends)
    regions = np.array([detour.region(ends[k], ends[k + 1], problem.bounds[:2])
                        for k in range(len(cuts) + 1)])
    if not is_crowded(space, a, b):
        from_goal = (True,) * len(pieces)
    elif is_crowded(space, b, a):
        middle = (np.array(ends[:-1]) + np.array(ends[1:])) / 2
        from_goal = tuple(bool(m > detour.length / 2) for m in middle)
    else:
        from_goal = (False,) * len(pieces)
    return Cuts(points, headings, [float(x) for x in pieces], regions, from_goal)


def through_heading(before: FloatArray, point: FloatArray, after: FloatArray) -> FloatArray:
    """The direction a path should keep through a via: the bisector of the horizontal
    directions from the point before and to the point after; NaN when they are opposite."""
    u = point[:2] - before[:2]
    v = after[:2] - point[:2]
    w = u / np.hypot(*u) + v / np.hypot(*v)
    n = float(np.hypot(*w))
    if n < 1e-9:
        return np.full(3, np.nan)
    return np.array([w[0] / n, w[1] / n, 0.0])


def plan_route(scenario: Scenario, problem: Problem) -> Route:
    """The fixed points of ``scenario``: its vias, and where ``planner.auto_fixed_points`` is on,
    the IFs each leg between them needs; then N_w shared among the legs by their lengths (the
    shortest free path's pieces for legs cut at IFs, the straight distance for the others).

    The route also says why no flyable path can exist (``obstructions``, found first); then no
    IF is placed: there is nothing for one to lead to."""
    user = user_points(scenario, problem)
    reasons = tuple(obstructions(scenario, problem))
    points = [user[0]]
    headings = [np.full(3, np.nan)]
    automatic = [False]
    lengths: list[float] = []
    regions: list[FloatArray] = []
    backwards: list[bool] = []
    zones = KillZones.of(scenario, problem)
    space = (FreeSpace.build(problem, zones, scenario.limits.clearance.terrain)
             if scenario.planner.auto_fixed_points and not reasons else None)
    for k in range(1, len(user)):
        if space is None:
            lengths.append(float(np.hypot(*(user[k, :2] - user[k - 1, :2]))))
            regions.append(np.full((2, 2), np.nan))
            backwards.append(False)
        else:
            cuts = automatic_points(problem, user[k - 1], user[k], space, zones)
            points.extend(cuts.points)
            headings.extend(cuts.headings)
            automatic.extend([True] * len(cuts.points))
            lengths.extend(cuts.lengths)
            regions.extend(cuts.regions)
            backwards.extend(cuts.from_goal)
        points.append(user[k])
        headings.append(np.full(3, np.nan))
        automatic.append(False)
    pts = np.array(points)
    for k in range(1, len(pts) - 1):
        if not automatic[k]:
            headings[k] = through_heading(pts[k - 1], pts[k], pts[k + 1])
    legs = tuple(k + 2 for k in allocate_waypoints(lengths, scenario.planner.waypoints))
    route = Route(pts, np.array(headings), tuple(automatic), legs, problem, np.array(regions),
                  tuple(backwards), reasons)
    if len(legs) == 1:
        return route
    return replace(route, problem=problem.with_fixed_points(route.fixed_points,
                                                            route.fixed_indices()))

