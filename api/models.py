"""Request and response models of the HTTP API (SPEC §6). The POST /plan body is the library's
:class:`~gcs_planner.scenario.Scenario` itself (see api/routers/plans.py)."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

JobStatusName = Literal["queued", "running", "succeeded", "failed", "interrupted", "cancelled"]
MissionFormat = Literal["items", "qgc", "wpl", "geojson", "kml"]

#: ``scheme:host:port`` of SPEC §5; host may be a name, IPv4, or [IPv6].
ENDPOINT_PATTERN = r"^(udpout|udpin|udp|tcp):(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):[0-9]{1,5}$"


def timestamp(value: float | None) -> datetime | None:
    return datetime.fromtimestamp(value, tz=UTC) if value is not None else None


class ProgressInfo(BaseModel):
    """The planner's last report: generation of generations and the best path so far."""

    generation: int = Field(description="Generations done (1-based).")
    generations: int = Field(description="Generations the run will do at most.")
    metrics: dict[str, float] = Field(description="Global metrics of the best path so far.")
    success: bool
    feasible: bool
    elapsed_s: float


class PlanResultDocument(BaseModel):
    """The planning result, SPEC §3 JSON (version 1), including ``input``: the scenario."""

    model_config = ConfigDict(extra="allow")

    version: int
    scenario: str
    algorithm: str
    seed: int
    parameters: dict[str, int]
    success: bool
    feasible: bool
    path: list[list[float]]
    fixed_points: list[list[float]]
    metrics: dict[str, float]
    convergence: dict[str, int | None]
    history: list[dict[str, float]]
    elapsed_s: float
    stopped_early: bool = False
    input: dict[str, Any]


class JobLinks(BaseModel):
    self: str
    events: str
    mission: str
    upload: str
    uploads: str


class JobSummary(BaseModel):
    """A job without its result document."""

    id: str
    status: JobStatusName
    scenario: str = Field(description="The scenario's name.")
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    attempts: int = Field(0, description="Times a worker started the job (restarts count).")
    progress: ProgressInfo | None = None
    error: str | None = None
    has_result: bool = False
    links: JobLinks


class JobStatus(JobSummary):
    """A job; ``result`` once it has one (succeeded, or cancelled after some generations)."""

    result: PlanResultDocument | None = None


class JobList(BaseModel):
    jobs: list[JobSummary]
    total: int
    limit: int
    offset: int


class UploadRequest(BaseModel):
    """Where to upload the job's mission (SPEC §5 connection string) and how."""

    model_config = ConfigDict(extra="forbid")

    endpoint: str = Field(
        pattern=ENDPOINT_PATTERN, max_length=300, examples=["udpout:127.0.0.1:14550"],
        description="pymavlink connection string udpout:|udpin:|udp:|tcp:HOST:PORT.",
    )
    verify: bool = Field(True, description="Read the mission back and compare every item.")
    timeout_s: float | None = Field(
        None, gt=0, le=30, description="Per-message timeout (default: the service's setting)."
    )
    retries: int | None = Field(None, ge=0, le=20)

    @field_validator("endpoint")
    @classmethod
    def _port(cls, value: str) -> str:
        port = int(value.rsplit(":", 1)[1])
        if not 1 <= port <= 65535:
            raise ValueError(f"port {port} is not in 1..65535")
        return value


class UploadResult(BaseModel):
    """One upload as recorded: the vehicle's final MISSION_ACK, the read-back, the item count."""

    id: str
    job_id: str
    created_at: datetime
    endpoint: str
    verify: bool
    status: Literal["succeeded", "failed"]
    ack: str | None = Field(None, description="MAV_MISSION_RESULT name of the final ACK.")
    verified: bool | None = Field(None, description="Read-back matched (None: not asked).")
    items: int = Field(description="Mission items sent.")
    partial: bool = Field(False, description="The vehicle may now hold part of a mission.")
    error: str | None = None
    elapsed_s: float


class UploadList(BaseModel):
    uploads: list[UploadResult]


class Health(BaseModel):
    status: Literal["ok", "starting", "stopping"]
    version: str
    workers: int
    running: int
    queued: int
    max_queue: int
    uptime_s: float


class ErrorMessage(BaseModel):
    detail: str


class FieldIssue(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class FieldErrors(BaseModel):
    """422 / 413: what is wrong, ``loc`` naming the field (``["body", "planner", "waypoints"]``)."""

    detail: list[FieldIssue]


def endpoint_host_port(endpoint: str) -> tuple[str, str, int]:
    """``udpout:127.0.0.1:14550`` -> ("udpout", "127.0.0.1", 14550)."""
    match = re.match(ENDPOINT_PATTERN, endpoint)
    if match is None:
        raise ValueError(f"{endpoint!r} is not scheme:host:port")
    scheme = match.group(1)
    host = match.group(2).strip("[]")
    return scheme, host, int(endpoint.rsplit(":", 1)[1])
