"""The Dask distributed engine of sweeps and of the reproduction (CONTRACT section 5, "Sweeps").

``connect`` gives a ``Client``: without an address a ``LocalCluster`` on this machine (processes, one
thread each, one worker per core, native threads limited to one), with one the running ``dask
scheduler`` at that address. ``run_tasks`` submits one task per item, the biggest first (Dask priority
= cost), each keyed by its id (so never merged with another); a worker that dies loses only its running
task, which the scheduler gives to another worker (up to ``ALLOWED_FAILURES`` deaths per task, then the
task is a failure of its own, never of the whole run). Results are handed to ``on_result`` in the client
as each completes, so a caller writes each one at once. ``Progress`` is the bar on stderr.
"""
from __future__ import annotations

import importlib.util
import logging
import os
import shutil
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional

from uav_isac_ros.sweep.runs import limit_native_threads

ALLOWED_FAILURES = 2  # worker deaths a task may cause before it is reported failed (3 tries in all)
CONNECT_TIMEOUT_S = 10.0
PROFILE_WORKERS = False  # Dask samples the task thread every 10 ms for its profile: GIL time taken from the plan, read by no one


class EngineError(RuntimeError):
    """The engine cannot start or reach its scheduler (a one-line message for people)."""


@dataclass(frozen=True)
class Item:
    """One unit of work: ``key`` unique within the run, ``payload`` the argument of the task's function."""

    key: str
    payload: Any
    cost: float = 1.0
    label: str = ""


def connect(scheduler: Optional[str] = None, workers: Optional[int] = None):
    """A Client (and the LocalCluster it owns, else None): ``scheduler`` an address such as
    ``tcp://host:8786``; without it a local cluster of ``workers`` processes (default: one per core)."""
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


def run_tasks(client, fn: Callable[[Any], Any], items: list[Item],
              on_result: Callable[[Item, Any, Optional[BaseException]], list[Item]],
              progress: Optional["Progress"] = None, retries: int = 0) -> None:
    """Run ``fn(item.payload)`` for every item on the cluster, biggest cost first. ``on_result(item, out,
    error)`` is called in this process as each finishes (``error`` set when the task raised or its workers
    kept dying); it may return follow-up items, which are submitted at once."""
    from distributed import as_completed

    def submit(item: Item):
        return client.submit(fn, item.payload, key=item.key, priority=item.cost, retries=retries, pure=False)

    ordered = sorted(items, key=lambda it: -it.cost)
    futures = {}
    for it in ordered:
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
        if progress is not None:
            progress.update(item, failed=error is not None)
        for nxt in on_result(item, out, error) or []:
            futures[nxt.key] = (nxt, submit(nxt))
            queue.add(futures[nxt.key][1])
            if progress is not None:
                progress.add(nxt)


class Progress:
    """The bar on stderr: runs done of all, failed, time left (from the costs done, as the biggest go first)
    and the dashboard address. tqdm when it is installed and stderr is a terminal, else one line per update."""

    def __init__(self, total: int, total_cost: float, enabled: bool = True, dashboard: str = "", stream=None, unit: str = "runs"):
        self.total, self.total_cost, self.enabled = total, max(float(total_cost), 1e-9), enabled
        self.done = self.failed = 0
        self.done_cost = 0.0
        self.dashboard, self.unit = dashboard, unit
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)() and importlib.util.find_spec("tqdm") is not None:
            from tqdm import tqdm

            size = shutil.get_terminal_size((0, 0))
            sized = size.columns > 0 and size.lines > 0  # a terminal of unknown size (tqdm would hide the bar): a fixed one
            self.bar = tqdm(total=total, file=self.stream, unit=unit[:-1] if unit.endswith("s") else unit,
                            dynamic_ncols=sized, ncols=None if sized else 100, nrows=None if sized else 24)
        if enabled and dashboard:
            self.stream.write(f"Dask dashboard: {dashboard}\n")

    def add(self, item: Item) -> None:
        self.total += 1
        self.total_cost += item.cost
        if self.bar is not None:
            self.bar.total = self.total
            self.bar.refresh()

    def seconds_left(self) -> float:
        el = time.perf_counter() - self.t0
        frac = min(self.done_cost / self.total_cost, 1.0)
        return el / frac - el if frac > 0 else float("nan")

    def line(self, label: str = "") -> str:
        from uav_isac_ros.reproduce.runner import hms

        left = self.seconds_left()
        return (f"{self.done}/{self.total} {self.unit} done, {self.failed} failed, "
                f"{hms(time.perf_counter() - self.t0)} elapsed, ~{hms(left) if left == left else '?'} left"
                + (f" | {label}" if label else ""))

    def update(self, item: Item, failed: bool = False) -> None:
        self.done += 1
        self.failed += int(failed)
        self.done_cost += item.cost
        if not self.enabled:
            return
        if self.bar is not None:
            left = self.seconds_left()
            self.bar.set_postfix_str(f"failed {self.failed}, ~{left:.0f} s left" if left == left else f"failed {self.failed}")
            self.bar.update(1)
        else:
            self.stream.write(self.line(item.label) + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
