"""SPEC §6 in the service: a result that is not flyable never reaches the vehicle unless the
request says ``"force": true``; the 409 names what fails; forced uploads are recorded as forced;
mission exports of such results say so (``X-Flyable: false``). Real planner, in process, against
the loopback mock autopilot."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from api_helpers import TestClient, finished_upload, planned

from api.main import create_app
from api.settings import Settings
from gcs_planner.flyability import EXPORT_KEY
from gcs_planner.mavlink import MockAutopilot

pytestmark = pytest.mark.network

ORIGIN = {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}


def scenario(name: str, **changes: Any) -> dict[str, Any]:
    """Open flat ground with a geo origin: separate-jade-plus flies it (kept clearances)."""
    doc: dict[str, Any] = {
        "name": name, "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.0}, "start": [1.0, 5.0], "goal": [9.0, 5.0],
        "geo": {"origin": ORIGIN},
    }
    doc.update(changes)
    return doc


#: the goal stands inside a cylinder: no path reaches it clear of the zone
WALLED = {"missiles": [{"at": [9.0, 5.0], "radius": 0.5, "shape": "cylinder"}]}


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(store=new_store_url("refusal"), workers=1, worker_nice=0,
                        progress_interval_s=0.0, upload_timeout_s=1.0)
    with TestClient(create_app(settings), raise_server_exceptions=False) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def walled(client: Any) -> dict[str, Any]:
    return planned(client, scenario("walled", **WALLED))


@pytest.fixture(scope="module")
def open_job(client: Any) -> dict[str, Any]:
    return planned(client, scenario("open"))


def upload(client: Any, job_id: str, endpoint: str, **body: Any) -> Any:
    return client.post(f"/plan/{job_id}/upload",
                       json={"endpoint": endpoint, "verify": True, **body})


def test_a_result_that_is_not_flyable_is_refused_with_409_naming_the_zone_and_clearance(
        client: Any, walled: dict[str, Any]) -> None:
    assert walled["result"]["flyable"] is False
    with MockAutopilot(flavour="ardupilot") as mock:
        response = upload(client, walled["id"], mock.endpoint)
        held = mock.mission()
    assert response.status_code == 409, response.text
    doc = response.json()
    assert response.headers["content-type"] == "application/problem+json"
    # the headline first (the free-space analysis: the goal is in the zone), then every reason
    assert doc["detail"].startswith("not flyable: ") and "kill zone" in doc["detail"]
    reasons = doc["unflyable_reasons"]
    assert any("kill zone 0 (cylinder, missiles.0)" in r and "limits.clearance.zones 0.05" in r
               for r in reasons), reasons
    assert held == []  # nothing reached the vehicle
    assert client.get(f"/plan/{walled['id']}/uploads").json()["uploads"] == []


def test_a_forced_upload_goes_through_and_is_recorded_as_forced(
        client: Any, walled: dict[str, Any]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        doc = finished_upload(client, upload(client, walled["id"], mock.endpoint, force=True))
        held = mock.mission()
    assert doc["status"] == "succeeded" and doc["verified"] is True
    assert doc["forced"] is True
    assert any("kill zone 0 (cylinder" in r for r in doc["forced_reasons"])
    assert len(held) == doc["items"]
    (record,) = client.get(f"/plan/{walled['id']}/uploads").json()["uploads"]
    assert record["forced"] is True and record["forced_reasons"] == doc["forced_reasons"]


def test_a_flyable_result_uploads_without_force_and_is_not_marked_forced(
        client: Any, open_job: dict[str, Any]) -> None:
    assert open_job["result"]["flyable"] is True, open_job["result"]["unflyable_reasons"]
    with MockAutopilot(flavour="ardupilot") as mock:
        doc = finished_upload(client, upload(client, open_job["id"], mock.endpoint))
        held = mock.mission()
    assert doc["forced"] is False and doc["forced_reasons"] == []
    assert len(held) == doc["items"]


def test_a_scenario_without_a_geo_origin_is_refused_too(client: Any) -> None:
    doc = scenario("no-origin")
    del doc["geo"]
    job = planned(client, doc)
    response = upload(client, job["id"], "udpout:127.0.0.1:9")
    assert response.status_code == 409
    assert "the scenario gives no geo origin" in response.json()["detail"]


@pytest.mark.parametrize("fmt", ["items", "qgc", "wpl", "geojson", "kml"])
def test_the_mission_of_a_result_that_is_not_flyable_is_exported_but_says_so(
        client: Any, walled: dict[str, Any], fmt: str) -> None:
    response = client.get(f"/plan/{walled['id']}/mission", params={"format": fmt})
    assert response.status_code == 200
    assert response.headers["x-flyable"] == "false"
    assert "kill zone" in response.headers["x-unflyable-reason"]
    if fmt in ("qgc", "geojson"):
        assert json.loads(response.text)[EXPORT_KEY]["flyable"] is False
    if fmt == "kml":
        assert "<description>NOT FLYABLE" in response.text


def test_the_mission_of_a_flyable_result_says_it_is_flyable(
        client: Any, open_job: dict[str, Any]) -> None:
    response = client.get(f"/plan/{open_job['id']}/mission", params={"format": "qgc"})
    assert response.headers["x-flyable"] == "true"
    assert "x-unflyable-reason" not in response.headers
    assert EXPORT_KEY not in json.loads(response.text)


def test_a_store_made_before_forced_was_recorded_gains_the_columns(tmp_path: Any) -> None:
    import sqlite3

    from api.store import SqliteJobStore, UploadRecord

    path = tmp_path / "old.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript(
            "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
            "INSERT INTO meta VALUES ('schema_version', '1');"
            "CREATE TABLE uploads (id TEXT PRIMARY KEY, job_id TEXT NOT NULL, created_at REAL "
            "NOT NULL, endpoint TEXT NOT NULL, verify INTEGER NOT NULL, status TEXT NOT NULL, "
            "ack TEXT, verified INTEGER, items INTEGER NOT NULL, partial INTEGER NOT NULL, "
            "error TEXT, elapsed_s REAL NOT NULL);"
            "INSERT INTO uploads VALUES ('u0', 'j', 1.0, 'udpout:127.0.0.1:9', 1, 'succeeded', "
            "'MAV_MISSION_ACCEPTED', 1, 6, 0, NULL, 0.1);")
    store = SqliteJobStore(path)
    (old,) = store.list_uploads("j")
    assert old.forced is False and old.forced_reasons == []
    store._db.execute("PRAGMA foreign_keys=OFF")  # no job row in this hand-made store
    store.add_upload(UploadRecord(id="u1", job_id="j", created_at=2.0, endpoint="x",
                                  verify=False, status="succeeded", forced=True,
                                  forced_reasons=["the goal is enclosed"]))
    assert [(u.forced, u.forced_reasons) for u in store.list_uploads("j")] == [
        (False, []), (True, ["the goal is enclosed"])]


def test_job_summaries_say_flyable_or_why_not(client: Any, walled: dict[str, Any],
                                              open_job: dict[str, Any]) -> None:
    assert walled["flyable"] is False and "kill zone" in walled["unflyable_reason"]
    assert open_job["flyable"] is True and open_job["unflyable_reason"] is None
    listed = {job["id"]: job for job in client.get("/plans").json()["jobs"]}
    assert listed[walled["id"]]["flyable"] is False
    assert listed[walled["id"]]["unflyable_reason"] == walled["result"]["unflyable_reasons"][0]
    assert listed[open_job["id"]]["flyable"] is True
