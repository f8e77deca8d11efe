"""Request and response models of the HTTP API (SPEC §6). The POST /plan body is the library's
:class:`~gcs_planner.scenario.Scenario` itself (see api/routers/plans.py)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from api.records import JobState
from gcs_planner.errors import LinkError
from gcs_planner.mavlink.link import parse_endpoint
from gcs_planner.result import Progress, ResultDocument, headline

MissionFormat = Literal["items", "qgc", "wpl", "geojson", "kml"]

if TYPE_CHECKING:
    from api.records import JobRecord, UploadRecord


def timestamp(value: float | None) -> datetime | None:
    return datetime.fromtimestamp(value, tz=UTC) if value is not None else None


class JobLinks(BaseModel):
    """Where to follow, export, upload and list the uploads of the job."""

    self: str = Field(description="GET: the job (this document).")
    events: str = Field(description="GET: the job's Server-Sent Events.")
    mission: str = Field(description="GET: the mission export (?format=).")
    upload: str = Field(description="POST: upload the mission.")
    uploads: str = Field(description="GET: the job's uploads.")


def job_links(job_id: str) -> JobLinks:
    base = f"/plan/{job_id}"
    return JobLinks(self=base, events=f"{base}/events", mission=f"{base}/mission",
                    upload=f"{base}/upload", uploads=f"{base}/uploads")


class JobSummary(BaseModel):
    """A job without its result document."""

    id: str = Field(description="The job's id.")
    status: JobState = Field(description="queued, running (active); succeeded, failed, "
                             "interrupted, cancelled (final).")
    scenario: str = Field(description="The scenario's name.")
    created_at: datetime = Field(description="When the job was submitted (UTC).")
    started_at: datetime | None = Field(None, description="When a worker last started it.")
    finished_at: datetime | None = Field(None, description="When it reached a final state.")
    attempts: int = Field(0, description="Times a worker started the job (restarts count).")
    progress: Progress | None = Field(None, description="The planner's last report: "
                                      "generation of generations, the best path so far.")
    error: str | None = Field(None, description="Why the job failed, was interrupted or "
                              "cancelled (one line).")
    has_result: bool = Field(False, description="A result document is available.")
    flyable: bool | None = Field(None, description="The result's path may be flown (SPEC §3: "
                                 "success and the dense check of every clearance); null: no "
                                 "result, or not assessed.")
    unflyable_reason: str | None = Field(None, description="Why not: the headline of the "
                                         "result's unflyable_reasons (which zone, which "
                                         "clearance, where).")
    links: JobLinks = Field(description="URLs of the job's other resources.")

    @classmethod
    def of(cls, record: JobRecord, progress: dict[str, Any] | None = None) -> JobSummary:
        """The one mapping of a stored job (and its live progress, when newer) to the API."""
        report = progress if progress is not None else record.progress
        return cls(
            id=record.id, status=record.status,
            scenario=record.scenario_name, created_at=timestamp(record.created_at),
            started_at=timestamp(record.started_at), finished_at=timestamp(record.finished_at),
            attempts=record.attempts,
            progress=Progress.model_validate(report) if report and "generation" in report
            else None,
            error=record.error, has_result=record.has_result or record.result is not None,
            **_flyability(record),
            links=job_links(record.id),
        )


def _flyability(record: JobRecord) -> dict[str, Any]:
    """flyable and the headline reason (gcs_planner.result.headline's words; null unless
    the result is not flyable), from the result when it is loaded, else from the store's
    summary columns."""
    if record.result is not None:
        flyable = record.result.get("flyable")
        reasons = record.result.get("unflyable_reasons") or []
    else:
        flyable = record.flyable
        reasons = [record.unflyable_reason] if record.unflyable_reason else []
    return {"flyable": flyable,
            "unflyable_reason": headline(flyable, reasons) if flyable is False else None}


class JobStatus(JobSummary):
    """A job; ``result`` once it has one (succeeded, or cancelled after some generations)."""

    result: ResultDocument | None = Field(None, description="The result (SPEC §3).")


class JobList(BaseModel):
    jobs: list[JobSummary] = Field(description="Jobs, newest first.")
    total: int = Field(description="Jobs that match the filter, in all pages.")
    limit: int = Field(description="Page size asked for.")
    offset: int = Field(description="Jobs skipped before this page.")


class UploadRequest(BaseModel):
    """Where to upload the job's mission (SPEC §5 connection string) and how."""

    model_config = ConfigDict(extra="forbid")

    endpoint: str = Field(
        max_length=300, examples=["udpout:127.0.0.1:14550"],
        description="pymavlink connection string SCHEME:HOST:PORT (udpout, udpin, udp, tcp, "
        "tcpin) or a serial device /dev/NAME:BAUD; the host (or the device's exact path) must "
        "be in the service's allow-list (GCS_UPLOAD_ALLOW).",
    )
    verify: bool = Field(True, description="Read the mission back and compare every item.")
    timeout_s: float | None = Field(
        None, gt=0, le=30, description="First resend timeout, seconds, before the round trip "
        "is measured (default: the service's GCS_UPLOAD_TIMEOUT_S).",
    )
    autopilot: Literal["ardupilot", "px4"] | None = Field(
        None, description="Mission flavour (default: the scenario's mission.autopilot).")
    altitude_frame: Literal["amsl", "relative", "terrain"] | None = Field(
        None, description="Altitude frame (default: the scenario's mission.altitude_frame).")
    end: Literal["rtl", "land", "none"] | None = Field(
        None, description="What the mission ends with (default: the scenario's mission.end).")
    on_failure: Literal["restore", "clear", "leave"] = Field(
        "restore", description="What a vehicle left with part of the new mission gets: its "
        "previous mission back (downloaded before the upload), an empty one, or nothing.")
    max_home_distance_m: float | None = Field(
        None, ge=0, le=100000, description="Refuse when the vehicle's home is farther than this "
        "from the planned start, metres (default 25).")
    force_home: bool = Field(False, description="Upload even when the vehicle's home is far "
                             "from the planned start.")
    stall_timeout_s: float | None = Field(
        None, gt=0, le=120, description="Give up when the vehicle says nothing for this long, "
        "seconds (default 10; also the wait for its first heartbeat).")
    force: bool = Field(False, description="Upload even a result that is not flyable (SPEC §3) "
                        "or whose scenario gives no geo origin; without it such an upload is "
                        "refused with 409 naming what fails. The record keeps `forced`.")

    @field_validator("endpoint")
    @classmethod
    def _parse(cls, value: str) -> str:
        try:
            parse_endpoint(value)
        except LinkError as exc:
            raise ValueError(str(exc)) from None
        return value


class UploadResult(BaseModel):
    """One upload as recorded: the vehicle's final MISSION_ACK, the read-back, the item count."""

    id: str = Field(description="The upload's id.")
    job_id: str = Field(description="The job whose mission was uploaded.")
    created_at: datetime = Field(description="When the upload finished (UTC).")
    endpoint: str = Field(description="Where it went.")
    verify: bool = Field(description="A read-back was asked for.")
    status: Literal["succeeded", "failed"] = Field(description="succeeded: accepted (and "
                                                   "verified when asked).")
    ack: str | None = Field(None, description="MAV_MISSION_RESULT name of the final ACK.")
    verified: bool | None = Field(None, description="Read-back matched (null: not asked).")
    items: int = Field(description="Mission items sent.")
    partial: bool = Field(False, description="The vehicle may now hold part of a mission.")
    error: str | None = Field(None, description="Why it failed (one line).")
    elapsed_s: float = Field(description="Wall time of the transfer, seconds.")
    forced: bool = Field(False, description="Sent on request (`force`) although the result "
                         "was not flyable or had no geo origin.")
    forced_reasons: list[str] = Field(default_factory=list, description="What was not "
                                      "flyable then (empty unless forced).")

    @classmethod
    def of(cls, record: UploadRecord) -> UploadResult:
        """The one mapping of a stored upload to the API."""
        values = {f: getattr(record, f) for f in cls.model_fields}
        values["created_at"] = timestamp(record.created_at)
        return cls.model_validate(values)


class UploadList(BaseModel):
    uploads: list[UploadResult] = Field(description="Oldest first.")


class Health(BaseModel):
    status: Literal["ok", "starting", "stopping"] = Field(description="ok: taking jobs.")
    version: str = Field(description="The service's version.")
    workers: int = Field(description="Planner worker processes.")
    running: int = Field(description="Jobs being planned now.")
    queued: int = Field(description="Jobs waiting for a worker.")
    max_queue: int = Field(description="Jobs that may wait (GCS_MAX_QUEUE).")
    uptime_s: float = Field(description="Seconds since the service started.")
