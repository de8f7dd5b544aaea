"""The certificate (``certificate.certify``): proven whole-region bounds, witnesses, modes, budget.

Every bound is compared with an independent dense grid (conftest ``physics``: explicit 2 x 2 FIM
inverses on a grid of D plus its boundary and vertices, sampled without ``Region.dense_samples``).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_isac_ros.certificate import PROVEN, UNCHECKED, UNDECIDED, VIOLATED, RegionCells, certify
from uav_isac_ros.model.crb import crb_for_windows
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.methods.scp.initialization import circle
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.methods.scp.reference_targets import random_trajectories
from uav_isac_ros.scenario import Scenario, model_of
from uav_isac_ros.check.exact import exact_check

REGIONS = {
    "disc": [{"circle": {"center": [0.0, 0.0], "radius": 20.0}}],
    "triangle": [{"polygon": [[-20.0, -10.0], [25.0, -5.0], [0.0, 22.0]]}],
    "l_shape": [{"polygon": [[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [10.0, 10.0], [10.0, 30.0], [0.0, 30.0]]}],
    "two_discs": [{"circle": {"center": [-25.0, 0.0], "radius": 8.0}}, {"circle": {"center": [25.0, 10.0], "radius": 6.0}}],
    "mixed": [{"circle": {"center": [-15.0, 0.0], "radius": 8.0}},
              {"polygon": [[0.0, -10.0], [20.0, -10.0], [20.0, -2.0], [8.0, -2.0], [8.0, 12.0], [0.0, 12.0]]}],
}
GRID_M = 0.25
TOL = 1e-3


def _scenario(base: dict, region: str, **changes) -> Scenario:
    d = dict(base, sensing_regions=REGIONS[region], **changes)
    return Scenario.from_dict(d)


def _grid_max(sc, model, xy, physics):
    pts = physics.region_points(sc.to_dict()["sensing_regions"], GRID_M)
    return physics.exact_crb_grid(xy, pts, model.altitude_m, model.eta_m2, model.localization_slots).max(axis=1)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(region=st.sampled_from(sorted(REGIONS)), seed=st.integers(0, 2**31 - 1), window=st.integers(3, 5),
       altitude=st.floats(10.0, 60.0))
def test_upper_bound_is_at_least_a_dense_grid_maximum_on_random_trajectories(scenario_dict_factory, physics, region, seed,
                                                                              window, altitude):
    sc = _scenario(scenario_dict_factory(), region, localization_slots=window, altitude_m=altitude)
    model = model_of(sc)
    rng = np.random.default_rng(seed)
    xy = random_trajectories(model, Omega.of(sc.region, model.detection_radius_m), rng, 1)[0]
    cert = certify(model, sc.region, xy, tolerance=TOL)
    grid = _grid_max(sc, model, xy, physics)
    assert np.all(cert.per_slot_upper_bound_m2 >= grid)
    # gap mode: every slot closed within the tolerance, so the lower bound is near the grid maximum too
    assert np.all(cert.per_slot_status == PROVEN)
    assert np.all(cert.per_slot_upper_bound_m2 <= cert.per_slot_lower_bound_m2 * (1 + TOL))
    assert np.all(cert.per_slot_lower_bound_m2 >= grid / (1 + TOL))
    # the lower bound is Phi at the witness, a point of D
    assert np.all(sc.region.contains(cert.per_slot_witness_m))
    at = crb_for_windows(model, xy, np.arange(model.num_slots), cert.per_slot_witness_m)
    assert cert.per_slot_lower_bound_m2 == pytest.approx(at, rel=1e-12)
    # decide mode agrees with the gap: proven below the limit, violated above it
    dec = certify(model, RegionCells(sc.region), xy, limit_m2=model.crb_max_m2)
    assert np.all(dec.per_slot_status[grid > model.crb_max_m2] == VIOLATED)
    assert np.all(dec.per_slot_status[cert.per_slot_upper_bound_m2 < model.crb_max_m2] == PROVEN)
    assert np.all(dec.per_slot_upper_bound_m2[dec.per_slot_status == PROVEN] <= model.crb_max_m2)


@pytest.fixture(scope="module")
def small(small_scenario):
    return small_scenario, model_of(small_scenario)


def test_a_known_violating_trajectory_gets_witnesses_inside_d_above_the_limit(small, physics):
    sc, model = small
    xy = circle(np.zeros(2), 1.0, model.num_slots)  # a tiny loop over the disc: large CRB everywhere near its rim
    cert = certify(model, sc.region, xy, limit_m2=model.crb_max_m2)
    assert not cert.proven
    assert cert.violated_slots.tolist() == list(range(model.num_slots))
    for m in cert.violated_slots:
        w = cert.per_slot_witness_m[m]
        assert sc.region.contains(w)
        # independent physics at the witness: the window's FIM from the measurement model, inverted
        idx = (m + np.arange(model.localization_slots)) % model.num_slots
        fim = physics.exact_fim(xy[idx], w, model.altitude_m, model.eta_m2)
        assert np.trace(np.linalg.inv(fim)) > model.crb_max_m2
        assert cert.per_slot_lower_bound_m2[m] > model.crb_max_m2
    # far from feasible: every slot stops at its first witness, on the first level (16 cells per slot)
    assert cert.cells <= 16 * model.num_slots
    assert "start slot 0" in cert.failures()[0] and "> limit" in cert.failures()[0]


def test_slots_with_and_without_a_violation_in_one_trajectory(small, physics):
    sc, model = small
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    xy[3:5] = [[5.0, 0.5], [5.2, 0.6]]  # two slots hover near the centre: the windows using them degrade
    cert = certify(model, sc.region, xy, limit_m2=model.crb_max_m2, tolerance=TOL)
    grid = _grid_max(sc, model, xy, physics)
    assert np.all(cert.per_slot_upper_bound_m2 >= grid)
    assert np.all(cert.per_slot_status[grid > model.crb_max_m2] == VIOLATED)
    ok = cert.per_slot_status == PROVEN
    assert 0 < ok.sum() < model.num_slots
    assert np.all(cert.per_slot_upper_bound_m2[ok] <= model.crb_max_m2)


def test_a_limit_a_hair_above_the_maximum_is_proven_and_a_hair_below_violated(small):
    sc, model = small
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    top = certify(model, sc.region, xy, tolerance=1e-8)  # the maximum to 1e-8
    mx = top.max_lower_bound_m2
    assert top.max_upper_bound_m2 <= mx * (1 + 1e-8)
    assert certify(model, sc.region, xy, limit_m2=mx * (1 + 1e-7)).proven
    below = certify(model, sc.region, xy, limit_m2=mx * (1 - 1e-7))
    assert below.violated_slots.size and not below.proven
    # within the safety factor (1e-9) above a value Phi attains, a slot is never proven
    m = int(np.argmax(top.per_slot_lower_bound_m2))
    at = certify(model, sc.region, xy, limit_m2=mx * (1 + 1e-12))
    assert not at.proven and at.per_slot_status[m] in (UNDECIDED, VIOLATED)


def test_a_trajectory_that_cannot_be_decided_within_the_budget_is_undecided_and_refused(small):
    sc, model = small
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    first = certify(model, sc.region, xy, limit_m2=model.crb_max_m2, cell_budget=1)  # the first level always runs
    assert not first.proven and first.undecided_slots.size == model.num_slots
    budget = first.cells + 10  # room for the first level, not for the second
    cert = certify(model, sc.region, xy, limit_m2=model.crb_max_m2, cell_budget=budget)
    assert not cert.proven and cert.undecided_slots.size and not cert.violated_slots.size
    assert np.all(cert.per_slot_status[cert.undecided_slots] == UNDECIDED)
    assert cert.cells <= budget
    assert any("undecided within the cell budget" in f for f in cert.failures())
    # the exact check refuses it and says why
    chk = exact_check(model, RegionAudit(sc.region), xy, cell_budget=budget)
    assert not chk.ok and not chk.crb_ok and chk.crb_undecided
    assert any(f.startswith("CRB: undecided") for f in chk.failures())
    assert exact_check(model, RegionAudit(sc.region), xy).ok  # with the default budget it is proven


def test_slots_restricts_the_work_and_the_rest_is_unchecked(small):
    sc, model = small
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    full = certify(model, sc.region, xy, tolerance=TOL)
    part = certify(model, sc.region, xy, tolerance=TOL, slots=[7, 2])
    assert part.checked_slots.tolist() == [2, 7]
    assert part.proven and part.cells < full.cells
    assert np.all(part.per_slot_status[[0, 1, 3, 4, 5, 6, 8, 9]] == UNCHECKED)
    assert np.all(np.isinf(part.per_slot_upper_bound_m2[[0, 1, 3]]))
    assert part.per_slot_upper_bound_m2[[2, 7]] == pytest.approx(full.per_slot_upper_bound_m2[[2, 7]], rel=TOL)
    with pytest.raises(ValueError, match="some start slots"):
        part.to_json_dict()


def test_plan_json_form_is_strict_json_with_the_contract_keys(small):
    sc, model = small
    good = certify(model, sc.region, circle(np.zeros(2), 30.0, model.num_slots), limit_m2=model.crb_max_m2, tolerance=TOL)
    d = good.to_json_dict()
    assert {"proven", "per_slot_upper_bound_m2", "per_slot_lower_bound_m2", "per_slot_witness_m", "tolerance", "cells",
            "elapsed_s"} <= set(d)
    assert d["proven"] is True and d["tolerance"] == TOL and d["cells"] == good.cells
    assert len(d["per_slot_upper_bound_m2"]) == len(d["per_slot_witness_m"]) == model.num_slots
    json.dumps(d, allow_nan=False)
    hover = certify(model, sc.region, np.zeros((model.num_slots, 2)), limit_m2=model.crb_max_m2)  # singular FIM
    dh = hover.to_json_dict()
    assert dh["proven"] is False and all(s == VIOLATED for s in dh["per_slot_status"])
    json.dumps(dh, allow_nan=False)  # infinite values become null


@pytest.mark.parametrize("kwargs, words", [
    ({}, "limit_m2"),
    ({"limit_m2": -1.0}, "limit_m2"),
    ({"limit_m2": np.inf}, "limit_m2"),
    ({"tolerance": 0.0}, "tolerance"),
    ({"tolerance": 1e-12}, "safety factor"),
    ({"limit_m2": 1.0, "cell_budget": 0}, "cell_budget"),
    ({"limit_m2": 1.0, "cell_budget": 2.5}, "cell_budget"),
    ({"limit_m2": 1.0, "slots": [10]}, "slots"),
    ({"limit_m2": 1.0, "slots": []}, "slots"),
])
def test_bad_arguments_raise_value_error_naming_them(small, kwargs, words):
    sc, model = small
    with pytest.raises(ValueError, match=words):
        certify(model, sc.region, circle(np.zeros(2), 30.0, model.num_slots), **kwargs)


@pytest.mark.parametrize("xy", [np.zeros((3, 2)), np.full((10, 2), np.nan), np.zeros((10, 3))])
def test_a_trajectory_of_the_wrong_shape_or_not_finite_raises(small, xy):
    sc, model = small
    with pytest.raises(ValueError, match="trajectory"):
        certify(model, sc.region, xy, limit_m2=1.0)


def test_with_points_raises_lower_bounds_only_and_keeps_the_proof(small):
    sc, model = small
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    cert = certify(model, sc.region, xy, limit_m2=model.crb_max_m2)
    audit = RegionAudit(sc.region)
    chk = exact_check(model, audit, xy)
    assert np.all(chk.certificate.per_slot_lower_bound_m2 >= cert.per_slot_lower_bound_m2)
    assert np.all(chk.certificate.per_slot_lower_bound_m2 == chk.worst.per_slot_crb_m2)
    assert np.all(chk.worst.per_slot_crb_m2 <= chk.certificate.per_slot_upper_bound_m2)
    assert chk.certificate.proven and np.all(chk.certificate.per_slot_status == cert.per_slot_status)


def test_far_from_the_origin_the_certificate_is_the_same(small_scenario_dict):
    """UTM-like coordinates (5e5 m, 4e6 m): same bounds as at the origin (cell sizes follow the region, not
    the coordinates), up to the rounding of the larger numbers."""
    off = np.array([5.0e5, 4.0e6])
    near = Scenario.from_dict(small_scenario_dict)
    d = dict(small_scenario_dict, sensing_regions=[{"circle": {"center": off.tolist(), "radius": 20.0}}],
             users=(np.asarray(small_scenario_dict["users"]) + off).tolist())
    far = Scenario.from_dict(d)
    model = model_of(near)
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    a = certify(model, near.region, xy, limit_m2=model.crb_max_m2, tolerance=TOL)
    b = certify(model, far.region, xy + off, limit_m2=model.crb_max_m2, tolerance=TOL)
    assert a.proven and b.proven
    assert b.per_slot_lower_bound_m2 == pytest.approx(a.per_slot_lower_bound_m2, rel=2 * TOL)
    assert b.per_slot_upper_bound_m2 == pytest.approx(a.per_slot_upper_bound_m2, rel=2 * TOL)
    assert b.cells <= 2 * a.cells
