"""Planning jobs: admission (a bounded queue), a fixed set of worker processes, progress,
cancellation, and recovery after a restart.

The store is the truth for every job; the manager keeps in memory only what changes too often to
write (progress) and who listens to it (Server-Sent Events subscribers).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from api.errors import ConflictError, JobNotFoundError, QueueFullError, ServiceUnavailableError
from api.logs import job_id_var
from api.metrics import ServiceMetrics
from api.settings import Settings
from api.store import AsyncStore, JobRecord
from api.worker import Outcome, PlannerSlot, WorkerSlot
from gcs_planner.scenario import Scenario

log = logging.getLogger("gcs_planner.service")

@dataclass(frozen=True)
class JobEvent:
    """What SSE subscribers hear: ``status`` (the job changed state), ``progress`` (a planner
    report) or ``end`` (the job reached a final state); the job as it then was."""

    kind: str
    record: JobRecord
    progress: dict[str, Any] | None


@dataclass
class LiveJob:
    """A job that is queued or running in this process."""

    record: JobRecord
    progress: dict[str, Any] | None = None
    subscribers: set[asyncio.Queue[JobEvent]] = field(default_factory=set)
    cancel_requested: bool = False
    slot: PlannerSlot | None = None
    done: asyncio.Event = field(default_factory=asyncio.Event)


class JobManager:
    """Owns the worker slots and every job that has not finished."""

    #: Seconds between two retention sweeps.
    PRUNE_INTERVAL_S = 3600.0
    #: What :meth:`submit` logs of where a new job waits (nothing: in this process's queue).
    _QUEUED_IN = ""

    def __init__(self, settings: Settings, store: AsyncStore, *,
                 slot_factory: Callable[[int], PlannerSlot] | None = None,
                 metrics: ServiceMetrics | None = None) -> None:
        self.settings = settings
        self.store = store
        self.metrics = metrics or ServiceMetrics()
        self._slot_factory = slot_factory or self._default_slots()
        self.slots: list[PlannerSlot] = []
        self._live: dict[str, LiveJob] = {}
        self._queue: asyncio.Queue[str] = asyncio.Queue()
        self._tasks: list[asyncio.Task[None]] = []
        self.closing = asyncio.Event()
        self.started = False
        self.started_at = time.time()

    def _default_slots(self) -> Callable[[int], PlannerSlot]:
        """Local worker processes, or slots of the Dask cluster of ``GCS_EXECUTOR``."""
        if self.settings.executor != "local":
            from api.dask_executor import dask_slots

            return dask_slots(self.settings)
        return self._default_slot

    def _default_slot(self, index: int) -> WorkerSlot:
        s = self.settings
        return WorkerSlot(index, plan_function=s.plan_function, nice=s.worker_nice,
                          progress_interval_s=s.progress_interval_s,
                          cancel_grace_s=s.cancel_grace_s,
                          terrain_dir=None if s.terrain_dir is None else str(s.terrain_dir))

    # -- life cycle -----------------------------------------------------------------------------
    async def start(self) -> None:
        self.slots = [self._slot_factory(i) for i in range(self.settings.workers)]
        await asyncio.gather(*(slot.start() for slot in self.slots))
        await self._recover()
        self._tasks = [asyncio.create_task(self._slot_loop(slot), name=f"slot-{slot.index}")
                       for slot in self.slots]
        if self.settings.retention_days is not None:
            self._tasks.append(asyncio.create_task(self._retention_loop(), name="retention"))
        self.started = True
        log.info("job manager started: %d workers, queue of %d", len(self.slots),
                 self.settings.max_queue)

    async def _recover(self) -> None:
        """Jobs a previous process left queued or running: resume them, or mark interrupted."""
        now = time.time()
        for job in await self.store.unfinished_jobs():
            if self.settings.resume_on_restart and job.attempts < self.settings.max_attempts:
                record = await self.store.update_job(job.id, status="queued", progress=None)
                if record is not None:
                    self._live[job.id] = LiveJob(record)
                    self._queue.put_nowait(job.id)
                    log.info("resuming job %s (was %s)", job.id, job.status)
                continue
            if job.attempts >= self.settings.max_attempts:
                reason = f"interrupted: started {job.attempts} times without finishing"
            else:
                reason = f"interrupted: the service stopped while the job was {job.status}"
            await self.store.update_job(job.id, status="interrupted", error=reason,
                                        finished_at=now)
            log.info("job %s %s", job.id, reason)

    async def prune(self) -> list[str]:
        """Delete the finished jobs older than ``retention_days`` (none when it is unset)."""
        if self.settings.retention_days is None:
            return []
        before = time.time() - self.settings.retention_days * 86400.0
        pruned = await self.store.prune_jobs(before)
        if pruned:
            log.info("retention: deleted %d jobs finished more than %g days ago", len(pruned),
                     self.settings.retention_days, extra={"pruned": len(pruned)})
        return pruned

    async def _retention_loop(self) -> None:
        while True:
            try:
                await self.prune()
            except Exception:  # a store hiccup must not end the sweeps
                log.exception("retention sweep failed")
            await asyncio.sleep(self.PRUNE_INTERVAL_S)

    async def stop(self) -> None:
        """Stop taking jobs; jobs still running go back to ``queued`` for the next start."""
        self.closing.set()
        self.started = False
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks = []
        for live in list(self._live.values()):
            if live.record.status == "running":
                with contextlib.suppress(Exception):
                    await self.store.update_job(
                        live.record.id, status="queued", progress=None,
                        attempts=max(0, live.record.attempts - 1),
                    )
        await asyncio.gather(*(slot.close() for slot in self.slots), return_exceptions=True)
        for live in self._live.values():
            for queue in live.subscribers:
                with contextlib.suppress(asyncio.QueueFull):
                    queue.put_nowait(JobEvent("end", live.record, live.progress))
        self._live.clear()

    # -- admission ------------------------------------------------------------------------------
    def queued_count(self) -> int:
        return sum(1 for live in self._live.values() if live.record.status == "queued")

    def running_count(self) -> int:
        return sum(1 for live in self._live.values() if live.record.status == "running")

    def idle_workers(self) -> int:
        return max(0, len(self.slots) - self.running_count())

    async def submit(self, scenario: Scenario) -> JobRecord:
        """Admit ``scenario`` as a new queued job, or refuse it: the service is starting or
        stopping, or the queue is full."""
        if not self.started:
            raise ServiceUnavailableError("not accepting jobs: the service is starting or stopping")
        # a job may wait only when no worker is idle; max_queue is how many may wait
        if await self._waiting_count() >= self.settings.max_queue + self.idle_workers():
            raise QueueFullError(self.settings.retry_after_s)
        now = time.time()
        record = JobRecord(
            id=uuid.uuid4().hex, status="queued", created_at=now, updated_at=now,
            scenario=scenario.model_dump(mode="json"), scenario_name=scenario.name,
        )
        await self._enqueue(record)
        self.metrics.submitted.inc()
        log.info("job %s queued (%s)%s", record.id, record.scenario_name, self._QUEUED_IN,
                 extra={"job_id": record.id, "status": "queued"})
        return record

    async def _waiting_count(self) -> int:
        """How many jobs wait for a worker (what ``max_queue`` bounds): those queued here."""
        return self.queued_count()

    async def _enqueue(self, record: JobRecord) -> None:
        """Write a new job to the store and queue it for this process's workers."""
        live = LiveJob(record)
        self._live[record.id] = live  # counted before the write, so concurrent posts see it
        try:
            await self.store.add_job(record)
        except Exception:
            self._live.pop(record.id, None)
            raise
        self._queue.put_nowait(record.id)

    # -- running --------------------------------------------------------------------------------
    async def _next_job(self) -> LiveJob:
        """The next queued job for a free worker (waits for one)."""
        while True:
            live = self._live.get(await self._queue.get())
            if live is not None and live.record.status == "queued":
                return live

    async def _slot_loop(self, slot: PlannerSlot) -> None:
        while True:
            live = await self._next_job()
            job_id = live.record.id
            token = job_id_var.set(job_id)
            try:
                await self._run(slot, live)
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # a bug or a store failure: never lose the job silently
                log.exception("job %s: internal error", job_id)
                with contextlib.suppress(Exception):
                    await self._finish(live, Outcome("failed", None, f"internal error: {exc}",
                                                     live.progress))
            finally:
                job_id_var.reset(token)
            await slot.ensure_started()

    async def _run(self, slot: PlannerSlot, live: LiveJob) -> None:
        job_id = live.record.id
        attempts = live.record.attempts + 1
        started = time.time()
        live.record = replace(live.record, status="running", started_at=started, attempts=attempts)
        live.slot = slot
        record = await self.store.update_job(job_id, status="running", started_at=started,
                                             attempts=attempts, error=None)
        if record is not None:
            live.record = record
        self._publish(live, "status")
        if live.cancel_requested:
            await self._finish(live, Outcome("cancelled", None, "cancelled", None))
            return

        def on_progress(report: dict[str, Any]) -> None:
            live.progress = report
            self._publish(live, "progress")

        outcome = await slot.run(job_id, live.record.scenario, on_progress,
                                 cancelled=lambda: live.cancel_requested)
        if live.cancel_requested and outcome.status == "succeeded":
            outcome = replace(outcome, status="cancelled")
        await self._finish(live, outcome)

    async def _finish(self, live: LiveJob, outcome: Outcome) -> None:
        job_id = live.record.id
        progress = outcome.progress or live.progress
        record = await self.store.update_job(
            job_id, status=outcome.status, result=outcome.result, error=outcome.error,
            progress=progress, finished_at=time.time(),
        )
        if record is not None:
            live.record = record
        live.progress = progress
        live.slot = None
        self._live.pop(job_id, None)
        live.done.set()
        self._publish(live, "end")
        started = live.record.started_at
        seconds = live.record.finished_at - started if started and live.record.finished_at \
            else None
        self.metrics.job_finished(outcome.status, seconds)
        log.info("job %s %s", job_id, outcome.status,
                 extra={"job_id": job_id, "status": outcome.status,
                        "duration_s": round(seconds, 3) if seconds is not None else None,
                        **({"error": outcome.error} if outcome.error else {})})

    # -- queries and control --------------------------------------------------------------------
    def live(self, job_id: str) -> LiveJob | None:
        return self._live.get(job_id)

    async def get(self, job_id: str) -> tuple[JobRecord, dict[str, Any] | None]:
        """The job's record (from the store) and its live progress when it is active."""
        live = self._live.get(job_id)
        if live is not None:
            return live.record, live.progress
        record = await self.store.get_job(job_id)
        if record is None:
            raise JobNotFoundError(job_id)
        return record, record.progress

    async def cancel(self, job_id: str) -> JobRecord:
        """Cancel a queued job at once, a running one within ``cancel_grace_s`` (plus a restart
        of its worker at worst); a finished job is left as it is."""
        live = self._live.get(job_id)
        if live is None:
            record = await self.store.get_job(job_id)
            if record is None:
                raise JobNotFoundError(job_id)
            return record
        live.cancel_requested = True
        if live.record.status == "queued":
            await self._finish(live, Outcome("cancelled", None, "cancelled before it started"))
        elif live.slot is not None and live.slot.job_id == job_id:
            live.slot.request_stop()  # else the slot sees cancel_requested within 50 ms
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(live.done.wait(), self.settings.cancel_grace_s + 5.0)
        return live.record

    async def purge(self, job_id: str) -> None:
        """Remove a finished job, its result and its uploads from the store."""
        if job_id in self._live:
            raise ConflictError(f"job {job_id} is {self._live[job_id].record.status}: cancel it "
                                "first (DELETE without purge), then purge it")
        if not await self.store.delete_job(job_id):
            raise JobNotFoundError(job_id)
        log.info("job %s purged", job_id, extra={"job_id": job_id})

    def subscribe(self, job_id: str) -> asyncio.Queue[JobEvent] | None:
        """A queue of the job's next events, or None when the job is not active here."""
        live = self._live.get(job_id)
        if live is None:
            return None
        queue: asyncio.Queue[JobEvent] = asyncio.Queue(maxsize=256)
        live.subscribers.add(queue)
        return queue

    def unsubscribe(self, job_id: str, queue: asyncio.Queue[JobEvent]) -> None:
        live = self._live.get(job_id)
        if live is not None:
            live.subscribers.discard(queue)

    @staticmethod
    def _publish(live: LiveJob, kind: str) -> None:
        event = JobEvent(kind, live.record, live.progress)
        for queue in list(live.subscribers):
            if kind == "end":
                while queue.full():  # the end must arrive; stale progress may go
                    queue.get_nowait()
            with contextlib.suppress(asyncio.QueueFull):
                queue.put_nowait(event)
