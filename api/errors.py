"""The one place where errors become HTTP answers.

Every 4xx and 5xx answer is an RFC 9457 problem document (``application/problem+json``):
``{"type", "title", "status", "detail", "instance", "request_id"}``, plus ``errors`` (every
invalid field, each with ``loc``, ``pointer``, ``msg``, ``type``) for 413/415/422 and ``upload``
(the recorded outcome) for an upload that failed. Library errors (``gcs_planner.errors``) and
the service's own (below) get their status from :data:`STATUS_BY_ERROR`; :func:`install`
registers the handlers on an app.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.logs import request_id_var
from gcs_planner.errors import (
    ClusterError,
    EndpointNotAllowed,
    GcsPlannerError,
    LinkError,
    MissionError,
    NotFlyable,
    PlanningError,
    ResultError,
    ScenarioError,
    TerrainAccessError,
    TerrainError,
    TransferError,
    TransferTimeout,
)

log = logging.getLogger("gcs_planner.service")

PROBLEM_MEDIA_TYPE = "application/problem+json"
#: ``type`` of a problem document: ``urn:gcs-planner:problem:KIND`` (about:blank for plain ones).
PROBLEM_TYPE = "urn:gcs-planner:problem:"


class Issue(BaseModel):
    """One invalid part of a request."""

    loc: list[str | int] = Field(description="Where: `body`, `query`, `path` or `header`, "
                                 "then the field's path (`[\"body\", \"planner\", "
                                 "\"waypoints\"]`).")
    pointer: str = Field(description="The same place as a JSON pointer into the request body "
                         "(`#/planner/waypoints`), or the parameter's name.")
    msg: str = Field(description="What is wrong, one line.")
    type: str = Field(description="A machine-readable kind (`missing`, `less_than_equal`, "
                      "`json_invalid`, ...).")


class Problem(BaseModel):
    """An error, RFC 9457 problem details."""

    type: str = Field("about:blank", description="A URI naming the kind of problem "
                      "(`urn:gcs-planner:problem:validation`, ...).")
    title: str = Field(description="The status code's phrase.")
    status: int = Field(description="The HTTP status code.")
    detail: str = Field(description="What went wrong, one line.")
    instance: str | None = Field(None, description="The request's path.")
    request_id: str | None = Field(None, description="The request's X-Request-ID (as in the "
                                   "service's logs).")
    errors: list[Issue] | None = Field(None, description="Every invalid field (413, 415, "
                                       "422).")


class ServiceError(GcsPlannerError):
    """Base of the errors only the service raises."""


class JobNotFoundError(ServiceError, LookupError):
    def __init__(self, job_id: str) -> None:
        self.job_id = job_id
        super().__init__(f"no job {job_id}")


class UploadNotFoundError(JobNotFoundError):
    """No upload of that id for that job (404, as an unknown job)."""

    def __init__(self, job_id: str, upload_id: str) -> None:
        super().__init__(job_id)
        self.args = (f"job {job_id} has no upload {upload_id}",)


class JobNotReadyError(ServiceError):
    """The job has no result (yet, or ever: it failed or was cancelled before any)."""


class ConflictError(ServiceError):
    """The request conflicts with the job's state (purging an active job, a key in use)."""


class QueueFullError(ServiceError):
    def __init__(self, retry_after_s: int) -> None:
        self.retry_after_s = retry_after_s
        super().__init__("the job queue is full; try again later")


class ServiceUnavailableError(ServiceError):
    """The service is starting or stopping, or its store cannot be written."""


class NotAuthenticatedError(ServiceError, PermissionError):
    def __init__(self) -> None:
        super().__init__("a valid API key is required (header X-API-Key)")


class InvalidInput(ServiceError, ValueError):
    """A request is invalid: every issue found, 422 (or ``status``: 413, 415, 400)."""

    def __init__(self, issues: Sequence[Issue], *, status: int = 422,
                 detail: str | None = None) -> None:
        self.issues = list(issues)
        self.status = status
        first = self.issues[0] if self.issues else None
        summary = detail or (f"{'.'.join(map(str, first.loc))}: {first.msg}" if first else
                             "invalid request")
        if detail is None and len(self.issues) > 1:
            summary += f" (and {len(self.issues) - 1} more)"
        super().__init__(summary)


class UploadFailedError(ServiceError):
    """An upload ran and failed; ``record`` is the outcome as stored, ``cause`` the error."""

    def __init__(self, record: dict[str, Any], cause: GcsPlannerError) -> None:
        self.record = record
        self.cause = cause
        super().__init__(str(cause))


def issue(loc: Sequence[str | int], msg: str, kind: str = "value_error") -> Issue:
    """An Issue at ``loc`` (``["body", "planner", "seed"]``), its pointer derived."""
    where = list(loc)
    if where and where[0] == "body":
        pointer = "#/" + "/".join(str(p).replace("~", "~0").replace("/", "~1")
                                  for p in where[1:])
    else:
        pointer = str(where[-1]) if where else ""
    return Issue(loc=where, pointer=pointer, msg=msg, type=kind)


def loc_of(field: str) -> list[str | int]:
    """``missiles.3.radius`` -> ``["body", "missiles", 3, "radius"]``."""
    parts: list[str | int] = ["body"]
    for part in field.split(".") if field else []:
        parts.append(int(part) if part.isdigit() else part)
    return parts


#: Most specific first: the first class an error is an instance of decides its status.
STATUS_BY_ERROR: tuple[tuple[type[BaseException], int], ...] = (
    (NotAuthenticatedError, 401),
    (EndpointNotAllowed, 403),
    (TerrainAccessError, 403),
    (JobNotFoundError, 404),
    (JobNotReadyError, 409),
    (NotFlyable, 409),
    (ConflictError, 409),
    (MissionError, 409),
    (ScenarioError, 422),
    (TerrainError, 422),
    (QueueFullError, 503),
    (ServiceUnavailableError, 503),
    (ClusterError, 503),
    (TransferTimeout, 504),
    (TransferError, 502),
    (LinkError, 502),
    (ResultError, 500),
    (PlanningError, 500),
    (GcsPlannerError, 400),
)

_KINDS = {401: "unauthorized", 403: "forbidden", 404: "not-found", 405: "method-not-allowed",
          409: "conflict", 413: "too-large", 415: "unsupported-media-type",
          422: "validation", 500: "internal", 502: "vehicle", 503: "unavailable",
          504: "vehicle-timeout"}


def status_for(error: BaseException) -> int:
    if isinstance(error, InvalidInput):
        return error.status
    for cls, status in STATUS_BY_ERROR:
        if isinstance(error, cls):
            return status
    return 500


def problem(status: int, detail: str, *, instance: str | None = None,
            errors: Sequence[Issue] | None = None, headers: dict[str, str] | None = None,
            extra: dict[str, Any] | None = None) -> JSONResponse:
    """The problem+json answer."""
    kind = _KINDS.get(status)
    doc = Problem(
        type=PROBLEM_TYPE + kind if kind else "about:blank",
        title=HTTPStatus(status).phrase if status in HTTPStatus._value2member_map_ else "Error",
        status=status, detail=detail, instance=instance, request_id=request_id_var.get(),
        errors=list(errors) if errors is not None else None,
    ).model_dump(mode="json", exclude_none=True)
    doc.update(extra or {})
    return JSONResponse(doc, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


def error_response(error: BaseException, instance: str | None = None) -> JSONResponse:
    """The HTTP answer for an error raised while handling a request."""
    if isinstance(error, UploadFailedError):
        return problem(status_for(error.cause), str(error.cause), instance=instance,
                       extra={"upload": error.record})
    if isinstance(error, InvalidInput):
        return problem(error.status, str(error), instance=instance, errors=error.issues)
    if isinstance(error, ScenarioError):
        found = issue(loc_of(error.field), error.message, "scenario")
        return problem(422, str(error), instance=instance, errors=[found])
    if isinstance(error, NotFlyable):  # the headline in detail, every reason beside it
        return problem(409, str(error), instance=instance,
                       extra={"unflyable_reasons": error.reasons})
    status = status_for(error)
    headers: dict[str, str] = {}
    if isinstance(error, QueueFullError):
        headers["Retry-After"] = str(error.retry_after_s)
    if isinstance(error, NotAuthenticatedError):
        headers["WWW-Authenticate"] = 'Bearer realm="gcs-planner"'
    if status >= 500:
        log.error("%s: %s", type(error).__name__, error)
    return problem(status, str(error) or HTTPStatus(status).phrase, instance=instance,
                   headers=headers)


def validation_issues(errors: Sequence[Any]) -> list[Issue]:
    """pydantic / FastAPI error dicts as Issues (every one, with its place)."""
    out = []
    for err in errors:
        loc = [p for p in err.get("loc", ()) if not (isinstance(p, str) and p in _UNION_TAGS)]
        message = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        kind = str(err.get("type", "value_error"))
        if kind == "extra_forbidden":
            message = "unknown key"
        ctx_error = (err.get("ctx") or {}).get("error")
        if isinstance(ctx_error, ScenarioError):
            loc = loc_of(ctx_error.field)
            message = ctx_error.message
        out.append(issue(loc, message, kind))
    return out


_UNION_TAGS = {"shekel", "grid", "flat", "geotiff"}


def allowed_methods(app: FastAPI, scope: Any) -> list[str]:
    """Every method some route serves at the request's path (for a 405's ``Allow``)."""
    from starlette.routing import Match

    methods: set[str] = set()
    for route in app.router.routes:
        match, _ = route.matches(scope)
        if match != Match.NONE:
            methods |= set(getattr(route, "methods", None) or ())
    return sorted(methods)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    async def handle(request: Request, exc: Exception) -> JSONResponse:
        return error_response(exc, request.url.path)

    async def handle_validation(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        issues = validation_issues(exc.errors())
        return error_response(InvalidInput(issues), request.url.path)

    async def handle_http(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(allowed_methods(app, request.scope))
        detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no resource at {request.url.path}"
        return problem(exc.status_code, detail, instance=request.url.path, headers=headers)

    app.add_exception_handler(GcsPlannerError, handle)
    app.add_exception_handler(RequestValidationError, handle_validation)
    app.add_exception_handler(StarletteHTTPException, handle_http)
