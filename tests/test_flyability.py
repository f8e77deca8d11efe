import json
import re
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from repo_paths import REPO_ROOT, SCENARIOS

from gcs_planner import plan
from gcs_planner.evaluation import Problem
from gcs_planner.flyability import assess, recheck, result_fields, upload_refusal
from gcs_planner.result import PlanResult, headline
from gcs_planner.scenario import Scenario, load_scenario
from gcs_planner.verification import verify_path

ORIGIN = {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}
GEO = {"origin": ORIGIN, "unit_m": 100.0, "vertical_unit_m": 100.0}
GOOD = {"path_length_ratio": 1.1, "kill": 0.0, "radar": 0.0, "altitude": 0.3,
        "turn_violations": 0, "slope_violations": 0, "terrain_violations": 0,
        "map_violations": 0}
# climbing at slope 1 to 0.5 over flat ground at 0, along y = 5
PATH = np.array([[0.0, 5.0, 0.0], [0.5, 5.0, 0.5], [9.5, 5.0, 0.5], [10.0, 5.0, 0.0]])


def scenario(**changes: Any) -> Scenario:
    doc: dict[str, Any] = {"bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
                           "terrain": {"kind": "flat", "height": 0.0},
                           "start": [0.0, 5.0], "goal": [10.0, 5.0], "geo": GEO}
    doc.update(changes)
    return Scenario.from_dict(doc)


def verdict(s: Scenario, path: np.ndarray = PATH, metrics: dict[str, Any] | None = None,
            success: bool = True, obstructions: tuple[str, ...] = ()) -> Any:
    v = verify_path(Problem.from_scenario(s), path)
    return assess(s, success=success, metrics=metrics or GOOD, verification=v,
                  obstructions=obstructions)


def test_a_successful_collision_free_path_is_flyable_with_no_reasons() -> None:
    v = verdict(scenario())
    assert v.flyable and v.reasons == () and v.headline == "flyable"


def test_a_path_inside_a_kill_zone_names_the_zone_its_shape_the_clearance_and_where() -> None:
    s = scenario(missiles=[{"at": [2.0, 6.0]}, {"at": [5.0, 5.2], "radius": 0.3,
                                                "shape": "cylinder"}])
    v = verdict(s)
    assert not v.flyable
    assert v.headline.startswith(
        "the path enters kill zone 1 (cylinder, missiles.1) by 10.00 m where the zones "
        "clearance is 5.00 m (limits.clearance.zones 0.05) on segment 1 (waypoints 1-2) at "
        "x 5.000, y 5.000, z 0.500 (")
    lat, lon = (float(v) for v in v.headline.rsplit("(", 1)[1].rstrip(")").split(", "))
    # 500 m north and east of the origin
    assert lat == pytest.approx(46.5 + 0.0045, abs=1e-4)
    assert lon == pytest.approx(7.9 + 0.0065, abs=1e-4)


def test_a_path_too_near_a_kill_zone_says_by_how_much_in_metres() -> None:
    # 1.4 m from the surface of a cylinder of radius 0.25 where 5 m are required
    s = scenario(missiles=[{"at": [5.0, 5.264, 0.0], "shape": "cylinder"}])
    v = verdict(s)
    assert v.headline.startswith("the path passes 1.40 m from kill zone 0 (cylinder, "
                                 "missiles.0) where the zones clearance is 5.00 m")


def test_more_zones_too_near_are_listed_after_the_nearest() -> None:
    s = scenario(missiles=[{"at": [3.0, 5.3], "shape": "cylinder"},
                           {"at": [7.0, 5.26], "shape": "cylinder"}])
    v = verdict(s)
    assert "kill zone 1 (cylinder" in v.reasons[0]
    assert v.reasons[1] == "the path also comes nearer than the zones clearance to kill zones 0"


def test_a_path_low_over_the_terrain_says_how_high_it_is_and_what_is_required() -> None:
    # the example: 0.13 m above the ground where 10 m are required
    low = np.array([[0.0, 5.0, 0.0], [0.0013, 5.0, 0.0013], [9.9987, 5.0, 0.0013],
                    [10.0, 5.0, 0.0]])
    v = verdict(scenario(), low)
    assert v.headline.startswith("the path is 0.13 m above the terrain where 10.00 m are "
                                 "required (limits.clearance.terrain 0.1) on segment 1")


def test_without_geo_the_figures_are_in_scenario_units() -> None:
    s = Scenario.from_dict({**scenario().model_dump(mode="json", exclude={"geo"}),
                            "missiles": [{"at": [5.0, 5.264, 0.0], "shape": "cylinder"}]})
    assert s.geo_defaulted
    v = verdict(s)
    assert v.headline == ("the path passes 0.014 units from kill zone 0 (cylinder, missiles.0) "
                          "where the zones clearance is 0.05 units (limits.clearance.zones "
                          "0.05) on segment 1 (waypoints 1-2) at x 5.000, y 5.000, z 0.500")


def test_failed_preferences_and_constraints_say_which_and_by_how_much() -> None:
    metrics = {**GOOD, "path_length_ratio": 1.62, "kill": 1.889, "radar": 34.2,
               "altitude": 0.61, "turn_violations": 2, "slope_violations": 1}
    v = verdict(scenario(), metrics=metrics, success=False)
    assert v.reasons == (
        "2 turns sharper than 60 deg (limits.max_turn_deg)",
        "1 segment steeper than the slope limits [-1.0, 1.0] (limits.slope)",
        "path length ratio 1.62 is not below 1.5 (preferences.path_length_ratio) by 0.12",
        "kill probability 1.889 exceeds 0 (preferences.kill) by 1.89",
        "radar detection 34.2 is not below 30 (preferences.radar) by 4.2",
        "flight altitude 0.61 is not below 0.5 (preferences.altitude) by 0.11",
    )


def test_the_free_space_analysis_leads_the_reasons() -> None:
    s = scenario(missiles=[{"at": [5.0, 5.2], "shape": "cylinder"}])
    v = verdict(s, obstructions=("the goal is enclosed by kill zones 3, 5, 9",))
    assert v.headline == "the goal is enclosed by kill zones 3, 5, 9"
    assert "kill zone 0" in v.reasons[1]


def test_no_success_without_a_named_cause_still_gives_a_reason() -> None:
    assert verdict(scenario(), success=False).reasons == ("the planner reports no success",)


def test_the_result_fields_carry_the_verification_in_metres_and_the_verdict() -> None:
    s = scenario(missiles=[{"at": [5.0, 5.2], "shape": "cylinder"}])
    fields = result_fields(s, Problem.from_scenario(s), PATH, success=True, metrics=GOOD)
    assert fields["flyable"] is False
    assert fields["unflyable_reasons"][0].startswith("the path enters kill zone 0")
    assert fields["verification"]["metres"]["kill_zone_clearance"] == pytest.approx(-5.0)
    json.dumps(fields, allow_nan=False)


def test_every_plan_says_whether_it_is_flyable_and_why_not() -> None:
    s = load_scenario(SCENARIOS / "paper-7.json").with_planner(algorithm="separate-jade",
                                                              generations=3)
    result = plan(s)
    doc = result.to_dict()
    assert doc["flyable"] is (result.success and doc["verification"]["collision_free"])
    assert isinstance(doc["unflyable_reasons"], list)
    assert (doc["unflyable_reasons"] == []) is doc["flyable"]
    back = PlanResult.from_dict(json.loads(json.dumps(doc)))
    assert (back.flyable, back.unflyable_reasons) == (doc["flyable"], doc["unflyable_reasons"])


def hand_result(s: Scenario, path: np.ndarray = PATH, **fields: Any) -> PlanResult:
    problem = Problem.from_scenario(s)
    safety = result_fields(s, problem, path, success=True, metrics=GOOD)
    safety.update(fields)
    return PlanResult(scenario=s, algorithm="hand", seed=1, parameters={}, success=True,
                      feasible=True, path=path.tolist(), fixed_points=[], metrics=GOOD,
                      convergence={}, history=[], elapsed_s=0.0, **safety)


def test_a_flyable_result_with_its_geo_may_be_uploaded() -> None:
    result = hand_result(scenario())
    assert result.flyable
    assert upload_refusal(result) == []


def test_a_result_edited_to_say_flyable_is_refused_by_the_recheck() -> None:
    s = scenario(missiles=[{"at": [5.0, 5.2], "shape": "cylinder"}])
    result = hand_result(s, flyable=True, unflyable_reasons=[])
    reasons = upload_refusal(result)
    assert reasons and reasons[0].startswith("the path enters kill zone 0 (cylinder")
    assert not recheck(result)[0].flyable


def test_a_result_marked_not_flyable_is_refused_with_its_own_reasons_first() -> None:
    result = hand_result(scenario(), flyable=False,
                         unflyable_reasons=["the goal is enclosed by kill zones 1, 2"])
    assert upload_refusal(result) == ["the goal is enclosed by kill zones 1, 2"]


def test_a_scenario_without_a_geo_origin_is_refused() -> None:
    s = Scenario.from_dict(scenario().model_dump(mode="json", exclude={"geo"}))
    reasons = upload_refusal(hand_result(s))
    assert reasons == ["the scenario gives no geo origin: the mission sits at the default one "
                       "(-35.363261, 149.16523), not a place the operator chose"]


def test_the_recheck_knows_the_fixed_points_of_the_path() -> None:
    # a via on the ground at x = 5: the path lands on it (exempt and an anchor of the ramp)
    s = scenario(vias=[[5.0, 5.0]])
    path = np.array([[0.0, 5.0, 0.0], [0.5, 5.0, 0.5], [4.5, 5.0, 0.5], [5.0, 5.0, 0.0],
                     [5.5, 5.0, 0.5], [9.5, 5.0, 0.5], [10.0, 5.0, 0.0]])
    result = PlanResult(scenario=s, algorithm="hand", seed=1, parameters={}, success=True,
                        feasible=True, path=path.tolist(), fixed_points=[[5.0, 5.0, 0.0]],
                        metrics=GOOD, convergence={}, history=[], elapsed_s=0.0)
    fresh, verification = recheck(result)
    assert verification.collision_free
    assert fresh.flyable, fresh.reasons


def test_the_example_scenario_plans_a_path_that_keeps_10_m_and_5_m() -> None:
    import itertools

    s = load_scenario(SCENARIOS / "example.json")
    assert (s.limits.clearance.terrain, s.limits.clearance.zones) == (0.1, 0.05)  # defaults
    # a budget that does not end the run: the seeded plan, the same on every machine
    result = plan(s.with_planner(time_budget_s=60.0))
    assert result.flyable, result.unflyable_reasons
    metres = result.verification["metres"]  # type: ignore[index]
    assert metres["kill_zone_clearance"] >= 5.0
    assert metres["terrain_clearance"] >= 10.0
    assert metres["terrain_margin"] >= -1e-7
    # a brute-force sampler of the path agrees: 10 m above the terrain beyond the ramps,
    # 5 m from every kill zone's surface
    problem = Problem.from_scenario(s)
    path = np.array(result.path)
    t = np.linspace(0, 1, 20001)[:, None]
    fine = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(path)])
    margin = fine[:, 2] - problem.ground(fine) - problem.required_clearance(fine)
    assert margin.min() >= -1e-9
    m = problem.n_missiles
    gap = fine[:, None, :] - problem.threat_centre[None, :m]
    w = problem.threat_vertical_weight[:m]
    dist = np.sqrt(gap[..., 0] ** 2 + gap[..., 1] ** 2 + w * gap[..., 2] ** 2)
    assert (dist - problem.threat_radius[:m]).min() * 100.0 >= 5.0


@pytest.mark.parametrize(("flyable", "reasons"), [
    (False, ["the path enters kill zone 0 (cylinder, missiles.0) by 1.00 m", "and more"]),
    (False, []),
    (None, None),
])
def test_the_verdict_reads_alike_in_the_summary_the_plot_the_service_and_plan_sh(
        flyable: bool | None, reasons: list[str] | None) -> None:
    from api.models import JobSummary
    from api.records import JobRecord
    from gcs_planner.cli.plan import safety_lines
    from gcs_planner.plot import verdict_title

    result = hand_result(scenario(), flyable=flyable, unflyable_reasons=reasons)
    words = headline(flyable, reasons)
    # gcs-planner plan's summary
    (line,) = [line for line in safety_lines(result) if line.startswith("flyable")]
    assert line == ("flyable    not assessed" if flyable is None else f"flyable    NO: {words}")
    # the service's job summaries, from the result and from the store's summary columns
    record = JobRecord(id="j", status="succeeded", created_at=0.0, result=result.to_dict())
    stored = replace(record, result=None, has_result=True, flyable=flyable,
                     unflyable_reason=(reasons or [None])[0])
    expected = None if flyable is None else words
    assert JobSummary.of(record).unflyable_reason == expected
    assert JobSummary.of(stored).unflyable_reason == expected
    # scripts/curl/plan.sh's expression, on the result document the service answers with
    match = re.search(r"^headline='(.*)'$", (REPO_ROOT / "scripts" / "curl" / "plan.sh")
                      .read_text(), re.MULTILINE)
    assert match is not None
    assert eval(f"lambda r: {match.group(1)}")(result.to_dict()) == words
    # the plot's title (a result without the assessment is re-checked there)
    if flyable is not None:
        title, _ = verdict_title(result)
        assert title.replace("\n", " ").startswith(f"{result.scenario.name}: NOT flyable: {words}")
