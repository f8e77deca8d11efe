"""Schemathesis against a live service for a fixed time (default 120 s): every phase, the
stateful one following the OpenAPI links (submit a plan, then get, follow, export, upload,
list uploads, cancel it), all checks. Pass: no 5xx, no answer outside the schema, and the job
list healthy afterwards (GET /plans and GET /plan/{id} of every job listed answer 200).

    python bench/fuzz_service.py [--seconds 120]

It starts its own service on loopback (the fake planner of the tests, so that jobs finish and
the links can be followed quickly, with a mock autopilot for uploads) and stops it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "api"))

from api_helpers import ServiceProcess, free_port  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=int, default=120, help="schemathesis' time budget")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gcs-fuzz-") as tmp:
        mock_port = free_port()
        service = ServiceProcess(
            Path(tmp) / "jobs.sqlite3", log=Path(tmp) / "service.log",
            args=("--with-mock-autopilot", f"udpin:127.0.0.1:{mock_port}"),
            plan_function="api_fakes:fake_plan", workers=1, max_queue=8, worker_nice=0,
            # the committed example scenarios fit, so the stateful phase starts from real jobs
            max_generations=200, max_waypoints=20, max_population=20, max_threats=40,
            upload_allow=f"127.0.0.1:{mock_port}", upload_timeout_s=0.3,
        )
        service.start()
        try:
            done = subprocess.run(
                [sys.executable, "-m", "schemathesis.cli", "run", f"{service.url}/openapi.json",
                 "--checks", "all",
                 # a schema cannot say that bounds.x must increase or that the start must lie
                 # inside the bounds: schema-valid scenarios may rightly get 422; and
                 # DELETE /plan/{id} cancels a job, SPEC §6: the cancelled job stays readable
                 "--exclude-checks", "positive_data_acceptance,use_after_free",
                 "--phases", "examples,coverage,fuzzing,stateful",
                 "--max-time", str(args.seconds), "--workers", "1", "--seed", str(args.seed),
                 "--request-timeout", "20", "--no-color"],
                cwd=tmp, check=False, timeout=args.seconds * 3 + 120,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
            )
            with httpx.Client(base_url=service.url, timeout=10) as http:
                listing = http.get("/plans", params={"limit": 500})
                healthy = listing.status_code == 200 and all(
                    http.get(f"/plan/{job['id']}").status_code == 200
                    for job in listing.json()["jobs"])
                total = listing.json().get("total") if listing.status_code == 200 else None
        finally:
            service.stop()
        log = (Path(tmp) / "service.log").read_text(errors="replace")
        tracebacks = log.count("Traceback")
    print(f"schemathesis exit {done.returncode}; job list healthy: {healthy} ({total} jobs); "
          f"tracebacks in the service log: {tracebacks}")
    ok = done.returncode == 0 and healthy
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
