"""The operator's page as the service serves it: GET / and every asset it needs from the package
(no other host), the committed scenarios read by name only, the terrain image, the altitude
profile, a job's scenario, and geodetic imports."""

from __future__ import annotations

import base64
import io
import json
import re
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from api_helpers import ROOT, TestClient, small_scenario, wait_until

from api.main import create_app
from api.routers.page import PAGE
from api.settings import Settings
from gcs_planner.scenario import Scenario
from gcs_planner.terrain import terrain_from_spec


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(store=new_store_url("page"), workers=1, worker_nice=0,
                        plan_function="api_fakes:fake_plan", progress_interval_s=0.0)
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def post_json(client: Any, path: str, doc: Any, content_type: str = "application/json") -> Any:
    return client.post(path, content=json.dumps(doc), headers={"content-type": content_type})


# -- the page and its files ------------------------------------------------------------------------
def references(text: str) -> list[str]:
    return re.findall(r"""(?:src|href)\s*=\s*["']([^"'#]+)["']""", text)


def module_imports(text: str) -> list[str]:
    return re.findall(r"""^import .* from "(\./[^"]+)";""", text, flags=re.M)


def test_the_page_and_every_file_it_loads_come_from_the_service(client: Any) -> None:
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "http://" not in page.text and "https://" not in page.text
    policy = page.headers["content-security-policy"]
    assert "default-src 'none'" in policy and "connect-src 'self'" in policy
    pending = [a for a in references(page.text)]
    assert {"/ui/assets/vendor/leaflet/leaflet.js", "/ui/assets/js/main.js"} <= set(pending)
    seen = set()
    while pending:
        asset = pending.pop()
        if asset in seen:
            continue
        seen.add(asset)
        fetched = client.get(asset)
        assert fetched.status_code == 200, asset
        assert fetched.headers["cache-control"] == "no-cache"
        if asset.endswith(".js") and "/vendor/" not in asset:
            base = asset.rsplit("/", 1)[0]
            pending += [f"{base}/{name[2:]}" for name in module_imports(fetched.text)]
            code = fetched.text.replace('"http://www.w3.org/2000/svg"', "")  # a name, no request
            assert "http://" not in code and "https://" not in code, asset
    assert len([a for a in seen if a.startswith("/ui/assets/js/")]) >= 8


def test_leaflet_is_vendored_with_its_licence_and_its_pinned_version(client: Any) -> None:
    version = client.get("/ui/assets/vendor/leaflet/VERSION").text.split()
    assert version[0] == "leaflet@1.9.4" and version[1].startswith("sha512-")
    assert "BSD" in client.get("/ui/assets/vendor/leaflet/LICENSE").text
    script = client.get("/ui/assets/vendor/leaflet/leaflet.js").text
    assert 'version="1.9.4"' in script and "sourceMappingURL" not in script
    vendor = (ROOT / "scripts" / "vendor-leaflet.sh").read_text()
    assert "LEAFLET=leaflet@1.9.4" in vendor


def test_every_file_of_the_page_is_package_data(client: Any) -> None:
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["api"]
    package = PAGE.parent
    covered = {p for pattern in patterns for p in package.glob(pattern) if p.is_file()}
    files = {p for p in PAGE.rglob("*") if p.is_file()}
    assert files and files <= covered, sorted(str(p) for p in files - covered)


def test_the_config_says_what_the_page_needs_and_tiles_are_off_by_default(client: Any) -> None:
    config = client.get("/ui/config").json()
    assert config["tiles"] is None and config["api_key_required"] is False
    assert "separate-jade" in {a["name"] for a in config["algorithms"]}
    assert config["formats"] == ["items", "qgc", "wpl", "geojson", "kml"]
    assert config["caps"]["waypoints"] == 60


def test_with_a_tile_server_the_page_may_load_images_from_it_alone(tmp_path: Path) -> None:
    settings = Settings(store=f"sqlite:///{tmp_path / 'jobs.sqlite3'}", workers=1,
                        plan_function="api_fakes:fake_plan",
                        tile_url="https://{s}.tiles.example.org/{z}/{x}/{y}.png",
                        tile_attribution="© the tile makers")
    with TestClient(create_app(settings)) as client:
        config = client.get("/ui/config").json()
        policy = client.get("/").headers["content-security-policy"]
    assert config["tiles"] == {"url": "https://{s}.tiles.example.org/{z}/{x}/{y}.png",
                               "attribution": "© the tile makers", "max_zoom": 19}
    assert "img-src 'self' data: blob: https://*.tiles.example.org;" in policy
    assert "connect-src 'self';" in policy


@pytest.mark.parametrize("url", ["ftp://tiles/{z}/{x}/{y}.png", "https://tiles/{z}/{x}.png",
                                 "tiles/{z}/{x}/{y}"])
def test_a_tile_url_that_is_no_template_is_refused(url: str) -> None:
    with pytest.raises(ValueError, match="GCS_TILE_URL"):
        Settings(tile_url=url)


def test_with_an_api_key_the_page_loads_and_the_data_needs_the_key(tmp_path: Path) -> None:
    settings = Settings(store=f"sqlite:///{tmp_path / 'jobs.sqlite3'}", workers=1,
                        plan_function="api_fakes:fake_plan", api_key="sesame")
    with TestClient(create_app(settings)) as client:
        assert client.get("/").status_code == 200
        assert client.get("/ui/assets/js/main.js").status_code == 200
        assert client.get("/ui/config").json()["api_key_required"] is True
        assert client.get("/scenarios").status_code == 401
        assert client.get("/scenarios", headers={"X-API-Key": "sesame"}).status_code == 200


# -- committed scenarios ---------------------------------------------------------------------------
def test_the_committed_scenarios_are_listed_in_natural_order(client: Any) -> None:
    listing = client.get("/scenarios").json()
    names = [s["name"] for s in listing["scenarios"]]
    on_disk = sorted(p.stem for p in (ROOT / "scenarios").glob("*.json"))
    assert sorted(names) == on_disk
    papers = [n for n in names if n.startswith("paper-")]
    assert papers == ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120"]
    paper_30 = next(s for s in listing["scenarios"] if s["name"] == "paper-30")
    assert (paper_30["missiles"], paper_30["radars"], paper_30["cylinders"]) == (30, 30, 0)
    assert paper_30["geo"] is False and paper_30["algorithm"] == "separate-jade"
    flank = next(s for s in listing["scenarios"] if s["name"] == "flank-30")
    assert flank["cylinders"] == 30


def test_a_committed_scenario_is_served_as_its_file(client: Any) -> None:
    answer = client.get("/scenarios/paper-30")
    assert answer.status_code == 200
    assert answer.content == (ROOT / "scenarios" / "paper-30.json").read_bytes()
    again = client.get("/scenarios/paper-30", headers={"If-None-Match": answer.headers["etag"]})
    assert again.status_code == 304


@pytest.mark.parametrize("name", ["..%2Fpyproject", "%2E%2E%2Fpyproject.toml",
                                  "paper-30.json", "%2Fetc%2Fpasswd", "nope", ".hidden"])
def test_nothing_but_a_listed_scenario_is_read(client: Any, name: str) -> None:
    answer = client.get(f"/scenarios/{name}")
    assert answer.status_code == 404
    assert answer.headers["content-type"] == "application/problem+json"


def test_a_link_out_of_the_scenario_directory_is_neither_listed_nor_read(
        tmp_path: Path) -> None:
    directory = tmp_path / "scenarios"
    directory.mkdir()
    (directory / "mine.json").write_text(json.dumps(small_scenario("mine")))
    (tmp_path / "secret.json").write_text('{"secret": true}')
    (directory / "leak.json").symlink_to(tmp_path / "secret.json")
    (directory / "not json.json").write_text("{}")
    settings = Settings(store=f"sqlite:///{tmp_path / 'jobs.sqlite3'}", workers=1,
                        plan_function="api_fakes:fake_plan", scenario_dir=directory)
    with TestClient(create_app(settings)) as client:
        listing = client.get("/scenarios").json()
        assert [s["name"] for s in listing["scenarios"]] == ["mine"]
        assert listing["directory"] == str(directory)
        assert client.get("/scenarios/leak").status_code == 404
        assert client.get("/scenarios/mine").json()["name"] == "mine"


# -- the terrain image -----------------------------------------------------------------------------
def png_pixels(image: dict[str, Any]) -> np.ndarray:
    from matplotlib.image import imread

    prefix, data = image["image"].split(",", 1)
    assert prefix == "data:image/png;base64"
    pixels: np.ndarray = imread(io.BytesIO(base64.b64decode(data)), format="png")
    return pixels


def test_the_terrain_image_covers_the_bounds_north_up_with_the_terrains_heights(
        client: Any) -> None:
    # the ground rises only along the northern edge: only the top of the image varies
    heights = [[0.0] * 5 for _ in range(4)] + [[0.0, 0.2, 0.5, 0.2, 0.0]]
    doc = {"bounds": {"x": [0, 8], "y": [0, 4]},
           "terrain": {"kind": "grid", "origin": [0, 0], "spacing": [2, 1], "heights": heights}}
    answer = post_json(client, "/scenario/terrain", doc)
    assert answer.status_code == 200, answer.text
    image = answer.json()
    assert image["extent"] == {"x": [0.0, 8.0], "y": [0.0, 4.0]}
    assert image["pixels"] == [512, 256]
    pixels = png_pixels(image)
    assert pixels.shape[:2] == (256, 512)
    lo, hi = image["height_range"]
    assert lo == 0.0 and 0.45 < hi <= 0.5
    assert image["height_range_m"] is None  # no geo origin given
    south, north = pixels[-64:, :, :3], pixels[:64, :, :3]
    assert np.ptp(south.reshape(-1, 3), axis=0).max() < 1e-6  # flat: one colour
    assert np.ptp(north.reshape(-1, 3), axis=0).max() > 0.1


def test_the_paper_terrain_image_spans_the_shekel_heights_and_is_cached(client: Any) -> None:
    doc = json.loads((ROOT / "scenarios" / "paper-30.json").read_text())
    first = post_json(client, "/scenario/terrain", doc)
    assert first.status_code == 200
    image = first.json()
    # SPEC §7: the highest point of [0, 10]^2 is about 1.21 at (8.02, 9.15)
    terrain = terrain_from_spec(Scenario.from_dict(doc).terrain)
    xs = (np.arange(512) + 0.5) * 10 / 512
    X, Y = np.meshgrid(xs, xs)
    expected = terrain.height(X, Y)
    assert image["height_range"] == pytest.approx([expected.min(), expected.max()], rel=1e-12)
    assert 1.19 < image["height_range"][1] < 1.2115
    assert image["contour_interval"] == 0.05
    again = post_json(client, "/scenario/terrain", {k: doc[k] for k in ("bounds", "terrain")})
    assert again.json()["key"] == image["key"]
    assert again.headers["etag"] == first.headers["etag"]
    moved = post_json(client, "/scenario/terrain", {**doc, "bounds": {"x": [0, 5], "y": [0, 10]}})
    assert moved.json()["key"] != image["key"] and moved.json()["pixels"] == [256, 512]


def test_a_geo_scenario_gives_the_terrain_in_metres_above_sea_level(client: Any) -> None:
    doc = {"bounds": {"x": [0, 1], "y": [0, 1]}, "terrain": {"kind": "flat", "height": 0.3},
           "geo": {"origin": {"lat": 47.0, "lon": 8.0, "alt_amsl_m": 400.0},
                   "vertical_unit_m": 50.0}}
    image = post_json(client, "/scenario/terrain", doc).json()
    assert image["height_range"] == [0.3, 0.3]
    assert image["height_range_m"] == pytest.approx([415.0, 415.0])
    assert image["contour_interval"] is None


def test_bad_terrain_input_is_a_problem_naming_the_field(client: Any) -> None:
    answer = post_json(client, "/scenario/terrain", {"bounds": {"x": [1, 0], "y": [0, 1]}})
    assert answer.status_code == 422
    (error,) = answer.json()["errors"]
    assert error["pointer"] == "#/bounds/x"
    wrong_kind = post_json(client, "/scenario/terrain", {"bounds": {"x": [0, 1], "y": [0, 1]},
                                                         "terrain": {"kind": "lava"}})
    assert wrong_kind.status_code == 422
    assert wrong_kind.json()["errors"][0]["pointer"].startswith("#/terrain")
    text = client.post("/scenario/terrain", content=b"{}", headers={"content-type": "text/plain"})
    assert text.status_code == 415


# -- the altitude profile --------------------------------------------------------------------------
PROFILE_SCENARIO: dict[str, Any] = {
    "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
    "terrain": {"kind": "flat", "height": 0.1},
    "start": [1.0, 1.0], "goal": [9.0, 1.0],
    "missiles": [{"at": [5.0, 1.0, 0.5], "radius": 0.5},
                 {"at": [5.0, 3.0], "radius": 0.4, "shape": "cylinder"}],
    "limits": {"clearance": {"terrain": 0.2, "zones": 0.1}},
}


def test_the_profile_samples_the_track_against_the_terrain_and_the_clearance(
        client: Any) -> None:
    path = [[1.0, 1.0, 0.1], [3.0, 1.0, 0.5], [7.0, 1.0, 0.5], [9.0, 1.0, 0.1]]
    answer = post_json(client, "/scenario/profile",
                       {"scenario": PROFILE_SCENARIO, "path": path, "samples": 81})
    assert answer.status_code == 200, answer.text
    p = answer.json()
    s = np.array(p["distance"])
    assert s[0] == 0 and s[-1] == 8.0 and len(s) == 81  # the vertices fall on the samples
    assert p["vertices"] == [0.0, 2.0, 6.0, 8.0]
    assert np.allclose(p["x"], 1.0 + s) and np.allclose(p["y"], 1.0)
    assert np.allclose(p["ground"], 0.1)
    # SPEC §1: required = min(terrain clearance, s d), s = 0.5 min(beta, -alpha) = 0.5, d to the
    # nearer of the start and the goal
    d = np.minimum(s, 8.0 - s)
    assert np.allclose(p["required"], np.minimum(0.2, 0.5 * d), atol=1e-6)
    z = np.interp(s, [0, 2, 6, 8], [0.1, 0.5, 0.5, 0.1])
    assert np.allclose(p["z"], z, atol=1e-6)
    # the path runs through the ball (with its 0.1 clearance, r = 0.6 around z = 0.5), never
    # near the cylinder 2 units north
    (zone,) = p["zones"]
    assert (zone["kind"], zone["index"], zone["shape"], zone["relation"]) == (
        "missiles", 0, "ball", "through")
    spanned = s[zone["where"]]
    assert spanned.min() > 3.4 - 1e-9 and spanned.max() < 4.6 + 1e-9  # x 4.4 to 5.6
    middle = zone["where"].index(int(np.argmin(np.abs(s - 4.0))))
    assert zone["top"][middle] == pytest.approx(0.5 + 0.6, abs=1e-6)
    assert zone["bottom"][middle] == pytest.approx(max(0.5 - 0.6, 0.1), abs=1e-6)
    assert p["geo_defaulted"] is True and p["unit_m"] == 100.0


def test_an_invalid_scenario_of_a_profile_is_named_under_scenario(client: Any) -> None:
    bad = {**PROFILE_SCENARIO, "planner": {"waypoints": 2}}
    answer = post_json(client, "/scenario/profile",
                       {"scenario": bad, "path": [[1, 1, 0.2], [9, 1, 0.2]]})
    assert answer.status_code == 422
    assert [e["pointer"] for e in answer.json()["errors"]] == ["#/scenario/planner/waypoints"]
    short = post_json(client, "/scenario/profile",
                      {"scenario": PROFILE_SCENARIO, "path": [[1, 1, 0.2]]})
    assert short.status_code == 422
    assert short.json()["errors"][0]["pointer"] == "#/path"


def test_a_jobs_profile_and_scenario_are_served_for_the_page(client: Any) -> None:
    scenario = small_scenario("fake", generations=3)
    job = post_json(client, "/plan", scenario).json()["id"]
    accepted = client.get(f"/plan/{job}/scenario")
    assert accepted.status_code == 200
    assert accepted.json() == Scenario.from_dict(scenario).model_dump(mode="json")
    wait_until(lambda: client.get(f"/plan/{job}").json()["status"] == "succeeded", 30,
               what="the job to succeed")
    result = client.get(f"/plan/{job}").json()["result"]
    profile = client.get(f"/plan/{job}/profile")
    assert profile.status_code == 200
    assert len(profile.json()["vertices"]) == len(result["path"])
    assert client.get(f"/plan/{job}/profile",
                      headers={"If-None-Match": profile.headers["etag"]}).status_code == 304
    assert client.get("/plan/nope/profile").status_code == 404
    assert client.get("/plan/nope/scenario").status_code == 404


# -- geodetic imports ------------------------------------------------------------------------------
def test_a_geojson_file_becomes_a_scenario_without_being_planned(client: Any) -> None:
    def point(lon: float, lat: float, **props: Any) -> dict[str, Any]:
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": props}

    doc = {"type": "FeatureCollection", "properties": {"name": "field"}, "features": [
        point(149.165, -35.363, role="start", alt_m=600), point(149.175, -35.356, role="goal"),
        point(149.170, -35.360, role="missile", radius_m=80, shape="cylinder")]}
    before = client.get("/plans").json()["total"]
    answer = post_json(client, "/scenario/import", doc, "application/geo+json")
    assert answer.status_code == 200, answer.text
    scenario = answer.json()["scenario"]
    assert scenario["name"] == "field" and scenario["missiles"][0]["shape"] == "cylinder"
    assert scenario["geo"]["origin"]["lat"] == pytest.approx(-35.363)
    Scenario.from_dict(scenario)
    assert client.get("/plans").json()["total"] == before
    bad = post_json(client, "/scenario/import", {"type": "Feature"}, "application/geo+json")
    assert bad.status_code == 422 and bad.json()["errors"][0]["pointer"] == "#/type"
    assert post_json(client, "/scenario/import", doc, "text/plain").status_code == 415


def test_a_dem_terrain_is_drawn_from_the_terrain_directory_alone(tmp_path: Path) -> None:
    doc = json.loads((ROOT / "scenarios" / "dem-valley.json").read_text())
    for directory, status in ((None, 403), (ROOT / "scenarios", 200)):
        settings = Settings(store=f"sqlite:///{tmp_path / 'jobs.sqlite3'}", workers=1,
                            plan_function="api_fakes:fake_plan", terrain_dir=directory)
        with TestClient(create_app(settings)) as client:
            answer = post_json(client, "/scenario/terrain", doc)
        assert answer.status_code == status, answer.text
    image = answer.json()
    geo = doc["geo"]
    low, high = image["height_range"]
    assert image["height_range_m"] == pytest.approx(
        [geo["origin"]["alt_amsl_m"] + v * geo["vertical_unit_m"] for v in (low, high)])
    assert png_pixels(image).shape[:2] == (512, 512)
