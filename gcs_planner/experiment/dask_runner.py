"""The experiment's runs on a Dask distributed cluster (``gcs-planner experiment --scheduler``,
SPEC §9): the runner's own ``run_task`` on the same payloads as the local pool, so a seeded run
gives the same record wherever it runs; each record is handed back as it finishes, and the
runner appends it to ``runs.jsonl`` at once (resumable as locally).

``distributed`` is imported only here, when a scheduler is given (the ``cluster`` extra).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from gcs_planner.cluster import cluster_error, connect, import_distributed
from gcs_planner.errors import ClusterError

#: Tasks handed to the scheduler per worker thread ahead of the results: enough that no thread
#: waits for the next run, few enough that an interrupted experiment leaves little unfinished.
AHEAD_PER_THREAD = 2


def warm_worker() -> float:
    """Compile (or load from numba's cache) the planners' kernels in a worker, once, before it
    plans (as the local runner does before its pool starts); the seconds it took. Once per
    worker process (``load_kernels``): its runs' own call is then free."""
    from gcs_planner.planners.separate_jade import load_kernels

    return load_kernels()


def run_on_cluster(payloads: Iterable[dict[str, Any]],
                   run: Callable[[dict[str, Any]], dict[str, Any]], address: str,
                   store: Callable[[dict[str, Any]], None], *,
                   timeout_s: float = 30.0) -> int:
    """``run(payload)`` for each of ``payloads`` (in their order: the longest runs first) on
    the cluster of the scheduler at ``address``, calling ``store`` with each record as it
    arrives; returns the cluster's worker threads."""
    distributed = import_distributed()
    client: Any = connect(address, timeout_s=timeout_s)
    try:
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except TimeoutError:
            raise ClusterError(f"the Dask scheduler at {address} has no worker (waited "
                               f"{timeout_s:g} s)") from None
        nthreads: dict[str, int] = client.nthreads()
        client.gather([client.submit(warm_worker, workers=[worker], allow_other_workers=False,
                                     pure=False) for worker in nthreads])
        threads = max(1, sum(nthreads.values()))
        queue = iter(payloads)
        running = distributed.as_completed(loop=client.loop)

        def submit_next() -> None:
            payload = next(queue, None)
            if payload is not None:
                running.add(client.submit(run, payload, pure=False))

        for _ in range(AHEAD_PER_THREAD * threads):
            submit_next()
        for future in running:
            record = future.result()
            future.release()
            store(record)
            submit_next()
        return threads
    except distributed.KilledWorker as exc:
        raise ClusterError(f"a run killed the Dask workers that took it: {exc}") from None
    except OSError as exc:  # CommClosedError too: the scheduler went away
        raise cluster_error(address, exc) from None
    finally:
        client.close()
