"""plan.prepare: what a long-lived process loads once, before its first plan."""

from __future__ import annotations

import os
import subprocess
import sys

from repo_paths import REPO_ROOT

from gcs_planner.planners import plan, prepare_process

PROBE = ("import sys\nfrom gcs_planner.planners import plan\n"
         "wanted = ('scipy.ndimage', 'scipy.sparse.csgraph')\n"
         "before = [m for m in wanted if m in sys.modules]\n"
         "plan.prepare()\n"
         "print(before, [m for m in wanted if m in sys.modules])")


def test_the_library_plan_offers_prepare_process() -> None:
    assert plan.prepare is prepare_process  # type: ignore[attr-defined]


def test_prepare_loads_the_scipy_modules_of_the_free_space_analysis_in_a_new_process() -> None:
    env = {k: v for k, v in os.environ.items() if k != "GCS_PLANNER_KERNELS"}
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300, check=True)
    assert done.stdout.strip().splitlines()[-1] == (
        "[] ['scipy.ndimage', 'scipy.sparse.csgraph']")
