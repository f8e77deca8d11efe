from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_planner.evaluation import Problem
from gcs_planner.flyability import result_fields
from gcs_planner.plot import plot_path, profile, verdict_title
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario

GOOD = {"path_length_ratio": 1.1, "kill": 0.0, "radar": 0.0, "altitude": 0.3,
        "turn_violations": 0, "slope_violations": 0, "terrain_violations": 0,
        "map_violations": 0}
# climbing at slope 1 to 0.5 over flat ground at 0 and down again, along y = 5
PATH = np.array([[1.0, 5.0, 0.0], [1.5, 5.0, 0.5], [8.5, 5.0, 0.5], [9.0, 5.0, 0.0]])


def result(missiles: list[dict[str, Any]] | None = None, *, assessed: bool = True,
           geo: bool = True) -> PlanResult:
    doc: dict[str, Any] = {"name": "plot", "bounds": {"x": [0, 10], "y": [0, 10],
                                                      "z": [0, 1.5]},
                           "terrain": {"kind": "flat", "height": 0.0},
                           "start": [1.0, 5.0], "goal": [9.0, 5.0], "missiles": missiles or [],
                           "radars": [{"at": [2.0, 8.0], "shape": "cylinder"}]}
    if geo:
        doc["geo"] = {"origin": {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}}
    s = Scenario.from_dict(doc)
    safety = result_fields(s, Problem.from_scenario(s), PATH, success=True, metrics=GOOD) \
        if assessed else {}
    return PlanResult(scenario=s, algorithm="hand", seed=1, parameters={}, success=True,
                      feasible=True, path=PATH.tolist(), fixed_points=[], metrics=GOOD,
                      convergence={}, history=[{"generation": 1, **GOOD, "violations": 0}],
                      elapsed_s=0.0, **safety)


def test_the_profile_follows_the_track_with_the_terrain_and_the_required_clearance() -> None:
    p = profile(result(), samples=801)
    assert p.waypoints.tolist() == pytest.approx([0.0, 0.5, 7.5, 8.0], abs=1e-12)
    assert p.along[0] == 0.0 and p.along[-1] == pytest.approx(8.0, abs=1e-12)
    assert np.all(p.terrain == 0.0)
    # the requirement ramps at s = 0.5 from the start and the goal up to 0.1
    k = int(np.argmin(np.abs(p.along - 0.1)))
    assert p.required[k] == pytest.approx(0.05, abs=1e-12)
    assert p.required[len(p.along) // 2] == pytest.approx(0.1, abs=1e-12)
    assert p.z[len(p.along) // 2] == pytest.approx(0.5, abs=1e-12)
    assert p.crossings == ()


def test_crossed_zones_are_marked_over_under_or_through_with_their_band() -> None:
    missiles = [{"at": [3.0, 5.0, 1.2], "radius": 0.3},  # a ball above the path: under it
                {"at": [5.0, 5.0, 0.0], "radius": 0.3},  # a ball on the ground: over it
                {"at": [7.0, 5.2], "radius": 0.3, "shape": "cylinder"}]  # through
    p = profile(result(missiles), samples=8001)
    by_zone = {c.missile: c for c in p.crossings}
    assert {k: c.relation for k, c in by_zone.items()} == {0: "under", 1: "over", 2: "through"}
    # the band is the zone widened by the zones clearance (0.05): the ball's reach is 0.35
    under = by_zone[0]
    assert (under.start, under.end) == pytest.approx((1.65, 2.35), abs=2e-3)
    assert under.bottom.min() == pytest.approx(1.2 - 0.35, abs=1e-6)
    over = by_zone[1]
    assert over.top.max() == pytest.approx(0.35, abs=1e-6)
    assert np.all(over.bottom == 0.0)  # below the ground is no airspace
    through = by_zone[2]
    assert through.shape == "cylinder" and np.all(through.top == 1.5)
    # the cylinder's reach is 0.35 around a centre 0.2 off the track: 2 sqrt(0.35^2 - 0.2^2)
    assert through.end - through.start == pytest.approx(2 * np.sqrt(0.35**2 - 0.2**2), abs=2e-3)


def test_the_title_says_flyable_or_why_not() -> None:
    assert verdict_title(result()) == ("plot: flyable", True)
    title, flyable = verdict_title(result([{"at": [7.0, 5.2], "radius": 0.3,
                                            "shape": "cylinder"}]))
    assert not flyable
    assert title.replace("\n", " ").startswith(
        "plot: NOT flyable: the path enters kill zone 0 (cylinder, missiles.0) by 10.00 m")


def test_a_result_without_the_assessment_is_rechecked_for_the_title() -> None:
    assert verdict_title(result(assessed=False)) == ("plot: flyable", True)
    title, flyable = verdict_title(result([{"at": [7.0, 5.2], "radius": 0.3,
                                            "shape": "cylinder"}], assessed=False))
    assert not flyable and "kill zone 0 (cylinder" in title.replace("\n", " ")


def test_the_figure_has_the_plan_view_and_the_altitude_profile(tmp_path: Path) -> None:
    import matplotlib.image

    out = tmp_path / "path.png"
    plot_path(result([{"at": [5.0, 5.0, 0.0], "radius": 0.3}]), out)
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 1.2 * image.shape[1]  # two panels, one over the other
