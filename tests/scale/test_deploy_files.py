"""docker/compose.yaml and docker/nginx.conf, read as files (no docker engine here): the
deployment of docs/deploy.md has its parts, they name each other by the right names and ports,
and the service settings it passes are valid ones; every setting is documented."""

from __future__ import annotations

import re
from typing import Any

import pytest
import yaml
from repo_paths import REPO_ROOT

from api.settings import Settings

DOCKER = REPO_ROOT / "docker"
PLANNERS = ("planner-1", "planner-2")
WORKERS = ("dask-worker-1", "dask-worker-2")


@pytest.fixture(scope="module")
def services() -> dict[str, Any]:
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    found: dict[str, Any] = compose["services"]
    return found


def _defaults(value: Any) -> str:
    """A compose value with each ``${VAR:-default}`` as its default (the variable unset)."""
    return re.sub(r"\$\{[A-Z_]+(?::?-([^}]*))?\}", lambda m: m.group(1) or "", str(value))


def _settings(service: dict[str, Any]) -> Settings:
    env = {k.removeprefix("GCS_").lower(): _defaults(v)
           for k, v in service["environment"].items() if k.startswith("GCS_")}
    return Settings(**env)


def test_the_compose_file_has_a_database_two_instances_a_balancer_and_a_cluster(
        services: dict[str, Any]) -> None:
    assert {"postgres", "lb", *PLANNERS, "dask-scheduler", *WORKERS} <= set(services)
    # one port for the whole service, the balancer's, on the host's loopback only
    published = {name: s["ports"] for name, s in services.items() if "ports" in s}
    assert published.pop("lb") == ["127.0.0.1:8000:8000"]
    assert all(port.startswith("127.0.0.1:") for ports in published.values() for port in ports)
    # our image everywhere but the database, the balancer and the simulator
    ours = [name for name, s in services.items() if s.get("image") == "gcs-planner:latest"]
    assert sorted(ours) == sorted([*PLANNERS, "dask-scheduler", *WORKERS])
    assert all(services[name]["build"]["dockerfile"] == "docker/Dockerfile" for name in ours)


def test_both_instances_share_the_database_and_plan_on_the_cluster(
        services: dict[str, Any]) -> None:
    database = services["postgres"]["environment"]
    scheduler = services["dask-scheduler"]
    port = scheduler["command"][scheduler["command"].index("--port") + 1]
    for name in PLANNERS:
        settings = _settings(services[name])
        assert settings.store == (f"postgresql://{database['POSTGRES_USER']}:"
                                  f"{_defaults(database['POSTGRES_PASSWORD'])}@postgres:5432/"
                                  f"{database['POSTGRES_DB']}")
        assert settings.executor == f"dask://dask-scheduler:{port}"
        assert settings.api_key is None  # GCS_API_KEY unset: no key (not an empty one)
        assert settings.terrain_dir is not None
        assert services[name]["expose"] == [str(settings.port)]
        assert set(services[name]["depends_on"]) == {"postgres", "dask-scheduler"}
    assert services["planner-1"] == services["planner-2"]
    for name in WORKERS:
        worker = services[name]
        assert worker["entrypoint"] == ["dask", "worker"]
        assert worker["command"][0] == f"tcp://dask-scheduler:{port}"
        assert worker["command"][worker["command"].index("--nthreads") + 1] == "1"
        # the DEMs at the path the instances read them from
        assert f"terrain:{settings.terrain_dir}:ro" in worker["volumes"]
    assert scheduler["entrypoint"] == ["dask", "scheduler"]


def test_the_balancer_spreads_over_both_instances_and_streams_events(
        services: dict[str, Any]) -> None:
    lb = services["lb"]
    assert "./nginx.conf:/etc/nginx/nginx.conf:ro" in lb["volumes"]
    conf = (DOCKER / "nginx.conf").read_text()
    upstream = re.search(r"upstream planner \{(.*?)\}", conf, re.S)
    assert upstream is not None
    assert re.findall(r"server ([\w-]+):(\d+)", upstream.group(1)) == [
        (name, "8000") for name in PLANNERS]
    assert "listen 8000;" in conf and "proxy_pass http://planner;" in conf
    assert "proxy_buffering off;" in conf  # SSE events pass as they come


def test_every_setting_of_the_service_and_of_the_compose_file_is_documented(
        services: dict[str, Any]) -> None:
    docs = " ".join(p.read_text() for p in (REPO_ROOT / "docs").glob("*.md"))
    deploy = (REPO_ROOT / "docs" / "deploy.md").read_text()
    names = {f"GCS_{field.upper()}" for field in Settings.model_fields}
    assert {name for name in names if f"`{name}`" not in docs} == set()
    compose_names = {k for s in services.values() for k in (s.get("environment") or {})
                     if k.startswith("GCS_")}
    assert compose_names <= names
    assert {name for name in compose_names if f"`{name}`" not in deploy} == set()
