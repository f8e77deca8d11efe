"""Durable job store: jobs, their results and upload outcomes.

:class:`JobStore` is the one interface the service uses; :class:`SqliteJobStore` is the default
implementation. Every write is one transaction (SQLite WAL, ``synchronous=FULL``), so a crash at
any point leaves each record as it was before the write or as it is after it, never in between:
a job is never ``succeeded`` without its result. :func:`open_store` maps a store URL to an
implementation: PostgreSQL (api/store_postgres.py), shared by several instances, is the other.

The store is synchronous; :class:`AsyncStore` runs every call on one dedicated thread so that
neither the event loop nor a disk flush ever waits for the other.
"""

from __future__ import annotations

import asyncio
import json
import sqlite3
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields
from pathlib import Path
from typing import Any, Protocol, TypeVar

from api.records import (
    ACTIVE_STATES,
    FINAL_STATES,
    STATES,
    IdempotencyRecord,
    JobRecord,
    StoreError,
    UploadRecord,
)

T = TypeVar("T")


class JobStore(Protocol):
    """What the service needs from a store. Each method is one atomic operation."""

    def add_job(self, job: JobRecord) -> None: ...

    def get_job(self, job_id: str) -> JobRecord | None: ...

    def update_job(self, job_id: str, **changes: Any) -> JobRecord | None:
        """Set some columns of a job in one transaction; the job as it now is (None: unknown)."""
        ...

    def list_jobs(
        self, *, status: str | None = None, limit: int = 100, offset: int = 0
    ) -> list[JobRecord]:
        """Newest first, without scenario and result documents (``has_result`` says if any)."""
        ...

    def count_jobs(self, *, status: str | None = None) -> int: ...

    def unfinished_jobs(self) -> list[JobRecord]:
        """Jobs left queued or running, oldest first (what a restart must resume)."""
        ...

    def count_by_status(self) -> dict[str, int]:
        """Jobs in each state (states with none left out)."""
        ...

    def delete_job(self, job_id: str) -> bool:
        """Remove a job with its uploads and idempotency keys; False when there was none."""
        ...

    def prune_jobs(self, finished_before: float) -> list[str]:
        """Remove the jobs that finished before then (as delete_job does); their ids."""
        ...

    def add_upload(self, upload: UploadRecord) -> None: ...

    def list_uploads(self, job_id: str) -> list[UploadRecord]: ...

    def claim_key(self, record: IdempotencyRecord, *, expires_before: float
                  ) -> IdempotencyRecord | None:
        """Remember ``record`` unless its (scope, key) is already known and was made at or
        after ``expires_before``: then the known one (and nothing changes)."""
        ...

    def settle_key(self, scope: str, key: str, resource: str, status: int) -> None:
        """The request of a claimed key has made ``resource`` and was answered ``status``."""
        ...

    def release_key(self, scope: str, key: str) -> None:
        """Forget a claimed key (its request failed: a retry may run it again)."""
        ...

    def close(self) -> None: ...


_JOB_COLUMNS = (
    "id", "status", "created_at", "updated_at", "started_at", "finished_at", "attempts",
    "scenario_name", "scenario", "progress", "result", "error",
)
_JSON_COLUMNS = {"scenario", "progress", "result"}
_UPDATABLE = {"status", "started_at", "finished_at", "attempts", "progress", "result", "error"}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    status TEXT NOT NULL,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    attempts INTEGER NOT NULL DEFAULT 0,
    scenario_name TEXT NOT NULL,
    scenario TEXT NOT NULL,
    progress TEXT,
    result TEXT,
    error TEXT
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, created_at);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs (created_at);
CREATE TABLE IF NOT EXISTS uploads (
    id TEXT PRIMARY KEY,
    job_id TEXT NOT NULL REFERENCES jobs (id),
    created_at REAL NOT NULL,
    endpoint TEXT NOT NULL,
    verify INTEGER NOT NULL,
    status TEXT NOT NULL,
    ack TEXT,
    verified INTEGER,
    items INTEGER NOT NULL,
    partial INTEGER NOT NULL,
    error TEXT,
    elapsed_s REAL NOT NULL,
    forced INTEGER NOT NULL DEFAULT 0,
    forced_reasons TEXT
);
CREATE INDEX IF NOT EXISTS uploads_job ON uploads (job_id, created_at);
CREATE TABLE IF NOT EXISTS idempotency (
    scope TEXT NOT NULL,
    key TEXT NOT NULL,
    fingerprint TEXT NOT NULL,
    created_at REAL NOT NULL,
    resource TEXT,
    status INTEGER,
    PRIMARY KEY (scope, key)
);
CREATE INDEX IF NOT EXISTS jobs_finished ON jobs (finished_at);
"""
SCHEMA_VERSION = "1"


class SqliteJobStore:
    """The default store: one SQLite file, WAL journal, a full fsync on every commit."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        try:
            if str(path) != ":memory:":
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(
                str(path), isolation_level=None, check_same_thread=False, timeout=10.0
            )
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            with self._transaction():
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        self._db.execute(statement)
                row = self._db.execute(
                    "SELECT value FROM meta WHERE key = 'schema_version'"
                ).fetchone()
                if row is None:
                    self._db.execute(
                        "INSERT INTO meta (key, value) VALUES ('schema_version', ?)",
                        (SCHEMA_VERSION,),
                    )
                elif row[0] != SCHEMA_VERSION:
                    raise StoreError(
                        f"{path}: job store schema version {row[0]}, this service reads "
                        f"{SCHEMA_VERSION}"
                    )
                # a store made before uploads recorded whether they were forced
                columns = {r[1] for r in self._db.execute("PRAGMA table_info(uploads)")}
                for column, kind in (("forced", "INTEGER NOT NULL DEFAULT 0"),
                                     ("forced_reasons", "TEXT")):
                    if column not in columns:
                        self._db.execute(f"ALTER TABLE uploads ADD COLUMN {column} {kind}")
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the job store {path}: {exc}") from None

    # -- plumbing -------------------------------------------------------------------------------
    class _Tx:
        def __init__(self, store: SqliteJobStore) -> None:
            self.store = store

        def __enter__(self) -> None:
            self.store._lock.acquire()
            self.store._db.execute("BEGIN IMMEDIATE")

        def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
            try:
                self.store._db.execute("COMMIT" if exc_type is None else "ROLLBACK")
            finally:
                self.store._lock.release()

    def _transaction(self) -> SqliteJobStore._Tx:
        return SqliteJobStore._Tx(self)

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        with self._lock:
            cursor = self._db.execute(sql, args)
            cursor.row_factory = sqlite3.Row
            return list(cursor.fetchall())

    @staticmethod
    def _job_from_row(row: sqlite3.Row) -> JobRecord:
        keys = row.keys()
        values: dict[str, Any] = {}
        for key in keys:
            value = row[key]
            if key in _JSON_COLUMNS:
                value = json.loads(value) if value is not None else None
            values[key] = value
        if values.get("flyable") is not None:
            values["flyable"] = bool(values["flyable"])
        if "result" in values:
            values["has_result"] = values["result"] is not None
        else:
            values["has_result"] = bool(values.pop("has_result_flag", 0))
        if values.get("scenario") is None:
            values["scenario"] = {}
        return JobRecord(**values)

    # -- jobs -----------------------------------------------------------------------------------
    def add_job(self, job: JobRecord) -> None:
        values = {f.name: getattr(job, f.name) for f in fields(job) if f.name in _JOB_COLUMNS}
        values["updated_at"] = job.updated_at or job.created_at
        for key in _JSON_COLUMNS:
            if values[key] is not None:
                values[key] = json.dumps(values[key], allow_nan=False)
        columns = ", ".join(_JOB_COLUMNS)
        marks = ", ".join("?" for _ in _JOB_COLUMNS)
        try:
            with self._transaction():
                self._db.execute(
                    f"INSERT INTO jobs ({columns}) VALUES ({marks})",
                    tuple(values[c] for c in _JOB_COLUMNS),
                )
        except sqlite3.Error as exc:
            raise StoreError(f"cannot add job {job.id}: {exc}") from None

    def get_job(self, job_id: str) -> JobRecord | None:
        rows = self._read(f"SELECT {', '.join(_JOB_COLUMNS)} FROM jobs WHERE id = ?", (job_id,))
        return self._job_from_row(rows[0]) if rows else None

    def update_job(self, job_id: str, **changes: Any) -> JobRecord | None:
        unknown = set(changes) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update job columns {sorted(unknown)}")
        values = dict(changes)
        for key in _JSON_COLUMNS & set(values):
            if values[key] is not None:
                values[key] = json.dumps(values[key], allow_nan=False)
        values["updated_at"] = time.time()
        assignments = ", ".join(f"{key} = ?" for key in values)
        try:
            with self._transaction():
                cursor = self._db.execute(
                    f"UPDATE jobs SET {assignments} WHERE id = ?", (*values.values(), job_id)
                )
                if cursor.rowcount == 0:
                    return None
        except sqlite3.Error as exc:
            raise StoreError(f"cannot update job {job_id}: {exc}") from None
        return self.get_job(job_id)

    _SUMMARY = (
        "id, status, created_at, updated_at, started_at, finished_at, attempts, scenario_name, "
        "progress, error, (result IS NOT NULL) AS has_result_flag, "
        "json_extract(result, '$.flyable') AS flyable, "
        "json_extract(result, '$.unflyable_reasons[0]') AS unflyable_reason"
    )

    def list_jobs(
        self, *, status: str | None = None, limit: int = 100, offset: int = 0
    ) -> list[JobRecord]:
        where, args = ("WHERE status = ?", (status,)) if status else ("", ())
        rows = self._read(
            f"SELECT {self._SUMMARY} FROM jobs {where} ORDER BY created_at DESC, id DESC "
            "LIMIT ? OFFSET ?",
            (*args, limit, offset),
        )
        return [self._job_from_row(row) for row in rows]

    def count_jobs(self, *, status: str | None = None) -> int:
        where, args = ("WHERE status = ?", (status,)) if status else ("", ())
        return int(self._read(f"SELECT COUNT(*) AS n FROM jobs {where}", args)[0]["n"])

    def unfinished_jobs(self) -> list[JobRecord]:
        rows = self._read(
            f"SELECT {', '.join(_JOB_COLUMNS)} FROM jobs WHERE status IN "
            f"({', '.join('?' for _ in ACTIVE_STATES)}) ORDER BY created_at, id", ACTIVE_STATES,
        )
        return [self._job_from_row(row) for row in rows]

    def count_by_status(self) -> dict[str, int]:
        rows = self._read("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status")
        return {str(row["status"]): int(row["n"]) for row in rows}

    def _delete(self, job_ids: list[str]) -> None:
        """Inside a transaction: the jobs, their uploads and every key that names them."""
        for job_id in job_ids:
            self._db.execute("DELETE FROM idempotency WHERE scope = ? OR resource = ?",
                             (f"upload:{job_id}", job_id))
            self._db.execute("DELETE FROM uploads WHERE job_id = ?", (job_id,))
            self._db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))

    def delete_job(self, job_id: str) -> bool:
        try:
            with self._transaction():
                found = self._db.execute("SELECT 1 FROM jobs WHERE id = ?",
                                         (job_id,)).fetchone() is not None
                self._delete([job_id])
        except sqlite3.Error as exc:
            raise StoreError(f"cannot delete job {job_id}: {exc}") from None
        return found

    def prune_jobs(self, finished_before: float) -> list[str]:
        marks = ", ".join("?" for _ in FINAL_STATES)
        try:
            with self._transaction():
                ids = [row[0] for row in self._db.execute(
                    f"SELECT id FROM jobs WHERE status IN ({marks}) AND finished_at < ?",
                    (*FINAL_STATES, finished_before))]
                self._delete(ids)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot prune jobs: {exc}") from None
        return ids

    # -- idempotency keys -----------------------------------------------------------------------
    def claim_key(self, record: IdempotencyRecord, *, expires_before: float
                  ) -> IdempotencyRecord | None:
        try:
            with self._transaction():
                self._db.execute("DELETE FROM idempotency WHERE created_at < ?",
                                 (expires_before,))
                row = self._db.execute(
                    "SELECT scope, key, fingerprint, created_at, resource, status FROM idempotency "
                    "WHERE scope = ? AND key = ?", (record.scope, record.key)).fetchone()
                if row is not None:
                    return IdempotencyRecord(*row)
                self._db.execute(
                    "INSERT INTO idempotency (scope, key, fingerprint, created_at, resource) "
                    "VALUES (?, ?, ?, ?, ?)", (record.scope, record.key, record.fingerprint,
                                               record.created_at, record.resource))
        except sqlite3.Error as exc:
            raise StoreError(f"cannot record an idempotency key: {exc}") from None
        return None

    def settle_key(self, scope: str, key: str, resource: str, status: int) -> None:
        with self._transaction():
            self._db.execute(
                "UPDATE idempotency SET resource = ?, status = ? WHERE scope = ? AND key = ?",
                (resource, status, scope, key))

    def release_key(self, scope: str, key: str) -> None:
        with self._transaction():
            self._db.execute("DELETE FROM idempotency WHERE scope = ? AND key = ?",
                             (scope, key))

    # -- uploads --------------------------------------------------------------------------------
    def add_upload(self, upload: UploadRecord) -> None:
        names = [f.name for f in fields(upload)]
        values = [json.dumps(getattr(upload, name)) if name == "forced_reasons"
                  else getattr(upload, name) for name in names]
        try:
            with self._transaction():
                self._db.execute(
                    f"INSERT INTO uploads ({', '.join(names)}) "
                    f"VALUES ({', '.join('?' for _ in names)})",
                    values,
                )
        except sqlite3.Error as exc:
            raise StoreError(f"cannot record upload {upload.id}: {exc}") from None

    def list_uploads(self, job_id: str) -> list[UploadRecord]:
        rows = self._read(
            "SELECT * FROM uploads WHERE job_id = ? ORDER BY created_at, id", (job_id,)
        )
        out = []
        for row in rows:
            values = dict(zip(row.keys(), tuple(row), strict=True))
            values["verify"] = bool(values["verify"])
            values["partial"] = bool(values["partial"])
            values["forced"] = bool(values["forced"])
            values["forced_reasons"] = json.loads(values["forced_reasons"] or "[]")
            if values["verified"] is not None:
                values["verified"] = bool(values["verified"])
            out.append(UploadRecord(**values))
        return out

    def close(self) -> None:
        with self._lock:
            self._db.close()


def open_store(url: str) -> JobStore:
    """``sqlite:///relative.db``, ``sqlite:////abs/path.db``, ``sqlite://:memory:`` or a bare
    path -> a :class:`SqliteJobStore`; ``postgresql://...`` -> a shared
    :class:`~api.store_postgres.PostgresJobStore`."""
    if url.startswith("sqlite://"):
        rest = url.removeprefix("sqlite://")
        if rest == ":memory:" or rest == "/:memory:":
            return SqliteJobStore(":memory:")
        path = rest[1:] if rest.startswith("/") else rest
        if not path:
            raise StoreError(f"store URL {url!r} names no file")
        return SqliteJobStore(path)
    if url.startswith(("postgresql://", "postgres://")):
        from api.store_postgres import PostgresJobStore

        return PostgresJobStore(url)
    if "://" in url:
        raise StoreError(f"unsupported job store {url.split('://')[0]}://...: sqlite:// and "
                         "postgresql:// are built in")
    return SqliteJobStore(url)


class AsyncStore:
    """A :class:`JobStore` whose calls run on one dedicated thread, awaited from the event loop."""

    def __init__(self, store: JobStore) -> None:
        self.sync = store
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="job-store")

    async def call(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._executor, lambda: fn(*args, **kwargs))

    async def add_job(self, job: JobRecord) -> None:
        await self.call(self.sync.add_job, job)

    async def get_job(self, job_id: str) -> JobRecord | None:
        return await self.call(self.sync.get_job, job_id)

    async def update_job(self, job_id: str, **changes: Any) -> JobRecord | None:
        return await self.call(self.sync.update_job, job_id, **changes)

    async def list_jobs(
        self, *, status: str | None = None, limit: int = 100, offset: int = 0
    ) -> list[JobRecord]:
        return await self.call(self.sync.list_jobs, status=status, limit=limit, offset=offset)

    async def count_jobs(self, *, status: str | None = None) -> int:
        return await self.call(self.sync.count_jobs, status=status)

    async def unfinished_jobs(self) -> list[JobRecord]:
        return await self.call(self.sync.unfinished_jobs)

    async def count_by_status(self) -> dict[str, int]:
        return await self.call(self.sync.count_by_status)

    async def delete_job(self, job_id: str) -> bool:
        return await self.call(self.sync.delete_job, job_id)

    async def prune_jobs(self, finished_before: float) -> list[str]:
        return await self.call(self.sync.prune_jobs, finished_before)

    async def claim_key(self, record: IdempotencyRecord, *, expires_before: float
                        ) -> IdempotencyRecord | None:
        return await self.call(self.sync.claim_key, record, expires_before=expires_before)

    async def settle_key(self, scope: str, key: str, resource: str, status: int) -> None:
        await self.call(self.sync.settle_key, scope, key, resource, status)

    async def release_key(self, scope: str, key: str) -> None:
        await self.call(self.sync.release_key, scope, key)

    async def add_upload(self, upload: UploadRecord) -> None:
        await self.call(self.sync.add_upload, upload)

    async def list_uploads(self, job_id: str) -> list[UploadRecord]:
        return await self.call(self.sync.list_uploads, job_id)

    async def close(self) -> None:
        await self.call(self.sync.close)
        self._executor.shutdown(wait=True)


__all__ = [
    "ACTIVE_STATES", "FINAL_STATES", "STATES", "AsyncStore", "IdempotencyRecord", "JobRecord",
    "JobStore",
    "SqliteJobStore", "StoreError", "UploadRecord", "open_store",
]
