"""QGroundControl .plan -> a scenario: home and last item as start and goal, waypoints between as
vias on request, exclusion circles as cylinder kill zones, an inclusion circle as the bounds,
polygon fences refused."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from gcs_planner.errors import ScenarioError
from gcs_planner.geo import scenario_to_geodetic
from gcs_planner.imports import import_qgc_plan, load_qgc_plan, scenario_from_qgc_plan

DATA = Path(__file__).parent / "data"


def _plan(name: str = "fenced.plan") -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((DATA / name).read_text(encoding="utf-8"))
    return doc


def _enu_m(lat: float, lon: float, origin: Any) -> tuple[float, float]:
    e, n, _ = pymap3d.geodetic2enu(lat, lon, origin.alt_amsl_m, origin.lat, origin.lon,
                                   origin.alt_amsl_m)
    return float(e), float(n)


def test_home_is_the_start_and_the_last_positional_item_the_goal() -> None:
    result = load_qgc_plan(DATA / "fenced.plan")
    s = result.scenario
    assert (s.geo.origin.lat, s.geo.origin.lon, s.geo.origin.alt_amsl_m) == (-35.363261,
                                                                             149.16523, 584.0)
    assert s.start == [0.0, 0.0, 0.0] and s.mission.autopilot == "ardupilot"
    goal = scenario_to_geodetic(s.goal[0], s.goal[1], 0.0, s.geo)
    assert (goal.lat, goal.lon) == pytest.approx((-35.356, 149.18), abs=1e-8)
    assert s.vias == []  # not asked for
    assert "2 waypoints between start and goal not used (vias on request)" in result.notes
    assert "1 rally point not used" in result.notes


def test_waypoints_between_become_vias_at_their_altitude_by_frame() -> None:
    s = load_qgc_plan(DATA / "fenced.plan", vias=True).scenario
    vu = s.geo.vertical_unit_m
    # item 2: 60 m relative to home (584 m AMSL); item 3: 650 m AMSL; the take-off is no via
    assert [round(v[2] * vu, 6) for v in s.vias] == [60.0, 66.0]
    first = scenario_to_geodetic(*s.vias[0], s.geo)
    assert (first.lat, first.lon) == pytest.approx((-35.36, 149.17), abs=1e-8)


def test_exclusion_circles_become_cylinders_of_their_radius() -> None:
    s = load_qgc_plan(DATA / "fenced.plan").scenario
    assert [m.shape for m in s.missiles] == ["cylinder", "cylinder"]
    assert [m.radius * s.geo.unit_m for m in s.missiles] == pytest.approx([120.0, 90.0])
    centre = scenario_to_geodetic(s.missiles[0].at[0], s.missiles[0].at[1], 0.0, s.geo)
    assert (centre.lat, centre.lon) == pytest.approx((-35.3615, 149.1735), abs=1e-8)


def test_an_inclusion_circle_gives_the_largest_square_inside_it_as_bounds() -> None:
    result = load_qgc_plan(DATA / "fenced.plan")
    s = result.scenario
    e, n = _enu_m(-35.3596, 149.1726, s.geo.origin)
    half = 1100.0 / math.sqrt(2.0)
    u = s.geo.unit_m
    assert s.bounds.x == pytest.approx(((e - half) / u, (e + half) / u), abs=1e-3)
    assert s.bounds.y == pytest.approx(((n - half) / u, (n + half) / u), abs=1e-3)
    # its corners lie on the fence: every point of the bounds is inside it
    corner = scenario_to_geodetic(s.bounds.x[1], s.bounds.y[1], 0.0, s.geo)
    ce, cn = _enu_m(corner.lat, corner.lon, s.geo.origin)
    assert math.hypot(ce - e, cn - n) == pytest.approx(1100.0, abs=0.5)
    assert "bounds: the largest square inside the inclusion circle" in result.notes


def test_polygon_fences_are_refused_as_not_modelled_yet() -> None:
    with pytest.raises(ScenarioError, match="polygon fences are not modelled yet") as caught:
        load_qgc_plan(DATA / "polygon-fence.plan")
    assert caught.value.field == "geoFence.polygons.0"
    doc = _plan()
    doc["geoFence"]["polygons"] = [{"inclusion": True, "version": 1,
                                    "polygon": [[-35.36, 149.16], [-35.36, 149.18],
                                                [-35.35, 149.17]]}]
    with pytest.raises(ScenarioError, match="an inclusion polygon fence: polygon fences"):
        scenario_from_qgc_plan(doc)


@pytest.mark.parametrize(("change", "field", "message"), [
    (lambda d: d.update(fileType="Mission"), "fileType", "fileType 'Plan'"),
    (lambda d: d["geoFence"]["circles"].append(
        {"circle": {"center": [-35.36, 149.17], "radius": 2000}, "inclusion": True}),
     "geoFence.circles", "2 inclusion circles"),
    (lambda d: d["mission"].update(items=d["mission"]["items"][:1]), "mission.items",
     "the plan has no goal"),
    (lambda d: d["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"}),
     "mission.items.5", "a 'survey' item is not modelled yet: only SimpleItems are"),
    (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=300),
     "mission.plannedHomePosition", "the start at -35.3632610, 149.1652300 lies outside"),
])
def test_bad_plans_are_refused_naming_the_item(change: Any, field: str, message: str) -> None:
    doc = _plan()
    change(doc)
    with pytest.raises(ScenarioError) as caught:
        import_qgc_plan(doc)
    assert caught.value.field == field
    assert message in caught.value.message


def test_a_px4_plan_keeps_its_autopilot() -> None:
    doc = _plan()
    doc["mission"]["firmwareType"] = 12
    assert scenario_from_qgc_plan(doc).mission.autopilot == "px4"
