"""The service's one Settings object. Every field can be set from the environment with the
``GCS_`` prefix (``GCS_PORT=8080``, ``GCS_UPLOAD_ALLOW=127.0.0.0/8,sitl``) or from a ``.env`` file
named by ``GCS_ENV_FILE``; ``gcs-planner serve`` flags override both."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from gcs_planner.dem import TerrainFiles


def _default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


class Settings(BaseSettings):
    """Service settings (see docs/service.md for the operator's view)."""

    model_config = SettingsConfigDict(
        env_prefix="GCS_",
        env_file=os.environ.get("GCS_ENV_FILE"),
        extra="ignore",
        frozen=True,
    )

    # -- network --------------------------------------------------------------------------------
    host: str = Field("127.0.0.1", description="Address the HTTP server binds to.")
    port: int = Field(8000, ge=0, le=65535, description="TCP port of the HTTP server.")
    api_key: SecretStr | None = Field(
        None,
        description="When set, every endpoint except /healthz needs the header X-API-Key "
        "(or Authorization: Bearer KEY).",
    )
    max_body_bytes: int = Field(1_000_000, ge=1024,
                                description="Largest request body, bytes (413 above).")
    gzip_min_bytes: int = Field(1024, ge=0, description="Responses at least this large are "
                                "gzip-compressed for clients that accept it.")

    # -- jobs -----------------------------------------------------------------------------------
    store: str = Field(
        "sqlite:///gcs-planner-service.sqlite3",
        description="Job store URL; sqlite:///relative/path or sqlite:////absolute/path, or "
        "postgresql://user:password@host:port/database, which several instances may share "
        "(docs/deploy.md).",
    )
    workers: int = Field(
        default_factory=_default_workers, ge=1, le=64,
        description="Planner worker processes = jobs that run at the same time.",
    )
    max_queue: int = Field(32, ge=0, description="Jobs that may wait for a worker (503 above).")
    retry_after_s: int = Field(5, ge=1, description="Retry-After of a 503 for a full queue.")
    worker_nice: int = Field(
        10, ge=0, le=19,
        description="Niceness of the worker processes, so the API stays responsive.",
    )
    cancel_grace_s: float = Field(
        0.75, gt=0, description="A cancelled job that has not stopped by then is killed."
    )
    progress_interval_s: float = Field(
        0.1, ge=0, description="Least time between two progress reports of one job."
    )
    resume_on_restart: bool = Field(
        True,
        description="After a restart, run jobs that were queued or running again; when false "
        "they are marked interrupted.",
    )
    max_attempts: int = Field(
        3, ge=1, description="A job started this many times without finishing is interrupted."
    )
    lease_s: float = Field(
        30.0, ge=1.0, description="With a shared store (PostgreSQL): how long an instance's "
        "claim on a job lasts unless renewed (every third of it). The jobs of an instance that "
        "is gone are resumed by another at once, those of one that stopped answering after this.")
    executor: str = Field(
        "local", description="Where planning jobs run: local (GCS_WORKERS worker processes of "
        "this instance) or dask://HOST:PORT, the scheduler of a Dask distributed cluster "
        "(docs/deploy.md); GCS_WORKERS is then how many jobs this instance has on the cluster "
        "at once.")
    dask_timeout_s: float = Field(
        30.0, gt=0, description="With GCS_EXECUTOR=dask://...: how long connecting to the "
        "scheduler may take (at start-up, the service does not start without it).")
    plan_function: str = Field(
        "gcs_planner.planners:plan",
        description="module:function the workers call as plan(scenario, progress=, should_stop=).",
    )

    # -- limits on scenarios (422 above them, stated in the OpenAPI schema) --------------------
    max_waypoints: int = Field(60, ge=3, description="Most planner.waypoints (N_w).")
    max_population: int = Field(200, ge=4, description="Most planner.population (N_p).")
    max_generations: int = Field(2000, ge=1, description="Most planner.generations.")
    max_dividing_points: int = Field(50, ge=1, description="Most planner.dividing_points "
                                     "(N_d).")
    max_time_budget_s: float = Field(60.0, gt=0, description="Largest planner.time_budget_s, "
                                     "seconds.")
    max_threats: int = Field(
        500, ge=0, description="Most missiles, and most radars, in a scenario."
    )
    max_vias: int = Field(50, ge=0, description="Most vias in a scenario.")
    max_coordinate: float = Field(
        10_000.0, gt=0, description="Largest magnitude of a coordinate or a radius (bounds, "
        "start, goal, vias, zones), scenario units.")
    max_map_reach_m: float = Field(
        2_000_000.0, gt=0, description="Farthest a corner of the map may lie from geo.origin "
        "(bounds x geo.unit_m, and bounds.z x geo.vertical_unit_m), metres.")
    max_number: float = Field(
        1e9, gt=0, description="Largest magnitude of any number in a scenario (the seed "
        "aside, which is up to 2**64 - 1).")
    max_terrain_points: int = Field(250_000, ge=1, description="Most heights of a grid "
                                    "terrain, or peaks of a Shekel terrain.")

    # -- retention and retries ------------------------------------------------------------------
    retention_days: float | None = Field(
        None, gt=0, description="Finished jobs older than this (days since they finished) are "
        "deleted, with their uploads, hourly; unset: kept for ever.")
    idempotency_ttl_s: float = Field(
        86_400.0, gt=0, description="How long an Idempotency-Key is remembered, seconds.")

    # -- upload ---------------------------------------------------------------------------------
    upload_allow: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: ["127.0.0.0/8", "::1", "localhost"],
        description="Hosts, host:port pairs or networks (CIDR) that uploads may go to, and "
        "serial devices by their exact path (/dev/ttyUSB0: a telemetry radio); comma "
        "separated in the environment.",
    )
    upload_timeout_s: float | None = Field(
        None, gt=0, description="First resend timeout of an upload before its round trip is "
        "measured, seconds (default: the uploader's, 0.5; a request may set its own). Uploads "
        "give up on a stall or their deadline, not after a count of resends (docs/mission.md).")

    # -- terrain (DEMs) ---------------------------------------------------------------------------
    terrain_dir: Path | None = Field(
        None, description="The one directory DEMs (terrain kind geotiff) are read from and "
        "PUT /terrain writes to: a scenario's terrain.path names a file in it, and a path that "
        "leads outside it (absolute, .., a symlink) is refused (403). Unset: no DEM is read.")
    terrain_max_bytes: int = Field(256 * 2**20, ge=1024,
                                   description="Largest GeoTIFF PUT /terrain takes (413 above).")

    @property
    def terrain_files(self) -> TerrainFiles:
        """Where scenarios' geotiff paths are looked up: only in terrain_dir."""
        return TerrainFiles(self.terrain_dir, confined=True)

    # -- the operator's page (GET /) -----------------------------------------------------------
    tile_url: str | None = Field(
        None, description="Map tiles for the page, an http(s) URL template with {z}, {x} and "
        "{y} (and optionally {s}): the map is then drawn in latitude/longitude over them. "
        "Unset (the default): the page works offline, in scenario units over the terrain the "
        "service renders.")
    tile_attribution: str = Field("", max_length=500, description="Attribution shown under "
                                  "the tiles of GCS_TILE_URL (plain text).")
    tile_max_zoom: int = Field(19, ge=0, le=24, description="Deepest zoom level the tiles of "
                               "GCS_TILE_URL have.")
    scenario_dir: Path | None = Field(
        None, description="Directory of scenario files (*.json) the page offers to open, read "
        "only; unset: the scenarios/ folder of the source tree the service runs from, if any.")

    @field_validator("tile_url")
    @classmethod
    def _tile_template(cls, value: str | None) -> str | None:
        if value is None or not value.strip():
            return None
        from urllib.parse import urlsplit

        parts = urlsplit(value.strip())
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ValueError("GCS_TILE_URL must be an http or https URL")
        missing = [key for key in ("{z}", "{x}", "{y}") if key not in value]
        if missing:
            raise ValueError(f"GCS_TILE_URL must contain {', '.join(missing)}")
        return value.strip()

    @field_validator("api_key", mode="before")
    @classmethod
    def _blank_key_is_none(cls, value: Any) -> Any:
        """``GCS_API_KEY=`` (as compose passes an unset variable) means no key, not an empty
        one that no request could give."""
        if isinstance(value, str) and not value.strip():
            return None
        return value

    @field_validator("executor")
    @classmethod
    def _executor(cls, value: str) -> str:
        text = value.strip()
        if text.lower() == "local":
            return "local"
        from gcs_planner.cluster import scheduler_address
        from gcs_planner.errors import ClusterError

        try:
            scheduler_address(text)
        except ClusterError:
            raise ValueError("GCS_EXECUTOR must be local or dask://HOST:PORT") from None
        return text

    @field_validator("upload_allow", mode="before")
    @classmethod
    def _split(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                import json

                return json.loads(text)
            return [part.strip() for part in text.split(",") if part.strip()]
        return value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The settings of this process, read once from the environment."""
    return Settings()
