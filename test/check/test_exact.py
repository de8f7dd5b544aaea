"""The exact check (``verify.exact_check``): each constraint of (OP) is checked and reported."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model.crb import crb_m2
from uav_isac_ros.methods.scp.initialization import circle
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import exact_check
from uav_isac_ros.scenario import model_of


@pytest.fixture(scope="module")
def setup(small_scenario):
    model = model_of(small_scenario)
    return model, RegionAudit(small_scenario.region)


def test_feasible_circle_passes(setup):
    model, audit = setup
    xy = circle(np.zeros(2), 30.0, model.num_slots)  # steps 18.5 m < 40 m, inside Omega (100 m)
    chk = exact_check(model, audit, xy, refine_above_m2=0.0)
    assert chk.speed_ok and chk.detection_ok and chk.crb_ok and chk.ok and not chk.failures()
    assert chk.max_step_m == pytest.approx(2 * 30.0 * np.sin(np.pi / model.num_slots))
    grid = crb_m2(model, xy, audit.samples_m).max(axis=1)
    # the proven bound is above every sampled value; the worst point found is a local maximum
    # (pattern search from the certificate's best point), so at least the grid's to rounding
    assert np.all(chk.certificate.per_slot_upper_bound_m2 >= grid)
    assert np.all(chk.worst.per_slot_crb_m2 >= grid * (1 - 1e-12))


def test_speed_violation_is_reported(setup):
    model, audit = setup
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    xy[3] += [35.0, 0.0]  # one long step (the closing step n = N -> 1 counts too)
    chk = exact_check(model, audit, xy)
    assert not chk.speed_ok and not chk.ok
    assert any(f.startswith("speed") for f in chk.failures())
    # a straight pass with 5 m steps: every step is fine except the closing one q_N -> q_1 (45 m > 40 m)
    xy2 = np.column_stack((5.0 * np.arange(model.num_slots) - 22.5, np.full(model.num_slots, 30.0)))
    chk2 = exact_check(model, audit, xy2)
    assert not chk2.speed_ok and chk2.max_step_m == pytest.approx(45.0)


def test_detection_violation_is_reported(setup):
    model, audit = setup
    xy = circle(np.array([95.0, 0.0]), 10.0, model.num_slots)  # partly outside Omega (radius 100 m)
    chk = exact_check(model, audit, xy)
    assert not chk.detection_ok and not chk.ok
    assert any(f.startswith("detection") for f in chk.failures())


def test_crb_violation_is_reported(setup):
    model, audit = setup
    xy = circle(np.zeros(2), 1.0, model.num_slots)  # a tiny loop: poor geometry, large CRB
    chk = exact_check(model, audit, xy)
    assert chk.worst.max_crb_m2 > model.crb_max_m2
    assert not chk.crb_ok and not chk.ok
    assert any(f.startswith("CRB") for f in chk.failures())
