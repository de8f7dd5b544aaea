"""Plans in a worker process (``planner.worker``): the same plan, and a dying worker fails only its plan."""
from __future__ import annotations

import os
import signal
import sys
import time

import numpy as np
import pytest

from uav_isac_ros.planner import PlanStatus, ReasonCode, plan
from uav_isac_ros.planner.worker import PlanWorker
from uav_isac_ros.scenario import MAX_NUM_SLOTS, Scenario


@pytest.fixture(scope="module")
def worker():
    w = PlanWorker()
    w.start()
    yield w
    w.close()


@pytest.fixture
def scenario(small_scenario_dict):
    return Scenario.from_dict(small_scenario_dict)


def test_the_worker_returns_the_plan_made_in_process_bit_for_bit_with_its_progress(worker, scenario):
    records = []
    res = worker.plan(scenario, progress=records.append)
    ref = plan(scenario)
    assert res.status == ref.status and res.feasible
    np.testing.assert_array_equal(res.xy_m, ref.xy_m)
    np.testing.assert_array_equal(res.schedule, ref.schedule)
    assert res.certificate.proven
    assert len(records) == len(ref.iterations) and [r.note for r in records] == [r.note for r in ref.iterations]


def test_a_worker_killed_during_a_solve_fails_that_plan_and_the_next_plan_works(worker, scenario):
    slow = scenario.with_updates(crb_max_m2=2.5)
    worker.start()
    pid = [worker.pid]

    def kill_at_the_first_record(rec):  # the worker is planning: kill it as the OOM killer would
        if len(pid) == 1:
            pid.append(rec)
            os.kill(pid[0], signal.SIGKILL)

    res = worker.plan(slow, progress=kill_at_the_first_record)
    assert res.status == PlanStatus.FAILED and res.reason_code == ReasonCode.WORKER_DIED and not res.feasible
    assert res.reason == "planning worker died (killed by SIGKILL)"
    assert res.summary() == "failed: planning worker died (killed by SIGKILL)"
    again = worker.plan(scenario)
    assert again.feasible and again.certificate.proven and worker.pid != pid[0]


def test_a_worker_that_ignores_the_stop_flag_is_killed_within_the_grace_and_the_plan_is_cancelled(worker, scenario):
    os.kill(worker.pid, signal.SIGSTOP)  # a worker stuck in native code: it cannot poll the flag
    t0 = time.monotonic()
    res = worker.plan(scenario, should_stop=lambda: time.monotonic() - t0 > 0.2)
    took = time.monotonic() - t0
    assert res.status == PlanStatus.CANCELLED and res.reason_code == ReasonCode.CANCELLED
    assert "did not stop within 1 s" in res.reason
    assert took < 0.2 + 1.0 + 0.5  # the stop, the 1 s grace, the kill
    assert worker.plan(scenario).feasible


def test_a_stop_the_worker_sees_is_a_cancelled_plan_without_a_kill(worker, scenario):
    worker.start()
    before = worker.pid
    res = worker.plan(scenario.with_updates(crb_max_m2=2.5), should_stop=lambda: True)
    assert res.status == PlanStatus.CANCELLED and worker.pid == before


def test_a_memory_cap_turns_a_runaway_plan_into_a_clean_failure(scenario):
    # a small plan needs well under 1000 MB of address space (a paper plan peaks near 700 MB); the largest plan the
    # scenario limits allow (MAX_NUM_SLOTS slots, 10-slot windows: slots x L^2 at its limit) does not fit: measured,
    # it runs out of a 1000 MB cap within 2 s (with 3-slot windows within 10 s to 70 s, by the machine's load)
    w = PlanWorker(memory_limit_mb=1000)
    try:
        huge = scenario.with_updates(num_slots=MAX_NUM_SLOTS, period_s=MAX_NUM_SLOTS * 4.0, localization_slots=10)
        res = w.plan(huge)
        assert res.status == PlanStatus.FAILED and not res.feasible
        assert res.reason_code in (ReasonCode.OUT_OF_MEMORY, ReasonCode.WORKER_DIED), res.reason
        assert w.plan(scenario).feasible  # the next plan works
    finally:
        w.close()


def test_a_worker_started_from_a_thread_that_ends_survives_it(scenario):
    """The node starts its worker from a short-lived thread; the worker must outlive that thread (Linux's
    parent-death signal follows the thread, which is why the worker watches its parent process instead)."""
    import threading

    w = PlanWorker()
    try:
        t = threading.Thread(target=w.warm_up)
        t.start()
        t.join()
        pid = w.pid
        time.sleep(0.5)
        assert w.pid == pid is not None
        res = w.plan(scenario)
        assert res.feasible and w.pid == pid
    finally:
        w.close()


def test_a_worker_stuck_past_the_plans_deadline_is_killed_and_the_plan_fails_on_time(worker, scenario):
    from uav_isac_ros.planner.clock import hard_limit_s

    short = scenario.with_updates(time_limit_s=0.5)
    worker.start()
    os.kill(worker.pid, signal.SIGSTOP)  # stuck in native code: its own clock cannot end the plan
    t0 = time.monotonic()
    res = worker.plan(short)
    took = time.monotonic() - t0
    assert res.status == PlanStatus.FAILED and res.reason_code == ReasonCode.TIME_LIMIT and not res.feasible
    assert hard_limit_s(0.5) + 1.0 <= took < hard_limit_s(0.5) + 1.0 + 0.5  # its deadline, the grace, the kill
    assert worker.plan(scenario).feasible


def test_close_ends_a_start_that_waits_for_a_worker_that_never_says_ready():
    """A node stopped while its worker starts (``warm_up`` on a thread holds the lock while it waits up to
    ``START_TIMEOUT_S`` for "ready"): ``close`` does not wait for that, the start gives up, the process is gone, and
    the closed worker plans no more."""
    import threading

    w = PlanWorker()
    w.command = [sys.executable, "-c", "import time; time.sleep(120)"]  # a worker that never says ready
    errors = []

    def warm():
        try:
            w.warm_up()
        except RuntimeError as exc:
            errors.append(str(exc))

    th = threading.Thread(target=warm)
    th.start()
    deadline = time.monotonic() + 30.0
    while w._proc is None and time.monotonic() < deadline:  # the start has spawned its process
        time.sleep(0.01)
    proc = w._proc
    assert proc is not None and proc.poll() is None
    t0 = time.monotonic()
    w.close()
    closed_in = time.monotonic() - t0
    th.join(10.0)
    assert not th.is_alive() and errors and "closed while it started" in errors[0]
    assert proc.poll() is not None  # killed
    assert closed_in < 5.0, closed_in  # not the 60 s of START_TIMEOUT_S
    with pytest.raises(RuntimeError, match="closed"):
        w.start()


def test_a_worker_whose_parent_closed_its_end_before_ready_exits_0_without_a_traceback():
    """A parent that goes away while its worker imports (a node stopped at start-up): the worker's "ready" meets a
    closed pipe. It ends with code 0 and writes nothing to the log it shares with the node (a CI failure: a
    ``BrokenPipeError`` traceback in the planner's log)."""
    import subprocess

    job_r, job_w = os.pipe()
    ans_r, ans_w = os.pipe()
    proc = subprocess.Popen([*PlanWorker().command, str(job_r), str(ans_w)], pass_fds=(job_r, ans_w),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    os.close(job_r)
    os.close(ans_w)
    os.close(ans_r)  # the reader is gone before the worker says "ready"
    try:
        out, _ = proc.communicate(timeout=60)
    finally:
        os.close(job_w)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and out == b"", (proc.returncode, out.decode()[-2000:])
