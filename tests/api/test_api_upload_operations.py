"""Uploads as operations in the service: POST /plan/{id}/upload answers 202 with the upload's
id at once; GET /plan/{id}/uploads/{upload} and its /events (SSE) follow it, from its steps to
the recorded outcome; the flavour, altitude frame and ending are chosen at upload (and export)
time. Real planner, in process, against the loopback mock autopilot."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from api_helpers import TestClient, finished_upload, planned, sse_events
from null_modem import NullModem

from api.main import create_app
from api.settings import Settings
from gcs_planner.geo import GeoPoint
from gcs_planner.mavlink import Faults, MockAutopilot, compare_items
from gcs_planner.mavlink.relay import LossyRelay
from gcs_planner.mission.items import MissionItem

pytestmark = pytest.mark.network

ORIGIN = {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}
OPEN = {"name": "open", "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "flat", "height": 0.0}, "start": [1.0, 5.0], "goal": [9.0, 5.0],
        "geo": {"origin": ORIGIN}}


@pytest.fixture(scope="module")
def cable() -> Iterator[NullModem]:
    """A telemetry radio's serial link: two pseudo-terminals joined back to back."""
    with NullModem() as modem:
        yield modem


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory, cable: NullModem) -> Iterator[Any]:
    """The service, allowing loopback and (named explicitly) the radio's end of the cable."""
    store = tmp_path_factory.mktemp("uploads") / "jobs.sqlite3"
    settings = Settings(store=f"sqlite:///{store}", workers=1, worker_nice=0,
                        progress_interval_s=0.0,
                        upload_allow=["127.0.0.0/8", "localhost", cable.b])
    with TestClient(create_app(settings), raise_server_exceptions=False) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def job(client: Any) -> dict[str, Any]:
    status = planned(client, OPEN)
    assert status["result"]["flyable"], status
    return status


def start(client: Any, job_id: str, endpoint: str, **body: Any) -> Any:
    return client.post(f"/plan/{job_id}/upload",
                       json={"endpoint": endpoint, "verify": True, **body})


def test_an_upload_answers_202_with_its_id_at_once_and_is_followed_to_its_outcome(
        client: Any, job: dict[str, Any]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        response = start(client, job["id"], mock.endpoint)
        assert response.status_code == 202, response.text
        doc = response.json()
        assert doc["status"] in ("running", "succeeded") and doc["job_id"] == job["id"]
        outcome = finished_upload(client, response)
        held = mock.mission()
    assert outcome["status"] == "succeeded" and outcome["verified"] is True
    assert len(held) == outcome["items"]
    (recorded,) = [u for u in client.get(f"/plan/{job['id']}/uploads").json()["uploads"]
                   if u["id"] == doc["id"]]
    assert recorded == outcome


def test_a_running_upload_reports_its_steps_and_ends_in_the_event_stream(
        client: Any, job: dict[str, Any]) -> None:
    """Through a slow link (200 ms each way), the upload is still running when the stream
    opens: it reports backup, upload and verify steps, then the recorded outcome."""
    with MockAutopilot(flavour="ardupilot") as mock, \
            LossyRelay(vehicle=("127.0.0.1", mock.port), delay_s=0.2) as relay:
        response = start(client, job["id"], relay.endpoint)
        assert response.status_code == 202
        url = response.headers["location"]
        with client.stream("GET", f"{url}/events") as stream:
            events = [kind for kind, _ in sse_events(stream.iter_lines())]
        final = client.get(url).json()
    assert events[0] == "status" and events[-1] == "end"
    assert "progress" in events
    assert final["status"] == "succeeded" and final["progress"]["operation"] == "verify"


def test_an_upload_that_fails_is_recorded_and_followed_as_failed(
        client: Any, job: dict[str, Any]) -> None:
    response = start(client, job["id"], "udpout:127.0.0.1:9", stall_timeout_s=0.3)
    outcome = finished_upload(client, response)
    assert outcome["status"] == "failed"
    assert "no autopilot heartbeat on udpout:127.0.0.1:9 within 0.3 s" in outcome["error"]


def test_an_unknown_upload_is_404(client: Any, job: dict[str, Any]) -> None:
    for suffix in ("", "/events"):
        response = client.get(f"/plan/{job['id']}/uploads/nosuch{suffix}")
        assert response.status_code == 404
        assert "has no upload nosuch" in response.json()["detail"]


def test_the_flavour_frame_and_end_are_chosen_at_upload_time(client: Any,
                                                             job: dict[str, Any]) -> None:
    with MockAutopilot(flavour="px4") as mock:
        outcome = finished_upload(client, start(client, job["id"], mock.endpoint,
                                                autopilot="px4", altitude_frame="amsl",
                                                end="land"))
        held = mock.mission()
    assert outcome["status"] == "succeeded", outcome
    assert held[0].command == 22 and held[-1].command == 21 and {i.frame for i in held} == {0}


def test_the_flavour_frame_and_end_are_chosen_at_export_time(client: Any,
                                                             job: dict[str, Any]) -> None:
    own = client.get(f"/plan/{job['id']}/mission").json()
    chosen = client.get(f"/plan/{job['id']}/mission",
                        params={"autopilot": "px4", "altitude_frame": "amsl",
                                "end": "land"}).json()
    assert own[0]["command"] == 16 and own[-1]["command"] == 20   # ardupilot home ... RTL
    assert chosen[0]["command"] == 22 and chosen[-1]["command"] == 21
    assert {item["frame"] for item in chosen} == {0}
    bad = client.get(f"/plan/{job['id']}/mission", params={"end": "crash"})
    assert bad.status_code == 422


def test_a_vehicle_far_from_the_start_fails_the_upload_naming_both_positions(
        client: Any, job: dict[str, Any]) -> None:
    far = GeoPoint(ORIGIN["lat"] + 0.01, ORIGIN["lon"], ORIGIN["alt_amsl_m"])
    with MockAutopilot(flavour="ardupilot", home=far) as mock:
        outcome = finished_upload(client, start(client, job["id"], mock.endpoint))
        assert mock.received["MISSION_COUNT"] == 0
    assert outcome["status"] == "failed" and "m from the planned start" in outcome["error"]
    with MockAutopilot(flavour="ardupilot", home=far) as mock:
        forced = finished_upload(client, start(client, job["id"], mock.endpoint,
                                               force_home=True))
    assert forced["status"] == "succeeded"


def mission_of(client: Any, job_id: str, **choices: str) -> list[MissionItem]:
    items = client.get(f"/plan/{job_id}/mission", params=choices).json()
    return [MissionItem.from_dict(item) for item in items]


def test_an_upload_that_fails_part_way_leaves_the_previous_mission_and_the_outcome_says_so(
        client: Any, job: dict[str, Any]) -> None:
    previous = mission_of(client, job["id"], end="land")
    with MockAutopilot(flavour="ardupilot",
                       faults=Faults(result="NO_SPACE", result_seq=3, result_times=1)) as mock:
        mock.set_mission(previous)
        before = mock.mission()  # as the vehicle keeps it
        outcome = finished_upload(client, start(client, job["id"], mock.endpoint))
        held = mock.mission()
    assert outcome["status"] == "failed" and outcome["ack"] == "MAV_MISSION_NO_SPACE"
    assert outcome["partial"] is False and outcome["verified"] is False
    assert "at item 3" in outcome["error"]
    assert outcome["error"].endswith(f"the vehicle holds its previous mission again: its "
                                     f"previous mission ({len(previous)} items) was restored")
    # the restore sends back what was read from the vehicle, which keeps it as it keeps any
    # upload: ArduPilot truncates altitudes to whole centimetres, so an altitude kept as
    # 18.9499989 comes back as 18.94 (compare_items applies that storage to ``before``)
    assert compare_items(before, held, flavour="ardupilot") == []


def test_an_upload_that_fails_part_way_can_leave_the_vehicle_cleared_and_says_so(
        client: Any, job: dict[str, Any]) -> None:
    with MockAutopilot(flavour="ardupilot",
                       faults=Faults(result="NO_SPACE", result_seq=3)) as mock:
        mock.set_mission(mission_of(client, job["id"], end="land"))
        outcome = finished_upload(client, start(client, job["id"], mock.endpoint,
                                                on_failure="clear"))
        held = mock.mission()
    assert outcome["status"] == "failed" and outcome["partial"] is False
    assert outcome["error"].endswith("the vehicle's mission was cleared") and held == []


def test_an_upload_goes_over_a_serial_link_named_in_the_allow_list(
        client: Any, job: dict[str, Any], cable: NullModem) -> None:
    with MockAutopilot(f"{cable.a}:57600", flavour="ardupilot") as mock:
        outcome = finished_upload(client, start(client, job["id"], f"{cable.b}:57600"))
        held = mock.mission()
    assert outcome["status"] == "succeeded" and outcome["verified"] is True, outcome
    assert outcome["endpoint"] == f"{cable.b}:57600" and len(held) == outcome["items"]


def test_a_serial_device_the_allow_list_does_not_name_is_refused_with_403(
        client: Any, job: dict[str, Any], cable: NullModem) -> None:
    for device in (cable.a, "/dev/ttyUSB0"):
        response = start(client, job["id"], f"{device}:57600")
        assert response.status_code == 403, response.text
        assert f"uploads to {device}:57600 are not allowed" in response.json()["detail"]
