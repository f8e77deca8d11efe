"""A stand-in planner that leaves a trace of every run: the fake planner of the service tests
(api_fakes), which first appends the scenario's name, its process and that process's parent
(the service instance) to the file named by GCS_RUN_LOG (one short O_APPEND write: lines of
concurrent workers never mix)."""

from __future__ import annotations

import os
from typing import Any

from api_fakes import fake_plan


def counted_plan(scenario: Any, **kwargs: Any) -> Any:
    path = os.environ.get("GCS_RUN_LOG")
    if path:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{scenario.name} {os.getpid()} {os.getppid()}\n".encode())
        finally:
            os.close(fd)
    return fake_plan(scenario, **kwargs)
