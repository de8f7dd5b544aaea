"""The whole-region worst-case search and the paper's reference targets (Section III-B)."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model.crb import crb_for_windows, crb_m2
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.methods.scp.reference_targets import paper_reference_targets, random_trajectories
from uav_isac_ros.scenario import Scenario, model_of

REGIONS = {
    "disc": [{"circle": {"center": [0.0, 0.0], "radius": 20.0}}],
    "l_shape": [{"polygon": [[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [10.0, 10.0], [10.0, 30.0], [0.0, 30.0]]}],
    "two_discs": [{"circle": {"center": [-25.0, 0.0], "radius": 8.0}}, {"circle": {"center": [25.0, 10.0], "radius": 6.0}}],
    # small discs far apart: the audit's spacing (from the bounding box) is larger than either disc
    "far_small_discs": [{"circle": {"center": [-60.0, -60.0], "radius": 1.0}}, {"circle": {"center": [60.0, 60.0], "radius": 1.5}}],
}


def _trajectories(center, n, rng):
    ang = 2 * np.pi * np.arange(n) / n
    out = [center + np.column_stack((35 * np.cos(ang), 35 * np.sin(ang)))]  # a circle around D
    out.append(center + np.column_stack((60 * np.cos(ang + 0.4), 15 * np.sin(ang + 0.4))) + rng.normal(0, 3, (n, 2)))
    out.append(center + np.array([40.0, -30.0]) + np.column_stack((12 * np.cos(ang), 9 * np.sin(2 * ang))))  # off to one side
    return out


@pytest.mark.parametrize("name", sorted(REGIONS))
def test_region_audit_worst_is_at_least_the_dense_grid_maximum(name, small_scenario_dict, physics):
    small_scenario_dict["sensing_regions"] = REGIONS[name]
    sc = Scenario.from_dict(small_scenario_dict)
    model = model_of(sc)
    audit = RegionAudit(sc.region)
    # an independent grid 4x denser than the audit's, with every vertex and the boundary
    dense = physics.region_points(REGIONS[name], audit.spacing_m / 4)
    assert dense.shape[0] > 4 * audit.samples_m.shape[0]
    rng = np.random.default_rng(11)
    center = dense.mean(0)
    for xy in _trajectories(center, model.num_slots, rng):
        worst = audit.worst(model, xy, refine_above_m2=0.0)
        ref = physics.exact_crb_grid(xy, dense, model.altitude_m, model.eta_m2, model.localization_slots).max(axis=1)
        # per start slot: the refined maximum is never below a much denser grid's maximum
        # (1e-6 relative: the pattern search stops at steps of 1e-4 grid spacings)
        assert np.all(worst.per_slot_crb_m2 >= ref * (1 - 1e-6)), (worst.per_slot_crb_m2 / ref).min()
        # ...and it is a value the CRB takes at a point of D
        assert np.all(sc.region.contains(worst.per_slot_point_m))
        at = crb_for_windows(model, xy, np.arange(model.num_slots), worst.per_slot_point_m)
        assert at == pytest.approx(worst.per_slot_crb_m2, rel=1e-12)
        assert worst.max_crb_m2 == pytest.approx(worst.per_slot_crb_m2.max())


def test_region_audit_without_refinement_is_the_grid_maximum(small_scenario, physics):
    model = model_of(small_scenario)
    audit = RegionAudit(small_scenario.region)
    ang = 2 * np.pi * np.arange(model.num_slots) / model.num_slots
    xy = np.column_stack((30 * np.cos(ang), 30 * np.sin(ang)))
    w = audit.worst(model, xy, refine_above_m2=np.inf)
    grid = crb_m2(model, xy, audit.samples_m).max(axis=1)
    # a circle around D has no near-collinear window, so the ridge candidates add nothing here
    assert w.per_slot_crb_m2 == pytest.approx(grid, rel=1e-12)


def test_worst_case_violations_lists_the_slots_above_the_limit():
    from uav_isac_ros.check.audit import WorstCase

    w = WorstCase(np.array([1.0, 5.0, 3.0, 5.0001]), np.zeros((4, 2)))
    assert w.violations(5.0).tolist() == [3]
    assert w.max_crb_m2 == 5.0001


def _paper_setup(small_scenario):
    model = model_of(small_scenario)
    omega = Omega.of(small_scenario.region, model.detection_radius_m)
    return model, omega


def test_paper_reference_targets_are_reproducible_and_inside_the_region(small_scenario):
    model, omega = _paper_setup(small_scenario)
    kw = dict(num_points=60, num_trajectories=25, patience=2, max_rounds=6)
    f1 = paper_reference_targets(model, small_scenario.region, omega, np.random.default_rng(3), **kw)
    f2 = paper_reference_targets(model, small_scenario.region, omega, np.random.default_rng(3), **kw)
    f3 = paper_reference_targets(model, small_scenario.region, omega, np.random.default_rng(4), **kw)
    assert f1.shape[1] == 2 and f1.shape[0] >= 1
    assert np.array_equal(f1, f2)
    assert not (f1.shape == f3.shape and np.array_equal(f1, f3))
    assert np.all(small_scenario.region.contains(f1))


def test_random_trajectories_meet_speed_and_omega(small_scenario):
    model, omega = _paper_setup(small_scenario)
    trajs = random_trajectories(model, omega, np.random.default_rng(9), 40)
    assert trajs.shape == (40, model.num_slots, 2)
    for q in trajs:
        assert model.step_lengths_m(q).max() <= model.max_step_m * (1 + 1e-12)
        assert np.all(omega.contains(q))
    spread = np.array([np.ptp(q, axis=0).max() for q in trajs])
    assert spread.max() > 2 * spread.min()  # varied sizes, not one trajectory repeated


def test_paper_reference_targets_point_where_a_remaining_trajectory_fails(small_scenario):
    """Section III-B: the first point of F is one where some random trajectory violates the CRB."""
    model, omega = _paper_setup(small_scenario)
    rng = np.random.default_rng(21)
    f = paper_reference_targets(model, small_scenario.region, omega, rng, num_points=40, num_trajectories=20, patience=1,
                                max_rounds=1)
    rng = np.random.default_rng(21)
    pts = small_scenario.region.sample_uniform(40, rng)
    trajs = random_trajectories(model, omega, rng, 20)
    fails = np.stack([np.any(crb_m2(model, q, pts) > model.crb_max_m2, axis=0) for q in trajs])
    first = np.flatnonzero(fails.any(axis=0))
    assert f.shape[0] >= 1 and first.size >= 1
    assert f[0] == pytest.approx(pts[first[0]])


def test_paper_reference_targets_stop_when_asked(small_scenario, physics):
    """The randomized procedure honours ``should_stop`` (the plan's time limit) before each round."""
    model = model_of(small_scenario)
    omega = Omega.of(small_scenario.region, model.detection_radius_m)
    f = paper_reference_targets(model, small_scenario.region, omega, np.random.default_rng(0), should_stop=lambda: True)
    assert f.shape == (0, 2)
    rounds = []
    f1 = paper_reference_targets(model, small_scenario.region, omega, np.random.default_rng(0),
                                 should_stop=lambda: rounds.append(1) or len(rounds) > 1)
    assert len(rounds) == 2  # one round ran, the second was stopped
    assert f1.shape[1] == 2
