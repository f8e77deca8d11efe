"""GET /healthz: cheap (no store access), for load balancers and docker's health check; and
GET /metrics in the Prometheus text format."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request, Response

from api.deps import ManagerDep, StoreDep
from api.models import Health
from api.version import VERSION

router = APIRouter(tags=["health"])
metrics_router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness and load",
            operation_id="healthz")
async def healthz(request: Request) -> Health:
    """Never needs the API key; touches neither the store nor the workers."""
    manager = getattr(request.app.state, "manager", None)
    settings = request.app.state.settings
    if manager is None:
        return Health(status="starting", version=VERSION, workers=0, running=0, queued=0,
                      max_queue=settings.max_queue, uptime_s=0.0)
    return Health(
        status="ok" if manager.started else "stopping", version=VERSION,
        workers=len(manager.slots), running=manager.running_count(),
        queued=manager.queued_count(), max_queue=settings.max_queue,
        uptime_s=round(time.time() - manager.started_at, 3),
    )


@metrics_router.get(
    "/metrics", summary="Prometheus metrics", operation_id="metrics",
    response_class=Response,
    responses={200: {"description": "Prometheus text format: gcs_planner_jobs{state}, "
                     "gcs_planner_queue_length, gcs_planner_jobs_running, "
                     "gcs_planner_workers, gcs_planner_plan_seconds (histogram by final "
                     "state), gcs_planner_uploads_total{outcome,ack}, "
                     "gcs_planner_jobs_submitted_total, gcs_planner_jobs_finished_total{state}, "
                     "gcs_planner_submissions_refused_total{status}.",
                     "content": {"text/plain": {"schema": {"type": "string"}}}},
               401: {"description": "The service needs an API key."}},
)
async def metrics(request: Request, manager: ManagerDep, store: StoreDep) -> Response:
    counts = await store.count_by_status()
    body = manager.metrics.render(counts, queued=manager.queued_count(),
                                  running=manager.running_count(), workers=len(manager.slots))
    return Response(body, media_type=manager.metrics.content_type)
