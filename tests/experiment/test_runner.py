"""The experiment runner: derived seeds, resume, the pool, and the command end to end."""

import json
from pathlib import Path

import pytest
from repo_paths import SCENARIOS

from gcs_planner import load_scenario
from gcs_planner.cli import main
from gcs_planner.errors import ScenarioError
from gcs_planner.experiment.design import (
    MAIN_LABELS,
    STUDIES,
    Design,
    derive_seed,
    load_scenarios,
    parse_planners,
    parse_studies,
)
from gcs_planner.experiment.report import write_report
from gcs_planner.experiment.runner import RUNS_FILE, read_records, run_tasks

EXAMPLE = load_scenario(SCENARIOS / "example.json").with_planner(waypoints=5)


def small_design(labels: tuple[str, ...] = ("New_6", "D"), runs: int = 2) -> Design:
    return Design(scenarios=(EXAMPLE,), labels=labels, studies=("main",), runs=runs,
                  generations=3)


def test_every_run_gets_its_own_seed_and_the_same_one_every_time() -> None:
    tasks = Design(load_scenarios([SCENARIOS / "paper-7.json", SCENARIOS / "paper-30.json"]),
                   MAIN_LABELS, STUDIES, runs=3, generations=2).tasks()
    seeds = [t.seed for t in tasks]
    assert len(set(seeds)) == len(seeds)
    assert seeds == [t.seed for t in Design(
        load_scenarios([SCENARIOS / "paper-30.json", SCENARIOS / "paper-7.json"]),
        MAIN_LABELS, STUDIES, runs=3, generations=2).tasks()]
    assert derive_seed(0, "A", "paper-7", 0) != derive_seed(1, "A", "paper-7", 0)
    # 8 planners x 2 scenarios, + D_30 and E_30 on paper-30, + 4 more N_p for Fig. 10, x 3 runs
    assert len(tasks) == 3 * (8 * 2 + 2 + 4 * 2)
    a30 = [t for t in tasks if t.spec.label == "A" and t.scenario.name == "paper-30"]
    assert all(set(t.studies) == {"main", "table9"} for t in a30)


def test_the_runner_resumes_skipping_the_runs_already_finished(tmp_path: Path) -> None:
    design = small_design()
    first = run_tasks(design.tasks(), tmp_path, workers=1, progress=False)
    assert (first.executed, first.skipped) == (4, 0)
    again = run_tasks(design.tasks(), tmp_path, workers=1, progress=False)
    assert (again.executed, again.skipped) == (0, 4)
    # drop one finished run and tear the last line, as an interrupted write would
    runs = tmp_path / RUNS_FILE
    lines = runs.read_text().splitlines()
    runs.write_text("\n".join(lines[1:]) + '\n{"key": "torn')
    resumed = run_tasks(design.tasks(), tmp_path, workers=1, progress=False)
    assert (resumed.executed, resumed.skipped) == (1, 3)
    records = read_records(runs)
    assert sorted(r["key"] for r in records) == sorted(t.key for t in design.tasks())
    # more runs later: only the new ones run
    more = run_tasks(small_design(runs=3).tasks(), tmp_path, workers=1, progress=False)
    assert (more.executed, more.skipped) == (2, 4)


def test_a_record_holds_what_the_tables_need(tmp_path: Path) -> None:
    run_tasks(small_design(("B",), runs=1).tasks(), tmp_path, workers=1, progress=False)
    (record,) = read_records(tmp_path / RUNS_FILE)
    assert record["algorithm"] == "umda-rotated" and record["population"] == 200
    assert record["generations"] == 3 and len(record["metrics"]) == 8
    assert set(record["convergence"]) == {"constraints", "primary", "all"}
    assert record["cpu_s"] > 0 and record["check"]["dividing_points"] == 60
    assert len(record["path"]) == 5


def test_the_pool_runs_tasks_in_parallel_worker_processes(tmp_path: Path) -> None:
    design = small_design(("New_6", "E"), runs=2)
    summary = run_tasks(design.tasks(), tmp_path, workers=2, progress=False)
    assert (summary.executed, summary.workers) == (4, 2)
    serial = tmp_path / "serial"
    run_tasks(design.tasks(), serial, workers=1, progress=False)

    def outcome(folder: Path) -> dict[str, list[list[float]]]:
        return {r["key"]: r["path"] for r in read_records(folder / RUNS_FILE)}

    assert outcome(tmp_path) == outcome(serial)  # same seeds, same paths, any process


def test_planner_and_study_names_are_checked() -> None:
    assert parse_planners("all") == MAIN_LABELS
    assert parse_planners("A, E_30") == ("A", "E_30")
    assert parse_studies("all", MAIN_LABELS) == STUDIES
    assert parse_studies("all", ("A",)) == ("main",)
    with pytest.raises(ScenarioError, match="unknown planner"):
        parse_planners("A,Z")
    with pytest.raises(ScenarioError, match="unknown studies"):
        parse_studies("main,fig11", MAIN_LABELS)


def test_the_quick_experiment_writes_every_table_figure_and_finding(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report"
    args = ["experiment", "--scenarios", str(SCENARIOS / "paper-7.json"),
            str(SCENARIOS / "paper-3*.json"),
            "--planners", "all", "--quick", "--runs", "1", "--generations", "2",
            "--out", str(out), "--no-progress", "--workers", "1"]
    assert main(args) == 0
    names = {p.name for p in out.iterdir()}
    assert {"README.md", "runs.jsonl", "meta.json", "tables_IV-VIII.csv", "table_IV.csv",
            "table_VI.csv", "table_IX.csv", "fig8_sfdrp.png", "fig8_sfdrp.csv",
            "fig9_paths.png", "fig10_population.png", "fig10_population.csv",
            "findings.csv"} <= names
    report = (out / "README.md").read_text()
    for heading in ("Table IV", "Table VI", "Fig. 8", "Fig. 9", "Table IX", "Fig. 10",
                    "The paper's findings"):
        assert heading in report
    assert "New_6 has the best SR on the 30, 60 and 120 scenarios" in report
    assert "| New_6 |" in report and "/ 127.74 |" in report  # the paper's ET beside ours
    assert "E_30 gains much more than D_30" in report
    meta = json.loads((out / "meta.json").read_text())
    assert meta["invocations"][-1]["executed"] == 8 * 2 + 2 + 4 * 2
    # a second invocation finds everything finished
    assert main(args) == 0
    assert "0 runs executed" in capsys.readouterr().err
    assert json.loads((out / "meta.json").read_text())["invocations"][-1]["skipped"] == 26


def test_the_report_of_a_partial_experiment_says_how_many_runs_it_has(tmp_path: Path) -> None:
    design = small_design(("New_6", "New_12", "New_18", "C"), runs=2)
    run_tasks(design.tasks()[:3], tmp_path, workers=1, progress=False)
    text = write_report(design, tmp_path).read_text()
    assert "Runs: 3 of 8 finished." in text


def test_the_scenario_digest_covers_what_the_file_sets_but_the_overridden_settings() -> None:
    from gcs_planner.experiment.design import scenario_digest

    loaded = load_scenario(SCENARIOS / "paper-7.json")
    same = loaded.model_copy()
    assert scenario_digest(same) == scenario_digest(loaded)
    # the settings each run sets itself do not count; the waypoints do
    assert scenario_digest(loaded.with_planner(population=30, algorithm="jade-whole")) == (
        scenario_digest(loaded.with_planner(population=10)))
    assert scenario_digest(loaded.with_planner(waypoints=9)) != scenario_digest(
        loaded.with_planner(waypoints=7))


@pytest.mark.parametrize("name", ["paper-7", "crowded-start"])
def test_a_stored_run_re_evaluates_to_its_stored_metrics_exactly(tmp_path: Path,
                                                                 name: str) -> None:
    from gcs_planner.experiment.runner import reevaluate

    scenario = load_scenario(SCENARIOS / f"{name}.json")
    design = Design(scenarios=(scenario,), labels=("New_6", "B"), studies=("main",), runs=1,
                    generations=4)
    run_tasks(design.tasks(), tmp_path, workers=1, progress=False)
    records = read_records(tmp_path / RUNS_FILE)  # through JSON and back
    assert len(records) == 2
    for record in records:
        assert reevaluate(record, scenario) == record["metrics"]
        assert reevaluate(record, scenario, n_dividing=60) == record["check"]["metrics"]
    assert any(r["fixed_points"] for r in records) == (name == "crowded-start")


@pytest.mark.network
@pytest.mark.slow
def test_runs_on_a_dask_cluster_are_the_local_runs_and_resume_as_they_do(
        dask_scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paper_7 = SCENARIOS / "paper-7.json"
    design = Design(scenarios=load_scenarios([paper_7]), labels=("New_6", "D"),
                    studies=("main",), runs=2, generations=3)
    run_tasks(design.tasks(), tmp_path / "local", workers=1, progress=False)
    cluster = tmp_path / "cluster"
    first = run_tasks(design.tasks()[:1], cluster, progress=False, scheduler=dask_scheduler)
    assert (first.executed, first.workers, first.where) == (1, 2, dask_scheduler)
    # the command goes on where the first invocation stopped, on the cluster
    assert main(["experiment", "--scenarios", str(paper_7), "--planners", "New_6,D",
                 "--runs", "2", "--generations", "3", "--out", str(cluster), "--no-progress",
                 "--scheduler", dask_scheduler.replace("tcp://", "")]) == 0
    assert "3 runs executed, 1 already finished, " in capsys.readouterr().err

    def rows(folder: Path) -> dict[str, dict[str, object]]:  # all but the run's timings
        return {r["key"]: {k: v for k, v in r.items() if k not in ("elapsed_s", "cpu_s")}
                for r in read_records(folder / RUNS_FILE)}

    assert rows(cluster) == rows(tmp_path / "local") and len(rows(cluster)) == 4
    meta = json.loads((cluster / "meta.json").read_text())
    assert meta["invocations"][-1]["where"] == dask_scheduler


def test_a_scheduler_address_is_checked_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["experiment", "--scenarios", str(SCENARIOS / "paper-7.json"), "--planners",
                 "D", "--runs", "1", "--out", str(tmp_path / "out"), "--no-progress",
                 "--scheduler", "http://scheduler"]) == 1
    assert "not a Dask scheduler address: 'http://scheduler'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
