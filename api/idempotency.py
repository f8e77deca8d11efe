"""``Idempotency-Key`` on the POSTs that make something (a job, an upload): the same key with the
same body answers with what the first request made, never makes it twice; the same key with
another body is refused (422); a key whose first request still runs gets 409. Keys are kept
``GCS_IDEMPOTENCY_TTL_S`` and go with their job."""

from __future__ import annotations

import hashlib
import json
import re
import time
from typing import Any

from api.errors import ConflictError, InvalidInput, issue
from api.settings import Settings
from api.store import AsyncStore, IdempotencyRecord

HEADER = "Idempotency-Key"
_KEY = re.compile(r"^[\x21-\x7e]{1,255}$")
#: The header as an OpenAPI parameter.
PARAMETER: dict[str, Any] = {
    "name": HEADER, "in": "header", "required": False,
    "description": "Makes a retry safe: the same key with the same body answers with what "
                   "the first request made (its job or upload, `Idempotent-Replayed: true`), "
                   "never twice; with another body 422; while the first still runs 409. Keys "
                   "are remembered GCS_IDEMPOTENCY_TTL_S (a day by default).",
    "schema": {"type": "string", "minLength": 1, "maxLength": 255,
               "pattern": r"^[\x21-\x7e]+$"},
}


def fingerprint(document: Any) -> str:
    """The body as parsed, canonically: key order and white space do not matter."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


class Idempotency:
    def __init__(self, store: AsyncStore, settings: Settings) -> None:
        self.store = store
        self.settings = settings

    async def begin(self, scope: str, key: str | None, document: Any
                    ) -> IdempotencyRecord | None:
        """Claim ``key`` for this request: None when it is new (run the request), else the
        record of the first request with that key and body (replay it)."""
        if key is None:
            return None
        if not _KEY.match(key):
            raise InvalidInput([issue(["header", "idempotency-key"], "must be 1 to 255 "
                                      "visible ASCII characters", "string_pattern_mismatch")])
        now = time.time()
        known = await self.store.claim_key(
            IdempotencyRecord(scope, key, fingerprint(document), now),
            expires_before=now - self.settings.idempotency_ttl_s)
        if known is None:
            return None
        if known.fingerprint != fingerprint(document):
            raise InvalidInput([issue(["header", "idempotency-key"], "this key was used with "
                                      "another request body; use a new key for a new request",
                                      "idempotency_key_reused")])
        if known.resource is None:
            raise ConflictError("a request with this Idempotency-Key is still running; retry "
                                "when it has finished")
        return known

    async def done(self, scope: str, key: str | None, resource: str, status: int) -> None:
        if key is not None:
            await self.store.settle_key(scope, key, resource, status)

    async def abandon(self, scope: str, key: str | None) -> None:
        if key is not None:
            await self.store.release_key(scope, key)
