"""Conditional GET and HEAD for documents that are built whole (a job, a mission export): a weak
ETag of the body (weak, so that it holds through gzip), 304 for a matching If-None-Match, and a
HEAD answer with the GET's headers and no body."""

from __future__ import annotations

import hashlib

from fastapi import Request, Response


def etag_of(body: bytes) -> str:
    return f'W/"{hashlib.sha256(body).hexdigest()[:32]}"'


def matches(if_none_match: str | None, etag: str) -> bool:
    """RFC 9110 weak comparison of ``etag`` with an If-None-Match list (or ``*``)."""
    if not if_none_match:
        return False
    wanted = etag.removeprefix("W/")
    for tag in if_none_match.split(","):
        tag = tag.strip()
        if tag == "*" or tag.removeprefix("W/") == wanted:
            return True
    return False


def conditional(request: Request, body: bytes, media_type: str,
                headers: dict[str, str] | None = None) -> Response:
    """The answer to GET or HEAD ``request`` for a document whose bytes are ``body``."""
    etag = etag_of(body)
    common = {"ETag": etag, "Cache-Control": "no-cache", **(headers or {})}
    if matches(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers={"ETag": etag, "Cache-Control": "no-cache"})
    if request.method == "HEAD":
        return Response(b"", media_type=media_type,
                        headers={**common, "Content-Length": str(len(body))})
    return Response(body, media_type=media_type, headers=common)
