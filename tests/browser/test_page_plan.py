"""The operator's page plans, shows and uploads a scenario: paper-30 opened, planned with live
progress, its path and profile drawn, its QGroundControl mission downloaded, its upload refused
as the API refuses it and then forced to the mock autopilot and verified; a flyable scenario
uploaded without force (a long plan cancelled: test_page_cancel.py)."""

from __future__ import annotations

import json
import re
import time
from typing import Any

import httpx
import pytest
from page_helpers import (
    AT_LEAST_3,
    Recorder,
    api_job,
    job_id,
    needs_chromium,
    open_scenario,
    set_planner_fields,
)
from playwright.sync_api import Page, expect

pytestmark = [needs_chromium, pytest.mark.network, pytest.mark.slow]

#: Generations and population of the plan the page follows live: about a second and a half of
#: planning here (paper-60's 2000 x 200 takes about 10 s).
LIVE_PLAN = {"generations": "300", "population": "200"}


def plan_to_the_end(page: Page) -> None:
    page.click("#plan-button")
    expect(page.locator("body")).to_have_attribute("data-job", re.compile("^done-"),
                                                   timeout=90_000)


def test_paper_30_is_planned_live_drawn_exported_and_uploaded_from_the_page(
        page: Page, service: Any, recorder: Recorder, vehicle: int, tmp_path: Any) -> None:
    open_scenario(page, service, "paper-30")
    # the scenario on the map: 30 kill zones (balls) and their radars, start and goal
    expect(page.locator("path.zone-ball")).to_have_count(30)
    expect(page.locator("path.radar-ball")).to_have_count(30)
    expect(page.locator(".mk-start")).to_have_count(1)
    expect(page.locator(".mk-goal")).to_have_count(1)
    expect(page.locator("img.terrain-image")).to_have_count(1)

    # a plan that lasts long enough for the page to follow it live (seconds, not milliseconds:
    # a prepared worker plans paper-30's own 100 x 10 in 20 ms, before the page subscribes)
    set_planner_fields(page, LIVE_PLAN)
    page.click("#plan-button")
    # live: progress updates arrive over the event stream, each drawing the best path so far
    expect(page.locator("#progress-count")).to_have_attribute("data-count", AT_LEAST_3,
                                                               timeout=60_000)
    expect(page.locator("#map")).to_have_attribute("data-progress-paths", AT_LEAST_3)
    expect(page.locator("#chart")).to_have_attribute("data-points", AT_LEAST_3)
    expect(page.locator("body")).to_have_attribute("data-job", "done-succeeded",
                                                   timeout=90_000)
    job = job_id(page)
    doc = api_job(service, job)
    result = doc["result"]
    assert doc["status"] == "succeeded"

    # the final path as the API has it: every waypoint drawn, the verdict and its reasons
    expect(page.locator("#map")).to_have_attribute("data-path", "final")
    expect(page.locator("path.path-final")).to_have_count(1)
    expect(page.locator("path.waypoint")).to_have_count(len(result["path"]) - 2)
    verdict = page.locator("#verdict")
    expect(verdict).to_have_attribute("data-flyable", str(result["flyable"]).lower())
    if result["unflyable_reasons"]:
        expect(verdict).to_contain_text(result["unflyable_reasons"][0])
    expect(page.locator("#chart")).to_have_attribute("data-points",
                                                     str(len(result["history"])))

    # the altitude profile of that path, with the kill zones it passes
    profile = page.locator("#profile-svg")
    expect(profile.locator("polyline.profile-path")).to_have_count(1)
    expect(profile.locator("polygon.ground")).to_have_count(1)
    with service.client() as http:
        expected = http.get(f"/plan/{job}/profile").json()
    expect(profile).to_have_attribute("data-samples", str(len(expected["distance"])))
    through = " ".join(f"missiles.{z['index']}" for z in expected["zones"]
                       if z["relation"] == "through")
    expect(profile).to_have_attribute("data-crossed", through)
    # hovering the profile puts the cursor on the map, and the readout says where
    box = profile.bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    expect(page.locator("path.map-cursor")).to_have_count(1)
    expect(page.locator("#profile-readout")).to_contain_text("path")

    # the mission: the QGroundControl plan downloads as the API exports it
    page.click("#tab-mission")
    with page.expect_download() as download_info:
        page.click("button[data-format='qgc']")
    download = download_info.value
    assert download.suggested_filename.endswith(".plan")
    saved = tmp_path / download.suggested_filename
    download.save_as(saved)
    plan = json.loads(saved.read_text())
    with service.client() as http:
        assert plan == http.get(f"/plan/{job}/mission", params={"format": "qgc"}).json()
    assert plan["fileType"] == "Plan"

    # the upload is refused as the API refuses it (not flyable, no geo origin) ...
    endpoint = f"udpout:127.0.0.1:{vehicle}"
    page.fill("#upload-endpoint", endpoint)
    page.click("#upload-button")
    refused = page.locator("#upload-refused")
    expect(refused).to_contain_text("Refused (409)")
    with service.client() as http:
        problem = http.post(f"/plan/{job}/upload", json={"endpoint": endpoint}).json()
        assert http.get(f"/plan/{job}/uploads").json()["uploads"] == []
    expect(refused).to_contain_text(problem["detail"])
    for reason in problem["unflyable_reasons"][1:]:
        expect(refused).to_contain_text(reason)
    # ... and forced, it reaches the mock autopilot, which reads back the same mission
    page.check("#upload-force")
    page.click("#upload-button")
    outcome = page.locator("#upload-result")
    expect(outcome).to_have_attribute("data-status", "succeeded", timeout=60_000)
    expect(outcome).to_contain_text("verified")
    expect(outcome).to_contain_text("forced")
    with service.client() as http:
        (upload,) = http.get(f"/plan/{job}/uploads").json()["uploads"]
    assert upload["verified"] is True and upload["forced"] is True
    expect(outcome).to_contain_text(f"{upload['items']} items")
    expect(page.locator("#upload-history tbody tr")).to_have_count(1)

    recorder.check(expected_statuses=(409,))


def test_a_flyable_plan_uploads_without_force_and_is_verified(
        page: Page, service: Any, recorder: Recorder, vehicle: int) -> None:
    open_scenario(page, service, "example")
    plan_to_the_end(page)
    result = api_job(service, job_id(page))["result"]
    assert result["flyable"] is True
    expect(page.locator("#verdict")).to_have_attribute("data-flyable", "true")
    # a scenario with geo: the profile is in metres above mean sea level
    expect(page.locator("#profile-svg text").filter(has_text="m AMSL")).to_have_count(1)
    page.click("#tab-mission")
    expect(page.locator("#mission-warning")).to_have_count(0)
    page.fill("#upload-endpoint", f"udpout:127.0.0.1:{vehicle}")
    page.click("#upload-button")
    outcome = page.locator("#upload-result")
    expect(outcome).to_have_attribute("data-status", "succeeded", timeout=60_000)
    expect(outcome.locator(".upload-headline")).to_contain_text("verified")
    expect(outcome.locator(".upload-headline")).not_to_contain_text("forced")
    recorder.check()


def test_the_jobs_list_shows_status_and_flyable_and_opens_a_job(
        page: Page, service: Any, recorder: Recorder) -> None:
    with service.client() as http:
        scenario = http.get("/scenarios/paper-7").json()
        job = http.post("/plan", json=scenario).json()["id"]
        for _ in range(600):
            done = http.get(f"/plan/{job}").json()
            if done["status"] not in ("queued", "running"):
                break
            time.sleep(0.1)
        listed = http.get("/plans").json()["jobs"]
    assert done["status"] == "succeeded"
    open_scenario(page, service, "paper-7")
    page.click("#tab-jobs")
    rows = page.locator("#jobs-table tbody tr")
    expect(rows).to_have_count(len(listed))
    row = page.locator(f"#jobs-table tr[data-job='{job}']")
    expect(row.locator(".state")).to_have_text("succeeded")
    summary = next(j for j in listed if j["id"] == job)
    assert summary["flyable"] == done["result"]["flyable"]
    expect(row.locator("td.flyable")).to_have_text("yes" if summary["flyable"] else "no")
    if summary["unflyable_reason"]:
        expect(row.locator("td.flyable")).to_have_attribute("title", summary["unflyable_reason"])
    row.get_by_role("button", name=re.compile("^Open job")).click()
    expect(page.locator("body")).to_have_attribute("data-job", "done-succeeded")
    assert job_id(page) == job
    expect(page.locator("path.waypoint")).to_have_count(len(done["result"]["path"]) - 2)
    recorder.check()


def test_every_request_of_the_page_goes_to_the_service(
        page: Page, service: Any, recorder: Recorder) -> None:
    open_scenario(page, service, "flank-30")
    expect(page.locator("path.zone-cylinder")).to_have_count(30)
    assert recorder.requests, "the page made no request at all"
    assert all(url.startswith(service.url) or url.startswith(("data:", "blob:"))
               for url in recorder.requests)
    with httpx.Client(base_url=service.url) as http:
        answer = http.get("/")
    policy = answer.headers["content-security-policy"]
    assert "connect-src 'self'" in policy and "script-src 'self'" in policy
    recorder.check()


def test_an_upload_answered_as_an_operation_is_followed_to_its_outcome(
        page: Page, service: Any, recorder: Recorder) -> None:
    # an upload the service runs as an operation (202, then its status): the page follows it
    # until it ends; the service's answers are stood in for here by Playwright's routing
    open_scenario(page, service, "example")
    plan_to_the_end(page)
    job = job_id(page)
    status_url = f"{service.url}/plan/{job}/uploads/op-1"
    polls: list[str] = []

    def accept(route: Any) -> None:
        route.fulfill(status=202, content_type="application/json",
                      headers={"Location": f"/plan/{job}/uploads/op-1"},
                      body=json.dumps({"id": "op-1", "status": "running", "step": "count"}))

    def status(route: Any) -> None:
        polls.append(route.request.url)
        running = {"id": "op-1", "status": "running", "step": "items",
                   "progress": {"done": len(polls), "total": 12}}
        done = {"id": "op-1", "job_id": job, "status": "succeeded", "ack": "MAV_MISSION_ACCEPTED",
                "verified": True, "items": 12, "partial": False, "forced": False,
                "endpoint": "udpout:127.0.0.1:9", "elapsed_s": 0.5}
        route.fulfill(status=200, content_type="application/json",
                      body=json.dumps(done if len(polls) >= 3 else running))

    page.route(f"{service.url}/plan/{job}/upload", accept)
    page.route(status_url, status)
    page.click("#tab-mission")
    page.fill("#upload-endpoint", "udpout:127.0.0.1:9")
    page.click("#upload-button")
    outcome = page.locator("#upload-result")
    expect(outcome).to_have_attribute("data-status", "succeeded", timeout=30_000)
    expect(outcome.locator(".upload-headline")).to_have_text(
        "Uploaded: MAV_MISSION_ACCEPTED, 12 items, verified")
    assert len(polls) == 3
    recorder.check()
