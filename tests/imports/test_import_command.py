"""``gcs-planner scenario import``: a GeoJSON or .plan file in, a scenario file out that plans."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from gcs_planner.cli import main
from gcs_planner.scenario import load_scenario
from gcs_planner.terrain import Grid, terrain_from_spec

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).resolve().parents[2]


def test_a_plan_file_becomes_a_scenario_file_and_the_choices_go_to_stderr(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fenced.json"
    assert main(["scenario", "import", str(DATA / "fenced.plan"), "--vias", "-o", str(out)]) == 0
    captured = capsys.readouterr()
    scenario = load_scenario(out)
    assert (len(scenario.vias), len(scenario.missiles)) == (2, 2)
    assert "unit_m 160 m (chosen: the map spans about 10 units)" in captured.err
    assert "1 rally point not used" in captured.err
    assert captured.out.startswith(f"scenario   {out}")


def test_without_output_the_scenario_goes_to_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "import", str(DATA / "canberra.geojson")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["name"] == "canberra-hand" and doc["geo"]["unit_m"] == 270.0


def test_a_polygon_fence_is_one_line_on_stderr_and_exit_1(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "import", str(DATA / "polygon-fence.plan")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["gcs-planner scenario: error: geoFence.polygons.0: an exclusion polygon fence: "
                   "polygon fences are not modelled yet (circles are: an exclusion circle is a "
                   "cylinder kill zone, an inclusion circle the bounds); draw it as circles or "
                   "remove it"]


def test_a_dem_given_on_the_command_line_is_written_relative_to_the_scenario_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "maps").mkdir()
    (tmp_path / "out").mkdir()
    shutil.copy(ROOT / "scenarios" / "dem-valley.tif", tmp_path / "maps" / "valley.tif")
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [148.942, -35.466]},
         "properties": {"role": "start"}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [148.970, -35.445]},
         "properties": {"role": "goal"}}]}
    (tmp_path / "points.geojson").write_text(json.dumps(doc), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    assert main(["scenario", "import", "points.geojson", "--terrain", "maps/valley.tif", "-o",
                 "out/points.json"]) == 0
    written = json.loads((tmp_path / "out" / "points.json").read_text(encoding="utf-8"))
    assert written["terrain"] == {"kind": "geotiff", "path": "../maps/valley.tif", "band": 1}
    monkeypatch.chdir(ROOT)
    assert isinstance(terrain_from_spec(load_scenario(tmp_path / "out" / "points.json").terrain),
                      Grid)


def test_the_format_can_be_forced_and_a_wrong_one_says_what_it_expected(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "fenced.json"
    shutil.copy(DATA / "fenced.plan", copy)
    assert main(["scenario", "import", str(copy)]) == 1
    assert "a geodetic scenario is a GeoJSON FeatureCollection" in capsys.readouterr().err
    assert main(["scenario", "import", str(copy), "--format", "qgc"]) == 0
