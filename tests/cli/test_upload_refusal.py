"""Nothing reaches a vehicle unless it is flyable or the operator forced it (SPEC §3, §6): the
CLI's ``upload`` against the loopback mock autopilot, and ``mission`` exports that say so."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_planner.cli import main
from gcs_planner.evaluation import Problem
from gcs_planner.flyability import EXIT_NOT_FLYABLE, EXPORT_KEY, result_fields
from gcs_planner.mavlink import MockAutopilot
from gcs_planner.mission import import_mission
from gcs_planner.result import PlanResult
from gcs_planner.scenario import Scenario

GEO = {"origin": {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}}
GOOD = {"path_length_ratio": 1.1, "kill": 0.0, "radar": 0.0, "altitude": 0.3,
        "turn_violations": 0, "slope_violations": 0, "terrain_violations": 0,
        "map_violations": 0}
# climbing at slope 1 to 0.5 over flat ground and down again: keeps 10 m above the ground
PATH = [[1.0, 5.0, 0.0], [1.5, 5.0, 0.5], [8.5, 5.0, 0.5], [9.0, 5.0, 0.0]]


def result(tmp_path: Path, *, missiles: list[dict[str, Any]] | None = None,
           geo: dict[str, Any] | None = GEO) -> str:
    doc: dict[str, Any] = {"name": "refusal", "bounds": {"x": [0, 10], "y": [0, 10]},
                           "terrain": {"kind": "flat", "height": 0.0},
                           "start": [1.0, 5.0], "goal": [9.0, 5.0],
                           "missiles": missiles or []}
    if geo is not None:
        doc["geo"] = geo
    s = Scenario.from_dict(doc)
    safety = result_fields(s, Problem.from_scenario(s), np.array(PATH), success=True,
                           metrics=GOOD)
    r = PlanResult(scenario=s, algorithm="hand", seed=1, parameters={}, success=True,
                   feasible=True, path=PATH, fixed_points=[], metrics=GOOD, convergence={},
                   history=[], elapsed_s=0.0, **safety)
    path = tmp_path / "result.json"
    path.write_text(r.to_json(), encoding="utf-8")
    return str(path)


#: the path crosses this cylinder: 0.3 from its centre, radius 0.5
THROUGH = [{"at": [5.0, 5.3], "radius": 0.5, "shape": "cylinder"}]


@pytest.mark.network
def test_a_result_that_is_not_flyable_is_not_uploaded_and_the_reason_names_zone_and_clearance(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        code = main(["upload", result(tmp_path, missiles=THROUGH), "--endpoint",
                     mock.endpoint, "--timeout-s", "1"])
        held = mock.mission()
    assert code == EXIT_NOT_FLYABLE
    assert held == []  # nothing was sent
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("gcs-planner upload: refused, not flyable: the path enters kill "
                             "zone 0 (cylinder, missiles.0) by 20.00 m where the zones "
                             "clearance is 5.00 m (limits.clearance.zones 0.05)")
    assert err[0].endswith("--force uploads it anyway")


@pytest.mark.network
def test_a_forced_upload_of_a_result_that_is_not_flyable_goes_through_and_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        code = main(["upload", result(tmp_path, missiles=THROUGH), "--endpoint",
                     mock.endpoint, "--timeout-s", "1", "--force", "--verify"])
        held = mock.mission()
    assert code == 0
    assert len(held) == 6  # home, takeoff, three waypoints, RTL
    captured = capsys.readouterr()
    assert "read-back verified" in captured.out and "(forced: not flyable)" in captured.out
    assert "warning: forced although the path enters kill zone 0" in captured.err


@pytest.mark.network
def test_a_flyable_result_with_its_geo_uploads_without_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        code = main(["upload", result(tmp_path), "--endpoint", mock.endpoint,
                     "--timeout-s", "1"])
        held = mock.mission()
    assert code == 0 and len(held) == 6
    captured = capsys.readouterr()
    assert "forced" not in captured.out and captured.err == ""


@pytest.mark.network
def test_a_flyable_result_without_a_geo_origin_is_refused_too(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        code = main(["upload", result(tmp_path, geo=None), "--endpoint", mock.endpoint,
                     "--timeout-s", "1"])
        held = mock.mission()
    assert code == EXIT_NOT_FLYABLE and held == []
    assert "the scenario gives no geo origin" in capsys.readouterr().err


def test_a_result_edited_to_say_flyable_is_refused_all_the_same(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = Path(result(tmp_path, missiles=THROUGH))
    doc = json.loads(path.read_text())
    doc["flyable"], doc["unflyable_reasons"] = True, []
    doc["verification"]["collision_free"] = True
    path.write_text(json.dumps(doc))
    # refused before any link is opened: the endpoint is never dialled
    assert main(["upload", str(path), "--endpoint", "udpout:127.0.0.1:9"]) == EXIT_NOT_FLYABLE
    assert "kill zone 0 (cylinder" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["items", "qgc", "wpl", "geojson", "kml"])
def test_the_mission_of_a_result_that_is_not_flyable_is_exported_but_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str) -> None:
    assert main(["mission", result(tmp_path, missiles=THROUGH), "--format", fmt]) == 0
    captured = capsys.readouterr()
    assert "gcs-planner mission: warning: the path enters kill zone 0 (cylinder" in captured.err
    assert "refuses it without --force" in captured.err
    if fmt in ("qgc", "geojson"):
        note = json.loads(captured.out)[EXPORT_KEY]
        assert note["flyable"] is False
        assert note["unflyable_reasons"][0].startswith("the path enters kill zone 0")
    if fmt == "kml":
        assert "<description>NOT FLYABLE (uploads refuse it without force): the path enters " \
               "kill zone 0" in captured.out
    if fmt in ("items", "qgc", "wpl"):
        assert len(import_mission(captured.out, fmt).items) == 6  # still a mission to load


def test_the_mission_of_a_flyable_result_carries_no_warning(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", result(tmp_path), "--format", "qgc"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and EXPORT_KEY not in json.loads(captured.out)
