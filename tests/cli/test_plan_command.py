import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from repo_paths import SCENARIOS

from gcs_planner.cli import main
from gcs_planner.evaluation import Problem, evaluate_paths
from gcs_planner.flyability import EXIT_NOT_FLYABLE
from gcs_planner.result import METRIC_KEYS
from gcs_planner.scenario import Scenario

RESULT_KEYS = {"version", "scenario", "algorithm", "seed", "parameters", "success", "feasible",
               "path", "fixed_points", "metrics", "convergence", "history", "elapsed_s", "input"}


def test_plan_writes_a_result_with_every_field_of_the_spec(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    code = main(["plan", str(SCENARIOS / "paper-30.json"), "-o", str(out), "--generations", "40",
                 "--seed", "3"])
    doc = json.loads(out.read_text())
    assert code == (0 if doc["flyable"] else EXIT_NOT_FLYABLE)
    assert set(doc) >= RESULT_KEYS
    assert set(doc["metrics"]) == set(METRIC_KEYS)
    assert set(doc["convergence"]) == {"constraints", "primary", "all"}
    assert doc["parameters"] == {"waypoints": 12, "dividing_points": 6, "population": 10,
                                 "generations": 40}
    assert doc["seed"] == 3 and len(doc["history"]) == 40
    assert set(doc["history"][0]) == {"generation", "path_length_ratio", "kill", "radar",
                                      "altitude", "violations"}
    printed = capsys.readouterr().out
    assert "PLR f1" in printed and "G_c" in printed and str(out) in printed


def test_the_stored_metrics_are_the_papers_functions_of_the_stored_path(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    assert main(["plan", str(SCENARIOS / "paper-60.json"), "-o", str(out), "--generations", "30",
                 "--quiet"]) in (0, EXIT_NOT_FLYABLE)
    doc = json.loads(out.read_text())
    problem = Problem.from_scenario(Scenario.from_dict(doc["input"]))
    recomputed = evaluate_paths(problem, np.array([doc["path"]]))[0]
    assert [doc["metrics"][k] for k in METRIC_KEYS] == pytest.approx(recomputed.tolist(),
                                                                     rel=1e-12)


def test_command_line_options_override_the_scenarios_planner(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    assert main(["plan", str(SCENARIOS / "paper-7.json"), "-o", str(out), "--generations", "5",
                 "--population", "6", "--waypoints", "5", "--dividing-points", "3",
                 "--quiet"]) in (0, EXIT_NOT_FLYABLE)
    doc = json.loads(out.read_text())
    assert doc["parameters"] == {"waypoints": 5, "dividing_points": 3, "population": 6,
                                 "generations": 5}
    assert len(doc["path"]) == 5 and doc["input"]["planner"]["population"] == 6


@pytest.mark.parametrize(("args", "message"), [
    (["plan", "missing.json"], "cannot read missing.json"),
    (["plan", str(SCENARIOS / "paper-7.json"), "--population", "2"], "planner.population"),
    (["plan", str(SCENARIOS / "paper-7.json"), "--algorithm", "nope"], "planner.algorithm"),
    (["plot", "missing.json", "-o", "x.png"], "cannot read missing.json"),
])
def test_bad_input_exits_non_zero_with_a_one_line_reason(
        args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 1
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_bad_scenario_file_keeps_the_result_file_already_there(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    out.write_text("precious")
    bad = tmp_path / "bad.json"
    bad.write_text('{"bounds": {"x": [0, 1], "y": [0, 1]}, "start": [0, 0]}')
    assert main(["plan", str(bad), "-o", str(out)]) == 1
    assert out.read_text() == "precious"


def test_plot_draws_the_path_and_the_convergence(tmp_path: Path) -> None:
    result = tmp_path / "r.json"
    assert main(["plan", str(SCENARIOS / "example.json"), "-o", str(result), "--generations", "10",
                 "--quiet"]) in (0, EXIT_NOT_FLYABLE)
    png = tmp_path / "path.png"
    assert main(["plot", str(result), "-o", str(png)]) == 0
    for path in (png, tmp_path / "path-convergence.png"):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 20_000


def test_the_installed_command_runs_as_a_module() -> None:
    done = subprocess.run([sys.executable, "-m", "gcs_planner", "plan",
                           str(SCENARIOS / "paper-7.json"), "--generations", "3"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode in (0, EXIT_NOT_FLYABLE), done.stderr
    assert done.stdout.startswith("scenario   paper-7")


OPEN: dict[str, object] = {
    "name": "open", "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
    "terrain": {"kind": "flat", "height": 0.0}, "start": [1.0, 5.0], "goal": [9.0, 5.0],
    "geo": {"origin": {"lat": 46.5, "lon": 7.9, "alt_amsl_m": 1200.0}},
}


def write(tmp_path: Path, doc: dict[str, object]) -> Path:
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_a_flyable_plan_exits_0_and_says_so(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    assert main(["plan", str(write(tmp_path, OPEN)), "-o", str(out), "--quiet"]) == 0
    printed = capsys.readouterr()
    assert json.loads(out.read_text())["flyable"] is True
    assert "flyable    yes" in printed.out
    assert "zones      no kill zones" in printed.out
    assert "terrain    " in printed.out and " m above the ground" in printed.out
    assert printed.err == ""


def test_a_plan_that_cannot_fly_exits_3_naming_the_zone_and_clearance(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the goal stands inside a cylinder: no path can reach it clear of the zone
    doc = {**OPEN, "missiles": [{"at": [9.0, 5.0], "radius": 0.5, "shape": "cylinder"}]}
    out = tmp_path / "r.json"
    assert main(["plan", str(write(tmp_path, doc)), "-o", str(out), "--quiet"]) == \
        EXIT_NOT_FLYABLE
    result = json.loads(out.read_text())  # written all the same, for inspection
    assert result["flyable"] is False and result["unflyable_reasons"]
    printed = capsys.readouterr()
    assert "flyable    NO: " in printed.out
    assert "kill zone 0 (cylinder" in printed.out
    err = printed.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gcs-planner plan: not flyable: ")
    assert "kill zone 0 (cylinder" in err[0] or "enclosed" in err[0] or "inside" in err[0]


def test_the_exit_statuses_are_in_the_help() -> None:
    done = subprocess.run([sys.executable, "-m", "gcs_planner", "plan", "--help"],
                          capture_output=True, text=True, timeout=60, check=True)
    assert "3 planned, but the path is not flyable" in done.stdout
