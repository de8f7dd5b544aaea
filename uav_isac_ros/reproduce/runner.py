"""Running jobs with a text progress bar (and follow-up jobs as results arrive): on this machine's worker
processes, or with a scheduler address on a Dask cluster through the sweeps' engine (``sweep.engine``,
CONTRACT section 5, "Sweeps"); the same jobs either way (and the same results, but where a plan's time limit
bites, which depends on the load of the machine that runs it)."""
from __future__ import annotations

import os
import sys
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable, Optional

from uav_isac_ros.reproduce.jobs import run_job


class ProgressBar:
    """A one-line text progress bar on stderr (a line per update when stderr is not a terminal).

    The bar counts jobs; the time left is estimated from the jobs' expected costs
    (``total_cost``), since the long runs go first.
    """

    def __init__(self, total: int, enabled: bool = True, stream=None, width: int = 28, total_cost: Optional[float] = None):
        self.total, self.done, self.enabled, self.width = total, 0, enabled, width
        self.total_cost = float(total_cost) if total_cost else float(total)
        self.done_cost = 0.0
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()

    def update(self, label: str, cost: float = 1.0) -> None:
        self.done += 1
        self.done_cost += cost
        if not self.enabled:
            return
        frac = self.done / max(self.total, 1)
        fill = int(round(self.width * frac))
        el = time.perf_counter() - self.t0
        cfrac = min(self.done_cost / max(self.total_cost, 1e-9), 1.0)
        eta = el / cfrac - el if cfrac > 0 else 0.0
        line = (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total} {100 * frac:3.0f}% "
                f"{hms(el)} elapsed, ~{hms(eta)} left | {label}")
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(160) + ("\n" if self.done >= self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


def _job_label(job: dict, out: dict) -> str:
    tail = f"{out.get('wall_time_s', 0.0):.1f} s"
    if job["kind"] == "plan":
        return f"{job['name']} {job['method']}: {out['status']} ({tail})"
    return f"{job['kind']} {job.get('name', '')} seed {job.get('seed', '')} ({tail})"


def run_jobs(jobs: list[dict], workers: int, follow_up: Optional[Callable[[dict, dict], list[dict]]] = None,
             expected_follow_ups: int = 0, progress: bool = True, scheduler: Optional[str] = None) -> list[tuple[dict, dict]]:
    """Run independent jobs (longest first) on ``workers`` processes, or on the Dask cluster whose scheduler is at
    ``scheduler``; ``follow_up`` may add jobs as results arrive."""
    if scheduler:
        return run_jobs_on_dask(jobs, scheduler, follow_up, progress)
    follow_cost = 30.0 * expected_follow_ups
    bar = ProgressBar(len(jobs) + expected_follow_ups, enabled=progress,
                      total_cost=sum(j.get("cost", 1.0) for j in jobs) + follow_cost)
    pending = sorted(jobs, key=lambda j: -j.get("cost", 1.0))
    done: list[tuple[dict, dict]] = []
    if workers <= 1:
        while pending:
            job = pending.pop(0)
            out = run_job(job)
            done.append((job, out))
            bar.update(_job_label(job, out), job.get("cost", 1.0))
            if follow_up:
                pending.extend(follow_up(job, out))
        return done
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one BLAS thread per worker: the workers already use every core
    import multiprocessing as mp

    # run_job pickles by its module name (uav_isac_ros.reproduce.jobs), even under -m
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = {ex.submit(run_job, j): j for j in pending}
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in finished:
                job = futures.pop(fut)
                out = fut.result()
                done.append((job, out))
                bar.update(_job_label(job, out), job.get("cost", 1.0))
                for nj in (follow_up(job, out) if follow_up else []):
                    futures[ex.submit(run_job, nj)] = nj
    return done


def run_jobs_on_dask(jobs: list[dict], scheduler: str, follow_up: Optional[Callable[[dict, dict], list[dict]]] = None,
                     progress: bool = True) -> list[tuple[dict, dict]]:
    """``run_jobs`` on a Dask cluster: one task per job, biggest cost first, a dead worker's job rescheduled
    (``sweep.engine.run_tasks``). A job that fails ends the reproduction, as on the process pool.
    Raises ``sweep.engine.EngineError`` when the scheduler cannot be reached."""
    from uav_isac_ros.sweep.engine import Item, Progress, connect, dashboard_link, run_tasks

    tag = uuid.uuid4().hex[:8]  # task keys unique on a scheduler that outlives this call
    count = [0]

    def item(job: dict) -> Item:
        count[0] += 1
        return Item(key=f"reproduce-{tag}-{count[0]}-{job['kind']}", payload=job, cost=job.get("cost", 1.0))

    done: list[tuple[dict, dict]] = []

    def on_result(it: Item, out: Optional[dict], error: Optional[BaseException]) -> list[Item]:
        if error is not None:
            raise RuntimeError(f"reproduction job {it.key} failed on the cluster: {type(error).__name__}: {error}")
        done.append((it.payload, out))
        return [item(j) for j in (follow_up(it.payload, out) if follow_up else [])]

    client, _ = connect(scheduler)
    try:
        items = [item(j) for j in jobs]
        bar = Progress(len(items), sum(i.cost for i in items), enabled=progress, dashboard=dashboard_link(client), unit="jobs")
        try:
            run_tasks(client, run_job, items, on_result, progress=bar)
        finally:
            bar.close()
    finally:
        client.close()
    return done
