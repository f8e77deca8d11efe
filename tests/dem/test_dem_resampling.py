"""A geotiff terrain is the DEM resampled onto SPEC §1's grid, checked node by node against an
independent computation (pymap3d, pyproj, a hand-written bilinear)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from dem_helpers import (
    ORIGIN,
    UTM55S,
    reference_height,
    scenario_doc,
    utm_dem,
    wgs84_dem,
    write_geotiff,
)
from rasterio.transform import Affine

from gcs_planner import dem
from gcs_planner.errors import ScenarioError
from gcs_planner.scenario import Scenario, load_scenario
from gcs_planner.terrain import Grid, terrain_from_spec


def _save(tmp_path: Path, doc: dict[str, object], name: str = "scenario.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def _check_every_node(scenario: Scenario, data: np.ndarray, transform: Affine, crs: str,
                      *, expected_d: float) -> Grid:
    terrain = terrain_from_spec(scenario.terrain)
    assert isinstance(terrain, Grid)
    (x0, x1), (y0, y1) = scenario.bounds.x, scenario.bounds.y
    grid = scenario.terrain.grid()  # type: ignore[union-attr]
    d = grid.spacing[0]
    assert grid.spacing == (d, d) and d == pytest.approx(expected_d, rel=1e-12)
    nx, ny = math.floor((x1 - x0) / d) + 2, math.floor((y1 - y0) / d) + 2
    np.testing.assert_allclose(terrain.xs, x0 + d * np.arange(nx), rtol=0, atol=1e-12)
    np.testing.assert_allclose(terrain.ys, y0 + d * np.arange(ny), rtol=0, atol=1e-12)
    assert terrain.xs[-2] <= x1 < terrain.xs[-1]  # one node past the far edge
    assert terrain.ys[-2] <= y1 < terrain.ys[-1]
    geo = scenario.geo.model_dump()
    nodes = [(i, j) for j in range(ny) for i in range(nx)]
    if len(nodes) > 2000:  # every corner and edge node, and a seeded sample of the rest
        rng = np.random.default_rng(0)
        edge = [(i, j) for i, j in nodes if i in (0, nx - 1) or j in (0, ny - 1)]
        nodes = edge + [nodes[k] for k in rng.choice(len(nodes), 2000 - len(edge), False)]
    for i, j in nodes:
        expected = reference_height(terrain.xs[i], terrain.ys[j], geo, data, transform, crs)
        # 1e-9 units = 1e-7 m: the same arithmetic in another order
        assert grid.heights[j, i] == pytest.approx(expected, abs=1e-9), (i, j)
    return terrain


def test_a_utm_dem_is_sampled_at_every_node_as_pymap3d_and_pyproj_place_it(
        tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "dem.tif", pixel_m=30.0)
    scenario = load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(-8, 8, -6, 7))))
    # d = the smaller pixel side (30 m) / unit_m (100 m)
    _check_every_node(scenario, data, transform, UTM55S, expected_d=0.3)


def test_a_dem_in_geographic_degrees_spaces_its_nodes_by_111320_m_per_degree(
        tmp_path: Path) -> None:
    _, data, transform = wgs84_dem(tmp_path / "dem.tif", arcsec=1.0)
    scenario = load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(-20, 20, -20, 20),
                                                          geo={"origin": dict(ORIGIN),
                                                               "unit_m": 10.0,
                                                               "vertical_unit_m": 10.0})))
    width_m = 111320.0 / 3600.0 * math.cos(math.radians(ORIGIN["lat"]))
    _check_every_node(scenario, data, transform, "EPSG:4326", expected_d=width_m / 10.0)


def test_a_rotated_scenario_frame_turns_every_node_before_it_is_sampled(
        tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "dem.tif", pixel_m=25.0)
    geo = {"origin": dict(ORIGIN), "unit_m": 100.0, "vertical_unit_m": 50.0,
           "rotation_deg": 33.0}
    scenario = load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(-10, 10, -8, 9),
                                                          geo=geo)))
    _check_every_node(scenario, data, transform, UTM55S, expected_d=0.25)


def test_a_dem_with_a_rotated_affine_transform_is_read_through_its_inverse(
        tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "dem.tif", pixel_m=20.0, size=300, rotation_deg=20.0)
    scenario = load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(-12, 12, -12, 12))))
    _check_every_node(scenario, data, transform, UTM55S, expected_d=0.2)


def test_between_nodes_the_dem_terrain_is_bilinear_exactly_as_a_grid_terrain(
        tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif")
    doc = scenario_doc("dem.tif", bounds=(-8, 8, -6, 7))
    scenario = load_scenario(_save(tmp_path, doc))
    grid = scenario.terrain.grid()  # type: ignore[union-attr]
    same = Grid(grid.origin, grid.spacing, grid.heights.tolist())
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-8, 8, 2000), rng.uniform(-6, 7, 2000)
    terrain = terrain_from_spec(scenario.terrain)
    np.testing.assert_allclose(terrain.height(x, y), same.height(x, y), rtol=0, atol=1e-14)
    as_grid_doc = dict(doc, terrain={"kind": "grid", "origin": list(grid.origin),
                                     "spacing": list(grid.spacing),
                                     "heights": grid.heights.tolist()})
    as_grid = terrain_from_spec(Scenario.from_dict(as_grid_doc).terrain)
    np.testing.assert_allclose(terrain.height(x, y), as_grid.height(x, y), rtol=0, atol=1e-14)


def test_heights_in_feet_and_scaled_integers_become_metres(tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "metres.tif", pixel_m=30.0)
    feet = (data / 0.3048).astype("float32")
    write_geotiff(tmp_path / "feet.tif", feet, transform, UTM55S, units="ft")
    decimetres = np.round((data - 500.0) * 10.0).astype("int16")
    write_geotiff(tmp_path / "dm.tif", decimetres, transform, UTM55S, scale=0.1, offset=500.0)
    heights = {}
    for name in ("metres.tif", "feet.tif", "dm.tif"):
        doc = scenario_doc(name, bounds=(-8, 8, -6, 7))
        heights[name] = load_scenario(_save(tmp_path, doc, f"{name}.json")).terrain.grid().heights  # type: ignore[union-attr]
    np.testing.assert_allclose(heights["feet.tif"], heights["metres.tif"], atol=1e-6)
    # rounding to 0.1 m moves a bilinear mean by at most 0.05 m = 5e-4 units
    np.testing.assert_allclose(heights["dm.tif"], heights["metres.tif"], atol=5e-4 + 1e-9)


def test_a_node_on_a_nodata_hole_is_an_error_that_names_the_node(tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "clean.tif", pixel_m=30.0)
    holed = data.copy()
    holed[95:105, 95:105] = -9999.0  # the middle of the raster: under the origin
    write_geotiff(tmp_path / "holed.tif", holed, transform, UTM55S, nodata=-9999.0)
    with pytest.raises(ScenarioError, match=r"nodata in 'holed.tif'") as caught:
        load_scenario(_save(tmp_path, scenario_doc("holed.tif", bounds=(-8, 8, -6, 7))))
    assert caught.value.field == "terrain"
    assert "the node at (" in caught.value.message and "lat -35.36" in caught.value.message


def test_a_nodata_hole_outside_the_bounds_does_no_harm(tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "clean.tif", pixel_m=30.0)
    holed = data.copy()
    holed[:5, :5] = -9999.0  # the north-west corner, 2.8 km from the origin
    write_geotiff(tmp_path / "holed.tif", holed, transform, UTM55S, nodata=-9999.0)
    scenario = load_scenario(_save(tmp_path, scenario_doc("holed.tif", bounds=(-8, 8, -6, 7))))
    _check_every_node(scenario, holed, transform, UTM55S, expected_d=0.3)


def test_a_nan_elevation_counts_as_nodata(tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "clean.tif", pixel_m=30.0)
    holed = data.copy()
    holed[100, 100] = np.nan
    write_geotiff(tmp_path / "nan.tif", holed, transform, UTM55S)
    with pytest.raises(ScenarioError, match="nodata"):
        load_scenario(_save(tmp_path, scenario_doc("nan.tif", bounds=(-8, 8, -6, 7))))


def test_bounds_that_reach_past_the_raster_are_an_error_that_names_a_node(
        tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif", pixel_m=30.0)  # 6 km square around the origin
    with pytest.raises(ScenarioError, match=r"is outside 'dem.tif'") as caught:
        load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(0, 40, 0, 10))))
    assert caught.value.field == "terrain"
    assert "must cover the whole of bounds" in caught.value.message


def test_a_dem_placed_at_the_default_origin_far_away_is_outside(tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif")
    doc = scenario_doc("dem.tif", geo={"origin": {"lat": 47.0, "lon": 8.0, "alt_amsl_m": 400},
                                       "unit_m": 100.0, "vertical_unit_m": 100.0})
    with pytest.raises(ScenarioError, match="outside"):
        load_scenario(_save(tmp_path, doc))


def test_a_dem_far_finer_than_the_map_is_refused_with_the_grid_size(tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif", pixel_m=0.5, size=400)
    doc = scenario_doc("dem.tif", bounds=(-0.9, 0.9, -0.9, 0.9))
    scenario = load_scenario(_save(tmp_path, doc))  # 1.8 / 0.005 + 2 = 362 nodes a side: fine
    assert scenario.terrain.grid().shape == (362, 362)  # type: ignore[union-attr]
    with pytest.raises(dem.DemError, match=r"362 x 362 grid \(131,044 nodes, at most 1,000\)"):
        dem.load_grid(scenario.terrain._file, 1, scenario.geo, scenario.bounds,  # type: ignore[union-attr]
                      max_nodes=1000)


def test_a_missing_band_and_a_missing_file_name_their_field(tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif")
    doc = scenario_doc("dem.tif", bounds=(-8, 8, -6, 7))
    doc["terrain"]["band"] = 2  # type: ignore[index]
    with pytest.raises(ScenarioError, match="has 1 band, not band 2") as caught:
        load_scenario(_save(tmp_path, doc))
    assert caught.value.field == "terrain.band"
    with pytest.raises(ScenarioError, match=r"no such file 'nope\.tif'") as missing:
        load_scenario(_save(tmp_path, scenario_doc("nope.tif")))
    assert missing.value.field == "terrain.path"


def test_a_file_that_is_not_a_geotiff_is_refused_by_name(tmp_path: Path) -> None:
    (tmp_path / "notes.tif").write_text("not a raster", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"'notes\.tif' is not a readable GeoTIFF"):
        load_scenario(_save(tmp_path, scenario_doc("notes.tif")))


def test_a_raster_without_a_crs_is_refused(tmp_path: Path) -> None:
    data = np.full((50, 50), 600.0, dtype="float32")
    import rasterio

    with rasterio.open(tmp_path / "bare.tif", "w", driver="GTiff", height=50, width=50, count=1,
                       dtype="float32", transform=Affine.translation(0, 50) @ Affine.scale(1, -1)
                       ) as dst:
        dst.write(data, 1)
    with pytest.raises(ScenarioError, match="declares no coordinate reference system"):
        load_scenario(_save(tmp_path, scenario_doc("bare.tif")))


def test_a_raster_with_no_georeference_at_all_is_refused_without_a_warning(
        tmp_path: Path) -> None:
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    with pytest.warns(NotGeoreferencedWarning), rasterio.open(  # writing it warns, rightly
            tmp_path / "plain.tif", "w", driver="GTiff", height=8, width=8, count=1,
            dtype="float32") as dst:
        dst.write(np.zeros((8, 8), dtype="float32"), 1)
    with pytest.raises(ScenarioError, match="declares no coordinate reference system"):
        load_scenario(_save(tmp_path, scenario_doc("plain.tif")))  # (warnings are errors here)


def test_the_path_is_relative_to_the_scenario_file_and_made_absolute_for_results(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "maps").mkdir()
    (tmp_path / "elsewhere").mkdir()
    utm_dem(tmp_path / "maps" / "dem.tif")
    file = _save(tmp_path / "maps", scenario_doc("dem.tif", bounds=(-8, 8, -6, 7)))
    monkeypatch.chdir(tmp_path / "elsewhere")  # the current directory plays no part
    scenario = load_scenario(file)
    assert scenario.terrain.path == str(tmp_path / "maps" / "dem.tif")  # type: ignore[union-attr]
    again = Scenario.from_dict(scenario.model_dump(mode="json"))  # as a result's input is read
    assert again.terrain.grid().sha256 == scenario.terrain.grid().sha256  # type: ignore[union-attr]
    replanned = scenario.with_planner(seed=7)
    assert replanned.terrain.path == scenario.terrain.path  # type: ignore[union-attr]


def test_a_relative_path_with_no_file_to_be_relative_to_is_refused(tmp_path: Path) -> None:
    utm_dem(tmp_path / "dem.tif")
    with pytest.raises(ScenarioError, match=r"'dem\.tif' is relative"):
        terrain_from_spec(Scenario.from_dict(scenario_doc("dem.tif")).terrain)
    absolute = Scenario.from_dict(scenario_doc(str(tmp_path / "dem.tif"), bounds=(-8, 8, -6, 7)))
    assert isinstance(terrain_from_spec(absolute.terrain), Grid)


def test_the_same_content_and_frame_is_resampled_once(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    utm_dem(tmp_path / "dem.tif")
    (tmp_path / "copy").mkdir()
    (tmp_path / "copy" / "dem.tif").write_bytes((tmp_path / "dem.tif").read_bytes())
    calls: list[str] = []
    real = dem._resample_fd

    def counting(*args: object, **kwargs: object) -> dem.DemGrid:
        calls.append(str(args[1]))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(dem, "_resample_fd", counting)
    doc = scenario_doc("dem.tif", bounds=(-8, 8, -6, 7))
    first = load_scenario(_save(tmp_path, doc))
    for _ in range(3):
        terrain_from_spec(first.terrain)
        load_scenario(_save(tmp_path, doc))
    load_scenario(_save(tmp_path / "copy", doc))  # same bytes elsewhere: same grid
    assert len(calls) == 1
    moved = dict(doc, geo={"origin": dict(ORIGIN, alt_amsl_m=500.0), "unit_m": 100.0,
                           "vertical_unit_m": 100.0})
    lower = load_scenario(_save(tmp_path, moved, "moved.json"))
    assert len(calls) == 2  # another origin altitude: another grid
    # 60 m lower origin: 0.6 units higher (and lat/lon of the nodes move by millimetres, as
    # pymap3d's tangent plane is 60 m lower)
    np.testing.assert_allclose(lower.terrain.grid().heights,  # type: ignore[union-attr]
                               first.terrain.grid().heights + 0.6,  # type: ignore[union-attr]
                               rtol=0, atol=1e-4)
    utm_dem(tmp_path / "dem.tif", pixel_m=31.0)  # new content, same name
    load_scenario(_save(tmp_path, doc))
    assert len(calls) == 3
    assert dem.cache_size() == 3


def test_the_error_bound_covers_the_distance_to_the_rasters_own_surface(tmp_path: Path) -> None:
    _, data, transform = utm_dem(tmp_path / "dem.tif", pixel_m=30.0, rotation_deg=12.0,
                                 size=260)
    geo = {"origin": dict(ORIGIN), "unit_m": 100.0, "vertical_unit_m": 100.0,
           "rotation_deg": -25.0}
    scenario = load_scenario(_save(tmp_path, scenario_doc("dem.tif", bounds=(-8, 8, -8, 8),
                                                          geo=geo)))
    grid = scenario.terrain.grid()  # type: ignore[union-attr]
    terrain = terrain_from_spec(scenario.terrain)
    rng = np.random.default_rng(11)
    errors_m = [abs(terrain.height_at(x, y) - reference_height(x, y, geo, data, transform,
                                                                UTM55S)) * 100.0
                for x, y in rng.uniform(-8, 8, (1500, 2))]
    assert 0 < max(errors_m) <= grid.error_bound_m
