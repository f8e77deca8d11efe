"""Planning jobs on a Dask distributed cluster (``GCS_EXECUTOR=dask://HOST:PORT``, SPEC §9).

Each of the manager's ``GCS_WORKERS`` slots is a :class:`DaskSlot`: instead of a local worker
process it hands its job to the cluster as one task (:func:`plan_on_worker`) through the
instance's one asynchronous client (:class:`DaskExecutor`), and answers as a local slot does:

- **Progress** comes back over the scheduler's pub/sub: the task logs each (throttled) report
  as an event of the topic :data:`PROGRESS_TOPIC`; the client, subscribed to it, hands the
  reports of its jobs to the manager (which writes them to a shared store as it does for local
  jobs).
- **Cancel** sets a :class:`distributed.Event` named after the job, which the task's
  ``should_stop`` reads (at most every :data:`STOP_POLL_S`) between generations, so the
  planner stops and returns its best path, as locally. A task that has not stopped
  ``GCS_CANCEL_GRACE_S`` later is cancelled on the cluster (``Client.cancel``: one that has
  not started never starts) and the job recorded as cancelled.
- **Errors** of the cluster (unreachable scheduler, a task that killed its workers, a lost
  task) become the job's outcome in one place, :func:`outcome_of_error`; an unreachable
  scheduler at start-up is a :class:`~gcs_planner.errors.ClusterError` (the service does not
  start, as with an unusable store).

A worker process that dies mid-job is the scheduler's to handle: it runs the task again on
another worker (Dask's ``allowed-failures``), then gives up (``KilledWorker``: the job fails).
The workers need this package installed (``api`` and ``gcs_planner``) and, for DEMs, the
service's ``GCS_TERRAIN_DIR`` at the same path (docs/deploy.md). ``distributed`` is imported
only when this executor is chosen (the ``cluster`` extra).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import time
import uuid
from collections.abc import Callable
from typing import Any

from api.settings import Settings
from api.worker import (
    Outcome,
    confined_terrain,
    outcome_of,
    plan_job,
    prepare_planner,
    resolve_function,
)
from gcs_planner.cluster import cluster_error, connect, import_distributed, scheduler_address
from gcs_planner.errors import ClusterError

log = logging.getLogger("gcs_planner.service")

#: The scheduler's pub/sub topic of progress reports: one for every job of every instance
#: (the scheduler keeps only its last ``distributed.admin.low-level-log-length`` events).
PROGRESS_TOPIC = "gcs-planner-progress"
#: Least seconds between two reads of a job's stop event by its task (one scheduler round trip).
STOP_POLL_S = 0.1
#: Seconds between two looks at a running job's task and its cancel request.
POLL_S = 0.05


def stop_event_name(job_id: str) -> str:
    return f"gcs-planner-stop-{job_id}"


@functools.lru_cache(maxsize=8)
def _planner(plan_function: str) -> Callable[..., Any]:
    plan = resolve_function(plan_function)
    prepare_planner(plan)  # once per Dask worker process and planner
    return plan


def plan_on_worker(job_id: str, scenario_doc: dict[str, Any], plan_function: str,
                   progress_interval_s: float, terrain_dir: str | None
                   ) -> tuple[str, Any, dict[str, Any] | None]:
    """The task of one job, on a Dask worker: :func:`api.worker.plan_job`'s reply."""
    distributed = import_distributed()
    worker = distributed.get_worker()
    stop = distributed.Event(stop_event_name(job_id))
    checked = 0.0
    stopped = False

    def should_stop() -> bool:
        nonlocal checked, stopped
        now = time.monotonic()
        if not stopped and now - checked >= STOP_POLL_S:
            checked = now
            with contextlib.suppress(Exception):  # a scheduler hiccup: ask again later
                stopped = bool(stop.is_set())
        return stopped

    def send_progress(report: dict[str, Any]) -> None:
        worker.log_event(PROGRESS_TOPIC, {"job": job_id, "progress": report})

    try:
        plan = _planner(plan_function)
    except Exception as exc:
        return "failed", f"cannot load the planner {plan_function} on the Dask worker: {exc}", None
    return plan_job(plan, scenario_doc, confined_terrain(terrain_dir), send_progress,
                    should_stop, progress_interval_s)


def outcome_of_error(error: Exception, *, address: str, stopping: bool,
                     progress: dict[str, Any] | None) -> Outcome:
    """The one mapping of the cluster's failures to a job's outcome."""
    distributed = import_distributed()
    if isinstance(error, distributed.CancelledError):
        if stopping:
            return Outcome("cancelled", None, "cancelled", progress)
        return Outcome("failed", None, f"the Dask cluster dropped the job's task: {error}",
                       progress)
    if isinstance(error, distributed.KilledWorker):
        return Outcome("failed", None, "the job's task killed every Dask worker that ran it "
                       f"({error})", progress)
    if isinstance(error, OSError | TimeoutError | ClusterError):  # CommClosedError is one
        return Outcome("failed", None, str(cluster_error(address, error)), progress)
    return Outcome("failed", None, f"internal error on the Dask cluster: "
                   f"{type(error).__name__}: {error}", progress)


class DaskExecutor:
    """The instance's one asynchronous client of the cluster, shared by its slots; it
    dispatches the progress events of the jobs they run."""

    def __init__(self, address: str, *, timeout_s: float) -> None:
        self.address = scheduler_address(address)
        self.timeout_s = timeout_s
        self.client: Any = None
        self._listeners: dict[str, Callable[[dict[str, Any]], None]] = {}
        self._lock: asyncio.Lock | None = None

    async def connect(self) -> Any:
        """The client, connected (again, when it was closed); ClusterError when the scheduler
        cannot be reached within ``timeout_s``."""
        if self._lock is None:
            self._lock = asyncio.Lock()
        async with self._lock:
            if self.client is not None and self.client.status in ("running", "connecting"):
                return self.client
            if self.client is not None:
                with contextlib.suppress(Exception):
                    await self.client.close()
                self.client = None
            client: Any = connect(self.address, timeout_s=self.timeout_s, asynchronous=True)
            try:
                await client
            except (OSError, TimeoutError) as exc:
                with contextlib.suppress(Exception):
                    await client.close()
                raise cluster_error(self.address, exc) from None
            client.subscribe_topic(PROGRESS_TOPIC, self._on_event)
            self.client = client
            log.info("connected to the Dask scheduler at %s", self.address)
            return client

    def _on_event(self, event: tuple[float, Any]) -> None:
        _, message = event
        if not isinstance(message, dict):
            return
        listener = self._listeners.get(str(message.get("job")))
        if listener is not None and isinstance(message.get("progress"), dict):
            listener(message["progress"])

    def listen(self, job_id: str, listener: Callable[[dict[str, Any]], None]) -> None:
        self._listeners[job_id] = listener

    def forget(self, job_id: str) -> None:
        self._listeners.pop(job_id, None)

    async def close(self) -> None:
        client, self.client = self.client, None
        if client is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(client.close(), 10.0)


class DaskSlot:
    """One job at a time on the cluster: the interface of :class:`api.worker.WorkerSlot`."""

    pid: int | None = None  # no local process

    def __init__(self, index: int, executor: DaskExecutor, *, plan_function: str,
                 progress_interval_s: float, cancel_grace_s: float,
                 terrain_dir: str | None = None) -> None:
        self.index = index
        self.executor = executor
        self.plan_function = plan_function
        self.progress_interval_s = progress_interval_s
        self.cancel_grace_s = cancel_grace_s
        self.terrain_dir = terrain_dir
        self.job_id: str | None = None
        self._stop_deadline: float | None = None

    async def start(self) -> None:
        await self.executor.connect()

    async def ensure_started(self) -> None:
        """Reconnect a client the cluster closed; errors are logged, run() tries again."""
        try:
            await self.executor.connect()
        except ClusterError as exc:
            log.error("slot %d: %s", self.index, exc)

    async def close(self) -> None:
        await self.executor.close()

    def request_stop(self) -> None:
        """Ask the running job to stop; its task is dropped if it has not after the grace."""
        if self._stop_deadline is None:
            self._stop_deadline = time.monotonic() + self.cancel_grace_s

    async def run(self, job_id: str, scenario: dict[str, Any],
                  on_progress: Callable[[dict[str, Any]], None],
                  cancelled: Callable[[], bool] = lambda: False) -> Outcome:
        """Run one job on the cluster to its end. ``cancelled`` is polled every 50 ms."""
        distributed = import_distributed()
        self.job_id, self._stop_deadline = job_id, None
        last: dict[str, Any] | None = None

        def progress(report: dict[str, Any]) -> None:
            nonlocal last
            last = report
            on_progress(report)

        try:
            client = await self.executor.connect()
        except ClusterError as exc:
            self.job_id = None
            return Outcome("failed", None, str(exc))
        stop = distributed.Event(stop_event_name(job_id), client=client)
        signalled = abandoned = False
        self.executor.listen(job_id, progress)
        future = client.submit(plan_on_worker, job_id, scenario, self.plan_function,
                               self.progress_interval_s, self.terrain_dir, pure=False,
                               key=f"gcs-planner-job-{job_id}-{uuid.uuid4().hex[:8]}")

        async def result() -> Any:
            return await future

        waiter = asyncio.ensure_future(result())
        try:
            while True:
                done, _ = await asyncio.wait({waiter}, timeout=POLL_S)
                if done:
                    break
                if self._stop_deadline is None and cancelled():
                    self.request_stop()
                if self._stop_deadline is None:
                    continue
                if not signalled:
                    signalled = True
                    with contextlib.suppress(Exception):
                        await stop.set()
                if time.monotonic() > self._stop_deadline:
                    log.warning("job %s did not stop in time: dropping its task on the "
                                "cluster", job_id)
                    abandoned = True  # its stop event stays set, for a task that goes on
                    waiter.cancel()
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(client.cancel([future], force=True), 5.0)
                    return Outcome("cancelled", None, "cancelled (its task on the cluster "
                                   "was dropped)", last)
            try:
                kind, payload, final = waiter.result()
            except Exception as exc:
                return outcome_of_error(exc, address=self.executor.address,
                                        stopping=self._stop_deadline is not None,
                                        progress=last)
            return outcome_of(kind, payload, final or last,
                              stopping=self._stop_deadline is not None)
        except asyncio.CancelledError:  # the service stops: the job goes back to its queue
            abandoned = True
            waiter.cancel()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(asyncio.gather(stop.set(), client.cancel([future])),
                                       2.0)
            raise
        finally:
            self.executor.forget(job_id)
            self.job_id, self._stop_deadline = None, None
            if signalled and not abandoned:
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(stop.clear(), 2.0)  # the scheduler forgets it


def dask_slots(settings: Settings) -> Callable[[int], DaskSlot]:
    """The slot factory of ``GCS_EXECUTOR=dask://...``: slots sharing one client."""
    executor = DaskExecutor(settings.executor, timeout_s=settings.dask_timeout_s)

    def make(index: int) -> DaskSlot:
        return DaskSlot(index, executor, plan_function=settings.plan_function,
                        progress_interval_s=settings.progress_interval_s,
                        cancel_grace_s=settings.cancel_grace_s,
                        terrain_dir=None if settings.terrain_dir is None
                        else str(settings.terrain_dir))

    return make
