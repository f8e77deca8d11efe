"""The report of the paper's comparison: Tables IV-IX and Figs. 8-10 beside the paper's, CSV of
every table, and the paper's qualitative findings checked by name.

Everything here reads the records of ``runs.jsonl`` for the tasks of a :class:`Design`; nothing
is recomputed but the aggregates, the SFDRP matrices and the figures.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import platform
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.evaluation import Preferences, Problem, select_final
from gcs_planner.experiment import sfdrp
from gcs_planner.experiment.design import (
    FIG10_POPULATIONS,
    MAIN_LABELS,
    SPECS,
    TABLE_IX_LABELS,
    TABLE_IX_MISSILES,
    Design,
    Task,
    fig10_label,
)
from gcs_planner.experiment.reference import (
    CITATION,
    MAIN_TABLES,
    paper_main,
    paper_row,
    total_paper_seconds,
)
from gcs_planner.experiment.runner import CHECK_DIVIDING_POINTS, RUNS_FILE, read_records
from gcs_planner.planners.compared import PARAMETERS
from gcs_planner.scenario import Scenario

FloatArray = NDArray[np.float64]
Record = dict[str, Any]
REPORT_FILE = "README.md"
META_FILE = "meta.json"


# ---------------------------------------------------------------------------------------------
# aggregates


@dataclass(frozen=True)
class Stats:
    """Tables IV-IX's figures for one (planner, scenario): means over the runs where each was
    reached (None: never), mean ET over all runs, and in % of the runs: SR (the selected path
    met every preference at some generation, i.e. G_t was reached: the paper's SR, consistent
    with its G_t column), final SR (the run's returned path does) and SR* (that path still does
    when re-evaluated with N_d = 60)."""

    runs: int
    gc: float | None
    gs: float | None
    gt: float | None
    et_s: float | None
    sr_pct: float | None
    final_sr_pct: float | None
    check_sr_pct: float | None


def _mean_reached(values: Iterable[int | None]) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.mean(got)) if got else None


def holds_finer_check(record: Record) -> bool:
    """The run's returned path succeeds (at its own N_d) and, re-evaluated with N_d = 60, still
    violates no constraint and enters no kill zone (PKill = 0). RRD is not re-checked against
    its preference: it is a sum over the dividing points, so it grows with N_d."""
    check = record["check"]["metrics"]
    return bool(record["success"]) and sum(check[4:]) == 0 and check[1] == 0


def stats_of(records: Sequence[Record]) -> Stats:
    if not records:
        return Stats(0, None, None, None, None, None, None, None)
    conv = [r["convergence"] for r in records]
    n = len(records)
    return Stats(
        runs=n,
        gc=_mean_reached(c.get("constraints") for c in conv),
        gs=_mean_reached(c.get("primary") for c in conv),
        gt=_mean_reached(c.get("all") for c in conv),
        et_s=float(np.mean([r.get("cpu_s") or r["elapsed_s"] for r in records])),
        sr_pct=100.0 * sum(c.get("all") is not None for c in conv) / n,
        final_sr_pct=100.0 * sum(bool(r["success"]) for r in records) / n,
        check_sr_pct=100.0 * sum(holds_finer_check(r) for r in records) / n,
    )


@dataclass
class Results:
    """The records of a design's tasks, grouped by (label, scenario name)."""

    design: Design
    groups: dict[tuple[str, str], list[Record]] = field(default_factory=dict)

    @classmethod
    def load(cls, design: Design, out_dir: str | Path) -> Results:
        tasks: dict[str, Task] = {t.key: t for t in design.tasks()}
        results = cls(design)
        seen: set[str] = set()
        for record in read_records(Path(out_dir) / RUNS_FILE):
            key = record["key"]
            if key in tasks and key not in seen:
                seen.add(key)
                results.groups.setdefault((record["label"], record["scenario"]), []).append(
                    record)
        for group in results.groups.values():
            group.sort(key=lambda r: int(r["run"]))
        return results

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        return self.design.scenarios

    def records(self, label: str, scenario: str) -> list[Record]:
        return self.groups.get((label, scenario), [])

    def stats(self, label: str, scenario: str) -> Stats:
        return stats_of(self.records(label, scenario))

    def finals(self, label: str, scenario: str) -> FloatArray:
        rows = [r["metrics"] for r in self.records(label, scenario)]
        return np.array(rows, dtype=np.float64).reshape(-1, 8)

    def table9_scenario(self) -> Scenario | None:
        for s in self.scenarios:
            if len(s.missiles) == TABLE_IX_MISSILES:
                return s
        return None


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
#: What our ET is: the run's CPU time (single-threaded), immune to other load on the machine.
ET_NOTE = ("ET: mean CPU seconds per run on this machine (each run single-threaded; CPU time, "
           "so that other load on a shared machine does not inflate it; the wall time of each "
           "run is in runs.jsonl as elapsed_s) vs MATLAB on an i3-2350M in the paper.")
CSV_HEADER = ("table", "scenario", "missiles", "planner", "runs", "Gc", "Gs", "Gt", "ET_s",
              "SR_pct", "SR_final_pct", f"SR_check_nd{CHECK_DIVIDING_POINTS}_pct", "paper_Gc",
              "paper_Gs",
              "paper_Gt", "paper_ET_s", "paper_SR_pct")


def _pairs(ours: Stats, theirs: Any) -> list[str]:
    """'ours / paper' cells of one row."""
    p = theirs
    cells = [
        (fmt(ours.gc), fmt(p.gc) if p else "-"),
        (fmt(ours.gs), fmt(p.gs) if p else "-"),
        (fmt(ours.gt), fmt(p.gt) if p else "-"),
        (fmt(ours.et_s, 3), fmt(p.et_s) if p else "-"),
        (fmt_pct(ours.sr_pct), fmt_pct(p.sr_pct) if p else "-"),
    ]
    return [f"{a} / {b}" for a, b in cells] + [fmt_pct(ours.final_sr_pct),
                                               fmt_pct(ours.check_sr_pct)]


def _csv_row(table: str, scenario: Scenario, label: str, ours: Stats, p: Any) -> list[Any]:
    def r(v: float | None, d: int = 3) -> float | None:
        return None if v is None else round(v, d)

    return [table, scenario.name, len(scenario.missiles), label, ours.runs, r(ours.gc),
            r(ours.gs), r(ours.gt), r(ours.et_s, 4), r(ours.sr_pct, 1), r(ours.final_sr_pct, 1),
            r(ours.check_sr_pct, 1),
            p.gc if p else None, p.gs if p else None, p.gt if p else None,
            p.et_s if p else None, p.sr_pct if p else None]


# ---------------------------------------------------------------------------------------------
# findings


@dataclass(frozen=True)
class Finding:
    name: str
    holds: bool
    evidence: str
    explanation: str = ""


def _sr(results: Results, label: str, scenario: Scenario) -> float:
    v = results.stats(label, scenario.name).sr_pct
    return -1.0 if v is None else v


#: Why a finding may not hold on our machine, written after investigating the runs (shown with
#: the finding when it does not hold; docs/experiments.md has the longer discussion).
EXPLANATIONS: dict[str, str] = {
    "new6_best_sr": (
        "A whole-path planner keeps up with New_6 here. Our B (UMDA_c, 200 paths in the "
        "rotated frame with the external restriction) is much stronger than the paper's B "
        "(0 % on the 60 and 120 scenarios there), and it stays strong on the flank-* "
        "scenarios, where the zones are cylinders and cannot be overflown, so the ball "
        "geometry is not the reason. New_6's own SR is close to the paper's. See "
        "docs/experiments.md, \"B\"."
    ),
    "d_e_degrade": (
        "SR of D or E does not fall steadily with the obstacles here; N_w also grows with "
        "them (7 to 20), so the scenarios differ in more than the obstacles."
    ),
    "e30_gains_more": (
        "Our E fails on this scenario with either population, and the failing runs end with "
        "turn violations only (counts in the evidence): a reversal. The local PLR (eq. 15) is "
        "indifferent to where along the line to the goal a waypoint lies, and in Cartesian "
        "coordinates nothing keeps waypoint i near i/(N_w - 1) of the way (the rotated "
        "frame's restriction does): the first waypoints drift towards the goal, the last ones "
        "are left without room and one falls behind, and the local turn of a waypoint "
        "(eq. 19, taken against the goal) cannot see the turn its successor makes. More "
        "paths do not undo that, so E_30 gains little, unlike the paper's E (20 % -> 96 %)."
    ),
    "c_worst": (
        "Another planner is at least as weak as C somewhere; see the SR columns and Fig. 8."
    ),
    "new6_sfdrp_best": (
        "Where a compared planner also succeeds in (almost) every run, its final paths are "
        "not significantly more dominated than New_6's."
    ),
    "new6_beats_e": (
        "Where both New_6 and E succeed in every run, their final paths are close in "
        "dominance and SFDRP cannot separate them."
    ),
    "e_beats_d": (
        "Our E suffers the reversals described under the E_30 finding from the 15-missile "
        "scenario on, while D keeps its waypoints in order in the rotated frame, so D is "
        "better where it still succeeds; where both fail, SFDRP compares failed paths."
    ),
    "fig10_population": (
        "With a population this small the runs are noisy; see Fig. 10 for each scenario."
    ),
    "nd6_sufficient": (
        "The returned paths of New_6 often cut a kill zone or the terrain between two of "
        "their 6 dividing points per segment: the optimiser exploits the coarse sampling "
        "(eq. 27 only bounds the spacing by the zone's diameter, so a chord through the edge "
        "of a ball, or over a ridge, can pass unseen). N_d = 12 and 18 do better under the "
        "same check. The paper's evidence for N_d = 6 was visual (Fig. 9)."
    ),
}


def _significantly_higher(successes: int, runs: int, other: int, other_runs: int) -> bool:
    """Fisher's exact test, one-sided: is the other planner's success rate higher (p < 0.05)?"""
    from scipy.stats import fisher_exact

    if other * runs <= successes * other_runs:
        return False
    table = [[other, other_runs - other], [successes, runs - successes]]
    return float(fisher_exact(table, alternative="greater").pvalue) < 0.05


def _reached(results: Results, label: str, scenario: Scenario) -> tuple[int, int]:
    records = results.records(label, scenario.name)
    return sum(r["convergence"].get("all") is not None for r in records), len(records)


def check_findings(results: Results, matrices: Mapping[str, sfdrp.Matrix]) -> list[Finding]:
    """The paper's qualitative findings (§IV.D), each checked on our figures (SR as the paper
    counts it: runs that reached G_t)."""
    scen = sorted(results.scenarios, key=lambda s: len(s.missiles))
    by_m = {len(s.missiles): s for s in scen}
    main = [lab for lab in results.design.labels if lab in MAIN_LABELS]
    studies = results.design.studies
    out: list[Finding] = []

    def add(key: str, name: str, holds: bool, evidence: str) -> None:
        out.append(Finding(name, holds, evidence, "" if holds else EXPLANATIONS.get(key, "")))

    if "New_6" in main and "main" in studies and any(m in by_m for m in (30, 60, 120)):
        parts, ok = [], True
        for m in (30, 60, 120):
            s = by_m.get(m)
            if s is None:
                continue
            mine, n = _reached(results, "New_6", s)
            others = [(lab, *_reached(results, lab, s)) for lab in main if lab != "New_6"]
            best_lab, best, best_n = max(others, key=lambda t: t[1] / max(t[2], 1))
            beaten = [lab for lab, k, kn in others if _significantly_higher(mine, n, k, kn)]
            ok &= not beaten
            top = "best" if mine / max(n, 1) >= best / max(best_n, 1) else "not the best"
            parts.append(
                f"{s.name}: New_6 {_pct(mine, n)} ({top}), best other {best_lab} "
                f"{_pct(best, best_n)}, significantly higher: {', '.join(beaten) or 'none'}")
        add("new6_best_sr", "New_6 has the best SR on the 30, 60 and 120 scenarios", ok,
            "; ".join(parts) + " (holds when no other planner's SR is significantly higher, "
            "Fisher's exact test, one-sided p < 0.05)")

    if {"D", "E"} <= set(main) and len(scen) >= 3 and "main" in studies:
        parts, ok = [], True
        for lab in ("D", "E"):
            srs = [_sr(results, lab, s) for s in scen]
            falls = srs[-1] <= srs[0] - 20
            steady = all(b <= a + 8 for a, b in itertools.pairwise(srs))
            ok &= falls and steady
            seq = ", ".join(f"{len(s.missiles)}: {v:.0f}%" for s, v in zip(scen, srs,
                                                                           strict=True))
            parts.append(f"{lab} SR {seq}")
        add("d_e_degrade", "D and E degrade as obstacles increase", ok,
            "; ".join(parts) + " (holds: SR falls by at least 20 points from the fewest to the "
            "most obstacles and never rises by more than 8 points, two runs, between neighbours)")

    s30 = results.table9_scenario()
    if s30 is not None and "table9" in studies:
        sr = {lab: _sr(results, lab, s30) for lab in ("D", "D_30", "E", "E_30")}
        gain_d, gain_e = sr["D_30"] - sr["D"], sr["E_30"] - sr["E"]
        failed = [r for lab in ("E", "E_30") for r in results.records(lab, s30.name)
                  if r["convergence"].get("all") is None]
        turns_only = sum(r["metrics"][4] > 0 and sum(r["metrics"][5:]) == 0 for r in failed)
        add("e30_gains_more", "E_30 gains much more than D_30 from the larger population",
            gain_e >= gain_d + 20,
            f"{s30.name}: E {sr['E']:.0f}% -> E_30 {sr['E_30']:.0f}% (gain {gain_e:+.0f}); "
            f"D {sr['D']:.0f}% -> D_30 {sr['D_30']:.0f}% (gain {gain_d:+.0f}); holds when E's "
            f"gain exceeds D's by at least 20 points (paper: +76 vs +8). Failed runs of E and "
            f"E_30: {len(failed)}, of which {turns_only} end with turn violations only")

    if "C" in main and len(main) > 1 and "main" in studies:
        losses = {lab: sum(m.losses(lab) for m in matrices.values()) for lab in main}
        hard = [s for s in scen if len(s.missiles) >= 15]
        lowest = all(_sr(results, "C", s) <= min(_sr(results, lab, s) for lab in main)
                     for s in hard)
        most = losses["C"] >= max(losses.values())
        seq = ", ".join(f"{len(s.missiles)}: {_sr(results, 'C', s):.0f}%" for s in scen)
        add("c_worst", "C is worst", lowest and most,
            f"C's SR {seq}, the lowest (or tied) on every scenario with 15 missiles or more: "
            f"{'yes' if lowest else 'no'}; SFDRP losses (black cells) summed over the "
            f"scenarios: C {losses['C']}, most of the others "
            f"{max(v for k, v in losses.items() if k != 'C')} (holds when both; the paper "
            "itself has C beating A on the 7-missile scenario)")

    rivals = [lab for lab in ("A", "B", "C", "D", "E") if lab in main]
    if "New_6" in main and rivals and matrices:
        parts, ok = [], True
        for name, mtx in matrices.items():
            if "New_6" not in mtx.labels:
                continue
            i = mtx.labels.index("New_6")
            not_better = [lab for lab in rivals if lab in mtx.labels
                          and mtx.verdict[i, mtx.labels.index(lab)] != sfdrp.BETTER]
            ok &= not not_better
            parts.append(f"{name}: not better than {', '.join(not_better)}" if not_better
                         else f"{name}: better than all")
        add("new6_sfdrp_best", "New_6 is statistically better than every compared planner A-E "
            "(SFDRP, every scenario)", ok, "; ".join(parts))

    if {"New_6", "E"} <= set(main) and matrices:
        verdicts = {name: m.verdict[m.labels.index("New_6"), m.labels.index("E")]
                    for name, m in matrices.items() if {"New_6", "E"} <= set(m.labels)}
        add("new6_beats_e", "New_6 outperforms E in all scenarios (SFDRP)",
            all(v == sfdrp.BETTER for v in verdicts.values()),
            "; ".join(f"{k}: {sfdrp.VERDICT_NAMES[int(v)]}" for k, v in verdicts.items()))

    if {"D", "E"} <= set(main) and len(matrices) >= 2:
        names = [s.name for s in scen if s.name in matrices][1:]
        verdicts = {n: matrices[n].verdict[matrices[n].labels.index("E"),
                                           matrices[n].labels.index("D")] for n in names}
        add("e_beats_d", "E is significantly better than D in the latter four scenarios (SFDRP)",
            all(v == sfdrp.BETTER for v in verdicts.values()),
            "; ".join(f"{k}: {sfdrp.VERDICT_NAMES[int(v)]}" for k, v in verdicts.items()))

    if "fig10" in studies and scen:
        lo, hi = FIG10_POPULATIONS[0], FIG10_POPULATIONS[-1]

        def mean_of(n: int, what: str) -> float:
            values = [getattr(results.stats(fig10_label(n), s.name), what) for s in scen]
            got = [v for v in values if v is not None]
            return float(np.mean(got)) if got else math.nan

        sr_lo, sr_hi = mean_of(lo, "sr_pct"), mean_of(hi, "sr_pct")
        et_lo, et_hi = mean_of(lo, "et_s"), mean_of(hi, "et_s")
        add("fig10_population", f"SR and ET grow with N_p (Fig. 10: N_p = {hi} against {lo})",
            sr_hi > sr_lo and et_hi > et_lo,
            f"mean SR over the scenarios {sr_lo:.1f}% (N_p = {lo}) -> {sr_hi:.1f}% "
            f"(N_p = {hi}); mean ET {et_lo:.3f} s -> {et_hi:.3f} s")

    if "New_6" in main and "main" in studies:
        parts, ok = [], True
        for s in scen:
            st = results.stats("New_6", s.name)
            if st.final_sr_pct is None or st.check_sr_pct is None:
                continue
            ok &= st.check_sr_pct >= st.final_sr_pct - 10
            parts.append(f"{s.name}: {st.final_sr_pct:.0f}% -> {st.check_sr_pct:.0f}%")
        add("nd6_sufficient", "N_d = 6 is sufficient to detect the zones (New_6's returned "
            f"paths still succeed when re-checked with N_d = {CHECK_DIVIDING_POINTS})", ok,
            "SR_f -> SR* of New_6: " + "; ".join(parts) + " (holds when SR* is within 10 "
            "points of SR_f everywhere; a finding of §IV.D drawn from Fig. 9)")
    return out


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}% ({k}/{n})" if n else "N/A"


# ---------------------------------------------------------------------------------------------
# figures


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 3)
    return (n + cols - 1) // cols, cols


def plot_sfdrp(matrices: Mapping[str, sfdrp.Matrix], path: Path) -> None:
    """Fig. 8: per scenario, white = the Y-axis planner is better, grey = equivalent, black =
    worse than the X-axis planner."""
    plt = _pyplot()
    from matplotlib.colors import ListedColormap

    rows, cols = _grid(len(matrices))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows), squeeze=False)
    cmap = ListedColormap(["black", "0.6", "white"])
    for ax, (name, m) in zip(axes.flat, matrices.items(), strict=False):
        ax.imshow(m.verdict + 1, cmap=cmap, vmin=0, vmax=2)
        k = len(m.labels)
        ax.set_xticks(range(k), [str(i + 1) for i in range(k)])
        ax.set_yticks(range(k), [f"{lab} {i + 1}" for i, lab in enumerate(m.labels)])
        ax.set_xticks(np.arange(-0.5, k), minor=True)
        ax.set_yticks(np.arange(-0.5, k), minor=True)
        ax.grid(which="minor", color="0.3", linewidth=0.5)
        ax.tick_params(which="minor", length=0)
        ax.set_title(name)
    for ax in list(axes.flat)[len(matrices):]:
        ax.axis("off")
    fig.suptitle("Fig. 8: SFDRP, Y-axis planner vs X-axis planner "
                 "(white better, grey equivalent, black worse)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def best_record(records: Sequence[Record], prefs: Preferences) -> Record | None:
    """The best final path of a planner's runs by SPEC §2.11's rule (successes first)."""
    if not records:
        return None
    metrics = np.array([r["metrics"] for r in records], dtype=np.float64)
    return records[select_final(metrics, prefs)]


FIG9_STYLE = {"New_6": ("*-", "tab:red"), "New_12": ("D-", "tab:blue"),
              "New_18": ("o-", "tab:green")}


def plot_paths(results: Results, path: Path) -> None:
    """Fig. 9: the best paths of New_6/12/18 per scenario over the terrain and the zones."""
    plt = _pyplot()
    scen = results.scenarios
    rows, cols = _grid(len(scen))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.4 * rows), squeeze=False)
    for ax, s in zip(axes.flat, scen, strict=False):
        problem = Problem.from_scenario(s)
        (x0, x1), (y0, y1) = problem.bounds[0], problem.bounds[1]
        xs, ys = np.linspace(x0, x1, 160), np.linspace(y0, y1, 160)
        gx, gy = np.meshgrid(xs, ys)
        ax.contourf(gx, gy, problem.ground(np.stack([gx, gy, gx * 0], axis=-1)), levels=14,
                    cmap="Greys", alpha=0.55)
        for k in range(len(problem.threat_radius)):
            c = problem.threat_centre[k]
            missile = k < problem.n_missiles
            ax.add_patch(plt.Circle((c[0], c[1]), problem.threat_radius[k], fill=False,
                                    color="darkred" if missile else "orange",
                                    linewidth=0.9 if missile else 0.6))
        for label, (style, colour) in FIG9_STYLE.items():
            rec = best_record(results.records(label, s.name), Preferences.from_scenario(s))
            if rec is None:
                continue
            p = np.array(rec["path"])
            tag = "" if rec["success"] else " (no success)"
            ax.plot(p[:, 0], p[:, 1], style, color=colour, markersize=5, linewidth=1.1,
                    label=f"{label}{tag}")
        ax.plot(*problem.start[:2], "ks", markersize=6)
        ax.plot(*problem.goal[:2], "k^", markersize=6)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(s.name)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower right")
    for ax in list(axes.flat)[len(scen):]:
        ax.axis("off")
    fig.suptitle("Fig. 9: best paths of New_6 (*), New_12 (diamond), New_18 (o); "
                 "missile (red) and radar (orange) zones", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_population(results: Results, path: Path) -> None:
    """Fig. 10: G_t, ET and SR of New_6 with N_p = 6..14 per scenario."""
    plt = _pyplot()
    scen = results.scenarios
    x = [len(s.missiles) for s in scen]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for n in FIG10_POPULATIONS:
        st = [results.stats(fig10_label(n), s.name) for s in scen]
        values: list[list[float]] = [
            [math.nan if v.gt is None else v.gt for v in st],
            [math.nan if v.et_s is None else v.et_s for v in st],
            [math.nan if v.sr_pct is None else v.sr_pct for v in st],
        ]
        for ax, ys in zip(axes, values, strict=True):
            ax.plot(range(len(x)), ys, "o-", label=f"N_p = {n}")
    for ax, title in zip(axes, ("(a) mean G_t", "(b) mean ET (s)", "(c) SR (%)"), strict=True):
        ax.set_xticks(range(len(x)), [str(v) for v in x])
        ax.set_xlabel("missiles")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.suptitle("Fig. 10: New_6 with N_p = 6, 8, 10, 12, 14", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# the report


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


def _timing_lines(results: Results, out_dir: Path, n_tasks: int, done: int) -> list[str]:
    meta = read_meta(out_dir)
    invocations = [i for i in meta.get("invocations", []) if isinstance(i, dict)]
    full = [i for i in invocations if i.get("skipped") == 0 and i.get("executed") == n_tasks
            and i.get("total") == n_tasks]
    et_sum = 0.0
    for group in results.groups.values():
        for r in group:
            et_sum += float(r.get("cpu_s") or r["elapsed_s"])
    lines = [f"- Runs: {done} of {n_tasks} finished."]
    if full:
        last = full[-1]
        lines.append(
            f"- Wall time of the last complete reproduction from scratch: "
            f"**{last['wall_s'] / 60:.1f} min** ({last['wall_s']:.0f} s, {last['executed']} "
            f"runs on {last['workers']} worker processes, {last.get('machine', '')}, code "
            f"{last.get('code', 'unknown')})."
        )
    elif invocations:
        total = sum(float(i.get("wall_s", 0.0)) for i in invocations)
        lines.append(f"- Wall time summed over {len(invocations)} (resumed) invocations: "
                     f"{total:.0f} s.")
    workers = int(full[-1]["workers"]) if full else 2
    lines.append(f"- Sum of the runs' own ET: {et_sum:.0f} s of CPU time, so about "
                 f"{et_sum / workers / 60:.1f} min on {workers} cores that nothing else uses "
                 "(the wall time above is longer when other work shares the cores); the "
                 "paper's ET columns (Tables IV-VIII x 25 runs) add up to "
                 f"{total_paper_seconds() / 86400:.1f} days.")
    return lines


def write_report(design: Design, out_dir: str | Path, *, figures: bool = True,
                 clock: Callable[[], float] = time.time) -> Path:
    """Write README.md, the CSV tables and (unless ``figures`` is false, e.g. to refresh the
    text only) the PNG figures of ``design`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = Results.load(design, out)
    tasks = design.tasks()
    done = sum(len(g) for g in results.groups.values())
    scen = results.scenarios
    main = [lab for lab in design.labels]
    lines: list[str] = [
        "# The paper's comparison (§IV), reproduced",
        "",
        "Generated by `gcs-planner experiment` (gcs_planner/experiment); do not edit by hand. "
        "Each cell is **ours / the paper's**. The paper's figures are typed in from: "
        f"{CITATION}.",
        "",
        f"Scenarios: {', '.join(s.name for s in scen)}; planners: {', '.join(main)}; "
        f"{design.runs} runs each; "
        + (f"{design.generations} generations" if design.generations else
           "each scenario's generations") + ". "
        "G_c, G_s, G_t: mean first generation whose selected path meets the constraints / also "
        "PLR and PKill / also RRD and FA, over the runs that got there (N/A: none did). "
        f"{ET_NOTE} SR: % successful runs, as the paper counts them: runs whose selected path "
        "met every preference (Table III) at some generation, i.e. G_t was reached. SR_f: % of "
        "runs whose returned path (the best one by §II.C's rule, SPEC §2.11) meets them; it "
        "can be lower, because §II.C prefers a shorter safe path to one that also keeps RRD "
        "and FA within their preferences. SR*: % of runs whose returned path meets them and, "
        f"re-evaluated with N_d = {CHECK_DIVIDING_POINTS} dividing points, still has no "
        "constraint violation and PKill = 0 (a finer check of the same path: does it cut the "
        "terrain or a kill zone between two of its dividing points?).",
        "",
        "## Run time",
        "",
        *_timing_lines(results, out, len(tasks), done),
        "",
    ]

    # Tables IV-VIII
    matrices: dict[str, sfdrp.Matrix] = {}
    csv_rows: list[list[Any]] = []
    if "main" in design.studies:
        lines += ["## Tables IV-VIII: convergence, run time and success", ""]
        for s in scen:
            m = len(s.missiles)
            table = MAIN_TABLES.get(m, "-")
            lines += [f"### Table {table}: {s.name} ({m} missiles, N_w = {s.planner.waypoints})",
                      ""]
            rows = []
            for lab in main:
                ours = results.stats(lab, s.name)
                p = paper_main(m, lab)
                rows.append([lab, *_pairs(ours, p)])
                csv_rows.append(_csv_row(table, s, lab, ours, p))
            lines += markdown_table(("Planner", *STAT_HEADER, "SR_f (%)", "SR* (%)"), rows)
            lines.append("")
            finals = {lab: results.finals(lab, s.name) for lab in main
                      if len(results.records(lab, s.name))}
            if len(finals) >= 2:
                matrices[s.name] = sfdrp.matrix(finals, [lab for lab in main if lab in finals])
        write_csv(out / "tables_IV-VIII.csv", CSV_HEADER, csv_rows)
        for table in sorted({str(r[0]) for r in csv_rows}):
            write_csv(out / f"table_{table}.csv", CSV_HEADER, [r for r in csv_rows
                                                              if r[0] == table])
        lines += ["CSV: `tables_IV-VIII.csv` (all), `table_IV.csv` ... `table_VIII.csv`.", ""]

    # Fig. 8
    if matrices:
        if figures:
            plot_sfdrp(matrices, out / "fig8_sfdrp.png")
        lines += ["## Fig. 8: SFDRP", "",
                  "Per scenario: cell (row Y, column X) white when planner Y is less dominated "
                  "than X (Wilcoxon rank-sum p < 0.05 on the per-run counts of being dominated "
                  "by the other planner's final paths, plus one; medians orient), grey when "
                  "not statistically different, black when more dominated. Numbers on the X "
                  "axis are the planners in the Y axis order.", "",
                  "![Fig. 8](fig8_sfdrp.png)", ""]
        header = ("scenario", "planner_Y", "planner_X", "verdict", "p_value")
        sf_rows = []
        for name, mtx in matrices.items():
            for i, a in enumerate(mtx.labels):
                for j, b in enumerate(mtx.labels):
                    if i != j:
                        sf_rows.append([name, a, b, sfdrp.VERDICT_NAMES[int(mtx.verdict[i, j])],
                                        f"{mtx.p_value[i, j]:.4g}"])
        write_csv(out / "fig8_sfdrp.csv", header, sf_rows)
        lines.append("Wins (white) / losses (black) per planner and scenario:")
        lines.append("")
        rows = []
        for lab in main:
            cells = []
            for s in scen:
                found = matrices.get(s.name)
                cells.append("-" if found is None or lab not in found.labels
                             else f"{found.wins(lab)} / {found.losses(lab)}")
            rows.append([lab, *cells])
        lines += markdown_table(("Planner", *[s.name for s in scen]), rows)
        lines += ["", "CSV: `fig8_sfdrp.csv`.", ""]

    # Fig. 9
    if "main" in design.studies and any(lab in main for lab in FIG9_STYLE):
        if figures:
            plot_paths(results, out / "fig9_paths.png")
        lines += ["## Fig. 9: best paths of New_6, New_12 and New_18", "",
                  "![Fig. 9](fig9_paths.png)", ""]
        rows = []
        for s in scen:
            for lab in FIG9_STYLE:
                rec = best_record(results.records(lab, s.name), Preferences.from_scenario(s))
                if rec is not None:
                    mt = rec["metrics"]
                    rows.append([s.name, lab, str(rec["run"]), "yes" if rec["success"] else "no",
                                 f"{mt[0]:.3f}", f"{mt[1]:.3g}", f"{mt[2]:.2f}",
                                 f"{mt[3]:.3f}"])
        lines += markdown_table(("scenario", "planner", "run", "success", "PLR", "PKill", "RRD",
                                 "FA"), rows)
        lines.append("")

    # Table IX
    s30 = results.table9_scenario()
    if "table9" in design.studies and s30 is not None:
        lines += [f"## Table IX: A, D, D_30, E, E_30 on {s30.name}", ""]
        rows, t9 = [], []
        for lab in TABLE_IX_LABELS:
            ours = results.stats(lab, s30.name)
            p = paper_row("IX", lab)
            rows.append([lab, *_pairs(ours, p)])
            t9.append(_csv_row("IX", s30, lab, ours, p))
        lines += markdown_table(("Planner", *STAT_HEADER, "SR_f (%)", "SR* (%)"), rows)
        write_csv(out / "table_IX.csv", CSV_HEADER, t9)
        lines += ["", "CSV: `table_IX.csv`.", ""]

    # Fig. 10
    if "fig10" in design.studies:
        if figures:
            plot_population(results, out / "fig10_population.png")
        lines += ["## Fig. 10: New_6 with N_p = 6, 8, 10, 12, 14", "",
                  "![Fig. 10](fig10_population.png)", ""]
        f10_header = ("N_p", *[f"{s.name} G_t / ET / SR" for s in scen])
        rows, f10 = [], []
        for n in FIG10_POPULATIONS:
            cells = []
            for s in scen:
                st = results.stats(fig10_label(n), s.name)
                cells.append(f"{fmt(st.gt)} / {fmt(st.et_s, 3)} / {fmt_pct(st.sr_pct)}")
                f10.append([n, s.name, len(s.missiles), st.runs, st.gt, st.et_s, st.sr_pct])
            rows.append([str(n), *cells])
        lines += markdown_table(f10_header, rows)
        write_csv(out / "fig10_population.csv",
                  ("N_p", "scenario", "missiles", "runs", "Gt", "ET_s", "SR_pct"), f10)
        lines += ["", "CSV: `fig10_population.csv`. The paper gives Fig. 10 as plots only.", ""]

    # findings
    findings = check_findings(results, matrices)
    if findings:
        lines += ["## The paper's findings, checked", ""]
        for f in findings:
            verdict = "**holds**" if f.holds else "**does not hold**"
            lines.append(f"- {f.name}: {verdict}. {f.evidence}.")
            if f.explanation:
                lines.append(f"  - Why: {f.explanation}")
        lines.append("")
        write_csv(out / "findings.csv", ("finding", "holds", "evidence"),
                  [[f.name, f.holds, f.evidence] for f in findings])

    # settings
    lines += ["## Planner settings", "",
              "Labels map to registered algorithms (gcs_planner/experiment/design.py); the "
              "compared planners' constants are one table in gcs_planner/planners/compared.py "
              "(docs/experiments.md explains each choice).", ""]
    rows = [[s.label, s.algorithm, s.coordinates, str(s.population), str(s.dividing_points),
             s.description] for s in SPECS.values()
            if s.label in main or s.label in TABLE_IX_LABELS or s.label.startswith("New_6")]
    lines += markdown_table(("label", "algorithm", "coordinates", "N_p", "N_d", "what"), rows)
    lines += ["", *markdown_table(("planner", "parameter", "value", "source"),
                                  [[p.planner, p.name, f"{p.value:g}", p.source]
                                   for p in PARAMETERS]), ""]
    lines += [f"Raw per-run results: `{RUNS_FILE}` (one JSON object per run: key, seed, final "
              "metrics, convergence, ET, the N_d = 60 check and the path).",
              f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(clock()))} with "
              f"Python {platform.python_version()}, numpy {np.__version__}.", ""]
    report = out / REPORT_FILE
    report.write_text("\n".join(lines), encoding="utf-8")
    return report
