"""The FastAPI application: ``create_app(settings)``; ``uvicorn --factory api.main:create_app``
reads the settings from the environment."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI
from starlette.middleware.gzip import GZipMiddleware

from api import docs, errors, openapi
from api.cluster import manager_class
from api.deps import require_api_key
from api.metrics import ServiceMetrics
from api.middleware import BodySizeLimit, RequestContext
from api.models import UploadRequest
from api.routers import health, page, plans, terrain
from api.routers.terrain_view import ProfileRequest, TerrainRequest
from api.settings import Settings, get_settings
from api.store import AsyncStore, open_store
from api.uploads import Uploader
from api.version import VERSION
from api.worker import PlannerSlot
from gcs_planner.scenario import Scenario

log = logging.getLogger("gcs_planner.service")

DESCRIPTION = """Plans threat- and terrain-aware UAV paths (separately evolving waypoints with
JADE) as asynchronous jobs, exports them as missions and uploads them over MAVLink.

POST a scenario to `/plan`, follow `/plan/{id}` or its Server-Sent Events at
`/plan/{id}/events`, then GET `/plan/{id}/mission?format=qgc` or POST `/plan/{id}/upload`.

Every error is an RFC 9457 problem document (`application/problem+json`) with the request's
`request_id` (also in the `X-Request-ID` header and the service's log); invalid input is 422
with every invalid field in `errors`. Units: lengths of a scenario are scenario units (`geo`
maps them to metres), angles degrees, times seconds."""


def warm_up() -> None:
    """Validate a tiny scenario and load the planner registry once, so that the first
    POST /plan does not pay for the imports."""
    import gcs_planner.planners  # noqa: F401  (the algorithm names)
    from gcs_planner.mission import build  # noqa: F401  (the submission's mission dry run)

    Scenario.from_dict({"bounds": {"x": [0, 1], "y": [0, 1]}, "start": [0.1, 0.1],
                        "goal": [0.9, 0.9]})


def create_app(settings: Settings | None = None, *,
               slot_factory: Callable[[int], PlannerSlot] | None = None) -> FastAPI:
    """The service. ``slot_factory`` replaces the worker processes (tests only)."""
    settings = settings or get_settings()
    metrics = ServiceMetrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await asyncio.to_thread(warm_up)
        store = AsyncStore(open_store(settings.store))
        manager = manager_class(store.sync)(settings, store, slot_factory=slot_factory,
                                            metrics=metrics)
        try:
            await manager.start()
        except BaseException:
            await manager.stop()
            await store.close()
            raise
        app.state.store = store
        app.state.manager = manager
        app.state.uploader = Uploader(settings, store, metrics=metrics)
        try:
            yield
        finally:
            app.state.manager = None
            app.state.uploader = None
            await manager.stop()
            app.state.store = None
            await store.close()

    app = FastAPI(title="gcs-planner", version=VERSION, description=DESCRIPTION,
                  lifespan=lifespan, docs_url=None, redoc_url=None)
    app.state.settings = settings
    app.state.manager = None
    app.state.metrics = metrics
    errors.install(app)
    # outermost last: the request id and the catch-all 500 wrap everything, gzip the answers
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes,
                       streamed={"/terrain/": settings.terrain_max_bytes})
    # level 1: a JSON page compresses 5 to 10 times at a tenth of level 9's time
    app.add_middleware(GZipMiddleware, minimum_size=settings.gzip_min_bytes, compresslevel=1)
    app.add_middleware(RequestContext)
    app.include_router(health.router)
    # the key is asked for only when the service has one
    secured = [Depends(require_api_key)] if settings.api_key is not None else []
    app.include_router(plans.router, dependencies=secured)
    app.include_router(terrain.router, dependencies=secured)
    app.include_router(health.metrics_router, dependencies=secured)
    page.install(app, secured)  # GET /, its assets, and the scenario endpoints it uses
    docs.install(app)

    def build_openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = openapi.build(
                app, settings, plans.accepted_scenario_types(),
                request_models=(UploadRequest, ProfileRequest, TerrainRequest))
        return app.openapi_schema

    app.openapi = build_openapi  # type: ignore[method-assign]
    return app
