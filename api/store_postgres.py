"""The PostgreSQL job store (``GCS_STORE=postgresql://...``): the SQLite store's semantics on a
server several service instances share.

Every method is one transaction, so a record is as it was before a change or as it is after it,
never in between (a job is never ``succeeded`` without its result). Beyond the
:class:`~api.store.JobStore` protocol, the store lets instances share the work
(:class:`~api.cluster.ClusteredJobManager` uses it):

- a worker *claims* the oldest waiting job with ``SELECT ... FOR UPDATE SKIP LOCKED``: two
  instances never get the same job;
- a claim has a *lease* that its instance renews; a job whose lease has run out, or whose
  instance has no connection to the server any more (it died: a killed process's connections
  close at once), is put back in the queue (or marked interrupted) by any other instance;
- every change is announced with ``NOTIFY gcs_planner_jobs`` (the job's id and what changed),
  so that instances follow jobs they do not run, and wake up when a job is queued;
- an instance changes a job only while no other instance holds it (a fenced write), so an
  instance that lost its lease cannot overwrite what another has done since.

The schema is made and upgraded by the numbered SQL files in ``api/migrations/`` (a version
table, each migration one transaction under an advisory lock: instances that start together
apply it once). An instance is known to the server by its connections' ``application_name``,
``gcs-planner/<instance id>``.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import socket
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from api.records import (
    ACTIVE_STATES,
    FINAL_STATES,
    IdempotencyRecord,
    JobRecord,
    StoreError,
    UploadRecord,
)

#: The numbered SQL files that make and upgrade the schema.
MIGRATIONS_DIR = Path(__file__).resolve().parent / "migrations"
#: Every instance's connections are named ``APPLICATION_PREFIX + instance id``.
APPLICATION_PREFIX = "gcs-planner/"
#: The channel of the job change notifications.
CHANNEL = "gcs_planner_jobs"
#: Serialises migrations between instances (any constant; "gcs-plan" in ASCII).
_MIGRATION_LOCK = 0x6763732D706C616E
#: The server's clock, seconds since the epoch (leases are compared on one clock).
_NOW = "EXTRACT(EPOCH FROM clock_timestamp())::double precision"
#: The ids of the instances that have a connection to this database now.
_LIVE = (f"SELECT substr(application_name, {len(APPLICATION_PREFIX) + 1}) AS id "
         f"FROM pg_stat_activity WHERE datname = current_database() "
         f"AND starts_with(application_name, '{APPLICATION_PREFIX}')")

_JOB_COLUMNS = (
    "id", "status", "created_at", "updated_at", "started_at", "finished_at", "attempts",
    "scenario_name", "scenario", "progress", "result", "error",
)
_JSON_COLUMNS = {"scenario", "progress", "result"}
_UPDATABLE = {"status", "started_at", "finished_at", "attempts", "progress", "result", "error"}
_SUMMARY = ("id, status, created_at, updated_at, started_at, finished_at, attempts, "
            "scenario_name, progress, error, (result IS NOT NULL) AS has_result, "
            "(result ->> 'flyable')::boolean AS flyable, "
            "result -> 'unflyable_reasons' ->> 0 AS unflyable_reason")
_SUMMARY_ONLY = ("has_result", "flyable", "unflyable_reason")
_ACTIVE = "status IN ('" + "', '".join(ACTIVE_STATES) + "')"


@dataclass(frozen=True)
class Migration:
    version: int
    name: str
    sql: str


def migrations() -> list[Migration]:
    """``api/migrations/NNNN_name.sql``, in order."""
    found = []
    for entry in MIGRATIONS_DIR.iterdir():
        match = re.fullmatch(r"(\d{4})_(\w+)\.sql", entry.name)
        if match:
            found.append(Migration(int(match.group(1)), match.group(2), entry.read_text("utf-8")))
    found.sort(key=lambda m: m.version)
    if [m.version for m in found] != list(range(1, len(found) + 1)):
        raise StoreError(f"the migrations are not numbered 1, 2, ...: {[m.version for m in found]}")
    return found


def redact(url: str) -> str:
    """The store URL without its password (for messages and logs)."""
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


def default_instance_id() -> str:
    """Unique per process: host, pid and a random part (a restarted process is another
    instance, so its predecessor's jobs are recognised as orphaned)."""
    host = re.sub(r"[^A-Za-z0-9.-]", "-", socket.gethostname())[:24]
    return f"{host}-{os.getpid()}-{secrets.token_hex(3)}"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _dump(value: Any) -> str | None:
    return None if value is None else json.dumps(value, allow_nan=False)


def _job(row: dict[str, Any]) -> JobRecord:
    values = {key: row[key] for key in row if key in _JOB_COLUMNS or key in _SUMMARY_ONLY}
    if "result" in values:
        values["has_result"] = values["result"] is not None
    if values.get("scenario") is None:
        values["scenario"] = {}
    return JobRecord(**values)


@dataclass(frozen=True)
class Claim:
    """A job this instance has claimed, and whether a cancel was asked for before."""

    record: JobRecord
    cancel_requested: bool


@dataclass(frozen=True)
class Recovered:
    """A job another instance left behind: what it was and what it is now."""

    id: str
    was: str
    status: str
    error: str | None


class PostgresJobStore:
    """Jobs, results, uploads and idempotency keys in PostgreSQL (psycopg 3, a connection
    pool). ``instance_id`` names this instance to the others (default: unique per process)."""

    #: Several instances may share this store (the service then runs a ClusteredJobManager).
    shared = True

    def __init__(self, url: str, *, instance_id: str | None = None, pool_size: int = 4,
                 connect_timeout_s: float = 10.0) -> None:
        import psycopg
        from psycopg.rows import dict_row
        from psycopg_pool import ConnectionPool

        self.url = url
        self.instance_id = instance_id or default_instance_id()
        self.application_name = (APPLICATION_PREFIX + self.instance_id)[:63]
        self.connect_kwargs: dict[str, Any] = {
            "application_name": self.application_name,
            "connect_timeout": max(1, round(connect_timeout_s)),
        }
        try:
            with psycopg.connect(url, **self.connect_kwargs) as conn:
                self.schema_version = _migrate(conn)
        except psycopg.Error as exc:
            raise StoreError(f"cannot open the job store {redact(url)}: "
                             f"{_one_line(exc)}") from None
        self._pool: ConnectionPool[Any] = ConnectionPool(
            url, min_size=1, max_size=max(1, pool_size),
            kwargs={**self.connect_kwargs, "row_factory": dict_row},
            open=False, name="gcs-planner-store", timeout=30.0,
        )
        try:
            self._pool.open(wait=True, timeout=connect_timeout_s)
        except Exception as exc:
            self._pool.close()
            raise StoreError(f"cannot open the job store {redact(url)}: {exc}") from None

    # -- plumbing -------------------------------------------------------------------------------
    @contextmanager
    def _tx(self, what: str) -> Iterator[Any]:
        """One transaction on a pooled connection (committed at the end, rolled back on any
        error); database errors become StoreError naming ``what``."""
        import psycopg
        from psycopg_pool import PoolTimeout

        try:
            with self._pool.connection() as conn:
                yield conn
        except psycopg.Error as exc:
            raise StoreError(f"cannot {what}: {_one_line(exc)}") from None
        except PoolTimeout as exc:
            raise StoreError(f"cannot {what}: {exc}") from None

    @staticmethod
    def _notify(conn: Any, job_id: str, event: str, status: str | None = None) -> None:
        """Announce a change (delivered when the transaction commits, not before)."""
        payload = json.dumps({"id": job_id, "event": event, "status": status})
        conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, payload))

    # -- jobs -----------------------------------------------------------------------------------
    def add_job(self, job: JobRecord) -> None:
        values = {f.name: getattr(job, f.name) for f in fields(job) if f.name in _JOB_COLUMNS}
        values["updated_at"] = job.updated_at or job.created_at
        for key in _JSON_COLUMNS:
            values[key] = _dump(values[key])
        columns = ", ".join((*_JOB_COLUMNS, "submitted_by"))
        marks = ", ".join("%s::json" if c in _JSON_COLUMNS else "%s"
                          for c in (*_JOB_COLUMNS, "submitted_by"))
        with self._tx(f"add job {job.id}") as conn:
            conn.execute(f"INSERT INTO jobs ({columns}) VALUES ({marks})",
                         (*(values[c] for c in _JOB_COLUMNS), self.instance_id))
            self._notify(conn, job.id, "queued" if job.status == "queued" else "status",
                         job.status)

    def get_job(self, job_id: str) -> JobRecord | None:
        with self._tx(f"read job {job_id}") as conn:
            row = conn.execute(f"SELECT {', '.join(_JOB_COLUMNS)} FROM jobs WHERE id = %s",
                               (job_id,)).fetchone()
        return _job(row) if row else None

    def update_job(self, job_id: str, **changes: Any) -> JobRecord | None:
        """Set some columns in one transaction; the job as it now is. Fenced: a job another
        instance holds is not changed (None), so an instance that lost its claim cannot
        overwrite what the new holder does. A final state ends the claim."""
        unknown = set(changes) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update job columns {sorted(unknown)}")
        values = dict(changes)
        for key in _JSON_COLUMNS & set(values):
            values[key] = _dump(values[key])
        values["updated_at"] = time.time()
        assignments = ", ".join(f"{key} = %s::json" if key in _JSON_COLUMNS else f"{key} = %s"
                                for key in values)
        if changes.get("status") in FINAL_STATES:
            assignments += ", owner = NULL, lease_until = NULL"
        event = "status" if "status" in changes else "update"
        with self._tx(f"update job {job_id}") as conn:
            row = conn.execute(
                f"UPDATE jobs SET {assignments} WHERE id = %s AND (owner IS NULL OR owner = %s) "
                f"RETURNING {', '.join(_JOB_COLUMNS)}",
                (*values.values(), job_id, self.instance_id),
            ).fetchone()
            if row is None:
                return None
            self._notify(conn, job_id, event, row["status"])
        return _job(row)

    def write_progress(self, job_id: str, progress: dict[str, Any]) -> bool:
        """A running job's latest progress, from the instance that runs it (False: it does
        not, or the job is no longer running)."""
        with self._tx(f"record the progress of job {job_id}") as conn:
            row = conn.execute(
                "UPDATE jobs SET progress = %s::json, updated_at = %s WHERE id = %s AND "
                "owner = %s AND status = 'running' RETURNING 1",
                (_dump(progress), time.time(), job_id, self.instance_id)).fetchone()
            if row is not None:
                self._notify(conn, job_id, "progress", "running")
        return row is not None

    def get_summary(self, job_id: str) -> JobRecord | None:
        """The job without its scenario and result (``has_result`` says if it has one)."""
        with self._tx(f"read job {job_id}") as conn:
            row = conn.execute(f"SELECT {_SUMMARY} FROM jobs WHERE id = %s",
                               (job_id,)).fetchone()
        return _job(row) if row else None

    def list_jobs(self, *, status: str | None = None, limit: int = 100, offset: int = 0
                  ) -> list[JobRecord]:
        where, args = ("WHERE status = %s", (status,)) if status else ("", ())
        with self._tx("list jobs") as conn:
            rows = conn.execute(
                f"SELECT {_SUMMARY} FROM jobs {where} ORDER BY created_at DESC, id DESC "
                "LIMIT %s OFFSET %s", (*args, limit, offset)).fetchall()
        return [_job(row) for row in rows]

    def count_jobs(self, *, status: str | None = None) -> int:
        where, args = ("WHERE status = %s", (status,)) if status else ("", ())
        with self._tx("count jobs") as conn:
            row = conn.execute(f"SELECT COUNT(*) AS n FROM jobs {where}", args).fetchone()
        return int(row["n"])

    def unfinished_jobs(self) -> list[JobRecord]:
        with self._tx("list unfinished jobs") as conn:
            rows = conn.execute(f"SELECT {', '.join(_JOB_COLUMNS)} FROM jobs WHERE {_ACTIVE} "
                                "ORDER BY created_at, id").fetchall()
        return [_job(row) for row in rows]

    def count_by_status(self) -> dict[str, int]:
        with self._tx("count jobs") as conn:
            rows = conn.execute("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status")
            return {str(row["status"]): int(row["n"]) for row in rows}

    @staticmethod
    def _delete(conn: Any, job_ids: Sequence[str]) -> None:
        """Inside a transaction: the jobs, their uploads and every key that names them."""
        ids = list(job_ids)
        conn.execute("DELETE FROM idempotency WHERE scope = ANY(%s) OR resource = ANY(%s)",
                     ([f"upload:{i}" for i in ids], ids))
        conn.execute("DELETE FROM uploads WHERE job_id = ANY(%s)", (ids,))
        conn.execute("DELETE FROM jobs WHERE id = ANY(%s)", (ids,))

    def delete_job(self, job_id: str) -> bool:
        with self._tx(f"delete job {job_id}") as conn:
            found = conn.execute("SELECT 1 FROM jobs WHERE id = %s FOR UPDATE",
                                 (job_id,)).fetchone() is not None
            self._delete(conn, [job_id])
        return found

    def prune_jobs(self, finished_before: float) -> list[str]:
        with self._tx("prune jobs") as conn:
            ids = [row["id"] for row in conn.execute(
                "SELECT id FROM jobs WHERE status = ANY(%s) AND finished_at < %s "
                "ORDER BY id FOR UPDATE", (list(FINAL_STATES), finished_before))]
            if ids:
                self._delete(conn, ids)
        return ids

    # -- idempotency keys -----------------------------------------------------------------------
    def claim_key(self, record: IdempotencyRecord, *, expires_before: float
                  ) -> IdempotencyRecord | None:
        with self._tx("record an idempotency key") as conn:
            conn.execute("DELETE FROM idempotency WHERE created_at < %s", (expires_before,))
            inserted = conn.execute(
                "INSERT INTO idempotency (scope, key, fingerprint, created_at, resource) "
                "VALUES (%s, %s, %s, %s, %s) ON CONFLICT (scope, key) DO NOTHING RETURNING 1",
                (record.scope, record.key, record.fingerprint, record.created_at,
                 record.resource)).fetchone()
            if inserted is not None:
                return None
            row = conn.execute(
                "SELECT scope, key, fingerprint, created_at, resource, status FROM idempotency "
                "WHERE scope = %s AND key = %s", (record.scope, record.key)).fetchone()
        return IdempotencyRecord(**row)

    def settle_key(self, scope: str, key: str, resource: str, status: int) -> None:
        with self._tx("settle an idempotency key") as conn:
            conn.execute("UPDATE idempotency SET resource = %s, status = %s "
                         "WHERE scope = %s AND key = %s", (resource, status, scope, key))

    def release_key(self, scope: str, key: str) -> None:
        with self._tx("release an idempotency key") as conn:
            conn.execute("DELETE FROM idempotency WHERE scope = %s AND key = %s", (scope, key))

    # -- uploads --------------------------------------------------------------------------------
    def add_upload(self, upload: UploadRecord) -> None:
        names = [f.name for f in fields(upload)]
        values = [_dump(getattr(upload, n)) if n == "forced_reasons" else getattr(upload, n)
                  for n in names]
        marks = ", ".join("%s::json" if n == "forced_reasons" else "%s" for n in names)
        with self._tx(f"record upload {upload.id}") as conn:
            conn.execute(f"INSERT INTO uploads ({', '.join(names)}) VALUES ({marks})", values)

    def list_uploads(self, job_id: str) -> list[UploadRecord]:
        names = [f.name for f in fields(UploadRecord)]
        with self._tx(f"list the uploads of job {job_id}") as conn:
            rows = conn.execute(f"SELECT {', '.join(names)} FROM uploads WHERE job_id = %s "
                                "ORDER BY created_at, id", (job_id,)).fetchall()
        return [UploadRecord(**{**row, "forced_reasons": row["forced_reasons"] or []})
                for row in rows]

    # -- sharing the work between instances -----------------------------------------------------
    def claim_next(self, lease_s: float) -> Claim | None:
        """Claim the oldest job nobody has claimed for this instance, for ``lease_s`` seconds
        (it stays ``queued`` until the worker starts it); None when none waits."""
        with self._tx("claim a job") as conn:
            row = conn.execute(
                f"UPDATE jobs SET owner = %s, lease_until = {_NOW} + %s WHERE id = ("
                "  SELECT id FROM jobs WHERE status = 'queued' AND owner IS NULL"
                "  ORDER BY created_at, id LIMIT 1 FOR UPDATE SKIP LOCKED) "
                f"RETURNING {', '.join(_JOB_COLUMNS)}, cancel_requested",
                (self.instance_id, lease_s)).fetchone()
        return Claim(_job(row), bool(row["cancel_requested"])) if row else None

    def renew_leases(self, job_ids: Sequence[str], lease_s: float
                     ) -> tuple[set[str], set[str]]:
        """Extend this instance's claims on ``job_ids``: the ids it still holds, and those of
        them that someone asked to cancel."""
        if not job_ids:
            return set(), set()
        with self._tx("renew job leases") as conn:
            rows = conn.execute(
                f"UPDATE jobs SET lease_until = {_NOW} + %s WHERE owner = %s AND id = ANY(%s) "
                f"AND {_ACTIVE} RETURNING id, cancel_requested",
                (lease_s, self.instance_id, list(job_ids))).fetchall()
        return {r["id"] for r in rows}, {r["id"] for r in rows if r["cancel_requested"]}

    def release_jobs(self) -> list[str]:
        """Give back every unfinished job this instance holds (it stops): others claim them."""
        with self._tx("release jobs") as conn:
            ids = [r["id"] for r in conn.execute(
                f"UPDATE jobs SET owner = NULL, lease_until = NULL WHERE owner = %s AND {_ACTIVE} "
                "RETURNING id", (self.instance_id,))]
            for job_id in ids:
                self._notify(conn, job_id, "queued", "queued")
        return ids

    def recover_orphans(self, *, resume: bool, max_attempts: int) -> list[Recovered]:
        """Jobs whose instance is gone (no connection left) or whose lease ran out: back to the
        queue when ``resume`` and they have been started fewer than ``max_attempts`` times,
        else ``interrupted`` with the reason. Without ``resume``, jobs still waiting that an
        instance now gone accepted are interrupted too (what a restart without resume does to
        one instance's queue)."""
        now = time.time()
        out: list[Recovered] = []
        with self._tx("recover orphaned jobs") as conn:
            rows = conn.execute(
                f"SELECT id, status, attempts FROM jobs WHERE {_ACTIVE} AND ("
                f"  (owner IS NOT NULL AND (lease_until < {_NOW} OR owner NOT IN ({_LIVE})))"
                f"  OR (%s AND owner IS NULL AND submitted_by IS NOT NULL"
                f"      AND submitted_by NOT IN ({_LIVE}))"
                ") ORDER BY created_at, id FOR UPDATE OF jobs SKIP LOCKED",
                (not resume,)).fetchall()
            for row in rows:
                job_id, was, attempts = row["id"], row["status"], row["attempts"]
                if resume and attempts < max_attempts:
                    conn.execute("UPDATE jobs SET status = 'queued', progress = NULL, "
                                 "owner = NULL, lease_until = NULL, updated_at = %s "
                                 "WHERE id = %s", (now, job_id))
                    self._notify(conn, job_id, "queued", "queued")
                    out.append(Recovered(job_id, was, "queued", None))
                    continue
                if attempts >= max_attempts:
                    reason = f"interrupted: started {attempts} times without finishing"
                else:
                    reason = f"interrupted: the service stopped while the job was {was}"
                conn.execute("UPDATE jobs SET status = 'interrupted', error = %s, "
                             "finished_at = %s, updated_at = %s, owner = NULL, "
                             "lease_until = NULL WHERE id = %s", (reason, now, now, job_id))
                self._notify(conn, job_id, "status", "interrupted")
                out.append(Recovered(job_id, was, "interrupted", reason))
        return out

    def cancel_waiting(self, job_id: str, error: str) -> JobRecord | None:
        """Cancel the job if it is queued and nobody has claimed it (None otherwise)."""
        now = time.time()
        with self._tx(f"cancel job {job_id}") as conn:
            row = conn.execute(
                "UPDATE jobs SET status = 'cancelled', error = %s, finished_at = %s, "
                "updated_at = %s, cancel_requested = TRUE WHERE id = %s AND status = 'queued' "
                f"AND owner IS NULL RETURNING {', '.join(_JOB_COLUMNS)}",
                (error, now, now, job_id)).fetchone()
            if row is not None:
                self._notify(conn, job_id, "status", "cancelled")
        return _job(row) if row else None

    def request_cancel(self, job_id: str) -> bool:
        """Ask whoever runs the job to cancel it; False when it is not active."""
        with self._tx(f"cancel job {job_id}") as conn:
            row = conn.execute(f"UPDATE jobs SET cancel_requested = TRUE WHERE id = %s AND "
                               f"{_ACTIVE} RETURNING status", (job_id,)).fetchone()
            if row is not None:
                self._notify(conn, job_id, "cancel", row["status"])
        return row is not None

    def live_instances(self) -> list[str]:
        """The ids of the instances connected to this store now."""
        with self._tx("list instances") as conn:
            return sorted({row["id"] for row in conn.execute(_LIVE)})

    def close(self) -> None:
        self._pool.close()


def _migrate(conn: Any) -> int:
    """Apply the migrations this database has not seen, each in one transaction, under an
    advisory lock (instances that start together apply each once); the schema version."""
    known = migrations()
    with conn.transaction():
        conn.execute("SELECT pg_advisory_xact_lock(%s)", (_MIGRATION_LOCK,))
        conn.execute("CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY "
                     "KEY, name TEXT NOT NULL, applied_at TIMESTAMPTZ NOT NULL DEFAULT now())")
        applied = {row[0] for row in conn.execute("SELECT version FROM schema_migrations")}
    newest = max(applied, default=0)
    if newest > len(known):
        raise StoreError(f"job store schema version {newest}, this service reads up to "
                         f"{len(known)}: upgrade the service")
    for migration in known:
        if migration.version in applied:
            continue
        with conn.transaction():
            conn.execute("SELECT pg_advisory_xact_lock(%s)", (_MIGRATION_LOCK,))
            if conn.execute("SELECT 1 FROM schema_migrations WHERE version = %s",
                            (migration.version,)).fetchone():
                continue  # another instance applied it meanwhile
            conn.execute(migration.sql)
            conn.execute("INSERT INTO schema_migrations (version, name) VALUES (%s, %s)",
                         (migration.version, migration.name))
    return len(known)
