"""``time_limit_s`` as a deadline (CONTRACT section 6, issue 24): one plan clock, a refused undecided candidate."""
from __future__ import annotations

import time

import numpy as np
import pytest

from uav_isac_ros.certificate import certify
from uav_isac_ros.check.exact import exact_check
from uav_isac_ros.planner import PlanStatus, ReasonCode, plan
from uav_isac_ros.planner.clock import (CHECK_SHARE, FINAL_CHECK_FACTOR, MIN_FINAL_RESERVE_S, PACKAGING_S,
                                       UNCAPPED_CHECK_S, PlanClock, hard_limit_s)
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.scenario import Scenario


@pytest.fixture
def paper_xi2p5(paper_scenario_dict):
    return Scenario.from_dict({**paper_scenario_dict, "crb_max_m2": 2.5})


@pytest.fixture(scope="module")
def planned(small_scenario):
    return plan(small_scenario)


def test_the_hard_limit_is_the_contracts():
    assert hard_limit_s(5.0) == 6.0 and hard_limit_s(20.0) == 22.0 and hard_limit_s(0.1) == pytest.approx(1.1)


def test_the_clock_keeps_the_final_checks_reserve_from_the_measured_checks():
    clock = PlanClock(10.0, t0=100.0)
    assert clock.hard_end == 111.0 and clock.final_end == 111.0 - PACKAGING_S
    assert clock.work_end == 110.0  # a cheap check: the limit's own slack holds the final check
    clock.note_check(0.6)
    clock.note_check(0.2)  # the reserve follows the most expensive check
    assert clock.final_reserve_s == pytest.approx(FINAL_CHECK_FACTOR * 0.6)
    assert clock.check_end == pytest.approx(111.0 - PACKAGING_S - FINAL_CHECK_FACTOR * 0.6)
    assert clock.work_end == pytest.approx(clock.check_end) and clock.work_end < 110.0  # ends early enough for it


def test_a_refused_candidates_check_does_not_set_the_final_checks_reserve():
    clock = PlanClock(10.0, t0=100.0)
    clock.note_check(5.0, passed=False)  # stopped at its witness or its budget: says nothing of the final check
    assert clock.final_reserve_s == pytest.approx(MIN_FINAL_RESERVE_S)
    clock.note_check(0.4, passed=True)
    assert clock.final_reserve_s == pytest.approx(FINAL_CHECK_FACTOR * 0.4)


def test_one_candidates_check_may_take_half_the_time_left_unless_little_is_left():
    clock = PlanClock(100.0, t0=0.0)
    end = clock.check_end
    assert clock.candidate_check_end(10.0) == pytest.approx(10.0 + CHECK_SHARE * (end - 10.0))
    near = end - 0.5 * UNCAPPED_CHECK_S
    assert clock.candidate_check_end(near) == end  # at the end of the budget a check may use all that is left
    assert clock.candidate_check_end(end + 1.0) == end


@pytest.mark.parametrize("limit_s", [0.05, 0.5, 1.5])
def test_a_plan_with_a_short_limit_ends_within_the_contracts_bound_with_a_proven_plan_or_a_time_limit_failure(
        paper_xi2p5, limit_s):
    sc = paper_xi2p5.with_updates(time_limit_s=limit_s)
    plan(sc.with_updates(time_limit_s=1e-3))  # start-up: the method's and the LP's imports (outside the bound)
    t0 = time.perf_counter()
    res = plan(sc)
    took = time.perf_counter() - t0
    assert took <= hard_limit_s(limit_s), f"{took:.3f} s for time_limit_s = {limit_s}"
    if res.feasible:
        assert res.status in (PlanStatus.TIME_LIMIT, PlanStatus.CONVERGED) and res.certificate.proven
        problem = PlanProblem.from_scenario(sc)
        assert exact_check(problem.model, problem.audit, res.xy_m).ok  # proven by the exact check, not only by the plan's own word
    else:
        assert res.status == PlanStatus.FAILED and res.reason_code == ReasonCode.TIME_LIMIT


def test_certify_at_an_expired_deadline_leaves_the_open_slots_undecided_never_proven(small_scenario, planned):
    problem = PlanProblem.from_scenario(small_scenario)
    ok = certify(problem.model, problem.region, planned.xy_m, limit_m2=problem.model.crb_max_m2)
    assert ok.proven and not ok.timed_out and ok.cells > 16 * problem.model.num_slots  # needs more than one level
    late = certify(problem.model, problem.region, planned.xy_m, limit_m2=problem.model.crb_max_m2,
                   deadline_s=time.perf_counter() - 1.0)
    assert late.timed_out and not late.proven and late.undecided_slots.size > 0 and late.violated_slots.size == 0
    assert late.cells < ok.cells  # it stopped after the first level
    assert np.all(late.per_slot_upper_bound_m2 >= ok.per_slot_lower_bound_m2)  # its bounds still hold


def test_a_candidate_undecided_at_the_plans_deadline_is_refused(small_scenario, planned):
    ctx = PlanContext(PlanProblem.from_scenario(small_scenario.with_updates(time_limit_s=1e-3)),
                      t0=time.perf_counter() - 10.0)  # every end of this clock has passed
    chk = ctx.check(planned.xy_m)
    assert not chk.ok and chk.crb_undecided and chk.motion_ok and chk.detection_ok
    assert any("by the plan's deadline" in f for f in chk.failures())
    with pytest.raises(AssertionError):  # the context never keeps it
        ctx.accept(ctx.iterate(planned.xy_m, planned.schedule, optimal_schedule=False, check=chk))
    assert PlanContext(ctx.problem).check(planned.xy_m).ok  # the same candidate with time left: proven
