"""``workers`` (CONTRACT section 6, issue 24 part 3): the starts of ``default`` on more processes give the same plan.

The paper's scenario at xi 2.5 runs both starts (the star's path joins the tour's after its first stage, a rule
the parent applies afterwards to the speculative run) and at xi 10 skips the star (the CRB does not bind:
the speculative run is discarded); both plan bit for bit as with one process, the processes' records reach
the plan's, and no process outlives a plan, also a cancelled one.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from uav_isac_ros.methods.nlp import parallel
from uav_isac_ros.planner import plan
from uav_isac_ros.planner.status import PlanStatus
from uav_isac_ros.scenario import ScenarioError, load_scenario, machine_workers

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"


@pytest.fixture(scope="module")
def sequential() -> dict:
    """The paper's plans with one process at xi 2.5 and 10 (no time limit binding), made once for the module."""
    sc = load_scenario(PAPER).with_updates(time_limit_s=1e4, workers=1)
    return {xi: plan(sc.with_updates(crb_max_m2=xi)) for xi in (2.5, 10.0)}


@pytest.fixture
def taken(monkeypatch):
    """Every start the pool ran that the plan took (its index), whatever the size (``MIN_POOL_SLOTS`` 0)."""
    monkeypatch.setattr(parallel, "MIN_POOL_SLOTS", 0)
    out: list[int] = []
    take = parallel.StartPool.take

    def spy(self, ctx, index):
        run = take(self, ctx, index)
        if run is not None:
            out.append(run.index)
        return run

    monkeypatch.setattr(parallel.StartPool, "take", spy)
    return out


@pytest.fixture
def relaxed(monkeypatch):
    """For every plan with a pool: whether the plan took the pool process's speculative relaxed pass."""
    out: list[bool] = []
    take_relaxed = parallel.StartPool.take_relaxed

    def spy(self, ctx, best_converged):
        run = take_relaxed(self, ctx, best_converged)
        out.append(run is not None)
        return run

    monkeypatch.setattr(parallel.StartPool, "take_relaxed", spy)
    return out


def _children() -> list:
    """This process's live children (``multiprocessing``'s and any other, from /proc) but multiprocessing's resource
    tracker (one per process, started with the first pool: it removes the pool's semaphores should the process die,
    and ends with it)."""
    out = list(multiprocessing.active_children())
    for pid in (d for d in os.listdir("/proc") if d.isdigit()):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:  # ended meanwhile
            continue
        fields = stat.rsplit(")", 1)[1].split()  # state, ppid, ...
        if int(fields[1]) == os.getpid() and fields[0] != "Z" and "resource_tracker" not in cmdline:
            out.append((int(pid), cmdline))
    return out


def _new_children(before: list) -> list:
    return [c for c in _children() if c not in before]


def _records(res):
    return [(r.phase, r.note, r.accepted, r.solver_status, r.crb_rows, r.reference_targets, r.min_throughput_bits_per_hz,
             r.best_min_throughput_bits_per_hz) for r in res.iterations]


@pytest.mark.parametrize("xi_m2, star", [(2.5, "its continuation path joined the path from tour"),
                                         (10.0, "star: skipped: the CRB does not bind")])
def test_two_workers_plan_bit_for_bit_as_one(sequential, taken, relaxed, xi_m2, star):
    sc = load_scenario(PAPER).with_updates(crb_max_m2=xi_m2, time_limit_s=1e4)
    one = sequential[xi_m2]
    before = _children()
    two = plan(sc.with_updates(workers=2))
    assert _new_children(before) == []
    assert one.status == two.status == PlanStatus.CONVERGED
    np.testing.assert_array_equal(one.xy_m, two.xy_m)
    np.testing.assert_array_equal(one.schedule, two.schedule)
    assert one.min_throughput_bits_per_hz == two.min_throughput_bits_per_hz and one.start == two.start
    np.testing.assert_array_equal(one.reference_targets_m, two.reference_targets_m)
    # the same records (the pool process's records reach the plan's, cut where the sequential run stopped)
    np.testing.assert_equal(_records(one), _records(two))
    assert any(star in r.note for r in two.iterations)
    if xi_m2 == 2.5:
        assert taken == [1]  # the star ran in the pool process and its (cut) run was taken
    assert relaxed == [False]  # its relaxed pass began from the star's best plan, not the plan's: dropped


def test_a_replan_with_three_starts_on_two_workers_is_the_same(sequential, taken, relaxed):
    """A re-plan (warm start, first pose pinned): the warm start here, the tour in the pool, the star here while
    the tour runs (speculative as well), and the relaxed pass from the tour's best plan in the pool; the same plan
    and the same records as one process makes."""
    sc = load_scenario(PAPER).with_updates(crb_max_m2=2.5, time_limit_s=1e4, workers=1)
    warm = np.roll(sequential[2.5].xy_m, -3, axis=0)
    one = plan(sc, initial_xy_m=warm, fixed_start_m=warm[0].copy())
    assert taken == []  # one process: no pool
    taken.clear()
    before = _children()
    two = plan(sc.with_updates(workers=2), initial_xy_m=warm, fixed_start_m=warm[0].copy())
    assert _new_children(before) == []
    np.testing.assert_array_equal(one.xy_m, two.xy_m)
    np.testing.assert_array_equal(one.schedule, two.schedule)
    assert one.min_throughput_bits_per_hz == two.min_throughput_bits_per_hz and one.start == two.start
    np.testing.assert_equal(_records(one), _records(two))
    assert [r.note.split(":")[0] for r in two.iterations if r.phase == "nlp"][0] == "warm"
    assert sorted(taken) == [1, 2]  # the tour from the pool, the star from this process's own speculative run
    assert relaxed == [True]  # the best plan was the tour's: its relaxed pass was the pool process's
    assert any(r.note.startswith("relaxed best") and r.accepted for r in two.iterations)


def test_a_runs_best_plan_is_the_first_of_the_highest_value():
    it = [SimpleNamespace(min_throughput=v) for v in (1.0, 3.0, 2.0, 3.0)]
    run = parallel.StartRun(1, events=[("record", {}, 0.0)] + [("accept", x, None) for x in it])
    assert parallel.run_best(run) is it[1]
    assert parallel.run_best(parallel.StartRun(1)) is None
    assert parallel.run_converged(parallel.StartRun(1, converged=None)) is False


def test_workers_zero_is_refused_naming_the_key():
    sc = load_scenario(PAPER)
    for bad in (0, -2, 1.5, True, "two"):
        with pytest.raises(ScenarioError) as exc:
            sc.with_updates(workers=bad)
        assert exc.value.key == "workers"
    assert sc.workers is None and "workers" not in sc.to_dict()  # not given: the machine's cores
    assert sc.plan_workers == machine_workers() == len(os.sched_getaffinity(0))
    assert sc.with_updates(workers=3).plan_workers == 3 and sc.with_updates(workers=3).to_dict()["workers"] == 3


def test_no_process_outlives_a_cancelled_plan(monkeypatch, taken):
    sc = load_scenario(PAPER).with_updates(crb_max_m2=2.5, time_limit_s=1e4, workers=2)
    closed: list[int] = []  # the pool's processes when it was closed
    close = parallel.StartPool.close
    monkeypatch.setattr(parallel.StartPool, "close", lambda self: closed.append(len(self.executor._processes)) or close(self))
    seen: list[str] = []
    before = _children()
    res = plan(sc, progress=lambda rec: seen.append(rec.note), should_stop=lambda: len(seen) >= 1)
    assert res.status == PlanStatus.CANCELLED
    assert closed == [1]  # a pool with its process was running when the plan was cancelled
    assert _new_children(before) == []


def test_a_pool_process_that_dies_costs_only_time(monkeypatch, sequential, taken):
    """The pool's process is killed (a signal, the out-of-memory killer, an abort in IPOPT) before its start is
    taken: the plan runs that start itself and returns the same plan."""
    sc = load_scenario(PAPER).with_updates(crb_max_m2=2.5, time_limit_s=1e4)
    one = sequential[2.5]
    take = parallel.StartPool.take

    def kill_then_take(self, ctx, index):
        for proc in list(self.executor._processes.values()) if index in self.futures else []:
            os.kill(proc.pid, signal.SIGKILL)
            proc.join(5.0)
        return take(self, ctx, index)

    monkeypatch.setattr(parallel.StartPool, "take", kill_then_take)
    before = _children()
    two = plan(sc.with_updates(workers=2))
    assert taken == [] and _new_children(before) == []  # nothing taken from the dead pool
    np.testing.assert_array_equal(one.xy_m, two.xy_m)
    np.testing.assert_array_equal(one.schedule, two.schedule)
    assert one.min_throughput_bits_per_hz == two.min_throughput_bits_per_hz
    np.testing.assert_equal(_records(one), _records(two))


KILLED_PLAN = """
from uav_isac_ros.methods.nlp import parallel
from uav_isac_ros.planner import plan
from uav_isac_ros.scenario import load_scenario
parallel.MIN_POOL_SLOTS = 0
plan(load_scenario({paper!r}).with_updates(crb_max_m2=2.5, workers=2, time_limit_s=1e4))
"""


def test_the_pool_ends_when_the_plans_process_is_killed():
    """SIGKILL to the plan's process (its ``close`` never runs): its pool process sees it and ends by itself."""
    proc = subprocess.Popen([sys.executable, "-c", KILLED_PLAN.format(paper=str(PAPER))])
    try:
        deadline = time.monotonic() + 120.0
        while not _pool_of(proc.pid) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        pool = _pool_of(proc.pid)
        assert pool, "the plan started no pool process"
    finally:
        proc.kill()
        proc.wait()
    until = time.monotonic() + 10.0 * parallel.PARENT_WATCH_S
    while any(_alive(pid) for pid in pool) and time.monotonic() < until:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in pool)


def _pool_of(parent: int) -> list[int]:
    out = []
    for pid in (d for d in os.listdir("/proc") if d.isdigit()):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == parent and b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            out.append(int(pid))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
