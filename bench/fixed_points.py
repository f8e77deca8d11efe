"""Intermediate fixed points and the free-space analysis: success with and without automatic
IFs, walls that are unions of many zones, and the reasons given where no path can be flown.

    python bench/fixed_points.py                    # the acceptance figures, 25 seeds each
    python bench/fixed_points.py --seeds 5          # quicker
    python bench/fixed_points.py --only walls       # one part: crowded, paper, walls, reasons
    python bench/fixed_points.py --write-scenarios scenarios   # rebuild the example scenarios
    python bench/fixed_points.py --figure docs/fixed-points.png

- crowded: scenarios/crowded-start.json and crowded-goal.json with seeds 0..N-1, once with
  automatic IFs (the default) and once with ``auto_fixed_points: false``: the runs that meet
  every constraint and preference (SPEC §2.12; the turn at the IF counts like any other).
- paper: the five paper scenarios: whether an IF is inserted, and the success rates with and
  without automatic IFs (identical when none is inserted: the same single-leg plan runs).
- walls: the scenarios whose walls are unions of many zones (wall-*.json): the IFs placed, and
  for separate-jade and separate-jade-plus the successful and the flyable runs (success and the
  dense check), with and without automatic IFs, and the median plan time.
- reasons: obstructions() on every committed scenario (none may be given where a path can be
  flown) and on the unflyable ones (enclosed-goal, start-in-zone): its median time, and the
  plan's time and first unflyable reason with each planner.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs_planner.evaluation import Problem  # noqa: E402
from gcs_planner.fixed_points import (  # noqa: E402
    FreeSpace,
    obstructions,
    plan_route,
    shortest_free_path,
)
from gcs_planner.paper_scenarios import format_document  # noqa: E402
from gcs_planner.planners import plan  # noqa: E402
from gcs_planner.scenario import Scenario, load_scenario  # noqa: E402

PAPER = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120"]
CROWDED = ["crowded-start", "crowded-goal"]
WALLS = ["wall-cup-start", "wall-ring-goal", "wall-both-ends"]
UNFLYABLE = ["enclosed-goal", "start-in-zone"]
PLANNERS = ["separate-jade", "separate-jade-plus"]


def cup(centre: list[float], toward: list[float], *, radius: float = 1.2, span_deg: float = 90.0,
        spacing: float = 0.3) -> list[list[float]]:
    """Zone centres on an arc of ``radius`` around ``centre``, +-``span_deg`` about the direction
    to ``toward``, ``spacing`` apart along the arc (at most): a wall on that side, open behind."""
    angle = math.atan2(toward[1] - centre[1], toward[0] - centre[0])
    span = math.radians(span_deg)
    n = math.ceil(2 * span * radius / spacing) + 1
    return [[round(centre[0] + radius * math.cos(angle - span + 2 * span * k / (n - 1)), 4),
             round(centre[1] + radius * math.sin(angle - span + 2 * span * k / (n - 1)), 4)]
            for k in range(n)]


def example_scenarios() -> dict[str, dict[str, Any]]:
    """The example scenarios of docs/fixed-points.md."""
    def common(name: str) -> dict[str, Any]:
        return {"version": 1, "name": name, "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
                "terrain": {"kind": "shekel"}}

    planner = {"algorithm": "separate-jade", "coordinates": "rotated", "waypoints": 15,
               "dividing_points": 6, "population": 10, "generations": 100, "seed": 1,
               "auto_fixed_points": True}
    wall = {"radius": 0.25, "shape": "cylinder"}
    start, goal = [2.5, 2.5], [9.6, 9.6]
    crowded_start = {**common("crowded-start"), "start": start, "goal": goal,
                     "missiles": [{"at": c, **wall} for c in cup(start, goal)],
                     "planner": planner}
    start, goal = [0.5, 0.5], [7.5, 7.5]
    crowded_goal = {**common("crowded-goal"), "start": start, "goal": goal,
                    "missiles": [{"at": c, **wall} for c in cup(goal, start)],
                    "planner": planner}
    paper = json.loads((ROOT / "scenarios" / "paper-15.json").read_text(encoding="utf-8"))
    vias = {**common("vias"), "start": [0.5, 0.5], "goal": [9.6, 9.6],
            "missiles": paper["missiles"], "radars": paper["radars"],
            "vias": [[5.0, 2.5], [6.0, 6.0, 0.6]], "planner": planner}
    return {"crowded-start": crowded_start, "crowded-goal": crowded_goal, "vias": vias}


def stacks(centres: list[list[float]], terrain: Any, *, radius: float, spacing: float,
           top: float, base: float = 0.1) -> list[dict[str, Any]]:
    """Balls of ``radius`` stacked ``spacing`` apart on each of ``centres``, from ``base`` above
    the terrain there until one reaches above ``top``: a wall up to the ceiling that no single
    ball spans (each is 2 radius tall), only their union."""
    out = []
    for x, y in centres:
        z = terrain.height_at(x, y) + base
        while True:
            out.append({"at": [x, y, round(z, 4)], "radius": radius})
            if z + radius > top + spacing / 2:
                break
            z += spacing
    return out


def ring(centre: list[float], *, radius: float, spacing: float, gap_deg: float | None = None,
         gap: int = 0) -> list[list[float]]:
    """Centres on a full circle of ``radius`` round ``centre``, about ``spacing`` apart; the
    ``gap`` centres nearest the direction ``gap_deg`` (counter-clockwise from +x) left out."""
    n = math.ceil(2 * math.pi * radius / spacing)
    angles = 2 * math.pi * np.arange(n) / n
    if gap_deg is not None:
        facing = math.radians(gap_deg)
        off = np.abs((angles - facing + math.pi) % (2 * math.pi) - math.pi)
        angles = angles[np.argsort(off)[gap:]]
        angles.sort()
    return [[round(centre[0] + radius * math.cos(a), 4), round(centre[1] + radius * math.sin(a), 4)]
            for a in angles]


def wall_scenarios() -> dict[str, dict[str, Any]]:
    """Walls that are unions of many kill zones (docs/fixed-points.md): a cup of stacked balls
    round the start, a ring of overlapping cylinders round the goal with a gap behind it, both at
    once (the ring's gap 120 deg off the goal -> start direction, so that the detour stays
    within the path length preference), a goal enclosed with no way out, and a start inside a
    zone."""
    from gcs_planner.scenario import ShekelTerrain
    from gcs_planner.terrain import terrain_from_spec

    terrain = terrain_from_spec(ShekelTerrain())
    base = {"version": 1, "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
            "terrain": {"kind": "shekel"}}
    planner = {"waypoints": 15, "dividing_points": 6, "population": 10, "generations": 100,
               "seed": 1}
    ball = {"radius": 0.3, "spacing": 0.4, "top": 1.5}
    docs: dict[str, dict[str, Any]] = {}
    start, goal = [2.5, 2.5], [9.0, 9.0]
    docs["wall-cup-start"] = {
        **base, "name": "wall-cup-start", "start": start, "goal": goal,
        "missiles": stacks(cup(start, goal, spacing=0.3), terrain, **ball), "planner": planner}
    start, goal = [1.0, 1.0], [7.5, 7.5]
    docs["wall-ring-goal"] = {
        **base, "name": "wall-ring-goal", "start": start, "goal": goal,
        "missiles": [{"at": c, "radius": 0.25, "shape": "cylinder"} for c in
                     ring(goal, radius=1.2, spacing=0.3, gap_deg=45, gap=3)],
        "planner": planner}
    start, goal = [1.5, 1.5], [8.5, 8.5]
    docs["wall-both-ends"] = {
        **base, "name": "wall-both-ends", "start": start, "goal": goal,
        "missiles": stacks(cup(start, goal, radius=1.0, spacing=0.3), terrain, **ball)
        + [{"at": c, "radius": 0.25, "shape": "cylinder"} for c in
           ring(goal, radius=1.0, spacing=0.3, gap_deg=225 + 120, gap=3)],
        "planner": planner}
    start, goal = [1.0, 1.0], [7.5, 7.5]
    docs["enclosed-goal"] = {
        **base, "name": "enclosed-goal", "start": start, "goal": goal,
        "missiles": stacks(ring(goal, radius=1.2, spacing=0.3), terrain,
                           **ball), "planner": planner}
    paper = json.loads((ROOT / "scenarios" / "paper-30.json").read_text(encoding="utf-8"))
    inside = paper["missiles"][4]["at"]
    docs["start-in-zone"] = {
        **base, "name": "start-in-zone", "start": [inside[0] + 0.1, inside[1]],
        "goal": [9.6, 9.6], "missiles": paper["missiles"], "radars": paper["radars"],
        "planner": planner}
    return docs


def write_scenarios(directory: Path) -> None:
    for name, doc in {**example_scenarios(), **wall_scenarios()}.items():
        Scenario.from_dict(doc)  # valid
        path = directory / f"{name}.json"
        path.write_text(format_document(doc) + "\n", encoding="utf-8")
        print(f"wrote {path}")


def successes(scenario: Scenario, seeds: int, *, auto: bool) -> tuple[int, int, float]:
    """(successes, automatic IFs inserted, seconds per run) over seeds 0..seeds-1."""
    data = scenario.model_dump(mode="json")
    data["planner"]["auto_fixed_points"] = auto
    base = Scenario.from_dict(data)
    ok = 0
    t0 = time.perf_counter()
    for seed in range(seeds):
        result = plan(base.with_planner(seed=seed))
        ok += result.success
    problem = Problem.from_scenario(base)
    inserted = sum(plan_route(base, problem).automatic)
    return ok, inserted, (time.perf_counter() - t0) / seeds


def crowded(seeds: int) -> bool:
    failed = False
    print(f"crowded scenarios, seeds 0..{seeds - 1}: successes with automatic IF / without")
    for name in CROWDED:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        with_if, inserted, per_run = successes(scenario, seeds, auto=True)
        without, _, _ = successes(scenario, seeds, auto=False)
        route = plan_route(scenario, Problem.from_scenario(scenario))
        where = np.round(route.fixed_points[:, :2], 2).tolist()
        print(f"  {name:14s} with IF {with_if:3d}/{seeds}   without {without:3d}/{seeds}   "
              f"IFs {inserted} at {where}   {per_run:.2f} s/run")
        failed |= with_if < math.ceil(0.96 * seeds) or without > 0
    return failed


def paper(seeds: int) -> bool:
    failed = False
    print(f"paper scenarios, seeds 0..{seeds - 1}: IF inserted? successes with / without")
    for name in PAPER:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        with_if, inserted, per_run = successes(scenario, seeds, auto=True)
        without, _, _ = successes(scenario, seeds, auto=False)
        print(f"  {name:14s} IF inserted: {'yes' if inserted else 'no ':3s}  "
              f"with {with_if:3d}/{seeds}   without {without:3d}/{seeds}   {per_run:.2f} s/run")
        failed |= bool(inserted) or with_if < without
    return failed


def flyable(result: Any) -> bool:
    """The result's ``flyable`` (SPEC §3), or success and the dense check where a result does
    not carry it."""
    if getattr(result, "flyable", None) is not None:
        return bool(result.flyable)
    return bool(result.success and result.verification["collision_free"])


def outcomes(scenario: Scenario, seeds: int, *, algorithm: str, auto: bool
             ) -> tuple[int, int, float]:
    """(successes, flyable runs, median seconds per plan) over seeds 0..seeds-1."""
    data = scenario.model_dump(mode="json")
    data["planner"].update(auto_fixed_points=auto, algorithm=algorithm)
    base = Scenario.from_dict(data)
    ok = fly = 0
    times = []
    for seed in range(seeds):
        t0 = time.perf_counter()
        result = plan(base.with_planner(seed=seed))
        times.append(time.perf_counter() - t0)
        ok += result.success
        fly += flyable(result)
    return ok, fly, float(np.median(times))


def one_zone_at_a_time(scenario: Scenario, problem: Problem) -> FreeSpace:
    """The blocked columns as detection saw them before SPEC §2.13 took the union: a column
    blocked only where one zone alone (with the terrain) leaves it no usable altitude."""
    from gcs_planner.fixed_points.columns import KillZones, Raster, zone_spans

    union = FreeSpace.of(scenario, problem)
    ny, nx = union.blocked.shape
    raster = Raster(union.x0, union.y0, union.dx, union.dy, nx, ny)
    spans = zone_spans(raster, KillZones.of(scenario, problem))
    xy = raster.nodes_xy(spans.cell)
    floor = problem.terrain.height(xy[:, 0], xy[:, 1]) + scenario.limits.clearance.terrain
    alone = (spans.lo < floor) & (spans.hi > problem.bounds[2, 1])
    blocked = np.zeros(raster.size, dtype=bool)
    blocked[spans.cell[alone]] = True
    return FreeSpace(union.x0, union.y0, union.dx, union.dy, blocked.reshape(ny, nx))


def walls(seeds: int) -> bool:
    from gcs_planner.fixed_points import is_crowded

    failed = False
    print(f"walls of many zones, seeds 0..{seeds - 1}: detection (blocked columns and crowded "
          "ends by the union of zones / one zone at a time); success / flyable with automatic "
          "IFs, without; median plan time")
    for name in WALLS:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        problem = Problem.from_scenario(scenario)
        route = plan_route(scenario, problem)
        where = np.round(route.fixed_points[:, :2], 2).tolist()
        a, b = problem.start, problem.goal
        seen = []
        for space in (FreeSpace.of(scenario, problem), one_zone_at_a_time(scenario, problem)):
            ends = [end for end, crowded in (("start", is_crowded(space, a, b)),
                                             ("goal", is_crowded(space, b, a))) if crowded]
            seen.append(f"{int(space.blocked.sum())} columns, crowded {'+'.join(ends) or '-'}")
        print(f"  {name:15s} {len(scenario.missiles)} zones: {seen[0]} / {seen[1]}; IFs at "
              f"{where}, reasons {list(route.obstructions)}")
        failed |= not route.fixed_points.size or bool(route.obstructions)
        for algorithm in PLANNERS:
            ok, fly, median = outcomes(scenario, seeds, algorithm=algorithm, auto=True)
            ok_off, fly_off, _ = outcomes(scenario, seeds, algorithm=algorithm, auto=False)
            print(f"    {algorithm:19s} with IF {ok:3d} / {fly:3d} of {seeds}   "
                  f"without {ok_off:3d} / {fly_off:3d}   {median:.2f} s/plan")
            if algorithm == "separate-jade-plus":
                failed |= fly < math.ceil(0.96 * seeds)
    return failed


def median_time(call: Any, repeats: int = 21) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def reasons(seeds: int) -> bool:
    failed = False
    names = sorted(p.stem for p in (ROOT / "scenarios").glob("*.json"))
    print("obstructions() on every committed scenario: reasons, median time (ratio to "
          "Problem.from_scenario of the same scenario)")
    for name in names:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        problem = Problem.from_scenario(scenario)
        found = obstructions(scenario, problem)
        spent = median_time(lambda s=scenario, p=problem: obstructions(s, p))
        baseline = median_time(lambda s=scenario: Problem.from_scenario(s))
        shown = "; ".join(found) if found else "-"
        if len(shown) > 110:
            shown = shown[:107] + "..."
        print(f"  {name:15s} {spent * 1e3:7.1f} ms ({spent / baseline:5.1f} x)  {shown}")
        failed |= bool(found) != (name in UNFLYABLE) or spent > 0.5
    print(f"unflyable scenarios, seeds 0..{seeds - 1}: median plan time and the result's first "
          "unflyable reason")
    for name in UNFLYABLE:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        for algorithm in PLANNERS:
            times, first = [], None
            for seed in range(seeds):
                t0 = time.perf_counter()
                result = plan(scenario.with_planner(seed=seed, algorithm=algorithm))
                times.append(time.perf_counter() - t0)
                listed = getattr(result, "unflyable_reasons", None) or []
                first = listed[0] if listed else None
            median = float(np.median(times))
            shown = first if first is None or len(first) <= 70 else first[:67] + "..."
            print(f"  {name:15s} {algorithm:19s} {median:.2f} s/plan   {shown}")
            failed |= algorithm == "separate-jade-plus" and median > 0.5
    return failed


PARTS = {"crowded": crowded, "paper": paper, "walls": walls, "reasons": reasons}


def bench(seeds: int, only: list[str] | None = None) -> int:
    import os

    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    failed = False
    for name, part in PARTS.items():
        if only is None or name in only:
            failed |= part(seeds)
    return 1 if failed else 0


def figure(path: Path) -> None:
    """Both crowded scenarios: zones, the shortest free path, the IF with its heading, and the
    planned path of seed 0 (top view, terrain contours)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4))
    for ax, name in zip(axes, CROWDED, strict=True):
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.json")
        problem = Problem.from_scenario(scenario)
        xs = np.linspace(0, 10, 101)
        gx, gy = np.meshgrid(xs, xs)
        ax.contour(gx, gy, problem.terrain.height(gx, gy), levels=8, colors="0.8",
                   linewidths=0.6)
        for m in scenario.missiles:
            ax.add_patch(plt.Circle((m.at[0], m.at[1]), m.radius, color="tab:red", alpha=0.35,
                                    lw=0))
        space = FreeSpace.of(scenario, problem)
        detour = shortest_free_path(space, problem.start, problem.goal)
        if detour is not None:
            ax.plot(*detour.vertices.T, "k:", lw=1, label="shortest free path")
        a, g = problem.start[:2], problem.goal[:2]
        u = (g - a) / np.hypot(*(g - a))
        end = a if name == "crowded-start" else g
        sign = 1 if name == "crowded-start" else -1
        for turn in (-90, 90):  # the +-90 deg half-plane every way out must stay in
            c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
            w = sign * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1]])
            ax.plot(*np.array([end, end + 1.8 * w]).T, color="0.5", lw=0.8, ls="--",
                    label="+-90 deg of start -> goal" if turn > 0 else None)
        off = dict(scenario.model_dump(mode="json"))
        off["planner"]["auto_fixed_points"] = False
        straight = plan(Scenario.from_dict(off).with_planner(seed=0))
        ax.plot(*np.array(straight.path)[:, :2].T, ".-", color="tab:gray", lw=1, ms=4,
                label=f"without IF ({'success' if straight.success else 'fails'})")
        result = plan(scenario.with_planner(seed=0))
        path_xy = np.array(result.path)[:, :2]
        ax.plot(*path_xy.T, ".-", color="tab:blue", lw=1.4, ms=5,
                label=f"with IF ({'success' if result.success else 'fails'})")
        route = plan_route(scenario, problem)
        for p, h in zip(route.fixed_points, route.headings[1:-1], strict=True):
            ax.plot(p[0], p[1], "*", color="tab:orange", ms=15, mec="k", label="IF")
            ax.annotate("", xy=(p[0] + 0.6 * h[0], p[1] + 0.6 * h[1]), xytext=(p[0], p[1]),
                        arrowprops={"arrowstyle": "->", "color": "tab:orange", "lw": 1.5})
        ax.plot(*a, "o", color="tab:green", ms=8, mec="k", label="start")
        ax.plot(*g, "s", color="tab:purple", ms=8, mec="k", label="goal")
        centre = a if name == "crowded-start" else g
        ax.set_xlim(centre[0] - 2.6, centre[0] + 2.6)
        ax.set_ylim(centre[1] - 2.4, centre[1] + 2.8)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.legend(loc="lower right" if name == "crowded-start" else "lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=25)
    parser.add_argument("--only", action="append", choices=sorted(PARTS))
    parser.add_argument("--write-scenarios", type=Path, metavar="DIR")
    parser.add_argument("--figure", type=Path, metavar="PNG")
    args = parser.parse_args(argv)
    if args.write_scenarios:
        write_scenarios(args.write_scenarios)
        return 0
    if args.figure:
        figure(args.figure)
        return 0
    return bench(args.seeds, args.only)


if __name__ == "__main__":
    sys.exit(main())
