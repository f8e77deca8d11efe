"""What the job store keeps: the job states, and the records of jobs, uploads and
idempotency keys, shared by every store (api/store.py, api/store_postgres.py) and by the API's
models, which import nothing else of the store."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from gcs_planner.errors import GcsPlannerError

#: Job states (SPEC §6): the one list of them. ``queued`` and ``running`` are active.
JobState = Literal["queued", "running", "succeeded", "failed", "interrupted", "cancelled"]
STATES: tuple[str, ...] = get_args(JobState)
ACTIVE_STATES: tuple[str, ...] = STATES[:2]
FINAL_STATES: tuple[str, ...] = STATES[2:]


class StoreError(GcsPlannerError):
    """The job store could not be opened or used."""


@dataclass(frozen=True)
class JobRecord:
    id: str
    status: str
    created_at: float
    scenario: dict[str, Any] = field(default_factory=dict)
    scenario_name: str = ""
    updated_at: float = 0.0
    started_at: float | None = None
    finished_at: float | None = None
    attempts: int = 0
    progress: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    error: str | None = None
    has_result: bool = False
    #: the result's flyable and its headline reason, for summaries read without the result
    flyable: bool | None = None
    unflyable_reason: str | None = None


@dataclass(frozen=True)
class UploadRecord:
    id: str
    job_id: str
    created_at: float
    endpoint: str
    verify: bool
    status: str  # "succeeded" | "failed"
    ack: str | None = None
    verified: bool | None = None
    items: int = 0
    partial: bool = False
    error: str | None = None
    elapsed_s: float = 0.0
    #: sent although the result was not flyable (SPEC §6: only on request), and why not
    forced: bool = False
    forced_reasons: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class IdempotencyRecord:
    """An Idempotency-Key seen in ``scope`` (``plan``, or ``upload:JOB``): the request body's
    ``fingerprint`` and, once the request has run, the ``resource`` it made (a job or upload
    id; None while it runs)."""

    scope: str
    key: str
    fingerprint: str
    created_at: float
    resource: str | None = None
    status: int | None = None  # the HTTP status the request was answered with
