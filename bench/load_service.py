"""Load bench of the planning service: a store already holding --seed-jobs finished jobs (1000),
then N clients (8) submit a scenario at the same moment and follow their jobs over Server-Sent
Events, while a prober process measures GET /healthz and GET /plans (the default page) in turn.
The same probes on the idle service, before the load, are the baseline of the same run.

    python bench/load_service.py                      # starts its own service on loopback
    python bench/load_service.py --url http://127.0.0.1:8000   # or loads a running one

Pass: every job succeeds, the p99 of /healthz stays under --p99-ms (50) and that of GET /plans
under --plans-p99-ms (100) during the load. Exit code 0 on pass, 1 on fail. Only loopback
addresses are loaded. The machine's load average is in the report: read the figures with it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import httpx

from gcs_planner.net import free_port

ROOT = Path(__file__).resolve().parents[1]


def seed_store(path: Path, count: int) -> None:
    """``count`` finished jobs, each with a real result document (the OpenAPI example's)."""
    sys.path.insert(0, str(ROOT))
    from api.store import JobRecord, SqliteJobStore

    example = json.loads((ROOT / "api" / "examples" / "job-paper-7.json").read_text())
    store = SqliteJobStore(path)
    now = time.time()
    for k in range(count):
        created = now - 86400.0 + k
        store.add_job(JobRecord(
            id=f"{k:032x}", status="succeeded", created_at=created, updated_at=created + 1,
            started_at=created, finished_at=created + 1, attempts=1,
            scenario=example["result"]["input"], scenario_name="paper-7",
            progress=example["progress"], result=example["result"]))
    store.close()


def start_service(store: Path, workers: int | None) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    args = [sys.executable, "-m", "api", "--port", str(port), "--store",
            str(store), "--log-level", "warning"]
    if workers:
        args += ["--workers", str(workers)]
    process = subprocess.Popen(args, cwd=ROOT, start_new_session=True,
                               stdin=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise SystemExit(f"the service exited with {process.returncode}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return process, url
        time.sleep(0.2)
    process.kill()
    raise SystemExit("the service did not start within 120 s")


def client(url: str, scenario: dict[str, Any], start: threading.Barrier,
           out: dict[str, Any]) -> None:
    with httpx.Client(base_url=url, timeout=httpx.Timeout(30.0, read=300.0)) as http:
        start.wait()
        submitted = time.monotonic()
        response = http.post("/plan", json=scenario)
        out["accepted_s"] = time.monotonic() - submitted
        out["http"] = response.status_code
        if response.status_code != 202:
            out["status"] = f"HTTP {response.status_code}: {response.text[:200]}"
            return
        job_id = response.json()["id"]
        out["id"] = job_id
        events = 0
        with http.stream("GET", f"/plan/{job_id}/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    events += 1
        out["events"] = events
        doc = http.get(f"/plan/{job_id}").json()
        out["status"] = doc["status"]
        out["done_s"] = time.monotonic() - submitted
        result = doc.get("result") or {}
        out["success"] = result.get("success")
        out["plan_elapsed_s"] = result.get("elapsed_s")


#: What the prober asks for, in turn.
PROBES = ("/healthz", "/plans")


def prober(url: str, stop: threading.Event, interval_s: float,
           latencies: dict[str, list[float]], times: list[float] | None = None,
           in_flight: list[int] | None = None) -> None:
    """GET each of PROBES in turn every ``interval_s``; milliseconds of each 200 answer."""
    origin = time.monotonic()
    with httpx.Client(base_url=url, timeout=5.0) as http:
        k = 0
        while not stop.is_set():
            path = PROBES[k % len(PROBES)]
            k += 1
            started = time.perf_counter()
            response = http.get(path)
            elapsed = time.perf_counter() - started
            if response.status_code == 200:
                latencies.setdefault(path, []).append(elapsed * 1000.0)
                if path == "/healthz":
                    if times is not None:
                        times.append(time.monotonic() - origin)
                    if in_flight is not None:
                        doc = response.json()
                        in_flight.append(doc["running"] + doc["queued"])
            stop.wait(interval_s)


def probe_process(url: str, stop: Any, interval_s: float, results: Any) -> None:
    latencies: dict[str, list[float]] = {}
    times: list[float] = []
    in_flight: list[int] = []
    stopped = threading.Event()
    thread = threading.Thread(target=prober, args=(url, stopped, interval_s, latencies, times,
                                                   in_flight))
    thread.start()
    stop.wait()
    stopped.set()
    thread.join()
    results.put((latencies, times, in_flight))


def summary(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {"n": len(values), "p50": round(statistics.median(values), 2),
            "p95": round(percentile(values, 95), 2), "p99": round(percentile(values, 99), 2),
            "max": round(max(values), 2)}


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100.0 * (len(ordered) - 1)))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--url", help="a running service (loopback only); default: start one")
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper-60.json"))
    parser.add_argument("--workers", type=int, help="worker processes of the started service")
    parser.add_argument("--probe-interval-ms", type=float, default=20.0)
    parser.add_argument("--algorithm", default="separate-jade",
                        help="planner.algorithm of the jobs (default separate-jade: no "
                        "wall-clock budget, so each job plans for its generations)")
    parser.add_argument("--generations", type=int, default=300,
                        help="planner.generations of the jobs (long enough that all of them "
                        "are in flight for most of the run)")
    parser.add_argument("--seed-jobs", type=int, default=1000,
                        help="finished jobs put in the started service's store first")
    parser.add_argument("--p99-ms", type=float, default=50.0)
    parser.add_argument("--plans-p99-ms", type=float, default=100.0)
    parser.add_argument("--timeout-s", type=float, default=300.0,
                        help="give up on the clients after this long")
    parser.add_argument("--json", help="also write the numbers to this file")
    args = parser.parse_args(argv)

    if args.url and urlparse(args.url).hostname not in ("127.0.0.1", "localhost", "::1"):
        parser.error("this bench loads loopback services only")
    scenario = json.loads(Path(args.scenario).read_text())
    scenario.setdefault("planner", {}).update(algorithm=args.algorithm,
                                              generations=args.generations)
    process = None
    tmp = tempfile.TemporaryDirectory(prefix="gcs-load-")
    try:
        if args.url:
            url = args.url.rstrip("/")
        else:
            store = Path(tmp.name) / "jobs.sqlite3"
            seed_store(store, args.seed_jobs)
            process, url = start_service(store, args.workers)
        health = httpx.get(f"{url}/healthz", timeout=5).json()

        idle: dict[str, list[float]] = {}
        stop_idle = threading.Event()
        idle_thread = threading.Thread(target=prober,
                                       args=(url, stop_idle, args.probe_interval_ms / 1000, idle))
        idle_thread.start()
        time.sleep(3.0)
        stop_idle.set()
        idle_thread.join()

        barrier = threading.Barrier(args.clients + 1)
        outcomes: list[dict[str, Any]] = [{} for _ in range(args.clients)]
        threads = [threading.Thread(target=client, args=(url, scenario, barrier, out), daemon=True)
                   for out in outcomes]
        for thread in threads:
            thread.start()
        # the prober is a process of its own, so that the clients' threads do not delay it
        context = multiprocessing.get_context("spawn")
        stop_probe = context.Event()
        results = context.Queue()
        probe = context.Process(target=probe_process,
                                args=(url, stop_probe, args.probe_interval_ms / 1000, results))
        probe.start()
        time.sleep(0.5)
        barrier.wait()
        started = time.monotonic()
        for thread in threads:
            thread.join(max(0.0, args.timeout_s - (time.monotonic() - started)))
        wall = time.monotonic() - started
        stop_probe.set()
        latencies, times, in_flight = results.get(timeout=30)
        total_jobs = httpx.get(f"{url}/plans", params={"limit": 1}, timeout=10).json()["total"]
        probe.join(10)
    finally:
        if process is not None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
        tmp.cleanup()

    succeeded = [o for o in outcomes if o.get("status") == "succeeded"]
    health_ms = latencies.get("/healthz", [])
    plans_ms = latencies.get("/plans", [])
    full = [ms for ms, n in zip(health_ms, in_flight, strict=False) if n >= args.clients]
    report = {
        "load_average": os.getloadavg(), "cpus": os.cpu_count(),
        "jobs_in_store": total_jobs,
        "probes_with_all_jobs_in_flight": f"{len(full)}/{len(in_flight)}",
        "clients": args.clients, "scenario": scenario.get("name"), "workers": health["workers"],
        "wall_s": round(wall, 2), "jobs_succeeded": len(succeeded),
        "accept_ms_max": round(max(o.get("accepted_s", 0) for o in outcomes) * 1000, 1),
        "job_s": [round(o["done_s"], 2) for o in succeeded],
        "plan_elapsed_s": [round(o["plan_elapsed_s"], 2) for o in succeeded
                           if o.get("plan_elapsed_s") is not None],
        "healthz_idle_ms": summary(idle.get("/healthz", [])),
        "plans_idle_ms": summary(idle.get("/plans", [])),
        "healthz_load_ms": summary(health_ms),
        "healthz_all_in_flight_ms": summary(full),
        "plans_load_ms": summary(plans_ms),
        "slowest_healthz_at_s_ms": sorted(
            ([round(t, 2), round(ms, 1)] for t, ms in zip(times, health_ms, strict=True)),
            key=lambda pair: -pair[1])[:5],
        "failures": [o for o in outcomes if o.get("status") != "succeeded"],
    }
    print(json.dumps(report, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    health, plans = report["healthz_load_ms"], report["plans_load_ms"]
    ok = (len(succeeded) == args.clients and health is not None and plans is not None
          and health["p99"] < args.p99_ms and plans["p99"] < args.plans_p99_ms)
    print(f"{'PASS' if ok else 'FAIL'}: {len(succeeded)}/{args.clients} jobs succeeded; under "
          f"load /healthz p99 {health['p99'] if health else '-'} ms (limit {args.p99_ms}), "
          f"GET /plans p99 {plans['p99'] if plans else '-'} ms (limit {args.plans_p99_ms}), "
          f"{total_jobs} jobs in the store, load average {report['load_average'][0]:.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
