"""The Dask distributed back end of the job engine (CONTRACT section 5, "Sweeps").

``connect`` gives a ``Client``: without an address a ``LocalCluster`` on this machine (processes, one
thread each, one worker per core, native threads limited to one), with one the running ``dask
scheduler`` at that address. ``run_on_cluster`` submits one task per item, the biggest first (Dask
priority = cost), each keyed by its id (so never merged with another); a worker that dies loses only
its running task, which the scheduler gives to another worker (up to ``ALLOWED_FAILURES`` deaths per
task, then the task is a failure of its own, never of the whole run). Results are handed to
``on_result`` in the client as each completes, so a caller writes each one at once.
"""
from __future__ import annotations

import importlib.util
import logging
import os
from typing import Any, Callable, Optional

from uav_isac_ros.jobs.base import EngineError, Item, Label, OnResult, deliver, limit_native_threads
from uav_isac_ros.jobs.progress import Progress

ALLOWED_FAILURES = 2  # worker deaths a task may cause before it is reported failed (3 tries in all)
CONNECT_TIMEOUT_S = 10.0
PROFILE_WORKERS = False  # Dask samples the task thread every 10 ms for its profile: GIL time taken from the plan, read by no one


def connect(scheduler: Optional[str] = None, workers: Optional[int] = None):
    """A Client (and the LocalCluster it owns, else None): ``scheduler`` an address such as
    ``tcp://host:8786``; without it a local cluster of ``workers`` processes (default: one per core).
    Raises ``EngineError`` (one line) when the scheduler cannot be reached or the cluster cannot start."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
        except (OSError, TimeoutError) as exc:
            why = f"{type(exc).__name__}: {exc}".splitlines()[0]
            raise EngineError(f"cannot reach the Dask scheduler at {scheduler}: {why}") from None
    limit_native_threads()  # inherited by the worker processes (Dask's nanny also sets these by default)
    dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                     "distributed.worker.profile.enabled": PROFILE_WORKERS})
    try:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                               silence_logs=logging.CRITICAL)  # a run's failure comes back as its row, not as a log
    except Exception as exc:  # e.g. worker processes that cannot start: one line, not a traceback
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise EngineError(f"cannot start a local Dask cluster: {why}") from None
    return Client(cluster), cluster


def _has_bokeh() -> bool:
    return importlib.util.find_spec("bokeh") is not None


def dashboard_link(client) -> str:
    """The scheduler's dashboard address, or "" when it has none: disabled, or no bokeh where the scheduler
    runs (its HTTP server then answers only health and metrics, no dashboard page)."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return ""
        if not client.run_on_scheduler(_has_bokeh):
            return ""
        return client.dashboard_link or ""
    except Exception:  # an old scheduler without the entry: no link rather than no sweep
        return ""


def run_on_cluster(client, fn: Callable[[Any], Any], items: list[Item], on_result: OnResult,
                   progress: Optional[Progress] = None, label: Optional[Label] = None, retries: int = 0) -> None:
    """``run_items`` on the cluster of ``client``: ``fn(item.payload)`` for every item, biggest cost first;
    ``on_result(item, out, error)`` is called in this process as each finishes (``error`` set when the task
    raised or its workers kept dying); its follow-up items are submitted at once."""
    from distributed import as_completed

    def submit(item: Item):
        return client.submit(fn, item.payload, key=item.key, priority=item.cost, retries=retries, pure=False)

    futures = {}
    for it in sorted(items, key=lambda it: -it.cost):
        futures[it.key] = (it, submit(it))
    queue = as_completed([f for _, f in futures.values()])
    for fut in queue:
        item, _ = futures.pop(fut.key)
        error: Optional[BaseException] = None
        out = None
        if fut.status == "finished":
            out = fut.result()
        else:
            error = fut.exception()
        fut.release()
        for nxt in deliver(item, out, error, on_result, progress, label):
            futures[nxt.key] = (nxt, submit(nxt))
            queue.add(futures[nxt.key][1])
