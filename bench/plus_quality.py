"""separate-jade-plus over many seeds: flyable (SPEC §3: success and the dense verification with
limits.clearance), time, PLR, the least margins kept.

    python bench/plus_quality.py [--runs 25] [--scenarios NAME,...] [--budget S] [--json OUT]
                                 [--markdown]

A scenario NAME is a file under scenarios/ (or a path); ``NAME@default`` is that file with the
default limits (60 deg, clearance 0.1 / 0.05: the paper's files set 75 deg and no clearance).
The default set: paper-7..120@default, flank-*, crowded-*, the wall scenarios (unions of many
zones), vias, and the two scenarios where no flyable path exists (enclosed-goal, start-in-zone),
whose reason must come fast.

Wall time is the plan's own ``elapsed_s``; CPU time the process time of the ``plan()`` call (on a
shared machine wall time is pessimistic). The machine's speed is measured in the same run as a
baseline: the median wall time of separate-jade (the paper's planner, 100 generations) on
paper-120, seeds 1-3; each row gives its median wall time as a ratio of that baseline too. The
load average (``uptime``) is printed with the results.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections import Counter
from pathlib import Path
from typing import Any

from gcs_planner.threads import prefer_single_threaded_blas

prefer_single_threaded_blas()  # as the CLI and the service's workers plan (before numpy loads)

from gcs_planner import load_scenario, plan  # noqa: E402
from gcs_planner.scenario import Scenario  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PLUS = "separate-jade-plus"
DEFAULT_SET = ["paper-7@default", "paper-15@default", "paper-30@default", "paper-60@default",
               "paper-120@default", "flank-30", "flank-60", "flank-120", "crowded-start",
               "crowded-goal", "wall-cup-start", "wall-ring-goal", "wall-both-ends", "vias",
               "enclosed-goal", "start-in-zone"]


def load(name: str) -> Scenario:
    """``name`` as described in the module docstring, planned with separate-jade-plus."""
    base, _, variant = name.partition("@")
    file = Path(base) if base.endswith(".json") else ROOT / "scenarios" / f"{base}.json"
    doc = load_scenario(file).model_dump(mode="json")
    if variant == "default":
        doc.pop("limits", None)
    elif variant:
        raise SystemExit(f"unknown variant @{variant} (known: @default)")
    doc["planner"]["algorithm"] = PLUS
    doc["name"] = name
    return Scenario.from_dict(doc)


def run(name: str, runs: int, budget: float | None) -> dict[str, Any]:
    scenario = load(name)
    plan(scenario)  # warm up: imports, caches
    rows = []
    for seed in range(1, runs + 1):
        s = scenario.with_planner(seed=seed, time_budget_s=budget)
        cpu0 = time.process_time()
        result = plan(s)
        cpu = time.process_time() - cpu0
        v = result.verification or {}
        zone = v.get("kill_zone_margin")
        rows.append({
            "seed": seed, "flyable": bool(result.flyable), "success": result.success,
            "collision_free": bool(v.get("collision_free")),
            "plr": result.metrics["path_length_ratio"], "rrd": result.metrics["radar"],
            "zone_margin": zone, "terrain_margin": v.get("terrain_margin"),
            "wall_s": result.elapsed_s, "cpu_s": cpu, "waypoints": len(result.path),
            "fixed_points": len(result.fixed_points),
            "stopped_by": result.extra.get("plus", {}).get("stopped_by"),
            "reason": (result.unflyable_reasons or [""])[0]})
    flyable = [r for r in rows if r["flyable"]]
    zones = [r["zone_margin"] for r in rows if r["zone_margin"] is not None]
    return {
        "scenario": name, "runs": runs,
        "flyable": len(flyable),
        "success": sum(r["success"] for r in rows),
        "collision_free": sum(r["collision_free"] for r in rows),
        "median_wall_s": statistics.median(r["wall_s"] for r in rows),
        "median_cpu_s": statistics.median(r["cpu_s"] for r in rows),
        "median_plr": statistics.median(r["plr"] for r in flyable) if flyable else None,
        "min_zone_margin": min(zones) if zones else None,
        "min_terrain_margin": min(r["terrain_margin"] for r in rows),
        "waypoints": sorted({r["waypoints"] for r in rows}),
        "with_fixed_points": sum(r["fixed_points"] > 0 for r in rows),
        "stopped_by": dict(Counter(r["stopped_by"] for r in rows)),
        "reasons": sorted({r["reason"] for r in rows if r["reason"]}),
        "rows": rows,
    }


def baseline(seeds: int = 3) -> float:
    """Median wall time (s) of separate-jade, 100 generations, on paper-120."""
    scenario = load_scenario(ROOT / "scenarios" / "paper-120.json").with_planner(
        algorithm="separate-jade")
    plan(scenario.with_planner(generations=2))
    return statistics.median(plan(scenario.with_planner(seed=s)).elapsed_s
                             for s in range(1, seeds + 1))


def markdown(results: list[dict[str, Any]], base: float, load: str) -> str:
    lines = [f"separate-jade-plus, {results[0]['runs']} seeds each; baseline (separate-jade on "
             f"paper-120, median of 3) {base:.3f} s; load average {load}", "",
             "| scenario | flyable | wall median (s) | / baseline | CPU median (s) | PLR median "
             "| least zone margin | N_w | stopped by |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        plr = f"{r['median_plr']:.4f}" if r["median_plr"] is not None else "-"
        zone = f"{r['min_zone_margin']:+.4f}" if r["min_zone_margin"] is not None else "-"
        n_w = (f"{r['waypoints'][0]}-{r['waypoints'][-1]}" if len(r["waypoints"]) > 1
               else str(r["waypoints"][0]))
        stops = ", ".join(f"{k} {v}" for k, v in sorted(r["stopped_by"].items()))
        lines.append(f"| {r['scenario']} | {r['flyable']}/{r['runs']} | {r['median_wall_s']:.3f} "
                     f"| {r['median_wall_s'] / base:.2f} | {r['median_cpu_s']:.3f} | {plr} "
                     f"| {zone} | {n_w} | {stops} |")
    reasons = [(r["scenario"], r["reasons"][0]) for r in results if r["flyable"] == 0
               and r["reasons"]]
    if reasons:
        lines += ["", "Where no flyable path exists, the first reason:", ""]
        lines += [f"- {name}: {reason}" for name, reason in reasons]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=25)
    ap.add_argument("--scenarios", default=None, help="comma-separated; default: " +
                    ",".join(DEFAULT_SET))
    ap.add_argument("--budget", type=float, default=None,
                    help="planner.time_budget_s (default: the planner's, 0.05 s)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--markdown", action="store_true", help="print a README table at the end")
    args = ap.parse_args()
    names = args.scenarios.split(",") if args.scenarios else DEFAULT_SET
    base = baseline()
    load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"baseline: separate-jade on paper-120 {base:.3f} s; load average {load_before}")
    print(f"{'scenario':<20}{'flyable':>9}{'wall med':>10}{'/base':>7}{'cpu med':>9}"
          f"{'PLR med':>9}{'zone mgn':>10}  N_w  stopped by")
    out = []
    for name in names:
        r = run(name, args.runs, args.budget)
        out.append(r)
        plr = f"{r['median_plr']:.4f}" if r["median_plr"] is not None else "-"
        zone = f"{r['min_zone_margin']:+.4f}" if r["min_zone_margin"] is not None else "-"
        print(f"{r['scenario']:<20}{r['flyable']:>5}/{r['runs']:<3}{r['median_wall_s']:>9.3f}s"
              f"{r['median_wall_s'] / base:>7.2f}{r['median_cpu_s']:>8.3f}s{plr:>9}{zone:>10}"
              f"  {r['waypoints']}  {r['stopped_by']}", flush=True)
    load_after = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average after: {load_after}")
    if args.markdown:
        print()
        print(markdown(out, base, f"{load_before} before, {load_after} after"))
    if args.json:
        Path(args.json).write_text(json.dumps({"baseline_s": base, "load_before": load_before,
                                               "load_after": load_after, "results": out},
                                              indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
