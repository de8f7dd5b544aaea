"""The planner's inputs (``operations.plan_inputs``): replaced, removed, and a change said only when there is one."""
from __future__ import annotations

import numpy as np

from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.operations.plan_inputs import PlanInputs

SQUARE = Polygon(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]))


def test_users_replace_the_set_and_say_whether_they_changed():
    inputs = PlanInputs()
    assert inputs.snapshot() == (None, {})
    assert inputs.set_users(np.array([[1.0, 2.0]])) is True
    assert inputs.set_users(np.array([[1.0, 2.0]])) is False
    assert inputs.set_users(np.empty((0, 2))) is True and inputs.snapshot()[0].shape == (0, 2)


def test_a_region_is_replaced_by_id_removed_by_none_and_a_snapshot_is_a_copy():
    inputs = PlanInputs()
    assert inputs.set_region(3, SQUARE) == (True, 1)
    assert inputs.set_region(3, SQUARE) == (False, 1)
    users, regions = inputs.snapshot()
    regions.clear()
    assert inputs.set_region(4, SQUARE) == (True, 2)
    assert inputs.set_region(3, None) == (True, 1) and inputs.set_region(3, None) == (False, 1)
    assert list(inputs.snapshot()[1]) == [4]
