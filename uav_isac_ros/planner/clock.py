"""The plan clock: ``time_limit_s`` as a deadline for the whole call (CONTRACT section 6, "On time").

One ``PlanClock`` per plan, started when ``planner.plan()`` is called (before the problem is built). It
gives every phase its end as an absolute ``time.perf_counter()`` value:

* ``work_end``: t0 + L (L = ``time_limit_s``), or earlier when the final check's reserve needs it. The method
  starts nothing after it (starts, continuation stages, exchange rounds; IPOPT's hook stops there).
* ``check_end``: the end of the exact checks of the iterations: a check still running may finish a candidate
  after ``work_end``, up to the hard end less the final check's reserve; a candidate still undecided then is
  refused (``certify``'s deadline), never accepted.
* ``final_end``: the end of the final check (decide + gap mode): the hard end less ``PACKAGING_S`` (the result
  and PLAN.json). A final check the deadline cuts falls back on the certificate the accepted iterate already
  holds (decide mode, exact formulas: it proves the plan, without the closed gap).
* ``hard_end``: t0 + max(1.1 L, L + 1 s): the call returns before it.
* ``last_resort_end``: while no plan is proven, the seed's initial loop (the last resort) may be searched beyond
  ``work_end``, until halfway to ``check_end``: the slack the contract grants the call is better spent on a proven
  loop than on returning ``failed`` (a limit far below a plan's cost, even 1e-6 s, still gets the loop the seed's
  step a finds first, as before the deadline); its check still ends by ``check_end``.

The final check's reserve is budgeted from the measured cost of the checks so far (``note_check``): the
largest check seen, times ``FINAL_CHECK_FACTOR`` (the gap mode costs about 1.5 times the decide mode on the
scale scenarios: 0.22 s against 0.15 s for 100 slots). Without a binding limit none of these ends is reached,
and a plan is what it was.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

FINAL_CHECK_FACTOR = 3.0  # the final check's reserve: this times the largest check measured so far
MIN_FINAL_RESERVE_S = 0.05  # ... and at least this
CHECK_SHARE = 0.5  # one candidate's check may take at most this share of the time left for the checks ...
UNCAPPED_CHECK_S = 4.0  # ... when more than this is left (issue 24, robust planning at 5 m: a candidate the certificate
# could not decide took 75 s of a 120 s limit, and the plan ended with none proven)
PACKAGING_S = 0.05  # the result, its records and PLAN.json after the final check (measured: < 10 ms for 200 slots)


def hard_limit_s(time_limit_s: float) -> float:
    """max(1.1 L, L + 1 s): how long a plan with ``time_limit_s`` = L may take in all (CONTRACT section 6)."""
    return max(1.1 * float(time_limit_s), float(time_limit_s) + 1.0)


@dataclass
class PlanClock:
    """The deadlines of one plan (module docstring); ``t0`` is ``time.perf_counter()`` at the call's start."""

    time_limit_s: float
    t0: float = field(default_factory=time.perf_counter)
    should_stop: Optional[Callable[[], bool]] = None  # the caller's cancel, polled with the clock

    def __post_init__(self) -> None:
        self.stopped = False
        self.longest_check_s = 0.0  # the most expensive exact check measured so far

    # -- the ends, absolute perf_counter seconds ------------------------------------------------------
    @property
    def hard_end(self) -> float:
        return self.t0 + hard_limit_s(self.time_limit_s)

    @property
    def final_reserve_s(self) -> float:
        """Time kept for the final check: ``FINAL_CHECK_FACTOR`` times the most expensive check seen so far."""
        return max(FINAL_CHECK_FACTOR * self.longest_check_s, MIN_FINAL_RESERVE_S)

    @property
    def final_end(self) -> float:
        return self.hard_end - PACKAGING_S

    @property
    def check_end(self) -> float:
        return self.final_end - self.final_reserve_s

    def candidate_check_end(self, now: float) -> float:
        """The end of one candidate's check started at ``now``: ``check_end``, but at most ``CHECK_SHARE`` of the
        time left until it, unless that is under ``UNCAPPED_CHECK_S`` (a candidate the certificate cannot decide
        is refused at its end and leaves time for another, planned further below the limit)."""
        left = self.check_end - now
        return self.check_end if left <= UNCAPPED_CHECK_S else now + CHECK_SHARE * left

    @property
    def work_end(self) -> float:
        return min(self.t0 + self.time_limit_s, self.check_end)

    @property
    def last_resort_end(self) -> float:
        return self.work_end + 0.5 * max(self.check_end - self.work_end, 0.0)

    # -- reading it -----------------------------------------------------------------------------------
    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    def cancelled(self) -> bool:
        """True once the caller's ``should_stop`` said stop (kept)."""
        if not self.stopped and self.should_stop is not None and self.should_stop():
            self.stopped = True
        return self.stopped

    def remaining_s(self) -> float:
        """Seconds left for the method's work (until ``work_end``); 0 once cancelled."""
        if self.cancelled():
            return 0.0
        return self.work_end - time.perf_counter()

    def note_check(self, seconds: float, passed: bool = True) -> None:
        """Record what one exact check took (the final check's reserve follows the largest that passed: the final
        check runs on an accepted plan, and a refused candidate's check, stopped at its witness or its budget, says
        nothing of what that costs)."""
        if passed:
            self.longest_check_s = max(self.longest_check_s, float(seconds))
