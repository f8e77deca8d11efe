"""Runs the tasks of a design in a process pool (or on a Dask cluster: dask_runner.py), one JSON
line per finished run, resumable.

``runs.jsonl`` in the output folder holds one record per finished run; a task whose key is
already there is skipped, so an interrupted experiment goes on where it stopped. Workers are
started with the ``spawn`` method after the BLAS thread variables are set to 1, so each run is
single-threaded and the pool uses one core per worker.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from gcs_planner.cluster import scheduler_address
from gcs_planner.evaluation import Preferences, Problem, evaluate_paths, meets
from gcs_planner.experiment.design import Task
from gcs_planner.scenario import Scenario
from gcs_planner.threads import single_threaded_blas

FloatArray = NDArray[np.float64]
RUNS_FILE = "runs.jsonl"
#: The dividing points of the independent check of every final path (report column SR*).
CHECK_DIVIDING_POINTS = 60


def run_task(payload: dict[str, Any]) -> dict[str, Any]:
    """Plan one task (in a worker) and return its record. ``payload`` is plain data. Floats are
    kept at full precision (JSON writes their repr), so a record's path re-evaluates to its
    metrics exactly (:func:`reevaluate`)."""
    from gcs_planner.planners import plan  # registers every algorithm in the worker too
    from gcs_planner.planners.separate_jade import load_kernels

    scenario = Scenario.from_dict(payload["scenario"])
    load_kernels()  # a worker's first run: not in its ET
    cpu0 = time.process_time()
    result = plan(scenario)
    cpu_s = time.process_time() - cpu0
    path = np.array(result.path)
    metrics = [float(result.metrics[k]) for k in result.metrics]
    check = evaluate_paths(_through(_check_problem(payload["scenario"]), path,
                                    result.fixed_points), path[None])[0]
    _, _, check_success = meets(check, Preferences.from_scenario(scenario))
    p = scenario.planner
    return {
        "key": payload["key"],
        "label": payload["label"],
        "scenario": scenario.name,
        "missiles": len(scenario.missiles),
        "run": payload["run"],
        "seed": p.seed,
        "algorithm": p.algorithm,
        "population": p.population,
        "dividing_points": p.dividing_points,
        "coordinates": p.coordinates,
        "waypoints": p.waypoints,
        "generations": p.generations,
        "success": result.success,
        "feasible": result.feasible,
        "metrics": metrics,
        "convergence": dict(result.convergence),
        "elapsed_s": round(result.elapsed_s, 4),
        "cpu_s": round(cpu_s, 4),
        "check": {"dividing_points": CHECK_DIVIDING_POINTS, "success": bool(check_success),
                  "metrics": check.tolist()},
        "path": path.tolist(),
        "fixed_points": result.fixed_points,
    }


def reevaluate(record: dict[str, Any], scenario: Scenario, *,
               n_dividing: int | None = None) -> list[float]:
    """The global functions (eqs. 2-14) of a record's path on ``scenario`` (the one it was
    planned on, before the run's planner settings), at the record's N_d unless ``n_dividing``
    says otherwise: the record's ``metrics`` (or, at N_d = 60, its check) exactly."""
    path = np.array(record["path"], dtype=np.float64)
    problem = Problem.from_scenario(scenario, n_dividing=n_dividing or record["dividing_points"])
    problem = _through(problem, path, record.get("fixed_points") or [])
    out: list[float] = evaluate_paths(problem, path[None])[0].tolist()
    return out


def _through(problem: Problem, path: FloatArray, fixed_points: Sequence[Sequence[float]]
             ) -> Problem:
    """``problem`` as the planner scored ``path``: through its fixed points, exempt from the
    terrain check and anchoring the clearance ramp."""
    if not len(fixed_points):
        return problem
    fixed = np.asarray(fixed_points, dtype=np.float64).reshape(-1, 3)
    indices = [int(np.flatnonzero(np.all(path == f, axis=1))[0]) for f in fixed]
    return problem.with_fixed_points(fixed, tuple(indices))


@functools.lru_cache(maxsize=16)
def _check_problem_of(text: str) -> Problem:
    return Problem.from_scenario(Scenario.from_json(text), n_dividing=CHECK_DIVIDING_POINTS)


def _check_problem(scenario: dict[str, Any]) -> Problem:
    """The problem of the N_d = 60 check, built once per scenario in a worker (its planner
    settings do not enter it)."""
    return _check_problem_of(json.dumps({k: v for k, v in scenario.items() if k != "planner"},
                                        sort_keys=True))


def payload_of(task: Task) -> dict[str, Any]:
    scenario = task.spec.configure(task.scenario, seed=task.seed, generations=task.generations)
    return {"key": task.key, "label": task.spec.label, "run": task.run,
            "scenario": scenario.model_dump(mode="json")}


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records of ``runs.jsonl``; a torn last line (an interrupted write) is ignored."""
    if not path.exists():
        return []
    records = []
    with path.open(encoding="utf-8") as handle:
        for line in handle:
            line = line.strip()
            if not line:
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(record, dict) and "key" in record:
                records.append(record)
    return records


def progress_bar(total: int, stream: TextIO | None = None) -> Any:
    """A tqdm bar of finished runs: live on a terminal, a line every 5 % otherwise."""
    from tqdm import tqdm

    out = stream if stream is not None else sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    return tqdm(total=total, file=out, unit="run", dynamic_ncols=tty,
                mininterval=0.1 if tty else 0, miniters=None if tty else max(1, total // 20))


@dataclass
class RunSummary:
    total: int
    skipped: int
    executed: int
    wall_s: float
    workers: int
    #: where the runs ran: "local", or the Dask scheduler's address
    where: str = "local"


def run_tasks(tasks: Sequence[Task], out_dir: str | Path, *, workers: int | None = None,
              progress: bool = True, stream: TextIO | None = None,
              scheduler: str | None = None) -> RunSummary:
    """Run every task not yet in ``out_dir/runs.jsonl``, appending each record as it finishes.

    ``workers`` defaults to ``os.cpu_count()``; 1 runs in this process (no pool). With
    ``scheduler`` (``HOST:PORT`` of a Dask scheduler) the runs go to that cluster instead, on
    as many of them at once as it has worker threads (``workers`` is then not used)."""
    where = "local" if scheduler is None else scheduler_address(scheduler)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs_path = out / RUNS_FILE
    finished = {r["key"] for r in read_records(runs_path)}
    pending = [t for t in tasks if t.key not in finished]
    pending.sort(key=lambda t: -t.cost)  # longest first: the pool drains evenly
    n_workers = max(1, workers or os.cpu_count() or 1)
    bar = progress_bar(len(pending), stream) if progress else None
    t0 = time.perf_counter()
    if runs_path.exists() and runs_path.stat().st_size:
        with runs_path.open("rb") as tail:
            tail.seek(-1, os.SEEK_END)
            torn = tail.read(1) != b"\n"
        if torn:  # an interrupted write: end its line, so the next record starts its own
            with runs_path.open("a", encoding="utf-8") as handle:
                handle.write("\n")
    with runs_path.open("a", encoding="utf-8") as handle:

        def store(record: dict[str, Any]) -> None:
            handle.write(json.dumps(record, separators=(",", ":")) + "\n")
            handle.flush()
            if bar is not None:
                bar.update()

        if scheduler is not None:
            from gcs_planner.experiment.dask_runner import run_on_cluster

            n_workers = 0 if not pending else run_on_cluster(
                (payload_of(task) for task in pending), run_task, where, store)
        else:
            _run_here(pending, n_workers, store)
    if bar is not None:
        bar.close()
    return RunSummary(len(tasks), len(tasks) - len(pending), len(pending),
                      time.perf_counter() - t0, n_workers, where)


def _run_here(pending: Sequence[Task], n_workers: int,
              store: Callable[[dict[str, Any]], None]) -> None:
    """Run ``pending`` on this machine: in this process, or on a pool of ``n_workers``."""
    with single_threaded_blas():  # the spawned workers inherit it
        if pending:  # compile (or load) the kernels once, before workers need them
            from gcs_planner.planners.separate_jade import load_kernels

            load_kernels()  # once per process: run_task's own call here is then free
        if n_workers == 1 or len(pending) <= 1:
            for task in pending:
                store(run_task(payload_of(task)))
        else:
            _run_pool(pending, n_workers, store)


def _run_pool(pending: Sequence[Task], n_workers: int,
              store: Callable[[dict[str, Any]], None]) -> None:
    """Run ``pending`` on a spawn pool, a few tasks queued per worker, storing each result."""
    pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=get_context("spawn"))
    try:
        queue = iter(pending)
        running: set[Future[dict[str, Any]]] = set()
        for task in queue:
            running.add(pool.submit(run_task, payload_of(task)))
            if len(running) >= 2 * n_workers:
                break
        while running:
            done, running = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                store(future.result())
                nxt = next(queue, None)
                if nxt is not None:
                    running.add(pool.submit(run_task, payload_of(nxt)))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
