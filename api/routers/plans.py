"""SPEC §6: jobs, their progress (JSON and Server-Sent Events), mission exports and uploads."""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request, Response
from sse_starlette import EventSourceResponse, ServerSentEvent

from api.deps import ManagerDep, SettingsDep, StoreDep, UploaderDep
from api.errors import FieldError, JobNotFoundError, JobNotReadyError
from api.models import (
    ErrorMessage,
    FieldErrors,
    JobList,
    JobState,
    JobStatus,
    JobSummary,
    MissionFormat,
    UploadList,
    UploadRequest,
    UploadResult,
)
from api.settings import Settings
from api.store import JobRecord
from gcs_planner.errors import ScenarioError
from gcs_planner.result import Progress
from gcs_planner.scenario import Scenario, check_vias
from gcs_planner.terrain import terrain_from_spec

log = logging.getLogger("gcs_planner.service")

router = APIRouter(tags=["plans"])

JobId = Annotated[str, Path(description="The job's id, as POST /plan answered it.",
                             max_length=64)]

_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorMessage, "description": "No job with this id."},
}
_AUTH: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorMessage, "description": "The service needs an API key."},
}
_INVALID: dict[int | str, dict[str, Any]] = {
    422: {"model": FieldErrors, "description": "Invalid input; `loc` names the field."},
}
_TOO_LARGE: dict[int | str, dict[str, Any]] = {
    413: {"model": FieldErrors, "description": "The request body is larger than the cap."},
}

#: POST /plan takes the library's Scenario (SPEC §1); it is validated by Scenario.from_dict so
#: that errors name the field the way the CLI does, and the service's caps apply on top.
_SCENARIO_BODY = {
    "requestBody": {
        "required": True,
        "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/Scenario"},
            "examples": {"small": {"summary": "Two threats, 10 generations", "value": {
                "name": "example", "bounds": {"x": [0, 10], "y": [0, 10]},
                "start": [0.5, 0.5], "goal": [9.6, 9.6],
                "missiles": [{"at": [4.0, 5.0]}], "radars": [{"at": [4.0, 5.0]}],
                "planner": {"waypoints": 7, "population": 10, "generations": 10, "seed": 1},
            }}},
        }},
        "description": "A scenario, SPEC §1 (version 1).",
    }
}


# -- helpers ---------------------------------------------------------------------------------------
def status_of(record: JobRecord, progress: dict[str, Any] | None) -> JobStatus:
    """The job with its result document (when it has one)."""
    return JobStatus(**dict(JobSummary.of(record, progress)), result=record.result)


def parse_scenario(raw: bytes, settings: Settings) -> Scenario:
    """The request body as a Scenario within the service's caps, or FieldError / ScenarioError."""
    try:
        data = json.loads(raw)
    except (ValueError, RecursionError) as exc:
        raise FieldError(["body"], f"not valid JSON: {exc}", kind="json_invalid") from None
    try:
        scenario = Scenario.from_dict(data)
    except ScenarioError:
        raise
    except (ValueError, TypeError, ArithmeticError, RecursionError) as exc:
        raise FieldError(["body"], f"invalid scenario: {exc}") from None
    caps = (
        (("planner", "waypoints"), scenario.planner.waypoints, settings.max_waypoints),
        (("planner", "population"), scenario.planner.population, settings.max_population),
        (("planner", "generations"), scenario.planner.generations, settings.max_generations),
        (("planner", "dividing_points"), scenario.planner.dividing_points,
         settings.max_dividing_points),
        (("missiles",), len(scenario.missiles), settings.max_threats),
        (("radars",), len(scenario.radars), settings.max_threats),
        (("vias",), len(scenario.vias), settings.max_vias),
    )
    for loc, value, cap in caps:
        if value > cap:
            raise FieldError(["body", *loc], f"{value} is above this service's limit of {cap}",
                             kind="less_than_equal")
    # what the validator cannot check without the terrain's heights, before any job runs
    check_vias(scenario, terrain_from_spec(scenario.terrain))
    return scenario


async def _job(manager: ManagerDep, job_id: str) -> tuple[JobRecord, dict[str, Any] | None]:
    return await manager.get(job_id)


# -- jobs ------------------------------------------------------------------------------------------
@router.post(
    "/plan", status_code=202, operation_id="submit_plan", response_model=JobStatus,
    summary="Submit a scenario",
    openapi_extra=_SCENARIO_BODY,
    responses={
        202: {"description": "Accepted; the job is queued. `Location` is its URL.",
              "headers": {"Location": {"schema": {"type": "string"}}},
              "links": {
                  name: {"operationId": op, "parameters": {"job_id": "$response.body#/id"}}
                  for name, op in (("GetJob", "get_plan"), ("FollowJob", "plan_events"),
                                   ("ExportMission", "plan_mission"),
                                   ("UploadMission", "upload_plan"),
                                   ("ListUploads", "plan_uploads"), ("CancelJob", "cancel_plan"))
              }},
        **_AUTH, **_TOO_LARGE, **_INVALID,
        503: {"model": ErrorMessage, "description": "The queue is full (see Retry-After).",
              "headers": {"Retry-After": {"schema": {"type": "integer"}}}},
    },
)
async def submit_plan(request: Request, response: Response, manager: ManagerDep,
                      settings: SettingsDep) -> JobStatus:
    """Queue a planning job for the scenario in the body and answer at once (202)."""
    raw = await request.body()
    scenario = await asyncio.to_thread(parse_scenario, raw, settings)
    record = await manager.submit(scenario)
    response.headers["Location"] = f"/plan/{record.id}"
    return status_of(record, None)


@router.get("/plans", response_model=JobList, operation_id="list_plans", summary="List jobs",
            responses={**_AUTH})
async def list_plans(
    manager: ManagerDep, store: StoreDep,
    status: Annotated[JobState | None, Query(description="Only jobs in this state.")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> JobList:
    """Jobs, newest first, without their result documents."""
    records = await store.list_jobs(status=status, limit=limit, offset=offset)
    total = await store.count_jobs(status=status)
    jobs = []
    for record in records:
        live = manager.live(record.id)
        jobs.append(JobSummary.of(record, live.progress if live is not None else None))
    return JobList(jobs=jobs, total=total, limit=limit, offset=offset)


@router.get("/plan/{job_id}", response_model=JobStatus, summary="A job's status and result",
            operation_id="get_plan",
            responses={**_AUTH, **_NOT_FOUND})
async def get_plan(job_id: JobId, manager: ManagerDep) -> JobStatus:
    """Status, progress (generation of generations, best metrics so far) and, once there is
    one, the result (SPEC §3)."""
    record, progress = await _job(manager, job_id)
    return status_of(record, progress)


@router.delete("/plan/{job_id}", response_model=JobStatus, summary="Cancel a job",
               operation_id="cancel_plan",
               responses={**_AUTH, **_NOT_FOUND})
async def cancel_plan(job_id: JobId, manager: ManagerDep) -> JobStatus:
    """Cancel a queued or running job; answers once it has stopped (within about a second).
    A running job keeps the best path it found so far as its result. A finished job is left
    as it is."""
    record = await manager.cancel(job_id)
    return status_of(record, record.progress)


#: One event of GET /plan/{id}/events; ``data`` is JSON (JobSummary or Progress).
_SSE_EVENT: dict[str, Any] = {
    "type": "object",
    "required": ["event", "data"],
    "properties": {
        "event": {"type": "string", "enum": ["status", "progress", "end"]},
        "data": {"type": "string", "contentMediaType": "application/json"},
        "id": {"type": "string"},
        "retry": {"type": "integer", "minimum": 0},
    },
}
#: Seconds between two comment lines on an idle stream (keeps proxies from closing it).
SSE_PING_S = 15


class EventStream(EventSourceResponse):
    media_type = "text/event-stream"


def _summary_event(kind: str, record: JobRecord, progress: dict[str, Any] | None
                   ) -> ServerSentEvent:
    return ServerSentEvent(event=kind,
                           data=JobSummary.of(record, progress).model_dump_json())


def _progress_event(report: dict[str, Any]) -> ServerSentEvent:
    progress = Progress.model_validate(report)
    return ServerSentEvent(event="progress", id=str(progress.generation),
                           data=progress.model_dump_json())


@router.get(
    "/plan/{job_id}/events", response_class=EventStream, operation_id="plan_events",
    summary="Follow a job (SSE)",
    responses={
        200: {"description": "`text/event-stream`: a `status` event at once (JobSummary: "
                             "the job as it is), then its latest `progress` (Progress, id = "
                             "generation) when it has one; while the job is active, another "
                             "`status` event when it starts running and `progress` events as it "
                             "plans; a final `end` event (JobSummary) when it reaches a final "
                             "state, after which the stream closes (at once for a finished "
                             "job). A comment line every 15 s keeps idle proxies from closing "
                             "the stream.",
              "content": {"text/event-stream": {"schema": _SSE_EVENT}}},
        **{code: {"description": doc["description"], "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/ErrorMessage"}}}}
           for code, doc in {**_AUTH, **_NOT_FOUND}.items()},
    },
)
async def plan_events(job_id: JobId, manager: ManagerDep) -> EventStream:
    queue = manager.subscribe(job_id)  # before the snapshot, so no event falls in between
    try:
        record, progress = await manager.get(job_id)
    except JobNotFoundError:
        if queue is not None:
            manager.unsubscribe(job_id, queue)
        raise

    async def stream() -> AsyncIterator[ServerSentEvent]:
        try:
            yield _summary_event("status", record, progress)
            last = progress if progress is not None else record.progress
            if last and "generation" in last:
                yield _progress_event(last)
            if queue is None:
                yield _summary_event("end", record, progress)
                return
            while not manager.closing.is_set():
                try:
                    event = await asyncio.wait_for(queue.get(), 1.0)
                except TimeoutError:
                    continue
                if event.kind == "progress" and event.progress is not None:
                    yield _progress_event(event.progress)
                    continue
                yield _summary_event(event.kind, event.record, event.progress)
                if event.kind == "end":
                    return
            yield _summary_event("end", *(await manager.get(job_id)))
        finally:
            if queue is not None:
                manager.unsubscribe(job_id, queue)

    return EventStream(stream(), ping=SSE_PING_S,
                       headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


# -- missions and uploads --------------------------------------------------------------------------
_MISSION_CONTENT = {
    "application/json": {"schema": {}},
    "application/geo+json": {"schema": {}},
    "text/plain": {"schema": {"type": "string"}},
    "application/vnd.google-earth.kml+xml": {"schema": {"type": "string"}},
}


@router.get(
    "/plan/{job_id}/mission", response_class=Response, operation_id="plan_mission",
    summary="Export the job's mission",
    responses={
        200: {"description": "The mission (SPEC §4) in the chosen format: items and qgc "
                             "JSON, wpl text, GeoJSON, KML.", "content": _MISSION_CONTENT},
        **_AUTH, **_NOT_FOUND,
        409: {"model": ErrorMessage, "description": "The job has no result (yet)."},
    },
)
async def plan_mission(
    job_id: JobId, manager: ManagerDep,
    format: Annotated[MissionFormat, Query(description="Export format.")] = "items",
) -> Response:
    record, _ = await _job(manager, job_id)
    if record.result is None:
        raise JobNotReadyError(f"job {job_id} is {record.status} and has no result")
    from gcs_planner.mission import MEDIA_TYPES, SUFFIXES, build_mission, export_mission
    from gcs_planner.result import PlanResult

    result_doc = record.result

    def export() -> str:
        return export_mission(build_mission(PlanResult.from_dict(result_doc)), format)

    text = await asyncio.to_thread(export)
    filename = f"{record.scenario_name or 'mission'}-{job_id[:8]}{SUFFIXES[format]}"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in filename)
    return Response(text, media_type=MEDIA_TYPES[format],
                    headers={"Content-Disposition": f'attachment; filename="{safe}"'})


@router.post(
    "/plan/{job_id}/upload", response_model=UploadResult, operation_id="upload_plan",
    summary="Upload the job's mission",
    responses={
        **_AUTH,
        403: {"model": ErrorMessage, "description": "The endpoint is not in the allow-list."},
        **_NOT_FOUND,
        409: {"model": ErrorMessage, "description": "The job has no result (yet)."},
        **_TOO_LARGE, **_INVALID,
        502: {"model": UploadResult, "description": "The vehicle refused the mission or the "
                                                    "link failed; the outcome is recorded."},
        504: {"model": UploadResult, "description": "The vehicle stopped answering."},
    },
)
async def upload_plan(job_id: JobId, body: UploadRequest, manager: ManagerDep,
                      uploader: UploaderDep) -> UploadResult:
    """Upload the job's mission over MAVLink (SPEC §5), optionally verified by reading it back,
    and record the outcome. Runs off the event loop; one upload per endpoint at a time."""
    uploader.check(body.endpoint)
    record, _ = await _job(manager, job_id)
    outcome = await uploader.upload(record, body)
    return UploadResult.of(outcome)


@router.get("/plan/{job_id}/uploads", response_model=UploadList, operation_id="plan_uploads",
            summary="A job's uploads",
            responses={**_AUTH, **_NOT_FOUND})
async def plan_uploads(job_id: JobId, manager: ManagerDep, store: StoreDep) -> UploadList:
    await _job(manager, job_id)
    records = await store.list_uploads(job_id)
    return UploadList(uploads=[UploadResult.of(r) for r in records])

