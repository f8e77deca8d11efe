"""The operator's page (SPEC §6): ``GET /`` and its static files, served from the package itself
(``api/page``: plain HTML, CSS and ES modules, and Leaflet vendored from the npm registry by
``scripts/vendor-leaflet.sh``), so that it works on a ground station with no internet
connection and needs no build step. ``GET /ui/config`` tells the page what this service offers.

The page and its assets need no API key (a browser cannot send one when it navigates; they hold
no data); everything the page then asks for goes through the secured API. A Content-Security-
Policy keeps the page to this origin (and to the tile server of ``GCS_TILE_URL`` for images).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, FastAPI, Response
from fastapi.params import Depends
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field
from starlette.types import Scope

from api.deps import SettingsDep
from api.settings import Settings
from api.version import VERSION

#: The page's files (package data).
PAGE = Path(__file__).resolve().parents[1] / "page"
#: Where they are served.
ASSETS = "/ui/assets"
#: The upload endpoint the page proposes first: the mock autopilot of ``make run``.
DEFAULT_ENDPOINT = "udpout:127.0.0.1:14550"

router = APIRouter(tags=["page"])


class PageAssets(StaticFiles):
    """The page's files, revalidated on every use (ETag, 304), so that an upgraded service
    never runs with a cached mix of old and new modules."""

    def file_response(self, full_path: Any, stat_result: Any, scope: Scope,
                      status_code: int = 200) -> Response:
        response = super().file_response(full_path, stat_result, scope, status_code)
        response.headers["Cache-Control"] = "no-cache"
        response.headers["X-Content-Type-Options"] = "nosniff"
        return response


def content_security_policy(settings: Settings) -> str:
    """Everything from this origin; images also from the tile server, when there is one."""
    images = ["'self'", "data:", "blob:"]
    if settings.tile_url:
        parts = urlsplit(settings.tile_url)
        host = parts.netloc
        if "{s}" in host:  # subdomains a, b, c of the tile server
            host = host.replace("{s}", "*")
        images.append(f"{parts.scheme}://{host}")
    return "; ".join([
        "default-src 'none'", "script-src 'self'", "style-src 'self'",
        f"img-src {' '.join(images)}", "connect-src 'self'", "font-src 'self'",
        "base-uri 'none'", "form-action 'none'", "frame-ancestors 'none'",
    ])


@router.get("/", include_in_schema=False)
async def page(settings: SettingsDep) -> FileResponse:
    """The operator's page."""
    return FileResponse(PAGE / "index.html", media_type="text/html", headers={
        "Cache-Control": "no-cache",
        "Content-Security-Policy": content_security_policy(settings),
        "X-Content-Type-Options": "nosniff",
        "Referrer-Policy": "no-referrer",
    })


class Tiles(BaseModel):
    url: str = Field(description="URL template of the tiles ({z}/{x}/{y}).")
    attribution: str = Field(description="Attribution shown under the tiles.")
    max_zoom: int = Field(description="Deepest zoom level of the tiles.")


class AlgorithmInfo(BaseModel):
    name: str = Field(description="planner.algorithm value.")
    description: str = Field(description="What the planner is, one line.")


class PageConfig(BaseModel):
    """What the page needs to know about this service before it asks for anything else."""

    version: str = Field(description="The service's version.")
    api_key_required: bool = Field(description="Every API call needs X-API-Key (GCS_API_KEY "
                                   "is set); the page asks the operator for it.")
    tiles: Tiles | None = Field(description="Map tiles (GCS_TILE_URL): the map is drawn in "
                                "latitude/longitude over them. null: offline map in scenario "
                                "units over the rendered terrain.")
    algorithms: list[AlgorithmInfo] = Field(description="The planners this service runs.")
    formats: list[str] = Field(description="Mission export formats.")
    default_endpoint: str = Field(description="The upload endpoint proposed first.")
    caps: dict[str, float] = Field(description="This service's caps on planner settings and "
                                   "zone counts (422 above them).")


@router.get("/ui/config", response_model=PageConfig, operation_id="page_config",
            summary="What the operator's page needs to know")
async def page_config(settings: SettingsDep) -> PageConfig:
    """Needs no API key: it says whether one is needed."""
    from typing import get_args

    from api.models import MissionFormat
    from gcs_planner.planners import ALGORITHMS

    tiles = (Tiles(url=settings.tile_url, attribution=settings.tile_attribution,
                   max_zoom=settings.tile_max_zoom) if settings.tile_url else None)
    return PageConfig(
        version=VERSION, api_key_required=settings.api_key is not None, tiles=tiles,
        algorithms=[AlgorithmInfo(name=a.name, description=a.description)
                    for a in sorted(ALGORITHMS.values(), key=lambda a: a.name)],
        formats=list(get_args(MissionFormat)), default_endpoint=DEFAULT_ENDPOINT,
        caps={"waypoints": settings.max_waypoints, "population": settings.max_population,
              "generations": settings.max_generations,
              "dividing_points": settings.max_dividing_points,
              "time_budget_s": settings.max_time_budget_s, "threats": settings.max_threats,
              "vias": settings.max_vias},
    )


def install(app: FastAPI, dependencies: Sequence[Depends] = ()) -> None:
    """The page, its assets and config; the scenario and terrain endpoints it uses (behind
    ``dependencies``, the API key when the service has one)."""
    from api.routers import scenarios

    app.mount(ASSETS, PageAssets(directory=PAGE), name="page-assets")
    app.include_router(router)
    app.include_router(scenarios.router, dependencies=list(dependencies))
