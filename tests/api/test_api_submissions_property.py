"""Property: every submission, however extreme, is either refused at once (422, a problem
document naming the fields) or a job that ends ``succeeded``, and the job list and every job
endpoint keep answering 200. Scenarios are generated with extreme but valid-looking values
and planned by the real planners (small budgets, so that the property can be checked in CI;
GCS_HYPOTHESIS_EXAMPLES sets how many examples, 20 by default)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from api_helpers import TestClient, wait_for_job
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from api.main import create_app
from api.records import FINAL_STATES
from api.settings import Settings
from gcs_planner.planners import ALGORITHMS

pytestmark = [pytest.mark.slow]

EXAMPLES = int(os.environ.get("GCS_HYPOTHESIS_EXAMPLES", "20"))

#: Numbers a careless or hostile client sends: ordinary ones, and the edges of float64.
EXTREME = st.one_of(
    st.floats(-20, 20, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, 1e308, 1.7e308,
                     1e9, -1e9, 1e16, 0.1, 9.99]),
    st.integers(-(2**70), 2**70).map(float),
)
SMALL = st.floats(0.0, 10.0, allow_nan=False)
INSIDE = st.lists(st.floats(0.2, 9.8, allow_nan=False), min_size=2, max_size=2)
ANY_POINT = st.lists(st.one_of(SMALL, EXTREME), min_size=2, max_size=3)
#: The fields an example may set to extreme values (a few at a time; the rest ordinary).
WILD = ("bounds.x", "bounds.y", "bounds.z", "start", "goal", "terrain", "zone.at",
        "zone.radius", "radar.intensity", "via", "seed", "time_budget_s", "max_turn_deg",
        "slope", "clearance", "unit_m", "vertical_unit_m", "rotation_deg", "origin",
        "takeoff_alt_m", "acceptance_radius_m", "speed_m_s")


def interval(values: st.SearchStrategy[float]) -> st.SearchStrategy[list[float]]:
    return st.lists(values, min_size=2, max_size=2)


@st.composite
def scenarios(draw: st.DrawFn) -> dict[str, Any]:
    wild = draw(st.sets(st.sampled_from(WILD), max_size=3))

    def pick(name: str, ordinary: st.SearchStrategy[Any],
             extreme: st.SearchStrategy[Any] = EXTREME) -> Any:
        return draw(extreme if name in wild else ordinary)

    doc: dict[str, Any] = {
        "name": draw(st.text(max_size=12)),
        "bounds": {"x": pick("bounds.x", st.just([0, 10]), interval(EXTREME)),
                   "y": pick("bounds.y", st.just([0, 10]), interval(EXTREME))},
        "start": pick("start", st.just([0.5, 0.5]), ANY_POINT),
        "goal": pick("goal", st.just([9.5, 9.5]), ANY_POINT),
    }
    if draw(st.booleans()):
        doc["bounds"]["z"] = pick("bounds.z", st.just([0, 1.5]), interval(EXTREME))
    height = pick("terrain", st.floats(-0.5, 1.2))
    doc["terrain"] = draw(st.sampled_from([
        {"kind": "flat"}, {"kind": "flat", "height": height}, {"kind": "shekel"},
        {"kind": "shekel", "scale": height, "peaks": [[5, 5, 0.5], [2, 8, 0.3]]},
        {"kind": "grid", "origin": [0, 0], "spacing": [5, 5],
         "heights": [[height, 0, 0], [0, height, 0], [0, 0, height]]},
    ]))
    zone = st.fixed_dictionaries({
        "at": st.just(None), "radius": st.just(None),
        "shape": st.sampled_from(["ball", "cylinder"])})
    doc["missiles"] = [
        {**z, "at": pick("zone.at", INSIDE, ANY_POINT),
         "radius": pick("zone.radius", st.floats(0.05, 1.5))}
        for z in draw(st.lists(zone, max_size=3))]
    doc["radars"] = [{"at": pick("zone.at", INSIDE, ANY_POINT),
                      "intensity": pick("radar.intensity", st.floats(0.01, 2))}
                     for _ in range(draw(st.integers(0, 2)))]
    doc["vias"] = [pick("via", INSIDE, ANY_POINT) for _ in range(draw(st.integers(0, 1)))]
    doc["planner"] = {
        "algorithm": draw(st.sampled_from([*sorted(ALGORITHMS), "bogus"])),
        "waypoints": draw(st.integers(3, 9)), "population": draw(st.integers(4, 9)),
        "generations": draw(st.integers(1, 5)), "dividing_points": draw(st.integers(1, 6)),
        "seed": pick("seed", st.integers(0, 2**64 - 1),
                     st.sampled_from([2**64, int("9" * 60)])),
        "coordinates": draw(st.sampled_from(["rotated", "cartesian"])),
        "time_budget_s": pick("time_budget_s", st.sampled_from([0.01, 0.05, 0.2]),
                              st.sampled_from([5.0, 1e300])),
        "auto_fixed_points": draw(st.booleans()),
    }
    doc["limits"] = {
        "max_turn_deg": pick("max_turn_deg", st.floats(10, 180)),
        "slope": pick("slope", st.just([-1.0, 1.0]), interval(EXTREME)),
        "clearance": {"terrain": pick("clearance", st.floats(0, 0.3)),
                      "zones": pick("clearance", st.floats(0, 0.3))},
    }
    doc["geo"] = {
        "unit_m": pick("unit_m", st.floats(1, 1000)),
        "vertical_unit_m": pick("vertical_unit_m", st.floats(1, 1000)),
        "rotation_deg": pick("rotation_deg", st.floats(-360, 360)),
        "origin": {"lat": pick("origin", st.floats(-89, 89)),
                   "lon": pick("origin", st.floats(-180, 180)),
                   "alt_amsl_m": pick("origin", st.floats(-400, 8000))},
    }
    doc["mission"] = {
        "autopilot": draw(st.sampled_from(["ardupilot", "px4"])),
        "altitude_frame": draw(st.sampled_from(["amsl", "relative", "terrain"])),
        "takeoff_alt_m": pick("takeoff_alt_m", st.floats(1, 500)),
        "acceptance_radius_m": pick("acceptance_radius_m", st.floats(0, 50)),
        "speed_m_s": pick("speed_m_s", st.floats(0.5, 40)),
        "end": draw(st.sampled_from(["rtl", "land", "none"])),
    }
    return doc


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    service = Settings(
        store=new_store_url("property"), workers=2, max_queue=8, worker_nice=0,
        max_waypoints=9, max_population=9, max_generations=5, max_dividing_points=6,
        max_time_budget_s=5.0, max_threats=3, max_vias=1,
    )
    with TestClient(create_app(service), raise_server_exceptions=False) as test_client:
        yield test_client


def check_endpoints(client: Any, job: dict[str, Any]) -> None:
    assert client.get("/plans").status_code == 200
    for suffix in ("", "/uploads", "/events"):
        response = client.get(f"/plan/{job['id']}{suffix}")
        assert response.status_code == 200, (suffix, response.text[:500])
    mission = client.get(f"/plan/{job['id']}/mission?format=qgc")
    # a path that leaves the map has no terrain under it to convert: a documented 409 then
    outside = (job["result"]["verification"] or {}).get("inside_bounds") is False
    assert mission.status_code == 200 or (outside and mission.status_code == 409), (
        mission.text[:500])


@settings(max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(doc=scenarios())
def test_every_submission_is_refused_at_once_or_planned_to_success(client: Any,
                                                                   doc: dict[str, Any]) -> None:
    response = client.post("/plan", content=json.dumps(doc),
                           headers={"content-type": "application/json"})
    assert response.status_code in (202, 422), response.text[:1000]
    event(f"HTTP {response.status_code}")
    if response.status_code == 422:
        problem = response.json()
        assert response.headers["content-type"] == "application/problem+json"
        assert problem["errors"] and all(e["loc"] and e["msg"] for e in problem["errors"])
        assert client.get("/plans").status_code == 200
        return
    job = wait_for_job(client, response.json()["id"], *FINAL_STATES, timeout=120)
    assert job["status"] == "succeeded", (job["error"], json.dumps(doc)[:2000])
    check_endpoints(client, job)
