"""Mission upload from the service: the endpoint allow-list, and uploads as operations (an id at
once, progress while the library's uploader runs on a thread, never on the event loop, one at a
time per endpoint; every outcome recorded)."""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, Field

from api.errors import JobNotReadyError, UploadFailedError
from api.metrics import ServiceMetrics
from api.models import UploadRequest, UploadResult
from api.settings import Settings
from api.store import AsyncStore, JobRecord, UploadRecord
from gcs_planner.errors import EndpointNotAllowed, GcsPlannerError, LinkError, TransferError
from gcs_planner.mavlink.link import parse_endpoint
from gcs_planner.mavlink.transfer import TransferProgress

log = logging.getLogger("gcs_planner.service")


def endpoint_allowed(endpoint: str, allow: list[str]) -> bool:
    """True when the endpoint's host (or host:port) matches an allow-list entry: a host name
    (exact, case-insensitive, never resolved), an address, ``host:port``, or a CIDR network.
    A serial device (a telemetry radio) only when the list names that device exactly."""
    try:
        parsed = parse_endpoint(endpoint)
    except LinkError:
        return False
    if parsed.is_serial:
        return any(entry.strip() == parsed.device for entry in allow)
    host, port = parsed.host.lower(), parsed.port
    try:
        address: ipaddress.IPv4Address | ipaddress.IPv6Address | None = ipaddress.ip_address(host)
    except ValueError:
        address = None
    for entry in allow:
        entry = entry.strip().lower()
        if not entry:
            continue
        entry_host, entry_port = entry, None
        if entry.count(":") == 1 or (entry.startswith("[") and "]:" in entry):
            entry_host, _, port_text = entry.rpartition(":")
            entry_host = entry_host.strip("[]")
            entry_port = int(port_text) if port_text.isdigit() else -1
        if entry_port is not None and entry_port != port:
            continue
        if address is not None and "/" in entry_host:
            try:
                if address in ipaddress.ip_network(entry_host, strict=False):
                    return True
            except ValueError:
                continue
        elif address is not None:
            try:
                if address == ipaddress.ip_address(entry_host):
                    return True
            except ValueError:
                continue
        elif entry_host == host:
            return True
    return False


class UploadProgress(BaseModel):
    """Where a running upload is: the operation (``backup``: the vehicle's mission downloaded
    first, ``upload``, ``verify``, ``verify restore`` ...), its step, items done of total."""

    operation: str = Field(description="backup, upload, verify, ... (see docs/mission.md).")
    step: str = Field(description="The operation's step (send_items, request_items, ...).")
    done: int = Field(description="Items moved so far.")
    total: int = Field(description="Items of the operation.")


class UploadStatus(BaseModel):
    """An upload as an operation: running (with its progress), then succeeded or failed with
    the outcome recorded as in GET /plan/{id}/uploads."""

    id: str = Field(description="The upload's id (GET /plan/{job_id}/uploads/{id}).")
    job_id: str = Field(description="The job whose mission it is.")
    endpoint: str = Field(description="Where it goes.")
    status: Literal["running", "succeeded", "failed"] = Field(
        description="running until the vehicle has the mission (or has refused it).")
    progress: UploadProgress | None = Field(None, description="The last step reported.")
    upload: UploadResult | None = Field(None, description="The recorded outcome, once done.")


@dataclass
class LiveUpload:
    """An upload this process is running (or ran: kept until a later one replaces it)."""

    id: str
    job_id: str
    endpoint: str
    progress: TransferProgress | None = None
    record: UploadRecord | None = None
    subscribers: set[asyncio.Queue[UploadStatus]] = field(default_factory=set)
    task: asyncio.Task[None] | None = None

    def status(self) -> UploadStatus:
        record = self.record
        progress = None if self.progress is None else UploadProgress(
            operation=self.progress.operation, step=self.progress.step,
            done=self.progress.done, total=self.progress.total)
        return UploadStatus(id=self.id, job_id=self.job_id, endpoint=self.endpoint,
                            status="running" if record is None else record.status,
                            progress=progress,
                            upload=None if record is None else UploadResult.of(record))


class Uploader:
    """Runs uploads for the service as operations: :meth:`start` checks what can be checked at
    once (the allow-list, a result, flyability, the mission) and answers with an id; the
    transfer runs on a thread, one at a time per endpoint, its progress published to
    subscribers, its outcome recorded whether it succeeds or not."""

    #: Finished uploads kept in memory for GET and SSE (older ones are read from the store).
    KEEP_FINISHED = 256

    def __init__(self, settings: Settings, store: AsyncStore, *, concurrency: int = 4,
                 metrics: ServiceMetrics | None = None) -> None:
        self.settings = settings
        self.store = store
        self.metrics = metrics
        self._locks: dict[str, asyncio.Lock] = {}
        self._slots = asyncio.Semaphore(concurrency)
        self._live: OrderedDict[str, LiveUpload] = OrderedDict()

    def check(self, endpoint: str) -> None:
        if not endpoint_allowed(endpoint, self.settings.upload_allow):
            raise EndpointNotAllowed(
                f"uploads to {endpoint} are not allowed by this service (GCS_UPLOAD_ALLOW is "
                f"{','.join(self.settings.upload_allow) or 'empty'})"
            )

    async def start(self, job: JobRecord, request: UploadRequest) -> LiveUpload:
        """Check and start an upload of the job's mission; the outcome is recorded when it
        ends. Raises at once (nothing sent, nothing recorded) for an endpoint not allowed, a
        job without a result, a result that is not flyable unless forced, a mission that
        cannot be built."""
        self.check(request.endpoint)
        if job.result is None:
            raise JobNotReadyError(f"job {job.id} is {job.status} and has no result to upload")
        from gcs_planner.flyability import check_upload
        from gcs_planner.mission import build_mission
        from gcs_planner.result import PlanResult

        result = await asyncio.to_thread(
            lambda: PlanResult.from_dict(job.result, terrain_files=self.settings.terrain_files))
        # SPEC §6: refused (NotFlyable, 409) unless forced; nothing is sent or recorded then
        forced = await asyncio.to_thread(check_upload, result, force=request.force)
        mission = await asyncio.to_thread(
            build_mission, result, autopilot=request.autopilot,
            altitude_frame=request.altitude_frame, end=request.end)
        live = LiveUpload(id=uuid.uuid4().hex, job_id=job.id, endpoint=request.endpoint)
        self._live[live.id] = live
        while len(self._live) > self.KEEP_FINISHED:
            oldest = next(iter(self._live.values()))
            if oldest.record is None:
                break
            self._live.popitem(last=False)
        live.task = asyncio.create_task(self._transfer(live, job, request, mission, forced))
        return live

    async def upload(self, job: JobRecord, request: UploadRequest) -> UploadRecord:
        """Start an upload and wait for its outcome (raises UploadFailedError when it failed)."""
        live = await self.start(job, request)
        assert live.task is not None
        await live.task
        assert live.record is not None
        if live.record.status != "succeeded":
            raise UploadFailedError(upload_document(live.record),
                                    TransferError(live.record.error or "the upload failed"))
        return live.record

    def get(self, upload_id: str) -> LiveUpload | None:
        return self._live.get(upload_id)

    def subscribe(self, live: LiveUpload) -> asyncio.Queue[UploadStatus]:
        queue: asyncio.Queue[UploadStatus] = asyncio.Queue(maxsize=256)
        live.subscribers.add(queue)
        return queue

    def unsubscribe(self, live: LiveUpload, queue: asyncio.Queue[UploadStatus]) -> None:
        live.subscribers.discard(queue)

    def _publish(self, live: LiveUpload) -> None:
        status = live.status()
        for queue in list(live.subscribers):
            with contextlib.suppress(asyncio.QueueFull):   # a slow reader skips a step
                queue.put_nowait(status)

    async def _transfer(self, live: LiveUpload, job: JobRecord, request: UploadRequest,
                        mission: Any, forced: list[str]) -> None:
        loop = asyncio.get_running_loop()

        def progress(report: TransferProgress) -> None:   # on the transfer's thread
            def publish() -> None:
                live.progress = report
                self._publish(live)
            loop.call_soon_threadsafe(publish)

        key = parse_endpoint(request.endpoint).key  # one transfer at a time per peer
        lock = self._locks.setdefault(key, asyncio.Lock())
        started = time.monotonic()
        error: GcsPlannerError | None = None
        outcome: Any = None
        async with self._slots, lock:
            try:
                outcome = await asyncio.to_thread(self._run, request, mission, progress)
            except GcsPlannerError as exc:
                error = exc
            except Exception as exc:   # recorded, never lost with the task
                log.exception("upload %s crashed", live.id)
                error = TransferError(f"the upload crashed: {exc}")
        record = UploadRecord(
            id=live.id, job_id=job.id, created_at=time.time(),
            endpoint=request.endpoint, verify=request.verify,
            status="succeeded" if error is None else "failed",
            elapsed_s=round(time.monotonic() - started, 3),
            forced=bool(forced), forced_reasons=forced,
            **{"items": len(mission.items),
               **(_outcome_fields(outcome, request) if error is None
                  else _error_fields(error, request))},
        )
        await self.store.add_upload(record)
        live.record = record
        self._publish(live)
        if self.metrics is not None:
            self.metrics.upload(record.status, record.ack)
        log.info("upload %s to %s %s", record.id, record.endpoint, record.status,
                 extra={"job_id": job.id, "status": record.status, "ack": record.ack,
                        "duration_s": record.elapsed_s})

    def _run(self, request: UploadRequest, mission: Any,
             progress: Callable[[TransferProgress], None]) -> Any:
        from gcs_planner.mavlink import upload_mission
        from gcs_planner.mavlink.client import MAX_HOME_DISTANCE_M

        limit = request.max_home_distance_m
        return upload_mission(
            request.endpoint, mission, verify=request.verify, on_failure=request.on_failure,
            force_home=request.force_home, progress=progress,
            max_home_distance_m=MAX_HOME_DISTANCE_M if limit is None else limit,
            timeout_s=request.timeout_s or self.settings.upload_timeout_s,
            stall_timeout_s=request.stall_timeout_s)


def _outcome_fields(outcome: Any, request: UploadRequest) -> dict[str, Any]:
    ack = getattr(outcome, "result", None)
    verified = getattr(outcome, "verified", None)
    fields: dict[str, Any] = {
        "ack": str(ack) if ack is not None else "MAV_MISSION_ACCEPTED",
        "verified": bool(verified) if request.verify else None,
        "partial": False,
    }
    if isinstance(getattr(outcome, "item_count", None), int):
        fields["items"] = outcome.item_count
    return fields


def _error_fields(error: GcsPlannerError | None, request: UploadRequest) -> dict[str, Any]:
    verified = False if request.verify else None
    if isinstance(error, TransferError):
        return {"ack": error.result, "partial": error.partial, "error": str(error),
                "verified": verified}
    return {"error": str(error), "partial": False, "verified": verified}


def upload_document(record: UploadRecord) -> dict[str, Any]:
    """A stored upload as the API's JSON."""
    return UploadResult.of(record).model_dump(mode="json")
