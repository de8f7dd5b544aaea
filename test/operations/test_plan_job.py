"""The planner's plan job (``operations.plan_job``) without ROS: every branch with a fake solver and a fake clock."""
from __future__ import annotations

import threading
from typing import Callable, Optional

import numpy as np
import pytest

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.operations.plan_job import (JobOutcomeKind, JobPhase, JobState, Level, PlanJob, PublishedLoop,
                                              PublishReport)
from uav_isac_ros.operations.switching import SwitchKind
from uav_isac_ros.paths import default_params_path
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import load_scenario

T0_NS = 1_000 * NS_PER_S


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(default_params_path().parent / "paper.yaml")


def feasible(sc, xy=None) -> PlanResult:
    xy = np.column_stack([np.linspace(-50, 50, sc.num_slots), np.zeros(sc.num_slots)]) if xy is None else xy
    return PlanResult(status=PlanStatus.CONVERGED, method=sc.method, scenario=sc, omega=None, xy_m=xy,
                      schedule=np.full((sc.num_slots, sc.num_users), 1.0 / sc.num_users),
                      throughput_bits_per_hz=np.ones(sc.num_users), per_slot_max_crb_m2=np.ones(sc.num_slots))


def failed(sc, code: ReasonCode, status=PlanStatus.FAILED) -> PlanResult:
    return PlanResult(status=status, method=sc.method, scenario=sc, omega=None, reason="no", reason_code=code)


class FakeClock:
    """The node's clock: ``wait`` advances it (a cancel during the wait is the test's ``on_wait``)."""

    def __init__(self, now_ns: int = T0_NS):
        self.t_ns, self.mono_s = now_ns, 0.0
        self.waits: list[float] = []
        self.on_wait: Optional[Callable[[], None]] = None

    def now_ns(self) -> int:
        return self.t_ns

    def monotonic_s(self) -> float:
        return self.mono_s

    def wait(self, event: threading.Event, seconds: float) -> None:
        self.waits.append(seconds)
        if self.on_wait is not None:
            self.on_wait()
        if not event.is_set():
            self.t_ns += max(int(seconds * NS_PER_S), 1_000_000)

    def advance(self, seconds: float) -> None:
        self.t_ns += int(seconds * NS_PER_S)
        self.mono_s += seconds


class FakePorts:
    def __init__(self, sc, clock: FakeClock, results: list, solve_s: float = 0.1):
        self.sc, self.clock, self.results, self.solve_s = sc, clock, list(results), solve_s
        self.is_serving, self.is_alive, self.replan = True, True, False
        self.loop: Optional[PublishedLoop] = None
        self.solves: list[dict] = []
        self.events: list = []
        self.published_at: list[int] = []
        self.debounces = 0
        self.during_solve: Optional[Callable[[], None]] = None
        self.snapshot_value = (sc, "")

    def serving(self): return self.is_serving
    def inactive_text(self): return "inactive: the planner is inactive"
    def snapshot(self): return self.snapshot_value
    def published(self): return self.loop
    def switch_lead_s(self): return 5.0
    def auto_replan(self): return self.replan
    def alive(self): return self.is_alive
    def report(self, event): self.events.append(event)
    def progress(self, record, scenario): self.events.append(("progress", record))
    def restart_debounce(self): self.debounces += 1

    def solve(self, scenario, warm_xy_m, fixed_start_m, should_stop, progress):
        self.solves.append(dict(scenario=scenario, warm=warm_xy_m, fixed=fixed_start_m))
        progress("record")
        if self.during_solve is not None:
            self.during_solve()
        self.clock.advance(self.solve_s)
        item = self.results.pop(0)
        if isinstance(item, Exception):
            raise item
        if item == "cancel-aware":
            return failed(scenario, ReasonCode.CANCELLED, PlanStatus.CANCELLED) if should_stop() else feasible(scenario)
        return item

    def prepare(self, result, start_ns):
        return (result, self.clock.now_ns() if start_ns is None else start_ns)

    def publish(self, outputs):
        result, start_ns = outputs
        self.published_at.append(self.clock.now_ns())
        self.loop = PublishedLoop(Loop(np.asarray(result.xy_m, float), start_ns, result.slot_s), result.scenario.frame_id)
        return PublishReport(gap_m=0.0 if len(self.published_at) > 1 else None,
                             late_ms=(self.clock.now_ns() - start_ns) / 1e6)

    def states(self):
        return [e.state for e in self.events if not isinstance(e, tuple)]


def make(sc, results, **kw):
    clock = FakeClock()
    ports = FakePorts(sc, clock, results, **kw)
    return PlanJob(ports, clock), ports, clock


def test_a_first_plan_is_published_at_once_unpinned(scenario):
    job, ports, clock = make(scenario, [feasible(scenario)])
    out = job.run()
    assert out.kind == JobOutcomeKind.PUBLISHED and out.success and out.switch_kind == SwitchKind.FIRST
    assert ports.solves[0]["fixed"] is None and ports.solves[0]["warm"] is None
    assert ports.published_at == [T0_NS + int(0.1 * NS_PER_S)] and clock.waits == []
    assert ports.states() == [JobState.STARTED, JobState.DONE] and job.phase == JobPhase.IDLE
    assert job.last_switch == {"switch": "first"} and ("progress", "record") in ports.events


def test_a_replan_is_pinned_time_limited_and_published_exactly_at_its_switch_time(scenario):
    job, ports, clock = make(scenario, [feasible(scenario), feasible(scenario)])
    job.run()
    out = job.run()
    assert out.kind == JobOutcomeKind.PUBLISHED and out.switch_kind == SwitchKind.CONTINUOUS
    solve = ports.solves[1]
    assert solve["fixed"] is not None and solve["scenario"].time_limit_s == 2.5  # half of switch_lead_s
    t_s = job.last_switch["switch_time_ns"]
    assert ports.published_at[1] >= t_s and ports.published_at[1] - t_s < 2_000_000  # waited on the clock, then published
    assert clock.waits and max(clock.waits) <= 0.1  # the clock is read again at least every 0.1 s
    assert t_s - ports.published_at[0] >= 5.0 * NS_PER_S


def test_busy_is_refused_at_once_and_an_auto_replan_found_busy_runs_when_the_plan_ends(scenario):
    """The racy ROS test's rule, deterministic: the debounce fires while a plan is inside its solve."""
    job, ports, _ = make(scenario, [feasible(scenario)])
    inner: list = []
    ports.during_solve = lambda: inner.extend([job.run(), job.run(replan=True), job.pending, job.running])
    out = job.run()
    busy, busy_replan, pending_then, running_then = inner
    assert busy.kind == JobOutcomeKind.BUSY and busy_replan.kind == JobOutcomeKind.BUSY and not busy.success
    assert pending_then and running_then
    assert out.kind == JobOutcomeKind.PUBLISHED
    assert ports.debounces == 1 and not job.pending and not job.running  # the pending replan restarted the debounce
    assert ports.states().count(JobState.BUSY) == 2


def test_a_plain_busy_request_leaves_nothing_pending(scenario):
    job, ports, _ = make(scenario, [feasible(scenario)])
    ports.during_solve = lambda: job.run()
    job.run()
    assert ports.debounces == 0


def test_inactive_is_refused_before_anything(scenario):
    job, ports, _ = make(scenario, [])
    ports.is_serving = False
    out = job.run(replan=True)
    assert out.kind == JobOutcomeKind.INACTIVE and not job.pending and ports.solves == []
    assert ports.events[0].state == JobState.FAILED and ports.events[0].level == Level.WARN


def test_no_scenario_is_no_input_with_the_reason(scenario):
    job, ports, _ = make(scenario, [])
    ports.snapshot_value = (None, "no users: nothing received on /users yet")
    out = job.run()
    assert out.kind == JobOutcomeKind.NO_INPUT and out.message == ports.snapshot_value[1] and ports.solves == []
    assert ports.events[-1].level == Level.ERROR


@pytest.mark.parametrize("code", [ReasonCode.CRB_LIMIT, ReasonCode.WORKER_DIED, ReasonCode.TIME_LIMIT])
def test_a_plan_without_trajectory_fails_with_its_reason_code_and_publishes_nothing(scenario, code):
    job, ports, _ = make(scenario, [failed(scenario, code)])
    out = job.run()
    assert out.kind == JobOutcomeKind.FAILED and out.reason_code == code and ports.published_at == []
    assert ports.events[-1].state == JobState.FAILED


def test_a_solver_exception_is_a_failed_plan(scenario):
    job, ports, _ = make(scenario, [RuntimeError("boom")])
    out = job.run()
    assert out.kind == JobOutcomeKind.FAILED and out.reason_code == ReasonCode.SOLVER_FAILURE and not job.running


def test_a_pinned_pose_outside_omega_plans_again_unpinned_and_says_discontinuous(scenario):
    job, ports, _ = make(scenario, [feasible(scenario), failed(scenario, ReasonCode.FIXED_START_OUTSIDE,
                                                                PlanStatus.INFEASIBLE), feasible(scenario)])
    job.run()
    out = job.run()
    assert out.kind == JobOutcomeKind.PUBLISHED and out.switch_kind == SwitchKind.DISCONTINUOUS
    assert ports.solves[1]["fixed"] is not None and ports.solves[2]["fixed"] is None
    assert ports.solves[2]["warm"] is not None and ports.solves[2]["warm"].shape == (scenario.num_slots, 2)
    assert ports.events[-1].state == JobState.DONE and ports.events[-1].level == Level.WARN
    assert job.last_switch == {"switch": "discontinuous"}


def test_a_plan_that_ends_after_its_switch_time_is_late_publishes_nothing_and_is_retried_with_auto_replan(scenario):
    job, ports, _ = make(scenario, [feasible(scenario), feasible(scenario)])
    job.run()
    ports.solve_s, ports.replan = 30.0, True  # far past the 5 s lead
    out = job.run()
    assert out.kind == JobOutcomeKind.LATE and len(ports.published_at) == 1
    assert job.overrun_s == pytest.approx(30.0 - 2.5)  # the next lead allows twice that
    assert ports.debounces == 1  # auto_replan: retried


def test_a_late_plan_without_auto_replan_is_not_retried(scenario):
    job, ports, _ = make(scenario, [feasible(scenario), feasible(scenario)])
    job.run()
    ports.solve_s = 30.0
    assert job.run().kind == JobOutcomeKind.LATE and ports.debounces == 0


def test_cancel_during_the_solve_is_cancelled_and_publishes_nothing(scenario):
    job, ports, _ = make(scenario, ["cancel-aware"])
    acknowledged: list = []
    ports.during_solve = lambda: acknowledged.append(job.cancel("~/cancel was called"))
    out = job.run()
    assert acknowledged == [True] and out.kind == JobOutcomeKind.CANCELLED and out.reason_code == ReasonCode.CANCELLED
    assert ports.published_at == [] and "~/cancel was called" in ports.events[-1].message


def test_cancel_while_waiting_for_the_switch_time_publishes_nothing(scenario):
    job, ports, clock = make(scenario, [feasible(scenario), feasible(scenario)])
    job.run()
    clock.on_wait = lambda: job.cancel("the planner was deactivated")
    out = job.run()
    assert out.kind == JobOutcomeKind.CANCELLED and len(ports.published_at) == 1 and len(clock.waits) == 1


def test_cancel_with_no_plan_running_is_refused(scenario):
    job, _, _ = make(scenario, [])
    assert job.cancel("~/cancel was called") is False


def test_a_node_going_down_stops_the_plan(scenario):
    job, ports, _ = make(scenario, ["cancel-aware"])
    ports.during_solve = lambda: setattr(ports, "is_alive", False)
    out = job.run()
    assert out.kind == JobOutcomeKind.CANCELLED and "shutting down" in out.message


def test_deactivated_after_the_solve_publishes_nothing(scenario):
    job, ports, _ = make(scenario, [feasible(scenario)])
    ports.during_solve = lambda: job.cancel("the planner was deactivated")
    out = job.run()
    assert out.kind == JobOutcomeKind.CANCELLED and ports.published_at == []


def test_wait_idle_returns_once_the_plan_ended(scenario):
    job, ports, _ = make(scenario, [feasible(scenario)])
    started, release = threading.Event(), threading.Event()

    def gate() -> None:
        started.set()
        release.wait(5.0)
    ports.during_solve = gate
    thread = threading.Thread(target=job.run)
    thread.start()
    assert started.wait(5.0)
    assert job.running and job.wait_idle(0.01) is False
    release.set()
    assert job.wait_idle(5.0) is True
    thread.join(5.0)
    assert not job.running




def test_a_switch_that_misses_its_budget_is_planned_again_for_a_later_switch_and_published(scenario):
    sc = scenario.with_updates(time_limit_s=30.0)
    job, ports, _ = make(sc, [feasible(sc), failed(sc, ReasonCode.TIME_LIMIT), feasible(sc)])
    ports.snapshot_value = (sc, "")
    job.run()
    out = job.run()
    assert out.kind == JobOutcomeKind.PUBLISHED and out.switch_kind == SwitchKind.CONTINUOUS
    budgets = [s["scenario"].time_limit_s for s in ports.solves[1:]]
    assert budgets == [2.5, 5.0] and all(s["fixed"] is not None for s in ports.solves[1:])
    assert any("flies on" in e.message for e in ports.events if not isinstance(e, tuple))
    assert job.min_budget_s == 5.0  # the next re-plan starts from the budget this one needed
