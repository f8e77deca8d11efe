"""Crash safety: SIGKILL the service while jobs are queued and running, restart it on the same
store, and find every finished job intact and every unfinished one resumed or interrupted."""

from __future__ import annotations

from typing import Any

import pytest
from api_helpers import job_status, small_scenario, submit_job, wait_for_job, wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow]

FAKE = {"plan_function": "api_fakes:fake_plan", "workers": 1, "max_queue": 10,
        "worker_nice": 0, "cancel_grace_s": 0.4}


def test_a_killed_service_keeps_finished_jobs_and_resumes_unfinished_ones(
    service_factory: Any,
) -> None:
    first = service_factory(**FAKE).start()
    with first.client() as http:
        done = submit_job(http, small_scenario("fake"))
        finished = wait_for_job(http, done, "succeeded")
        running = submit_job(http, small_scenario("slow-0.05", generations=400))
        waiting = [submit_job(http, small_scenario("slow-0.01", generations=20)) for _ in range(2)]
        wait_until(lambda: (job_status(http, running)["progress"] or {}).get("generation", 0) > 1,
                   15, what="the long job to run")
        assert all(job_status(http, job)["status"] == "queued" for job in waiting)
    first.kill()
    # the orphaned worker notices its parent is gone and exits by itself
    wait_until(first.children_gone, 10, what="the old worker processes to exit")

    second = service_factory(first.store, **FAKE).start()
    with second.client() as http:
        again = job_status(http, done)
        assert again["status"] == "succeeded"
        assert again["result"] == finished["result"]
        assert again["finished_at"] == finished["finished_at"]
        resumed = wait_for_job(http, running, "running")
        assert resumed["attempts"] == 2  # started once before the crash, once now
        assert http.delete(f"/plan/{running}").json()["status"] == "cancelled"
        for job in waiting:
            doc = wait_for_job(http, job, "succeeded")
            assert doc["attempts"] == 1 and doc["result"]["input"]["name"] == "slow-0.01"
        listing = http.get("/plans").json()
        assert {job["status"] for job in listing["jobs"]} <= {"succeeded", "cancelled"}
        assert listing["total"] == 4


def test_without_resume_a_restart_marks_unfinished_jobs_interrupted(
    service_factory: Any,
) -> None:
    first = service_factory(**FAKE).start()
    with first.client() as http:
        running = submit_job(http, small_scenario("slow-0.05", generations=400))
        waiting = submit_job(http, small_scenario("fake"))
        wait_for_job(http, running, "running")
    first.kill()
    second = service_factory(first.store, **FAKE, resume_on_restart="false").start()
    with second.client() as http:
        for job, was in ((running, "running"), (waiting, "queued")):
            doc = job_status(http, job)
            assert doc["status"] == "interrupted"
            assert doc["error"] == f"interrupted: the service stopped while the job was {was}"
            assert doc["finished_at"] is not None
