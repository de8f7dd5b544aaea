"""The continuous plan switch (CONTRACT section 4): when a re-plan takes over, from where, and the fallback.

A re-plan continues the published loop: the new trajectory's period starts at ``t_s``, the first
pose time of the old loop at least ``lead`` ahead of the request, and its pose 0 is pinned at the
old loop's commanded position ``p_old(t_s)``; the old loop seen from ``t_s`` is the warm start. The
plan's time limit is half of ``switch_lead_s`` (a deadline: the core ends within
``planner.clock.hard_limit_s`` of it, CONTRACT section 6), and the lead is at least that bound plus
``PUBLISH_MARGIN_S``; it grows to twice the overrun recent plans showed. When no loop passes through the
commanded position (``ReasonCode.FIXED_START_OUTSIDE``: it is outside the new Omega), the plan is made
again without the pin: a DISCONTINUOUS switch, said loudly. A plan that ends after ``t_s`` is not published.

A switch that cannot be met within its budget (the pinned plan ended ``failed`` with
``ReasonCode.TIME_LIMIT``: no proven trajectory in time) is not a failure while the old loop flies on:
``later_switch`` gives the same re-plan a budget ``BUDGET_GROWTH`` times longer (up to the scenario's own
``time_limit_s``) and the first old pose time far enough ahead for it, at most ``SWITCH_RETRIES`` times;
``decide_switch``'s ``min_budget_s`` carries the budget such a retry needed to the next re-plan.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Optional

import numpy as np

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.planner.clock import hard_limit_s
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

MISSED_SWITCH_S = -0.01  # a plan ready less than 10 ms before t_s counts as late (publishing takes about 1 ms)
PUBLISH_MARGIN_S = 0.5  # the lead exceeds the plan's deadline (``hard_limit_s`` of its budget) by at least this
SWITCH_RETRIES = 2  # a switch not met within its budget is moved later at most this many times
BUDGET_GROWTH = 2.0  # ... each time with this many times the budget


class SwitchKind(StrEnum):
    """How a published trajectory follows the previous one (diagnostics ``switch``)."""

    FIRST = "first"  # nothing was published before
    CONTINUOUS = "continuous"  # pose 0 at the old loop's commanded position at t_s, published at t_s
    DISCONTINUOUS = "discontinuous"  # a new frame, or no loop through the commanded position: a jump


@dataclass(frozen=True)
class Switch:
    """How a re-plan continues the published trajectory."""

    asked_ns: int  # when the plan was asked for
    time_ns: int  # t_s: the new trajectory's period start
    fixed_start_m: np.ndarray  # p_old(t_s): the new pose 0
    warm_xy_m: np.ndarray  # the old loop seen from t_s on the new slot grid
    budget_s: float  # the plan's time limit: it ends before t_s

    @property
    def lead_s(self) -> float:
        return (self.time_ns - self.asked_ns) / NS_PER_S


@dataclass(frozen=True)
class SwitchDecision:
    """A re-plan's switch, or None with the kind and the reason there is none."""

    switch: Optional[Switch]
    kind: SwitchKind
    why: str = ""


def decide_switch(published: Optional[Loop], published_frame: str, scenario: Scenario, now_ns: int,
                  switch_lead_s: float, overrun_s: float, min_budget_s: float = 0.0) -> SwitchDecision:
    """How a plan asked for at ``now_ns`` continues the published loop (None: the first plan). ``min_budget_s``:
    the budget a recent switch needed (``later_switch``): the budget is at least that, the lead follows it."""
    if published is None:
        return SwitchDecision(None, SwitchKind.FIRST, "first plan")
    if published_frame != scenario.frame_id:
        return SwitchDecision(None, SwitchKind.DISCONTINUOUS, (
            f"DISCONTINUOUS switch: frame_id changed from '{published_frame}' to '{scenario.frame_id}', "
            f"so the new trajectory cannot continue the old one"))
    budget_s = max(0.5 * float(switch_lead_s), float(min_budget_s))
    return SwitchDecision(_switch_at(published, scenario, now_ns, max(float(switch_lead_s), _lead_s(budget_s, overrun_s)),
                                     budget_s), SwitchKind.CONTINUOUS)


def _lead_s(budget_s: float, overrun_s: float) -> float:
    """The shortest lead for a plan of this budget: its deadline plus the publishing margin, and twice the overrun
    recent plans showed (a plan's own deadline bounds it; the worker and the messages add to it)."""
    return max(hard_limit_s(budget_s) + PUBLISH_MARGIN_S, budget_s + 2.0 * overrun_s + 0.5 * (overrun_s > 0))


def _switch_at(published: Loop, scenario: Scenario, now_ns: int, lead_s: float, budget_s: float) -> Switch:
    """The switch at the first old pose time at least ``lead_s`` after ``now_ns``."""
    # at an old pose time: with the same slot the warm start is then the old poses themselves (it passed the
    # exact check), where a switch between poses would re-sample chords (a different CRB)
    t_s = published.next_pose_time(now_ns + int(round(lead_s * NS_PER_S)))
    slot_s = scenario.period_s / scenario.num_slots
    return Switch(now_ns, t_s, published.position_at(t_s), published.resampled(t_s, scenario.num_slots, slot_s), budget_s)


def budget_missed(switch: Optional[Switch], result: PlanResult) -> bool:
    """A pinned plan found no proven trajectory within its switch's budget (``failed``, ``ReasonCode.TIME_LIMIT``)."""
    return (switch is not None and result.status == PlanStatus.FAILED and result.reason_code == ReasonCode.TIME_LIMIT)


def later_switch(published: Loop, scenario: Scenario, now_ns: int, switch: Switch, result: PlanResult,
                 overrun_s: float) -> Optional[Switch]:
    """After a switch missed its budget (``budget_missed``): the same re-plan asked at ``now_ns`` with
    ``BUDGET_GROWTH`` times the budget (at most the scenario's ``time_limit_s``) and the first old pose time far
    enough ahead for it, while the old loop flies on. None when the failure was not the budget's, or the budget
    already was the scenario's own limit (then the plan failed on its own terms)."""
    if not budget_missed(switch, result) or switch.budget_s >= scenario.time_limit_s:
        return None
    budget_s = min(BUDGET_GROWTH * switch.budget_s, float(scenario.time_limit_s))
    return _switch_at(published, scenario, now_ns, _lead_s(budget_s, overrun_s), budget_s)


def later_text(old: Switch, new: Switch) -> str:
    """The warning of a switch moved later."""
    return (f"no proven trajectory within the switch's budget of {old.budget_s:g} s: the switch moves to "
            f"{new.time_ns / 1e9:.3f} s with a budget of {new.budget_s:g} s (lead {new.lead_s:.2f} s); the current "
            f"trajectory flies on meanwhile")


def planned_scenario(scenario: Scenario, switch: Optional[Switch]) -> Scenario:
    """The scenario a switch plans: its time limit cut to the switch's budget."""
    if switch is not None and switch.budget_s < scenario.time_limit_s:
        return scenario.with_updates(time_limit_s=switch.budget_s)
    return scenario


def needs_unpinned_plan(switch: Optional[Switch], result: PlanResult) -> bool:
    """A switch whose pinned first pose lies outside the new Omega: plan again without it (discontinuous)."""
    return (switch is not None and not result.feasible and result.status == PlanStatus.INFEASIBLE
            and result.reason_code == ReasonCode.FIXED_START_OUTSIDE)


def unpinned_text(switch: Switch, result: PlanResult) -> str:
    """The warning of a discontinuous fallback."""
    return (f"DISCONTINUOUS switch: no trajectory through the commanded position "
            f"({switch.fixed_start_m[0]:.2f}, {switch.fixed_start_m[1]:.2f}) m at the switch ({result.reason}); "
            f"planned without it")


def failure_hint(switch: Optional[Switch], result: PlanResult, time_limit_s: float) -> str:
    """What to add to a failed re-plan's message: the time limit was cut by the switch."""
    if switch is not None and result.status == PlanStatus.FAILED and result.reason_code == ReasonCode.TIME_LIMIT:
        return f" (the time limit was cut to {time_limit_s:g} s to end before the switch; raise switch_lead_s)"
    return ""


def next_overrun_s(overrun_s: float, took_s: float, time_limit_s: float) -> float:
    """How far recent plans ran past their time limit: the latest, or half the previous figure if larger."""
    return max(0.5 * overrun_s, took_s - time_limit_s, 0.0)


def late_by_s(switch: Switch, now_ns: int) -> Optional[float]:
    """Seconds past the switch time at ``now_ns`` if the plan is too late to publish (else None)."""
    late_s = (now_ns - switch.time_ns) / NS_PER_S
    return late_s if late_s > MISSED_SWITCH_S else None
