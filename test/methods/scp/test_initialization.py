"""Algorithm 1 step a: the initial loop (``initialization.py``)."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.methods.scp.initialization import circle, initial_trajectory, regular_loop
from uav_isac_ros.scenario import Scenario


def test_circle_is_a_regular_polygon():
    xy = circle(np.array([1.0, 2.0]), 10.0, 8)
    assert np.linalg.norm(xy - [1.0, 2.0], axis=1) == pytest.approx(np.full(8, 10.0))
    steps = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
    assert steps == pytest.approx(np.full(8, 2 * 10.0 * np.sin(np.pi / 8)))


@pytest.mark.parametrize("change", [{}, {"max_speed_mps": 1.0}, {"detection_radius_m": 21.0}])
def test_initial_loop_meets_speed_and_omega(small_scenario_dict, change):
    """Centred at Omega's Chebyshev centre, within both the speed limit and Omega (a slow UAV, a tiny Omega)."""
    small_scenario_dict.update(change)
    ctx = PlanContext(PlanProblem.from_scenario(Scenario.from_dict(small_scenario_dict)))
    xy = initial_trajectory(ctx)
    assert xy.shape == (ctx.model.num_slots, 2)
    assert ctx.model.step_lengths_m(xy).max() <= ctx.model.max_step_m
    assert np.all(ctx.omega.contains(xy))
    c0, _ = ctx.omega.chebyshev()
    assert xy.mean(0) == pytest.approx(c0, abs=1e-6)


def test_star_polygon_keeps_its_chord_and_radius():
    xy = regular_loop(np.array([0.0, 0.0]), 10.0, 10, 2)  # a pentagon flown twice
    assert np.linalg.norm(xy, axis=1) == pytest.approx(np.full(10, 10.0))
    assert np.unique(np.round(xy, 9), axis=0).shape[0] == 5
    assert np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1) == pytest.approx(np.full(10, 2 * 10.0 * np.sin(2 * np.pi / 10)))


def test_a_star_polygon_is_chosen_when_no_circle_meets_the_crb(small_scenario_dict):
    """With a tight CRB limit no circle is feasible, but a star polygon (more angular diversity
    between consecutive echoes) is: the initial trajectory must be one that meets the limit."""
    small_scenario_dict["crb_max_m2"] = 0.01
    ctx = PlanContext(PlanProblem.from_scenario(Scenario.from_dict(small_scenario_dict)))
    c0, r0 = ctx.omega.chebyshev()
    r_speed = ctx.model.max_step_m / (2 * np.sin(np.pi / ctx.model.num_slots))
    circles = [circle(c0, f * min(r0, r_speed), ctx.model.num_slots) for f in np.linspace(0.1, 1.0, 10)]
    assert min(ctx.check(c).worst.max_crb_m2 for c in circles) > 0.01  # no circle is feasible
    xy = initial_trajectory(ctx)
    assert ctx.check(xy).ok


def test_the_quick_search_finds_a_feasible_star_no_better_than_the_full_one_and_a_stop_returns_at_once(small_scenario_dict):
    """Issue 24: under a deadline the search stops when asked (the best loop so far), and the quick search (each k's
    largest feasible radius, a few k past the best) returns a feasible loop from a subset of the full search's."""
    from uav_isac_ros.model.schedule import best_schedule

    small_scenario_dict.update(crb_max_m2=0.01, num_slots=16)  # no circle is feasible: the stars are searched
    ctx = PlanContext(PlanProblem.from_scenario(Scenario.from_dict(small_scenario_dict)))
    full = initial_trajectory(ctx)
    quick = initial_trajectory(ctx, should_stop=lambda: False, largest_feasible=True)
    assert ctx.check(quick).ok and ctx.check(full).ok
    value = lambda xy: best_schedule(ctx.slot_rates(xy))[1]  # noqa: E731
    assert value(quick) <= value(full)
    polls = []
    first = initial_trajectory(ctx, should_stop=lambda: polls.append(1) or True)
    assert len(polls) <= 2 and np.allclose(first, first[0])  # stopped before any loop (the circles, the stars): the centre
