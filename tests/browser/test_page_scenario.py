"""The scenario on the page: the service's field errors beside the fields they name, edits on the
map and with the keyboard, local files opened (a scenario, a result, GeoJSON)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from page_helpers import Recorder, needs_chromium, open_scenario
from playwright.sync_api import Locator, Page, expect

pytestmark = [needs_chromium, pytest.mark.network, pytest.mark.slow]


def field(page: Page, pointer: str) -> Locator:
    return page.locator(f"input[data-pointer='{pointer}']")


def set_field(page: Page, pointer: str, value: str) -> None:
    box = field(page, pointer)
    box.fill(value)
    box.press("Tab")


def problem_of(service: Any, doc: dict[str, Any]) -> dict[str, str]:
    """pointer -> message of the service's answer to ``doc``."""
    with service.client() as http:
        answer = http.post("/plan", json=doc)
    assert answer.status_code == 422, answer.text
    return {e["pointer"]: e["msg"] for e in answer.json()["errors"]}


def jobs_total(service: Any) -> int:
    with service.client() as http:
        total: int = http.get("/plans").json()["total"]
    return total


def test_each_field_error_of_the_service_is_shown_beside_its_field(
        page: Page, service: Any, recorder: Recorder) -> None:
    open_scenario(page, service, "paper-30")
    with service.client() as http:
        doc = http.get("/scenarios/paper-30").json()
    before = jobs_total(service)
    page.click("#tab-scenario")
    set_field(page, "/planner/waypoints", "2")
    set_field(page, "/planner/population", "many")
    page.click("#plan-button")

    bad = copy.deepcopy(doc)
    bad["planner"].update(waypoints=2, population="many")
    expected = problem_of(service, bad)
    assert set(expected) == {"#/planner/waypoints", "#/planner/population"}
    for pointer, message in expected.items():
        holder = page.locator(f".field[data-pointer='{pointer[1:]}']")
        expect(holder.locator(".field-error")).to_have_text(message)
        expect(field(page, pointer[1:])).to_have_attribute("aria-invalid", "true")
    expect(field(page, "/planner/waypoints")).to_be_focused()
    expect(page.locator("#form-errors")).to_contain_text("refused")
    expect(page.locator("body")).to_have_attribute("data-job", "refused")
    assert jobs_total(service) == before  # nothing was planned

    # fixed, and the start moved out of the map: the message goes beside the start
    set_field(page, "/planner/waypoints", "12")
    set_field(page, "/planner/population", "10")
    set_field(page, "/start/0", "20")
    expect(page.locator(".field-error")).to_have_count(0)  # editing clears the old messages
    page.click("#plan-button")
    moved = copy.deepcopy(doc)
    moved["start"] = [20, 0.5]
    (message,) = problem_of(service, moved).values()
    expect(page.locator("fieldset[data-pointer='/start'] .field-error")).to_have_text(message)
    assert jobs_total(service) == before
    recorder.check(expected_statuses=(422,))


def test_zones_are_added_and_removed_and_points_moved_on_the_map(
        page: Page, service: Any, recorder: Recorder, tmp_path: Path) -> None:
    open_scenario(page, service, "paper-7")
    expect(page.locator("path.zone-ball")).to_have_count(7)
    expect(page.locator("path.zone-cylinder")).to_have_count(0)
    map_box = page.locator("#map").bounding_box()
    assert map_box is not None

    # a cylinder where the map is clicked, in the form too
    page.click("button[data-add='cylinder']")
    page.mouse.click(map_box["x"] + map_box["width"] * 0.5, map_box["y"] + map_box["height"] * 0.5)
    expect(page.locator("path.zone-cylinder")).to_have_count(1)
    expect(page.locator("table.zones tr[data-zone='missiles.7']")).to_have_count(1)
    expect(page.locator("#map-hint")).to_contain_text("Added a kill zone (cylinder)")
    # selected on the map, then removed
    page.locator("path.zone-cylinder").click()
    expect(page.locator("tr[data-zone='missiles.7']")).to_have_class("selected")
    page.click("#remove-selected")
    expect(page.locator("path.zone-cylinder")).to_have_count(0)
    expect(page.locator("table.zones tr[data-zone='missiles.7']")).to_have_count(0)

    # the start moves with the arrow keys once focused: 1 % of the 10-unit map a press
    start_x = field(page, "/start/0")
    expect(start_x).to_have_value("0.5")
    page.locator(".mk-start").focus()
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowUp")
    expect(start_x).to_have_value("0.6")
    expect(field(page, "/start/1")).to_have_value("0.6")
    expect(page.locator(".mk-start")).to_be_focused()
    # and the goal by dragging it to the west
    goal = page.locator(".mk-goal").bounding_box()
    assert goal is not None
    page.mouse.move(goal["x"] + goal["width"] / 2, goal["y"] + goal["height"] / 2)
    page.mouse.down()
    page.mouse.move(goal["x"] - 60, goal["y"] + goal["height"] / 2, steps=8)
    page.mouse.up()
    expect(field(page, "/goal/0")).not_to_have_value("9.6")
    moved_x = float(field(page, "/goal/0").input_value())
    assert 7.0 < moved_x < 9.5

    # the scenario as edited is what Save JSON writes
    with page.expect_download() as download_info:
        page.click("#save-scenario")
    saved = tmp_path / "saved.json"
    download_info.value.save_as(saved)
    doc = json.loads(saved.read_text())
    assert doc["start"] == [0.6, 0.6] and doc["goal"][0] == moved_x
    assert len(doc["missiles"]) == 7
    recorder.check()


def test_local_files_open_a_scenario_a_result_and_geojson(
        page: Page, service: Any, recorder: Recorder, tmp_path: Path) -> None:
    open_scenario(page, service, "paper-7")
    with service.client() as http:
        doc = http.get("/scenarios/flank-30").json()
    doc["name"] = "my-flank"
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(doc))
    page.set_input_files("#file-input", str(mine))
    expect(page.locator("#map")).to_have_attribute("data-scenario", "mine.json")
    expect(page.locator("path.zone-cylinder")).to_have_count(30)
    expect(field(page, "/name")).to_have_value("my-flank")

    def point(lon: float, lat: float, **props: Any) -> dict[str, Any]:
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": props}

    geojson = {"type": "FeatureCollection", "properties": {"name": "field-day"}, "features": [
        point(149.165, -35.363, role="start", alt_m=600), point(149.175, -35.356, role="goal"),
        point(149.170, -35.360, role="missile", radius_m=80, shape="cylinder"),
        point(149.168, -35.358, role="radar", radius_m=200)]}
    points = tmp_path / "points.geojson"
    points.write_text(json.dumps(geojson))
    page.set_input_files("#file-input", str(points))
    expect(page.locator("#scenario-notes")).to_contain_text("Imported points.geojson")
    expect(page.locator("path.zone-cylinder")).to_have_count(1)
    expect(page.locator("path.radar-ball")).to_have_count(1)
    expect(field(page, "/name")).to_have_value("field-day")

    with service.client() as http:
        job = http.post("/plan", json=http.get("/scenarios/paper-7").json()).json()["id"]
        for _ in range(600):
            done = http.get(f"/plan/{job}").json()
            if done["result"] is not None and done["status"] == "succeeded":
                break
            page.wait_for_timeout(100)
    result = tmp_path / "result.json"
    result.write_text(json.dumps(done["result"]))
    page.set_input_files("#file-input", str(result))
    expect(page.locator("body")).to_have_attribute("data-job", "file")
    expect(page.locator("path.waypoint")).to_have_count(len(done["result"]["path"]) - 2)
    expect(page.locator("#verdict")).to_have_attribute(
        "data-flyable", str(done["result"]["flyable"]).lower())
    recorder.check()
