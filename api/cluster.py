"""Several service instances on one shared job store (PostgreSQL, SPEC §9).

:class:`ClusteredJobManager` is the :class:`~api.jobs.JobManager` of an instance whose store is
shared. What changes against one instance alone:

- **Claiming.** A job is written to the store, queued and unclaimed; each free worker of any
  instance claims the oldest one (``FOR UPDATE SKIP LOCKED``), so no job runs twice. Instances
  are woken by the store's notifications (``LISTEN``) and poll every second as well.
- **Leases.** An instance renews the lease of every job it holds every ``lease_s / 3`` seconds
  and, at the same pace, puts back in the queue the jobs of instances that are gone (no
  connection to the server left: a killed process's close at once) or whose lease ran out
  (a hung instance); ``attempts`` counts each start, and ``max_attempts`` and
  ``resume_on_restart`` apply as after a restart of one instance.
- **Progress** of a running job is written to the store (at most four times a second) and
  announced, so that ``GET /plan/{id}`` and the SSE stream of any instance follow it.
- **Cancellation** through any instance: a job nobody has claimed is cancelled in the store at
  once; else its holder is asked (notification, and the flag its next renewal reads) and the
  request waits, as on one instance, until the job has stopped.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

from api.errors import ConflictError, JobNotFoundError
from api.jobs import JobEvent, JobManager, LiveJob
from api.records import ACTIVE_STATES, FINAL_STATES
from api.store import AsyncStore, JobRecord, JobStore
from api.store_postgres import CHANNEL, Claim, Recovered

log = logging.getLogger("gcs_planner.service")


class SharedJobStore(JobStore, Protocol):
    """A store several instances share (api/store_postgres.py)."""

    url: str
    instance_id: str
    connect_kwargs: dict[str, Any]

    def claim_next(self, lease_s: float) -> Claim | None: ...

    def renew_leases(self, job_ids: list[str], lease_s: float) -> tuple[set[str], set[str]]: ...

    def release_jobs(self) -> list[str]: ...

    def recover_orphans(self, *, resume: bool, max_attempts: int) -> list[Recovered]: ...

    def cancel_waiting(self, job_id: str, error: str) -> JobRecord | None: ...

    def request_cancel(self, job_id: str) -> bool: ...

    def write_progress(self, job_id: str, progress: dict[str, Any]) -> bool: ...

    def get_summary(self, job_id: str) -> JobRecord | None: ...


def manager_class(store: JobStore) -> type[JobManager]:
    """The job manager for a store: clustered when the store is shared."""
    return ClusteredJobManager if getattr(store, "shared", False) else JobManager


@dataclass(eq=False)
class _Follower:
    """An SSE subscriber of a job this instance does not run: fed from the store."""

    job_id: str
    queue: asyncio.Queue[JobEvent]
    #: the job as the subscriber's first answer showed it (set by get())
    baseline: JobRecord | None = None
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    poked: asyncio.Event = field(default_factory=asyncio.Event)
    task: asyncio.Task[None] | None = None


class ClusteredJobManager(JobManager):
    """The jobs of one instance among several that share a store."""

    #: Seconds between two claim attempts when no notification arrives.
    POLL_S = 1.0
    #: Least seconds between two progress writes of one job.
    PROGRESS_WRITE_S = 0.25
    #: Seconds a follower waits for a notification before it reads the store anyway.
    FOLLOW_POLL_S = 1.0
    #: What JobManager.submit logs of where a new job waits.
    _QUEUED_IN = " in the shared store"

    def __init__(self, settings: Any, store: AsyncStore, **kwargs: Any) -> None:
        super().__init__(settings, store, **kwargs)
        if not getattr(store.sync, "shared", False):
            raise TypeError("a ClusteredJobManager needs a shared store (PostgreSQL)")
        self.shared: SharedJobStore = store.sync  # type: ignore[assignment]
        self.instance_id = self.shared.instance_id
        self.lease_s: float = float(getattr(settings, "lease_s", 30.0))
        self._wake = asyncio.Event()
        self._followers: dict[str, set[_Follower]] = {}
        self._waiters: dict[str, set[asyncio.Event]] = {}
        self._progress_due: set[str] = set()
        self.listening = asyncio.Event()

    # -- life cycle -----------------------------------------------------------------------------
    async def start(self) -> None:
        await super().start()
        self._tasks += [
            asyncio.create_task(self._listen(), name="store-listener"),
            asyncio.create_task(self._maintain(), name="leases"),
            asyncio.create_task(self._write_progress(), name="progress-writer"),
        ]
        log.info("instance %s shares its job store (lease %g s)", self.instance_id,
                 self.lease_s)

    async def _recover(self) -> None:
        """Jobs of instances that are gone: queued again, or interrupted (as on a restart)."""
        for job in await self.store.call(self.shared.recover_orphans,
                                         resume=self.settings.resume_on_restart,
                                         max_attempts=self.settings.max_attempts):
            if job.status == "queued":
                log.info("resuming job %s (was %s on an instance that is gone)", job.id,
                         job.was, extra={"job_id": job.id})
                self._wake.set()
            else:
                log.info("job %s %s", job.id, job.error, extra={"job_id": job.id})

    async def stop(self) -> None:
        """As one instance stops; then the jobs it held are given back at once."""
        await super().stop()
        for followers in list(self._followers.values()):
            for follower in list(followers):
                self._end_follower(follower)
        with contextlib.suppress(Exception):
            released = await self.store.call(self.shared.release_jobs)
            if released:
                log.info("released %d jobs to the other instances", len(released))

    # -- admission (JobManager.submit; what differs is where jobs wait) --------------------------
    async def _waiting_count(self) -> int:
        """max_queue bounds the jobs waiting in the whole store, whichever instance took them."""
        return await self.store.count_jobs(status="queued")

    async def _enqueue(self, record: JobRecord) -> None:
        """Write a new job to the store, unclaimed; the next free worker of any instance claims
        it (this instance's are woken)."""
        await self.store.add_job(record)
        self._wake.set()

    # -- claiming -------------------------------------------------------------------------------
    async def _next_job(self) -> LiveJob:
        """Claim the oldest unclaimed job of the store for a free worker of this instance."""
        while True:
            self._wake.clear()
            try:
                claim = await self.store.call(self.shared.claim_next, self.lease_s)
            except Exception:  # the store is away: try again, the jobs wait there
                log.exception("cannot claim a job")
                claim = None
            if claim is not None:
                live = LiveJob(claim.record, cancel_requested=claim.cancel_requested)
                self._live[claim.record.id] = live
                return live
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), self.POLL_S)

    async def _maintain(self) -> None:
        """Renew the leases of the jobs held here; notice cancel requests and lost claims;
        recover the jobs of instances that are gone."""
        while True:
            await asyncio.sleep(self.lease_s / 3.0)
            try:
                held = [job_id for job_id, live in self._live.items()
                        if live.record.status in ACTIVE_STATES]
                owned, cancel = await self.store.call(self.shared.renew_leases, held,
                                                      self.lease_s)
                for job_id in held:
                    live = self._live.get(job_id)
                    if live is None or live.record.status not in ACTIVE_STATES:
                        continue
                    if job_id not in owned:
                        # another instance took it over (this one was too slow to renew):
                        # stop it here; the store refuses this instance's writes to it now
                        log.warning("job %s: lease lost, stopping it on this instance", job_id,
                                    extra={"job_id": job_id})
                        self._stop_local(live)
                    elif job_id in cancel and not live.cancel_requested:
                        self._spawn_cancel(job_id)
                await self._recover()
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("lease renewal failed")

    @staticmethod
    def _stop_local(live: LiveJob) -> None:
        live.cancel_requested = True
        if live.slot is not None and live.slot.job_id == live.record.id:
            live.slot.request_stop()

    def _spawn_cancel(self, job_id: str) -> None:
        """Cancel a job held here at another instance's request (as a local DELETE)."""
        task = asyncio.create_task(JobManager.cancel(self, job_id), name=f"cancel-{job_id}")
        task.add_done_callback(lambda t: t.cancelled() or t.exception())

    # -- notifications --------------------------------------------------------------------------
    async def _listen(self) -> None:
        """LISTEN on the store's channel for as long as the instance runs (reconnecting)."""
        import psycopg

        while True:
            try:
                conn = await psycopg.AsyncConnection.connect(
                    self.shared.url, autocommit=True, **self.shared.connect_kwargs)
                async with conn:
                    await conn.execute(f"LISTEN {CHANNEL}")
                    self.listening.set()
                    self._wake.set()  # jobs may have been queued while nobody listened
                    for followers in self._followers.values():
                        for follower in followers:
                            follower.poked.set()
                    async for note in conn.notifies():
                        self._dispatch(note.payload)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self.listening.clear()
                log.warning("store notifications lost (%s); reconnecting", exc)
                await asyncio.sleep(1.0)

    def _dispatch(self, payload: str) -> None:
        try:
            note = json.loads(payload)
            job_id, event = str(note["id"]), str(note["event"])
        except (ValueError, KeyError, TypeError):
            return
        if event == "queued":
            self._wake.set()
        elif event == "cancel":
            live = self._live.get(job_id)
            if live is not None and not live.cancel_requested:
                self._spawn_cancel(job_id)
        for follower in self._followers.get(job_id, ()):
            follower.poked.set()
        for waiter in self._waiters.get(job_id, ()):
            waiter.set()

    # -- progress -------------------------------------------------------------------------------
    def _publish(self, live: LiveJob, kind: str) -> None:  # type: ignore[override]
        JobManager._publish(live, kind)
        if kind == "progress":
            self._progress_due.add(live.record.id)

    async def _write_progress(self) -> None:
        """Write the latest progress of the jobs running here to the store."""
        while True:
            await asyncio.sleep(self.PROGRESS_WRITE_S)
            due, self._progress_due = self._progress_due, set()
            for job_id in due:
                live = self._live.get(job_id)
                if live is None or live.record.status != "running" or live.progress is None:
                    continue
                try:
                    await self.store.call(self.shared.write_progress, job_id, live.progress)
                except asyncio.CancelledError:
                    raise
                except Exception:
                    log.exception("cannot record the progress of job %s", job_id)

    # -- queries and control --------------------------------------------------------------------
    async def get(self, job_id: str) -> tuple[JobRecord, dict[str, Any] | None]:
        record, progress = await super().get(job_id)
        for follower in self._followers.get(job_id, ()):
            if follower.baseline is None:  # what the subscriber is shown first
                follower.baseline = record
                follower.ready.set()
        return record, progress

    async def cancel(self, job_id: str) -> JobRecord:
        """Cancel a job wherever it runs; answers once it has stopped (as on one instance)."""
        if job_id in self._live:
            return await super().cancel(job_id)
        record = await self.store.get_job(job_id)
        if record is None:
            raise JobNotFoundError(job_id)
        if record.status not in ACTIVE_STATES:
            return record
        cancelled = await self.store.call(self.shared.cancel_waiting, job_id,
                                          "cancelled before it started")
        if cancelled is not None:
            self.metrics.job_finished("cancelled", None)
            log.info("job %s cancelled", job_id, extra={"job_id": job_id, "status": "cancelled"})
            return cancelled
        waiter = asyncio.Event()
        self._waiters.setdefault(job_id, set()).add(waiter)
        try:
            if await self.store.call(self.shared.request_cancel, job_id):
                log.info("job %s: cancel asked of the instance that runs it", job_id,
                         extra={"job_id": job_id})
            deadline = time.monotonic() + self.settings.cancel_grace_s + 5.0
            while time.monotonic() < deadline:
                summary = await self.store.call(self.shared.get_summary, job_id)
                if summary is None or summary.status in FINAL_STATES:
                    break
                waiter.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(waiter.wait(), 0.5)
        finally:
            self._waiters[job_id].discard(waiter)
            if not self._waiters[job_id]:
                del self._waiters[job_id]
        final = await self.store.get_job(job_id)
        if final is None:
            raise JobNotFoundError(job_id)
        return final

    async def purge(self, job_id: str) -> None:
        record = await self.store.get_job(job_id)
        if record is not None and record.status in ACTIVE_STATES:
            raise ConflictError(f"job {job_id} is {record.status}: cancel it first (DELETE "
                                "without purge), then purge it")
        await super().purge(job_id)

    # -- following jobs that run elsewhere ------------------------------------------------------
    def subscribe(self, job_id: str) -> asyncio.Queue[JobEvent] | None:
        queue = super().subscribe(job_id)
        if queue is not None:
            return queue
        # not active here: it may wait or run on another instance, or be finished; the
        # follower reads the store (and ends at once for a finished job)
        follower = _Follower(job_id, asyncio.Queue(maxsize=256))
        self._followers.setdefault(job_id, set()).add(follower)
        follower.task = asyncio.create_task(self._follow(follower), name=f"follow-{job_id}")
        return follower.queue

    def unsubscribe(self, job_id: str, queue: asyncio.Queue[JobEvent]) -> None:
        super().unsubscribe(job_id, queue)
        for follower in list(self._followers.get(job_id, ())):
            if follower.queue is queue:
                self._drop_follower(follower)

    def _drop_follower(self, follower: _Follower) -> None:
        followers = self._followers.get(follower.job_id)
        if followers is not None:
            followers.discard(follower)
            if not followers:
                del self._followers[follower.job_id]
        if follower.task is not None and follower.task is not asyncio.current_task():
            follower.task.cancel()

    def _end_follower(self, follower: _Follower) -> None:
        record = follower.baseline
        if record is not None:
            self._put(follower.queue, JobEvent("end", record, record.progress))
        self._drop_follower(follower)

    @staticmethod
    def _put(queue: asyncio.Queue[JobEvent], event: JobEvent) -> None:
        if event.kind == "end":
            while queue.full():  # the end must arrive; stale progress may go
                queue.get_nowait()
        with contextlib.suppress(asyncio.QueueFull):
            queue.put_nowait(event)

    async def _follow(self, follower: _Follower) -> None:
        """Turn the store's changes of one job into the events a local run would give."""
        try:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(follower.ready.wait(), 10.0)
            last = follower.baseline
            if last is None:
                last = await self.store.call(self.shared.get_summary, follower.job_id)
                follower.baseline = last
            while last is not None and last.status not in FINAL_STATES:
                follower.poked.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(follower.poked.wait(), self.FOLLOW_POLL_S)
                now = await self.store.call(self.shared.get_summary, follower.job_id)
                if now is None:  # purged meanwhile
                    break
                if now.progress != last.progress and now.progress \
                        and "generation" in now.progress:
                    self._put(follower.queue, JobEvent("progress", now, now.progress))
                if now.status != last.status and now.status not in FINAL_STATES:
                    self._put(follower.queue, JobEvent("status", now, now.progress))
                last = follower.baseline = now
            if last is not None:
                self._put(follower.queue, JobEvent("end", last, last.progress))
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("following job %s failed", follower.job_id)
            if follower.baseline is not None:
                self._put(follower.queue, JobEvent("end", follower.baseline,
                                                   follower.baseline.progress))
        finally:
            self._drop_follower(follower)
