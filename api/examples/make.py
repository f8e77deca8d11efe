"""Writes the OpenAPI example job (api/examples/job-paper-7.json): scenarios/paper-7.json planned
by separate-jade (seeded, no wall-clock budget: the same path on every machine) for 20
generations, as GET /plan/{id} answers it once it has succeeded.

    python api/examples/make.py
"""

from __future__ import annotations

import json
from pathlib import Path

from api.models import JobStatus
from api.store import JobRecord
from gcs_planner.planners import plan
from gcs_planner.scenario import load_scenario

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def main() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper-7.json").with_planner(
        algorithm="separate-jade", generations=20)
    result = plan(scenario)
    record = JobRecord(id="4f6c2a9e8b7d4c1fa3e5d6b7c8a9f0e1", status="succeeded",
                       created_at=1766016000.0, started_at=1766016000.05,
                       finished_at=1766016000.05 + result.elapsed_s, attempts=1,
                       scenario_name=scenario.name, result=result.to_dict())
    progress = {"generation": 20, "generations": 20, "metrics": result.metrics,
                "success": result.success, "feasible": result.feasible,
                "elapsed_s": result.elapsed_s}
    doc = JobStatus(**{**dict(JobStatus.of(record, progress)), "result": record.result})
    text = json.dumps(doc.model_dump(mode="json"), indent=1)
    (HERE / "job-paper-7.json").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
