"""``gcs-planner plan`` and ``gcs-planner plot``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, TextIO

from gcs_planner.errors import GcsPlannerError
from gcs_planner.flyability import EXIT_NOT_FLYABLE
from gcs_planner.result import PlanResult, Progress, headline, load_result
from gcs_planner.scenario import load_scenario


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "plan", help="plan a scenario and write the result",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Plan SCENARIO.json (SPEC §1) and write the result (SPEC §3). Options "
        "override the scenario's planner settings.",
        epilog="exit status: 0 the path is flyable; 1 an error (bad input, unreadable file); "
        "2 bad usage;\n"
        f"{EXIT_NOT_FLYABLE} planned, but the path is not flyable (the result is written all "
        "the same; the\nsummary and stderr say why)")
    p.add_argument("scenario", metavar="SCENARIO.json")
    p.add_argument("-o", "--output", metavar="RESULT.json",
                   help="where to write the result (default: print only the summary)")
    p.add_argument("--algorithm", help="planner.algorithm")
    p.add_argument("--seed", type=int, help="planner.seed")
    p.add_argument("--generations", type=int, help="planner.generations")
    p.add_argument("--population", type=int, help="planner.population (N_p)")
    p.add_argument("--waypoints", type=int, help="planner.waypoints (N_w, start and goal included)")
    p.add_argument("--dividing-points", type=int, help="planner.dividing_points (N_d)")
    p.add_argument("--budget", type=float, metavar="SECONDS",
                   help="planner.time_budget_s (separate-jade-plus)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run_plan)

    q = subparsers.add_parser(
        "plot", help="draw a result: path over the terrain, and its convergence",
        description="Draw the paper's Fig. 9 view of RESULT.json (terrain contours, kill and "
        "radar circles, the path and its waypoints) and a convergence plot of its history.")
    q.add_argument("result", metavar="RESULT.json")
    q.add_argument("-o", "--output", metavar="PATH.png", required=True)
    q.add_argument("--convergence", metavar="CONVERGENCE.png",
                   help="where to draw the convergence plot (default: beside PATH.png)")
    q.set_defaults(handler=run_plot)


class ProgressBar:
    """The run's generations as a tqdm bar on a terminal (with the best path's PLR, kill and
    state); silent when ``stream`` is not one."""

    def __init__(self, stream: TextIO) -> None:
        from tqdm import tqdm

        self.bar = tqdm(file=stream, disable=not stream.isatty(), unit="gen", leave=True,
                        dynamic_ncols=True)

    def __call__(self, progress: Progress) -> None:
        if self.bar.disable:
            return
        m = progress.metrics
        state = "success" if progress.success else ("feasible" if progress.feasible else
                                                   f"{int(sum_violations(m))} violations")
        self.bar.total = progress.generations
        self.bar.n = progress.generation
        self.bar.set_postfix_str(f"PLR {m.path_length_ratio or 0:.3f}  kill {m.kill or 0:.3g}"
                                 f"  {state}", refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


def sum_violations(metrics: Any) -> float:
    """g1 + g2 + g3 + g4 of a result's metrics mapping or a progress report's Metrics."""
    names = ("turn_violations", "slope_violations", "terrain_violations", "map_violations")
    values = metrics if isinstance(metrics, dict) else metrics.model_dump()
    return sum(values[k] or 0 for k in names)


def summary(result: PlanResult) -> str:
    """A one-screen summary of a result."""
    m = result.metrics
    prefs = result.scenario.preferences
    conv = result.convergence

    def gen(name: str) -> str:
        value = conv.get(name)
        return "never" if value is None else str(value)

    lines = [
        f"scenario   {result.scenario.name}  ({result.algorithm}, seed {result.seed}, "
        f"N_w {result.parameters['waypoints']}, N_d {result.parameters['dividing_points']}, "
        f"N_p {result.parameters['population']}, {result.parameters['generations']} generations)",
        f"success    {'yes' if result.success else 'no'}"
        f"{'' if result.feasible else '  (no feasible path found)'}"
        f"{'  (stopped early)' if result.stopped_early else ''}",
        f"PLR f1     {m['path_length_ratio']:.4f}   (< {prefs.path_length_ratio})",
        f"PKill f2   {m['kill']:.4g}   (<= {prefs.kill})",
        f"RRD f3     {m['radar']:.4f}   (< {prefs.radar})",
        f"FA f4      {m['altitude']:.4f}   (< {prefs.altitude})",
        f"violations turn {m['turn_violations']}, slope {m['slope_violations']}, "
        f"terrain {m['terrain_violations']}, map {m['map_violations']}",
        ("G_c, G_s, G_t: none (no generation ran)" if result.parameters["generations"] == 0
         else f"G_c {gen('constraints')}, G_s {gen('primary')}, G_t {gen('all')}"),
        f"waypoints  {len(result.path)} ({len(result.fixed_points)} fixed points)",
        f"elapsed    {result.elapsed_s:.3f} s",
        *safety_lines(result),
    ]
    return "\n".join(lines)


def safety_lines(result: PlanResult) -> list[str]:
    """The summary's lines on flight safety: the clearances kept (in metres when the scenario
    gives geo) and whether the path is flyable, with every reason when it is not."""
    v = result.verification or {}
    metres = v.get("metres")
    clearance = result.scenario.limits.clearance

    def length(key: str, units: float | None) -> str:
        if units is None:
            return "-"
        if isinstance(metres, dict) and metres.get(key) is not None:
            return f"{metres[key]:.2f} m"
        return f"{units:.4g}"

    lines = []
    if v:
        zone = v.get("kill_zone_clearance")
        which = f"kill zone {v.get('nearest_missile')} ({v.get('nearest_missile_shape')})"
        if zone is None:
            nearest = "no kill zones"
        elif zone < 0:
            inside = metres.get("kill_zone_clearance") if isinstance(metres, dict) else None
            nearest = (f"{-inside:.2f} m" if inside is not None else f"{-zone:.4g}") + \
                f" inside {which}"
        else:
            nearest = f"{length('kill_zone_clearance', zone)} from {which}"
        lines.append(f"zones      {nearest}   (>= "
                     f"{length('required_zone_clearance', clearance.zones)})")
        if "terrain_margin" in v:
            lines.append(
                f"terrain    {length('terrain_clearance', v.get('terrain_clearance'))} above "
                f"the ground, margin {length('terrain_margin', v.get('terrain_margin'))}   "
                f"(>= {length('required_terrain_clearance', clearance.terrain)}, less near "
                "the start, goal and fixed points)")
    reasons = result.unflyable_reasons or []
    verdict = headline(result.flyable, reasons)
    if result.flyable:
        lines.append("flyable    yes")
    elif result.flyable is None:
        lines.append(f"flyable    {verdict}")
    else:
        lines.append(f"flyable    NO: {verdict}")
        lines += [f"           {r}" for r in reasons[1:]]
    return lines


def run_plan(args: argparse.Namespace) -> int:
    from gcs_planner.planners import plan

    scenario = load_scenario(args.scenario).with_planner(
        algorithm=args.algorithm, seed=args.seed, generations=args.generations,
        population=args.population, waypoints=args.waypoints,
        dividing_points=args.dividing_points, time_budget_s=args.budget,
    )
    output = Path(args.output) if args.output else None
    if output is not None and output.is_dir():
        raise GcsPlannerError(f"-o {output}: is a directory")
    bar = ProgressBar(sys.stderr)
    try:
        result = plan(scenario, progress=None if args.quiet else bar)
    finally:
        bar.close()
    if output is not None:
        tmp = output.with_name(output.name + ".tmp")
        try:
            tmp.write_text(result.to_json() + "\n", encoding="utf-8")
            tmp.replace(output)
        except OSError as exc:
            raise GcsPlannerError(f"-o {output}: {exc.strerror}") from None
    print(summary(result))
    if output is not None:
        print(f"result     {output}")
    if not result.flyable:
        print(f"gcs-planner plan: not flyable: "
              f"{headline(result.flyable, result.unflyable_reasons)}", file=sys.stderr)
        return EXIT_NOT_FLYABLE
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from gcs_planner.plot import plot_convergence, plot_path

    result = load_result(args.result)
    out = Path(args.output)
    conv = Path(args.convergence) if args.convergence else out.with_name(
        out.stem + "-convergence" + out.suffix)
    plot_path(result, out)
    plot_convergence(result, conv)
    print(f"path        {out}\nconvergence {conv}")
    return 0
