"""GeoJSON (RFC 7946) points -> a SPEC §1 scenario: origin at the start, bounds = the extent
plus a margin, unit_m so the map spans about 10 units, positions by the mission's geodesy."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from gcs_planner.errors import ScenarioError
from gcs_planner.geo import scenario_to_geodetic
from gcs_planner.imports import import_geojson, load_geojson, scenario_from_geojson
from gcs_planner.imports.geodetic import nice_unit_m
from gcs_planner.scenario import resolve_point
from gcs_planner.terrain import terrain_from_spec

DATA = Path(__file__).parent / "data"


def _hand() -> dict[str, Any]:
    result: dict[str, Any] = json.loads((DATA / "canberra.geojson").read_text(encoding="utf-8"))
    return result


def _distance_m(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """(lat, lon, alt) points: metres apart (horizontal on the ellipsoid, and vertical)."""
    e, n, _ = pymap3d.geodetic2enu(b[0], b[1], 0.0, a[0], a[1], 0.0)
    return math.sqrt(float(e) ** 2 + float(n) ** 2 + (b[2] - a[2]) ** 2)


def test_a_hand_written_collection_becomes_a_scenario_with_its_settings() -> None:
    result = load_geojson(DATA / "canberra.geojson")
    s = result.scenario
    assert s.name == "canberra-hand" and not s.geo_defaulted
    assert (s.geo.origin.lat, s.geo.origin.lon, s.geo.origin.alt_amsl_m) == (-35.363, 149.165,
                                                                             584.0)
    assert s.geo.rotation_deg == 0.0 and s.geo.vertical_unit_m == s.geo.unit_m
    assert s.start == [0.0, 0.0, 0.0]  # the origin, at its own altitude
    assert len(s.goal) == 2  # no alt_m: on the terrain
    assert len(s.missiles) == 2 and len(s.radars) == 1 and len(s.vias) == 1
    assert [m.shape for m in s.missiles] == ["cylinder", "ball"]
    assert s.radars[0].intensity == 0.3 and s.radars[0].shape == "cylinder"
    assert s.missiles[0].radius * s.geo.unit_m == pytest.approx(150.0)
    assert s.vias[0][2] * s.geo.vertical_unit_m == pytest.approx(680.0 - 584.0)
    assert s.limits.max_turn_deg == 70
    assert s.limits.clearance.terrain * s.geo.vertical_unit_m == pytest.approx(20.0)
    assert s.limits.clearance.zones * s.geo.unit_m == pytest.approx(10.0)
    assert (s.planner.seed, s.planner.waypoints) == (3, 12)
    assert (s.mission.takeoff_alt_m, s.mission.speed_m_s) == (25.0, 12.0)
    assert any("unit_m 270 m (chosen" in note for note in result.notes)
    assert any("third coordinate" in note for note in result.notes)


def test_unit_m_makes_the_map_about_10_units_across() -> None:
    s = load_geojson(DATA / "canberra.geojson").scenario
    span = max(s.bounds.x[1] - s.bounds.x[0], s.bounds.y[1] - s.bounds.y[0])
    assert 9.0 < span <= 10.0
    assert nice_unit_m(4660.0) == 470.0 and nice_unit_m(1000.0) == 100.0
    assert nice_unit_m(123456.0) == 13000.0 and nice_unit_m(55.0) == 5.5


def test_every_point_is_placed_where_its_coordinates_say_within_a_millimetre() -> None:
    doc = _hand()
    s = scenario_from_geojson(doc)
    terrain = terrain_from_spec(s.terrain)
    pairs = [(doc["features"][0], s.start), (doc["features"][2], s.vias[0]),
             (doc["features"][3], s.missiles[0].at), (doc["features"][5], s.radars[0].at)]
    for feature, point in pairs:
        lon, lat = feature["geometry"]["coordinates"][:2]
        x, y, z = resolve_point(point, terrain)
        placed = scenario_to_geodetic(x, y, z, s.geo)
        alt = feature["properties"].get("alt_m", s.geo.origin.alt_amsl_m)
        assert _distance_m((lat, lon, alt), (placed.lat, placed.lon, placed.alt_amsl_m)) < 1e-3


def test_bounds_hold_every_point_and_every_zone_circle_with_a_margin() -> None:
    s = scenario_from_geojson(_hand())
    for zone in [*s.missiles, *s.radars]:
        x, y = zone.at[:2]
        assert s.bounds.x[0] < x - zone.radius and x + zone.radius < s.bounds.x[1]
        assert s.bounds.y[0] < y - zone.radius and y + zone.radius < s.bounds.y[1]


def test_given_origin_unit_and_altitudes_are_used() -> None:
    doc = _hand()
    doc["properties"].update(origin={"lat": -35.36, "lon": 149.17, "alt_amsl_m": 500.0},
                             unit_m=100.0, vertical_unit_m=50.0, margin_m=0.0,
                             altitude_amsl_m=[450.0, 700.0])
    result = import_geojson(doc)
    s = result.scenario
    assert (s.geo.origin.lat, s.geo.unit_m, s.geo.vertical_unit_m) == (-35.36, 100.0, 50.0)
    assert s.bounds.z == pytest.approx((-1.0, 4.0))
    assert s.start[2] == pytest.approx((584.0 - 500.0) / 50.0)
    assert any("0 m margin" in note for note in result.notes)


@pytest.mark.parametrize(("change", "field", "message"), [
    (lambda d: d.update(type="Feature"), "type", "FeatureCollection"),
    (lambda d: d["features"][0]["properties"].update(role="launch"),
     "features.0.properties.role", "must be one of start, goal, via, missile, radar"),
    (lambda d: d["features"][3]["properties"].pop("radius_m"), "features.3.radius_m",
     "needs its radius in metres"),
    (lambda d: d["features"][3]["properties"].update(radius_m=-5), "features.3.properties."
     "radius_m", "greater than 0"),
    (lambda d: d["features"][3]["properties"].update(shape="cone"),
     "features.3.properties.shape", "'ball' or 'cylinder'"),
    (lambda d: d["features"][1]["geometry"].update(coordinates=[149.1, -95.0]),
     "features.1.geometry.coordinates", "latitude must be a number in [-90, 90]"),
    (lambda d: d["features"][1]["geometry"].update(type="Polygon"), "features.1.geometry",
     "not modelled yet"),
    (lambda d: d["features"].pop(1), "features", "needs exactly one goal, found 0"),
    (lambda d: d["features"].append(copy.deepcopy(d["features"][0])), "features.0, features.6",
     "needs exactly one start, found 2"),
    (lambda d: d["features"][0]["properties"].pop("alt_m"), "features.0",
     "needs its ground's AMSL altitude"),
    (lambda d: d["properties"].update(colour="red"), "properties.colour", "unknown key"),
    (lambda d: d["properties"].update(limits={"clearance": {"terrain": 0.1}}),
     "properties.limits.clearance", "clearance_m"),
    (lambda d: d["properties"].update(clearance_m={"terrain": -1}),
     "properties.clearance_m.terrain", ">= 0"),
    (lambda d: d["properties"].update(planner={"waypoints": 2}), "properties.planner.waypoints",
     "greater than or equal to 3"),
    (lambda d: d["features"][2]["properties"].update(radius_m=5), "features.2.properties."
     "radius_m", "a via has no radius_m"),
])
def test_bad_input_is_refused_naming_the_item(change: Any, field: str, message: str) -> None:
    doc = _hand()
    change(doc)
    with pytest.raises(ScenarioError) as caught:
        scenario_from_geojson(doc)
    assert caught.value.field == field
    assert message in caught.value.message


def test_a_geotiff_terrain_is_relative_to_the_geojson_file_and_gives_the_start_its_height(
        tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[2]
    (tmp_path / "dem-valley.tif").write_bytes((root / "scenarios" / "dem-valley.tif")
                                              .read_bytes())
    doc = {"type": "FeatureCollection",
           "properties": {"terrain": {"kind": "geotiff", "path": "dem-valley.tif"}},
           "features": [
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [148.9420, -35.4660]},
                "properties": {"role": "start"}},
               {"type": "Feature", "geometry": {"type": "Point",
                                                "coordinates": [148.9700, -35.4450]},
                "properties": {"role": "goal"}}]}
    (tmp_path / "hills.geojson").write_text(json.dumps(doc), encoding="utf-8")
    s = load_geojson(tmp_path / "hills.geojson").scenario
    terrain = terrain_from_spec(s.terrain)
    grid = s.terrain.grid()  # type: ignore[union-attr]
    # the origin is the DEM's height at the start (read from the raster), so the grid's height
    # there is 0 within the resampling bound
    assert abs(terrain.height_at(0.0, 0.0) * s.geo.vertical_unit_m) <= grid.error_bound_m
    assert 560.0 < s.geo.origin.alt_amsl_m < 1140.0
    assert s.bounds.z[0] <= float(grid.heights.min())
    assert s.bounds.z[1] >= float(grid.heights.max()) + 1.5
