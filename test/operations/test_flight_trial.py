"""``operations/flight_trial.flown_crb``: the flown CRB of the done-when plan (bench/flight_plan_paper_A3_tol1.5.json)
flown exactly at its poses is proven within xi_l in every window, and displaced positions raise it."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from uav_isac_ros.operations.flight_trial import flown_crb  # noqa: E402
from uav_isac_ros.planner.restore import result_from_plan_json  # noqa: E402

PLAN = Path(__file__).resolve().parents[2] / "bench" / "flight_plan_paper_A3_tol1.5.json"


def test_the_plans_own_poses_are_proven_within_the_limit_and_a_displacement_is_seen():
    res = result_from_plan_json(json.loads(PLAN.read_text()))
    n, window = res.xy_m.shape[0], res.scenario.localization_slots
    flown = np.vstack([res.xy_m, res.xy_m])  # two periods flown exactly at the poses
    crb = flown_crb(res.scenario, flown, n, 2 * n - window)
    assert crb.windows_not_proven == 0 and crb.windows_over == 0
    assert np.all(crb.upper_bound_m2 <= res.scenario.crb_max_m2) and np.all(crb.lower_bound_m2 <= crb.upper_bound_m2)
    displaced = flown + np.array([30.0, 0.0])  # far beyond the plan's 1.5 m tolerance
    worse = flown_crb(res.scenario, displaced, n, 2 * n - window)
    assert worse.upper_bound_m2.max() > crb.upper_bound_m2.max()
