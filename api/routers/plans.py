"""SPEC §6: jobs, their progress (JSON and Server-Sent Events), mission exports and uploads."""

from __future__ import annotations

import asyncio
import json
import logging
from collections import OrderedDict
from collections.abc import AsyncIterator
from typing import Annotated, Any, Literal
from urllib.parse import quote

from fastapi import APIRouter, Header, Path, Query, Request, Response
from pydantic import ValidationError
from sse_starlette import EventSourceResponse, ServerSentEvent

from api.conditional import conditional
from api.deps import ManagerDep, SettingsDep, StoreDep, UploaderDep
from api.errors import (
    InvalidInput,
    JobNotFoundError,
    JobNotReadyError,
    QueueFullError,
    UploadNotFoundError,
    issue,
    loc_of,
)
from api.idempotency import PARAMETER as IDEMPOTENCY_PARAMETER
from api.idempotency import Idempotency
from api.logs import job_id_var
from api.models import (
    JobList,
    JobStatus,
    JobSummary,
    MissionFormat,
    UploadList,
    UploadRequest,
    UploadResult,
)
from api.records import JobRecord, JobState
from api.uploads import UploadStatus
from api.validation import (
    GEOJSON_MEDIA_TYPE,
    JSON_MEDIA_TYPE,
    body_issues,
    check_media_type,
    parse_json,
    parse_scenario,
)
from gcs_planner.errors import ScenarioError
from gcs_planner.result import Progress

log = logging.getLogger("gcs_planner.service")

router = APIRouter(tags=["plans"])

JobId = Annotated[str, Path(description="The job's id, as POST /plan answered it.",
                             max_length=64)]
IdempotencyKey = Annotated[str | None, Header(alias="Idempotency-Key",
                                              include_in_schema=False)]

#: Error answers each operation may give (bodies: problem+json; see api/openapi.py).
Responses = dict[int | str, dict[str, Any]]
_AUTH: Responses = {
    401: {"description": "The service needs an API key (X-API-Key or a bearer token)."}}
_NOT_FOUND: Responses = {404: {"description": "No job with this id."}}
_INVALID: Responses = {
    422: {"description": "Invalid input: `errors` lists every invalid field with its path."}}
_BODY: Responses = {
    413: {"description": "The request body is larger than GCS_MAX_BODY_BYTES."},
    415: {"description": "The body is not JSON (Content-Type application/json, UTF-8)."},
}


def geojson_converter() -> Any | None:
    """The library's GeoJSON scenario import, when this build has it."""
    try:
        from gcs_planner.imports import geojson
    except ImportError:
        return None
    return getattr(geojson, "scenario_from_geojson", None)


def scenario_of_geojson(doc: Any, terrain_files: Any) -> Any:
    """A GeoJSON body as the scenario document it describes (then checked like any other);
    a geotiff terrain it names is read from the service's terrain directory."""
    converter = geojson_converter()
    assert converter is not None
    try:
        return converter(doc, terrain_files=terrain_files).model_dump(mode="json")
    except ScenarioError as exc:
        raise InvalidInput([issue(loc_of(exc.field), exc.message, "geojson")]) from None


def accepted_scenario_types() -> tuple[str, ...]:
    converter = geojson_converter()
    return (JSON_MEDIA_TYPE, GEOJSON_MEDIA_TYPE) if converter else (JSON_MEDIA_TYPE,)


def status_document(record: JobRecord, progress: dict[str, Any] | None) -> dict[str, Any]:
    """The job with its stored result document, as JSON types (the result is served as it was
    validated when the worker delivered it)."""
    doc: dict[str, Any] = JobSummary.of(record, progress).model_dump(mode="json")
    doc["result"] = record.result
    return doc


def _json(doc: Any) -> bytes:
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


def _job_response(record: JobRecord, status_code: int, *, replayed: bool = False) -> Response:
    headers = {"Location": f"/plan/{record.id}"}
    if replayed:
        headers["Idempotent-Replayed"] = "true"
    return Response(_json(status_document(record, None)), status_code=status_code,
                    media_type="application/json", headers=headers)


# -- jobs ------------------------------------------------------------------------------------------
@router.post(
    "/plan", status_code=202, operation_id="submit_plan", response_model=JobStatus,
    summary="Submit a scenario",
    openapi_extra={"parameters": [IDEMPOTENCY_PARAMETER]},
    responses={
        202: {"description": "Accepted; the job is queued. `Location` is its URL.",
              "headers": {"Location": {"schema": {"type": "string"},
                                       "description": "The job's URL."},
                          "Idempotent-Replayed": {"schema": {"type": "string"},
                                                  "description": "`true` when this answers "
                                                  "a repeated Idempotency-Key."}},
              "links": {
                  name: {"operationId": op, "parameters": {"job_id": "$response.body#/id"}}
                  for name, op in (("GetJob", "get_plan"), ("FollowJob", "plan_events"),
                                   ("ExportMission", "plan_mission"),
                                   ("UploadMission", "upload_plan"),
                                   ("ListUploads", "plan_uploads"), ("CancelJob", "cancel_plan"))
              }},
        **_AUTH, **_BODY, **_INVALID,
        403: {"description": "A geotiff terrain.path leads outside the terrain directory "
              "(absolute, `..`, a symlink), or the service has none (GCS_TERRAIN_DIR)."},
        409: {"description": "A request with this Idempotency-Key is still running."},
        503: {"description": "The queue is full (see Retry-After).",
              "headers": {"Retry-After": {"schema": {"type": "integer"},
                                          "description": "Seconds to wait."}}},
    },
)
async def submit_plan(request: Request, manager: ManagerDep, settings: SettingsDep,
                      store: StoreDep, idempotency_key: IdempotencyKey = None) -> Response:
    """Queue a planning job for the scenario in the body and answer at once (202). Every input
    that would make planning fail is refused here (422, every problem listed)."""
    kind = check_media_type(request.headers.get("content-type"), accepted_scenario_types())
    raw = await request.body()
    data = await asyncio.to_thread(parse_json, raw)
    if kind == GEOJSON_MEDIA_TYPE:
        data = await asyncio.to_thread(scenario_of_geojson, data, settings.terrain_files)
    keys = Idempotency(store, settings)
    known = await keys.begin("plan", idempotency_key, data)
    if known is not None and known.resource is not None:
        record, _ = await manager.get(known.resource)
        return _job_response(record, 202, replayed=True)
    try:
        scenario = await asyncio.to_thread(parse_scenario, data, settings)
        record = await manager.submit(scenario)
    except (InvalidInput, QueueFullError) as exc:
        await keys.abandon("plan", idempotency_key)
        manager.metrics.refused.labels(str(503 if isinstance(exc, QueueFullError)
                                           else exc.status)).inc()
        raise
    except BaseException:
        await keys.abandon("plan", idempotency_key)
        raise
    await keys.done("plan", idempotency_key, record.id, 202)
    return _job_response(record, 202)


@router.get("/plans", response_model=JobList, operation_id="list_plans", summary="List jobs",
            responses={**_AUTH, **_INVALID})
async def list_plans(
    manager: ManagerDep, store: StoreDep,
    status: Annotated[JobState | None, Query(description="Only jobs in this state.")] = None,
    limit: Annotated[int, Query(ge=1, le=500, description="Page size.")] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000, description="Jobs to skip.")] = 0,
) -> Response:
    """Jobs, newest first, without their result documents (nor the best path so far)."""
    records = await store.list_jobs(status=status, limit=limit, offset=offset)
    total = await store.count_jobs(status=status)
    items = []
    for record in records:
        live = manager.live(record.id)
        if live is not None:
            items.append(JobSummary.of(record, live.progress).model_dump_json(
                exclude=_LIST_EXCLUDE))
        else:
            items.append(_summary_json(record))
    # serialised here, finished jobs from a cache: FastAPI's re-validation of the response
    # model, or pydantic for each of fifty unchanged jobs, would cost more than the page
    body = (f'{{"jobs":[{",".join(items)}],"total":{total},"limit":{limit},'
            f'"offset":{offset}}}')
    return Response(body, media_type="application/json")


#: The list leaves out each job's best path so far (GET /plan/{id} and its events carry it).
_LIST_EXCLUDE: Any = {"progress": {"path"}}
#: JSON of stored jobs' summaries, by (id, updated_at): every change of a job moves updated_at.
_SUMMARIES: OrderedDict[tuple[str, float], str] = OrderedDict()
_SUMMARIES_MAX = 4096


def _summary_json(record: JobRecord) -> str:
    key = (record.id, record.updated_at)
    text = _SUMMARIES.get(key)
    if text is None:
        text = JobSummary.of(record).model_dump_json(exclude=_LIST_EXCLUDE)
        _SUMMARIES[key] = text
        if len(_SUMMARIES) > _SUMMARIES_MAX:
            _SUMMARIES.popitem(last=False)
    else:
        _SUMMARIES.move_to_end(key)
    return text


_CONDITIONAL: Responses = {
    200: {"headers": {"ETag": {"schema": {"type": "string"},
                               "description": "A weak tag of this answer; send it back in "
                               "If-None-Match to get 304 while nothing changed."}}},
    304: {"description": "Not modified: the If-None-Match tag is still current."},
}


async def _get_plan(request: Request, job_id: str, manager: ManagerDep) -> Response:
    job_id_var.set(job_id)
    record, progress = await manager.get(job_id)
    body = await asyncio.to_thread(_json, status_document(record, progress))
    return conditional(request, body, "application/json")


@router.get("/plan/{job_id}", response_model=JobStatus, summary="A job's status and result",
            operation_id="get_plan", responses={**_CONDITIONAL, **_AUTH, **_NOT_FOUND})
async def get_plan(request: Request, job_id: JobId, manager: ManagerDep) -> Response:
    """Status, progress (generation of generations, best metrics so far) and, once there is
    one, the result (SPEC §3). Conditional on If-None-Match."""
    return await _get_plan(request, job_id, manager)


@router.head("/plan/{job_id}", summary="A job's headers", operation_id="head_plan",
             response_class=Response,
             responses={200: {"description": "The headers GET would send (ETag, "
                              "Content-Length), no body."}, 304: _CONDITIONAL[304],
                        **_AUTH, **_NOT_FOUND})
async def head_plan(request: Request, job_id: JobId, manager: ManagerDep) -> Response:
    return await _get_plan(request, job_id, manager)


@router.delete(
    "/plan/{job_id}", response_model=JobStatus, summary="Cancel or purge a job",
    operation_id="cancel_plan",
    responses={204: {"description": "Purged: the job, its result and its uploads are gone."},
               **_AUTH, **_NOT_FOUND,
               409: {"description": "purge=true for a job that is still queued or running."},
               **_INVALID})
async def cancel_plan(
    job_id: JobId, manager: ManagerDep,
    purge: Annotated[bool, Query(description="Remove a finished job with its result and "
                                 "uploads (204) instead of cancelling.")] = False,
) -> Any:
    """Cancel a queued or running job; answers once it has stopped (within about a second).
    A running job keeps the best path it found so far as its result. A finished job is left
    as it is, unless ``purge=true`` removes it."""
    job_id_var.set(job_id)
    if purge:
        await manager.purge(job_id)
        return Response(status_code=204)
    record = await manager.cancel(job_id)
    return Response(_json(status_document(record, record.progress)),
                    media_type="application/json")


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
    return ServerSentEvent(event=kind, data=JobSummary.of(record, progress).model_dump_json())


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
        **_AUTH, **_NOT_FOUND,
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
FormatQuery = Annotated[MissionFormat, Query(
    description="Export format: items (MISSION_ITEM_INT JSON), qgc (QGroundControl .plan), "
                "wpl (QGC WPL 110 text), geojson (path and threat circles), kml.")]


AutopilotQuery = Annotated[Literal["ardupilot", "px4"] | None, Query(
    description="Mission flavour (default: the scenario's mission.autopilot).")]
FrameQuery = Annotated[Literal["amsl", "relative", "terrain"] | None, Query(
    description="Altitude frame (default: the scenario's mission.altitude_frame).")]
EndQuery = Annotated[Literal["rtl", "land", "none"] | None, Query(
    description="What the mission ends with (default: the scenario's mission.end).")]


async def _mission(request: Request, job_id: str, manager: ManagerDep,
                   format: MissionFormat, choices: dict[str, str | None] | None = None
                   ) -> Response:
    job_id_var.set(job_id)
    record, _ = await manager.get(job_id)
    if record.result is None:
        raise JobNotReadyError(f"job {job_id} is {record.status} and has no result")
    from gcs_planner.flyability import annotate_export, upload_refusal
    from gcs_planner.mission import MEDIA_TYPES, SUFFIXES, build_mission, export_mission
    from gcs_planner.result import PlanResult

    result_doc = record.result

    def export() -> tuple[bytes, list[str]]:
        # a mission that is not flyable is exported all the same, but says so (SPEC §6)
        terrain_files = request.app.state.settings.terrain_files
        result = PlanResult.from_dict(result_doc, terrain_files=terrain_files)
        reasons = upload_refusal(result)
        text = export_mission(build_mission(result, **(choices or {})), format)
        return annotate_export(text, format, reasons).encode(), reasons

    body, reasons = await asyncio.to_thread(export)
    filename = f"{record.scenario_name or 'mission'}-{job_id[:8]}{SUFFIXES[format]}"
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_" for c in filename)
    disposition = f'attachment; filename="{safe}"'
    if safe != filename:  # RFC 6266: the real name too, for clients that read it
        disposition += f"; filename*=UTF-8''{quote(filename, safe='')}"
    headers = {"Content-Disposition": disposition, "X-Flyable": "false" if reasons else "true"}
    if reasons:
        headers["X-Unflyable-Reason"] = reasons[0].encode("ascii", "replace").decode()
    return conditional(request, body, MEDIA_TYPES[format], headers)


@router.get(
    "/plan/{job_id}/mission", response_class=Response, operation_id="plan_mission",
    summary="Export the job's mission",
    responses={
        200: {"description": "The mission (SPEC §4) in the chosen format: items and qgc "
                             "JSON, wpl text, GeoJSON, KML. `X-Flyable: false` (and "
                             "`X-Unflyable-Reason`, the headline) when the result is not "
                             "flyable or gives no geo origin; .plan and GeoJSON then also "
                             "carry `gcsPlannerSafety`, KML a description.",
              "content": _MISSION_CONTENT, **_CONDITIONAL[200],
              "headers": {"X-Flyable": {"schema": {"type": "string", "enum": ["true", "false"]},
                                        "description": "Whether the mission may be flown "
                                        "(uploads refuse it without force when false)."}}},
        304: _CONDITIONAL[304], **_AUTH, **_NOT_FOUND, **_INVALID,
        409: {"description": "The job has no result (yet), or its mission cannot be built."},
    },
)
async def plan_mission(request: Request, job_id: JobId, manager: ManagerDep,
                       format: FormatQuery = "items", autopilot: AutopilotQuery = None,
                       altitude_frame: FrameQuery = None, end: EndQuery = None) -> Response:
    """The job's mission as a download, in the flavour, altitude frame and ending chosen here
    (the scenario's by default). Conditional on If-None-Match."""
    return await _mission(request, job_id, manager, format,
                          {"autopilot": autopilot, "altitude_frame": altitude_frame, "end": end})


@router.head(
    "/plan/{job_id}/mission", response_class=Response, operation_id="head_plan_mission",
    summary="The mission export's headers",
    responses={200: {"description": "The headers GET would send, no body."},
               304: _CONDITIONAL[304], **_AUTH, **_NOT_FOUND, **_INVALID,
               409: {"description": "The job has no result (yet)."}},
)
async def head_plan_mission(request: Request, job_id: JobId, manager: ManagerDep,
                            format: FormatQuery = "items", autopilot: AutopilotQuery = None,
                            altitude_frame: FrameQuery = None, end: EndQuery = None) -> Response:
    return await _mission(request, job_id, manager, format,
                          {"autopilot": autopilot, "altitude_frame": altitude_frame, "end": end})


_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {JSON_MEDIA_TYPE: {
            "schema": {"$ref": "#/components/schemas/UploadRequest"},
            "examples": {"mock": {"summary": "The mock autopilot of make run",
                                  "value": {"endpoint": "udpout:127.0.0.1:14550",
                                            "verify": True}}},
        }},
    },
    "parameters": [IDEMPOTENCY_PARAMETER],
}


def parse_upload(raw: bytes) -> UploadRequest:
    data = parse_json(raw)
    try:
        return UploadRequest.model_validate(data)
    except ValidationError as exc:
        raise InvalidInput(body_issues(exc)) from None


@router.post(
    "/plan/{job_id}/upload", status_code=202, response_model=UploadStatus,
    operation_id="upload_plan", summary="Start an upload of the job's mission",
    openapi_extra=_UPLOAD_BODY,
    responses={
        202: {"description": "Started: `id` names the upload, `Location` where to follow it "
                             "(GET, and its `/events` as Server-Sent Events). A request "
                             "repeated with the same Idempotency-Key answers the same upload.",
              "headers": {"Location": {"schema": {"type": "string"},
                                       "description": "/plan/{job_id}/uploads/{id}"}}},
        **_AUTH,
        403: {"description": "The endpoint is not in the allow-list (GCS_UPLOAD_ALLOW)."},
        **_NOT_FOUND,
        409: {"description": "The job has no result (yet), a request with this "
                             "Idempotency-Key is still running, the mission cannot be built, "
                             "or the result is not flyable (SPEC §3) or gives no geo origin "
                             "and `force` is not set: `detail` names what fails (which zone, "
                             "which clearance, where), `unflyable_reasons` lists every reason."},
        **_BODY, **_INVALID,
    },
)
async def upload_plan(request: Request, job_id: JobId, manager: ManagerDep,
                      uploader: UploaderDep, store: StoreDep, settings: SettingsDep,
                      idempotency_key: IdempotencyKey = None) -> Any:
    """Start uploading the job's mission over MAVLink (SPEC §5), optionally verified by reading
    it back, as an operation: 202 with its id at once; the transfer runs off the event loop,
    one per endpoint at a time, and its outcome is recorded (GET /plan/{id}/uploads)."""
    job_id_var.set(job_id)
    check_media_type(request.headers.get("content-type"), (JSON_MEDIA_TYPE,))
    body = parse_upload(await request.body())
    record, _ = await manager.get(job_id)
    uploader.check(body.endpoint)
    scope = f"upload:{job_id}"
    keys = Idempotency(store, settings)
    known = await keys.begin(scope, idempotency_key, body.model_dump(mode="json"))
    if known is not None and known.resource is not None:
        return await _upload_status_response(job_id, known.resource, uploader, store)
    try:
        live = await uploader.start(record, body)
    except BaseException:
        await keys.abandon(scope, idempotency_key)
        raise
    await keys.done(scope, idempotency_key, live.id, 202)
    return _status_response(live.status(), 202)


def _status_response(status: UploadStatus, code: int) -> Response:
    location = f"/plan/{status.job_id}/uploads/{status.id}"
    return Response(status.model_dump_json(), status_code=code, media_type="application/json",
                    headers={"Location": location, "Cache-Control": "no-store"})


async def _upload_status(job_id: str, upload_id: str, uploader: Any, store: Any
                         ) -> UploadStatus:
    live = uploader.get(upload_id)
    if live is not None and live.job_id == job_id:
        status: UploadStatus = live.status()
        return status
    recorded = next((u for u in await store.list_uploads(job_id) if u.id == upload_id), None)
    if recorded is None:
        raise UploadNotFoundError(job_id, upload_id)
    result = UploadResult.of(recorded)
    return UploadStatus(id=upload_id, job_id=job_id, endpoint=result.endpoint,
                        status=result.status, upload=result)


async def _upload_status_response(job_id: str, upload_id: str, uploader: Any,
                                  store: Any) -> Response:
    status = await _upload_status(job_id, upload_id, uploader, store)
    return _status_response(status, 202)


UploadId = Annotated[str, Path(description="The upload's id, as POST /plan/{id}/upload "
                                           "answered it.", max_length=64)]


@router.get(
    "/plan/{job_id}/uploads/{upload_id}", response_model=UploadStatus,
    operation_id="plan_upload", summary="An upload: running (with progress) or its outcome",
    responses={**_AUTH, **_NOT_FOUND},
)
async def plan_upload(job_id: JobId, upload_id: UploadId, manager: ManagerDep,
                      uploader: UploaderDep, store: StoreDep) -> Response:
    job_id_var.set(job_id)
    await manager.get(job_id)
    status = await _upload_status(job_id, upload_id, uploader, store)
    return _status_response(status, 200)


@router.get(
    "/plan/{job_id}/uploads/{upload_id}/events", response_class=EventStream,
    operation_id="plan_upload_events", summary="Follow an upload (SSE)",
    responses={
        200: {"description": "`text/event-stream`: a `status` event at once (UploadStatus), "
                             "a `progress` event per step (UploadStatus), and `end` with the "
                             "recorded outcome; a finished upload answers `status` and `end`.",
              "content": {"text/event-stream": {"schema": {"type": "string"}}}},
        **_AUTH, **_NOT_FOUND,
    },
)
async def plan_upload_events(job_id: JobId, upload_id: UploadId, manager: ManagerDep,
                             uploader: UploaderDep, store: StoreDep) -> EventStream:
    job_id_var.set(job_id)
    await manager.get(job_id)
    live = uploader.get(upload_id)
    queue = uploader.subscribe(live) if live is not None and live.job_id == job_id else None
    try:
        first = await _upload_status(job_id, upload_id, uploader, store)
    except BaseException:
        if queue is not None and live is not None:
            uploader.unsubscribe(live, queue)
        raise

    def event(kind: str, status: UploadStatus) -> ServerSentEvent:
        return ServerSentEvent(event=kind, data=status.model_dump_json())

    async def stream() -> AsyncIterator[ServerSentEvent]:
        try:
            yield event("status", first)
            if first.status != "running" or queue is None:
                yield event("end", first)
                return
            while not manager.closing.is_set():
                try:
                    status = await asyncio.wait_for(queue.get(), 1.0)
                except TimeoutError:
                    continue
                if status.status != "running":
                    yield event("end", status)
                    return
                yield event("progress", status)
            yield event("end", await _upload_status(job_id, upload_id, uploader, store))
        finally:
            if queue is not None and live is not None:
                uploader.unsubscribe(live, queue)

    return EventStream(stream(), ping=SSE_PING_S,
                       headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


@router.get("/plan/{job_id}/uploads", response_model=UploadList, operation_id="plan_uploads",
            summary="A job's uploads", responses={**_AUTH, **_NOT_FOUND})
async def plan_uploads(job_id: JobId, manager: ManagerDep, store: StoreDep) -> Response:
    """Every upload of the job, oldest first."""
    await manager.get(job_id)
    records = await store.list_uploads(job_id)
    page = UploadList(uploads=[UploadResult.of(r) for r in records])
    return Response(page.model_dump_json(), media_type="application/json")
