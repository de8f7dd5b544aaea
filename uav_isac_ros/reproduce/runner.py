"""The reproduction's jobs on the job engine (``uav_isac_ros.jobs``): on this machine's worker processes,
or with a scheduler address on a Dask cluster (CONTRACT section 5, "Sweeps"); the same jobs either way
(and the same results, but where a plan's time limit bites, which depends on the load of the machine
that runs it), with the engine's progress bar."""
from __future__ import annotations

import uuid
from typing import Callable, Optional

from uav_isac_ros.jobs import Item, Progress, run_items
from uav_isac_ros.reproduce.jobs import run_job

FOLLOW_UP_COST = 30.0  # the expected cost of a follow-up job not known yet (the progress bar's time left)


def _job_label(item: Item, out: dict) -> str:
    job = item.payload
    tail = f"{out.get('wall_time_s', 0.0):.1f} s"
    if job["kind"] == "plan":
        return f"{job['name']} {job['method']}: {out['status']} ({tail})"
    return f"{job['kind']} {job.get('name', '')} seed {job.get('seed', '')} ({tail})"


def run_jobs(jobs: list[dict], workers: int, follow_up: Optional[Callable[[dict, dict], list[dict]]] = None,
             expected_follow_ups: int = 0, progress: bool = True, scheduler: Optional[str] = None) -> list[tuple[dict, dict]]:
    """Run independent jobs (longest first) on ``workers`` processes, or on the Dask cluster whose scheduler is
    at ``scheduler`` (one task per job, a dead worker's job rescheduled); ``follow_up`` may add jobs as results
    arrive. Returns (job, output) pairs in the order they finished. A job that fails ends the reproduction
    (``RuntimeError`` naming it); raises ``jobs.EngineError`` when the scheduler cannot be reached."""
    tag = uuid.uuid4().hex[:8]  # task keys unique on a scheduler that outlives this call
    count = [0]

    def item(job: dict) -> Item:
        count[0] += 1
        return Item(key=f"reproduce-{tag}-{count[0]}-{job['kind']}", payload=job, cost=job.get("cost", 1.0))

    done: list[tuple[dict, dict]] = []

    def on_result(it: Item, out: Optional[dict], error: Optional[BaseException]) -> list[Item]:
        if error is not None:
            raise RuntimeError(f"reproduction job {it.key} failed: {type(error).__name__}: {error}") from error
        done.append((it.payload, out))
        return [item(j) for j in (follow_up(it.payload, out) if follow_up else [])]

    client = None
    if scheduler:
        from uav_isac_ros.jobs.cluster import connect, dashboard_link

        client, _ = connect(scheduler)
    try:
        items = [item(j) for j in jobs]
        bar = Progress(len(items), sum(i.cost for i in items), enabled=progress, unit="jobs",
                       dashboard=dashboard_link(client) if client is not None else "",
                       expected=expected_follow_ups, expected_cost=FOLLOW_UP_COST)
        try:
            run_items(run_job, items, on_result, workers=workers, client=client, progress=bar, label=_job_label)
        finally:
            bar.close()
    finally:
        if client is not None:
            client.close()
    return done
