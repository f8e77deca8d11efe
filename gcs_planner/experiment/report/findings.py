"""The paper's qualitative findings (§IV.D), each checked by name on our figures (SR as the
paper counts it: the runs that reached G_t), with the reason, found by looking at the runs,
where one does not hold."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from gcs_planner.experiment import sfdrp
from gcs_planner.experiment.design import FIG10_POPULATIONS, MAIN_LABELS, fig10_label
from gcs_planner.experiment.report.statistics import Results, reached_all
from gcs_planner.experiment.runner import CHECK_DIVIDING_POINTS
from gcs_planner.scenario import Scenario


@dataclass(frozen=True)
class Finding:
    name: str
    holds: bool
    evidence: str
    explanation: str = ""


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



@dataclass(frozen=True)
class Context:
    """What the checks read: the results, the SFDRP matrices, the scenarios by missiles."""

    results: Results
    matrices: Mapping[str, sfdrp.Matrix]

    @property
    def scenarios(self) -> list[Scenario]:
        return sorted(self.results.scenarios, key=lambda s: len(s.missiles))

    @property
    def by_missiles(self) -> dict[int, Scenario]:
        return {len(s.missiles): s for s in self.scenarios}

    @property
    def main(self) -> list[str]:
        return [lab for lab in self.results.design.labels if lab in MAIN_LABELS]

    @property
    def studies(self) -> tuple[str, ...]:
        return self.results.design.studies

    def sr(self, label: str, scenario: Scenario) -> float:
        v = self.results.stats(label, scenario.name).sr_pct
        return -1.0 if v is None else v

    def reached(self, label: str, scenario: Scenario) -> tuple[int, int]:
        records = self.results.records(label, scenario.name)
        return sum(reached_all(r) for r in records), len(records)


def _finding(key: str, name: str, holds: bool, evidence: str) -> Finding:
    return Finding(name, holds, evidence, "" if holds else EXPLANATIONS.get(key, ""))


def _significantly_higher(successes: int, runs: int, other: int, other_runs: int) -> bool:
    """Fisher's exact test, one-sided: is the other planner's success rate higher (p < 0.05)?"""
    from scipy.stats import fisher_exact

    if other * runs <= successes * other_runs:
        return False
    table = [[other, other_runs - other], [successes, runs - successes]]
    return float(fisher_exact(table, alternative="greater").pvalue) < 0.05


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}% ({k}/{n})" if n else "N/A"


def new6_best_sr(c: Context) -> Finding | None:
    if "New_6" not in c.main or "main" not in c.studies or not any(
            m in c.by_missiles for m in (30, 60, 120)):
        return None
    parts, ok = [], True
    for m in (30, 60, 120):
        s = c.by_missiles.get(m)
        if s is None:
            continue
        mine, n = c.reached("New_6", s)
        others = [(lab, *c.reached(lab, s)) for lab in c.main if lab != "New_6"]
        best_lab, best, best_n = max(others, key=lambda t: t[1] / max(t[2], 1))
        beaten = [lab for lab, k, kn in others if _significantly_higher(mine, n, k, kn)]
        ok &= not beaten
        top = "best" if mine / max(n, 1) >= best / max(best_n, 1) else "not the best"
        parts.append(
            f"{s.name}: New_6 {_pct(mine, n)} ({top}), best other {best_lab} "
            f"{_pct(best, best_n)}, significantly higher: {', '.join(beaten) or 'none'}")
    return _finding("new6_best_sr", "New_6 has the best SR on the 30, 60 and 120 scenarios", ok,
                    "; ".join(parts) + " (holds when no other planner's SR is significantly "
                    "higher, Fisher's exact test, one-sided p < 0.05)")


def d_e_degrade(c: Context) -> Finding | None:
    scen = c.scenarios
    if not ({"D", "E"} <= set(c.main) and len(scen) >= 3 and "main" in c.studies):
        return None
    parts, ok = [], True
    for lab in ("D", "E"):
        srs = [c.sr(lab, s) for s in scen]
        falls = srs[-1] <= srs[0] - 20
        steady = all(b <= a + 8 for a, b in itertools.pairwise(srs))
        ok &= falls and steady
        seq = ", ".join(f"{len(s.missiles)}: {v:.0f}%" for s, v in zip(scen, srs, strict=True))
        parts.append(f"{lab} SR {seq}")
    return _finding("d_e_degrade", "D and E degrade as obstacles increase", ok,
                    "; ".join(parts) + " (holds: SR falls by at least 20 points from the fewest "
                    "to the most obstacles and never rises by more than 8 points, two runs, "
                    "between neighbours)")


def e30_gains_more(c: Context) -> Finding | None:
    s30 = c.results.table9_scenario()
    if s30 is None or "table9" not in c.studies:
        return None
    sr = {lab: c.sr(lab, s30) for lab in ("D", "D_30", "E", "E_30")}
    gain_d, gain_e = sr["D_30"] - sr["D"], sr["E_30"] - sr["E"]
    failed = [r for lab in ("E", "E_30") for r in c.results.records(lab, s30.name)
              if not reached_all(r)]
    turns_only = sum(r["metrics"][4] > 0 and sum(r["metrics"][5:]) == 0 for r in failed)
    return _finding(
        "e30_gains_more", "E_30 gains much more than D_30 from the larger population",
        gain_e >= gain_d + 20,
        f"{s30.name}: E {sr['E']:.0f}% -> E_30 {sr['E_30']:.0f}% (gain {gain_e:+.0f}); "
        f"D {sr['D']:.0f}% -> D_30 {sr['D_30']:.0f}% (gain {gain_d:+.0f}); holds when E's "
        f"gain exceeds D's by at least 20 points (paper: +76 vs +8). Failed runs of E and "
        f"E_30: {len(failed)}, of which {turns_only} end with turn violations only")


def c_worst(c: Context) -> Finding | None:
    main = c.main
    if not ("C" in main and len(main) > 1 and "main" in c.studies):
        return None
    losses = {lab: sum(m.losses(lab) for m in c.matrices.values()) for lab in main}
    hard = [s for s in c.scenarios if len(s.missiles) >= 15]
    lowest = all(c.sr("C", s) <= min(c.sr(lab, s) for lab in main) for s in hard)
    most = losses["C"] >= max(losses.values())
    seq = ", ".join(f"{len(s.missiles)}: {c.sr('C', s):.0f}%" for s in c.scenarios)
    return _finding(
        "c_worst", "C is worst", lowest and most,
        f"C's SR {seq}, the lowest (or tied) on every scenario with 15 missiles or more: "
        f"{'yes' if lowest else 'no'}; SFDRP losses (black cells) summed over the "
        f"scenarios: C {losses['C']}, most of the others "
        f"{max(v for k, v in losses.items() if k != 'C')} (holds when both; the paper "
        "itself has C beating A on the 7-missile scenario)")


def new6_sfdrp_best(c: Context) -> Finding | None:
    rivals = [lab for lab in ("A", "B", "C", "D", "E") if lab in c.main]
    if "New_6" not in c.main or not rivals or not c.matrices:
        return None
    parts, ok = [], True
    for name, mtx in c.matrices.items():
        if "New_6" not in mtx.labels:
            continue
        i = mtx.labels.index("New_6")
        not_better = [lab for lab in rivals if lab in mtx.labels
                      and mtx.verdict[i, mtx.labels.index(lab)] != sfdrp.BETTER]
        ok &= not not_better
        parts.append(f"{name}: not better than {', '.join(not_better)}" if not_better
                     else f"{name}: better than all")
    return _finding("new6_sfdrp_best", "New_6 is statistically better than every compared "
                    "planner A-E (SFDRP, every scenario)", ok, "; ".join(parts))


def new6_beats_e(c: Context) -> Finding | None:
    if not ({"New_6", "E"} <= set(c.main) and c.matrices):
        return None
    verdicts = {name: m.verdict[m.labels.index("New_6"), m.labels.index("E")]
                for name, m in c.matrices.items() if {"New_6", "E"} <= set(m.labels)}
    return _finding("new6_beats_e", "New_6 outperforms E in all scenarios (SFDRP)",
                    all(v == sfdrp.BETTER for v in verdicts.values()),
                    "; ".join(f"{k}: {sfdrp.VERDICT_NAMES[int(v)]}" for k, v in verdicts.items()))


def e_beats_d(c: Context) -> Finding | None:
    if not ({"D", "E"} <= set(c.main) and len(c.matrices) >= 2):
        return None
    names = [s.name for s in c.scenarios if s.name in c.matrices][1:]
    verdicts = {n: c.matrices[n].verdict[c.matrices[n].labels.index("E"),
                                         c.matrices[n].labels.index("D")] for n in names}
    return _finding("e_beats_d", "E is significantly better than D in the latter four "
                    "scenarios (SFDRP)", all(v == sfdrp.BETTER for v in verdicts.values()),
                    "; ".join(f"{k}: {sfdrp.VERDICT_NAMES[int(v)]}" for k, v in verdicts.items()))


def fig10_population(c: Context) -> Finding | None:
    scen = c.scenarios
    if "fig10" not in c.studies or not scen:
        return None
    lo, hi = FIG10_POPULATIONS[0], FIG10_POPULATIONS[-1]

    def mean_of(n: int, what: str) -> float:
        values = [getattr(c.results.stats(fig10_label(n), s.name), what) for s in scen]
        got = [v for v in values if v is not None]
        return float(np.mean(got)) if got else math.nan

    sr_lo, sr_hi = mean_of(lo, "sr_pct"), mean_of(hi, "sr_pct")
    et_lo, et_hi = mean_of(lo, "et_s"), mean_of(hi, "et_s")
    return _finding("fig10_population", f"SR and ET grow with N_p (Fig. 10: N_p = {hi} "
                    f"against {lo})", sr_hi > sr_lo and et_hi > et_lo,
                    f"mean SR over the scenarios {sr_lo:.1f}% (N_p = {lo}) -> {sr_hi:.1f}% "
                    f"(N_p = {hi}); mean ET {et_lo:.3f} s -> {et_hi:.3f} s")


def nd6_sufficient(c: Context) -> Finding | None:
    if "New_6" not in c.main or "main" not in c.studies:
        return None
    parts, ok = [], True
    for s in c.scenarios:
        st = c.results.stats("New_6", s.name)
        if st.final_sr_pct is None or st.check_sr_pct is None:
            continue
        ok &= st.check_sr_pct >= st.final_sr_pct - 10
        parts.append(f"{s.name}: {st.final_sr_pct:.0f}% -> {st.check_sr_pct:.0f}%")
    return _finding("nd6_sufficient", "N_d = 6 is sufficient to detect the zones (New_6's "
                    f"returned paths still succeed when re-checked with N_d = "
                    f"{CHECK_DIVIDING_POINTS})", ok,
                    "SR_f -> SR* of New_6: " + "; ".join(parts) + " (holds when SR* is within "
                    "10 points of SR_f everywhere; a finding of §IV.D drawn from Fig. 9)")


#: The checks, in the order the report lists them.
CHECKS: tuple[Callable[[Context], Finding | None], ...] = (
    new6_best_sr, d_e_degrade, e30_gains_more, c_worst, new6_sfdrp_best, new6_beats_e,
    e_beats_d, fig10_population, nd6_sufficient)


def check_findings(results: Results, matrices: Mapping[str, sfdrp.Matrix]) -> list[Finding]:
    """Every finding the design's planners and studies allow checking."""
    context = Context(results, matrices)
    return [f for f in (check(context) for check in CHECKS) if f is not None]
