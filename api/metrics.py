"""GET /metrics: the service's figures in the Prometheus text format (prometheus-client), each app
with its own registry. Jobs by state come from the store at each scrape; the rest is counted as
it happens."""

from __future__ import annotations

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)

from api.records import STATES

#: Wall time of a plan, seconds: from a tenth of a second to the longest budgets.
PLAN_BUCKETS = (0.05, 0.1, 0.25, 0.5, 1, 2, 5, 10, 30, 60, 120, 300, 600, 1800)


class ServiceMetrics:
    content_type = CONTENT_TYPE_LATEST

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.jobs = Gauge("gcs_planner_jobs", "Jobs in the store, by state.", ["state"],
                          registry=r)
        self.queue = Gauge("gcs_planner_queue_length", "Jobs waiting for a worker.",
                           registry=r)
        self.running = Gauge("gcs_planner_jobs_running", "Jobs being planned now.", registry=r)
        self.workers = Gauge("gcs_planner_workers", "Planner worker processes.", registry=r)
        self.submitted = Counter("gcs_planner_jobs_submitted", "Jobs accepted by POST /plan.",
                                 registry=r)
        self.finished = Counter("gcs_planner_jobs_finished", "Jobs that reached a final state "
                                "in this process, by state.", ["state"], registry=r)
        self.plan_seconds = Histogram("gcs_planner_plan_seconds", "Wall time of a job from "
                                      "its start on a worker to its end, seconds, by final "
                                      "state.", ["state"], buckets=PLAN_BUCKETS, registry=r)
        self.uploads = Counter("gcs_planner_uploads", "Mission uploads, by outcome (succeeded "
                               "or failed) and the vehicle's final MAV_MISSION_RESULT.",
                               ["outcome", "ack"], registry=r)
        self.refused = Counter("gcs_planner_submissions_refused", "Submissions answered with "
                               "a 4xx, by status.", ["status"], registry=r)

    def job_finished(self, state: str, seconds: float | None) -> None:
        self.finished.labels(state).inc()
        if seconds is not None and seconds >= 0:
            self.plan_seconds.labels(state).observe(seconds)

    def upload(self, outcome: str, ack: str | None) -> None:
        self.uploads.labels(outcome, ack or "none").inc()

    def render(self, counts: dict[str, int], *, queued: int, running: int, workers: int
               ) -> bytes:
        for state in STATES:
            self.jobs.labels(state).set(counts.get(state, 0))
        self.queue.set(queued)
        self.running.set(running)
        self.workers.set(workers)
        return generate_latest(self.registry)
