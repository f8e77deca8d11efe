"""The service in process (TestClient) with real worker processes running the fake planner."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from api_helpers import (
    TestClient,
    small_scenario,
    sse_events,
    submit_job,
    wait_for_job,
    wait_until,
)

from api.main import create_app
from api.settings import Settings


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(
        store=new_store_url("service"), workers=1, max_queue=2, plan_function="api_fakes:fake_plan",
        cancel_grace_s=0.4, progress_interval_s=0.0, max_generations=500, worker_nice=0,
        max_body_bytes=50_000,
    )
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def test_a_submitted_plan_is_accepted_at_once_and_then_succeeds(client: Any) -> None:
    response = client.post("/plan", json=small_scenario("slow-0.01", generations=20))
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/plan/{job['id']}"
    assert job["status"] in ("queued", "running")  # the answer did not wait for the planner
    done = wait_for_job(client, job["id"], "succeeded", timeout=20)
    assert done["progress"]["generation"] == done["progress"]["generations"] == 20
    assert done["result"]["version"] == 1
    assert done["result"]["input"]["name"] == "slow-0.01"
    assert done["attempts"] == 1 and done["error"] is None
    assert done["finished_at"] >= done["started_at"] >= done["created_at"]


def test_progress_is_streamed_as_server_sent_events_until_the_end(client: Any) -> None:
    job = submit_job(client, small_scenario("slow-0.02", generations=15))
    with client.stream("GET", f"/plan/{job}/events") as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        events = list(sse_events(stream.iter_lines()))
    kinds = [kind for kind, _ in events]
    assert kinds[0] == "status" and kinds[-1] == "end"
    generations = [doc["generation"] for kind, doc in events if kind == "progress"]
    assert generations == sorted(generations) and generations[-1] == 15
    assert events[-1][1]["status"] == "succeeded"


def test_the_events_of_a_finished_job_are_its_state_its_last_progress_and_the_end(
        client: Any) -> None:
    job = submit_job(client, small_scenario())
    wait_for_job(client, job, "succeeded", timeout=20)
    response = client.get(f"/plan/{job}/events")
    lines = response.text.splitlines()
    assert [line for line in lines if line.startswith("event:")] == [
        "event: status", "event: progress", "event: end"]
    assert "id: 10" in lines  # the last generation of 10


def test_cancelling_a_running_job_stops_it_and_keeps_the_best_path_so_far(client: Any) -> None:
    job = submit_job(client, small_scenario("slow-0.05", generations=400))
    wait_until(lambda: (client.get(f"/plan/{job}").json()["progress"] or {}).get(
        "generation", 0) >= 2, 10, what="the job to make progress")
    response = client.delete(f"/plan/{job}")
    assert response.status_code == 200
    doc = client.get(f"/plan/{job}").json()
    assert doc["status"] == "cancelled"
    assert doc["result"]["stopped_early"] is True  # the best path so far is kept
    assert 2 <= len(doc["result"]["history"]) < 400


# the planner would sleep for 400 x 30 s: only the kill after cancel_grace_s ends the job before
# this liveness bound
@pytest.mark.timeout(90)
def test_a_job_that_ignores_the_stop_request_is_killed_after_the_grace_time(client: Any) -> None:
    job = submit_job(client, small_scenario("stubborn-30", generations=400))
    wait_for_job(client, job, "running", timeout=20)
    assert client.delete(f"/plan/{job}").json()["status"] == "cancelled"
    # the worker was replaced: the next job still runs
    follow = submit_job(client, small_scenario())
    wait_for_job(client, follow, "succeeded", timeout=60)


def test_a_full_queue_answers_503_with_retry_after(client: Any) -> None:
    ids = []
    for _ in range(3):  # one runs, two wait
        ids.append(submit_job(client, small_scenario("slow-0.05", generations=400)))
    response = client.post("/plan", json=small_scenario())
    assert response.status_code == 503
    assert int(response.headers["retry-after"]) >= 1
    for job_id in reversed(ids):
        assert client.delete(f"/plan/{job_id}").json()["status"] == "cancelled"
    assert client.get("/healthz").json()["queued"] == 0


def test_a_cancelled_queued_job_never_runs(client: Any) -> None:
    blocker = submit_job(client, small_scenario("slow-0.05", generations=400))
    queued = submit_job(client, small_scenario())
    assert client.delete(f"/plan/{queued}").json()["status"] == "cancelled"
    client.delete(f"/plan/{blocker}")
    doc = client.get(f"/plan/{queued}").json()
    assert doc["status"] == "cancelled" and doc["started_at"] is None and doc["result"] is None


def test_a_failing_planner_fails_the_job_with_its_reason(client: Any) -> None:
    job = submit_job(client, small_scenario("fail"))
    doc = wait_for_job(client, job, "failed", timeout=20)
    assert "told to fail" in doc["error"] and doc["result"] is None


def test_a_worker_that_dies_fails_its_job_and_is_replaced(client: Any) -> None:
    job = submit_job(client, small_scenario("crash"))
    doc = wait_for_job(client, job, "failed", timeout=20)
    assert "worker process died" in doc["error"]
    follow = submit_job(client, small_scenario())
    wait_for_job(client, follow, "succeeded", timeout=60)


def test_jobs_are_listed_newest_first_and_filtered_by_status(client: Any) -> None:
    job = submit_job(client, small_scenario("fail"))
    wait_for_job(client, job, "failed", timeout=20)
    listing = client.get("/plans", params={"status": "failed"}).json()
    assert listing["jobs"][0]["id"] == job
    assert all(item["status"] == "failed" for item in listing["jobs"])
    assert "result" not in listing["jobs"][0]
    everything = client.get("/plans", params={"limit": 2}).json()
    assert len(everything["jobs"]) == 2 and everything["total"] >= listing["total"]


@pytest.mark.parametrize("method,suffix", [
    ("get", ""), ("delete", ""), ("get", "/events"), ("get", "/mission"), ("get", "/uploads"),
])
def test_unknown_job_ids_answer_404(client: Any, method: str, suffix: str) -> None:
    response = getattr(client, method)(f"/plan/no-such-job{suffix}")
    assert response.status_code == 404
    assert "no-such-job" in response.json()["detail"]


def _scenario_with(change: Any) -> dict[str, Any]:
    doc = small_scenario()
    change(doc)
    return doc


@pytest.mark.parametrize("change,loc", [
    (lambda d: d.pop("bounds"), ["body", "bounds"]),
    (lambda d: d["planner"].update(waypoints=2), ["body", "planner", "waypoints"]),
    (lambda d: d["missiles"][0].update(radius=-1), ["body", "missiles", 0, "radius"]),
    (lambda d: d.update(colour="red"), ["body", "colour"]),
    (lambda d: d.update(start=[50, 50]), ["body", "start"]),
    (lambda d: d.update(vias=[[5, 5]]), ["body", "vias", 0]),
    (lambda d: d["planner"].update(waypoints=61), ["body", "planner", "waypoints"]),
    (lambda d: d["planner"].update(population=201), ["body", "planner", "population"]),
    (lambda d: d["planner"].update(generations=501), ["body", "planner", "generations"]),
    (lambda d: d.update(missiles=[{"at": [5, 5]}] * 501), ["body", "missiles"]),
])
def test_invalid_scenarios_get_422_naming_the_field(client: Any, change: Any,
                                                    loc: list[Any]) -> None:
    doc = _scenario_with(change)
    body = json.dumps(doc)
    if len(body) > 50_000:  # the threat cap needs a larger body than this client allows
        pytest.skip("covered with a larger body cap in test_api_limits")
    response = client.post("/plan", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    issue = response.json()["errors"][0]
    assert issue["loc"] == loc and issue["msg"]


@pytest.mark.parametrize("body", [b"{", b"[1, 2]", b'{"bounds": NaN}', b"", b"\xff\xfe"])
def test_malformed_bodies_get_422_naming_the_body(client: Any, body: bytes) -> None:
    response = client.post("/plan", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["loc"][0] == "body"


def test_an_oversized_body_gets_413_naming_the_body(client: Any) -> None:
    doc = small_scenario()
    doc["name"] = "x" * 60_000
    response = client.post("/plan", json=doc)
    assert response.status_code == 413
    assert response.json()["errors"][0]["loc"] == ["body"]

    def chunks() -> Iterator[bytes]:  # no Content-Length: the cap holds for chunked bodies too
        for _ in range(70):
            yield b" " * 1000

    response = client.post("/plan", content=chunks())
    assert response.status_code == 413


def test_the_mission_of_an_unfinished_job_is_409(client: Any) -> None:
    job = submit_job(client, small_scenario("slow-0.05", generations=400))
    response = client.get(f"/plan/{job}/mission", params={"format": "qgc"})
    assert response.status_code == 409
    client.delete(f"/plan/{job}")


@pytest.mark.parametrize("fmt,media,start", [
    ("items", "application/json", "["), ("qgc", "application/json", "{"),
    ("wpl", "text/plain", "QGC WPL 110"), ("geojson", "application/geo+json", "{"),
    ("kml", "application/vnd.google-earth.kml+xml", "<?xml"),
])
def test_a_finished_job_exports_its_mission_in_each_format(client: Any, fmt: str, media: str,
                                                          start: str) -> None:
    job = submit_job(client, small_scenario())
    wait_for_job(client, job, "succeeded", timeout=20)
    response = client.get(f"/plan/{job}/mission", params={"format": fmt})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith(media)
    assert response.text.lstrip().startswith(start)
    assert "attachment" in response.headers["content-disposition"]


def test_an_unknown_mission_format_is_422(client: Any) -> None:
    response = client.get("/plan/whatever/mission", params={"format": "gpx"})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["query", "format"]


@pytest.mark.parametrize("endpoint", [
    "udpout:10.0.0.7:14550", "tcp:example.com:5760", "udpin:0.0.0.0:14550",
])
def test_uploads_to_endpoints_outside_the_allow_list_are_refused_with_403(
    client: Any, endpoint: str
) -> None:
    job = submit_job(client, small_scenario())
    wait_for_job(client, job, "succeeded", timeout=20)
    response = client.post(f"/plan/{job}/upload", json={"endpoint": endpoint})
    assert response.status_code == 403
    assert "not allowed" in response.json()["detail"]
    assert client.get(f"/plan/{job}/uploads").json() == {"uploads": []}


def test_a_malformed_upload_endpoint_is_422(client: Any) -> None:
    response = client.post("/plan/x/upload", json={"endpoint": "serial:/dev/ttyUSB0"})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "endpoint"]


def test_health_is_cheap_and_reports_the_load(client: Any) -> None:
    doc = client.get("/healthz").json()
    assert doc["status"] == "ok" and doc["workers"] == 1 and doc["max_queue"] == 2


def test_the_openapi_document_describes_every_endpoint(client: Any) -> None:
    schema = client.get("/openapi.json").json()
    paths = schema["paths"]
    assert set(paths) >= {"/plan", "/plans", "/plan/{job_id}", "/plan/{job_id}/events",
                          "/plan/{job_id}/mission", "/plan/{job_id}/upload", "/healthz"}
    body = paths["/plan"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/Scenario"}
    assert "PlannerSettings" in schema["components"]["schemas"]
    assert {"202", "413", "422", "503"} <= set(paths["/plan"]["post"]["responses"])
    assert client.get("/docs").status_code == 200


def test_the_store_url_holds_the_jobs(client: Any) -> None:
    from api.store import open_store

    settings = client.app.state.settings
    if settings.store.startswith("sqlite:///"):
        assert Path(settings.store.removeprefix("sqlite:///")).exists()
    listed = client.get("/plans").json()["total"]
    assert listed > 0
    again = open_store(settings.store)  # what another process opening the URL finds
    try:
        assert again.count_jobs() == listed
    finally:
        again.close()
