"""The job engine of the reproduction (``make reproduce``) and of the sweeps (``uav-isac-sweep``).

One way to run many independent jobs and hand each result back as it arrives: ``run_items(fn, items,
on_result, workers=..., client=...)`` runs ``fn(item.payload)`` for every ``Item``, the biggest cost
first, on this machine's worker processes (``local``: a spawned process pool, or this process for one
worker) or, given a Dask ``Client``, on that cluster (``cluster``: ``connect`` to a scheduler's address
or a local Dask cluster, a dead worker's task rescheduled); ``on_result`` may return follow-up items,
submitted at once. ``progress`` is the one progress bar both front ends show. ``base`` holds what the
back ends share. Nothing here imports the planner: the jobs' functions come from the callers.
"""
from uav_isac_ros.jobs.base import EngineError, Item, limit_native_threads
from uav_isac_ros.jobs.engine import run_items
from uav_isac_ros.jobs.progress import Progress, hms

__all__ = ["EngineError", "Item", "Progress", "hms", "limit_native_threads", "run_items"]
