"""Plan quality over many seeds: success rates and mean G_c / G_s / G_t per scenario, beside the
paper's New_6 figures (Tables IV-VIII) where the scenario is one of the paper's.

SR counts the runs whose kept path (the paper's per-generation selection, §II.C) met every
preference of Table III at some generation (G_t set): the paper's count, consistent with its
tables (G_t is N/A exactly where SR is 0), with its 95 % Wilson interval. SR_f counts the runs
whose returned path meets them: the returned path puts successes first (SPEC §2.11), so SR_f is
at least SR. The failed runs are split by the first level their kept path never met.

    python bench/plan_quality.py [--runs 25] [--scenarios paper-7 ... flank-120]
        [--algorithm separate-jade] [--max-turn-deg DEG] [--markdown]

Seeds 1..runs; N_p, generations and N_d as in the scenario files (10, 100, 6).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from gcs_planner.experiment.reference import PaperRow, paper_main
from gcs_planner.experiment.report import wilson_interval

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120"]


def paper_new6(missiles: int) -> PaperRow | None:
    """The paper's New_6 row (Tables IV-VIII) for a scenario with that many missiles."""
    return paper_main(missiles, "New_6")


RunRow = tuple[str, int, bool, dict[str, int | None], float]


def one_run(job: tuple[str, int, str | None, float | None]) -> RunRow:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from gcs_planner import Scenario, load_scenario, plan

    name, seed, algorithm, max_turn_deg = job
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.json").with_planner(
        seed=seed, algorithm=algorithm)
    if max_turn_deg is not None:
        doc = scenario.model_dump(mode="json")
        doc["limits"]["max_turn_deg"] = max_turn_deg
        scenario = Scenario.from_dict(doc)
    result = plan(scenario)
    return name, seed, result.success, result.convergence, result.elapsed_s


def failures(conv: dict[str, list[int | None]]) -> str:
    """Runs whose kept path never met the constraints / then never PLR and PKill / then never
    RRD and FA: what stopped the runs that failed."""
    never = [sum(g is None for g in conv[k]) for k in ("constraints", "primary", "all")]
    return f"{never[0]} / {never[1] - never[0]} / {never[2] - never[1]}"


def mean_of(values: list[int | None]) -> str:
    hits = [v for v in values if v is not None]
    return f"{statistics.mean(hits):.2f}" if hits else "N/A"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=25)
    parser.add_argument("--scenarios", nargs="*", default=SCENARIOS)
    parser.add_argument("--algorithm", default=None, help="override planner.algorithm")
    parser.add_argument("--max-turn-deg", type=float, default=None,
                        help="override limits.max_turn_deg (the paper does not state its limit)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()
    jobs = [(name, seed, args.algorithm, args.max_turn_deg) for name in args.scenarios
            for seed in range(1, args.runs + 1)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(one_run, jobs, chunksize=4))
    sep = " | " if args.markdown else "  "
    header = ["scenario", "SR", "SR 95 % CI", "SR_f", "G_c", "G_s", "G_t", "median s",
              "failed: constraints / PLR-PKill / RRD-FA", "paper New_6 SR", "G_c", "G_s", "G_t"]
    print(sep.join(header).join(["| ", " |"]) if args.markdown else sep.join(header))
    if args.markdown:
        print("|" + "---|" * len(header))
    for name in args.scenarios:
        mine = [r for r in results if r[0] == name]
        ok = sum(r[2] for r in mine)
        conv = {k: [r[3][k] for r in mine] for k in ("constraints", "primary", "all")}
        reached = sum(g is not None for g in conv["all"])
        ref = paper_new6(int(name.split("-")[1])) if name.startswith("paper-") else None
        low, high = wilson_interval(reached, len(mine))
        cells = [name, f"{reached}/{len(mine)} ({100 * reached / len(mine):.0f} %)",
                 f"{low:.0f}-{high:.0f} %", f"{ok}/{len(mine)} ({100 * ok / len(mine):.0f} %)",
                 mean_of(conv["constraints"]), mean_of(conv["primary"]), mean_of(conv["all"]),
                 f"{statistics.median(r[4] for r in mine):.3f}", failures(conv)]
        cells += ([f"{ref.sr_pct:.0f} %", *(f"{g:.2f}" if g is not None else "N/A"
                                            for g in (ref.gc, ref.gs, ref.gt))] if ref else
                  ["", "", "", ""])
        print(sep.join(cells).join(["| ", " |"]) if args.markdown else sep.join(cells),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
