"""The committed report of the paper's comparison (reports/paper/, `make paper`) belongs to the
current scenario files and design, and its records re-evaluate to their stored metrics."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from repo_paths import REPO_ROOT, SCENARIOS

from gcs_planner import load_scenario
from gcs_planner.evaluation import kernels_enabled
from gcs_planner.experiment.design import (
    MAIN_LABELS,
    SPEC_REVISION,
    STUDIES,
    Design,
    load_scenarios,
)
from gcs_planner.experiment.runner import RUNS_FILE, read_records, reevaluate

REPORT = REPO_ROOT / "reports" / "paper"


def committed() -> list[dict[str, Any]]:
    return read_records(REPORT / RUNS_FILE)


def test_the_committed_runs_are_every_run_of_the_design_on_the_current_scenario_files() -> None:
    design = Design(load_scenarios(sorted(SCENARIOS.glob("paper-*.json"))), MAIN_LABELS, STUDIES,
                    runs=25, generations=None)
    assert sorted(r["key"] for r in committed()) == sorted(t.key for t in design.tasks())


def test_committed_runs_re_evaluate_to_their_stored_metrics_exactly() -> None:
    records = committed()[::25]  # 62 of them: every planner, scenario and study
    assert {r["label"] for r in records} >= set(MAIN_LABELS)
    scenarios = {name: load_scenario(SCENARIOS / f"{name}.json")
                 for name in {r["scenario"] for r in records}}
    for record in records:
        scenario = scenarios[record["scenario"]]
        ours = [reevaluate(record, scenario), reevaluate(record, scenario, n_dividing=60)]
        stored = [record["metrics"], record["check"]["metrics"]]
        if kernels_enabled():  # as the report was made: the same bits
            assert ours == stored, record["key"]
        else:  # the numpy reference rounds the Shekel sums differently in the last bits
            np.testing.assert_allclose(ours, stored, rtol=1e-9, atol=1e-12)


def test_the_committed_report_states_the_spec_it_ran_under_and_its_wall_time() -> None:
    assert f"Ran under SPEC {SPEC_REVISION}." in (REPORT / "README.md").read_text()
    last = json.loads((REPORT / "meta.json").read_text())["invocations"][-1]
    assert last["spec"] == SPEC_REVISION
    assert last["executed"] == last["total"] == 1550 and last["wall_s"] > 0
