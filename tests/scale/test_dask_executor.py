"""Planning jobs on a Dask cluster (GCS_EXECUTOR=dask://HOST:PORT, SPEC §9): the service, a real
process, hands its jobs to a LocalCluster of worker processes on loopback; progress comes back
over SSE, a cancel stops the task, and a seeded plan is the one the local workers make."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import pytest
from api_helpers import (
    free_port,
    job_status,
    read_job_events,
    small_scenario,
    submit_job,
    wait_for_job,
)

from gcs_planner.errors import ClusterError

pytestmark = [pytest.mark.network, pytest.mark.slow]

FAKE = {"plan_function": "api_fakes:fake_plan", "workers": 2, "worker_nice": 0,
        "cancel_grace_s": 2.0, "progress_interval_s": 0.0}


def _dask(address: str) -> str:
    return address.replace("tcp://", "dask://", 1)


def test_a_job_on_the_cluster_sends_progress_over_sse_and_a_cancel_stops_its_task(
        dask_scheduler: str, database: str, instances: Any) -> None:
    # the deployment of docker/compose.yaml: a PostgreSQL store, jobs on the cluster
    service = instances(database, executor=_dask(dask_scheduler), **FAKE).start()
    with service.client() as http:
        quick = submit_job(http, small_scenario("fake", generations=5))
        job = submit_job(http, small_scenario("slow-0.05", generations=400))
        seen: list[tuple[str, dict[str, Any]]] = []
        progressing = threading.Event()
        reader = threading.Thread(target=read_job_events, args=(service.url, job, seen,
                                                            progressing))
        reader.start()
        assert progressing.wait(60), f"no progress from the cluster over SSE: {seen}"
        cancelled = http.delete(f"/plan/{job}")
        assert cancelled.status_code == 200, cancelled.text
        assert cancelled.json()["status"] == "cancelled"
        reader.join(60)
        assert not reader.is_alive(), "the stream did not end"
        doc = job_status(http, job)
        done = wait_for_job(http, quick, "succeeded")
    generations = [event["generation"] for kind, event in seen if kind == "progress"]
    assert generations == sorted(generations) and len(generations) >= 2
    assert seen[-1][0] == "end" and seen[-1][1]["status"] == "cancelled"
    # the planner itself stopped (its should_stop read the job's stop event): a partial result
    assert doc["result"]["stopped_early"] is True
    assert generations[-1] <= len(doc["result"]["history"]) < 400
    assert done["result"]["input"]["name"] == "fake" and len(done["result"]["history"]) == 5


def test_a_seeded_plan_on_the_cluster_is_the_one_the_local_workers_make(
        dask_scheduler: str, instances: Any, tmp_path: Path) -> None:
    scenario = small_scenario("seeded", generations=6, population=8, seed=7,
                              algorithm="separate-jade")
    results = []
    for executor in ("local", _dask(dask_scheduler)):
        store = f"sqlite:///{tmp_path / executor.partition(':')[0]}.sqlite3"
        service = instances(store, executor=executor, workers=1, worker_nice=0).start()
        with service.client() as http:
            results.append(wait_for_job(http, submit_job(http, scenario), "succeeded",
                                       timeout=120)["result"])
        service.stop()
    local, on_cluster = ({k: v for k, v in r.items() if k != "elapsed_s"} for r in results)
    assert on_cluster == local
    assert len(local["history"]) == 6 and local["seed"] == 7


def test_a_service_whose_scheduler_cannot_be_reached_says_so(instances: Any,
                                                            tmp_path: Path) -> None:
    service = instances(f"sqlite:///{tmp_path / 'jobs.sqlite3'}",
                        executor=f"dask://127.0.0.1:{free_port()}", dask_timeout_s=1.0)
    with pytest.raises(AssertionError, match="the service exited"):
        service.start(timeout=60)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in service.log_path.read_text()


def test_executor_settings_take_local_or_a_scheduler_address() -> None:
    from api.settings import Settings
    from gcs_planner.cluster import scheduler_address

    assert Settings(executor="LOCAL").executor == "local"
    assert Settings(executor="dask://planner-dask:8786").executor == "dask://planner-dask:8786"
    assert scheduler_address("dask://planner-dask:8786") == "tcp://planner-dask:8786"
    assert scheduler_address("10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    assert scheduler_address("tls://[::1]:8786") == "tls://[::1]:8786"
    with pytest.raises(ValueError, match="GCS_EXECUTOR must be local or dask://HOST:PORT"):
        Settings(executor="dask://no-port")
    with pytest.raises(ClusterError, match="not a Dask scheduler address"):
        scheduler_address("http://host:99999")
