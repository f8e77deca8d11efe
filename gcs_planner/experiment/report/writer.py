"""The report's README.md, one function per section, with the CSV of every table and (unless
asked not to) the figures; meta.json keeps each invocation's wall time and machine."""

from __future__ import annotations

import csv
import json
import math
import platform
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs_planner.evaluation import Preferences
from gcs_planner.experiment import sfdrp
from gcs_planner.experiment.design import (
    FIG10_POPULATIONS,
    SPEC_REVISION,
    SPECS,
    TABLE_IX_LABELS,
    Design,
    fig10_label,
)
from gcs_planner.experiment.reference import (
    CITATION,
    MAIN_TABLES,
    paper_main,
    paper_row,
    total_paper_seconds,
)
from gcs_planner.experiment.report.figures import (
    FIG9_STYLE,
    best_record,
    plot_paths,
    plot_population,
    plot_sfdrp,
)
from gcs_planner.experiment.report.findings import check_findings
from gcs_planner.experiment.report.statistics import Results, Stats
from gcs_planner.experiment.runner import CHECK_DIVIDING_POINTS, RUNS_FILE
from gcs_planner.planners.compared import PARAMETERS
from gcs_planner.scenario import Scenario

REPORT_FILE = "README.md"
META_FILE = "meta.json"
Matrices = dict[str, sfdrp.Matrix]


# ---------------------------------------------------------------------------------------------
# formatting and CSV


def fmt(value: float | None, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "N/A"
    return f"{value:.{digits}f}"


def fmt_pct(value: float | None) -> str:
    return "N/A" if value is None else f"{value:.0f}"


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in rows:
            writer.writerow(["" if v is None else v for v in row])


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


STAT_HEADER = ("G_c", "G_s", "G_t", "ET (s)", "SR (%)")
TABLE_HEADER = ("Planner", *STAT_HEADER, "SR 95 % CI", "SR_f (%)", "SR* (%)")
#: What our ET is: the run's CPU time (single-threaded), immune to other load on the machine.
ET_NOTE = ("ET: mean CPU seconds per run on this machine (each run single-threaded; CPU time, "
           "so that other load on a shared machine does not inflate it; the wall time of each "
           "run is in runs.jsonl as elapsed_s) vs MATLAB on an i3-2350M in the paper.")
CSV_HEADER = ("table", "scenario", "missiles", "planner", "runs", "Gc", "Gs", "Gt", "ET_s",
              "SR_pct", "SR_ci_low_pct", "SR_ci_high_pct", "SR_final_pct",
              f"SR_check_nd{CHECK_DIVIDING_POINTS}_pct", "paper_Gc", "paper_Gs", "paper_Gt",
              "paper_ET_s", "paper_SR_pct")


def _cells(ours: Stats, theirs: Any) -> list[str]:
    """One table row's cells but the label: 'ours / paper', then ours alone."""
    p = theirs
    pairs = [
        (fmt(ours.gc), fmt(p.gc) if p else "-"),
        (fmt(ours.gs), fmt(p.gs) if p else "-"),
        (fmt(ours.gt), fmt(p.gt) if p else "-"),
        (fmt(ours.et_s, 3), fmt(p.et_s) if p else "-"),
        (fmt_pct(ours.sr_pct), fmt_pct(p.sr_pct) if p else "-"),
    ]
    ci = "N/A" if ours.sr_ci is None else f"{ours.sr_ci[0]:.0f}-{ours.sr_ci[1]:.0f}"
    return [f"{a} / {b}" for a, b in pairs] + [ci, fmt_pct(ours.final_sr_pct),
                                               fmt_pct(ours.check_sr_pct)]


def _csv_row(table: str, scenario: Scenario, label: str, ours: Stats, p: Any) -> list[Any]:
    def r(v: float | None, d: int = 3) -> float | None:
        return None if v is None else round(v, d)

    low, high = ours.sr_ci if ours.sr_ci is not None else (None, None)
    return [table, scenario.name, len(scenario.missiles), label, ours.runs, r(ours.gc),
            r(ours.gs), r(ours.gt), r(ours.et_s, 4), r(ours.sr_pct, 1), r(low, 1), r(high, 1),
            r(ours.final_sr_pct, 1), r(ours.check_sr_pct, 1),
            p.gc if p else None, p.gs if p else None, p.gt if p else None,
            p.et_s if p else None, p.sr_pct if p else None]


# ---------------------------------------------------------------------------------------------
# meta.json


def read_meta(out_dir: Path) -> dict[str, Any]:
    try:
        meta = json.loads((out_dir / META_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {"invocations": []}
    return meta if isinstance(meta, dict) else {"invocations": []}


def record_invocation(out_dir: Path, entry: dict[str, Any]) -> None:
    """Append one experiment invocation (wall time, runs executed) to meta.json."""
    meta = read_meta(out_dir)
    meta.setdefault("invocations", []).append(entry)
    (out_dir / META_FILE).write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")


# ---------------------------------------------------------------------------------------------
# the sections


def intro(results: Results) -> list[str]:
    design, scen = results.design, results.scenarios
    return [
        "# The paper's comparison (§IV), reproduced",
        "",
        "Generated by `gcs-planner experiment` (gcs_planner/experiment); do not edit by hand. "
        "Each cell is **ours / the paper's**. The paper's figures are typed in from: "
        f"{CITATION}.",
        "",
        f"Ran under SPEC {SPEC_REVISION}.",
        "",
        f"Scenarios: {', '.join(s.name for s in scen)}; planners: "
        f"{', '.join(design.labels)}; {design.runs} runs each; "
        + (f"{design.generations} generations" if design.generations else
           "each scenario's generations") + ". "
        "G_c, G_s, G_t: mean first generation whose selected path meets the constraints / also "
        "PLR and PKill / also RRD and FA, over the runs that got there (N/A: none did); the "
        "selected path is the one the paper's per-generation rule (§II.C) keeps. "
        f"{ET_NOTE} SR: % successful runs, as the paper counts them: runs whose selected path "
        "met every preference (Table III) at some generation, i.e. G_t was reached, with its "
        "95 % Wilson interval (25 runs pin a rate down to about +-15 points). SR_f: % of runs "
        "whose returned path meets them; the returned path is the best over all generations "
        "with the successful ones first (SPEC §2.11), so SR_f is at least SR. SR*: % of runs "
        "whose returned path meets them and, re-evaluated with "
        f"N_d = {CHECK_DIVIDING_POINTS} dividing points, still has no constraint violation and "
        "PKill = 0 (a finer check of the same path: does it cut the terrain or a kill zone "
        "between two of its dividing points?).",
        "",
    ]


def run_time(results: Results, out: Path) -> list[str]:
    n_tasks = len(results.design.tasks())
    meta = read_meta(out)
    invocations = [i for i in meta.get("invocations", []) if isinstance(i, dict)]
    full = [i for i in invocations if i.get("skipped") == 0 and i.get("executed") == n_tasks
            and i.get("total") == n_tasks]
    et_sum = sum(float(r.get("cpu_s") or r["elapsed_s"]) for g in results.groups.values()
                 for r in g)
    lines = ["## Run time", "", f"- Runs: {results.done} of {n_tasks} finished."]
    if full:
        last = full[-1]
        load = f", load average {last['load']}" if last.get("load") else ""
        lines.append(
            f"- Wall time of the last complete reproduction from scratch: "
            f"**{last['wall_s']:.0f} s** ({last['executed']} runs on {last['workers']} worker "
            f"processes, the N_d = {CHECK_DIVIDING_POINTS} check and this report included; "
            f"{last.get('machine', '')}{load}; code {last.get('code', 'unknown')})."
        )
    elif invocations:
        total = sum(float(i.get("wall_s", 0.0)) for i in invocations)
        lines.append(f"- Wall time summed over {len(invocations)} (resumed) invocations: "
                     f"{total:.0f} s.")
    workers = int(full[-1]["workers"]) if full else 2
    lines += [f"- Sum of the runs' own ET: {et_sum:.0f} s of CPU time, so about "
              f"{et_sum / workers:.0f} s on {workers} cores that nothing else uses "
              "(the wall time above is longer when other work shares the cores); the "
              "paper's ET columns (Tables IV-VIII x 25 runs) add up to "
              f"{total_paper_seconds() / 86400:.1f} days.", ""]
    return lines


def sfdrp_matrices(results: Results) -> Matrices:
    """Fig. 8's matrix per scenario, over the main planners' final paths."""
    if "main" not in results.design.studies:
        return {}
    out: Matrices = {}
    labels = list(results.design.labels)
    for s in results.scenarios:
        finals = {lab: results.finals(lab, s.name) for lab in labels
                  if len(results.records(lab, s.name))}
        if len(finals) >= 2:
            out[s.name] = sfdrp.matrix(finals, [lab for lab in labels if lab in finals])
    return out


def tables_iv_viii(results: Results, out: Path) -> list[str]:
    if "main" not in results.design.studies:
        return []
    lines = ["## Tables IV-VIII: convergence, run time and success", ""]
    csv_rows: list[list[Any]] = []
    for s in results.scenarios:
        m = len(s.missiles)
        table = MAIN_TABLES.get(m, "-")
        lines += [f"### Table {table}: {s.name} ({m} missiles, N_w = {s.planner.waypoints})",
                  ""]
        rows = []
        for lab in results.design.labels:
            ours = results.stats(lab, s.name)
            p = paper_main(m, lab)
            rows.append([lab, *_cells(ours, p)])
            csv_rows.append(_csv_row(table, s, lab, ours, p))
        lines += [*markdown_table(TABLE_HEADER, rows), ""]
    write_csv(out / "tables_IV-VIII.csv", CSV_HEADER, csv_rows)
    for table in sorted({str(r[0]) for r in csv_rows}):
        write_csv(out / f"table_{table}.csv", CSV_HEADER, [r for r in csv_rows if r[0] == table])
    return [*lines, "CSV: `tables_IV-VIII.csv` (all), `table_IV.csv` ... `table_VIII.csv`.", ""]


def fig8(results: Results, matrices: Matrices, out: Path, figures: bool) -> list[str]:
    if not matrices:
        return []
    if figures:
        plot_sfdrp(matrices, out / "fig8_sfdrp.png")
    lines = ["## Fig. 8: SFDRP", "",
             "Per scenario: cell (row Y, column X) white when planner Y is less dominated "
             "than X (Wilcoxon rank-sum p < 0.05 on the per-run counts of being dominated "
             "by the other planner's final paths, plus one; medians orient), grey when "
             "not statistically different, black when more dominated. Numbers on the X "
             "axis are the planners in the Y axis order.", "",
             "![Fig. 8](fig8_sfdrp.png)", ""]
    sf_rows = [[name, a, b, sfdrp.VERDICT_NAMES[int(mtx.verdict[i, j])],
                f"{mtx.p_value[i, j]:.4g}"]
               for name, mtx in matrices.items() for i, a in enumerate(mtx.labels)
               for j, b in enumerate(mtx.labels) if i != j]
    write_csv(out / "fig8_sfdrp.csv", ("scenario", "planner_Y", "planner_X", "verdict",
                                       "p_value"), sf_rows)
    rows = []
    for lab in results.design.labels:
        cells = []
        for s in results.scenarios:
            found = matrices.get(s.name)
            cells.append("-" if found is None or lab not in found.labels
                         else f"{found.wins(lab)} / {found.losses(lab)}")
        rows.append([lab, *cells])
    return [*lines, "Wins (white) / losses (black) per planner and scenario:", "",
            *markdown_table(("Planner", *[s.name for s in results.scenarios]), rows), "",
            "CSV: `fig8_sfdrp.csv`.", ""]


def fig9(results: Results, out: Path, figures: bool) -> list[str]:
    if "main" not in results.design.studies or not any(lab in results.design.labels
                                                       for lab in FIG9_STYLE):
        return []
    if figures:
        plot_paths(results, out / "fig9_paths.png")
    rows = []
    for s in results.scenarios:
        for lab in FIG9_STYLE:
            rec = best_record(results.records(lab, s.name), Preferences.from_scenario(s))
            if rec is not None:
                mt = rec["metrics"]
                rows.append([s.name, lab, str(rec["run"]), "yes" if rec["success"] else "no",
                             f"{mt[0]:.3f}", f"{mt[1]:.3g}", f"{mt[2]:.2f}", f"{mt[3]:.3f}"])
    return ["## Fig. 9: best paths of New_6, New_12 and New_18", "",
            "![Fig. 9](fig9_paths.png)", "",
            *markdown_table(("scenario", "planner", "run", "success", "PLR", "PKill", "RRD",
                             "FA"), rows), ""]


def table_ix(results: Results, out: Path) -> list[str]:
    s30 = results.table9_scenario()
    if "table9" not in results.design.studies or s30 is None:
        return []
    rows, t9 = [], []
    for lab in TABLE_IX_LABELS:
        ours = results.stats(lab, s30.name)
        p = paper_row("IX", lab)
        rows.append([lab, *_cells(ours, p)])
        t9.append(_csv_row("IX", s30, lab, ours, p))
    write_csv(out / "table_IX.csv", CSV_HEADER, t9)
    return [f"## Table IX: A, D, D_30, E, E_30 on {s30.name}", "",
            *markdown_table(TABLE_HEADER, rows), "", "CSV: `table_IX.csv`.", ""]


def fig10(results: Results, out: Path, figures: bool) -> list[str]:
    if "fig10" not in results.design.studies:
        return []
    if figures:
        plot_population(results, out / "fig10_population.png")
    scen = results.scenarios
    rows, f10 = [], []
    for n in FIG10_POPULATIONS:
        cells = []
        for s in scen:
            st = results.stats(fig10_label(n), s.name)
            cells.append(f"{fmt(st.gt)} / {fmt(st.et_s, 3)} / {fmt_pct(st.sr_pct)}")
            f10.append([n, s.name, len(s.missiles), st.runs, st.gt, st.et_s, st.sr_pct])
        rows.append([str(n), *cells])
    write_csv(out / "fig10_population.csv",
              ("N_p", "scenario", "missiles", "runs", "Gt", "ET_s", "SR_pct"), f10)
    return ["## Fig. 10: New_6 with N_p = 6, 8, 10, 12, 14", "",
            "![Fig. 10](fig10_population.png)", "",
            *markdown_table(("N_p", *[f"{s.name} G_t / ET / SR" for s in scen]), rows), "",
            "CSV: `fig10_population.csv`. The paper gives Fig. 10 as plots only.", ""]


def findings(results: Results, matrices: Matrices, out: Path) -> list[str]:
    found = check_findings(results, matrices)
    if not found:
        return []
    lines = ["## The paper's findings, checked", ""]
    for f in found:
        lines.append(f"- {f.name}: {'**holds**' if f.holds else '**does not hold**'}. "
                     f"{f.evidence}.")
        if f.explanation:
            lines.append(f"  - Why: {f.explanation}")
    write_csv(out / "findings.csv", ("finding", "holds", "evidence"),
              [[f.name, f.holds, f.evidence] for f in found])
    return [*lines, ""]


def settings(results: Results, clock: Callable[[], float]) -> list[str]:
    labels = results.design.labels
    rows = [[s.label, s.algorithm, s.coordinates, str(s.population), str(s.dividing_points),
             s.description] for s in SPECS.values()
            if s.label in labels or s.label in TABLE_IX_LABELS or s.label.startswith("New_6")]
    return ["## Planner settings", "",
            "Labels map to registered algorithms (gcs_planner/experiment/design.py); the "
            "compared planners' constants are one table in gcs_planner/planners/compared.py "
            "(docs/experiments.md explains each choice).", "",
            *markdown_table(("label", "algorithm", "coordinates", "N_p", "N_d", "what"), rows),
            "", *markdown_table(("planner", "parameter", "value", "source"),
                                [[p.planner, p.name, f"{p.value:g}", p.source]
                                 for p in PARAMETERS]), "",
            f"Raw per-run results: `{RUNS_FILE}` (one JSON object per run: key, seed, final "
            "metrics, convergence, ET, the N_d = 60 check, the path and its fixed points, "
            "floats at full precision: a path re-evaluates to its metrics exactly).",
            f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(clock()))} with "
            f"Python {platform.python_version()}, numpy {np.__version__}.", ""]


def write_report(design: Design, out_dir: str | Path, *, figures: bool = True,
                 clock: Callable[[], float] = time.time) -> Path:
    """Write README.md, the CSV tables and (unless ``figures`` is false, e.g. to refresh the
    text only) the PNG figures of ``design`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = Results.load(design, out)
    matrices = sfdrp_matrices(results)
    lines = [*intro(results), *run_time(results, out), *tables_iv_viii(results, out),
             *fig8(results, matrices, out, figures), *fig9(results, out, figures),
             *table_ix(results, out), *fig10(results, out, figures),
             *findings(results, matrices, out), *settings(results, clock)]
    report = out / REPORT_FILE
    report.write_text("\n".join(lines), encoding="utf-8")
    return report
