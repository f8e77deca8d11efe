"""separate-jade-plus (issue 7): the paper's separate evolution of waypoints, seeded by a
geometric search and wrapped in what a ground station needs: a path that flies whenever one
exists, fast, and checked between its samples. docs/plus.md has the design and the measurements
that chose it.

1. **Seed.** For each leg between fixed points (the start, vias, automatic IFs of
   :mod:`gcs_planner.fixed_points`, the goal), dynamic programming on a lattice of the leg's
   rotated frame (:mod:`.lattice`) finds the cheapest monotone path through free space, for a few
   weights of radar risk against length at once.
2. **N_w.** A turn-aware shortcut (:func:`.geometry.shortcut`) keeps the fewest lattice points
   whose chords stay clear and whose turns keep the limit: few waypoints where the way is open,
   more where it bends through narrow passages. (RRD, eq. 5, is a sum over dividing points, so
   needless waypoints also cost risk.)
3. **Smoothing.** Waypoints move towards their neighbours' midpoint wherever no constraint
   breaks (:func:`.geometry.smooth`).
4. **Separate evolution.** Each leg's waypoints evolve as in the paper (Table I, JADE per
   waypoint, local evaluation), in boxes around the seed instead of the equal slabs, on the
   problem with kill zones and terrain inflated by a margin so that the dividing points' verdict
   holds between them. The run keeps the best path by its own rule (paths that meet every
   preference first, then the shortest), accepts a path only once the dense check
   (:mod:`gcs_planner.verification`) passes, restarts the populations around the best path when
   they stall, and stops when they stall again, after ``generations`` or at the time budget
   (anytime: the best path so far is always returned).
5. **Final smoothing** of the best path, kept only if it still meets everything it met.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import (
    F1,
    F2,
    F3,
    F4,
    G1,
    Preferences,
    Problem,
    evaluate_paths,
    meets,
    metrics_dict,
)
from gcs_planner.planners.base import Population, history_entry
from gcs_planner.planners.plus.geometry import (
    Clearances,
    repair_turns,
    shortcut,
    smooth,
    subdivide,
)
from gcs_planner.planners.plus.lattice import Lattice, build_lattice, cheapest_paths
from gcs_planner.planners.separate_jade import SeparateJADE
from gcs_planner.result import PlanResult, Progress
from gcs_planner.scenario import Scenario
from gcs_planner.verification import verify_path, verify_paths

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ALGORITHM = "separate-jade-plus"


@dataclass(frozen=True)
class PlusSettings:
    """Tuning of separate-jade-plus (docs/plus.md says how each was chosen)."""

    #: wall-clock budget (s) of the whole plan (elapsed_s): past it the best path so far is
    #: returned; the first seed is always made
    budget_s: float = 0.05
    #: time kept for the final smoothing and check: this share of the budget, at most this long
    final_share: float = 0.2
    final_reserve_s: float = 0.02
    #: how long past the budget the search may go on while no path succeeds (s, from the start)
    rescue_s: float = 2.0
    #: generations without a better path before the populations restart around the best one,
    #: and (after a restart) before the run stops
    patience: int = 3
    restarts: int = 1
    #: the seeds in the order they are tried, as (lattice margin: how far a node keeps from the
    #: kill zones, radar weight: the cost of radar risk against length, see
    #: lattice.cheapest_paths); the first is always made, the others while time remains
    seeds: tuple[tuple[float, float], ...] = ((0.02, 0.01), (0.03, 0.0), (0.02, 0.0),
                                              (0.02, 0.04))
    cruise: float = 0.1
    #: the lattice covers this band around each leg's line first (the whole map when the
    #: band's path comes within ``band_edge`` of its edge)
    lattice_band: float | None = 3.0
    band_edge: float = 0.3
    #: chords of the shortcut and the smoothing keep these from zones and terrain
    chord_zone_margin: float = 0.01
    chord_terrain_margin: float = 0.02
    #: the evolution sees kill zones and terrain inflated by these
    evolution_zone_margin: float = 0.03
    evolution_terrain_margin: float = 0.015
    #: half-sizes of the boxes around the seed's waypoints: across (y') and up (z)
    box_across: float = 0.3
    box_up: float = 0.25
    #: spread of the initial population around the seed, as a share of the box
    spread: float = 0.3
    #: at least this many intermediate waypoints per leg for the evolution to move
    min_waypoints: int = 1
    #: run the separate evolution at all (off: seed, shortcut and smoothing only)
    evolve: bool = True


DEFAULT = PlusSettings()


@dataclass
class Incumbent:
    """The best path so far, its global metrics and its rank key (lower is better)."""

    path: FloatArray
    metrics: FloatArray
    key: tuple[float, ...]
    found_at: int
    #: indices of the fixed points in ``path``
    fixed: tuple[int, ...] = ()


def rank_key(metrics: FloatArray, prefs: Preferences, collision_free: bool) -> tuple[float, ...]:
    """separate-jade-plus's order of paths: collision-free paths meeting every preference by
    length; then feasible, PKill-free, collision-free ones by how far they miss the
    preferences; then feasible ones by PKill then length; then the rest by violations, PKill,
    length."""
    constraints, _, success = meets(metrics, prefs)
    violations = float(metrics[G1:].sum())
    f1, f2, f3, f4 = (float(metrics[k]) for k in (F1, F2, F3, F4))
    if bool(success) and collision_free:
        return (0.0, f1, 0.0)
    if bool(constraints) and f2 <= prefs.kill and collision_free:
        excess = (max(0.0, f1 / prefs.path_length_ratio - 1.0)
                  + max(0.0, f3 / max(prefs.radar, 1e-12) - 1.0)
                  + max(0.0, f4 / max(prefs.altitude, 1e-12) - 1.0))
        return (1.0, excess, f1)
    if bool(constraints):
        return (2.0, f2, f1)
    return (3.0 + violations, f2, f1)


def inflated(problem: Problem, zone: float, terrain: float) -> Problem:
    """``problem`` with every kill zone's radius grown by ``zone`` and the terrain raised by
    ``terrain`` (the ends of the path stay exempt as they are)."""
    radius = problem.threat_radius.copy()
    radius[:problem.n_missiles] += zone
    return replace(problem, threat_radius=radius, terrain=_Raised(problem.terrain, terrain))


class _Raised:
    """A terrain raised by a constant."""

    def __init__(self, base: Any, offset: float) -> None:
        self.base = base
        self.offset = offset

    def height(self, x: Any, y: Any) -> FloatArray:
        out: FloatArray = self.base.height(x, y) + self.offset
        return out

    def height_clamped(self, x: FloatArray, y: FloatArray) -> FloatArray:
        out: FloatArray = self.base.height_clamped(x, y) + self.offset
        return out

    def height_at(self, x: float, y: float) -> float:
        return float(self.base.height_at(x, y)) + self.offset


class SeededJADE(SeparateJADE):
    """Table I with a given initial population (encoded, (N_p, N_w - 2, 3)) instead of the
    uniform one; everything else is :class:`SeparateJADE` unchanged."""

    def __init__(self, *args: Any, initial: FloatArray, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._initial = initial

    def initialize(self) -> Population:
        return self.start_from(self._initial)


def corridor(problem: Problem, leg: FloatArray, settings: PlusSettings) -> RotatedFrame:
    """The leg's rotated frame with a box around each intermediate waypoint of ``leg`` (n, 3):
    x' up to halfway to its nearer neighbour (so monotone waypoints keep their order), y' and z
    within
    the settings' half-sizes (z inside the bounds)."""
    frame = RotatedFrame(leg[0], leg[-1], problem.bounds, len(leg))
    enc = frame.encode(leg)
    xs = enc[:, 0]
    mid = enc[1:-1]
    gap = np.minimum(np.abs(xs[1:-1] - xs[:-2]), np.abs(xs[2:] - xs[1:-1])) / 2
    lo_x, hi_x = xs[1:-1] - gap, xs[1:-1] + gap
    z_lo, z_hi = problem.bounds[2]
    frame.lower = np.column_stack([lo_x, mid[:, 1] - settings.box_across,
                                   np.maximum(mid[:, 2] - settings.box_up, z_lo)])
    frame.upper = np.column_stack([hi_x, mid[:, 1] + settings.box_across,
                                   np.minimum(mid[:, 2] + settings.box_up, z_hi)])
    return frame


@dataclass
class Run:
    """What the driver reports back besides the path."""

    history: list[dict[str, float]] = field(default_factory=list)
    convergence: dict[str, int | None] = field(
        default_factory=lambda: {"constraints": None, "primary": None, "all": None})
    generations: int = 0
    restarts: int = 0
    stopped_by: str = "stall"
    route_s: float = 0.0
    seed_s: float = 0.0
    evolution_s: float = 0.0


def plan_plus(scenario: Scenario, *, progress: Callable[[Progress], None] | None = None,
              should_stop: Callable[[], bool] | None = None,
              rng: np.random.Generator | None = None,
              settings: PlusSettings = DEFAULT,
              clock: Callable[[], float] = time.perf_counter) -> PlanResult:
    """Plan ``scenario`` with separate-jade-plus (module docstring)."""
    t0 = clock()
    budget = float(scenario.planner.time_budget_s or settings.budget_s)
    generator = np.random.default_rng(scenario.planner.seed) if rng is None else rng
    problem = Problem.from_scenario(scenario)
    prefs = Preferences.from_scenario(scenario)
    fixed_points, automatic = _route(scenario, problem)
    # the terrain clearance ramps from every fixed point of the route (SPEC §1)
    problem = problem.with_fixed_points(fixed_points[1:-1])
    keep = Clearances.of(problem, zone=settings.chord_zone_margin,
                         terrain=settings.chord_terrain_margin)
    run = Run()
    wholes = Wholes(problem)
    # the budget is the whole plan's time, as elapsed_s (resolving the scenario and placing the
    # fixed points included, as for every planner); the work stops a little before it so that the
    # final smoothing and the dense check end about when it does
    t_plan = clock()
    run.route_s = t_plan - t0
    deadline = t0 + budget - min(settings.final_share * budget, settings.final_reserve_s)
    # while no path succeeds the seeds and the evolution go on past the budget, up to this
    rescue = t0 + max(budget, settings.rescue_s)

    # 1-3: seeds, the first lattice's shortest path first, the others while time remains; turns
    # repaired; each smoothed while time remains (a seed can be longer than another before
    # smoothing and shorter after)
    seeds = Seeds(problem, SeedLattices(problem, fixed_points, settings), keep, settings)
    best: Incumbent | None = None
    for w in range(len(seeds)):
        # past the budget only while no seed succeeds: a path that flies comes first
        if best is not None and clock() > deadline and (best.key[0] == 0.0
                                                          or clock() > rescue):
            break
        candidate = seeds.get(w)
        if candidate is None:
            continue
        path, ends = candidate
        vias = tuple(e for e, auto in zip(ends, automatic[1:-1], strict=True) if not auto)
        repaired, origin = repair_turns(wholes(tuple(ends)), path, keep, protected=vias)
        fixed = tuple(int(k) for k in np.flatnonzero(np.isin(origin, ends)))
        best = _consider(wholes, prefs, repaired, fixed, best, 0)
        if clock() <= deadline or best.key[0] > 0.0:  # else only the final smoothing runs
            smoothed = smooth(wholes(fixed), repaired, keep, fixed=fixed)
            best = _consider(wholes, prefs, smoothed, fixed, best, 0)
    assert best is not None
    run.seed_s = clock() - t_plan
    _record(run, best, prefs, 0)

    # 4: separate evolution around the best seed
    max_gens = scenario.planner.generations
    stalled = 0
    legs_of = LegProblems(problem, settings)
    solvers = _solvers(legs_of, _split(best.path, best.fixed), scenario, generator, settings,
                       len(best.path)) if settings.evolve else []
    generation = 0
    for solver in solvers:
        solver.initialize()
    while solvers and generation < max_gens:
        if should_stop is not None and should_stop():
            run.stopped_by = "request"
            break
        if clock() > deadline and (best.key[0] == 0.0 or clock() > rescue):
            run.stopped_by = "budget"
            break
        generation += 1
        pops = [s.step() for s in solvers]
        paths = np.concatenate([pops[0].paths, *(p.paths[:, 1:] for p in pops[1:])], axis=1)
        whole = wholes(best.fixed)
        metrics = evaluate_paths(whole, paths)
        key_before = best.key
        best = _best_of(whole, prefs, paths, metrics, best, generation)
        c, a = _record(run, best, prefs, generation)
        if progress is not None:
            progress(Progress(generation=generation, generations=max_gens,
                              metrics=metrics_dict(best.metrics), success=bool(a),
                              feasible=bool(c), elapsed_s=clock() - t0))
        stalled = 0 if best.key < key_before else stalled + 1
        if stalled >= settings.patience:
            if run.restarts >= settings.restarts:
                run.stopped_by = "stall"
                break
            run.restarts += 1
            stalled = 0
            solvers = _solvers(legs_of, _split(best.path, best.fixed), scenario, generator,
                               settings, len(best.path), spread=2 * settings.spread)
            for solver in solvers:
                solver.initialize()
    else:
        if solvers and generation >= max_gens:
            run.stopped_by = "generations"
    if not solvers:
        run.stopped_by = "no evolution"
    run.generations = generation
    run.evolution_s = clock() - t_plan - run.seed_s

    # 5: final smoothing, kept only if the path stays as good
    whole = wholes(best.fixed)
    best = _consider(wholes, prefs, smooth(whole, best.path, keep, fixed=best.fixed),
                     best.fixed, best, generation)
    metrics = evaluate_paths(whole, best.path[None])[0]
    verification = verify_path(whole, best.path)
    constraints, _, success = meets(metrics, prefs)
    total = clock() - t0
    return PlanResult(
        scenario=scenario,
        algorithm=ALGORITHM,
        seed=scenario.planner.seed,
        parameters={
            "waypoints": len(best.path),
            "dividing_points": scenario.planner.dividing_points,
            "population": scenario.planner.population,
            "generations": generation,
        },
        success=bool(success) and verification.collision_free,
        feasible=bool(constraints),
        path=best.path.tolist(),
        fixed_points=best.path[list(best.fixed)].tolist(),
        metrics=metrics_dict(metrics),
        convergence=run.convergence,
        history=run.history,
        elapsed_s=total,
        stopped_early=run.stopped_by == "request",  # the budget ending a run is the plan
        verification=verification.to_dict(),
        extra={"plus": {"total_s": total, "route_s": run.route_s, "seed_s": run.seed_s,
                        "evolution_s": run.evolution_s, "generations_run": generation,
                        "restarts": run.restarts, "stopped_by": run.stopped_by}},
    )


class PlusOptimizer:
    """separate-jade-plus as a plain optimizer (for :func:`~gcs_planner.planners.base.
    run_optimizer` and the experiments): the seeded separate evolution of one leg around the
    best seed path, its populations scored by the global functions of the real problem. No
    budget, no restarts, no smoothing: those belong to :func:`plan_plus`."""

    def __init__(self, problem: Problem, scenario: Scenario, rng: np.random.Generator,
                 settings: PlusSettings = DEFAULT) -> None:
        prefs = Preferences.from_scenario(scenario)
        keep = Clearances.of(problem, zone=settings.chord_zone_margin,
                             terrain=settings.chord_terrain_margin)
        ends = np.vstack([problem.start, problem.goal])
        best: Incumbent | None = None
        wholes = Wholes(problem)
        seeds = Seeds(problem, SeedLattices(problem, ends, settings), keep, settings)
        for w in range(len(seeds)):
            candidate = seeds.get(w)
            if candidate is not None:
                best = _consider(wholes, prefs, candidate[0], (), best, 0)
        assert best is not None
        self.problem = problem
        self.solver = _solvers(LegProblems(problem, settings), [best.path], scenario, rng,
                               settings, len(best.path))[0]

    def initialize(self) -> Population:
        return self._real(self.solver.initialize())

    def step(self) -> Population:
        return self._real(self.solver.step())

    def _real(self, pop: Population) -> Population:
        return Population(pop.paths, evaluate_paths(self.problem, pop.paths))


def optimizer(problem: Problem, scenario: Scenario,
              rng: np.random.Generator) -> PlusOptimizer:
    """The registry's factory for separate-jade-plus (see :class:`PlusOptimizer`)."""
    return PlusOptimizer(problem, scenario, rng)


def _route(scenario: Scenario, problem: Problem) -> tuple[FloatArray, tuple[bool, ...]]:
    """The fixed points, start and goal included (m + 2, 3): the vias and the automatic IFs of
    issue 3, and whether each is automatic."""
    try:
        from gcs_planner.fixed_points import plan_route
    except ImportError:  # pragma: no cover - before issue 3
        return np.vstack([problem.start, problem.goal]), (False, False)
    route = plan_route(scenario, problem)
    return np.asarray(route.points, dtype=np.float64), tuple(bool(a) for a in route.automatic)


def exempting(problem: Problem, fixed: tuple[int, ...]) -> Problem:
    """``problem`` with the path points ``fixed`` exempt from the terrain check, as fixed points
    are (issue 3), where the problem knows of such points."""
    if not fixed or not hasattr(problem, "terrain_exempt"):
        return problem
    return replace(problem, terrain_exempt=tuple(fixed))


class Wholes:
    """The whole path's problem for each set of fixed-point indices, built once per plan
    (building a Problem rebuilds its threat tables)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self._made: dict[tuple[int, ...], Problem] = {}

    def __call__(self, fixed: tuple[int, ...]) -> Problem:
        found = self._made.get(fixed)
        if found is None:
            found = self._made[fixed] = exempting(self.problem, fixed)
        return found


class LatticePaths:
    """For each leg between fixed points, its cheapest lattice path for a radar weight (a
    straight line through the middle where the lattice has none): the lattices built once, the
    first weight's paths at once, the others' together when first asked for."""

    def __init__(self, whole: Problem, fixed_points: FloatArray, settings: PlusSettings,
                 margin: float, weights: tuple[float, ...]) -> None:
        self.whole = whole
        self.margin = margin
        self.weights = np.asarray(weights, dtype=np.float64)
        self.ends = list(itertools.pairwise(fixed_points))
        self.settings = settings
        # a band around each leg's line first; the whole map where the band's path runs along
        # the band's edge (or there is none)
        self.lattices = [self._lattice(a, b, settings.lattice_band) for a, b in self.ends]
        self._paths: dict[int, list[FloatArray]] = {}
        self._solve(np.arange(1))
        wide = False
        for k, (a, b) in enumerate(self.ends):
            lattice = self.lattices[k]
            path = self._paths[0][k]
            across = np.abs(lattice.frame.to_frame(path[:, :2])[:, 1]).max()
            # the map reaches across farther than the band: RotatedFrame's y' half-width
            narrower = lattice.yp[-1] < RotatedFrame(a, b, self.whole.bounds, 3).upper[0, 1]
            if narrower and (len(path) == 3 or across > lattice.yp[-1] - settings.band_edge):
                self.lattices[k] = self._lattice(a, b, None)
                wide = True
        if wide:
            self._solve(np.arange(1))

    def _lattice(self, a: FloatArray, b: FloatArray, band: float | None) -> Lattice:
        s = self.settings
        return build_lattice(self.whole, a, b, zone_margin=self.margin, cruise=s.cruise,
                             band=band)

    def __len__(self) -> int:
        return len(self.weights)

    def leg_paths(self, w: int) -> list[FloatArray]:
        if w not in self._paths:
            self._solve(np.arange(1, len(self.weights)))
        return self._paths[w]

    def _solve(self, which: NDArray[np.int64]) -> None:
        legs = []
        for (a, b), lattice in zip(self.ends, self.lattices, strict=True):
            found = cheapest_paths(lattice, a, b, self.weights[which],
                                   float(self.whole.n_dividing))
            legs.append([np.vstack([a, (a + b) / 2, b]) if p is None else p for p in found])
        for k, w in enumerate(which):
            self._paths[int(w)] = [leg[k] for leg in legs]


class SeedLattices:
    """The seeds' lattice paths in the order they are tried: each lattice margin with the
    shortest path (radar weight 0), then the other radar weights on the first margin's lattice;
    each margin's lattices built when first needed."""

    def __init__(self, whole: Problem, fixed_points: FloatArray, settings: PlusSettings) -> None:
        self.whole, self.fixed_points, self.settings = whole, fixed_points, settings
        self.variants = list(settings.seeds)
        self._weights: dict[float, tuple[float, ...]] = {}
        for m, w in self.variants:  # each margin's weights, in the order they are tried
            self._weights[m] = (*self._weights.get(m, ()), w)
        self._by_margin: dict[float, LatticePaths] = {}

    def __len__(self) -> int:
        return len(self.variants)

    def leg_paths(self, v: int) -> list[FloatArray]:
        margin, weight = self.variants[v]
        if margin not in self._by_margin:
            self._by_margin[margin] = LatticePaths(self.whole, self.fixed_points, self.settings,
                                                   margin, self._weights[margin])
        return self._by_margin[margin].leg_paths(self._weights[margin].index(weight))


class Seeds:
    """Candidate paths, one per radar weight, made on demand: each leg's lattice path shortcut
    into waypoints (the turn at a fixed point seen from the leg before), the legs joined; with
    the index of each fixed point in the path. A leg's shortcut is made once per distinct
    lattice path and incoming heading."""

    def __init__(self, whole: Problem, lattice_paths: SeedLattices, keep: Clearances,
                 settings: PlusSettings) -> None:
        self.whole, self.raw, self.keep, self.settings = whole, lattice_paths, keep, settings
        self._made: list[tuple[FloatArray, FloatArray | None, FloatArray]] = []
        self.paths: list[FloatArray] = []

    def __len__(self) -> int:
        return len(self.raw)

    def get(self, w: int) -> tuple[FloatArray, list[int]] | None:
        """Candidate ``w``; None when it repeats an earlier one."""
        parts: list[FloatArray] = []
        heading: FloatArray | None = None
        for raw in self.raw.leg_paths(w):
            way = self._shortcut(raw, heading)
            heading = way[-1] - way[-2]
            parts.append(way)
        path = np.concatenate([parts[0], *(p[1:] for p in parts[1:])])
        if any(p.shape == path.shape and np.array_equal(p, path) for p in self.paths):
            return None
        self.paths.append(path)
        ends = np.cumsum([len(p) - 1 for p in parts])
        return path, [int(e) for e in ends[:-1]]

    def _shortcut(self, raw: FloatArray, heading: FloatArray | None) -> FloatArray:
        for p, h, way in self._made:
            if p.shape == raw.shape and np.array_equal(p, raw) and _same(h, heading):
                return way
        way = shortcut(self.whole, raw, self.keep, heading_in=heading)
        if len(way) < 2 + self.settings.min_waypoints:
            way = subdivide(way, 2 + self.settings.min_waypoints)
        self._made.append((raw, heading, way))
        return way


def _same(a: FloatArray | None, b: FloatArray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(a, b))


def _split(path: FloatArray, fixed_idx: tuple[int, ...]) -> list[FloatArray]:
    cuts = [0, *fixed_idx, len(path) - 1]
    return [path[i:j + 1] for i, j in itertools.pairwise(cuts)]


class LegProblems:
    """The inflated problem of each leg (a, b), built once per plan."""

    def __init__(self, problem: Problem, settings: PlusSettings) -> None:
        self.problem, self.settings = problem, settings
        self._grown: Problem | None = None
        self._made: dict[bytes, Problem] = {}

    def __call__(self, a: FloatArray, b: FloatArray) -> Problem:
        if self._grown is None:  # built when the evolution first needs it
            self._grown = inflated(self.problem, self.settings.evolution_zone_margin,
                                   self.settings.evolution_terrain_margin)
        g = self._grown
        if np.array_equal(a, g.start) and np.array_equal(b, g.goal):
            return g
        key = np.concatenate([a, b]).tobytes()
        found = self._made.get(key)
        if found is None:
            found = self._made[key] = g.leg(a, b)
        return found


def _solvers(legs_of: LegProblems, legs: list[FloatArray], scenario: Scenario,
             rng: np.random.Generator, settings: PlusSettings, n_total: int, *,
             spread: float | None = None) -> list[SeededJADE]:
    """One seeded separate evolution per leg, on the inflated problem, in boxes around the
    leg's waypoints; none when a leg has no intermediate waypoint."""
    if any(len(leg) < 3 for leg in legs):
        return []
    n_p = scenario.planner.population
    share = settings.spread if spread is None else spread
    out = []
    for leg in legs:
        leg_problem = legs_of(leg[0], leg[-1])
        frame = corridor(leg_problem, leg, settings)
        seed = frame.encode(leg[1:-1])  # (n_int, 3)
        half = (frame.upper - frame.lower) / 2
        noise = rng.standard_normal((n_p, *seed.shape)) * half * share
        noise[0] = 0.0
        initial = np.clip(seed + noise, frame.lower, frame.upper)
        out.append(SeededJADE(leg_problem, frame, n_waypoints=len(leg), population=n_p,
                              generations=scenario.planner.generations, rng=rng,
                              fa_n_waypoints=n_total, initial=initial))
    return out


def _consider(wholes: Wholes, prefs: Preferences, path: FloatArray, fixed: tuple[int, ...],
              best: Incumbent | None, generation: int) -> Incumbent:
    """``best`` or ``path`` (with fixed points at ``fixed``) if it ranks better, checked
    densely."""
    whole = wholes(fixed)
    metrics = evaluate_paths(whole, path[None])[0]
    clear = bool(verify_paths(whole, path[None])[0])
    key = rank_key(metrics, prefs, clear)
    if best is None or key < best.key:
        return Incumbent(path.copy(), metrics, key, generation, fixed)
    return best


def _best_of(whole: Problem, prefs: Preferences, paths: FloatArray, metrics: FloatArray,
             best: Incumbent, generation: int, *, checks: int = 3) -> Incumbent:
    """The incumbent or a better path of the population: candidates ranked as if collision-free,
    the best few that would win checked densely."""
    keys = [rank_key(m, prefs, True) for m in metrics]
    order = sorted(range(len(keys)), key=keys.__getitem__)
    for j in order[:checks]:
        if not keys[j] < best.key:
            break
        if bool(verify_paths(whole, paths[j][None])[0]):
            return Incumbent(paths[j].copy(), metrics[j].copy(), keys[j], generation,
                             best.fixed)
        demoted = rank_key(metrics[j], prefs, False)
        if demoted < best.key:
            return Incumbent(paths[j].copy(), metrics[j].copy(), demoted, generation,
                             best.fixed)
    return best


def _record(run: Run, best: Incumbent, prefs: Preferences,
            generation: int) -> tuple[bool, bool]:
    """Note the kept path of ``generation`` in the run's convergence and history; returns
    whether it meets the constraints, and every preference (SPEC §2.12)."""
    c, p, a = meets(best.metrics, prefs)
    clear = best.key[0] < 2.0
    for name, hit in (("constraints", bool(c)), ("primary", bool(p) and clear),
                      ("all", bool(a) and clear)):
        if hit and run.convergence[name] is None:
            run.convergence[name] = generation
    run.history.append(history_entry(generation, best.metrics))
    return bool(c), bool(a)


__all__ = ["ALGORITHM", "DEFAULT", "PlusOptimizer", "PlusSettings", "optimizer", "plan_plus",
           "rank_key"]
