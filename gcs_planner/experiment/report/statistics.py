"""The report's figures per (planner, scenario): the records of a design's runs grouped, and
Tables IV-IX's means, run times and success rates with their Wilson intervals."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.experiment.design import TABLE_IX_MISSILES, Design, Task
from gcs_planner.experiment.runner import RUNS_FILE, read_records
from gcs_planner.scenario import Scenario

FloatArray = NDArray[np.float64]
Record = dict[str, Any]


def wilson_interval(hits: int, runs: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate hits / runs, in percent (with 25 runs
    a rate is known to about +-15 points: compare rates with it)."""
    from scipy.stats import binomtest

    ci = binomtest(hits, runs).proportion_ci(confidence_level=0.95, method="wilson")
    return 100.0 * float(ci.low), 100.0 * float(ci.high)


@dataclass(frozen=True)
class Stats:
    """Tables IV-IX's figures for one (planner, scenario): means over the runs where each was
    reached (None: never), mean ET over all runs, and in % of the runs: SR (the paper's count:
    the path the paper's per-generation selection keeps met every preference at some
    generation, i.e. G_t was reached) with its 95 % Wilson interval, SR_f (the run's returned
    path, selected successes first by SPEC §2.11, meets them: at least SR) and SR* (that path
    still holds when re-evaluated with N_d = 60)."""

    runs: int
    gc: float | None
    gs: float | None
    gt: float | None
    et_s: float | None
    sr_pct: float | None
    final_sr_pct: float | None
    check_sr_pct: float | None
    sr_ci: tuple[float, float] | None = None


def _mean_reached(values: Iterable[int | None]) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.mean(got)) if got else None


def holds_finer_check(record: Record) -> bool:
    """The run's returned path succeeds (at its own N_d) and, re-evaluated with N_d = 60, still
    violates no constraint and enters no kill zone (PKill = 0). RRD is not re-checked against
    its preference: it is a sum over the dividing points, so it grows with N_d."""
    check = record["check"]["metrics"]
    return bool(record["success"]) and sum(check[4:]) == 0 and check[1] == 0


def reached_all(record: Record) -> bool:
    """G_t was reached: the run succeeds as the paper counts it."""
    return record["convergence"].get("all") is not None


def stats_of(records: Sequence[Record]) -> Stats:
    if not records:
        return Stats(0, None, None, None, None, None, None, None)
    conv = [r["convergence"] for r in records]
    n = len(records)
    hits = sum(reached_all(r) for r in records)
    return Stats(
        runs=n,
        gc=_mean_reached(c.get("constraints") for c in conv),
        gs=_mean_reached(c.get("primary") for c in conv),
        gt=_mean_reached(c.get("all") for c in conv),
        et_s=float(np.mean([r.get("cpu_s") or r["elapsed_s"] for r in records])),
        sr_pct=100.0 * hits / n,
        final_sr_pct=100.0 * sum(bool(r["success"]) for r in records) / n,
        check_sr_pct=100.0 * sum(holds_finer_check(r) for r in records) / n,
        sr_ci=wilson_interval(hits, n),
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

    @property
    def done(self) -> int:
        """Records found for the design's tasks."""
        return sum(len(g) for g in self.groups.values())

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
