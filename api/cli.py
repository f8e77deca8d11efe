"""``gcs-planner serve``: the planning service (SPEC §6) under uvicorn.

The library's CLI does not know this command: the service contributes it through the
``gcs_planner.commands`` entry point (pyproject.toml), so that the library never imports the
service and needs none of its dependencies. ``python -m api`` runs the same command without the
installed entry point.

Settings come from the environment (``GCS_`` prefix, see docs/service.md); flags given here win.
``--with-mock-autopilot`` also starts the loopback mock autopilot, so that a newcomer can plan and
upload end to end without a simulator: upload to ``udpout:127.0.0.1:14550``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

from gcs_planner.errors import GcsPlannerError

DEFAULT_MOCK_LISTEN = "udpin:127.0.0.1:14550"


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run the planning service (HTTP API)",
        description="Run the planning service: POST /plan, GET /plan/{id}, .../events, "
        ".../mission, .../upload (SPEC §6). Settings: GCS_* environment variables "
        "(docs/service.md); these flags override them.",
    )
    parser.add_argument("--host", help="bind address (default 127.0.0.1, GCS_HOST)")
    parser.add_argument("--port", type=int, help="TCP port (default 8000, GCS_PORT)")
    parser.add_argument("--store", help="job store URL or SQLite file (GCS_STORE)")
    parser.add_argument("--workers", type=int, help="planner worker processes (GCS_WORKERS)")
    parser.add_argument("--max-queue", type=int, help="jobs that may wait (GCS_MAX_QUEUE)")
    parser.add_argument("--executor", metavar="local|dask://HOST:PORT",
                        help="where jobs run: local worker processes or a Dask cluster "
                        "(GCS_EXECUTOR)")
    parser.add_argument(
        "--allow-upload", action="append", metavar="HOST|CIDR|HOST:PORT",
        help="allow uploads to this endpoint host (repeatable; replaces GCS_UPLOAD_ALLOW)",
    )
    parser.add_argument(
        "--with-mock-autopilot", nargs="?", const=DEFAULT_MOCK_LISTEN, metavar="LISTEN",
        help=f"also run the mock autopilot (default listen {DEFAULT_MOCK_LISTEN}); upload to "
        "the matching udpout: endpoint",
    )
    parser.add_argument("--mock-flavour", default="ardupilot", choices=["ardupilot", "px4"],
                        help="how the mock autopilot behaves (default ardupilot, as the "
                        "scenarios' mission.autopilot)")
    parser.add_argument("--log-level", default="info",
                        choices=["critical", "error", "warning", "info", "debug"])
    parser.add_argument("--log-format", default="json", choices=["json", "text"],
                        help="json (the default): one JSON object per line with the request "
                        "id, job id, duration and status; text: a line for people")
    parser.set_defaults(handler=run)


def settings_from_args(args: argparse.Namespace) -> Any:
    from api.settings import Settings

    overrides: dict[str, Any] = {}
    for name in ("host", "port", "store", "workers", "max_queue", "executor"):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = value
    if getattr(args, "allow_upload", None):
        overrides["upload_allow"] = list(args.allow_upload)
    try:
        return Settings(**overrides)
    except ValueError as exc:  # pydantic's ValidationError
        raise GcsPlannerError(f"invalid setting: {exc}".replace("\n", " ")) from None


def start_mock_autopilot(listen: str, flavour: str = "ardupilot") -> subprocess.Popen[bytes]:
    """The mock autopilot as a child process (its own CLI), checked to be alive."""
    process = subprocess.Popen(
        [sys.executable, "-m", "api.mock_autopilot", listen, flavour], stdin=subprocess.DEVNULL,
    )
    time.sleep(0.5)
    if process.poll() is not None:
        raise GcsPlannerError(f"the mock autopilot did not start on {listen} "
                              f"(exit code {process.returncode})")
    return process


def run(args: argparse.Namespace) -> int:
    try:
        import uvicorn

        from api.main import create_app
    except ModuleNotFoundError as exc:
        raise GcsPlannerError(
            f"the service needs {exc.name}: install it with pip install 'gcs-planner[service]'"
        ) from None

    from api.logs import configure

    configure(args.log_level, args.log_format)
    settings = settings_from_args(args)
    # threads of this process (store, worker pipes, request parsing) yield the interpreter to the
    # event loop every millisecond instead of every five: a steadier /healthz under load
    sys.setswitchinterval(0.001)
    mock: subprocess.Popen[bytes] | None = None
    if args.with_mock_autopilot:
        mock = start_mock_autopilot(args.with_mock_autopilot, args.mock_flavour)
        target = args.with_mock_autopilot.replace("udpin:", "udpout:", 1)
        print(f"gcs-planner serve: mock autopilot on {args.with_mock_autopilot}; "
              f"upload to {target}", file=sys.stderr)
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    try:
        config = uvicorn.Config(
            create_app(settings), host=settings.host, port=settings.port,
            log_level=args.log_level, timeout_graceful_shutdown=3, access_log=False,
            log_config=None,
            limit_concurrency=1000, timeout_keep_alive=5,
        )
        server = uvicorn.Server(config)
        server.run()
        return 0 if server.started else 1
    finally:
        if mock is not None:
            mock.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                mock.wait(5)
            if mock.poll() is None:
                mock.kill()
                mock.wait(5)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m api [serve flags]``: the serve command on its own."""
    from gcs_planner.cli import main as cli_main

    parser = argparse.ArgumentParser(prog="gcs-planner")
    register(parser.add_subparsers(dest="command", required=True))
    return cli_main(["serve", *(sys.argv[1:] if argv is None else argv)], parser=parser)
