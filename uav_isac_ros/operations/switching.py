"""The continuous plan switch (CONTRACT section 4): when a re-plan takes over, from where, and the fallback.

A re-plan continues the published loop: the new trajectory's period starts at ``t_s``, the first
pose time of the old loop at least ``lead`` ahead of the request, and its pose 0 is pinned at the
old loop's commanded position ``p_old(t_s)``; the old loop seen from ``t_s`` is the warm start. The
plan's time limit is half of ``switch_lead_s`` (the core checks it between iterations, so a plan
overruns by up to an iteration and its final check); the lead grows to twice the overrun recent
plans showed. When no loop passes through the commanded position (``ReasonCode.FIXED_START_OUTSIDE``:
it is outside the new Omega), the plan is made again without the pin: a DISCONTINUOUS switch,
said loudly. A plan that ends after ``t_s`` is not published.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Optional

import numpy as np

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

MISSED_SWITCH_S = -0.01  # a plan ready less than 10 ms before t_s counts as late (publishing takes about 1 ms)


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
                  switch_lead_s: float, overrun_s: float) -> SwitchDecision:
    """How a plan asked for at ``now_ns`` continues the published loop (None: the first plan)."""
    if published is None:
        return SwitchDecision(None, SwitchKind.FIRST, "first plan")
    if published_frame != scenario.frame_id:
        return SwitchDecision(None, SwitchKind.DISCONTINUOUS, (
            f"DISCONTINUOUS switch: frame_id changed from '{published_frame}' to '{scenario.frame_id}', "
            f"so the new trajectory cannot continue the old one"))
    budget_s = 0.5 * float(switch_lead_s)
    lead_s = max(float(switch_lead_s), budget_s + 2.0 * overrun_s + 0.5 * (overrun_s > 0))
    # at an old pose time: with the same slot the warm start is then the old poses themselves (it passed the
    # exact check), where a switch between poses would re-sample chords (a different CRB)
    t_s = published.next_pose_time(now_ns + int(round(lead_s * NS_PER_S)))
    slot_s = scenario.period_s / scenario.num_slots
    switch = Switch(now_ns, t_s, published.position_at(t_s), published.resampled(t_s, scenario.num_slots, slot_s), budget_s)
    return SwitchDecision(switch, SwitchKind.CONTINUOUS)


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
