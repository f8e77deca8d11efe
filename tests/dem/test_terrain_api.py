"""The service's terrain directory: PUT /terrain uploads GeoTIFFs (validated before kept, capped,
nothing left behind), GET /terrain lists them, and scenarios read DEMs only from it (403 for
anything leading outside, never opened)."""

from __future__ import annotations

import asyncio
import hashlib
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dem_helpers import utm_dem, write_geotiff
from fastapi.testclient import TestClient
from rasterio.transform import Affine

from api.main import create_app
from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
VALLEY_TIF = ROOT / "scenarios" / "dem-valley.tif"


def valley_scenario(path: str = "valley.tif") -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((ROOT / "scenarios" / "dem-valley.json").read_text())
    doc["terrain"]["path"] = path
    # a seeded run with no wall-clock budget: the same path on every machine
    doc["planner"] = {"algorithm": "separate-jade", "waypoints": 8, "generations": 40}
    return doc


@pytest.fixture(scope="module")
def dirs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("terrain-api")
    terrain = base / "terrain"
    terrain.mkdir()
    outside = base / "outside"
    outside.mkdir()
    secret, _, _ = utm_dem(outside / "secret.tif")
    (terrain / "escape.tif").symlink_to(secret)
    return {"base": base, "terrain": terrain, "outside": outside, "secret": secret}


@pytest.fixture(scope="module")
def client(dirs: dict[str, Path]) -> Iterator[TestClient]:
    settings = Settings(store=f"sqlite:///{dirs['base'] / 'jobs.sqlite3'}", workers=1,
                        worker_nice=0, terrain_dir=dirs["terrain"],
                        terrain_max_bytes=2 * 2**20)
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def _contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if not p.is_symlink()}


def _wait(client: TestClient, job_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/plan/{job_id}").json()
        if doc["status"] not in ("queued", "running"):
            return doc
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


def test_a_geotiff_is_uploaded_listed_with_its_crs_and_extent_and_can_be_replaced(
        client: TestClient, dirs: dict[str, Path]) -> None:
    body = VALLEY_TIF.read_bytes()
    created = client.put("/terrain/valley.tif", content=body,
                         headers={"Content-Type": "image/tiff"})
    assert created.status_code == 201, created.text
    assert created.headers["location"] == "/terrain/valley.tif"
    entry = created.json()
    assert entry["sha256"] == hashlib.sha256(body).hexdigest()
    assert (entry["crs"], entry["width"], entry["height"]) == ("EPSG:32755", 200, 200)
    assert entry["bounds"] == [675000.0, 6072000.0, 681000.0, 6078000.0]
    west, south, east, north = entry["bounds_wgs84"]
    assert 148.9 < west < east < 149.0 and -35.5 < south < north < -35.4
    assert (dirs["terrain"] / "valley.tif").read_bytes() == body
    listed = {f["name"]: f for f in client.get("/terrain").json()["files"]}
    assert listed["valley.tif"]["sha256"] == entry["sha256"]
    assert listed["escape.tif"]["error"] == "a symlink: not read"
    assert client.get("/terrain/valley.tif").json()["crs"] == "EPSG:32755"
    again = client.put("/terrain/valley.tif", content=body)
    assert again.status_code == 200
    assert client.put("/terrain/valley.tif", content=body,
                      headers={"If-None-Match": "*"}).status_code == 412


@pytest.mark.parametrize(("make", "message"), [
    (lambda d: b"II*\x00 this is not really a TIFF", "is not a readable GeoTIFF"),
    (lambda d: b"\x89PNG\r\n\x1a\n" + bytes(200), "is not a readable GeoTIFF"),
    (lambda d: b"", "empty body"),
])
def test_a_file_that_is_not_a_usable_geotiff_is_422_and_leaves_nothing(
        client: TestClient, dirs: dict[str, Path], make: Any, message: str) -> None:
    before = _contents(dirs["terrain"])
    answer = client.put("/terrain/bad.tif", content=make(dirs))
    assert answer.status_code == 422
    assert message in answer.json()["detail"]
    assert _contents(dirs["terrain"]) == before


def test_a_tiff_without_a_crs_is_422(client: TestClient, dirs: dict[str, Path],
                                     tmp_path: Path) -> None:
    import rasterio

    path = tmp_path / "bare.tif"
    with rasterio.open(path, "w", driver="GTiff", height=20, width=20, count=1,
                       dtype="float32",
                       transform=Affine.translation(0, 20) @ Affine.scale(1, -1)) as dst:
        dst.write(np.zeros((20, 20), dtype="float32"), 1)
    before = _contents(dirs["terrain"])
    answer = client.put("/terrain/bare.tif", content=path.read_bytes())
    assert answer.status_code == 422
    assert "declares no coordinate reference system" in answer.json()["detail"]
    assert _contents(dirs["terrain"]) == before


@pytest.mark.parametrize(("name", "status"), [
    ("%2E%2E%2Fouter.tif", 403),             # ../outer.tif
    ("sub%2F..%2F..%2Fouter.tif", 403),       # sub/../../outer.tif
    ("%2Fetc%2Fouter.tif", 403),              # /etc/outer.tif
    ("escape.tif", 403),                      # a symlink to a file outside
    ("a" * 300 + ".tif", 422),
    ("x" * 200 + ".tif", 422),
    ("sub%2Fdem.tif", 422),
    ("dem.png", 422),
    (".hidden.tif", 422),
])
def test_names_that_lead_out_or_are_not_plain_geotiff_names_are_refused_unwritten(
        client: TestClient, dirs: dict[str, Path], name: str, status: int) -> None:
    terrain, outside = _contents(dirs["terrain"]), _contents(dirs["outside"])
    answer = client.put(f"/terrain/{name}", content=VALLEY_TIF.read_bytes())
    assert answer.status_code == status, answer.text
    assert answer.headers["content-type"] == "application/problem+json"
    assert _contents(dirs["terrain"]) == terrain and _contents(dirs["outside"]) == outside
    assert not (dirs["base"] / "outer.tif").exists()
    assert (dirs["terrain"] / "escape.tif").is_symlink()


def test_a_body_over_the_cap_is_413_and_leaves_nothing(client: TestClient,
                                                       dirs: dict[str, Path]) -> None:
    before = _contents(dirs["terrain"])

    def chunks() -> Iterator[bytes]:  # chunked: no Content-Length to refuse up front
        for _ in range(40):
            yield bytes(100_000)

    answer = client.put("/terrain/huge.tif", content=chunks())
    assert answer.status_code == 413
    assert "GCS_TERRAIN_MAX_BYTES" in answer.json()["detail"]
    assert _contents(dirs["terrain"]) == before


def test_a_2_gib_claim_is_413_before_a_byte_is_read(client: TestClient,
                                                    dirs: dict[str, Path]) -> None:
    app = client.app
    sent: list[dict[str, Any]] = []
    read: list[int] = []

    async def receive() -> dict[str, Any]:
        read.append(1)
        return {"type": "http.request", "body": b"x" * 65536, "more_body": True}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
             "method": "PUT", "scheme": "http", "path": "/terrain/big.tif",
             "raw_path": b"/terrain/big.tif", "query_string": b"", "root_path": "",
             "headers": [(b"host", b"testserver"), (b"content-length", b"2147483648"),
                         (b"content-type", b"image/tiff")],
             "client": ("127.0.0.1", 1), "server": ("testserver", 80), "state": {}}
    asyncio.run(app(scope, receive, send))  # type: ignore[arg-type]
    assert sent[0]["status"] == 413
    assert read == []
    assert not (dirs["terrain"] / "big.tif").exists()


def test_a_scenario_over_an_uploaded_dem_is_planned_and_its_mission_stands_on_it(
        client: TestClient, dirs: dict[str, Path]) -> None:
    assert client.put("/terrain/valley.tif", content=VALLEY_TIF.read_bytes()).status_code in (
        200, 201)
    submitted = client.post("/plan", json=valley_scenario())
    assert submitted.status_code == 202, submitted.text
    done = _wait(client, submitted.json()["id"])
    assert done["status"] == "succeeded", done
    assert done["result"]["input"]["terrain"]["path"] == "valley.tif"  # the name, no server path
    # the result records which content the name held: the hash GET /terrain lists
    listed = client.get("/terrain/valley.tif").json()
    assert done["result"]["dem"]["sha256"] == listed["sha256"]
    assert done["result"]["dem"]["path"] == "valley.tif" and done["result"]["dem"]["band"] == 1
    plan = client.get(f"/plan/{done['id']}/mission", params={"format": "qgc"})
    assert plan.status_code == 200, plan.text
    home = plan.json()["mission"]["plannedHomePosition"]
    start_z = done["result"]["path"][0][2]
    doc = valley_scenario()
    assert home[2] == pytest.approx(doc["geo"]["origin"]["alt_amsl_m"]
                                    + start_z * doc["geo"]["vertical_unit_m"], abs=1e-6)


@pytest.mark.parametrize(("path", "status", "message"), [
    ("../outside/secret.tif", 403, "leads out of the terrain directory"),
    ("escape.tif", 403, "goes through a symlink"),
    ("ABSOLUTE", 403, "is an absolute path"),
    ("missing.tif", 422, "no such file 'missing.tif' in the terrain directory"),
    ("b" * 300 + ".tif", 422, "longer than 255 bytes"),
])
def test_a_scenario_naming_a_dem_outside_the_directory_is_refused_and_it_is_never_opened(
        client: TestClient, dirs: dict[str, Path], path: str, status: int, message: str,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    import rasterio

    opened: list[str] = []
    real_open, real_rasterio = os.open, rasterio.open

    def spy(file: Any, *args: Any, **kwargs: Any) -> Any:
        opened.append(str(file))
        return real_open(file, *args, **kwargs)

    def spy_rasterio(file: Any, *args: Any, **kwargs: Any) -> Any:
        opened.append(os.path.realpath(str(file)))
        return real_rasterio(file, *args, **kwargs)

    monkeypatch.setattr(os, "open", spy)
    monkeypatch.setattr(rasterio, "open", spy_rasterio)
    name = str(dirs["secret"]) if path == "ABSOLUTE" else path
    answer = client.post("/plan", json=valley_scenario(name))
    assert answer.status_code == status, answer.text
    assert message in answer.json()["detail"]
    assert not any("secret" in p for p in opened)


def test_a_geojson_scenario_over_an_uploaded_dem_is_accepted(client: TestClient) -> None:
    assert client.put("/terrain/valley.tif", content=VALLEY_TIF.read_bytes()).status_code in (
        200, 201)
    doc = {"type": "FeatureCollection",
           "properties": {"terrain": {"kind": "geotiff", "path": "valley.tif"},
                          "planner": {"algorithm": "separate-jade", "waypoints": 6,
                                      "generations": 20}},
           "features": [
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [148.9420, -35.4660]},
                "properties": {"role": "start"}},
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [148.9700, -35.4450]},
                "properties": {"role": "goal"}},
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [148.9560, -35.4560]},
                "properties": {"role": "missile", "radius_m": 200, "shape": "cylinder"}}]}
    answer = client.post("/plan", content=json.dumps(doc),
                         headers={"Content-Type": "application/geo+json"})
    assert answer.status_code == 202, answer.text
    done = _wait(client, answer.json()["id"])
    assert done["status"] == "succeeded", done
    assert done["result"]["input"]["terrain"]["path"] == "valley.tif"
    escape = dict(doc, properties=dict(doc["properties"],
                                       terrain={"kind": "geotiff", "path": "../x.tif"}))
    refused = client.post("/plan", content=json.dumps(escape),
                          headers={"Content-Type": "application/geo+json"})
    assert refused.status_code == 403


def test_without_a_terrain_directory_no_dem_is_read(tmp_path: Path) -> None:
    path = tmp_path / "dem.tif"
    write_geotiff(path, np.zeros((4, 4), dtype="float32"),
                  Affine.translation(0, 4) @ Affine.scale(1, -1), "EPSG:32755")
    settings = Settings(store=f"sqlite:///{tmp_path / 'jobs.sqlite3'}", workers=1,
                        worker_nice=0)
    with TestClient(create_app(settings)) as bare:
        assert bare.get("/terrain").json() == {"configured": False, "files": []}
        assert bare.put("/terrain/dem.tif", content=path.read_bytes()).status_code == 403
        answer = bare.post("/plan", json=valley_scenario("dem.tif"))
        assert answer.status_code == 403
        assert "no terrain directory" in answer.json()["detail"]
