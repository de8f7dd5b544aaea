"""The solve state of one planning run: clock, reference set F, accepted iterates, best, progress records.

Every method (``methods/nlp``, ``methods/scp``) plans through a ``PlanContext``, so the exact
check, the reference set F, the iteration records and the time limit work the same way
whichever method runs. The problem itself (model, canonical region, Omega, audit, users, pin) is the
frozen ``planner.problem.PlanProblem`` the context holds; ``ctx.model``, ``ctx.omega`` and the others
read it. The context holds nothing of any one method (the SCP family builds its convex subproblem
itself), so a method loads only its own solver.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, CheckReport, exact_check
from uav_isac_ros.model.crb import crb_m2
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.regions import Region
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.model.system import Model
from uav_isac_ros.planner.clock import PlanClock
from uav_isac_ros.planner.errors import PlanStopped, PlanTimeout
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.records import IterationRecord, Phase, ProgressCallback
from uav_isac_ros.planner.status import PlanStatus
from uav_isac_ros.scenario import Scenario


@dataclass
class Iterate:
    """An exactly checked trajectory with its schedule and objective.

    ``local_schedule`` is the SCP's own shares (the next surrogate is built around
    them, and ``local_objective`` is what the iterations compare); ``schedule`` is
    what the user gets: the same shares, or the exact LP optimum for the trajectory.
    """

    xy_m: np.ndarray
    schedule: np.ndarray  # the shares returned to the user
    local_schedule: np.ndarray  # the shares the next surrogate is built around
    throughput_bits_per_hz: np.ndarray  # exact U_k at ``schedule``
    local_objective: float  # exact min_k U_k at ``local_schedule``
    check: CheckReport

    @property
    def min_throughput(self) -> float:
        return float(np.min(self.throughput_bits_per_hz))


def ranks_above(it: Iterate, best: Optional[Iterate]) -> bool:
    """Whether ``it`` becomes the best plan over ``best``: a higher min throughput (on a tie the earlier one stays)."""
    return best is None or it.min_throughput > best.min_throughput


@dataclass
class Outcome:
    """Why a method's iterations ended (the iterate to return is ``PlanContext.best``)."""

    status: PlanStatus  # converged, iteration_limit or time_limit
    rejected_max_crb_m2: Optional[float] = None  # largest whole-region CRB of a candidate the exact check refused
    reason: str = ""  # set when the iterations stopped on something other than the tolerance

    def with_status(self, status: PlanStatus, reason: str = "") -> "Outcome":
        return Outcome(status, self.rejected_max_crb_m2, reason)


@dataclass
class PlanContext:
    """The solve state of one plan of ``problem``: its clock (``planner.clock.PlanClock``: the deadlines of the
    scenario's ``time_limit_s``) starts at ``t0`` (default: now; ``plan()`` passes the time it started, before
    the problem was built)."""

    problem: PlanProblem
    progress: Optional[ProgressCallback] = None
    should_stop: Optional[Callable[[], bool]] = None  # polled with the clock: True cancels the plan
    t0: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.clock = PlanClock(self.scenario.time_limit_s, self.t0, self.should_stop)
        self.start_label = "cold"  # the start the running iterations came from ("warm" or "cold")
        self.best_start = ""  # the start of ``best``
        self.records: list[IterationRecord] = []
        self.reference_m = np.empty((0, 2))
        self.accepted: list[Iterate] = []  # every accepted iterate, oldest first (fallbacks for the final check)
        self.best: Optional[Iterate] = None  # the accepted iterate with the highest returned objective

    @cached_property
    def rng(self) -> np.random.Generator:
        """The plan's generator (``random_seed``), made at its first use: only the SCP methods draw (the paper's
        reference targets), and numpy.random costs a ``default`` plan's start-up some 30 ms of imports."""
        return np.random.default_rng(self.scenario.random_seed)

    # -- the problem (frozen, ``PlanProblem``) ------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        return self.problem.scenario

    @property
    def model(self) -> Model:
        return self.problem.model

    @property
    def users_m(self) -> np.ndarray:
        return self.problem.users_m

    @property
    def region(self) -> Region:
        return self.problem.region

    @property
    def omega(self) -> Omega:
        return self.problem.omega

    @property
    def audit(self) -> RegionAudit:
        return self.problem.audit

    @property
    def fixed_start_m(self) -> Optional[np.ndarray]:
        """q_0 of every trajectory (a continuous plan switch), metres; None when unpinned."""
        return self.problem.fixed_start_m

    # -- clock --------------------------------------------------------------------------------------
    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def stopped(self) -> bool:
        """True once the caller's ``should_stop`` returned True (as of the last poll)."""
        return self.clock.stopped

    def remaining_s(self) -> float:
        """Seconds left for the method's work (``PlanClock.work_end``: the time limit, less the final check's
        reserve when that needs more than the limit's slack); 0 once the caller's ``should_stop`` said stop."""
        return self.clock.remaining_s()

    def check_time(self) -> None:
        if self.remaining_s() <= 0.0:
            raise PlanStopped() if self.stopped else PlanTimeout()

    # -- exact evaluation ---------------------------------------------------------------------------
    def check(self, xy_m: np.ndarray, close_gap: bool = False) -> CheckReport:
        """The exact check of an iteration's candidate, by ``PlanClock.candidate_check_end`` (a candidate the
        deadline leaves undecided is refused; with a tracking tolerance it stops at the first violation found); a
        passed check's cost sets the final check's reserve.

        ``close_gap`` (with a tracking tolerance only): the same decision, and the same certificate also closes its gap
        to ``PUBLISHED_TOLERANCE``, as the final check does (``pipeline._final`` then takes this check for it, should
        this iterate be the plan: the same call on the same trajectory). A gap check the deadline cuts before a slot
        is violated (``CheckReport.cut_by_the_deadline``) is run again in decide mode, so that the gap never refuses
        a candidate the decision accepts."""
        t0 = time.perf_counter()
        robust = self.model.tracking_tolerance_m > 0.0
        tolerance = PUBLISHED_TOLERANCE if close_gap and robust else None
        chk = self._exact_check(xy_m, t0, tolerance)
        if tolerance is not None and chk.cut_by_the_deadline:
            chk = self._exact_check(xy_m, time.perf_counter(), None)
        self.clock.note_check(time.perf_counter() - t0, passed=chk.ok)
        return chk

    def _exact_check(self, xy_m: np.ndarray, t0: float, tolerance: Optional[float]) -> CheckReport:
        return exact_check(self.model, self.audit, xy_m, fixed_start_m=self.fixed_start_m, tolerance=tolerance,
                           deadline_s=self.clock.candidate_check_end(t0), workers=self.scenario.plan_workers,
                           stop_at_violation=self.model.tracking_tolerance_m > 0.0)

    def slot_rates(self, xy_m: np.ndarray) -> np.ndarray:
        """delta*R_{n,k}, (N, K)."""
        return self.model.slot_s * self.model.rates_bits_per_s_hz(xy_m, self.users_m)

    def accept(self, it: Iterate) -> Iterate:
        """Keep an iterate the exact check passed (``best`` if it is the best so far); never an unchecked one."""
        if not it.check.ok:
            raise AssertionError("PlanContext.accept: the iterate failed the exact check: " + "; ".join(it.check.failures()))
        self.accepted.append(it)
        if ranks_above(it, self.best):
            self.best, self.best_start = it, self.start_label
        return it

    def iterate(self, xy_m: np.ndarray, schedule: np.ndarray, optimal_schedule: bool, check: CheckReport | None = None,
                lp: tuple[np.ndarray, np.ndarray] | None = None) -> Iterate:
        """Evaluate a trajectory exactly; with ``optimal_schedule`` the returned shares are the LP optimum (``lp``: its
        ``lp_schedule`` when the caller has it)."""
        check = check if check is not None else self.check(xy_m)
        u = self.model.throughput_bits_per_hz(xy_m, schedule, self.users_m)
        it = Iterate(np.asarray(xy_m, float), schedule, schedule, u, float(u.min()), check)
        return self.with_lp_shares(it, lp) if optimal_schedule else it

    def with_lp_shares(self, it: Iterate, lp: tuple[np.ndarray, np.ndarray] | None = None) -> Iterate:
        """The same iterate returning the exact LP shares for its trajectory (its SCP shares and check kept)."""
        returned, u = self.lp_schedule(it.xy_m) if lp is None else lp
        return Iterate(it.xy_m, returned, it.local_schedule, u, it.local_objective, it.check)

    def lp_schedule(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact LP shares of ``xy_m`` and the users' throughput with them (no exact check)."""
        shares = best_schedule(self.slot_rates(xy_m))[0]
        return shares, self.model.throughput_bits_per_hz(xy_m, shares, self.users_m)

    # -- reference targets F ------------------------------------------------------------------------
    def add_reference(self, points_m: np.ndarray, tolerance_m: float | None = None) -> np.ndarray:
        """Add points to F, skipping any within ``tolerance_m`` (default a quarter of the audit's
        grid spacing) of a point already in F; returns their indices in F."""
        idx = []
        tol = 0.25 * self.audit.spacing_m if tolerance_m is None else tolerance_m
        for p in np.atleast_2d(points_m):
            if self.reference_m.shape[0]:
                d = np.linalg.norm(self.reference_m - p, axis=1)
                j = int(np.argmin(d))
                if d[j] <= tol:
                    idx.append(j)
                    continue
            self.reference_m = np.vstack((self.reference_m, p))
            idx.append(self.reference_m.shape[0] - 1)
        return np.asarray(idx, int)

    def reference_crb(self, xy_m: np.ndarray) -> np.ndarray:
        """Exact Phi at every point of F for every start slot, (N, |F|)."""
        if self.reference_m.shape[0] == 0:
            return np.empty((self.model.num_slots, 0))
        return crb_m2(self.model, xy_m, self.reference_m)

    # -- progress -----------------------------------------------------------------------------------
    def record(self, *, iteration: int, phase: Phase, iterate: Iterate | None, max_crb_m2: float, solve_s: float = 0.0,
               crb_rows: int = 0, solver_status: str = "", accepted: bool = False, note: str = "",
               ipopt_solve: bool = False, elapsed_s: Optional[float] = None) -> None:
        """Append one progress record (``records.IterationRecord``) and hand it to the caller's callback.
        ``elapsed_s``: when it happened on the plan clock (default: now; a start run in a worker process is
        recorded here when its result is taken, with the time the worker recorded it)."""
        rec = IterationRecord(
            iteration=iteration, phase=Phase(phase),
            min_throughput_bits_per_hz=iterate.local_objective if iterate is not None else float("nan"),
            max_crb_m2=float(max_crb_m2), elapsed_s=self.elapsed_s if elapsed_s is None else elapsed_s, solve_s=solve_s, crb_rows=crb_rows,
            reference_targets=int(self.reference_m.shape[0]), solver_status=solver_status, accepted=accepted, note=note,
            best_min_throughput_bits_per_hz=self.best.min_throughput if self.best is not None else float("nan"),
            ipopt_solve=ipopt_solve)
        self.records.append(rec)
        if self.progress is not None:
            self.progress(rec)
