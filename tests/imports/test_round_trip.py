"""Our own exports come back: a mission's GeoJSON and .plan imported again give the same start,
goal and zones, within a centimetre."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pymap3d
import pytest

from gcs_planner.flyability import annotate_export
from gcs_planner.geo import GeoPoint, scenario_to_geodetic
from gcs_planner.imports import import_geojson, import_qgc_plan
from gcs_planner.mission import export_mission
from gcs_planner.mission.build import build_mission_from_path
from gcs_planner.scenario import Scenario, load_scenario, resolve_point
from gcs_planner.terrain import terrain_from_spec

ROOT = Path(__file__).resolve().parents[2]


def _apart_m(a: GeoPoint, b: GeoPoint) -> float:
    e, n, _ = pymap3d.geodetic2enu(b.lat, b.lon, 0.0, a.lat, a.lon, 0.0)
    return math.sqrt(float(e) ** 2 + float(n) ** 2 + (b.alt_amsl_m - a.alt_amsl_m) ** 2)


def _where(scenario: Scenario, point: list[float]) -> GeoPoint:
    return scenario_to_geodetic(*resolve_point(point, terrain_from_spec(scenario.terrain)),
                                scenario.geo)


def _path(scenario: Scenario) -> list[list[float]]:
    terrain = terrain_from_spec(scenario.terrain)
    start, goal = (resolve_point(p, terrain) for p in (scenario.start, scenario.goal))
    mid = [(a + b) / 2 for a, b in zip(start, goal, strict=True)]
    quarter = [(3 * a + b) / 4 for a, b in zip(start, goal, strict=True)]
    lift = 0.3
    return [list(start), [quarter[0], quarter[1] + 0.4, quarter[2] + lift],
            [mid[0] + 0.3, mid[1], mid[2] + lift], list(goal)]


@pytest.fixture(params=["example", "dem-valley", "flank-30"])
def original(request: pytest.FixtureRequest) -> Scenario:
    return load_scenario(ROOT / "scenarios" / f"{request.param}.json")


def test_the_geojson_export_imports_back_to_the_same_start_goal_and_zones(
        original: Scenario) -> None:
    path = _path(original)
    text = export_mission(build_mission_from_path(original, path), "geojson")
    # what the CLI writes for a path that is not flyable: a foreign member the import ignores
    text = annotate_export(text, "geojson", ["the path is not flyable"])
    back = import_geojson(json.loads(text)).scenario
    assert back.name == original.name
    assert _apart_m(_where(original, original.start), _where(back, back.start)) < 0.01
    assert _apart_m(_where(original, original.goal), _where(back, back.goal)) < 0.01
    for kind in ("missiles", "radars"):
        before, after = getattr(original, kind), getattr(back, kind)
        assert len(after) == len(before)
        for a, b in zip(before, after, strict=True):
            assert _apart_m(_where(original, a.at), _where(back, b.at)) < 0.01
            assert b.radius * back.geo.unit_m == pytest.approx(a.radius * original.geo.unit_m,
                                                               abs=1e-6)
            assert b.shape == a.shape


def _in_frame(scenario: Scenario, frame: str) -> Scenario:
    doc = scenario.model_dump(mode="json")
    doc["mission"]["altitude_frame"] = frame
    return Scenario.from_dict(doc)


@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_the_qgc_plan_export_imports_back_with_its_waypoints_as_vias(
        original: Scenario, frame: str) -> None:
    original = _in_frame(original, frame)
    path = _path(original)
    mission = build_mission_from_path(original, path)
    terrain = original.terrain.model_dump(mode="json")
    text = annotate_export(export_mission(mission, "qgc"), "qgc", ["the path is not flyable"])
    back = import_qgc_plan(json.loads(text), vias=True,
                           settings={"terrain": terrain} if terrain["kind"] == "geotiff"
                           else None).scenario
    # lat/lon travel as degrees * 1e7 in a .plan: 1e-7 degrees is 1.1 cm of latitude
    assert _apart_m(_where(original, original.start), _where(back, back.start)) < 0.01
    goal_before, goal_after = _where(original, original.goal), _where(back, back.goal)
    assert _apart_m(GeoPoint(goal_before.lat, goal_before.lon, 0.0),
                    GeoPoint(goal_after.lat, goal_after.lon, 0.0)) < 0.01
    assert len(back.vias) == len(path) - 2
    # above the terrain: the import's grid of the same DEM (other bounds, other nodes) lies
    # within the resampling bound of the original's; without a DEM the frame is exact
    vertical_m = 0.01
    if frame == "terrain" and terrain["kind"] == "geotiff":
        vertical_m = 2 * original.terrain.grid().error_bound_m  # type: ignore[union-attr]
    elif frame == "terrain":
        pytest.skip("a terrain frame over a synthetic terrain cannot travel in a .plan")
    for point, via in zip(path[1:-1], back.vias, strict=True):
        before, after = scenario_to_geodetic(*point, original.geo), _where(back, via)
        assert _apart_m(GeoPoint(before.lat, before.lon, 0.0),
                        GeoPoint(after.lat, after.lon, 0.0)) < 0.01
        assert abs(after.alt_amsl_m - before.alt_amsl_m) < vertical_m
    assert len(back.missiles) == len(original.missiles)  # the fence's exclusion circles
    for a, b in zip(original.missiles, back.missiles, strict=True):
        centre = _where(original, a.at)
        after = _where(back, b.at)
        assert _apart_m(GeoPoint(centre.lat, centre.lon, 0.0),
                        GeoPoint(after.lat, after.lon, 0.0)) < 0.01
        assert b.shape == "cylinder"
        assert b.radius * back.geo.unit_m == pytest.approx(a.radius * original.geo.unit_m,
                                                           abs=1e-6)
