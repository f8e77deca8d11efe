"""A private PostgreSQL server for the tests: pytest-postgresql's executor runs ``pg_ctl`` of
Debian's ``postgresql`` package (``/usr/lib/postgresql/<version>/bin``) on a cluster made in a
temporary directory, on a free loopback port with trust authentication, and stops it at the end.

``initdb`` refuses to run as root (CI runs as root): then every ``pg_ctl`` call goes through a
small wrapper that drops to the ``postgres`` user (made by the Debian package) or, without it, to
``nobody``, and the cluster's directory belongs to that user. Each store a test needs is a
database of its own (:meth:`PostgresServer.new_database`), so tests never see each other's jobs.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import re
import shutil
import stat
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs_planner.net import free_port

#: What to install when the server is missing (CI's .ci/run does it).
MISSING = ("PostgreSQL's server binaries (pg_ctl, initdb) were not found: install Debian's "
           "postgresql package (apt-get install postgresql) or set GCS_TEST_PG_CTL")


def find_pg_ctl() -> str | None:
    """``GCS_TEST_PG_CTL``, else pg_ctl on PATH, else the newest /usr/lib/postgresql/*/bin."""
    given = os.environ.get("GCS_TEST_PG_CTL")
    if given:
        return given
    found = shutil.which("pg_ctl")
    if found:
        return found

    def version(path: str) -> int:
        match = re.search(r"/postgresql/(\d+)/", path)
        return int(match.group(1)) if match else 0

    candidates = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=version)
    return candidates[-1] if candidates else None


def _server_user() -> pwd.struct_passwd:
    for name in ("postgres", "nobody"):
        with contextlib.suppress(KeyError):
            return pwd.getpwnam(name)
    raise RuntimeError("running as root and neither the postgres nor the nobody user exists: "
                       "initdb cannot run")


_WRAPPER = """#!{python}
# pg_ctl as {user} (initdb and postgres refuse to run as root)
import os, sys
os.setgroups([])
os.setgid({gid})
os.setuid({uid})
os.environ["HOME"] = {home!r}
os.execv({pg_ctl!r}, [{pg_ctl!r}, *sys.argv[1:]])
"""


class PostgresServer:
    """One PostgreSQL cluster on 127.0.0.1 for the whole test session."""

    def __init__(self, pg_ctl: str) -> None:
        self.pg_ctl = pg_ctl
        self.base = Path(tempfile.mkdtemp(prefix="gcs-planner-pg-"))
        self.port = free_port()
        self.user = "postgres"  # the database superuser initdb makes (--username)
        self._databases = 0
        self._executor: Any = None

    def _executable(self) -> str:
        """pg_ctl itself, or as root a wrapper that runs it as an unprivileged user."""
        if os.geteuid() != 0:
            return self.pg_ctl
        account = _server_user()
        os.chown(self.base, account.pw_uid, account.pw_gid)
        wrapper = self.base / "pg_ctl-as-user"
        wrapper.write_text(_WRAPPER.format(python=sys.executable, user=account.pw_name,
                                           uid=account.pw_uid, gid=account.pw_gid,
                                           home=str(self.base), pg_ctl=self.pg_ctl))
        wrapper.chmod(stat.S_IRWXU)
        return str(wrapper)

    def start(self) -> PostgresServer:
        from pytest_postgresql.executors import PostgreSQLExecutor

        # fsync off: the tests check what the service does with its transactions, not that
        # the disk keeps them (PostgreSQL's own business); it spares a loaded machine seconds
        options = ("-c fsync=off -c synchronous_commit=off -c full_page_writes=off "
                   "-c max_connections=300 -c listen_addresses=127.0.0.1")
        self._executor = PostgreSQLExecutor(
            executable=self._executable(), host="127.0.0.1", port=self.port,
            datadir=str(self.base / "data"), unixsocketdir=str(self.base),
            logfile=str(self.base / "server.log"), startparams="-w", dbname="postgres",
            user=self.user, postgres_options=options, timeout=120,
        )
        self._executor.start()
        self._wait_ready(60.0)
        return self

    def _wait_ready(self, timeout_s: float) -> None:
        """The port opens before the server takes connections ("starting up"): wait for one."""
        import psycopg

        deadline = time.monotonic() + timeout_s
        while True:
            try:
                with psycopg.connect(self.url(), connect_timeout=5):
                    return
            except psycopg.OperationalError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://{self.user}@127.0.0.1:{self.port}/{database}"

    def new_database(self, prefix: str = "gcs") -> str:
        """A fresh, empty database; its URL."""
        import psycopg

        self._databases += 1
        name = re.sub(r"[^a-z0-9_]", "_", f"{prefix}_{self._databases}".lower())[:60]
        with psycopg.connect(self.url(), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        if self._executor is not None:
            with contextlib.suppress(Exception):
                self._executor.stop()
            self._executor = None
        shutil.rmtree(self.base, ignore_errors=True)
