"""The page is readable at 1280x800 and on a 10-inch tablet, every control is reached with the
keyboard, its geodesy is the library's, and with GCS_TILE_URL it draws on those tiles alone."""

from __future__ import annotations

import http.server
import re
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import pytest
from page_helpers import (
    CHROMIUM_ARGS,
    Recorder,
    needs_chromium,
    open_page,
    open_scenario,
    start_service,
    stop_service,
)
from playwright.sync_api import Browser, Page, expect

from gcs_planner.geo import GeoPoint, geodetic_to_scenario, scenario_to_geodetic
from gcs_planner.scenario import Geo

pytestmark = [needs_chromium, pytest.mark.network, pytest.mark.slow]

SCREENS = {"desktop 1280x800": (1280, 800), "tablet landscape 1280x800": (1280, 800),
           "tablet portrait 800x1280": (800, 1280)}


@pytest.mark.parametrize("screen", list(SCREENS))
def test_the_page_fits_and_reads_at_desktop_and_tablet_sizes(
        browser: Browser, service: Any, screen: str) -> None:
    width, height = SCREENS[screen]
    context = browser.new_context(viewport={"width": width, "height": height},
                                  has_touch=screen.startswith("tablet"),
                                  is_mobile=screen.startswith("tablet"))
    recorder = Recorder(service.url)
    page = context.new_page()
    recorder.attach(page)
    try:
        open_scenario(page, service, "example")
        layout = page.evaluate("""() => ({
            overflow: document.documentElement.scrollWidth - window.innerWidth,
            font: parseFloat(getComputedStyle(document.body).fontSize),
        })""")
        assert layout["overflow"] <= 0, layout
        assert layout["font"] >= 14
        for selector in ("#map", "#profile-svg", "#panel", "#plan-button", "#tab-jobs"):
            box = page.locator(selector).bounding_box()
            assert box is not None and box["width"] > 0 and box["height"] > 0, selector
            assert box["x"] >= 0 and box["x"] + box["width"] <= width + 1, selector
        map_box = page.locator("#map").bounding_box()
        assert map_box is not None and map_box["width"] >= 0.6 * width
        assert map_box["height"] >= 300
        if width < 1000:  # portrait: the panels go under the map
            panel = page.locator("#panel").bounding_box()
            assert panel is not None and panel["y"] >= map_box["y"] + map_box["height"]
        for button in page.locator("button:visible").all():
            box = button.bounding_box()
            assert box is not None and box["height"] >= 24, button.text_content()
        recorder.check()
    finally:
        context.close()


def focused(page: Page) -> str:
    return str(page.evaluate("""() => {
        const el = document.activeElement;
        return el.id || el.dataset.point || el.dataset.add || el.className || el.tagName;
    }"""))


def test_every_part_of_the_page_is_reached_and_worked_with_the_keyboard(
        page: Page, service: Any, recorder: Recorder) -> None:
    open_scenario(page, service, "paper-7")
    page.locator("body").focus()
    reached = []
    for _ in range(80):
        page.keyboard.press("Tab")
        reached.append(focused(page))
        if reached[-1] == "tab-scenario":
            break
    for wanted in ("scenario-select", "open-file", "save-scenario", "plan-button", "ball",
                   "map", "start", "goal", "profile-svg", "tab-scenario"):
        assert wanted in reached, (wanted, reached)
    # the tab bar: arrow keys switch panels
    page.keyboard.press("ArrowRight")
    expect(page.locator("#tab-plan")).to_have_attribute("aria-selected", "true")
    expect(page.locator("#pane-plan")).to_be_visible()
    page.keyboard.press("End")
    expect(page.locator("#tab-jobs")).to_be_focused()
    expect(page.locator("#pane-jobs")).to_be_visible()
    # a plan started from the keyboard runs to its end
    page.locator("#plan-button").focus()
    page.keyboard.press("Enter")
    expect(page.locator("body")).to_have_attribute("data-job", re.compile("^done-"),
                                                   timeout=90_000)
    # the profile's cursor moves with the arrow keys and the map follows
    page.locator("#profile-svg").focus()
    page.keyboard.press("ArrowRight")
    expect(page.locator("path.map-cursor")).to_have_count(1)
    expect(page.locator("#profile-readout")).to_contain_text("terrain")
    recorder.check()


def test_the_pages_geodesy_is_the_librarys(page: Page, service: Any, recorder: Recorder) -> None:
    open_page(page, service)
    geo = Geo.model_validate({"origin": {"lat": -35.363261, "lon": 149.16523,
                                         "alt_amsl_m": 584.0},
                              "unit_m": 250.0, "vertical_unit_m": 40.0, "rotation_deg": 30.0})
    points = [(0.0, 0.0, 0.0), (10.0, 10.0, 1.5), (-4.0, 7.5, 0.2), (400.0, -300.0, 3.0)]
    computed = page.evaluate("""async ([points, geo]) => {
        const g = await import("/ui/assets/js/geo.js");
        const frame = g.geoOf({ geo });
        return points.map(([x, y, z]) => {
            const [lat, lon] = g.toLatLon(x, y, z, frame);
            return [lat, lon, ...g.fromLatLon(lat, lon, frame)];
        });
    }""", [points, geo.model_dump()])
    for (x, y, z), (lat, lon, back_x, back_y) in zip(points, computed, strict=True):
        expected = scenario_to_geodetic(x, y, z, geo)
        assert lat == pytest.approx(expected.lat, abs=1e-9)  # 0.1 mm
        assert lon == pytest.approx(expected.lon, abs=1e-9)
        ground = geodetic_to_scenario(GeoPoint(lat, lon, geo.origin.alt_amsl_m), geo)
        assert (back_x, back_y) == pytest.approx(ground[:2], abs=1e-9)
    recorder.check()


class Tiles(http.server.BaseHTTPRequestHandler):
    """A tile server on loopback: the same small PNG for every tile, each request counted."""

    png = (Path(__file__).resolve().parents[2] / "api" / "page" / "vendor" / "leaflet" /
           "images" / "layers.png").read_bytes()
    served: ClassVar[list[str]] = []

    def do_GET(self) -> None:
        Tiles.served.append(self.path)
        self.send_response(200)
        self.send_header("Content-Type", "image/png")
        self.send_header("Content-Length", str(len(self.png)))
        self.end_headers()
        self.wfile.write(self.png)

    def log_message(self, *args: Any) -> None:
        pass


@pytest.fixture
def tile_server() -> Iterator[str]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Tiles)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_with_a_tile_server_the_map_is_in_latitude_longitude_over_its_tiles(
        browser: Browser, tile_server: str, tmp_path: Path) -> None:
    Tiles.served.clear()
    service = start_service(tmp_path, workers=1,
                            tile_url=f"http://{tile_server}/{{z}}/{{x}}/{{y}}.png",
                            tile_attribution="test tiles")
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    recorder = Recorder(service.url, allowed_hosts={tile_server})
    page = context.new_page()
    recorder.attach(page)
    try:
        open_scenario(page, service, "example")
        expect(page.locator("img.leaflet-tile-loaded").first).to_be_visible()
        assert Tiles.served and all(re.fullmatch(r"/\d+/\d+/\d+\.png", p) for p in Tiles.served)
        expect(page.locator(".leaflet-control-attribution")).to_contain_text("test tiles")
        expect(page.locator(".leaflet-control-scale-line")).to_contain_text(re.compile(r"m$"))
        expect(page.locator("path.zone-ball, path.zone-cylinder")).to_have_count(3)
        expect(page.locator("img.terrain-image")).to_have_count(1)
        tile_requests = [u for u in recorder.requests if tile_server in u]
        assert tile_requests and set(recorder.foreign_requests()) == set()
        recorder.check()
    finally:
        context.close()
        stop_service(service)


def test_chromium_runs_with_the_flags_that_keep_it_off_the_network() -> None:
    for flag in ("--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-sandbox"):
        assert flag in CHROMIUM_ARGS


def test_a_service_with_an_api_key_asks_for_it_once_and_the_page_then_works(
        browser: Browser, tmp_path: Path) -> None:
    service = start_service(tmp_path, workers=1, api_key="sesame")
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    recorder = Recorder(service.url)
    page = context.new_page()
    recorder.attach(page)
    try:
        page.goto(f"{service.url}/#scenario=paper-7")
        dialog = page.locator("#key-dialog")
        expect(dialog).to_be_visible()
        expect(page.locator("#key-input")).to_be_focused()
        page.fill("#key-input", "sesame")
        page.keyboard.press("Enter")
        page.locator("#map[data-terrain]").wait_for()
        expect(page.locator("path.zone-ball")).to_have_count(7)
        expect(dialog).to_be_hidden()
        # the key goes with every later call, the event stream's too
        page.click("#plan-button")
        expect(page.locator("body")).to_have_attribute("data-job", "done-succeeded",
                                                       timeout=90_000)
        recorder.check(expected_statuses=(401,))
        assert sum(1 for status, _ in recorder.failed if status == 401) == 1
    finally:
        context.close()
        stop_service(service)
