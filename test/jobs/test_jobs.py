"""The job engine (``uav_isac_ros.jobs``) on its local back end, and its one progress bar.

The Dask back end runs the same items in ``test/sweep/test_sweep_cluster.py`` (a real scheduler and
workers; the reproduction's jobs there give the same results on both back ends). The job functions here
are the standard library's (``math.sqrt``), so that the spawned workers unpickle them by name.
"""
from __future__ import annotations

import io
import math

import pytest

from uav_isac_ros.jobs import Item, Progress, hms, limit_native_threads, run_items


def collect(items, workers, follow=None, retries=0, fn=math.sqrt, progress=None):
    seen = []

    def on_result(item, out, error):
        seen.append((item.key, out, None if error is None else type(error)))
        return follow(item, out) if follow else []

    run_items(fn, items, on_result, workers=workers, progress=progress, retries=retries)
    return seen


@pytest.mark.parametrize("workers", [1, 2])
def test_every_item_runs_once_with_its_follow_ups_and_a_raising_job_is_an_error_for_on_result(workers):
    items = [Item("a", 4.0, cost=1.0), Item("b", 9.0, cost=5.0), Item("bad", -1.0, cost=2.0)]

    def follow(item, out):  # one follow-up per first-round result
        return [] if item.key.startswith("again") or out is None else [Item("again " + item.key, out * out, cost=0.5)]

    seen = collect(items, workers, follow)
    assert sorted(seen, key=str) == sorted([("a", 2.0, None), ("b", 3.0, None), ("bad", None, ValueError),
                                            ("again a", 2.0, None), ("again b", 3.0, None)], key=str)
    if workers == 1:  # in this process: the biggest cost first, follow-ups after the first round
        assert [k for k, _, _ in seen] == ["b", "bad", "a", "again b", "again a"]


def test_a_job_that_keeps_raising_is_tried_retries_more_times_then_handed_over():
    calls = []

    def flaky(x):
        calls.append(x)
        if len(calls) < 3:
            raise RuntimeError("transient")
        return x

    assert collect([Item("k", 7.0)], 1, retries=2, fn=flaky) == [("k", 7.0, None)] and len(calls) == 3
    calls.clear()
    assert collect([Item("k", 7.0)], 1, retries=1, fn=flaky) == [("k", None, RuntimeError)] and len(calls) == 2


def test_an_error_raised_by_on_result_ends_the_run():
    def on_result(item, out, error):
        if error is not None:
            raise RuntimeError(f"{item.key} failed") from error
        return []

    with pytest.raises(RuntimeError, match="bad failed"):
        run_items(math.sqrt, [Item("bad", -1.0)], on_result, workers=1)


def test_progress_off_a_terminal_is_a_line_per_item_with_done_failed_and_time_left():
    buf = io.StringIO()
    bar = Progress(3, total_cost=6.0, stream=buf, dashboard="http://127.0.0.1:8787/status")
    bar.update(Item("a", None, cost=3.0, label="big run"))
    bar.update(Item("b", None, cost=2.0), failed=True)
    bar.update(Item("c", None, cost=1.0), label="from the result")
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0] == "Dask dashboard: http://127.0.0.1:8787/status"
    assert lines[1].startswith("1/3 runs done, 0 failed") and "left | big run" in lines[1]
    assert lines[2].startswith("2/3 runs done, 1 failed") and lines[3].startswith("3/3 runs done, 1 failed")
    assert "~0:00 left" in lines[3] and lines[3].endswith("| from the result")


def test_progress_counts_expected_follow_ups_from_the_start_and_the_engine_moves_it():
    buf = io.StringIO()
    bar = Progress(2, total_cost=4.0, stream=buf, unit="jobs", expected=1, expected_cost=30.0)
    assert (bar.total, bar.total_cost) == (3, 34.0)

    def follow(item, out):
        return [Item("again", 1.0, cost=2.0)] if item.key == "a" else []

    collect([Item("a", 1.0, cost=3.0), Item("b", 4.0, cost=1.0)], 1, follow, progress=bar)
    assert (bar.total, bar.total_cost, bar.done) == (3, 6.0, 3)  # the follow-up took the expected place
    bar.add(Item("more", 1.0, cost=1.0))  # beyond the expected: one more
    assert (bar.total, bar.total_cost) == (4, 7.0)
    lines = buf.getvalue().splitlines()
    assert [ln.split(" jobs done")[0] for ln in lines] == ["1/3", "2/3", "3/3"]


def test_hms_and_the_native_thread_limit():
    assert (hms(59.4), hms(61), hms(3725)) == ("0:59", "1:01", "1:02:05")
    env = limit_native_threads({"OMP_NUM_THREADS": "4"})
    assert env == {"OMP_NUM_THREADS": "4", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

