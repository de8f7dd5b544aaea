"""The switch policy of a re-plan (``operations.switching``), without ROS: when, from where, the fallback."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.model.shapes import circle
from uav_isac_ros.operations import switching as sw
from uav_isac_ros.planner import PlanStatus, ReasonCode, plan
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.scenario import Scenario


@pytest.fixture
def scenario(small_scenario_dict):
    return Scenario.from_dict(small_scenario_dict)


@pytest.fixture
def loop(scenario):
    slot_s = scenario.period_s / scenario.num_slots
    return Loop(circle(np.zeros(2), 60.0, scenario.num_slots), 7 * NS_PER_S, slot_s)


def test_the_first_plan_has_no_switch(scenario):
    d = sw.decide_switch(None, "", scenario, 0, 5.0, 0.0)
    assert d.switch is None and d.kind == sw.SwitchKind.FIRST and d.why == "first plan"


def test_a_new_frame_is_a_discontinuous_switch_that_names_both_frames(scenario, loop):
    d = sw.decide_switch(loop, "odom", scenario, 0, 5.0, 0.0)
    assert d.switch is None and d.kind == sw.SwitchKind.DISCONTINUOUS
    assert "DISCONTINUOUS" in d.why and "'odom'" in d.why and f"'{scenario.frame_id}'" in d.why


@pytest.mark.parametrize("now_s", [7.0, 8.3, 41.99, 1000.0])
def test_a_continuous_switch_starts_at_the_first_old_pose_time_after_the_lead_from_the_commanded_position(
        scenario, loop, now_s):
    now_ns, lead_s = int(now_s * NS_PER_S), 5.0
    d = sw.decide_switch(loop, scenario.frame_id, scenario, now_ns, lead_s, 0.0)
    s = d.switch
    assert d.kind == sw.SwitchKind.CONTINUOUS and s is not None
    slot_ns = loop.slot_s * NS_PER_S
    assert s.time_ns >= now_ns + lead_s * NS_PER_S
    assert s.time_ns - (now_ns + lead_s * NS_PER_S) < slot_ns + 1  # the first pose time, not a later one
    assert ((s.time_ns - loop.start_ns) / slot_ns) == pytest.approx(round((s.time_ns - loop.start_ns) / slot_ns), abs=1e-6)
    np.testing.assert_allclose(s.fixed_start_m, loop.position_at(s.time_ns))
    np.testing.assert_allclose(s.warm_xy_m[0], s.fixed_start_m, atol=1e-9)  # the warm start begins at the pin
    assert s.budget_s == pytest.approx(0.5 * lead_s) and s.lead_s == pytest.approx((s.time_ns - now_ns) / NS_PER_S)


def test_recent_overruns_lengthen_the_lead_but_not_the_budget(scenario, loop):
    calm = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0).switch
    late = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 4.0).switch  # lead >= 2.5 + 8 + 0.5 s
    assert late.budget_s == calm.budget_s == 2.5
    assert late.lead_s >= 11.0 > calm.lead_s


def test_the_planned_scenario_ends_before_the_switch(scenario, loop):
    s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0).switch
    assert sw.planned_scenario(scenario, s).time_limit_s == 2.5
    assert sw.planned_scenario(scenario, None) is scenario
    long = scenario.with_updates(time_limit_s=1.0)
    assert sw.planned_scenario(long, s) is long  # a shorter limit of the user's stays


def test_a_pin_outside_the_new_omega_asks_for_an_unpinned_plan_and_nothing_else_does(scenario, loop):
    s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0).switch
    outside = plan(scenario, fixed_start_m=np.array([5000.0, 0.0]))  # Omega decides before any method runs
    assert outside.status == PlanStatus.INFEASIBLE and outside.reason_code == ReasonCode.FIXED_START_OUTSIDE
    assert sw.needs_unpinned_plan(s, outside)
    assert not sw.needs_unpinned_plan(None, outside)
    other = PlanResult(status=PlanStatus.INFEASIBLE, method="default", scenario=scenario, omega=None,
                       reason="fixed start words in a reason decide nothing", reason_code=ReasonCode.CRB_LIMIT)
    assert not sw.needs_unpinned_plan(s, other)
    text = sw.unpinned_text(s, outside)
    assert text.startswith("DISCONTINUOUS switch") and outside.reason in text


def test_a_re_plan_that_ran_out_of_its_cut_time_limit_says_to_raise_the_lead(scenario, loop):
    s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0).switch
    timed = PlanResult(status=PlanStatus.FAILED, method="default", scenario=scenario, omega=None, reason="x",
                       reason_code=ReasonCode.TIME_LIMIT)
    assert "raise switch_lead_s" in sw.failure_hint(s, timed, 2.5) and "2.5 s" in sw.failure_hint(s, timed, 2.5)
    assert sw.failure_hint(None, timed, 2.5) == ""
    solver = PlanResult(status=PlanStatus.FAILED, method="default", scenario=scenario, omega=None, reason="time limit",
                        reason_code=ReasonCode.SOLVER_FAILURE)
    assert sw.failure_hint(s, solver, 2.5) == ""


def test_the_overrun_follows_the_latest_plan_and_decays_by_half():
    assert sw.next_overrun_s(0.0, 3.0, 2.5) == pytest.approx(0.5)
    assert sw.next_overrun_s(2.0, 1.0, 2.5) == pytest.approx(1.0)  # in time: half the previous figure
    assert sw.next_overrun_s(0.0, 1.0, 2.5) == 0.0


def test_a_plan_ready_within_10_ms_of_the_switch_time_is_late(scenario, loop):
    s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0).switch
    assert sw.late_by_s(s, s.time_ns - int(0.05 * NS_PER_S)) is None
    assert sw.late_by_s(s, s.time_ns - int(0.005 * NS_PER_S)) == pytest.approx(-0.005)
    assert sw.late_by_s(s, s.time_ns + NS_PER_S) == pytest.approx(1.0)


def _time_limit_failure(sc) -> PlanResult:
    return PlanResult(status=PlanStatus.FAILED, method=sc.method, scenario=sc, omega=None, reason="time limit",
                      reason_code=ReasonCode.TIME_LIMIT)


def test_the_lead_covers_the_plans_deadline(scenario, loop):
    from uav_isac_ros.planner.clock import hard_limit_s

    for lead_s in (0.5, 2.0, 5.0, 30.0):  # a short lead grows until the plan's deadline fits before the switch
        s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, lead_s, 0.0).switch
        assert s.lead_s >= hard_limit_s(s.budget_s) + sw.PUBLISH_MARGIN_S - 1e-9


def test_a_switch_missing_its_budget_takes_a_longer_budget_and_a_later_switch_time(scenario, loop):
    sc = scenario.with_updates(time_limit_s=30.0)
    first = sw.decide_switch(loop, sc.frame_id, sc, 0, 5.0, 0.0).switch
    assert first.budget_s == 2.5
    now_ns = 3 * NS_PER_S  # the pinned plan failed after its 2.5 s budget (and less than its deadline) had passed
    later = sw.later_switch(loop, sc, now_ns, first, _time_limit_failure(sc), 0.0)
    assert later is not None and later.budget_s == 2.0 * first.budget_s
    assert later.time_ns > first.time_ns and later.asked_ns == now_ns
    assert later.lead_s >= sw._lead_s(later.budget_s, 0.0)  # the longer plan still ends before its switch time
    np.testing.assert_allclose(later.fixed_start_m, loop.position_at(later.time_ns))  # still continuous
    assert "flies on" in sw.later_text(first, later)
    # the budget grows up to the scenario's own limit, then a time-limit failure is the plan's own
    capped = sw.later_switch(loop, sc, now_ns, sw.Switch(0, first.time_ns, first.fixed_start_m, first.warm_xy_m, 20.0),
                             _time_limit_failure(sc), 0.0)
    assert capped.budget_s == 30.0
    assert sw.later_switch(loop, sc, now_ns, capped, _time_limit_failure(sc), 0.0) is None
    # other failures are not the budget's: no later switch
    infeasible = PlanResult(status=PlanStatus.INFEASIBLE, method=sc.method, scenario=sc, omega=None, reason="crb",
                            reason_code=ReasonCode.CRB_LIMIT)
    assert sw.later_switch(loop, sc, now_ns, first, infeasible, 0.0) is None


def test_a_needed_budget_carries_to_the_next_switch(scenario, loop):
    s = sw.decide_switch(loop, scenario.frame_id, scenario, 0, 5.0, 0.0, min_budget_s=10.0).switch
    assert s.budget_s == 10.0 and s.lead_s >= 11.0 + sw.PUBLISH_MARGIN_S
