"""Algorithm 1 step a: the initial circle (``initialization.py``)."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.context import PlanContext
from uav_isac_ros.initialization import circle, initial_circle
from uav_isac_ros.scenario import Scenario


def test_circle_is_a_regular_polygon():
    xy = circle(np.array([1.0, 2.0]), 10.0, 8)
    assert np.linalg.norm(xy - [1.0, 2.0], axis=1) == pytest.approx(np.full(8, 10.0))
    steps = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
    assert steps == pytest.approx(np.full(8, 2 * 10.0 * np.sin(np.pi / 8)))


@pytest.mark.parametrize("change", [{}, {"max_speed_mps": 1.0}, {"detection_radius_m": 21.0}])
def test_initial_circle_meets_speed_and_omega(small_scenario_dict, change):
    """Centred at Omega's Chebyshev centre, within both the speed limit and Omega (a slow UAV, a tiny Omega)."""
    small_scenario_dict.update(change)
    ctx = PlanContext(Scenario.from_dict(small_scenario_dict))
    xy = initial_circle(ctx)
    assert xy.shape == (ctx.model.num_slots, 2)
    assert ctx.model.step_lengths_m(xy).max() <= ctx.model.max_step_m
    assert np.all(ctx.omega.contains(xy))
    c0, _ = ctx.omega.chebyshev()
    assert xy.mean(0) == pytest.approx(c0, abs=1e-6)
