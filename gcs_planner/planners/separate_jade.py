"""The paper's planner (Table I): every intermediate waypoint evolves on its own with JADE.

Table I loops over paths j and, inside, waypoints i in ascending order. Waypoint i of path j at
generation t depends only on waypoint i-1 of path j at generation t (its previous neighbour,
SPEC §2.9) and on the i-th waypoints of generation t-1 (parent, donors, ranking, mu^i). So all
paths are processed together, and the pairs (i, t) on one anti-diagonal i + t = tau are
independent: the solver advances a whole anti-diagonal per array operation (``"wavefront"``),
which computes exactly what the plain order does (``"sequential"``, kept for tests) with about
N_w times fewer steps.

Where the problem has a compiled form (gcs_planner.kernels), a whole generation is one compiled
call in the plain order (``engine="numba"``, the default); the numpy schedules above are its
reference and compute the same generations from the same random numbers.
"""

from __future__ import annotations

import functools
import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs_planner.encoding import CartesianFrame, Encoding, RotatedFrame
from gcs_planner.evaluation import (
    F1,
    F2,
    F3,
    F4,
    G1,
    N_CRITERIA,
    Problem,
    evaluate_waypoints,
    turn_violated,
    waypoint_dominates,
)
from gcs_planner.planners.base import Population

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Schedule = Literal["wavefront", "sequential"]
Engine = Literal["numba", "numpy"]

#: JADE constants (SPEC §2.8): adaptation rate c, q of the "q % best", spreads of CR and F.
ADAPTATION_C = 0.1
Q_BEST = 0.20
CR_SIGMA = 0.1
F_SCALE = 0.1


def pick(uniform: FloatArray, n: int) -> IntArray:
    """A uniform integer in 0..n-1 from a uniform float in [0, 1)."""
    out: IntArray = np.minimum((uniform * n).astype(np.int64), n - 1)
    return out


def distinct_donors(u1: FloatArray, u2: FloatArray) -> tuple[IntArray, IntArray]:
    """r1 != j and r2 not in {j, r1}, uniformly, for j = 0..N_p-1 along the last axis, from
    uniform floats ``u1``, ``u2`` in [0, 1) of shape (..., N_p)."""
    n_pop = u1.shape[-1]
    j = np.arange(n_pop)
    r1 = (j + 1 + pick(u1, n_pop - 1)) % n_pop
    lo, hi = np.minimum(j, r1), np.maximum(j, r1)
    r2 = pick(u2, n_pop - 2)
    r2 = r2 + (r2 >= lo)
    r2 = r2 + (r2 >= hi)
    return r1, r2


def jade_parameters(mu_cr: FloatArray, mu_f: FloatArray, normal: FloatArray,
                    uniform: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Table I, line 8 (SPEC §2.8), from pre-drawn variates: CR ~ N(mu_CR, 0.1) clipped to
    [0, 1] as mu_CR + 0.1 ``normal``; F ~ Cauchy(mu_F, 0.1) redrawn while <= 0, then set to 1
    when > 1. "Redrawn while <= 0" is the Cauchy truncated to F > 0, sampled here by its inverse
    CDF from one ``uniform`` in (0, 1], so that the random stream does not depend on mu.
    ``mu_*`` (n,), variates (n, N_p) -> CR, F (n, N_p)."""
    mu_cr, mu_f = mu_cr[:, None], mu_f[:, None]
    cr = np.clip(mu_cr + CR_SIGMA * normal, 0.0, 1.0)
    below = 0.5 + np.arctan(-mu_f / F_SCALE) / np.pi  # P(F <= 0)
    p = below + uniform * (1.0 - below)
    f = mu_f + F_SCALE * np.tan(np.pi * (p - 0.5))
    f = np.maximum(f, np.finfo(np.float64).tiny)
    return cr, np.minimum(f, 1.0)


def best_first(fitness: FloatArray) -> IntArray:
    """Order of waypoints (..., N_p, 8) best first along the N_p axis, for x_qbest: fewest
    violations, then least f2, f1, f3, f4 (the priority levels of §III.B, made total)."""
    keys = (fitness[..., F4], fitness[..., F3], fitness[..., F1], fitness[..., F2],
            fitness[..., G1:].sum(axis=-1))
    order: IntArray = np.lexsort(keys, axis=-1)
    return order


class SeparateJADE:
    """Table I as a steppable solver: each :meth:`step` completes one generation.

    Paths are Cartesian (N_p, N_w, 3) with start and goal; the search runs on the encoded
    intermediate waypoints (N_p, N_w - 2, 3). ``fa_n_waypoints`` is the N_w of eq. (7) when this
    solver plans one leg of a longer path. ``engine`` (default: "numba" where the problem and
    the encoding have a compiled form) chooses the compiled generation or the numpy
    ``schedule``."""

    def __init__(self, problem: Problem, encoding: Encoding, *, n_waypoints: int,
                 population: int, generations: int, rng: np.random.Generator,
                 fa_n_waypoints: int | None = None, schedule: Schedule = "wavefront",
                 engine: Engine | None = None) -> None:
        if population < 4:
            raise ValueError("population must be at least 4")
        affine = _affine(encoding)
        if engine is None:
            engine = "numba" if problem.packed is not None and affine is not None else "numpy"
        if engine == "numba" and (problem.packed is None or affine is None):
            raise ValueError("this problem or encoding has no compiled form")
        self.engine: Engine = engine
        self._affine = affine
        self.problem = problem
        self.encoding = encoding
        self.n_w = n_waypoints
        self.n_int = n_int = n_waypoints - 2
        self.n_pop = population
        self.generations = generations
        self.rng = rng
        self.schedule = schedule
        self.fa_n_w = fa_n_waypoints or n_waypoints
        self.q_count = max(1, round(Q_BEST * population))
        self.mu_cr = np.full(n_int, 0.5)
        self.mu_f = np.full(n_int, 0.5)
        # generation t lives in slot t % ring: a wavefront touches n_int + 1 generations
        self.ring = n_int + 2
        # waypoint-major layouts: [slot, waypoint, path]
        self.encoded = np.empty((self.ring, n_int, population, 3))
        self.points = np.empty((self.ring, n_waypoints, population, 3))
        self.points[:, 0] = problem.start
        self.points[:, -1] = problem.goal
        #: local evaluation of each intermediate waypoint against its predecessor
        self.fitness = np.empty((self.ring, n_int, population, N_CRITERIA))
        # random numbers per generation slot and waypoint index
        shape = (self.ring, n_int, population)
        self.normal, self.uniform = np.empty(shape), np.empty(shape)
        self.r1, self.r2 = np.empty(shape, dtype=np.int64), np.empty(shape, dtype=np.int64)
        self.q_pick = np.empty(shape, dtype=np.int64)
        self.forced = np.empty(shape, dtype=np.int64)
        self.cross = np.empty((*shape, 3))
        #: whether waypoint i of path j moved at the generation of the slot
        self.won = np.zeros(shape, dtype=bool)
        self.tau = 0
        self.completed = 0
        self.is_last = np.arange(n_int) == n_int - 1

    def initialize(self) -> Population:
        """Uniform initial paths in the waypoint boxes (Table I, line 2)."""
        lo, hi = self.encoding.lower, self.encoding.upper
        return self.start_from(lo + (hi - lo) * self.rng.random((self.n_pop, self.n_int, 3)))

    def start_from(self, encoded: FloatArray) -> Population:
        """Generation 0 from encoded intermediate waypoints (N_p, N_w - 2, 3), each waypoint
        evaluated against its predecessor."""
        self.encoded[0] = encoded.transpose(1, 0, 2)
        self.points[0, 1:-1] = self.encoding.decode(self.encoded[0])
        self.fitness[0] = evaluate_waypoints(
            self.problem, self.points[0, :-2],
            self.points[0, 1:-1], last=self.is_last, n_waypoints=self.fa_n_w)
        self.won[0] = False
        self.tau = self.completed = 0
        return self.population(0)

    def step(self) -> Population:
        """Complete the next generation (Table I, lines 4-31) and return its population."""
        target = self.completed + 1
        if target > self.generations:
            raise RuntimeError("all generations have run")
        if self.engine == "numba":
            return self._compiled_step()
        if self.schedule == "sequential":
            for i in range(self.n_int):
                self._advance(np.array([i]), np.array([target]))
        else:
            while self.tau < target + self.n_int - 1:
                self.tau += 1
                first = max(1, self.tau - self.n_int + 1)
                t = np.arange(first, min(self.generations, self.tau) + 1)
                self._advance(self.tau - t, t)
        self.completed = target
        return self.population(target)

    def _compiled_step(self) -> Population:
        """The next generation in one compiled call (kernels.jade_generation), on slot 0, from
        the random numbers :meth:`_draw` draws."""
        from gcs_planner.kernels import jade_generation, population_metrics

        assert self._affine is not None and self.problem.packed is not None
        normal = self.rng.standard_normal((self.n_int, self.n_pop))
        uniform = self.rng.random((8, self.n_int, self.n_pop))
        to_cartesian, origin = self._affine
        jade_generation(*self.problem.packed, self.encoded[0], self.points[0], self.fitness[0],
                        self.won[0], self.mu_cr, self.mu_f, normal, uniform,
                        self._lower, self._upper, to_cartesian, origin, self.q_count,
                        self.fa_n_w)
        self.completed += 1
        paths, metrics = population_metrics(self.points[0], self.fitness[0],
                                            math.cos(self.problem.max_turn_rad))
        return Population(paths, metrics)

    def _draw(self, t: int) -> None:
        """Draw generation t's random numbers for every waypoint index when the generation
        begins, in a fixed order; none of them depends on the state, so both schedules consume
        the stream alike."""
        n_pop, n_int, rng, slot = self.n_pop, self.n_int, self.rng, t % self.ring
        self.normal[slot] = rng.standard_normal((n_int, n_pop))
        u = rng.random((8, n_int, n_pop))
        self.uniform[slot] = 1.0 - u[0]  # in (0, 1]
        self.r1[slot], self.r2[slot] = distinct_donors(u[1], u[2])
        self.q_pick[slot] = pick(u[3], self.q_count)
        self.forced[slot] = pick(u[4], 3)  # m_rand of line 14
        self.cross[slot] = u[5:].transpose(1, 2, 0)

    def _advance(self, index: IntArray, generation: IntArray) -> None:
        """Evolve waypoint ``index[a]`` of every path to generation ``generation[a]``, for all a
        at once; each needs waypoint index-1 at that generation and index at the one before."""
        n_pop = self.n_pop
        for t in generation[index == 0]:  # a generation begins
            self._draw(int(t))
        rows = np.arange(len(index))[:, None]
        pop = np.arange(n_pop)[None, :]
        after = index + 1  # position of waypoint index in the path
        now, before = generation % self.ring, (generation - 1) % self.ring
        # CR and F of line 8 use mu^i as it is now, after waypoint i of generation t-1
        cr, f = jade_parameters(self.mu_cr[index], self.mu_f[index], self.normal[now, index],
                                self.uniform[now, index])
        r1, r2 = self.r1[now, index], self.r2[now, index]
        q_pick, forced, cross = self.q_pick[now, index], self.forced[now, index], self.cross[
            now, index]
        x = self.encoded[before, index]  # (a, N_p, 3)
        order = best_first(self.fitness[before, index])
        x_qbest = x[rows, order[rows, q_pick]]
        fi = f[..., None]
        v = x + fi * (x_qbest - x) + fi * (x[rows, r1] - x[rows, r2])  # line 12
        lo = self.encoding.lower[index][:, None, :]
        hi = self.encoding.upper[index][:, None, :]
        v = np.where(v < lo, (lo + x) / 2, v)
        v = np.where(v > hi, (hi + x) / 2, v)
        take = cross < cr[..., None]  # lines 13-20
        take[rows, pop, forced] = True
        u = np.where(take, v, x)
        u_cart = self.encoding.decode(u)
        previous = self.points[now, index]  # waypoint i-1 at generation t
        parent = self.points[before, after]
        # SPEC §2.9: the parent is scored against its new previous neighbour; where that did not
        # move since the parent was last scored (always so for the first waypoint), the stored
        # score is that score already, so only the parents behind a moved neighbour are scored
        parent_fit = self.fitness[before, index]
        stale = np.zeros((len(index), n_pop), dtype=bool)
        inner = index > 0
        stale[inner] = self.won[now[inner], index[inner] - 1]
        counts = stale.sum(axis=1)
        width = int(counts.max())
        which = np.argsort(~stale, axis=1, kind="stable")[:, :width]  # stale parents first
        both = evaluate_waypoints(
            self.problem, np.concatenate([previous, previous[rows, which]], axis=1),
            np.concatenate([u_cart, parent[rows, which]], axis=1), last=self.is_last[index],
            n_waypoints=self.fa_n_w)
        child_fit = both[:, :n_pop]
        if width:
            valid = np.arange(width) < counts[:, None]
            g_idx, k_idx = np.nonzero(valid)
            parent_fit[g_idx, which[g_idx, k_idx]] = both[g_idx, n_pop + k_idx]
        # line 21; an offspring on its parent's very spot scores the same in exact arithmetic,
        # so neither dominates (rounding in differently shaped batches must not decide it)
        won = waypoint_dominates(child_fit, parent_fit) & np.any(u_cart != parent, axis=-1)
        self.won[now, index] = won
        keep = won[..., None]
        self.encoded[now, index] = np.where(keep, u, x)
        self.points[now, after] = np.where(keep, u_cart, parent)
        self.fitness[now, index] = np.where(keep, child_fit, parent_fit)
        wins = won.sum(axis=1)
        moved = wins > 0  # lines 29-30; no update without a successful offspring
        if moved.any():
            c = ADAPTATION_C
            i = index[moved]
            w = won[moved]
            mean_cr = (cr[moved] * w).sum(axis=1) / wins[moved]
            fw = f[moved] * w
            lehmer_f = (fw * f[moved]).sum(axis=1) / fw.sum(axis=1)  # eq. (24)
            self.mu_cr[i] = (1 - c) * self.mu_cr[i] + c * mean_cr
            self.mu_f[i] = (1 - c) * self.mu_f[i] + c * lehmer_f

    @property
    def _lower(self) -> FloatArray:
        return np.ascontiguousarray(self.encoding.lower, dtype=np.float64)

    @property
    def _upper(self) -> FloatArray:
        return np.ascontiguousarray(self.encoding.upper, dtype=np.float64)

    def encoded_generation(self, generation: int) -> FloatArray:
        """The encoded intermediate waypoints (N_w - 2, N_p, 3) of ``generation``: the one
        just completed (the numpy schedules keep the last few)."""
        out: FloatArray = self.encoded[0 if self.engine == "numba" else generation % self.ring]
        return out

    def population(self, generation: int) -> Population:
        """Generation ``generation``'s paths with their global evaluation. f2, f3, f4, g2, g3
        and g4 are the sums of the waypoints' local values (each against its predecessor in the
        same path, so the sums are the global functions); f1 and g1 need the true successors."""
        slot = 0 if self.engine == "numba" else generation % self.ring
        paths = self.points[slot].transpose(1, 0, 2).copy()
        metrics = self.fitness[slot].sum(axis=0)
        seg = paths[:, 1:] - paths[:, :-1]
        metrics[:, F1] = np.linalg.norm(seg, axis=-1).sum(axis=1) / np.linalg.norm(
            self.problem.goal - self.problem.start)
        metrics[:, G1] = turn_violated(seg[:, :-1], seg[:, 1:], self.problem.max_turn_rad).sum(
            axis=1)
        return Population(paths, metrics)


def _affine(encoding: Encoding) -> tuple[FloatArray, FloatArray] | None:
    """(M, origin) with decode(e) = e @ M + origin, for the encodings the compiled generation
    knows (the rotated frame, the Cartesian box); None for others."""
    if isinstance(encoding, RotatedFrame):
        return (np.ascontiguousarray(encoding._to_cartesian, dtype=np.float64),
                np.ascontiguousarray(encoding.origin, dtype=np.float64))
    if isinstance(encoding, CartesianFrame):
        return np.eye(3), np.zeros(3)
    return None


def warm_up() -> tuple[float, str]:
    """Compile the kernels (gcs_planner.kernels) for the argument types the planners use (one
    set for every terrain kind), or load them from numba's cache; returns (seconds, the cache
    directory, empty when the kernels are off). ``gcs-planner warmup`` runs it after an
    install; a plan does it on first use otherwise."""
    import time

    from gcs_planner.evaluation import Preferences, evaluate_paths, kernels_enabled, select_final
    from gcs_planner.scenario import Scenario

    t0 = time.perf_counter()
    if not kernels_enabled():
        return time.perf_counter() - t0, ""
    from gcs_planner import kernels

    problem = Problem.from_scenario(Scenario.from_dict({
        "bounds": {"x": [0, 4], "y": [0, 4]}, "terrain": {"kind": "flat", "height": 0.0},
        "start": [0.5, 0.5], "goal": [3.5, 3.5], "missiles": [{"at": [2.0, 2.0]}],
        "radars": [{"at": [2.0, 2.0]}]}))
    if problem.packed is None:
        return time.perf_counter() - t0, ""
    frame = RotatedFrame(problem.start, problem.goal, problem.bounds, 4)
    jade = SeparateJADE(problem, frame, n_waypoints=4, population=4, generations=1,
                        rng=np.random.default_rng(0))
    pop = jade.initialize()  # the local functions
    jade.step()  # a generation
    metrics = evaluate_paths(problem, pop.paths)  # the global functions
    select_final(metrics, Preferences())  # the selection of a kept path
    kernels.dominance_counts(metrics)  # the whole-path planners' ranking
    cache = getattr(getattr(kernels.global_batch, "_cache", None), "cache_path", "")
    return time.perf_counter() - t0, str(cache)


@functools.cache
def load_kernels() -> float:
    """:func:`warm_up` once per process; the seconds it took. :func:`gcs_planner.plan` calls it
    before its clock starts, so that neither a plan's ``elapsed_s`` nor its time budget pays for
    loading numba and the kernels (once per process; the compilation too when the cache is
    cold)."""
    return warm_up()[0]
