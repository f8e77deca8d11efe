"""The job stores: round trips and atomic updates (on both stores), a SQLite write killed
half-way, schema versions, store URLs."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from api.store import (
    JobRecord,
    JobStore,
    SqliteJobStore,
    StoreError,
    UploadRecord,
    open_store,
)
from api.uploads import endpoint_allowed


def _job(job_id: str, created: float, status: str = "queued") -> JobRecord:
    return JobRecord(id=job_id, status=status, created_at=created, scenario={"name": job_id},
                     scenario_name=job_id)


def test_a_job_reads_back_as_it_was_written(job_store: JobStore) -> None:
    store = job_store
    store.add_job(_job("a", 1.0))
    record = store.get_job("a")
    assert record is not None
    assert record.status == "queued" and record.scenario == {"name": "a"}
    assert record.result is None and not record.has_result
    assert store.get_job("nope") is None


def test_an_update_sets_status_and_result_together(job_store: JobStore) -> None:
    store = job_store
    store.add_job(_job("a", 1.0))
    after = store.update_job("a", status="succeeded", result={"version": 1}, finished_at=2.0)
    assert after is not None and after.status == "succeeded" and after.result == {"version": 1}
    assert store.update_job("missing", status="failed") is None
    with pytest.raises(ValueError, match="cannot update"):
        store.update_job("a", id="b")


def test_a_result_with_nan_is_refused_and_leaves_the_job_unchanged(job_store: JobStore) -> None:
    store = job_store
    store.add_job(_job("a", 1.0))
    with pytest.raises(ValueError):
        store.update_job("a", status="succeeded", result={"x": float("nan")})
    record = store.get_job("a")
    assert record is not None and record.status == "queued"


def test_listing_is_newest_first_without_documents_and_counts_by_status(
        job_store: JobStore) -> None:
    store = job_store
    for k in range(5):
        store.add_job(_job(f"j{k}", float(k), "succeeded" if k % 2 else "queued"))
    store.update_job("j1", result={"big": "document"})
    listed = store.list_jobs(limit=3)
    assert [job.id for job in listed] == ["j4", "j3", "j2"]
    assert all(job.result is None and job.scenario == {} for job in listed)
    assert [job.id for job in store.list_jobs(status="succeeded")] == ["j3", "j1"]
    assert store.list_jobs(status="succeeded")[1].has_result
    assert store.count_jobs() == 5 and store.count_jobs(status="queued") == 3
    assert [job.id for job in store.unfinished_jobs()] == ["j0", "j2", "j4"]


def test_upload_outcomes_are_kept_per_job(job_store: JobStore) -> None:
    store = job_store
    store.add_job(_job("a", 1.0, "succeeded"))
    store.add_upload(UploadRecord(id="u1", job_id="a", created_at=3.0,
                                  endpoint="udpout:127.0.0.1:14550", verify=True,
                                  status="succeeded", ack="MAV_MISSION_ACCEPTED", verified=True,
                                  items=9, elapsed_s=0.2))
    (upload,) = store.list_uploads("a")
    assert upload.verified is True and upload.items == 9 and upload.partial is False
    assert store.list_uploads("b") == []


def test_a_write_killed_half_way_leaves_the_record_as_it_was(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    store = SqliteJobStore(path)
    store.add_job(_job("a", 1.0, "running"))
    store.close()
    # another process starts the same update the service makes, and dies before it commits
    script = textwrap.dedent(f"""
        import os, signal, sqlite3
        db = sqlite3.connect({str(path)!r}, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("BEGIN IMMEDIATE")
        db.execute("UPDATE jobs SET status = 'succeeded', result = ? WHERE id = 'a'",
                   ('{{"version": 1, "path": [' + '[1, 2, 3],' * 20000 + '[0, 0, 0]]}}',))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    killed = subprocess.run([sys.executable, "-c", script], check=False)
    assert killed.returncode == -9
    reopened = SqliteJobStore(path)
    record = reopened.get_job("a")
    assert record is not None and record.status == "running" and record.result is None
    assert reopened.unfinished_jobs()[0].id == "a"


def test_a_store_of_another_schema_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    SqliteJobStore(path).close()
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    with pytest.raises(StoreError, match="schema version 99"):
        SqliteJobStore(path)


def test_store_urls_name_sqlite_files_and_nothing_else(tmp_path: Path) -> None:
    assert isinstance(open_store(f"sqlite:///{tmp_path}/a.db"), SqliteJobStore)
    assert isinstance(open_store("sqlite://:memory:"), SqliteJobStore)
    assert isinstance(open_store(str(tmp_path / "b.db")), SqliteJobStore)
    with pytest.raises(StoreError, match="sqlite:// and postgresql:// are built in"):
        open_store("mysql://db/jobs")


@pytest.mark.parametrize("endpoint,allow,allowed", [
    ("udpout:127.0.0.1:14550", ["127.0.0.0/8"], True),
    ("udpout:127.9.9.9:14550", ["127.0.0.0/8"], True),
    ("udpout:10.0.0.1:14550", ["127.0.0.0/8", "::1", "localhost"], False),
    ("tcp:localhost:5760", ["localhost"], True),
    ("tcp:LocalHost:5760", ["localhost"], True),
    ("tcp:sitl:5760", ["sitl:5760"], True),
    ("tcp:sitl:5761", ["sitl:5760"], False),
    ("udpout:[::1]:14550", ["::1"], False),  # pymavlink opens IPv4 sockets only
    ("udpout:192.168.1.20:14550", ["192.168.1.0/24"], True),
    ("udpout:localhost.evil.com:14550", ["localhost"], False),
    ("udpout:127.0.0.1:14550", [], False),
    # a serial device (a telemetry radio) only when named exactly, whatever its baud rate
    ("/dev/ttyUSB0:57600", ["/dev/ttyUSB0"], True),
    ("/dev/ttyUSB0,115200", ["127.0.0.0/8", "/dev/ttyUSB0"], True),
    ("/dev/ttyUSB0:57600", ["127.0.0.0/8", "::1", "localhost"], False),
    ("/dev/ttyUSB1:57600", ["/dev/ttyUSB0"], False),
    ("/dev/ttyUSB0:57600", ["/dev/ttyUSB"], False),
    ("/dev/ttyUSB0:57600", ["/dev/ttyusb0"], False),
    ("/dev/ttyUSB0:57600", ["0.0.0.0/0"], False),
])
def test_the_allow_list_matches_hosts_ports_and_networks(endpoint: str, allow: list[str],
                                                          allowed: bool) -> None:
    assert endpoint_allowed(endpoint, allow) is allowed
