"""The local back end of the job engine: a pool of spawned worker processes on this machine (one BLAS
thread each), or this process itself for one worker."""
from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Optional

from uav_isac_ros.jobs.base import Item, Label, OnResult, deliver, limit_native_threads
from uav_isac_ros.jobs.progress import Progress


def _call(fn: Callable[[Any], Any], item: Item, retries: int) -> tuple[Any, Optional[BaseException]]:
    for attempt in range(retries + 1):
        try:
            return fn(item.payload), None
        except Exception as exc:  # handed to on_result, which decides (a row, or the end of the run)
            if attempt == retries:
                return None, exc
    raise AssertionError("unreachable")  # pragma: no cover


def run_local(fn: Callable[[Any], Any], items: list[Item], on_result: OnResult, workers: int = 1,
              progress: Optional[Progress] = None, label: Optional[Label] = None, retries: int = 0) -> None:
    """``run_items`` on this machine. ``fn`` must be importable by its module name (the workers are spawned
    and unpickle it); with ``workers <= 1`` the items run one after the other here, follow-ups last."""
    pending = sorted(items, key=lambda it: -it.cost)
    if workers <= 1:
        while pending:
            item = pending.pop(0)
            out, error = _call(fn, item, retries)
            pending.extend(deliver(item, out, error, on_result, progress, label))
        return
    limit_native_threads()  # inherited by the spawned workers, which already use every core
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = {ex.submit(fn, it.payload): (it, 0) for it in pending}
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in finished:
                item, tries = futures.pop(fut)
                error = fut.exception()
                if error is not None and tries < retries:
                    futures[ex.submit(fn, item.payload)] = (item, tries + 1)
                    continue
                out = None if error is not None else fut.result()
                for nxt in deliver(item, out, error, on_result, progress, label):
                    futures[ex.submit(fn, nxt.payload)] = (nxt, 0)
