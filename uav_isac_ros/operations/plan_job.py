"""One plan request of the planner node, without ROS: the job sequence and its typed outcome (CONTRACT 3-5).

``PlanJob.run`` is what ``~/plan`` and the auto-replan debounce call:

1. refused at once when the node is not serving (``JobOutcomeKind.INACTIVE``) or while another plan
   runs (``BUSY``; an auto-replan that finds a plan running is kept *pending* and the running plan
   restarts the debounce when it ends, so the newer inputs are planned);
2. the snapshot of the inputs (``NO_INPUT`` with the reason when there is no scenario);
3. the continuous switch (``operations.switching``): the pinned plan, with the time limit cut to end
   before the switch time ``t_s``; a pinned plan with no proven trajectory within that budget
   (``failed``, ``ReasonCode.TIME_LIMIT``) is made again for a later switch with a longer budget
   (``later_switch``, at most ``SWITCH_RETRIES`` times) while the old loop flies on, and the next re-plan
   starts from that budget; a pinned pose outside the new Omega plans again unpinned (a
   DISCONTINUOUS switch);
4. a plan without a trajectory is ``FAILED`` with its ``ReasonCode``; the overrun of the time
   limit is remembered (the next lead allows twice that);
5. a plan that ends after ``t_s`` publishes nothing (``LATE``; with auto-replan it is retried);
   else the job waits for ``t_s`` on the node's clock and publishes (``PUBLISHED``);
6. ``cancel`` (``~/cancel``, deactivation, shutdown) ends the solve or the wait: ``CANCELLED``, nothing
   published.

The node supplies the ports (``JobPorts``: snapshot, published loop, solve, prepare, publish, report,
restart the debounce) and the clock (``JobClock``); tests give fakes. Callers decide on
``JobOutcome.kind``, never on its message (which is the one-line answer of ``~/plan``).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Callable, Optional, Protocol

import numpy as np

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.operations.switching import (SWITCH_RETRIES, Switch, SwitchKind, decide_switch, failure_hint,
                                               late_by_s, later_switch, later_text, needs_unpinned_plan, next_overrun_s,
                                               planned_scenario, unpinned_text)
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

SPIN_LAST_NS = 3_000_000  # the last 3 ms before the switch time are waited without sleeping (timer slack)
WAIT_POLL_S = 0.1  # the clock (sim time too) is read again at least this often while waiting for t_s


class JobOutcomeKind(StrEnum):
    """How one plan request ended (``~/plan``'s ``success`` is ``PUBLISHED`` only)."""

    PUBLISHED = "published"  # a trajectory was published
    BUSY = "busy"  # refused at once: another plan runs
    INACTIVE = "inactive"  # refused at once: the node is not active
    NO_INPUT = "no_input"  # no scenario from the inputs (no users, no region, a bad combination)
    FAILED = "failed"  # the plan has no trajectory (``reason_code`` says why)
    LATE = "late"  # the plan ended after its switch time: nothing published
    CANCELLED = "cancelled"  # ~/cancel, deactivation or shutdown: nothing published


class JobPhase(StrEnum):
    """What the job does now (diagnostics ``state``)."""

    IDLE = "idle"
    RUNNING = "running"
    WAITING = "waiting"  # for the switch time


class JobState(StrEnum):
    """The plan event a ``JobEvent`` reports (diagnostics ``state`` of ``planner: <method>``)."""

    STARTED = "started"
    FAILED = "failed"
    BUSY = "busy"
    CANCELLED = "cancelled"
    DONE = "done"


class Level(StrEnum):
    OK = "ok"
    WARN = "warn"
    ERROR = "error"


@dataclass(frozen=True)
class JobEvent:
    """One plan event for diagnostics and the log."""

    state: JobState
    level: Level
    message: str
    result: Optional[PlanResult] = None  # with DONE
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class JobOutcome:
    """The typed end of one plan request; ``message`` is the one-line answer for people."""

    kind: JobOutcomeKind
    message: str
    result: Optional[PlanResult] = None
    reason_code: ReasonCode = ReasonCode.NONE
    switch_kind: Optional[SwitchKind] = None

    @property
    def success(self) -> bool:
        return self.kind == JobOutcomeKind.PUBLISHED


@dataclass(frozen=True)
class PublishedLoop:
    """The trajectory published now: its loop and frame (what a re-plan continues)."""

    loop: Loop
    frame_id: str


@dataclass(frozen=True)
class PublishReport:
    """What publishing prepared outputs measured: |p_new - p_old| at the publication time (None: first plan or
    a new frame) and how late after the period start it was published."""

    gap_m: Optional[float]
    late_ms: float


@dataclass(frozen=True)
class JobPorts:
    """What the job needs from its node (callables; a test passes any object with these methods)."""

    serving: Callable[[], bool]  # the node is active
    inactive_text: Callable[[], str]  # the answer of a node that is not active
    snapshot: Callable[[], tuple[Optional[Scenario], str]]  # the scenario of the inputs, or why there is none
    published: Callable[[], Optional[PublishedLoop]]  # the trajectory published now
    switch_lead_s: Callable[[], float]
    auto_replan: Callable[[], bool]
    # solve(scenario, warm_xy_m, fixed_start_m, should_stop, progress) -> PlanResult (the planning worker)
    solve: Callable[[Scenario, Optional[np.ndarray], Optional[np.ndarray], Callable[[], bool], Callable[[Any], None]],
                    PlanResult]
    prepare: Callable[[PlanResult, Optional[int]], Any]  # the messages of a result with this period start (None: now)
    publish: Callable[[Any], PublishReport]  # publish prepared messages
    report: Callable[[JobEvent], None]  # diagnostics and the log
    progress: Callable[[Any, Scenario], None]  # one iteration record of the running plan
    restart_debounce: Callable[[], None]  # the auto-replan debounce, for a pending replan
    alive: Callable[[], bool]  # false once the node is going down


class JobClock(Protocol):
    """The node's clock (``now_ns``, sim time too), a monotonic clock, and a wait that a cancel ends early."""

    def now_ns(self) -> int: ...
    def monotonic_s(self) -> float: ...
    def wait(self, event: threading.Event, seconds: float) -> None: ...


class SystemClock:
    """``JobClock`` on a ``now_ns`` callable (the ROS clock) and the system's monotonic clock."""

    def __init__(self, now_ns: Callable[[], int]):
        self.now_ns = now_ns

    @staticmethod
    def monotonic_s() -> float:
        return time.monotonic()

    @staticmethod
    def wait(event: threading.Event, seconds: float) -> None:
        if seconds <= 0:
            time.sleep(0)
        else:
            event.wait(seconds)


class PlanJob:
    """Runs plan requests one at a time (see the module docstring); thread-safe."""

    def __init__(self, ports: JobPorts, clock: JobClock):
        self._ports, self._clock = ports, clock
        self._lock = threading.Lock()  # held by the running plan
        self._cancel_mutex = threading.Lock()  # guards _running with the cancel flag: no cancel is lost
        self._running = False
        self._cancel = threading.Event()
        self._cancel_reason = ""
        self.pending = False  # an auto-replan refused as busy: the running plan restarts the debounce
        self.phase = JobPhase.IDLE
        self.overrun_s = 0.0  # how far recent re-plans ran past their time limit (decays by half per plan)
        self.min_budget_s = 0.0  # the budget a recent switch needed after missing a shorter one (decays by half)
        self.last_record: Any = None  # the running plan's latest iteration record
        self.last_switch: dict[str, Any] = {"switch": "none"}

    @property
    def running(self) -> bool:
        return self._lock.locked()

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait (``timeout_s`` at most) until no plan runs."""
        if self._lock.acquire(timeout=timeout_s):
            self._lock.release()
            return True
        return False

    def cancel(self, reason: str) -> bool:
        """Ask the running plan (or its wait for the switch time) to stop; False if none runs. Under the
        mutex the plan starts with, so a cancel is either seen by the plan or answered False."""
        with self._cancel_mutex:
            if not self._running:
                return False
            self._cancel_reason = reason
            self._cancel.set()
            return True

    def should_stop(self) -> bool:
        """The core's ``should_stop``: cancelled, or the node is going down."""
        if not self._cancel.is_set() and not self._ports.alive():
            self._cancel_reason = "the node is shutting down"
            self._cancel.set()
        return self._cancel.is_set()

    def _cancelled(self, event_text: Optional[str] = None) -> JobOutcome:
        if event_text is not None:
            self._ports.report(JobEvent(JobState.CANCELLED, Level.WARN, f"{event_text}: {self._cancel_reason}"))
        return JobOutcome(JobOutcomeKind.CANCELLED, f"cancelled: {self._cancel_reason or 'the plan was stopped'}",
                          reason_code=ReasonCode.CANCELLED)

    # -- the request ------------------------------------------------------------------------------
    def run(self, replan: bool = False) -> JobOutcome:
        """One plan request (``replan``: from the auto-replan debounce)."""
        ports = self._ports
        if not ports.serving():
            text = ports.inactive_text()
            ports.report(JobEvent(JobState.FAILED, Level.WARN, f"plan request refused: {text}"))
            return JobOutcome(JobOutcomeKind.INACTIVE, text)
        if replan:
            self.pending = True  # before trying the lock, so the running plan's ``finally`` cannot miss it
        if not self._lock.acquire(blocking=False):
            ports.report(JobEvent(JobState.BUSY, Level.WARN, "plan request refused: a plan is running"))
            return JobOutcome(JobOutcomeKind.BUSY, "busy: a plan is already running")
        self.pending = False  # this plan takes the latest inputs
        with self._cancel_mutex:
            self._cancel.clear()
            self._cancel_reason = ""
            self._running = True
        self.phase = JobPhase.RUNNING
        try:
            if not ports.serving():  # deactivated between the check above and the lock
                return JobOutcome(JobOutcomeKind.INACTIVE, ports.inactive_text())
            return self._run_locked()
        finally:
            with self._cancel_mutex:
                self._running = False
            self.phase = JobPhase.IDLE
            self.last_record = None
            self._lock.release()
            if self.pending and ports.serving():
                self.pending = False
                ports.restart_debounce()

    def _solve(self, scenario: Scenario, switch: Optional[Switch], warm_xy_m: Optional[np.ndarray] = None
               ) -> Optional[PlanResult]:
        """One core call; None if it was cancelled. A solver crash is a failed result, never an exception."""
        def progress(record: Any) -> None:
            self.last_record = record
            self._ports.progress(record, scenario)
        try:
            result = self._ports.solve(scenario, switch.warm_xy_m if switch is not None else warm_xy_m,
                                       switch.fixed_start_m if switch is not None else None, self.should_stop, progress)
        except Exception as exc:  # noqa: BLE001 - a solver crash must not take the node down
            result = PlanResult(status=PlanStatus.FAILED, method=scenario.method, scenario=scenario, omega=None,
                                reason=f"solver failure: {exc!r}", reason_code=ReasonCode.SOLVER_FAILURE)
        if result.status == PlanStatus.CANCELLED or self.should_stop():
            return None
        return result

    def _run_locked(self) -> JobOutcome:
        ports, clock = self._ports, self._clock
        scenario, reason = ports.snapshot()
        if scenario is None:
            ports.report(JobEvent(JobState.FAILED, Level.ERROR, reason))
            return JobOutcome(JobOutcomeKind.NO_INPUT, reason)
        began = clock.monotonic_s()
        prev = ports.published()
        decision = decide_switch(prev.loop if prev is not None else None, prev.frame_id if prev is not None else "",
                                 scenario, clock.now_ns(), ports.switch_lead_s(), self.overrun_s, self.min_budget_s)
        switch, kind, why = decision.switch, decision.kind, decision.why
        planned = planned_scenario(scenario, switch)
        what = (f"planning for {scenario.num_users} users, {len(scenario.region.parts)} regions; " +
                (f"switch at {switch.time_ns / 1e9:.3f} s from ({switch.fixed_start_m[0]:.2f}, "
                 f"{switch.fixed_start_m[1]:.2f}) m, time limit {planned.time_limit_s:g} s" if switch is not None else why))
        ports.report(JobEvent(JobState.STARTED, Level.OK, what))
        result = self._solve(planned, switch)
        if result is None:
            return self._cancelled("cancelled")
        moved = 0
        while switch is not None and moved < SWITCH_RETRIES:  # no proven plan within the budget: a later switch
            later = later_switch(prev.loop, scenario, clock.now_ns(), switch, result, self.overrun_s)
            if later is None:
                break
            moved += 1
            ports.report(JobEvent(JobState.STARTED, Level.WARN, later_text(switch, later)))
            switch, planned, began = later, planned_scenario(scenario, later), clock.monotonic_s()
            result = self._solve(planned, switch)
            if result is None:
                return self._cancelled("cancelled")
        if switch is not None:  # the next re-plan starts from the budget this one needed
            self.min_budget_s = switch.budget_s if moved and result.feasible else 0.5 * self.min_budget_s
        if needs_unpinned_plan(switch, result):
            why, kind = unpinned_text(switch, result), SwitchKind.DISCONTINUOUS
            ports.report(JobEvent(JobState.STARTED, Level.WARN, why))
            switch = None
            result = self._solve(scenario, None, warm_xy_m=prev.loop.resampled(
                clock.now_ns(), scenario.num_slots, scenario.period_s / scenario.num_slots))
            if result is None:
                return self._cancelled("cancelled")
        message = result.summary()
        if not result.feasible:
            message += failure_hint(switch, result, planned.time_limit_s)
            ports.report(JobEvent(JobState.FAILED, Level.ERROR, message))
            return JobOutcome(JobOutcomeKind.FAILED, message, result, result.reason_code, kind)
        took_s = clock.monotonic_s() - began
        if switch is not None:  # how far past its time limit this plan ran (the next lead allows twice that)
            self.overrun_s = next_overrun_s(self.overrun_s, took_s, planned.time_limit_s)
        outputs = ports.prepare(result, switch.time_ns if switch is not None else None)
        if switch is not None:
            late_s = late_by_s(switch, clock.now_ns())
            if late_s is not None:
                message = (f"failed: the plan ended {late_s:.2f} s after its switch time (it took {took_s:.2f} s; the "
                           f"lead was {switch.lead_s:.2f} s): nothing published, the previous trajectory stays; "
                           f"the next re-plan allows {2 * self.overrun_s:.2f} s more")
                ports.report(JobEvent(JobState.FAILED, Level.ERROR, message))
                self.pending = self.pending or ports.auto_replan()
                return JobOutcome(JobOutcomeKind.LATE, message, result, ReasonCode.NONE, kind)
            self.phase = JobPhase.WAITING
            if not self._wait_until(switch.time_ns):
                return self._cancelled("cancelled before the switch")
        if self.should_stop():  # cancelled or deactivated after the solve: nothing is published
            return self._cancelled("cancelled before publishing")
        published = ports.publish(outputs)
        switch_text = self._switch_text(switch, kind, why, published)
        message = f"{message}; {result.start or 'cold'} start; {switch_text}"
        level = Level.WARN if kind == SwitchKind.DISCONTINUOUS else Level.OK
        ports.report(JobEvent(JobState.DONE, level, message, result, extra={"start": result.start or "cold",
                                                                             **self.last_switch}))
        return JobOutcome(JobOutcomeKind.PUBLISHED, message, result, ReasonCode.NONE, kind)

    def _wait_until(self, t_ns: int) -> bool:
        """Wait on the clock until ``t_ns`` (read again at least every ``WAIT_POLL_S``); False if stopped."""
        while True:
            remaining = t_ns - self._clock.now_ns()
            if remaining <= 0:
                return True
            if self.should_stop():
                return False
            wait_s = 0.0 if remaining <= SPIN_LAST_NS else min((remaining - SPIN_LAST_NS) / NS_PER_S, WAIT_POLL_S)
            self._clock.wait(self._cancel, wait_s)

    def _switch_text(self, switch: Optional[Switch], kind: SwitchKind, why: str, published: PublishReport) -> str:
        if switch is None:
            self.last_switch = {"switch": str(kind)}
            return why
        self.last_switch = {"switch": str(kind), "switch_time_ns": switch.time_ns, "switch_gap_m": published.gap_m,
                            "switch_published_after_ms": published.late_ms, "switch_lead_s": switch.lead_s}
        return (f"continuous switch at {switch.time_ns / 1e9:.3f} s: |p_new - p_old| = {published.gap_m:.3f} m "
                f"at publication ({published.late_ms:.1f} ms after the switch time)")
