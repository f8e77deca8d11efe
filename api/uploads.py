"""Mission upload from the service: the endpoint allow-list, and the library's uploader run on a
thread (never on the event loop), one upload at a time per endpoint, every outcome recorded."""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import time
import uuid
from typing import Any

from api.errors import JobNotReadyError, UploadFailedError
from api.metrics import ServiceMetrics
from api.models import UploadRequest, UploadResult
from api.settings import Settings
from api.store import AsyncStore, JobRecord, UploadRecord
from gcs_planner.errors import EndpointNotAllowed, GcsPlannerError, LinkError, TransferError
from gcs_planner.mavlink.link import parse_endpoint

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


class Uploader:
    """Runs uploads for the service."""

    def __init__(self, settings: Settings, store: AsyncStore, *, concurrency: int = 4,
                 metrics: ServiceMetrics | None = None) -> None:
        self.settings = settings
        self.store = store
        self.metrics = metrics
        self._locks: dict[str, asyncio.Lock] = {}
        self._slots = asyncio.Semaphore(concurrency)

    def check(self, endpoint: str) -> None:
        if not endpoint_allowed(endpoint, self.settings.upload_allow):
            raise EndpointNotAllowed(
                f"uploads to {endpoint} are not allowed by this service (GCS_UPLOAD_ALLOW is "
                f"{','.join(self.settings.upload_allow) or 'empty'})"
            )

    async def upload(self, job: JobRecord, request: UploadRequest) -> UploadRecord:
        """Upload the job's mission; the outcome is recorded whether it succeeds or not."""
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
        mission = await asyncio.to_thread(build_mission, result)
        key = parse_endpoint(request.endpoint).key  # one transfer at a time per peer
        lock = self._locks.setdefault(key, asyncio.Lock())
        started = time.monotonic()
        async with self._slots, lock:
            try:
                outcome = await asyncio.to_thread(self._run, request, mission)
                error: GcsPlannerError | None = None
            except GcsPlannerError as exc:
                outcome, error = None, exc
        record = UploadRecord(
            id=uuid.uuid4().hex, job_id=job.id, created_at=time.time(),
            endpoint=request.endpoint, verify=request.verify,
            status="succeeded" if error is None else "failed",
            elapsed_s=round(time.monotonic() - started, 3),
            forced=bool(forced), forced_reasons=forced,
            **{"items": len(mission.items),
               **(_outcome_fields(outcome, request) if outcome is not None
                  else _error_fields(error, request))},
        )
        await self.store.add_upload(record)
        if self.metrics is not None:
            self.metrics.upload(record.status, record.ack)
        log.info("upload %s to %s %s", record.id, record.endpoint, record.status,
                 extra={"job_id": job.id, "status": record.status, "ack": record.ack,
                        "duration_s": record.elapsed_s})
        if error is not None:
            raise UploadFailedError(upload_document(record), error)
        return record

    def _run(self, request: UploadRequest, mission: Any) -> Any:
        from gcs_planner.mavlink import upload_mission

        return upload_mission(
            request.endpoint, mission, verify=request.verify,
            timeout_s=request.timeout_s or self.settings.upload_timeout_s,
        )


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
