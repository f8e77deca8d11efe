"""The PostgreSQL job store on a real server: migrations, a transaction killed half-way, claims
under contention, leases, instances that are gone, fenced writes, notifications. (The
behaviour it shares with the SQLite store is tested on both in tests/api.)"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import psycopg
import pytest

from api.store import JobRecord, StoreError, open_store
from api.store_postgres import CHANNEL, PostgresJobStore, migrations, redact


def _job(job_id: str, created: float, status: str = "queued") -> JobRecord:
    return JobRecord(id=job_id, status=status, created_at=created, scenario={"name": job_id},
                     scenario_name=job_id)


@pytest.fixture
def store(database: str) -> Iterator[PostgresJobStore]:
    opened = PostgresJobStore(database)
    yield opened
    opened.close()


def test_a_postgresql_url_opens_a_shared_store_at_the_newest_schema(database: str) -> None:
    opened = open_store(database)
    try:
        assert isinstance(opened, PostgresJobStore) and opened.shared
        assert opened.schema_version == len(migrations()) >= 1
        assert opened.instance_id in opened.live_instances()
    finally:
        opened.close()


def test_instances_that_start_together_apply_each_migration_once(database: str) -> None:
    with ThreadPoolExecutor(4) as pool:
        stores = list(pool.map(lambda _: PostgresJobStore(database), range(4)))
    for opened in stores:
        opened.close()
    with psycopg.connect(database) as conn:
        rows = conn.execute("SELECT version, name FROM schema_migrations").fetchall()
    assert rows == [(m.version, m.name) for m in migrations()]


def test_a_store_of_a_newer_schema_is_refused(database: str) -> None:
    PostgresJobStore(database).close()
    with psycopg.connect(database) as conn:
        conn.execute("INSERT INTO schema_migrations (version, name) VALUES (99, 'future')")
    with pytest.raises(StoreError, match="schema version 99, this service reads up to"):
        PostgresJobStore(database)


def test_an_unreachable_server_is_a_one_line_error_without_the_password() -> None:
    url = "postgresql://planner:s3cret@127.0.0.1:1/jobs"
    with pytest.raises(StoreError) as caught:
        open_store(url)
    message = str(caught.value)
    assert "s3cret" not in message and "planner:***@127.0.0.1:1/jobs" in message
    assert "\n" not in message
    assert redact("postgresql://u@h/db") == "postgresql://u@h/db"


def test_a_transaction_killed_half_way_leaves_the_record_as_it_was(
        store: PostgresJobStore, database: str) -> None:
    store.add_job(_job("a", 1.0, "running"))
    # another process starts the update the service makes and dies before it commits
    script = textwrap.dedent(f"""
        import os, signal, psycopg
        conn = psycopg.connect({database!r})
        conn.execute("UPDATE jobs SET status = 'succeeded', result = %s::json WHERE id = 'a'",
                     ('{{"version": 1, "path": [' + '[1, 2, 3],' * 20000 + '[0, 0, 0]]}}',))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    killed = subprocess.run([sys.executable, "-c", script], check=False)
    assert killed.returncode == -9
    record = store.get_job("a")
    assert record is not None and record.status == "running" and record.result is None


def test_concurrent_claims_never_hand_out_one_job_twice(database: str) -> None:
    stores = [PostgresJobStore(database, pool_size=4) for _ in range(2)]
    try:
        for k in range(120):
            stores[0].add_job(_job(f"j{k:03d}", float(k)))
        claimed: list[tuple[str, str]] = []
        lock = threading.Lock()

        def drain(store: PostgresJobStore) -> None:
            while (claim := store.claim_next(30.0)) is not None:
                with lock:
                    claimed.append((claim.record.id, store.instance_id))

        with ThreadPoolExecutor(8) as pool:
            list(pool.map(drain, [stores[k % 2] for k in range(8)]))
        assert Counter(job_id for job_id, _ in claimed) == Counter(
            f"j{k:03d}" for k in range(120))
        assert {owner for _, owner in claimed} == {s.instance_id for s in stores}
    finally:
        for opened in stores:
            opened.close()


def test_the_oldest_waiting_job_is_claimed_first_and_stays_queued(
        store: PostgresJobStore) -> None:
    store.add_job(_job("late", 2.0))
    store.add_job(_job("early", 1.0))
    claim = store.claim_next(30.0)
    assert claim is not None and claim.record.id == "early"
    assert claim.record.status == "queued" and not claim.cancel_requested
    assert store.count_jobs(status="queued") == 2  # claimed, not started yet


def test_the_jobs_of_an_instance_that_is_gone_are_queued_again(
        store: PostgresJobStore, database: str) -> None:
    store.add_job(_job("a", 1.0))
    script = textwrap.dedent(f"""
        import os, signal
        from api.store_postgres import PostgresJobStore
        other = PostgresJobStore({database!r})
        assert other.claim_next(30.0).record.id == "a"
        other.update_job("a", status="running", attempts=1, started_at=5.0)
        print(other.instance_id, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    killed = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True,
                            text=True)
    assert killed.returncode == -9, killed.stderr
    gone = killed.stdout.strip()

    def recovered() -> list[Any]:
        return store.recover_orphans(resume=True, max_attempts=3)

    deadline = time.monotonic() + 30
    found = recovered()
    while not found and time.monotonic() < deadline:  # the server notices the closed socket
        time.sleep(0.1)
        found = recovered()
    assert gone not in store.live_instances()
    assert [(r.id, r.was, r.status) for r in found] == [("a", "running", "queued")]
    record = store.get_job("a")
    assert record is not None and record.status == "queued" and record.attempts == 1
    claim = store.claim_next(30.0)
    assert claim is not None and claim.record.id == "a"


def test_a_lapsed_lease_hands_the_job_over_and_fences_out_its_old_holder(
        database: str) -> None:
    slow, other = PostgresJobStore(database), PostgresJobStore(database)
    try:
        slow.add_job(_job("a", 1.0))
        assert slow.claim_next(0.2) is not None
        assert slow.update_job("a", status="running", attempts=1) is not None
        time.sleep(0.4)  # the holder is alive but did not renew in time
        assert [r.status for r in other.recover_orphans(resume=True, max_attempts=3)] == [
            "queued"]
        assert other.claim_next(30.0) is not None
        assert slow.renew_leases(["a"], 30.0) == (set(), set())  # it learns it lost the job
        assert slow.update_job("a", status="succeeded", result={"late": True}) is None
        assert slow.write_progress("a", {"generation": 9}) is False
        record = other.update_job("a", status="running", attempts=2)
        assert record is not None and record.result is None and record.attempts == 2
    finally:
        slow.close()
        other.close()


def test_a_job_started_too_often_or_without_resume_is_interrupted(database: str) -> None:
    store = PostgresJobStore(database)
    gone = PostgresJobStore(database)
    try:
        for k, attempts in enumerate((3, 1)):
            store.add_job(_job(f"run{k}", float(k)))
            assert store.claim_next(0.1) is not None
            store.update_job(f"run{k}", status="running", attempts=attempts)
        gone.add_job(_job("waiting-gone", 5.0))  # accepted by an instance that then stops
        store.add_job(_job("waiting-live", 6.0))
        gone.close()
        time.sleep(0.3)
        found = {r.id: r for r in store.recover_orphans(resume=False, max_attempts=3)}
        assert found["run0"].error == "interrupted: started 3 times without finishing"
        assert found["run1"].error == \
            "interrupted: the service stopped while the job was running"
        assert found["waiting-gone"].error == \
            "interrupted: the service stopped while the job was queued"
        assert "waiting-live" not in found  # its instance is still there to run it
        record = store.get_job("run1")
        assert record is not None and record.status == "interrupted"
        assert record.finished_at is not None
    finally:
        store.close()


def test_a_waiting_job_is_cancelled_in_the_store_and_a_claimed_one_is_asked_to_stop(
        store: PostgresJobStore) -> None:
    store.add_job(_job("waiting", 1.0))
    store.add_job(_job("claimed", 2.0))
    cancelled = store.cancel_waiting("waiting", "cancelled before it started")
    assert cancelled is not None and cancelled.status == "cancelled"
    assert store.claim_next(30.0) is not None  # "claimed": the only one left waiting
    assert store.cancel_waiting("claimed", "cancelled before it started") is None
    assert store.request_cancel("claimed") is True
    assert store.renew_leases(["claimed"], 30.0) == ({"claimed"}, {"claimed"})
    assert store.request_cancel("waiting") is False  # finished already


def test_changes_are_announced_when_they_commit_and_only_then(
        store: PostgresJobStore, database: str) -> None:
    with psycopg.connect(database, autocommit=True) as listener:
        listener.execute(f"LISTEN {CHANNEL}")
        store.add_job(_job("a", 1.0))
        with pytest.raises(ValueError):  # refused before anything is written
            store.update_job("a", status="succeeded", result={"x": float("nan")})
        assert store.claim_next(30.0) is not None
        store.update_job("a", status="running", attempts=1)
        store.write_progress("a", {"generation": 1})
        store.request_cancel("a")
        notes = [json.loads(n.payload) for n in listener.notifies(timeout=2.0, stop_after=4)]
    assert [(n["id"], n["event"], n["status"]) for n in notes] == [
        ("a", "queued", "queued"), ("a", "status", "running"), ("a", "progress", "running"),
        ("a", "cancel", "running")]


def test_a_final_state_ends_the_claim(store: PostgresJobStore) -> None:
    store.add_job(_job("a", 1.0))
    assert store.claim_next(30.0) is not None
    store.update_job("a", status="succeeded", result={"version": 1}, finished_at=2.0)
    assert store.renew_leases(["a"], 30.0) == (set(), set())
    assert store.release_jobs() == []
    summary = store.get_summary("a")
    assert summary is not None and summary.has_result and summary.scenario == {}
