"""HTTP as clients expect it: one problem+json shape for every error with the request id, input
refused at submission rather than found by a worker, media types, idempotent retries,
conditional GETs and HEAD, gzip, purge and retention, metrics, structured logs."""

from __future__ import annotations

import gzip
import json
import logging
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from api_helpers import TestClient, finished_upload, planned, small_scenario, wait_for_job

from api.logs import JsonLines, request_id_var
from api.main import create_app
from api.settings import Settings

PROBLEM = "application/problem+json"


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(
        store=new_store_url("http"), workers=1, max_queue=4, plan_function="api_fakes:fake_plan",
        cancel_grace_s=0.4, progress_interval_s=0.0, max_generations=500, worker_nice=0,
        retention_days=30,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as test_client:
        yield test_client


def post_json(client: Any, path: str, doc: Any, **headers: str) -> Any:
    return client.post(path, content=json.dumps(doc),
                       headers={"content-type": "application/json", **headers})


def finished_job(client: Any, name: str = "fake") -> str:
    job_id: str = planned(client, small_scenario(name), timeout=20)["id"]
    return job_id


def assert_problem(response: Any, status: int) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    doc: dict[str, Any] = response.json()
    assert doc["status"] == status and doc["title"] and doc["detail"]
    assert doc["request_id"] == response.headers["x-request-id"]
    assert "Traceback" not in response.text
    return doc


def assert_job_list_healthy(client: Any) -> None:
    response = client.get("/plans")
    assert response.status_code == 200, response.text
    for job in response.json()["jobs"]:
        assert client.get(f"/plan/{job['id']}").status_code == 200


# -- the regression cases ----------------------------------------------------------------------
@pytest.mark.parametrize("change,loc", [
    (lambda d: d["bounds"].update(x=[0, 1e308]), ["body", "bounds", "x", 1]),
    (lambda d: d["missiles"][0].update(radius=1e300), ["body", "missiles", 0, "radius"]),
    (lambda d: d["planner"].update(seed=int("9" * 400)), ["body", "planner", "seed"]),
    (lambda d: d["planner"].update(seed=2**64), ["body", "planner", "seed"]),
    (lambda d: d.update(mission={"autopilot": "px4", "altitude_frame": "terrain"}),
     ["body", "mission", "altitude_frame"]),
    (lambda d: d.update(geo={"unit_m": 1e6}), ["body", "bounds"]),
    (lambda d: d["planner"].update(time_budget_s=1e6), ["body", "planner", "time_budget_s"]),
    (lambda d: d.update(vias=[[0.5, 0.5]]), ["body", "vias", 0]),
])
def test_input_that_would_fail_a_job_is_refused_at_submission(client: Any, change: Any,
                                                             loc: list[Any]) -> None:
    doc = small_scenario()
    change(doc)
    problem = assert_problem(post_json(client, "/plan", doc), 422)
    assert loc in [e["loc"] for e in problem["errors"]], problem
    assert_job_list_healthy(client)


def test_an_unknown_algorithm_is_refused_listing_the_known_ones(client: Any) -> None:
    problem = assert_problem(post_json(client, "/plan", small_scenario(algorithm="bogus")), 422)
    (error,) = problem["errors"]
    assert error["loc"] == ["body", "planner", "algorithm"]
    assert "'bogus'" in error["msg"] and "separate-jade" in error["msg"]
    assert error["pointer"] == "#/planner/algorithm"


def test_an_empty_scenario_lists_every_missing_field(client: Any) -> None:
    problem = assert_problem(post_json(client, "/plan", {}), 422)
    assert sorted(e["loc"][1] for e in problem["errors"]) == ["bounds", "goal", "start"]
    assert all(e["type"] == "missing" for e in problem["errors"])


@pytest.mark.parametrize("body,words", [
    (b'{"name": "a", "name": "b"}', "duplicate key 'name'"),
    (b'\xef\xbb\xbf{"name": "a"}', "byte order mark"),
    (b'{"bounds": NaN}', "NaN is not a JSON number"),
])
def test_duplicate_keys_a_bom_and_nan_are_refused(client: Any, body: bytes, words: str) -> None:
    response = client.post("/plan", content=body, headers={"content-type": "application/json"})
    problem = assert_problem(response, 422)
    assert problem["errors"][0]["loc"] == ["body"] and words in problem["errors"][0]["msg"]


def test_a_nul_character_in_a_string_is_refused_at_submission_on_every_store(
        client: Any) -> None:
    # valid JSON that the PostgreSQL store cannot keep: was a 400 from the store (hypothesis)
    problem = assert_problem(post_json(client, "/plan", small_scenario("nul\x00name")), 422)
    (error,) = problem["errors"]
    assert error["loc"] == ["body", "name"] and "NUL character" in error["msg"]
    doc = small_scenario()
    doc["planner"]["a\x00b"] = 1
    assert assert_problem(post_json(client, "/plan", doc), 422)["errors"][0]["loc"] == [
        "body", "planner", "a\x00b"]
    assert_job_list_healthy(client)


@pytest.mark.parametrize("content_type", [None, "text/plain", "application/x-www-form-urlencoded",
                                          "application/json; charset=latin-1"])
def test_a_body_that_is_not_json_gets_415(client: Any, content_type: str | None) -> None:
    headers = {"content-type": content_type} if content_type else {}
    response = client.post("/plan", content=json.dumps(small_scenario()).encode(),
                           headers=headers)
    problem = assert_problem(response, 415)
    assert problem["errors"][0]["loc"] == ["header", "content-type"]
    assert "application/json" in problem["detail"]


def test_the_upload_body_is_parsed_as_strictly(client: Any) -> None:
    job_id = finished_job(client)
    response = client.post(f"/plan/{job_id}/upload", content=b'{"endpoint": "udpout:127.0.0.1:1"}',
                           headers={"content-type": "text/plain"})
    assert_problem(response, 415)
    response = client.post(f"/plan/{job_id}/upload",
                           content=b'{"endpoint": "udpout:127.0.0.1:1", "endpoint": "x"}',
                           headers={"content-type": "application/json"})
    assert "duplicate key" in assert_problem(response, 422)["errors"][0]["msg"]
    response = post_json(client, f"/plan/{job_id}/upload", {"endpoint": "serial", "verify": 3})
    locs = [e["loc"] for e in assert_problem(response, 422)["errors"]]
    assert locs == [["body", "endpoint"], ["body", "verify"]]


# -- one error shape ---------------------------------------------------------------------------
def test_every_error_is_a_problem_document_with_the_request_id(client: Any) -> None:
    assert_problem(client.get("/plan/nope"), 404)
    assert_problem(client.get("/nowhere"), 404)
    assert_problem(client.put("/plan/nope"), 405)
    assert_problem(client.get("/plans", params={"limit": 0}), 422)
    assert_problem(client.get("/plans", params={"status": "bogus"}), 422)
    doc = small_scenario()
    doc["name"] = "x" * 1_100_000
    assert_problem(post_json(client, "/plan", doc), 413)


def test_the_client_request_id_is_echoed_and_a_bad_one_replaced(client: Any) -> None:
    response = client.get("/plan/nope", headers={"X-Request-ID": "ground-station-42"})
    assert response.headers["x-request-id"] == "ground-station-42"
    assert response.json()["request_id"] == "ground-station-42"
    response = client.get("/healthz", headers={"X-Request-ID": "bad id\twith spaces"})
    assert len(response.headers["x-request-id"]) == 32


def test_an_unhandled_exception_is_a_json_500_without_a_traceback(
    client: Any, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
) -> None:
    store = client.app.state.store

    async def broken(**kwargs: Any) -> Any:
        raise RuntimeError("the disk caught fire")

    monkeypatch.setattr(store, "list_jobs", broken)
    with caplog.at_level(logging.ERROR, logger="gcs_planner.service.access"):
        response = client.get("/plans", headers={"X-Request-ID": "fire-1"})
    problem = assert_problem(response, 500)
    assert "caught" not in response.text and problem["request_id"] == "fire-1"
    logged = [r for r in caplog.records if r.exc_info]
    assert logged and "the disk caught fire" in str(logged[0].exc_info[1])


# -- idempotency -------------------------------------------------------------------------------
def test_the_same_idempotency_key_and_body_make_one_job(client: Any) -> None:
    doc = small_scenario("idem")
    first = post_json(client, "/plan", doc, **{"Idempotency-Key": "k-1"})
    again = client.post("/plan", content=json.dumps(doc, indent=2),
                        headers={"content-type": "application/json", "Idempotency-Key": "k-1"})
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert again.headers["idempotent-replayed"] == "true"
    other = post_json(client, "/plan", small_scenario("other"), **{"Idempotency-Key": "k-1"})
    assert assert_problem(other, 422)["errors"][0]["loc"] == ["header", "idempotency-key"]
    listing = client.get("/plans").json()["jobs"]
    assert sum(job["scenario"] == "idem" for job in listing) == 1


def test_a_refused_submission_leaves_its_key_free_for_the_corrected_one(client: Any) -> None:
    bad = small_scenario(algorithm="bogus")
    assert_problem(post_json(client, "/plan", bad, **{"Idempotency-Key": "k-2"}), 422)
    good = post_json(client, "/plan", small_scenario(), **{"Idempotency-Key": "k-2"})
    assert good.status_code == 202


def test_the_same_idempotency_key_replays_an_upload_instead_of_repeating_it(
        client: Any) -> None:
    job_id = finished_job(client)
    # the fake planner's result is not flyable: forced, as the transfer is what is tested here
    # nothing listens there: the transfer fails once no heartbeat has come in stall_timeout_s
    body = {"endpoint": "udpout:127.0.0.1:9", "verify": False, "timeout_s": 0.05,
            "stall_timeout_s": 0.3, "force": True}
    first = post_json(client, f"/plan/{job_id}/upload", body, **{"Idempotency-Key": "u-1"})
    again = post_json(client, f"/plan/{job_id}/upload", body, **{"Idempotency-Key": "u-1"})
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    outcome = finished_upload(client, first)
    assert outcome["status"] == "failed" and "no autopilot heartbeat" in outcome["error"]
    assert len(client.get(f"/plan/{job_id}/uploads").json()["uploads"]) == 1


# -- conditional GET, HEAD, gzip ---------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["", "/mission?format=geojson"])
def test_results_and_missions_have_an_etag_a_304_and_a_head(client: Any, suffix: str) -> None:
    job_id = finished_job(client)
    url = f"/plan/{job_id}{suffix}"
    full = client.get(url)
    etag = full.headers["etag"]
    assert full.status_code == 200 and etag.startswith('W/"')
    assert client.get(url).headers["etag"] == etag
    cached = client.get(url, headers={"If-None-Match": etag})
    assert cached.status_code == 304 and cached.content == b""
    assert client.get(url, headers={"If-None-Match": '"other"'}).status_code == 200
    head = client.head(url, headers={"Accept-Encoding": "identity"})
    assert head.status_code == 200 and head.content == b""
    assert head.headers["etag"] == etag
    assert int(head.headers["content-length"]) == len(full.content)


def test_large_answers_are_gzipped_for_clients_that_ask(client: Any) -> None:
    job_id = finished_job(client)
    raw = client.get(f"/plan/{job_id}", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in raw.headers
    packed = client.get(f"/plan/{job_id}", headers={"Accept-Encoding": "gzip"})
    assert packed.headers["content-encoding"] == "gzip"
    assert packed.json() == raw.json()
    assert len(gzip.compress(raw.content)) < len(raw.content)


# -- purge and retention -----------------------------------------------------------------------
def test_a_finished_job_can_be_purged_with_its_uploads(client: Any) -> None:
    job_id = finished_job(client)
    assert client.delete(f"/plan/{job_id}", params={"purge": "true"}).status_code == 204
    assert_problem(client.get(f"/plan/{job_id}"), 404)
    assert_problem(client.delete(f"/plan/{job_id}", params={"purge": "true"}), 404)
    assert_job_list_healthy(client)


def test_an_active_job_is_not_purged(client: Any) -> None:
    response = post_json(client, "/plan", small_scenario("slow-0.05", generations=400))
    job_id = response.json()["id"]
    problem = assert_problem(client.delete(f"/plan/{job_id}", params={"purge": "true"}), 409)
    assert "cancel it first" in problem["detail"]
    assert client.delete(f"/plan/{job_id}").json()["status"] == "cancelled"


def test_retention_prunes_finished_jobs_older_than_the_setting(client: Any) -> None:
    job_id = finished_job(client)
    manager = client.app.state.manager
    store = client.app.state.store.sync
    store.update_job(job_id, finished_at=time.time() - 31 * 86400.0)
    pruned = client.portal.call(manager.prune)
    assert pruned == [job_id]
    assert_problem(client.get(f"/plan/{job_id}"), 404)


# -- metrics and logs --------------------------------------------------------------------------
def test_metrics_count_jobs_by_state_the_queue_plan_times_and_uploads(client: Any) -> None:
    finished_job(client)
    text = client.get("/metrics").text
    assert 'gcs_planner_jobs{state="succeeded"}' in text
    assert "gcs_planner_queue_length" in text
    assert 'gcs_planner_plan_seconds_count{state="succeeded"}' in text
    assert "gcs_planner_uploads_total" in text or "gcs_planner_uploads" in text


def test_log_lines_are_json_with_the_request_and_job_ids() -> None:
    record = logging.makeLogRecord({"name": "gcs_planner.service", "levelname": "INFO",
                                    "levelno": 20, "msg": "job %s %s",
                                    "args": ("j1", "succeeded"), "job_id": "j1",
                                    "status": "succeeded", "duration_s": 1.5})
    token = request_id_var.set("r1")
    try:
        doc = json.loads(JsonLines().format(record))
    finally:
        request_id_var.reset(token)
    assert doc["msg"] == "job j1 succeeded" and doc["level"] == "info"
    assert (doc["request_id"], doc["job_id"], doc["status"], doc["duration_s"]) == (
        "r1", "j1", "succeeded", 1.5)


def test_the_store_keeps_idempotency_keys_apart_per_scope(job_store: Any) -> None:
    from api.store import IdempotencyRecord

    store = job_store
    assert store.claim_key(IdempotencyRecord("plan", "k", "f1", 10.0), expires_before=0) is None
    assert store.claim_key(IdempotencyRecord("upload:j", "k", "f2", 10.0),
                           expires_before=0) is None
    known = store.claim_key(IdempotencyRecord("plan", "k", "f3", 11.0), expires_before=0)
    assert known is not None and known.fingerprint == "f1" and known.resource is None
    # an expired key is forgotten
    assert store.claim_key(IdempotencyRecord("plan", "k", "f4", 99.0),
                           expires_before=50.0) is None




def test_a_geojson_scenario_is_taken_as_application_geo_json(client: Any) -> None:
    doc = {"type": "FeatureCollection", "properties": {"name": "from-geojson",
                                                        "planner": {"waypoints": 5}},
           "features": [
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [149.1650, -35.3630]},
                "properties": {"role": "start", "alt_m": 584.0}},
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [149.1850, -35.3500]},
                "properties": {"role": "goal"}},
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [149.1750, -35.3560]},
                "properties": {"role": "missile", "radius_m": 100}}]}
    response = client.post("/plan", content=json.dumps(doc),
                           headers={"content-type": "application/geo+json"})
    assert response.status_code == 202, response.text
    assert response.json()["scenario"] == "from-geojson"
    wait_for_job(client, response.json()["id"], "succeeded", timeout=20)
    doc["features"] = doc["features"][1:]
    problem = assert_problem(client.post("/plan", content=json.dumps(doc),
                                         headers={"content-type": "application/geo+json"}), 422)
    assert "start" in problem["detail"]
    schema = client.get("/openapi.json").json()
    assert "application/geo+json" in schema["paths"]["/plan"]["post"]["requestBody"]["content"]


def test_the_job_list_leaves_out_the_paths(client: Any) -> None:
    job_id = finished_job(client)
    listed = next(j for j in client.get("/plans").json()["jobs"] if j["id"] == job_id)
    assert listed["progress"]["generation"] == 10 and "path" not in listed["progress"]
    assert listed["has_result"] is True and "result" not in listed
