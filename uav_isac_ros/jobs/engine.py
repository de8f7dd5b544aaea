"""``run_items``: the one entry of the job engine; the back end is the caller's choice (a Dask client, or
this machine's processes)."""
from __future__ import annotations

from typing import Any, Callable, Optional

from uav_isac_ros.jobs.base import Item, Label, OnResult
from uav_isac_ros.jobs.progress import Progress


def run_items(fn: Callable[[Any], Any], items: list[Item], on_result: OnResult, *, workers: int = 1,
              client=None, progress: Optional[Progress] = None, label: Optional[Label] = None,
              retries: int = 0) -> None:
    """Run ``fn(item.payload)`` for every item, the biggest cost first, and call ``on_result(item, out,
    error)`` in this process as each finishes (its follow-up items are submitted at once). With ``client``
    (a ``distributed.Client``, from ``cluster.connect``) the items run on that cluster, else on ``workers``
    processes of this machine (``workers <= 1``: in this process). A job that raises is tried ``retries``
    more times, then handed to ``on_result`` as its ``error``."""
    if client is not None:
        from uav_isac_ros.jobs.cluster import run_on_cluster

        run_on_cluster(client, fn, items, on_result, progress=progress, label=label, retries=retries)
    else:
        from uav_isac_ros.jobs.local import run_local

        run_local(fn, items, on_result, workers=workers, progress=progress, label=label, retries=retries)
