"""Planner worker processes.

Each :class:`WorkerSlot` owns one long-lived process (``spawn`` start method: a fresh
interpreter, no inherited sockets or threads) that runs one job at a time. The service talks to it
over a pipe: it sends ``(job_id, scenario_dict)``, the worker answers with ``progress`` messages
(throttled) and one ``done`` or ``failed``. Cancelling sets a shared event that the planner's
``should_stop`` polls once per generation; a worker that has not answered ``cancel_grace_s`` later
is killed and replaced, so a cancel always takes effect.

This module imports nothing heavy at the top: the planner (numpy, scipy) is imported inside the
worker, after its thread limits are set.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import importlib
import logging
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, Protocol

log = logging.getLogger("gcs_planner.service")


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON has no such numbers)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def resolve_function(spec: str) -> Callable[..., Any]:
    """``package.module:function`` -> the function."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"plan function {spec!r} is not of the form module:function")
    module = importlib.import_module(module_name)
    function = getattr(module, attr)
    if not callable(function):
        raise ValueError(f"{spec} is not callable")
    return function  # type: ignore[no-any-return]


def confined_terrain(terrain_dir: str | None) -> Any:
    """Where a worker reads DEMs: only in ``terrain_dir`` (Settings.terrain_dir)."""
    from pathlib import Path

    from gcs_planner.dem import TerrainFiles

    return TerrainFiles(None if terrain_dir is None else Path(terrain_dir), confined=True)


def prepare_planner(plan: Callable[..., Any]) -> None:
    """Call the plan function's ``prepare()`` when it has one (the library's
    :func:`gcs_planner.planners.prepare_process`: numba's kernels and scipy's imports, once per
    process); a failure there is left for the first job to meet and report."""
    prepare = getattr(plan, "prepare", None)
    if callable(prepare):
        try:
            prepare()
        except Exception:
            log.warning("the planner's prepare() failed", exc_info=True)


def worker_main(conn: Connection, stop: Any, plan_function: str, nice: int,
                progress_interval_s: float, terrain_dir: str | None = None) -> None:
    """Entry point of a worker process."""
    from gcs_planner.threads import prefer_single_threaded_blas

    prefer_single_threaded_blas()  # before numpy loads
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if nice:
        with contextlib.suppress(OSError):
            os.nice(nice)
    try:
        plan = resolve_function(plan_function)
        terrain_files = confined_terrain(terrain_dir)
    except Exception as exc:
        conn.send(("broken", f"cannot load the planner {plan_function}: {exc}"))
        return
    conn.send(("ready", os.getpid()))
    parent = os.getppid()  # before preparing: a service gone meanwhile is still noticed
    prepare_planner(plan)  # while no job has come yet: the first one does not pay for it
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return  # the service is gone
        if message is None:
            return
        job_id, scenario_doc = message

        def send_progress(report: dict[str, Any], job_id: str = job_id) -> None:
            conn.send(("progress", job_id, report))

        def should_stop() -> bool:
            return bool(stop.value) or os.getppid() != parent

        kind, payload, last_progress = plan_job(plan, scenario_doc, terrain_files,
                                                send_progress, should_stop, progress_interval_s)
        try:
            conn.send((kind, job_id, payload, last_progress))
        except (BrokenPipeError, EOFError, OSError):
            return


def plan_job(plan: Callable[..., Any], scenario_doc: dict[str, Any], terrain_files: Any,
             send_progress: Callable[[dict[str, Any]], None], should_stop: Callable[[], bool],
             progress_interval_s: float) -> tuple[str, Any, dict[str, Any] | None]:
    """Plan one job where it runs (a worker process, a Dask worker): ``("done", result,
    last progress)`` or ``("failed", message, last progress)``. Progress reports are handed to
    ``send_progress`` at most every ``progress_interval_s`` (the final one always), as JSON."""
    from gcs_planner.errors import GcsPlannerError
    from gcs_planner.scenario import Scenario

    last_sent = 0.0
    last_progress: dict[str, Any] | None = None

    def progress(report: Any) -> None:
        nonlocal last_sent, last_progress
        last_progress = finite(
            report.model_dump(mode="json") if hasattr(report, "model_dump") else dict(report)
        )
        now = time.monotonic()
        final = last_progress.get("generation") == last_progress.get("generations")
        if final or now - last_sent >= progress_interval_s:
            last_sent = now
            send_progress(last_progress)

    try:
        scenario = Scenario.from_dict(scenario_doc, terrain_files=terrain_files)
        result = plan(scenario, progress=progress, should_stop=should_stop)
        return "done", finite(result.to_dict()), last_progress
    except GcsPlannerError as exc:
        return "failed", str(exc), last_progress
    except Exception as exc:
        traceback.print_exc(file=sys.stderr)
        return "failed", f"internal error: {type(exc).__name__}: {exc}", last_progress


def outcome_of(kind: str, payload: Any, last_progress: dict[str, Any] | None, *,
               stopping: bool) -> Outcome:
    """The Outcome of a job's reply (:func:`plan_job`); ``stopping``: a stop was asked."""
    if kind == "done":
        result: dict[str, Any] = payload
        if stopping or result.get("stopped_early"):
            return Outcome("cancelled", result, None, last_progress)
        return Outcome("succeeded", result, None, last_progress)
    if stopping:
        return Outcome("cancelled", None, "cancelled", last_progress)
    return Outcome("failed", None, str(payload), last_progress)


def _read_pipe(conn: Connection, loop: asyncio.AbstractEventLoop,
               inbox: asyncio.Queue[tuple[Any, ...]]) -> None:
    """Thread: hand every message of a worker's pipe to the event loop; ("dead",) at its end."""
    try:
        while True:
            message = conn.recv()
            loop.call_soon_threadsafe(inbox.put_nowait, message)
    except (EOFError, OSError, ValueError):
        pass
    with contextlib.suppress(RuntimeError):  # the loop may be closed already
        loop.call_soon_threadsafe(inbox.put_nowait, ("dead",))


@dataclass(frozen=True)
class Outcome:
    """How one job ended in a worker."""

    status: str  # succeeded | failed | cancelled
    result: dict[str, Any] | None = None
    error: str | None = None
    progress: dict[str, Any] | None = None


class PlannerSlot(Protocol):
    """Where one job at a time runs: a local worker process (:class:`WorkerSlot`) or a slot
    of a Dask cluster (api/dask_executor.py)."""

    index: int
    job_id: str | None

    async def start(self) -> None: ...

    async def ensure_started(self) -> None: ...

    async def close(self) -> None: ...

    def request_stop(self) -> None: ...

    async def run(self, job_id: str, scenario: dict[str, Any],
                  on_progress: Callable[[dict[str, Any]], None],
                  cancelled: Callable[[], bool] = ...) -> Outcome: ...


class WorkerStartError(RuntimeError):
    """A worker process could not be started (the planner cannot be imported, ...)."""


class WorkerSlot:
    """One worker process and the asyncio side of its pipe."""

    def __init__(self, index: int, *, plan_function: str, nice: int, progress_interval_s: float,
                 cancel_grace_s: float, start_timeout_s: float = 120.0,
                 terrain_dir: str | None = None) -> None:
        self.index = index
        self.terrain_dir = terrain_dir  # where the worker reads DEMs (Settings.terrain_dir)
        self.plan_function = plan_function
        self.nice = nice
        self.progress_interval_s = progress_interval_s
        self.cancel_grace_s = cancel_grace_s
        self.start_timeout_s = start_timeout_s
        self._ctx = multiprocessing.get_context("spawn")
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._stop: Any = self._ctx.RawValue(ctypes.c_bool, False)  # lock-free: may be killed
        self._inbox: asyncio.Queue[tuple[Any, ...]] = asyncio.Queue()
        self._stop_deadline: float | None = None
        self._reader: threading.Thread | None = None
        self.last_exitcode: int | None = None
        self.job_id: str | None = None

    # -- process management ---------------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        parent_end, child_end = self._ctx.Pipe(duplex=True)
        self._stop = self._ctx.RawValue(ctypes.c_bool, False)
        process = self._ctx.Process(
            target=worker_main,
            args=(child_end, self._stop, self.plan_function, self.nice, self.progress_interval_s,
                  self.terrain_dir),
            name=f"gcs-planner-worker-{self.index}",
            daemon=True,
        )
        await loop.run_in_executor(None, process.start)
        child_end.close()
        self._process, self._conn = process, parent_end
        self._inbox = asyncio.Queue()
        # A thread, not the event loop, waits on the pipe: a large result arriving from a busy
        # (niced) worker would otherwise hold the loop inside recv() until the last byte.
        self._reader = threading.Thread(
            target=_read_pipe, args=(parent_end, loop, self._inbox),
            name=f"gcs-planner-worker-{self.index}-pipe", daemon=True,
        )
        self._reader.start()
        try:
            message = await asyncio.wait_for(self._inbox.get(), self.start_timeout_s)
        except TimeoutError:
            self.kill()
            raise WorkerStartError(
                f"worker {self.index} did not start in {self.start_timeout_s} s"
            ) from None
        if message[0] != "ready":
            self.kill()
            raise WorkerStartError(str(message[1]) if len(message) > 1 else
                                   f"worker died at start (exit code {self.last_exitcode})")
        log.debug("worker %d ready (pid %s)", self.index, process.pid)

    def kill(self) -> None:
        """Stop the process now (SIGKILL) and forget it. The pipe is closed only once its
        reader thread has seen the end, so no file descriptor is closed under a read."""
        process, self._process = self._process, None
        if process is not None:
            with contextlib.suppress(Exception):
                process.kill()
                process.join(2.0)
            self.last_exitcode = process.exitcode
        self._close_pipe()

    def _close_pipe(self) -> None:
        conn, self._conn = self._conn, None
        if self._reader is not None:
            self._reader.join(2.0)
            self._reader = None
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    async def close(self) -> None:
        """Ask the worker to exit, kill it if it does not."""
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._stop.value = True
                self._conn.send(None)
        process = self._process
        if process is not None:
            await asyncio.get_running_loop().run_in_executor(None, process.join, 2.0)
        await asyncio.get_running_loop().run_in_executor(None, self.kill)

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process else None

    # -- jobs -----------------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Ask the running job to stop; it is killed if it has not after ``cancel_grace_s``."""
        self._stop.value = True
        if self._stop_deadline is None:
            self._stop_deadline = time.monotonic() + self.cancel_grace_s

    async def run(self, job_id: str, scenario: dict[str, Any],
                  on_progress: Callable[[dict[str, Any]], None],
                  cancelled: Callable[[], bool] = lambda: False) -> Outcome:
        """Run one job to its end; restarts the process when it died or had to be killed.
        ``cancelled`` is polled every 50 ms: once it is true the job is asked to stop."""
        self._stop_deadline = None
        while not self._inbox.empty():  # a worker that died while idle is replaced first
            if self._inbox.get_nowait()[0] == "dead":
                self.kill()
        if not self.alive:
            self.kill()
            await self.start()
        assert self._conn is not None
        self._stop.value = False
        self.job_id = job_id
        last_progress: dict[str, Any] | None = None
        loop = asyncio.get_running_loop()
        try:
            try:
                await loop.run_in_executor(None, self._conn.send, (job_id, scenario))
            except (BrokenPipeError, OSError):
                self.kill()
                await self.start()
                assert self._conn is not None
                await loop.run_in_executor(None, self._conn.send, (job_id, scenario))
            while True:
                try:
                    message = await asyncio.wait_for(self._inbox.get(), 0.05)
                except TimeoutError:
                    if self._stop_deadline is None and cancelled():
                        self.request_stop()
                    if self._stop_deadline is not None and time.monotonic() > self._stop_deadline:
                        log.warning("job %s did not stop in time: killing worker %d",
                                    job_id, self.index)
                        self.kill()  # replaced by ensure_started(), after the job is recorded
                        return Outcome("cancelled", None, "cancelled (worker killed)",
                                       last_progress)
                    continue
                kind = message[0]
                if kind == "progress" and message[1] == job_id:
                    last_progress = message[2]
                    on_progress(message[2])
                elif kind in ("done", "failed") and message[1] == job_id:
                    return outcome_of(kind, message[2], message[3] or last_progress,
                                      stopping=bool(self._stop.value))
                elif kind == "dead":
                    stopping = bool(self._stop.value)
                    self.kill()
                    if stopping:
                        return Outcome("cancelled", None, "cancelled", last_progress)
                    return Outcome("failed", None,
                                   f"the worker process died (exit code {self.last_exitcode})",
                                   last_progress)
        finally:
            self.job_id = None
            self._stop_deadline = None

    @property
    def alive(self) -> bool:
        return self._conn is not None and self._process is not None

    async def ensure_started(self) -> None:
        """Replace a dead or killed worker process; errors are logged, run() tries again."""
        if self.alive:
            return
        self.kill()
        try:
            await self.start()
        except WorkerStartError as exc:
            log.error("worker %d could not restart: %s", self.index, exc)
