"""Two service instances on one PostgreSQL store (SPEC §9): a job submitted to one is followed
and cancelled through the other; a killed instance's job is finished by the other; a burst of
jobs across both is planned once each. Real processes, a real server, generous deadlines."""

from __future__ import annotations

import threading
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from api_helpers import (
    job_status,
    read_job_events,
    small_scenario,
    submit_job,
    wait_for_job,
    wait_until,
)

pytestmark = [pytest.mark.network, pytest.mark.slow]

FAKE = {"plan_function": "api_fakes:fake_plan", "workers": 1, "max_queue": 10,
        "worker_nice": 0, "cancel_grace_s": 0.4, "progress_interval_s": 0.0}


def test_a_job_submitted_to_one_instance_is_followed_and_cancelled_through_the_other(
        database: str, instances: Any) -> None:
    first = instances(database, **FAKE).start()
    with first.client() as http:  # the only instance yet: the job runs here
        job = submit_job(http, small_scenario("slow-0.05", generations=400))
        wait_for_job(http, job, "running")
    second = instances(database, **FAKE).start()
    seen: list[tuple[str, dict[str, Any]]] = []
    progressing = threading.Event()
    reader = threading.Thread(target=read_job_events, args=(second.url, job, seen, progressing))
    reader.start()
    assert progressing.wait(60), f"no progress over the second instance's SSE: {seen}"
    with second.client() as http:
        cancelled = http.delete(f"/plan/{job}")
        assert cancelled.status_code == 200, cancelled.text
        assert cancelled.json()["status"] == "cancelled"
    reader.join(60)
    assert not reader.is_alive(), "the stream did not end"
    kinds = [kind for kind, _ in seen]
    assert kinds[0] == "status" and seen[0][1]["status"] == "running"
    assert kinds[-1] == "end" and seen[-1][1]["status"] == "cancelled"
    generations = [doc["generation"] for kind, doc in seen if kind == "progress"]
    assert generations == sorted(generations) and len(generations) >= 2
    with first.client() as http:  # the instance that ran it stopped the planner
        doc = job_status(http, job)
    assert doc["status"] == "cancelled" and doc["attempts"] == 1
    assert doc["result"]["stopped_early"] is True
    assert generations[-1] <= len(doc["result"]["history"]) < 400


def test_the_job_of_a_killed_instance_is_finished_by_the_other(
        database: str, instances: Any) -> None:
    first = instances(database, **FAKE).start()
    with first.client() as http:
        job = submit_job(http, small_scenario("slow-0.05", generations=300))
        wait_for_job(http, job, "running")
        wait_until(lambda: (job_status(http, job)["progress"] or {}).get("generation", 0) >= 2,
                   30, what="the job to make progress on the first instance")
    second = instances(database, **FAKE).start()
    with second.client() as http:
        assert job_status(http, job)["status"] == "running"  # still on the first instance
    first.kill()
    with second.client() as http:
        doc = wait_for_job(http, job, "succeeded", timeout=120)
        assert doc["attempts"] == 2  # started on the first instance, then on the second
        assert doc["result"]["input"]["name"] == "slow-0.05"
        assert len(doc["result"]["history"]) == 300  # run again from the start, to its end
        assert http.get("/plans").json()["total"] == 1


def test_a_burst_of_jobs_across_two_instances_is_planned_once_each(
        database: str, instances: Any, tmp_path: Path) -> None:
    runs = tmp_path / "runs.log"
    settings = {**FAKE, "plan_function": "scale_fakes:counted_plan", "workers": 2,
                "max_queue": 500, "run_log": runs, "progress_interval_s": 0.1}
    both = [instances(database, **settings).start(), instances(database, **settings).start()]
    names = [f"burst-{k}" for k in range(200)]

    def submit_one(k: int) -> str:
        with both[k % 2].client() as http:
            return submit_job(http, small_scenario(names[k], generations=3))

    with ThreadPoolExecutor(16) as pool:
        ids = list(pool.map(submit_one, range(len(names))))
    assert len(set(ids)) == len(names)

    def all_done() -> bool:
        with both[0].client() as http:
            listing = http.get("/plans", params={"status": "succeeded", "limit": 1}).json()
        return bool(listing["total"] == len(names))

    wait_until(all_done, 300, 0.5, "every job of the burst to succeed")
    lines = [line.split() for line in runs.read_text().splitlines()]
    assert Counter(name for name, _, _ in lines) == Counter(names)  # each exactly once
    instances_that_planned = {int(parent) for _, _, parent in lines}
    assert instances_that_planned == {service.process.pid for service in both
                                      if service.process is not None}  # the work was shared
    with both[1].client() as http:
        for job_id in ids[::20]:
            doc = job_status(http, job_id)
            assert doc["status"] == "succeeded" and doc["attempts"] == 1
