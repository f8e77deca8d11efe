"""A bounded schemathesis run over /openapi.json against a live service (fake planner): no 5xx,
every response as documented (status, content type, headers, body schema)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from api_helpers import free_port

pytestmark = [
    pytest.mark.network, pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("schemathesis") is None,
                       reason="needs schemathesis (pip install -e '.[dev]')"),
]


def test_the_api_keeps_its_openapi_contract_under_generated_requests(
    service_factory: Any, tmp_path: Path,
) -> None:
    # Uploads may go only to a live mock autopilot: a 502/504 is the documented answer for a
    # vehicle that refuses or is silent (the end-to-end test covers it), so that no 5xx the run
    # may see comes from anything but the service itself.
    mock_port = free_port()
    service = service_factory(
        args=("--with-mock-autopilot", f"udpin:127.0.0.1:{mock_port}"),
        plan_function="api_fakes:fake_plan", workers=1, max_queue=4, worker_nice=0,
        max_generations=50, max_waypoints=20, max_population=20, max_threats=20,
        upload_allow=f"127.0.0.1:{mock_port}",
    ).start()
    done = subprocess.run(
        [sys.executable, "-m", "schemathesis.cli", "run", f"{service.url}/openapi.json",
         "--checks", "all",
         # a schema cannot say that bounds.x must be increasing or that start must lie inside
         # the bounds: schema-valid scenarios may rightly get 422
         "--exclude-checks", "positive_data_acceptance,use_after_free",
         # (and DELETE /plan/{id} cancels a job, SPEC §6: the cancelled job stays readable)
         # 8 s reach every phase (examples, coverage, fuzzing, stateful: some 600 cases);
         # fuzzing and stateful testing repeat until the budget is spent, and the long run is
         # `make fuzz` (bench/fuzz_service.py, two minutes)
         "--max-examples", "15", "--workers", "1", "--max-time", "8", "--seed", "6",
         "--request-timeout", "10", "--no-color"],
        capture_output=True, text=True, timeout=100, check=False, cwd=tmp_path,
    )
    report = done.stdout[-6000:] + done.stderr[-2000:]
    assert done.returncode == 0, report
    assert "passed" in done.stdout, report
