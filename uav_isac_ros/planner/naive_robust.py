"""The naive robust baseline for a tracking tolerance eps (issue 15): plan as if eps were 0, below a tighter limit.

"Plan at xi_l (1 - c) with the smallest c whose plan passes the robust certificate": the plan is made with
``tracking_tolerance_m = 0``, the CRB limit ``xi_l (1 - c)`` and Omega shrunk by eps (detection radius
d0_bar - eps, so the detection half of the guarantee is not what decides), then judged by the exact check *at
eps* (``check.exact.exact_check`` with the robust certificate, limit xi_l). c is found by doubling from
``FIRST_MARGIN`` until a plan passes, then bisection to ``RESOLUTION``. The robust planner (``tracking_tolerance_m
= eps`` in the scenario) is compared with it in ``bench/bench_tracking.py``.

The margin search is a sequence of independent plans, not a method of its own; its result is the passing plan
with the smallest c (its throughput, and the summed planning time of every plan it needed).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Optional

from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, CheckReport, exact_check
from uav_isac_ros.planner.pipeline import plan
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.scenario import Scenario

FIRST_MARGIN = 0.005  # the first c tried after c = 0
MAX_MARGIN = 0.64  # c is not raised beyond this (doubling from FIRST_MARGIN: 0.005 ... 0.64)
RESOLUTION = 0.002  # bisection stops when the passing and the failing c are this close


@dataclass(frozen=True)
class NaiveRobust:
    """The passing plan with the smallest margin c found (``result`` None when none passed up to MAX_MARGIN)."""

    margin: Optional[float]
    result: Optional[PlanResult]
    check: Optional[CheckReport]  # the robust exact check of ``result`` (limit xi_l, tolerance eps)
    plans: int  # how many plans the search made
    elapsed_s: float  # their total time, with the checks

    @property
    def min_throughput_bits_per_hz(self) -> float:
        return float("nan") if self.result is None else float(self.result.min_throughput_bits_per_hz)

    @property
    def proven_max_crb_m2(self) -> float:
        """The proven bound at eps of the passing plan (the largest per-slot upper bound)."""
        return float("nan") if self.check is None else self.check.certificate.max_upper_bound_m2


def naive_scenario(problem: PlanProblem, margin: float) -> Scenario:
    """The scenario the baseline plans for ``problem``: eps 0, limit xi_l (1 - margin), detection radius d0_bar - eps."""
    scenario = problem.scenario
    return scenario.with_updates(tracking_tolerance_m=0.0, crb_max_m2=scenario.crb_max_m2 * (1.0 - margin),
                                 detection_radius_m=problem.model.guaranteed_detection_radius_m, detection_snr_db=None)


def naive_robust_plan(problem: PlanProblem, progress: Callable[[str], None] = lambda line: None) -> NaiveRobust:
    """Search the smallest margin c whose eps-0 plan passes the exact check at the problem's eps (module docstring)."""
    t0 = time.perf_counter()
    tried: dict[float, tuple[Optional[PlanResult], Optional[CheckReport]]] = {}

    def attempt(c: float) -> bool:
        res = plan(naive_scenario(problem, c))
        chk = None
        if res.xy_m is not None:
            chk = exact_check(problem.model, problem.audit, res.xy_m, tolerance=PUBLISHED_TOLERANCE,
                              workers=problem.scenario.plan_workers)
        ok = chk is not None and chk.ok
        tried[c] = (res if ok else None, chk if ok else None)
        worst = "-" if chk is None else f"{chk.worst.max_crb_m2:.4f}"
        progress(f"naive c = {c:.4f}: {res.status.value}, min throughput {res.min_throughput_bits_per_hz:.4f} bits/Hz, "
                 f"robust worst CRB {worst} m^2: {'passes' if ok else 'refused'}")
        return ok

    fail, good = 0.0, None
    if not attempt(0.0):
        c = FIRST_MARGIN
        while c <= MAX_MARGIN:
            if attempt(c):
                good = c
                break
            fail, c = c, 2.0 * c
        if good is not None:
            while good - fail > RESOLUTION:
                mid = 0.5 * (fail + good)
                if attempt(mid):
                    good = mid
                else:
                    fail = mid
    else:
        good = 0.0
    res, chk = tried.get(good, (None, None)) if good is not None else (None, None)
    return NaiveRobust(good, res, chk, len(tried), time.perf_counter() - t0)
