"""gcs-planner: threat- and terrain-aware 3-D path planning for UAVs, with MAVLink mission upload.

>>> from gcs_planner import load_scenario, plan
>>> result = plan(load_scenario("scenarios/paper-120.json"))
>>> result.success, result.metrics["path_length_ratio"]

The names below load on first use (PEP 562), so that importing a light module of the package
(``gcs_planner.threads``, ``gcs_planner.errors``) does not load numpy: the CLI and the service's
workers choose BLAS's thread count before numpy starts it (gcs_planner.threads).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs_planner.errors import GcsPlannerError, ScenarioError
    from gcs_planner.planners import ALGORITHMS, plan
    from gcs_planner.result import PlanResult, Progress, load_result
    from gcs_planner.scenario import Scenario, load_scenario

#: Each public name and the module it comes from.
_EXPORTS = {
    "ALGORITHMS": "gcs_planner.planners", "plan": "gcs_planner.planners",
    "GcsPlannerError": "gcs_planner.errors", "ScenarioError": "gcs_planner.errors",
    "PlanResult": "gcs_planner.result", "Progress": "gcs_planner.result",
    "load_result": "gcs_planner.result",
    "Scenario": "gcs_planner.scenario", "load_scenario": "gcs_planner.scenario",
}

__all__ = [
    "ALGORITHMS", "GcsPlannerError", "PlanResult", "Progress", "Scenario", "ScenarioError",
    "load_result", "load_scenario", "plan",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gcs_planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
