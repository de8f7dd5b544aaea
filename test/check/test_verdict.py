"""The typed verdicts of the exact check (``CheckReport.verdicts``, ``check.verdict``): one per constraint and slot,
each against an independent computation of its value (steps, the farthest point of D, the certificate)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import exact_check
from uav_isac_ros.check.verdict import ConstraintKind, SlotVerdict, VerdictState, overall_state
from uav_isac_ros.methods.scp.initialization import circle
from uav_isac_ros.scenario import model_of


@pytest.fixture(scope="module")
def setup(small_scenario):
    return model_of(small_scenario), RegionAudit(small_scenario.region), small_scenario.region


def _of(chk, kind):
    return [v for v in chk.verdicts if v.kind is kind]


def test_a_feasible_circle_has_one_proven_verdict_per_constraint_and_slot(setup):
    model, audit, _ = setup
    n = model.num_slots
    xy = circle(np.zeros(2), 30.0, n)
    chk = exact_check(model, audit, xy)
    assert [v.kind for v in chk.verdicts] == [ConstraintKind.SPEED] * n + [ConstraintKind.DETECTION] * n + [
        ConstraintKind.CRB] * n
    for kind in (ConstraintKind.SPEED, ConstraintKind.DETECTION, ConstraintKind.CRB):
        assert [v.slot for v in _of(chk, kind)] == list(range(n))
    assert all(v.state is VerdictState.PROVEN for v in chk.verdicts) and chk.state is VerdictState.PROVEN and chk.ok
    # speed: the step from pose n to pose n+1 (cyclic) against delta V, with both poses
    for v in _of(chk, ConstraintKind.SPEED):
        k = v.slot
        np.testing.assert_array_equal(v.positions_m, [xy[k], xy[(k + 1) % n]])
        assert v.value == pytest.approx(float(np.hypot(*(xy[(k + 1) % n] - xy[k])))) and v.limit == model.max_step_m
        assert v.value <= v.limit and v.witness_m is None
    # CRB: the certificate's lower bound at its witness, the proven upper bound, the window's poses
    cert = chk.certificate
    for v in _of(chk, ConstraintKind.CRB):
        m = v.slot
        assert v.value == cert.per_slot_lower_bound_m2[m] and v.upper_bound == cert.per_slot_upper_bound_m2[m]
        assert v.value <= v.upper_bound <= v.limit == model.crb_max_m2 and v.displaced_m is None
        np.testing.assert_array_equal(v.witness_m, cert.per_slot_witness_m[m])
        np.testing.assert_array_equal(v.positions_m, xy[[(m + i) % n for i in range(model.localization_slots)]])


def test_the_detection_witness_is_the_farthest_point_of_the_region(setup):
    model, audit, region = setup
    xy = circle(np.array([95.0, 0.0]), 10.0, model.num_slots)  # beyond the detection radius from the disc's far side
    chk = exact_check(model, audit, xy)
    det = _of(chk, ConstraintKind.DETECTION)
    assert any(v.state is VerdictState.VIOLATED for v in det) and chk.state is VerdictState.VIOLATED
    (c,) = region.circles
    for v in det:
        q = xy[v.slot]
        far = np.asarray(c.center_m) - c.radius_m * (q - np.asarray(c.center_m)) / np.linalg.norm(q - np.asarray(c.center_m))
        np.testing.assert_allclose(v.witness_m, far, atol=1e-9)
        d2 = float(np.sum((q - far) ** 2)) + model.altitude_m**2
        assert v.value == pytest.approx(model.radar_m4 / d2**2, rel=1e-12)
        assert (v.state is VerdictState.VIOLATED) == (v.value < v.limit) and v.limit == model.detection_snr_threshold
        assert "dB at (" in v.line(model.num_slots)


def test_a_long_step_is_the_one_violated_speed_verdict(setup):
    model, audit, _ = setup
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    xy[3] += [35.0, 0.0]
    chk = exact_check(model, audit, xy)
    bad = [v for v in _of(chk, ConstraintKind.SPEED) if v.state is VerdictState.VIOLATED]
    assert [v.slot for v in bad] == [3] and bad[0].value > bad[0].limit
    assert chk.state is VerdictState.VIOLATED and not chk.ok


def test_crb_verdicts_follow_the_certificate_violated_and_undecided(setup):
    model, audit, _ = setup
    chk = exact_check(model, audit, circle(np.zeros(2), 1.0, model.num_slots))  # a tiny loop: every window fails
    crb = _of(chk, ConstraintKind.CRB)
    assert all(v.state is VerdictState.VIOLATED and v.value > v.limit for v in crb)
    undecided = exact_check(model, audit, circle(np.zeros(2), 30.0, model.num_slots), cell_budget=170)
    states = {v.state for v in _of(undecided, ConstraintKind.CRB)}
    assert VerdictState.UNDECIDED in states and undecided.state is VerdictState.UNDECIDED and not undecided.ok
    for v in _of(undecided, ConstraintKind.CRB):
        assert str(undecided.certificate.per_slot_status[v.slot]) == v.state.value


def test_with_a_tracking_tolerance_a_crb_verdict_carries_the_displaced_positions(small_scenario):
    sc = small_scenario.with_updates(tracking_tolerance_m=6.0)
    model = model_of(sc)
    xy = circle(np.zeros(2), 8.0, model.num_slots)
    chk = exact_check(model, RegionAudit(sc.region), xy)
    bad = [v for v in _of(chk, ConstraintKind.CRB) if v.state is VerdictState.VIOLATED]
    assert bad
    for v in bad:
        assert v.displaced_m.shape == (model.localization_slots, 2) and v.tracking_tolerance_m == 6.0
        moved = np.linalg.norm(v.displaced_m - v.positions_m, axis=1)
        assert np.all(moved <= 6.0)  # each echo position within eps of its pose
        assert "displaced within 6 m" in v.line(model.num_slots)


def test_the_overall_state_lets_a_violation_win_over_undecided():
    def verdict(state):
        return SlotVerdict(ConstraintKind.CRB, 0, state, 1.0, 1.0, np.zeros(2), np.zeros((1, 2)))

    p, v, u = (verdict(s) for s in (VerdictState.PROVEN, VerdictState.VIOLATED, VerdictState.UNDECIDED))
    assert overall_state((p, p)) is VerdictState.PROVEN
    assert overall_state((p, u)) is VerdictState.UNDECIDED
    assert overall_state((u, v, p)) is VerdictState.VIOLATED


def test_a_missed_fixed_start_makes_the_check_violated(setup):
    model, audit, _ = setup
    xy = circle(np.zeros(2), 30.0, model.num_slots)
    chk = exact_check(model, audit, xy, fixed_start_m=xy[0] + [1.0, 0.0])
    assert all(v.state is VerdictState.PROVEN for v in chk.verdicts) and chk.state is VerdictState.VIOLATED


def test_refining_nothing_reports_the_certificate_as_it_is(setup):
    """``refine_above_m2=inf`` (what uav-isac-verify asks): the witnesses are the certificate's own."""
    model, audit, region = setup
    from uav_isac_ros.certificate import certify

    xy = circle(np.zeros(2), 30.0, model.num_slots)
    chk = exact_check(model, audit, xy, refine_above_m2=math.inf, tolerance=1e-3)
    cert = certify(model, region, xy, limit_m2=model.crb_max_m2, tolerance=1e-3)
    np.testing.assert_array_equal(chk.certificate.per_slot_lower_bound_m2, cert.per_slot_lower_bound_m2)
    np.testing.assert_array_equal(chk.certificate.per_slot_witness_m, cert.per_slot_witness_m)


def test_the_commanded_spline_has_a_speed_and_an_acceleration_verdict_per_segment(setup):
    """With ``max_acceleration_mps2`` every segment's proven bounds are verdicts too (CONTRACT section 6); a limit
    below a segment's bound violates exactly the segments over it, and their line names the segment."""
    from dataclasses import replace

    from uav_isac_ros.model.commanded import CommandedTrajectory

    model, audit, _ = setup
    n = model.num_slots
    xy = circle(np.zeros(2), 30.0, n) * np.array([1.0, 0.6])  # an ellipse: the segments' bounds differ
    traj = CommandedTrajectory.spline(xy, model.slot_s)
    limit = float(np.median(traj.acceleration_bound_mps2))
    assert traj.acceleration_bound_mps2.max() > limit
    chk = exact_check(replace(model, max_acceleration_mps2=limit), audit, xy)
    speed, accel = _of(chk, ConstraintKind.COMMANDED_SPEED), _of(chk, ConstraintKind.ACCELERATION)
    assert [v.slot for v in speed] == [v.slot for v in accel] == list(range(n))
    np.testing.assert_array_equal([v.value for v in accel], traj.acceleration_bound_mps2)
    over = [v.slot for v in accel if v.state is VerdictState.VIOLATED]
    assert over == np.flatnonzero(traj.acceleration_bound_mps2 > limit).tolist()
    assert over and chk.state is VerdictState.VIOLATED and not chk.ok and not chk.motion_ok
    line = next(v for v in accel if v.slot == over[0]).line(n)
    assert line.startswith("acceleration:") and f"segment {over[0]}" in line
    assert all(v.state is VerdictState.PROVEN for v in speed) == bool(np.all(traj.speed_bound_mps <= model.max_speed_mps))
