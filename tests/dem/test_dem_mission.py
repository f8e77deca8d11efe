"""Missions over a DEM: AMSL altitudes are the DEM's height plus the path's height above it, the
terrain frame gives heights above the DEM, and QGroundControl's planned home stands on it."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import rasterio
from dem_helpers import reference_height

from gcs_planner import plan
from gcs_planner.geo import from_e7
from gcs_planner.mission import build_mission, export_mission
from gcs_planner.mission.build import build_mission_from_path
from gcs_planner.result import PlanResult, dem_source
from gcs_planner.scenario import Scenario, load_scenario
from gcs_planner.terrain import Grid, terrain_from_spec

ROOT = Path(__file__).resolve().parents[2]
VALLEY = ROOT / "scenarios" / "dem-valley.json"


@pytest.fixture(scope="module")
def valley() -> tuple[Scenario, PlanResult]:
    # separate-jade: a seeded run with no wall-clock budget plans the same path on every machine
    scenario = load_scenario(VALLEY).with_planner(algorithm="separate-jade", seed=2)
    return scenario, plan(scenario)


def _raster() -> tuple[np.ndarray, object, str]:
    with rasterio.open(ROOT / "scenarios" / "dem-valley.tif") as src:
        return src.read(1).astype(np.float64), src.transform, src.crs.to_string()


def _in_frame(scenario: Scenario, frame: str) -> Scenario:
    doc = scenario.model_dump(mode="json")
    doc["mission"]["altitude_frame"] = frame
    doc["mission"]["end"] = "land"   # lands at the goal: keeps its planned, ground-level altitude
    return Scenario.from_dict(doc)


def test_the_committed_dem_valley_is_what_its_script_makes() -> None:
    import runpy

    script = runpy.run_path(str(ROOT / "scripts" / "make_dem_scenario.py"))
    assert script["main"](["--check"]) == 0


def test_a_result_over_a_dem_records_the_files_content_hash_and_keeps_it_when_read_back(
        valley: tuple[Scenario, PlanResult]) -> None:
    scenario, result = valley
    doc = result.to_dict()
    with (ROOT / "scenarios" / "dem-valley.tif").open("rb") as f:
        digest = hashlib.file_digest(f, "sha256").hexdigest()
    assert doc["dem"]["sha256"] == digest
    assert doc["dem"]["path"] == str(ROOT / "scenarios" / "dem-valley.tif")  # made absolute
    assert (doc["dem"]["band"], doc["dem"]["crs"]) == (1, _raster()[2])
    assert doc["dem"]["pixel_m"] > 0 and doc["dem"]["error_bound_m"] >= 0
    assert PlanResult.from_dict(json.loads(json.dumps(doc))).to_dict()["dem"] == doc["dem"]
    flat = Scenario.from_dict({**scenario.model_dump(mode="json"),
                               "terrain": {"kind": "flat", "height": 0.0}})
    assert dem_source(flat) is None


def test_amsl_altitudes_are_the_dem_height_plus_the_height_above_it(
        valley: tuple[Scenario, PlanResult]) -> None:
    scenario, result = valley
    terrain = terrain_from_spec(scenario.terrain)
    assert isinstance(terrain, Grid)
    vu, base = scenario.geo.vertical_unit_m, scenario.geo.origin.alt_amsl_m
    amsl = build_mission_from_path(_in_frame(scenario, "amsl"), result.path)
    above = build_mission_from_path(_in_frame(scenario, "terrain"), result.path)
    relative = build_mission_from_path(_in_frame(scenario, "relative"), result.path)
    data, transform, crs = _raster()
    bound = scenario.terrain.grid().error_bound_m  # type: ignore[union-attr]
    geo = scenario.geo.model_dump()
    waypoints = [(a, t, r) for a, t, r in zip(amsl.items, above.items, relative.items,
                                              strict=True) if a.command == 16 and a.seq > 0]
    assert len(waypoints) == len(result.path) - 1
    start_amsl = base + result.path[0][2] * vu
    for (a, t, r), (x, y, z) in zip(waypoints, result.path[1:], strict=True):
        dem_m = base + terrain.height_at(x, y) * vu  # the DEM as the planner saw it
        assert a.z == pytest.approx(base + z * vu, abs=1e-3)
        assert t.z == pytest.approx((z - terrain.height_at(x, y)) * vu, abs=1e-3)
        assert a.z == pytest.approx(dem_m + t.z, abs=2e-3)
        assert r.z == pytest.approx(a.z - start_amsl, abs=2e-3)
        # and the raster itself, read independently, within the resampling bound
        raster_m = base + reference_height(x, y, geo, data, transform, crs) * vu
        assert abs(a.z - (raster_m + t.z)) <= bound + 1e-3
    heights_above = [t.z for _, t, _ in waypoints]
    assert min(heights_above[:-1]) > 0 and heights_above[-1] == 0.0  # the goal is on the ground


def test_the_qgc_plan_puts_the_planned_home_on_the_dem_at_the_start(
        valley: tuple[Scenario, PlanResult]) -> None:
    scenario, result = valley
    plan_doc = json.loads(export_mission(build_mission(result), "qgc"))
    lat, lon, alt = plan_doc["mission"]["plannedHomePosition"]
    terrain = terrain_from_spec(scenario.terrain)
    x, y = scenario.start[:2]
    vu, base = scenario.geo.vertical_unit_m, scenario.geo.origin.alt_amsl_m
    assert alt == pytest.approx(base + terrain.height_at(x, y) * vu, abs=1e-9)
    data, transform, crs = _raster()
    raster_m = base + reference_height(x, y, scenario.geo.model_dump(), data, transform,
                                       crs) * vu
    assert abs(alt - raster_m) <= scenario.terrain.grid().error_bound_m  # type: ignore[union-attr]
    # the home's position is the start's, through the same geodesy as every item
    first = build_mission(result).items[0]
    assert (from_e7(first.x), from_e7(first.y)) == pytest.approx((lat, lon), abs=1e-7)
    assert math.isfinite(alt) and 500 < alt < 1200


def test_the_grid_stays_within_its_error_bound_of_the_raster(
        valley: tuple[Scenario, PlanResult]) -> None:
    scenario, _ = valley
    terrain = terrain_from_spec(scenario.terrain)
    data, transform, crs = _raster()
    geo = scenario.geo.model_dump()
    bound = scenario.terrain.grid().error_bound_m  # type: ignore[union-attr]
    rng = np.random.default_rng(5)
    worst = 0.0
    for x, y in rng.uniform(0, 10, (400, 2)):
        error_m = abs(terrain.height_at(x, y) - reference_height(x, y, geo, data, transform,
                                                                 crs)) * geo["vertical_unit_m"]
        worst = max(worst, error_m)
    assert worst <= bound
    assert worst > 0  # the grid is a resampling, not the raster itself
