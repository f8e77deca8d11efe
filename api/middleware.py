"""ASGI middleware.

- :class:`RequestContext` (outermost): gives every request an id (the client's ``X-Request-ID``
  when it is a sane token, else a new one), echoes it in the response header, puts it in every
  log record made meanwhile, writes one access-log line per request (method, path, status,
  duration) and turns an unhandled exception into a JSON 500 problem that carries the request
  id and no traceback (the traceback goes to the log).
- :class:`BodySizeLimit`: the request body size cap (413), enforced before the body is parsed,
  for a declared Content-Length and for chunked bodies alike.
"""

from __future__ import annotations

import json
import logging
import re
import time
import uuid
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.errors import PROBLEM_MEDIA_TYPE, PROBLEM_TYPE, issue
from api.logs import job_id_var, request_id_var

log = logging.getLogger("gcs_planner.service.access")
_REQUEST_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
#: Paths polled by machines: their access lines are debug, not info.
_QUIET = ("/healthz", "/metrics")


class RequestContext:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = next((v.decode("latin-1") for k, v in scope.get("headers", [])
                      if k == b"x-request-id"), "")
        request_id = given if _REQUEST_ID.match(given) else uuid.uuid4().hex
        token = request_id_var.set(request_id)
        job_token = job_id_var.set(None)
        scope.setdefault("state", {})["request_id"] = request_id
        started = time.perf_counter()
        status = 0
        sent_start = False

        async def send_with_id(message: Message) -> None:
            nonlocal status, sent_start
            if message["type"] == "http.response.start":
                status = message["status"]
                sent_start = True
                message["headers"] = [*message.get("headers", []),
                                      (b"x-request-id", request_id.encode())]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            log.exception("unhandled error in %s %s", scope["method"], scope["path"],
                          extra={"method": scope["method"], "path": scope["path"]})
            if not sent_start:
                status = 500
                await reply_problem(send_with_id, 500, "internal error: the service failed "
                                    "to answer this request; the request id names it in the "
                                    "service's log", instance=scope["path"])
        finally:
            duration_ms = round((time.perf_counter() - started) * 1000, 2)
            level = logging.DEBUG if scope["path"] in _QUIET else logging.INFO
            log.log(level, "%s %s %d", scope["method"], scope["path"], status,
                    extra={"method": scope["method"], "path": scope["path"],
                           "status": status, "duration_ms": duration_ms})
            job_id_var.reset(job_token)
            request_id_var.reset(token)


class BodySizeLimit:
    """Reads at most ``max_bytes`` of a request body; above that answers 413 without calling the
    app. The body read is handed on unchanged. Paths under a ``streamed`` prefix (uploads of
    large files) have their own cap: a larger declared Content-Length is 413 at once, and the
    body is passed on unread for the route to stream to disk and count."""

    def __init__(self, app: ASGIApp, max_bytes: int,
                 streamed: dict[str, int] | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.streamed = dict(streamed or {})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS", "DELETE"):
            await self.app(scope, receive, send)
            return
        declared = None
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await reply_problem(send, 400, "invalid Content-Length",
                                        instance=scope["path"])
                    return
        cap = next((c for prefix, c in self.streamed.items()
                    if scope["path"].startswith(prefix)), None)
        if cap is not None:
            if declared is not None and declared > cap:
                await self._too_large(send, scope, cap, "GCS_TERRAIN_MAX_BYTES")
                return
            await self.app(scope, receive, send)
            return
        if declared is not None and declared > self.max_bytes:
            await self._too_large(send, scope)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body = message.get("body", b"")
            size += len(body)
            if size > self.max_bytes:
                await self._too_large(send, scope)
                return
            chunks.append(body)
            if not message.get("more_body", False):
                break
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(self, send: Send, scope: Scope, cap: int | None = None,
                         setting: str = "GCS_MAX_BODY_BYTES") -> None:
        message = f"the request body exceeds {cap or self.max_bytes} bytes ({setting})"
        await reply_problem(send, 413, message, instance=scope["path"],
                            errors=[issue(["body"], message, "body_too_large")])


async def reply_problem(send: Send, status: int, detail: str, *, instance: str,
                        errors: list[Any] | None = None) -> None:
    """A problem+json answer sent straight from ASGI (outside FastAPI's handlers)."""
    from http import HTTPStatus

    kinds = {400: "bad-request", 413: "too-large", 500: "internal"}
    doc: dict[str, Any] = {
        "type": PROBLEM_TYPE + kinds.get(status, "error"), "title": HTTPStatus(status).phrase,
        "status": status, "detail": detail, "instance": instance,
    }
    if request_id_var.get() is not None:
        doc["request_id"] = request_id_var.get()
    if errors:
        doc["errors"] = [e.model_dump(mode="json") for e in errors]
    body = json.dumps(doc).encode()
    await send({"type": "http.response.start", "status": status, "headers": [
        (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
        (b"content-length", str(len(body)).encode()), (b"connection", b"close"),
    ]})
    await send({"type": "http.response.body", "body": body})
