"""Structured logs: one JSON object per line with the request id, the job id, the duration and
the status where they apply (``--log-format text`` gives the classic line instead).

The request id and the job id travel in context variables: the request middleware sets the
first, the job manager the second, and every log record made meanwhile carries them.
"""

from __future__ import annotations

import json
import logging
import time
from contextvars import ContextVar
from typing import Any

request_id_var: ContextVar[str | None] = ContextVar("gcs_request_id", default=None)
job_id_var: ContextVar[str | None] = ContextVar("gcs_job_id", default=None)

#: Attributes of a LogRecord that are the record itself, not something a caller added.
_STANDARD = set(vars(logging.makeLogRecord({}))) | {"message", "asctime", "taskName",
                                                     "color_message"}  # uvicorn's ANSI copy


class JsonLines(logging.Formatter):
    """``{"ts", "level", "logger", "msg", "request_id"?, "job_id"?, ...extra}`` on one line."""

    def format(self, record: logging.LogRecord) -> str:
        doc: dict[str, Any] = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        for name, var in (("request_id", request_id_var), ("job_id", job_id_var)):
            value = getattr(record, name, None) or var.get()
            if value is not None:
                doc[name] = value
        for key, value in vars(record).items():
            if key not in _STANDARD and key not in doc:
                doc[key] = value
        if record.exc_info:
            doc["exception"] = self.formatException(record.exc_info)
        return json.dumps(doc, default=str, separators=(",", ":"))


def configure(level: str = "info", fmt: str = "json") -> None:
    """Send every log record of the process to stderr, as JSON lines or as text."""
    handler = logging.StreamHandler()
    handler.setFormatter(JsonLines() if fmt == "json" else logging.Formatter(
        "%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).handlers[:] = []
        logging.getLogger(name).propagate = True
