"""The robust certificate in fixed slot groups on threads (``certificate/slot_groups.py``): the same certificate
for any number of threads, the groups' own certificates merged, and one call below the displacement split."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.certificate import certify
from uav_isac_ros.certificate.branch_and_bound import DISC_SPLIT_MIN_EPS_M
from uav_isac_ros.certificate.geometry import RegionCells
from uav_isac_ros.certificate.result import UNCHECKED
from uav_isac_ros.certificate.slot_groups import SLOT_GROUPS, certify_in_groups
from uav_isac_ros.planner import plan
from uav_isac_ros.planner.problem import PlanProblem

FIELDS = ("per_slot_upper_bound_m2", "per_slot_lower_bound_m2", "per_slot_witness_m", "per_slot_status",
          "per_slot_witness_half_m", "per_slot_witness_positions_m")


@pytest.fixture(scope="module")
def case(small_scenario):
    """The small scenario's eps-0 plan, judged at eps 3 m (some slots proven, some violated)."""
    xy = plan(small_scenario).xy_m
    problem = PlanProblem.from_scenario(small_scenario.with_updates(tracking_tolerance_m=3.0))
    return problem, xy


def _same(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def test_the_certificate_is_the_same_for_one_and_for_two_threads(case):
    problem, xy = case
    one = certify_in_groups(problem.model, problem.region, xy, workers=1, limit_m2=problem.model.crb_max_m2)
    two = certify_in_groups(problem.model, problem.region, xy, workers=2, limit_m2=problem.model.crb_max_m2)
    _same(one, two)
    assert one.cells == two.cells and set(one.per_slot_status) - {UNCHECKED}


def test_the_groups_certificates_are_merged_slot_by_slot(case):
    problem, xy = case
    n = problem.model.num_slots
    merged = certify_in_groups(problem.model, problem.region, xy, workers=2, limit_m2=problem.model.crb_max_m2)
    geo = RegionCells(problem.region)
    cells = 0
    for k in range(SLOT_GROUPS):
        group = np.arange(k, n, SLOT_GROUPS)
        own = certify(problem.model, geo, xy, limit_m2=problem.model.crb_max_m2, slots=group)
        cells += own.cells
        for name in FIELDS:
            x, y = getattr(own, name), getattr(merged, name)
            assert np.array_equal(x[group], y[group], equal_nan=x.dtype.kind == "f"), name
    assert merged.cells == cells


def test_below_the_displacement_split_it_is_one_certify_call(case):
    problem, xy = case
    eps = 0.5 * DISC_SPLIT_MIN_EPS_M
    grouped = certify_in_groups(problem.model, problem.region, xy, workers=2, limit_m2=problem.model.crb_max_m2,
                                tracking_tolerance_m=eps)
    single = certify(problem.model, problem.region, xy, limit_m2=problem.model.crb_max_m2, tracking_tolerance_m=eps)
    _same(grouped, single)
    assert grouped.cells == single.cells


def test_stop_at_violation_ends_at_the_first_level_that_shows_one(case):
    """The slots still open when a violation is seen stop undecided; what was decided before stays."""
    problem, xy = case
    full = certify(problem.model, problem.region, xy, limit_m2=problem.model.crb_max_m2)
    fast = certify(problem.model, problem.region, xy, limit_m2=problem.model.crb_max_m2, stop_at_violation=True)
    assert full.violated_slots.size and fast.violated_slots.size  # the eps-0 plan is refused at 3 m either way
    assert set(fast.violated_slots) <= set(full.violated_slots)
    assert fast.cells < full.cells
    proven = fast.per_slot_status == "proven"
    assert np.all(full.per_slot_status[proven] == "proven")
    assert not fast.proven
