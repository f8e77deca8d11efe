"""Plan quality over many seeds: success rates and mean G_c / G_s / G_t per scenario, beside the
paper's New_6 figures (Tables IV-VIII) where the scenario is one of the paper's.

SR counts the runs whose kept path met every preference of Table III at some generation (G_t
set): the paper's count, consistent with its tables (G_t is N/A exactly where SR is 0), with its
95 % Wilson interval. SR_f counts the runs whose returned path meets them: it can be lower,
because §II.C's rule later prefers a shorter safe path whatever its RRD and FA
(docs/planner.md). The failed runs are split by the first level their kept path never met.

    python bench/plan_quality.py [--runs 25] [--scenarios paper-7 ... flank-120]
        [--algorithm separate-jade] [--max-turn-deg DEG] [--markdown]

Seeds 1..runs; N_p, generations and N_d as in the scenario files (10, 100, 6).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120"]


def paper_new6() -> dict[int, dict[str, str]]:
    """The paper's New_6 rows, by number of missiles."""
    rows: dict[int, dict[str, str]] = {}
    with open(ROOT.parent / "shared" / "reference" / "paper-tables.csv", encoding="utf-8") as f:
        lines = [line for line in f if not line.startswith("#")]
    for row in csv.DictReader(lines):
        if row["planner"] == "New_6" and row["table"] != "IX":
            rows[int(row["missiles"])] = row
    return rows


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


def wilson(hits: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate hits / n, in percent: with 25 runs a
    rate is known to about +-15 points, so compare rates with it."""
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return 100 * (centre - half), 100 * (centre + half)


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
    paper = paper_new6()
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
        n = int(name.split("-")[1]) if name.startswith("paper-") else None
        ref = paper.get(n) if n is not None else None
        low, high = wilson(reached, len(mine))
        cells = [name, f"{reached}/{len(mine)} ({100 * reached / len(mine):.0f} %)",
                 f"{low:.0f}-{high:.0f} %", f"{ok}/{len(mine)} ({100 * ok / len(mine):.0f} %)",
                 mean_of(conv["constraints"]), mean_of(conv["primary"]), mean_of(conv["all"]),
                 f"{statistics.median(r[4] for r in mine):.3f}", failures(conv)]
        cells += ([f"{ref['SR_pct']} %", ref["Gc"], ref["Gs"], ref["Gt"]] if ref else
                  ["", "", "", ""])
        print(sep.join(cells).join(["| ", " |"]) if args.markdown else sep.join(cells),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
