import json
from pathlib import Path
from typing import Any

import pytest
from repo_paths import SCENARIOS

from gcs_planner.errors import ScenarioError
from gcs_planner.paper_scenarios import PAPER_WAYPOINTS, paper_scenario
from gcs_planner.scenario import (
    DEFAULT_SHEKEL_PEAKS,
    Scenario,
    check_vias,
    load_scenario,
    resolve_point,
)
from gcs_planner.terrain import terrain_from_spec

MINIMAL: dict[str, Any] = {"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.5, 0.5],
                           "goal": [9.6, 9.6]}


def with_(**changes: Any) -> dict[str, Any]:
    return {**MINIMAL, **changes}


def test_a_minimal_scenario_gets_every_default_of_the_spec() -> None:
    s = Scenario.from_dict(MINIMAL)
    assert s.version == 1 and s.bounds.z == (0.0, 1.5)
    assert s.terrain.kind == "shekel" and len(s.terrain.peaks) == 30
    assert s.terrain.peaks[0] == DEFAULT_SHEKEL_PEAKS[0] == (9.681, 0.667, 0.806)
    assert (s.missiles, s.radars, s.vias) == ([], [], [])
    assert (s.limits.max_turn_deg, s.limits.slope) == (60.0, (-1.0, 1.0))
    p = s.preferences
    assert (p.path_length_ratio, p.kill, p.radar, p.altitude) == (1.5, 0.0, 30.0, 0.5)
    pl = s.planner
    assert (pl.algorithm, pl.coordinates, pl.waypoints, pl.dividing_points, pl.population,
            pl.generations, pl.seed, pl.auto_fixed_points) == (
        "separate-jade-plus", "rotated", 20, 6, 10, 100, 1, True)
    assert (s.geo.origin.lat, s.geo.origin.lon, s.geo.origin.alt_amsl_m) == (
        -35.363261, 149.16523, 584.0)
    assert (s.geo.unit_m, s.geo.vertical_unit_m, s.geo.rotation_deg) == (100.0, 100.0, 0.0)
    m = s.mission
    assert (m.autopilot, m.altitude_frame, m.takeoff_alt_m, m.acceptance_radius_m, m.speed_m_s,
            m.end) == ("ardupilot", "relative", 20.0, 5.0, None, "rtl")


def test_threat_defaults_are_the_papers_diameters_and_intensity() -> None:
    s = Scenario.from_dict(with_(missiles=[{"at": [3, 4]}], radars=[{"at": [3, 4]}]))
    assert (s.missiles[0].radius, s.missiles[0].shape) == (0.25, "ball")
    assert (s.radars[0].radius, s.radars[0].intensity) == (0.75, 0.25)


def test_a_point_without_z_lies_on_the_terrain() -> None:
    s = Scenario.from_dict(with_(terrain={"kind": "flat", "height": 0.2}))
    terrain = terrain_from_spec(s.terrain)
    assert resolve_point(s.start, terrain) == (0.5, 0.5, 0.2)
    assert resolve_point([1.0, 2.0, 0.7], terrain) == (1.0, 2.0, 0.7)


@pytest.mark.parametrize(("doc", "field", "message"), [
    (with_(extra=1), "extra", "unknown key"),
    (with_(planner={"waypoints": 2}), "planner.waypoints", "greater than or equal to 3"),
    (with_(planner={"population": 3}), "planner.population", "greater than or equal to 4"),
    (with_(planner={"colour": "red"}), "planner.colour", "unknown key"),
    (with_(missiles=[{"at": [1, 1]}, {"at": [2, 2], "radius": -0.1}]), "missiles.1.radius",
     "greater than 0"),
    (with_(radars=[{"at": [1, 1], "shape": "cone"}]), "radars.0.shape", "'ball' or 'cylinder'"),
    (with_(start=[11, 0.5]), "start", "outside bounds"),
    (with_(goal=[9.6]), "goal", "at least 2"),
    (with_(bounds={"x": [10, 0], "y": [0, 10]}), "bounds.x", "low < high"),
    (with_(limits={"slope": [1, -1]}), "limits.slope", "alpha <= beta"),
    (with_(terrain={"kind": "lunar"}), "terrain", "does not match any of the expected tags"),
    (with_(terrain={"kind": "grid", "origin": [0, 0], "spacing": [5, 5],
                    "heights": [[0, 0], [0, 0]]}), "terrain.heights", "covers x [0.0, 5.0]"),
    (with_(vias=[[3, 3], [12, 3]]), "vias.1", "outside bounds"),
    (with_(version=2), "version", "Input should be 1"),
    (with_(goal=[0.5, 0.5]), "goal", "differ horizontally"),
])
def test_invalid_scenarios_are_rejected_naming_the_field(doc: dict[str, Any], field: str,
                                                          message: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        Scenario.from_dict(doc)
    assert caught.value.field == field
    assert message in caught.value.message


def test_nan_and_infinite_numbers_are_rejected() -> None:
    text = json.dumps(with_(missiles=[{"at": [1, 1], "radius": float("nan")}]))
    with pytest.raises(ScenarioError, match=r"missiles\.0\.radius: Input should be a finite"):
        Scenario.from_json(text)
    text = json.dumps(with_(goal=[9.6, float("inf")]))
    with pytest.raises(ScenarioError, match=r"goal\.1: Input should be a finite"):
        Scenario.from_json(text)


def test_malformed_json_and_missing_files_are_reported_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid JSON"):
        Scenario.from_json("{")
    with pytest.raises(ScenarioError, match=r"cannot read .*nope\.json"):
        load_scenario(tmp_path / "nope.json")


def test_overriding_planner_settings_validates_them_too() -> None:
    s = Scenario.from_dict(MINIMAL)
    assert s.with_planner(seed=5, population=None).planner.seed == 5
    with pytest.raises(ScenarioError, match=r"planner\.population"):
        s.with_planner(population=1)


@pytest.mark.parametrize("missiles", sorted(PAPER_WAYPOINTS))
def test_the_paper_scenario_files_are_what_the_generator_makes(missiles: int) -> None:
    doc = json.loads((SCENARIOS / f"paper-{missiles}.json").read_text())
    assert doc == paper_scenario(missiles)
    s = Scenario.from_dict(doc)
    assert len(s.missiles) == len(s.radars) == missiles
    assert s.planner.waypoints == PAPER_WAYPOINTS[missiles]
    assert all(1 <= m.at[0] <= 9 and 1 <= m.at[1] <= 9 for m in s.missiles)
    assert [m.at for m in s.missiles] == [r.at for r in s.radars]


@pytest.mark.parametrize("missiles", [30, 60, 120])
def test_the_flank_scenarios_are_the_paper_draws_with_cylinders(missiles: int) -> None:
    flank = Scenario.from_dict(json.loads((SCENARIOS / f"flank-{missiles}.json").read_text()))
    paper = load_scenario(SCENARIOS / f"paper-{missiles}.json")
    assert [m.at for m in flank.missiles] == [m.at for m in paper.missiles]
    assert {m.shape for m in flank.missiles} == {r.shape for r in flank.radars} == {"cylinder"}


def test_another_draw_seed_gives_another_draw_of_the_same_kind() -> None:
    committed = paper_scenario(120)
    assert paper_scenario(120, draw_seed=2016 + 120) == committed
    other = paper_scenario(120, draw_seed=7)
    sites = [m["at"] for m in other["missiles"]]
    assert sites != [m["at"] for m in committed["missiles"]]
    assert sites == [r["at"] for r in other["radars"]] and len(sites) == 120
    assert all(1 <= x <= 9 and 1 <= y <= 9 for x, y in sites)


def test_a_via_inside_a_kill_zone_is_rejected_when_the_route_is_built() -> None:
    s = Scenario.from_dict(with_(vias=[[3, 3]], missiles=[{"at": [3, 3]}]))
    with pytest.raises(ScenarioError) as caught:
        check_vias(s, terrain_from_spec(s.terrain))
    assert caught.value.field == "vias.0"
    assert caught.value.message == "[3.0, 3.0] lies inside the kill zone missiles.0 (ball)"


def test_a_via_within_the_zone_clearance_is_rejected_naming_the_clearance() -> None:
    # flat ground: the via lies 0.27 from the centre, 0.02 from the surface (clearance 0.05)
    s = Scenario.from_dict(with_(terrain={"kind": "flat", "height": 0.0}, vias=[[3.27, 3]],
                                 missiles=[{"at": [3, 3], "shape": "cylinder"}]))
    with pytest.raises(ScenarioError) as caught:
        check_vias(s, terrain_from_spec(s.terrain))
    assert caught.value.field == "vias.0"
    assert caught.value.message == (
        "[3.27, 3.0] lies 0.02 from the kill zone missiles.0 (cylinder), less than "
        "limits.clearance.zones 0.05")
    far = Scenario.from_dict(with_(terrain={"kind": "flat", "height": 0.0}, vias=[[3.31, 3]],
                                   missiles=[{"at": [3, 3], "shape": "cylinder"}]))
    check_vias(far, terrain_from_spec(far.terrain))


def test_a_ball_is_cleared_by_a_via_high_above_it() -> None:
    s = Scenario.from_dict(with_(terrain={"kind": "flat", "height": 0.0}, vias=[[3, 3, 0.31]],
                                 missiles=[{"at": [3, 3]}]))
    check_vias(s, terrain_from_spec(s.terrain))


def test_planning_refuses_a_via_inside_a_kill_zone_naming_it() -> None:
    from gcs_planner.planners import plan

    s = Scenario.from_dict(with_(vias=[[3, 3]], missiles=[{"at": [3, 3]}],
                                 planner={"algorithm": "separate-jade", "generations": 1}))
    with pytest.raises(ScenarioError) as caught:
        plan(s)
    assert caught.value.field == "vias.0"
