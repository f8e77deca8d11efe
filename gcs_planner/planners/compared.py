"""The paper's compared planners (§IV.B): whole-path evolutionary planners A-D.

- ``ga-besada`` (Planner A): the GA of Besada-Portas et al. 2010 [1] as the paper describes it:
  paths initialised in polar coordinates (per segment a length, a heading change and a climb),
  evolved in Cartesian ones by single-point crossover and Gaussian mutation with a small and a big
  scale, plus immigrants; Table II's N_s, P_c, P_m, C_ms, C_mb.
- ``umda-rotated`` (Planner B): UMDA_c [29], a univariate Gaussian estimation-of-distribution
  algorithm, on paths encoded in the rotated frame with the external restriction.
- ``de-rand-1-bin`` (Planner C): DE/rand/1/bin on whole paths (D15 of [34]), in Cartesian
  coordinates by default (``planner.coordinates`` is honoured).
- ``jade-whole`` (Planner D): JADE on whole paths, rotated frame with the restriction by default
  (``planner.coordinates`` is honoured), with the separate planner's JADE helpers.

Planner E and New_6/12/18 are ``separate-jade`` itself (cartesian, N_d = 6, 12, 18).

All of them select with the paper's priority scheme (§III.B) applied to the global functions of
whole paths: one-to-one replacement when the offspring dominates its parent (C, D), truncation
on :func:`priority_order` (A, B). Every setting the paper leaves open is in :data:`PARAMETERS`,
with its source; docs/experiments.md explains each choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import CartesianFrame, Encoding, RotatedFrame, make_encoding
from gcs_planner.evaluation import (
    F1,
    F2,
    F3,
    F4,
    G1,
    G2,
    G3,
    G4,
    N_CRITERIA,
    Problem,
    evaluate_paths,
    kernels_enabled,
    waypoint_dominates,
)
from gcs_planner.planners.base import Population
from gcs_planner.planners.registry import register
from gcs_planner.planners.separate_jade import (
    ADAPTATION_C,
    Q_BEST,
    best_first,
    distinct_donors,
    jade_parameters,
)
from gcs_planner.scenario import Scenario

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Parameter:
    """One setting of a compared planner, with where its value comes from."""

    planner: str
    name: str
    value: float
    source: str


#: Every constant of the compared planners, in one table (docs/experiments.md renders it).
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("A", "N_s", 12, "Table II: the 12 best of N_p = 30 survive and mate"),
    Parameter("A", "P_c", 0.75, "Table II: single-point crossover probability"),
    Parameter("A", "P_m", 0.008, "Table II: Gaussian mutation probability, per waypoint "
              "coordinate"),
    Parameter("A", "C_ms", 0.1, "Table II: small mutation scale, times the nominal segment "
              "length |goal - start| / (N_w - 1)"),
    Parameter("A", "C_mb", 0.5, "Table II: big mutation scale, same unit"),
    Parameter("A", "big_share", 0.5, "open: a mutation is big or small with equal odds"),
    Parameter("A", "immigrants", 0.1, "open: share of N_p replaced by new polar paths each "
              "generation (3 of 30)"),
    Parameter("A", "length_spread", 0.3, "open: polar segment length = remaining horizontal "
              "distance / remaining segments x U(1 - s, 1 + s)"),
    Parameter("A", "homing", 1.0, "open: polar heading change = the turn towards the goal "
              "+ U(-theta_max, theta_max), clipped to +-theta_max (so paths end near the goal; "
              "the climb is U(alpha, beta) x segment length: turn and slope hold by "
              "construction, terrain and map do not, as §IV.D says of A)"),
    Parameter("B", "selected", 0.5, "open: truncation selection of the best half "
              "(the usual UMDA_c setting, Larranaga & Lozano 2002)"),
    Parameter("B", "elite", 1, "open: the best path of a generation is kept in the next"),
    Parameter("B", "sigma_floor", 1e-3, "open: least standard deviation, times each "
              "coordinate's box width (keeps the model from collapsing)"),
    Parameter("C", "F", 0.5, "open: Storn & Price's recommended DE scale factor"),
    Parameter("C", "CR", 0.9, "open: Storn & Price's recommended crossover rate"),
    Parameter("C", "N_p", 100, "open: ~4 x A's population, estimated from Table IV's ET of "
              "C vs A (1392.68 s vs 363.55 s) for the same per-path cost"),
    Parameter("D", "c", ADAPTATION_C, "as the paper's planner (SPEC §2.8)"),
    Parameter("D", "q", Q_BEST, "as the paper's planner (SPEC §2.8)"),
)


def parameter(planner: str, name: str) -> float:
    """The value of ``name`` for ``planner`` in :data:`PARAMETERS`."""
    for p in PARAMETERS:
        if p.planner == planner and p.name == name:
            return p.value
    raise KeyError(f"{planner}.{name}")


# ---------------------------------------------------------------------------------------------
# shared pieces


def _pareto(metrics: FloatArray, columns: tuple[int, ...]) -> NDArray[np.bool_]:
    """``out[i, j]``: row i Pareto-dominates row j on ``columns`` of ``metrics`` (P, 8)."""
    n = len(metrics)
    all_le = np.ones((n, n), dtype=bool)
    any_lt = np.zeros((n, n), dtype=bool)
    for k in columns:
        col = metrics[:, k]
        all_le &= col[:, None] <= col[None, :]
        any_lt |= col[:, None] < col[None, :]
    out: NDArray[np.bool_] = all_le & any_lt
    return out


def dominance_matrix(metrics: FloatArray) -> NDArray[np.bool_]:
    """``D[i, j]``: path i dominates path j under the priority levels of §III.B; the same
    relation as :func:`~gcs_planner.evaluation.waypoint_dominates` for all pairs, computed
    column by column (several times faster for a population of 200)."""
    ok = ~np.any(metrics[:, G1:] > 0, axis=1)
    a_ok, b_ok = ok[:, None], ok[None, :]
    p_ab = _pareto(metrics, (F1, F2))
    s_ab = _pareto(metrics, (F3, F4))
    c_ab = _pareto(metrics, (G1, G2, G3, G4))
    out: NDArray[np.bool_] = (
        (a_ok & b_ok & (p_ab | (~p_ab.T & s_ab))) | (a_ok & ~b_ok) | (~a_ok & ~b_ok & c_ab)
    )
    return out


def dominance_counts(metrics: FloatArray) -> IntArray:
    """How many paths of ``metrics`` (P, 8) dominate each one (priority levels of §III.B);
    compiled (kernels.dominance_counts) unless the kernels are off."""
    if kernels_enabled():
        from gcs_planner import kernels

        fast: IntArray = kernels.dominance_counts(
            np.require(metrics, dtype=np.float64, requirements=["C", "W"]))
        return fast
    counts: IntArray = dominance_matrix(metrics).sum(axis=0).astype(np.int64)
    return counts


def priority_order(metrics: FloatArray) -> IntArray:
    """Paths best first under the priority scheme: fewest paths dominating them, ties broken by
    the separate planner's total order (violations, f2, f1, f3, f4). Every feasible path dominates
    every infeasible one, so feasible paths always come first."""
    keys = (metrics[:, F4], metrics[:, F3], metrics[:, F1], metrics[:, F2],
            metrics[:, G1:].sum(axis=1), dominance_counts(metrics))
    order: IntArray = np.lexsort(keys)
    return order


def with_ends(problem: Problem, inner: FloatArray) -> FloatArray:
    """Intermediate waypoints (P, N_w - 2, 3) -> whole paths (P, N_w, 3)."""
    n = inner.shape[0]
    return np.concatenate([np.broadcast_to(problem.start, (n, 1, 3)), inner,
                           np.broadcast_to(problem.goal, (n, 1, 3))], axis=1)


def repair_midpoint(v: FloatArray, parent: FloatArray, lo: FloatArray,
                    hi: FloatArray) -> FloatArray:
    """A coordinate outside its box goes to the midpoint of the bound and the parent's coordinate
    (SPEC §2.8, JADE's rule; used by every DE planner here)."""
    v = np.where(v < lo, (lo + parent) / 2, v)
    out: FloatArray = np.where(v > hi, (hi + parent) / 2, v)
    return out


def binomial_crossover(rng: np.random.Generator, x: FloatArray, v: FloatArray,
                       cr: FloatArray) -> FloatArray:
    """Binomial crossover of targets ``x`` and mutants ``v`` (P, D), per-row CR (P,), one
    coordinate forced from the mutant."""
    n, d = x.shape
    take = rng.random((n, d)) < cr[:, None]
    take[np.arange(n), rng.integers(0, d, size=n)] = True
    out: FloatArray = np.where(take, v, x)
    return out


class _WholePath:
    """Bookkeeping shared by the whole-path planners: an encoding, the population (encoded and
    Cartesian) and its global evaluation."""

    def __init__(self, problem: Problem, encoding: Encoding, *, n_waypoints: int,
                 population: int, generations: int, rng: np.random.Generator) -> None:
        if population < 4:
            raise ValueError("population must be at least 4")
        self.problem = problem
        self.encoding = encoding
        self.n_w = n_waypoints
        self.n_int = n_waypoints - 2
        self.n_pop = population
        self.generations = generations
        self.rng = rng
        self.dim = 3 * self.n_int
        self.lo = encoding.lower.reshape(-1)
        self.hi = encoding.upper.reshape(-1)
        self.x = np.empty((population, self.dim))
        self.paths = np.empty((population, n_waypoints, 3))
        self.metrics = np.empty((population, N_CRITERIA))
        self.completed = 0

    def _decode(self, x: FloatArray) -> FloatArray:
        inner = self.encoding.decode(x.reshape(-1, self.n_int, 3))
        return with_ends(self.problem, inner)

    def _uniform(self, n: int) -> FloatArray:
        out: FloatArray = self.lo + (self.hi - self.lo) * self.rng.random((n, self.dim))
        return out

    def _set(self, x: FloatArray) -> Population:
        self.x = x
        self.paths = self._decode(x)
        self.metrics = evaluate_paths(self.problem, self.paths)
        return self.population()

    def population(self) -> Population:
        return Population(self.paths.copy(), self.metrics.copy())

    def _next(self) -> None:
        if self.completed >= self.generations:
            raise RuntimeError("all generations have run")
        self.completed += 1


# ---------------------------------------------------------------------------------------------
# Planner D: JADE on whole paths


class WholePathJADE(_WholePath):
    """JADE (DE/current-to-qbest/1/bin, no archive) on whole paths: one mu_CR and mu_F for the
    path, x_qbest from the best q = 20 % paths, the same constants, parameter draws, donor choice,
    bound repair and survival rule as the separate planner, but each path is one individual."""

    def __init__(self, problem: Problem, encoding: Encoding, *, n_waypoints: int,
                 population: int, generations: int, rng: np.random.Generator) -> None:
        super().__init__(problem, encoding, n_waypoints=n_waypoints, population=population,
                         generations=generations, rng=rng)
        self.q_count = max(1, round(Q_BEST * population))
        self.mu_cr = np.full(1, 0.5)
        self.mu_f = np.full(1, 0.5)

    def initialize(self) -> Population:
        return self._set(self._uniform(self.n_pop))

    def step(self) -> Population:
        self._next()
        rng, n = self.rng, self.n_pop
        # line 8 of Table I for the one (mu_CR, mu_F) of the path; uniform in (0, 1]
        cr, f = jade_parameters(self.mu_cr, self.mu_f, rng.standard_normal((1, n)),
                                1.0 - rng.random((1, n)))
        cr, f = cr[0], f[0]
        r1, r2 = distinct_donors(rng.random(n), rng.random(n))
        qbest = best_first(self.metrics)[rng.integers(0, self.q_count, size=n)]
        x = self.x
        v = x + f[:, None] * (x[qbest] - x) + f[:, None] * (x[r1] - x[r2])
        v = repair_midpoint(v, x, self.lo, self.hi)
        u = binomial_crossover(rng, x, v, cr)
        u_paths = self._decode(u)
        u_metrics = evaluate_paths(self.problem, u_paths)
        won = waypoint_dominates(u_metrics, self.metrics)
        self.x = np.where(won[:, None], u, x)
        self.paths = np.where(won[:, None, None], u_paths, self.paths)
        self.metrics = np.where(won[:, None], u_metrics, self.metrics)
        if won.any():
            c = ADAPTATION_C
            fw = f[won]
            self.mu_cr = (1 - c) * self.mu_cr + c * cr[won].mean()
            self.mu_f = (1 - c) * self.mu_f + c * (fw * fw).sum() / fw.sum()
        return self.population()


# ---------------------------------------------------------------------------------------------
# Planner C: DE/rand/1/bin


def three_distinct(rng: np.random.Generator, n: int) -> IntArray:
    """For each j = 0..n-1, three distinct indices other than j, uniformly: (n, 3)."""
    keys = rng.random((n, n))
    keys[np.arange(n), np.arange(n)] = np.inf
    picks: IntArray = np.argsort(keys, axis=1)[:, :3].astype(np.int64)
    return picks


class DERand1Bin(_WholePath):
    """Classic DE/rand/1/bin (Storn & Price): v = x_r0 + F (x_r1 - x_r2), binomial crossover,
    the offspring replaces its target when it dominates it (priority levels, global functions)."""

    def __init__(self, problem: Problem, encoding: Encoding, *, n_waypoints: int,
                 population: int, generations: int, rng: np.random.Generator,
                 f: float = parameter("C", "F"), cr: float = parameter("C", "CR")) -> None:
        super().__init__(problem, encoding, n_waypoints=n_waypoints, population=population,
                         generations=generations, rng=rng)
        self.f = f
        self.cr = cr

    def initialize(self) -> Population:
        return self._set(self._uniform(self.n_pop))

    def step(self) -> Population:
        self._next()
        n, x = self.n_pop, self.x
        r = three_distinct(self.rng, n)
        v = x[r[:, 0]] + self.f * (x[r[:, 1]] - x[r[:, 2]])
        v = repair_midpoint(v, x, self.lo, self.hi)
        u = binomial_crossover(self.rng, x, v, np.full(n, self.cr))
        u_paths = self._decode(u)
        u_metrics = evaluate_paths(self.problem, u_paths)
        won = waypoint_dominates(u_metrics, self.metrics)
        self.x = np.where(won[:, None], u, x)
        self.paths = np.where(won[:, None, None], u_paths, self.paths)
        self.metrics = np.where(won[:, None], u_metrics, self.metrics)
        return self.population()


# ---------------------------------------------------------------------------------------------
# Planner B: UMDA_c in the rotated frame


class UMDAc(_WholePath):
    """UMDA_c: each generation the best half (priority order) fits one Gaussian per encoded
    coordinate; N_p - 1 new paths are sampled from it (clipped into the external restriction) and
    the best path of the generation is kept."""

    def __init__(self, problem: Problem, encoding: Encoding, *, n_waypoints: int,
                 population: int, generations: int, rng: np.random.Generator) -> None:
        super().__init__(problem, encoding, n_waypoints=n_waypoints, population=population,
                         generations=generations, rng=rng)
        self.n_sel = max(2, round(parameter("B", "selected") * population))
        self.n_elite = int(parameter("B", "elite"))
        self.sigma_floor = parameter("B", "sigma_floor") * (self.hi - self.lo)

    def initialize(self) -> Population:
        return self._set(self._uniform(self.n_pop))

    def step(self) -> Population:
        self._next()
        order = priority_order(self.metrics)
        chosen = self.x[order[: self.n_sel]]
        mean = chosen.mean(axis=0)
        sigma = np.maximum(chosen.std(axis=0), self.sigma_floor)
        n_new = self.n_pop - self.n_elite
        sample = np.clip(mean + sigma * self.rng.standard_normal((n_new, self.dim)),
                         self.lo, self.hi)
        elite = order[: self.n_elite]
        new_paths = self._decode(sample)
        new_metrics = evaluate_paths(self.problem, new_paths)
        self.x = np.concatenate([self.x[elite], sample])
        self.paths = np.concatenate([self.paths[elite], new_paths])
        self.metrics = np.concatenate([self.metrics[elite], new_metrics])
        return self.population()


# ---------------------------------------------------------------------------------------------
# Planner A: the GA of Besada-Portas et al. 2010


class BesadaGA(_WholePath):
    """Planner A. Paths are drawn in polar coordinates from the start: each segment gets a
    length, a heading change within the turn limit (biased towards the goal) and a climb within
    the slope limits (not terrain-aware); the population then evolves as Cartesian
    waypoints. Each generation the N_s best paths (priority order) survive and mate: single-point
    crossover between waypoints with probability P_c, Gaussian mutation of each coordinate with
    probability P_m at a small or a big scale; immigrants (new polar paths) fill the rest."""

    def __init__(self, problem: Problem, *, n_waypoints: int, population: int,
                 generations: int, rng: np.random.Generator) -> None:
        super().__init__(problem, CartesianFrame(problem.bounds, n_waypoints),
                         n_waypoints=n_waypoints, population=population,
                         generations=generations, rng=rng)
        scale = population / 30  # Table II's counts are for N_p = 30
        self.n_s = min(population - 1, max(2, round(parameter("A", "N_s") * scale)))
        self.n_imm = max(1, round(parameter("A", "immigrants") * population))
        self.n_child = max(0, population - self.n_s - self.n_imm)
        nominal = float(np.linalg.norm(problem.goal - problem.start)) / (n_waypoints - 1)
        self.sigma_small = parameter("A", "C_ms") * nominal
        self.sigma_big = parameter("A", "C_mb") * nominal

    def polar_paths(self, n: int) -> FloatArray:
        """``n`` new encoded (Cartesian) paths, (n, 3 (N_w - 2)), drawn segment by segment."""
        p, rng = self.problem, self.rng
        theta = p.max_turn_rad
        spread = parameter("A", "length_spread")
        z_lo, z_hi = p.bounds[2]
        point = np.broadcast_to(p.start, (n, 3)).copy()
        to_goal = p.goal[:2] - p.start[:2]
        heading = math.atan2(to_goal[1], to_goal[0]) + rng.uniform(-theta, theta, n)
        out = np.empty((n, self.n_int, 3))
        for k in range(self.n_int):  # a loop over waypoints, vectorised over the n paths
            gx, gy = p.goal[0] - point[:, 0], p.goal[1] - point[:, 1]
            if k > 0:
                bearing = np.arctan2(gy, gx)
                wanted = parameter("A", "homing") * np.angle(np.exp(1j * (bearing - heading)))
                turn = np.clip(wanted + rng.uniform(-theta, theta, n), -theta, theta)
                heading = heading + turn
            remaining = self.n_int + 1 - k
            length = np.hypot(gx, gy) / remaining * rng.uniform(1 - spread, 1 + spread, n)
            x = np.clip(point[:, 0] + length * np.cos(heading), *p.bounds[0])
            y = np.clip(point[:, 1] + length * np.sin(heading), *p.bounds[1])
            step = np.hypot(x - point[:, 0], y - point[:, 1])
            z = point[:, 2] + step * rng.uniform(p.slope_lo, p.slope_hi, n)
            z = np.clip(z, z_lo, z_hi)
            point = np.column_stack([x, y, z])
            out[:, k] = point
        return out.reshape(n, self.dim)

    def initialize(self) -> Population:
        return self._set(self.polar_paths(self.n_pop))

    def _offspring(self, parents: FloatArray, n: int) -> FloatArray:
        rng = self.rng
        m = len(parents)
        a = parents[rng.integers(0, m, size=n)].reshape(n, self.n_int, 3)
        b = parents[rng.integers(0, m, size=n)].reshape(n, self.n_int, 3)
        if self.n_int > 1:
            cut = rng.integers(1, self.n_int, size=n)  # child = a[:cut] + b[cut:]
            cross = rng.random(n) < parameter("A", "P_c")
            tail = (np.arange(self.n_int)[None, :] >= cut[:, None]) & cross[:, None]
            child = np.where(tail[..., None], b, a).reshape(n, self.dim)
        else:
            child = a.reshape(n, self.dim)
        mutate = rng.random((n, self.dim)) < parameter("A", "P_m")
        big = rng.random((n, self.dim)) < parameter("A", "big_share")
        sigma = np.where(big, self.sigma_big, self.sigma_small)
        child = child + mutate * sigma * rng.standard_normal((n, self.dim))
        out: FloatArray = np.clip(child, self.lo, self.hi)
        return out

    def step(self) -> Population:
        self._next()
        order = priority_order(self.metrics)
        keep = order[: self.n_s]
        fresh = np.concatenate([self._offspring(self.x[keep], self.n_child),
                                self.polar_paths(self.n_imm)])
        fresh_paths = self._decode(fresh)
        fresh_metrics = evaluate_paths(self.problem, fresh_paths)
        self.x = np.concatenate([self.x[keep], fresh])
        self.paths = np.concatenate([self.paths[keep], fresh_paths])
        self.metrics = np.concatenate([self.metrics[keep], fresh_metrics])
        return self.population()


# ---------------------------------------------------------------------------------------------
# registration


@register("ga-besada", "Planner A: GA of Besada-Portas et al. 2010 (polar initialisation, "
          "Cartesian evolution, single-point crossover, Gaussian mutation, immigrants)")
def _ga_besada(problem: Problem, scenario: Scenario, rng: np.random.Generator) -> BesadaGA:
    s = scenario.planner
    return BesadaGA(problem, n_waypoints=s.waypoints, population=s.population,
                    generations=s.generations, rng=rng)


T = TypeVar("T", "UMDAc", "DERand1Bin", "WholePathJADE")


def _encoded_planner(cls: type[T], problem: Problem, scenario: Scenario,
                     rng: np.random.Generator, encoding: Encoding | None = None) -> T:
    """``cls`` on ``problem`` with the scenario's N_w, N_p and generations, in ``encoding``
    (default: the scenario's planner.coordinates)."""
    s = scenario.planner
    if encoding is None:
        encoding = make_encoding(s.coordinates, problem.start, problem.goal, problem.bounds,
                                 s.waypoints)
    return cls(problem, encoding, n_waypoints=s.waypoints,
               population=s.population, generations=s.generations, rng=rng)


@register("umda-rotated", "Planner B: UMDA_c on whole paths in the rotated frame with the "
          "external restriction")
def _umda_rotated(problem: Problem, scenario: Scenario, rng: np.random.Generator) -> UMDAc:
    rotated = RotatedFrame(problem.start, problem.goal, problem.bounds,
                           scenario.planner.waypoints)
    return _encoded_planner(UMDAc, problem, scenario, rng, rotated)


@register("de-rand-1-bin", "Planner C: DE/rand/1/bin on whole paths (planner.coordinates; the "
          "paper's C is cartesian)")
def _de_rand_1_bin(problem: Problem, scenario: Scenario, rng: np.random.Generator) -> DERand1Bin:
    return _encoded_planner(DERand1Bin, problem, scenario, rng)


@register("jade-whole", "Planner D: JADE on whole paths (planner.coordinates; the paper's D is "
          "rotated, with the external restriction)")
def _jade_whole(problem: Problem, scenario: Scenario, rng: np.random.Generator) -> WholePathJADE:
    return _encoded_planner(WholePathJADE, problem, scenario, rng)


__all__ = ["PARAMETERS", "BesadaGA", "DERand1Bin", "Parameter", "UMDAc", "WholePathJADE",
           "dominance_counts", "dominance_matrix", "parameter", "priority_order"]
