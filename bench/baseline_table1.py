"""A plain transcription of Table I, the speed baseline for bench/plan_speed.py.

Loops exactly as the pseudo code does: for each path j, for each waypoint i, draw CR and F, pick
x_qbest, x_r1, x_r2, mutate, cross over, evaluate parent and offspring against their common
previous neighbour with the local functions (eqs. 15-23, written out directly from the paper),
and keep the survivor. numpy is used only within one waypoint's evaluation (over its dividing
points and the threats). It shares no code with the library's planner but the scenario loading,
the terrain and the final selection rule; its seeded stream differs, so its paths are not the
library's, only its cost and its quality class are comparable.
"""

from __future__ import annotations

import math
import time

import numpy as np

from gcs_planner.evaluation import Preferences, Problem, evaluate_paths, meets, select_final
from gcs_planner.scenario import Scenario


def local(problem: Problem, prev: np.ndarray, cur: np.ndarray, last: bool,
          n_w: int) -> list[float]:
    """[f1, f2, f3, f4, g1, g2, g3, g4] of one waypoint, eqs. (15)-(23)."""
    goal, nd = problem.goal, problem.n_dividing
    f1 = (np.linalg.norm(cur - prev) + np.linalg.norm(goal - cur)) / np.linalg.norm(goal - prev)
    segments = [(prev, cur)] + ([(cur, goal)] if last else [])
    f2 = f3 = 0.0
    g2 = g3 = 0
    for s, (a, b) in enumerate(segments):
        j = np.arange(1, nd + 1)[:, None] / nd
        pts = a + j * (b - a)
        pts[-1] = b
        w = problem.threat_vertical_weight
        d = np.sqrt(((pts[:, None, :2] - problem.threat_centre[None, :, :2]) ** 2).sum(-1)
                    + w * (pts[:, None, 2] - problem.threat_centre[None, :, 2]) ** 2)
        r = problem.threat_radius
        m = problem.n_missiles
        inside = d <= r
        pk = np.where(inside[:, :m], r[:m] ** 4 / (r[:m] ** 4 + d[:, :m] ** 4), 0.0)
        delta4 = problem.threat_numerator[m:]
        rd = np.where(inside[:, m:], delta4 / np.maximum(d[:, m:] ** 4, 1e-24), 0.0)
        f2 += float(pk.sum())
        f3 += float(rd.sum())
        ground = problem.terrain.height_clamped(pts[:, 0], pts[:, 1])
        below = pts[:, 2] <= ground
        if s == 1:
            below[-1] = False
        g3 += int(below.sum())
        h = math.hypot(*(b - a)[:2])
        dz = float(b[2] - a[2])
        g2 += int(dz < problem.slope_lo * h or dz > problem.slope_hi * h)
    fa = max(0.0, float(cur[2] - problem.terrain.height_at(cur[0], cur[1]))) / n_w
    if last:
        fa += max(0.0, float(goal[2] - problem.terrain.height_at(goal[0], goal[1]))) / n_w
    u, v = (cur - prev)[:2], (goal - cur)[:2]
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    turn = math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv)))) if nu * nv > 0 else math.pi
    g1 = int(turn > problem.max_turn_rad)
    out = cur[:2]
    b = problem.bounds
    g4 = int(not (b[0, 0] <= out[0] <= b[0, 1] and b[1, 0] <= out[1] <= b[1, 1]))
    return [f1, f2, f3, fa, g1, g2, g3, g4]


def dominates(a: list[float], b: list[float]) -> bool:
    def pareto(x: list[float], y: list[float]) -> bool:
        return all(p <= q for p, q in zip(x, y, strict=True)) and any(
            p < q for p, q in zip(x, y, strict=True))

    a_ok, b_ok = sum(a[4:]) == 0, sum(b[4:]) == 0
    if a_ok and b_ok:
        if pareto(a[:2], b[:2]):
            return True
        return not pareto(b[:2], a[:2]) and pareto(a[2:4], b[2:4])
    if a_ok:
        return True
    return not b_ok and pareto(a[4:], b[4:])


def run(scenario: Scenario, rng: np.random.Generator) -> tuple[bool, float]:
    """One run of Table I; returns (success, elapsed seconds)."""
    t0 = time.perf_counter()
    s = scenario.planner
    problem = Problem.from_scenario(scenario)
    n_w, n_p = s.waypoints, s.population
    start, goal = problem.start, problem.goal
    phi = math.atan2(goal[1] - start[1], goal[0] - start[0])
    length = math.hypot(goal[0] - start[0], goal[1] - start[1])
    c, si = math.cos(phi), math.sin(phi)
    corners = [(x, y) for x in problem.bounds[0] for y in problem.bounds[1]]
    width = max(abs(-(x - start[0]) * si + (y - start[1]) * c) for x, y in corners)
    n_int = n_w - 2
    lo = np.array([[k * length / n_int, -width, problem.bounds[2, 0]] for k in range(n_int)])
    hi = np.array([[(k + 1) * length / n_int, width, problem.bounds[2, 1]]
                   for k in range(n_int)])

    def decode(e: np.ndarray) -> np.ndarray:  # eq. (25)
        return np.array([start[0] + c * e[0] - si * e[1], start[1] + si * e[0] + c * e[1], e[2]])

    enc = lo + (hi - lo) * rng.random((n_p, n_int, 3))
    cart = np.empty((n_p, n_w, 3))
    cart[:, 0], cart[:, -1] = start, goal
    fit = [[None] * n_int for _ in range(n_p)]
    for j in range(n_p):
        for i in range(n_int):
            cart[j, i + 1] = decode(enc[j, i])
            fit[j][i] = local(problem, cart[j, i], cart[j, i + 1], i == n_int - 1, n_w)
    mu_cr, mu_f = np.full(n_int, 0.5), np.full(n_int, 0.5)
    best_path, best = None, None
    prefs = Preferences.from_scenario(scenario)
    for _ in range(s.generations):
        s_cr: list[list[float]] = [[] for _ in range(n_int)]
        s_f: list[list[float]] = [[] for _ in range(n_int)]
        old = enc.copy()
        old_fit = [row[:] for row in fit]
        for j in range(n_p):
            for i in range(n_int):
                cr = min(1.0, max(0.0, rng.normal(mu_cr[i], 0.1)))
                f = 0.0
                while f <= 0:
                    f = mu_f[i] + 0.1 * rng.standard_cauchy()
                f = min(f, 1.0)
                order = sorted(range(n_p), key=lambda k, i=i: (
                    sum(old_fit[k][i][4:]), old_fit[k][i][1], old_fit[k][i][0]))
                q = old[order[rng.integers(max(1, round(0.2 * n_p)))], i]
                r1 = rng.choice([k for k in range(n_p) if k != j])
                r2 = rng.choice([k for k in range(n_p) if k not in (j, r1)])
                x = old[j, i]
                v = x + f * (q - x) + f * (old[r1, i] - old[r2, i])
                v = np.where(v < lo[i], (lo[i] + x) / 2, np.where(v > hi[i], (hi[i] + x) / 2, v))
                m_rand = rng.integers(3)
                u = np.array([v[m] if m == m_rand or rng.random() < cr else x[m]
                              for m in range(3)])
                prev = cart[j, i]
                parent = local(problem, prev, cart[j, i + 1], i == n_int - 1, n_w)
                cand = decode(u)
                child = local(problem, prev, cand, i == n_int - 1, n_w)
                if dominates(child, parent):
                    enc[j, i], cart[j, i + 1], fit[j][i] = u, cand, child
                    s_cr[i].append(cr)
                    s_f[i].append(f)
                else:
                    fit[j][i] = parent
        for i in range(n_int):
            if s_cr[i]:
                mu_cr[i] = 0.9 * mu_cr[i] + 0.1 * float(np.mean(s_cr[i]))
                mu_f[i] = 0.9 * mu_f[i] + 0.1 * sum(x * x for x in s_f[i]) / sum(s_f[i])
        metrics = evaluate_paths(problem, cart)
        if best is None:
            k = select_final(metrics, prefs)
            best_path, best = cart[k].copy(), metrics[k]
        else:
            k = select_final(np.vstack([best[None], metrics]), prefs)
            if k > 0:
                best_path, best = cart[k - 1].copy(), metrics[k - 1]
    assert best is not None and best_path is not None
    success = bool(meets(best, prefs)[2])
    return success, time.perf_counter() - t0
