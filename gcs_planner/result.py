"""Planning results (SPEC §3, version 1) and per-generation progress reports."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs_planner.errors import ResultError, ScenarioError
from gcs_planner.scenario import Scenario

METRIC_KEYS = (
    "path_length_ratio", "kill", "radar", "altitude",
    "turn_violations", "slope_violations", "terrain_violations", "map_violations",
)


@dataclass(frozen=True)
class Progress:
    """What a planner reports after each generation (1-based ``generation``)."""

    generation: int
    generations: int
    metrics: dict[str, float]
    success: bool
    feasible: bool
    elapsed_s: float


@dataclass(frozen=True)
class PlanResult:
    """The best path a run found over all its generations, with how it got there."""

    scenario: Scenario
    algorithm: str
    seed: int
    parameters: dict[str, int]
    success: bool
    feasible: bool
    path: list[list[float]]
    fixed_points: list[list[float]]
    metrics: dict[str, float]
    convergence: dict[str, int | None]
    history: list[dict[str, float]]
    elapsed_s: float
    stopped_early: bool = False
    #: the dense check of the path (gcs_planner.verification.Verification.to_dict)
    verification: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "version": 1,
            "scenario": self.scenario.name,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "parameters": dict(self.parameters),
            "success": self.success,
            "feasible": self.feasible,
            "path": [list(map(float, p)) for p in self.path],
            "fixed_points": [list(map(float, p)) for p in self.fixed_points],
            "metrics": dict(self.metrics),
            "convergence": dict(self.convergence),
            "history": [dict(h) for h in self.history],
            "elapsed_s": self.elapsed_s,
            "stopped_early": self.stopped_early,
            "input": self.scenario.model_dump(mode="json"),
        }
        if self.verification is not None:
            doc["verification"] = dict(self.verification)
        doc.update(self.extra)
        return doc

    def to_json(self, *, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, doc: Any) -> PlanResult:
        if not isinstance(doc, dict):
            raise ResultError("a result document must be a JSON object")
        if doc.get("version") != 1:
            raise ResultError(f"version: unsupported result version {doc.get('version')!r}")
        missing = [k for k in ("input", "path", "metrics", "algorithm") if k not in doc]
        if missing:
            raise ResultError(f"{missing[0]}: missing from the result document")
        try:
            scenario = Scenario.from_dict(doc["input"])
        except ScenarioError as exc:
            raise ResultError(f"input.{exc.field}: {exc.message}") from None
        path = doc["path"]
        if not isinstance(path, list) or len(path) < 2 or not all(
            isinstance(p, list) and len(p) == 3 for p in path
        ):
            raise ResultError("path: must be a list of at least two [x, y, z] points")
        known = {
            "version", "scenario", "algorithm", "seed", "parameters", "success", "feasible",
            "path", "fixed_points", "metrics", "convergence", "history", "elapsed_s",
            "stopped_early", "input", "verification",
        }
        return cls(
            scenario=scenario,
            algorithm=str(doc["algorithm"]),
            seed=int(doc.get("seed", scenario.planner.seed)),
            parameters=dict(doc.get("parameters", {})),
            success=bool(doc.get("success", False)),
            feasible=bool(doc.get("feasible", False)),
            path=[[float(v) for v in p] for p in path],
            fixed_points=[[float(v) for v in p] for p in doc.get("fixed_points", [])],
            metrics=dict(doc["metrics"]),
            convergence=dict(doc.get("convergence", {})),
            history=list(doc.get("history", [])),
            elapsed_s=float(doc.get("elapsed_s", 0.0)),
            stopped_early=bool(doc.get("stopped_early", False)),
            verification=dict(doc["verification"]) if isinstance(doc.get("verification"), dict)
            else None,
            extra={k: v for k, v in doc.items() if k not in known},
        )


def load_result(path: str | Path) -> PlanResult:
    """Read a result file written by ``gcs-planner plan``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ResultError(f"cannot read {path}: {exc.strerror}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path} is not valid JSON: {exc}") from None
    return PlanResult.from_dict(doc)
