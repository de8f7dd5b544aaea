"""The flown positions (``operations.flown``, CONTRACT section 5), without ROS: the global slots of a request's
window, the per-slot record of the nearest pose (bounded to one period), and what the detection and
localization verdicts gain from the positions flown (flown state, tolerance, flown SNR and CRB)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_isac_ros.model import crb
from uav_isac_ros.model.loop import NS_PER_S
from uav_isac_ros.operations import flown as fl
from uav_isac_ros.operations import sensing as ops

START_NS = 1_715_000_000_123_456_789
SLOT_S = 4.0  # the paper's: 100 s over 25 slots
SLOT_NS = int(SLOT_S * NS_PER_S)
N, L = 25, 5
PERIOD_NS = N * SLOT_NS


def _circle(radius_m: float, n: int) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return radius_m * np.column_stack((np.cos(ang), np.sin(ang)))


def _slot_time(k: int) -> int:
    return START_NS + k * SLOT_NS


@pytest.fixture
def xy(paper_model):
    return _circle(60.0, paper_model.num_slots)


@pytest.fixture
def tol_model(paper_model):
    return dataclasses.replace(paper_model, tracking_tolerance_m=0.5)


# -- the global slots of a request's window ---------------------------------------------------------
def test_a_window_is_the_l_global_slots_from_the_request_slot_of_its_period_occurrence():
    times = np.array([START_NS + 1 * NS_PER_S,  # slot 0 of occurrence 0
                      START_NS + 2 * PERIOD_NS + 24 * SLOT_NS + 1,  # slot 24 of occurrence 2: runs into occurrence 3
                      START_NS + PERIOD_NS,  # exactly the start of occurrence 1
                      START_NS - NS_PER_S,  # before the start: slot 24 of occurrence -1
                      START_NS + 7 * PERIOD_NS - 1])  # the last nanosecond of occurrence 6
    got = fl.window_global_slots(times, START_NS, SLOT_S, N, L)
    assert got.dtype == np.int64 and got.tolist() == [[0, 1, 2, 3, 4], [74, 75, 76, 77, 78], [25, 26, 27, 28, 29],
                                                      [-1, 0, 1, 2, 3], [174, 175, 176, 177, 178]]
    assert (got % N)[:, 0].tolist() == ops.request_slots(times, START_NS, SLOT_S, N).tolist()


def test_with_the_paths_pose_stamps_a_time_on_a_stamp_is_that_slot_in_every_occurrence():
    slot_s = 1.0 / 3.0  # not a whole number of nanoseconds
    offsets = np.array([round(n * slot_s * NS_PER_S) for n in range(6)], np.int64)
    period_ns = 6 * slot_s * NS_PER_S
    times = np.array([START_NS + offsets[n] + round(c * period_ns) for c in (0, 3) for n in range(6)], np.int64)
    got = fl.window_global_slots(times, START_NS, slot_s, 6, 1, offsets)[:, 0]
    assert got.tolist() == list(range(6)) + list(range(18, 24))


# -- the record ---------------------------------------------------------------------------------------
def test_a_slot_keeps_the_pose_nearest_its_time_and_a_later_occurrence_replaces_it():
    rec = fl.FlownRecord(START_NS, SLOT_S, N)
    q = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    # slot 3: poses 1.5 s early, 0.5 s late (nearest), then 1 s late (farther: kept out)
    assert rec.add([_slot_time(3) - 1_500_000_000, _slot_time(3) + 500_000_000], q[:2]) == 1  # one entry: the nearer
    assert rec.add([_slot_time(3) + NS_PER_S], q[2:]) == 0
    got = rec.lookup(np.array([3, 28]))
    assert got.has_pose.tolist() == [True, False] and got.xy_m[0].tolist() == [3.0, 4.0]
    assert np.isnan(got.xy_m[1]).all()
    # the same slot one period later (global slot 28) replaces it, even farther from its time
    assert rec.add([_slot_time(28) - 1_900_000_000], [[7.0, 8.0]]) == 1
    assert rec.add([_slot_time(28) + 2_500_000_000], [[9.0, 9.0]]) == 1  # slot 29's: slot 28 is past
    got = rec.lookup(np.array([3, 28]))
    assert got.has_pose.tolist() == [False, True] and got.xy_m[1].tolist() == [7.0, 8.0]
    assert rec.latest_stamp_ns == _slot_time(28) + 2_500_000_000 and rec.poses_added == 5


def test_a_slot_whose_time_is_after_the_latest_pose_has_no_flown_position_yet():
    rec = fl.FlownRecord(START_NS, SLOT_S, N)
    rec.add([_slot_time(5) - NS_PER_S], [[1.0, 1.0]])  # nearest to slot 5, but before its time
    assert not rec.lookup(np.array([5])).has_pose[0]
    rec.add([_slot_time(5)], [[2.0, 2.0]])  # a pose at the slot's time: nearer, and the slot is past
    got = rec.lookup(np.array([5]))
    assert got.has_pose[0] and got.xy_m[0].tolist() == [2.0, 2.0]


def test_poses_before_the_trajectory_belong_to_no_slot_but_advance_the_latest_stamp():
    rec = fl.FlownRecord(START_NS, SLOT_S, N)
    assert rec.add([START_NS - 3 * NS_PER_S, START_NS - 2_100_000_000], [[1.0, 1.0], [2.0, 2.0]]) == 0
    assert rec.latest_stamp_ns == START_NS - 2_100_000_000
    assert not rec.lookup(np.arange(-2, 3)).has_pose.any()
    # a pose within half a slot before the start is slot 0's
    assert rec.add([START_NS - 1_900_000_000, START_NS], [[3.0, 3.0], [4.0, 4.0]]) == 1
    assert rec.lookup(np.array([0])).xy_m[0].tolist() == [4.0, 4.0]


def test_memory_stays_one_period_of_poses_after_many_periods():
    rec = fl.FlownRecord(START_NS, SLOT_S, N)
    size, nbytes = rec.size, rec.nbytes
    rate_hz, periods = 20, 60  # 60 periods of a 20 Hz pose stream, in bursts of one period
    per_period = int(rate_hz * N * SLOT_S)
    for c in range(periods):
        t = START_NS + c * PERIOD_NS + np.arange(per_period, dtype=np.int64) * (NS_PER_S // rate_hz)
        rec.add(t, np.column_stack((np.full(per_period, float(c)), np.arange(per_period, dtype=float))))
    assert rec.poses_added == periods * per_period == 120_000
    assert rec.size == size == N and rec.nbytes == nbytes
    # the latest pose (59 T + 99.95 s) is nearest slot 0 of occurrence 60, whose time is still to come: the
    # entry of slot 0 holds it, so the record covers the 24 slots before it (one period of poses)
    last = (periods - 1) * N + np.arange(1, N)
    got = rec.lookup(last)
    assert got.has_pose.all() and (got.xy_m[:, 0] == periods - 1).all()
    np.testing.assert_array_equal(got.xy_m[:, 1], np.arange(1, N) * SLOT_S * rate_hz)  # the pose at each slot's time
    assert rec.lookup(np.array([periods * N, (periods - 1) * N])).has_pose.tolist() == [False, False]
    assert not rec.lookup(last - N).has_pose.any()  # the period before is forgotten
    rec.add([START_NS + periods * PERIOD_NS], [[7.0, 7.0]])
    assert rec.lookup(np.array([periods * N])).xy_m[0].tolist() == [7.0, 7.0] and rec.size == N


def test_a_record_refuses_a_bad_grid_and_mismatched_inputs():
    with pytest.raises(ValueError, match="num_slots >= 1 and slot_s > 0"):
        fl.FlownRecord(START_NS, 0.0, N)
    with pytest.raises(ValueError, match="num_slots >= 1 and slot_s > 0"):
        fl.FlownRecord(START_NS, SLOT_S, 0)
    with pytest.raises(ValueError, match="2 stamps for 1 positions"):
        fl.FlownRecord(START_NS, SLOT_S, N).add([1, 2], [[0.0, 0.0]])
    rec = fl.FlownRecord(START_NS, SLOT_S, N)
    assert rec.matches(START_NS, SLOT_S, N) and not rec.matches(START_NS + 1, SLOT_S, N)
    assert not rec.matches(START_NS, 2.0, N) and not rec.matches(START_NS, SLOT_S, 24)


def _brute_force(stamps, xy, queries, num_slots, slot_ns):
    """The contract's rule pose by pose: slot k's flown position is the pose nearest t_k (the first of equals)
    among those nearest to t_k, if k is the latest occurrence of its slot seen and t_k <= the latest stamp."""
    ks = [round((t - START_NS) / slot_ns) for t in stamps]
    latest = max(stamps)
    out = []
    for k in queries:
        same = [i for i, kk in enumerate(ks) if kk >= 0 and kk % num_slots == k % num_slots]
        if k < 0 or not same or max(ks[i] for i in same) != k or START_NS + k * slot_ns > latest:
            out.append(None)
            continue
        mine = [i for i in same if ks[i] == k]
        best = min(mine, key=lambda i: (abs(stamps[i] - (START_NS + k * slot_ns)), i))
        out.append(tuple(xy[best]))
    return out


@settings(max_examples=150, deadline=None)
@given(offsets=st.lists(st.integers(-2 * NS_PER_S, 5 * 6 * SLOT_NS), min_size=1, max_size=60, unique=True),
       split=st.integers(0, 60), seed=st.integers(0, 2**16))
def test_the_record_is_the_per_slot_rule_whatever_the_batches_and_order(offsets, split, seed):
    num_slots = 6
    rng = np.random.default_rng(seed)
    stamps = [START_NS + o for o in offsets]
    xy = rng.uniform(-50, 50, size=(len(stamps), 2))
    rec = fl.FlownRecord(START_NS, SLOT_S, num_slots)
    rec.add(stamps[:split], xy[:split])
    rec.add(stamps[split:], xy[split:])
    one_by_one = fl.FlownRecord(START_NS, SLOT_S, num_slots)
    for t, q in zip(stamps, xy):
        one_by_one.add([t], q[None, :])
    queries = np.arange(-2, 5 * num_slots + 3)
    want = _brute_force(stamps, xy, queries.tolist(), num_slots, SLOT_NS)
    for got in (rec.lookup(queries), one_by_one.lookup(queries)):
        assert got.has_pose.tolist() == [w is not None for w in want]
        for g, w in zip(got.xy_m, want):
            assert (np.isnan(g).all() if w is None else tuple(g) == w)
    assert rec.size == num_slots


# -- what an answer gains -----------------------------------------------------------------------------
def test_flown_state_and_tolerance_of_windows():
    has = np.array([[True, True, True], [True, False, True], [False, False, False]])
    assert fl.flown_state(has).tolist() == ["complete", "partial", "none"]
    planned = np.zeros((3, 3, 2))
    flown = fl.FlownPositions(np.where(has[..., None], np.array([[0.3, 0.4], [0.0, 0.5], [0.6, 0.8]]), np.nan), has)
    err = fl.tracking_errors_m(planned, flown)
    np.testing.assert_allclose(err[0], [0.5, 0.5, 1.0])
    assert np.isnan(err[1, 1]) and np.isnan(err[2]).all()
    assert fl.within_tolerance(err, 1.0).tolist() == [True, True, True]  # exactly on the edge is inside
    assert fl.within_tolerance(err, 0.5).tolist() == [False, False, True]  # a window with nothing flown left no disc
    assert fl.outside_tolerance(err, 0.5)[0].tolist() == [False, False, True]
    assert fl.within_tolerance(err, 0.5 + 1e-6).tolist() == [False, False, True]
    assert fl.within_tolerance(err, 1.0 - 1e-6).tolist() == [False, False, True]


def test_flown_crb_is_the_crb_of_the_flown_positions_the_plan_filling_a_partial_window(paper_model, xy, physics):
    m = paper_model
    targets = np.array([[0.0, 0.0], [20.0, -10.0], [35.0, 5.0]])
    windows = crb.window_indices(N, L, np.array([0, 7, 22]))
    planned = xy[windows]
    rng = np.random.default_rng(3)
    flown_xy = planned + rng.uniform(-2.0, 2.0, size=planned.shape)
    has = np.array([[True] * 5, [True, True, False, True, False], [False] * 5])
    got = fl.flown_crb_m2(m, planned, fl.FlownPositions(np.where(has[..., None], flown_xy, np.nan), has), targets)
    # complete: the CRB of the five flown positions (independent FIM of the conftest)
    want0 = np.trace(np.linalg.inv(physics.exact_fim(flown_xy[0], targets[0], m.altitude_m, m.eta_m2)))
    assert got[0] == pytest.approx(want0, rel=1e-10)
    # partial: flown where flown, planned where not
    mixed = np.where(has[1][:, None], flown_xy[1], planned[1])
    want1 = np.trace(np.linalg.inv(physics.exact_fim(mixed, targets[1], m.altitude_m, m.eta_m2)))
    assert got[1] == pytest.approx(want1, rel=1e-10)
    assert np.isnan(got[2])  # none
    # flown exactly on the plan: the planned CRB, bit for bit
    on_plan = fl.flown_crb_m2(m, planned, fl.FlownPositions(planned, np.ones((3, 5), bool)), targets)
    np.testing.assert_array_equal(on_plan, crb.crb_for_windows(m, xy, np.array([0, 7, 22]), targets))


def test_crb_for_positions_matches_the_windowed_crb_and_the_independent_fim(paper_model, xy, physics):
    m = paper_model
    starts, targets = np.array([0, 21, 24]), np.array([[1.0, 2.0], [-40.0, 30.0], [59.0, 1.0]])
    windows = crb.window_indices(N, L, starts)
    np.testing.assert_array_equal(crb.crb_for_positions(m, xy[windows], targets),
                                  crb.crb_for_windows(m, xy, starts, targets))
    f = crb.fisher_for_positions(m, xy[windows], targets)
    for i in range(3):
        j = physics.exact_fim(xy[windows[i]], targets[i], m.altitude_m, m.eta_m2)
        np.testing.assert_allclose([f.theta_a[i], f.theta_b[i], f.theta_c[i]], [j[0, 0], j[1, 1], j[0, 1]], rtol=1e-10)
    # collinear positions with the target on their line: singular, +inf
    line = np.column_stack((np.linspace(-20, 20, 5), np.zeros(5)))[None]
    assert crb.crb_for_positions(m, line, np.array([[3.0, 0.0]]))[0] == math.inf


def test_flown_snr_is_the_echo_snr_from_the_flown_position(paper_model):
    flown = fl.FlownPositions(np.array([[10.0, 0.0], [np.nan, np.nan]]), np.array([True, False]))
    got = fl.flown_snr(paper_model, flown, np.array([[0.0, 0.0], [0.0, 0.0]]))
    assert got[0] == pytest.approx(paper_model.radar_m4 / (100.0 + paper_model.altitude_m**2) ** 2, rel=1e-14)
    assert np.isnan(got[1])


# -- the verdicts -------------------------------------------------------------------------------------
def test_localization_flown_on_the_plan_is_complete_within_tolerance_and_its_crb(tol_model, xy):
    m = tol_model
    starts, targets = np.array([2, 23]), np.array([[0.0, 0.0], [10.0, 5.0]])
    windows = crb.window_indices(N, L, starts)
    v = ops.localization_verdicts(m, xy, starts, targets, None, fl.FlownPositions(xy[windows], np.ones((2, L), bool)))
    assert v.flown.tolist() == ["complete", "complete"] and v.within_tolerance.all()
    np.testing.assert_array_equal(v.crb_flown_m2, v.crb_m2)
    assert v.level_ok.tolist() == v.satisfied.tolist() == [True, True]
    assert v.texts()[0] == (f"slots 2..6: CRB {v.crb_m2[0]:.4g} m^2 <= 10 m^2: satisfied; flown: CRB "
                            f"{v.crb_m2[0]:.4g} m^2 (outside the sensing region)")


def test_localization_flown_outside_the_discs_is_not_ok_but_still_satisfied_as_planned(tol_model, xy):
    m = tol_model
    starts, targets = np.array([2, 2, 2]), np.array([[0.0, 0.0]] * 3)
    planned = xy[crb.window_indices(N, L, starts)]
    shift = np.zeros_like(planned)
    shift[0, 1] = [0.6, 0.0]  # slot 3 off by 0.6 m > 0.5 m
    shift[1] = [0.3, -0.4]  # every slot 0.5 m off: on the edge, inside
    has = np.ones((3, L), bool)
    has[2, 3:] = False  # the last two slots not flown
    v = ops.localization_verdicts(m, xy, starts, targets, None,
                                  fl.FlownPositions(np.where(has[..., None], planned + shift, np.nan), has))
    assert v.flown.tolist() == ["complete", "complete", "partial"]
    assert v.within_tolerance.tolist() == [False, True, True] and v.satisfied.all()
    assert v.level_ok.tolist() == [False, True, True]
    np.testing.assert_allclose(v.tracking_errors_m[0], [0.0, 0.6, 0.0, 0.0, 0.0], atol=1e-12)
    assert v.crb_flown_m2[0] == pytest.approx(crb.crb_for_positions(m, (planned + shift)[:1], targets[:1])[0], rel=1e-14)
    assert v.crb_flown_m2[0] != v.crb_m2[0] and v.crb_flown_m2[2] == v.crb_m2[2]  # partial on the plan: planned
    texts = v.texts()
    assert "; slot 3 flown outside the 0.5 m tolerance: the guarantee does not cover this answer" in texts[0]
    assert "flown outside" not in texts[1] and "(2 slots not flown yet or without a pose: planned positions)" in texts[2]


def test_without_flown_positions_the_answer_is_none_nan_and_within_tolerance(tol_model, xy):
    v = ops.localization_verdicts(tol_model, xy, np.array([0]), np.array([[0.0, 0.0]]), None)
    assert v.flown.tolist() == ["none"] and np.isnan(v.crb_flown_m2[0]) and v.within_tolerance[0]
    d = ops.detection_verdicts(tol_model, xy, np.array([0]), np.array([[0.0, 0.0]]), None)
    assert d.flown.tolist() == ["none"] and np.isnan(d.snr_flown_db[0]) and d.within_tolerance[0]
    assert "flown" not in v.texts()[0] and "flown" not in d.texts()[0]


def test_detection_flown_gives_the_snr_from_the_flown_position_and_warns_outside_the_disc(tol_model, xy):
    m = tol_model
    slots, targets = np.array([4, 4, 9]), np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]])
    flown_xy = xy[slots] + np.array([[0.0, 0.0], [0.0, 0.7], [np.nan, np.nan]])
    has = np.array([True, True, False])
    v = ops.detection_verdicts(m, xy, slots, targets, None, fl.FlownPositions(flown_xy, has))
    assert v.flown.tolist() == ["complete", "complete", "none"]
    np.testing.assert_array_equal(v.snr_flown_db[0], v.snr_db[0])
    want = 10 * math.log10(m.echo_snr_paired(flown_xy[1:2], targets[1:2])[0])
    assert v.snr_flown_db[1] == pytest.approx(want, abs=1e-12) and np.isnan(v.snr_flown_db[2])
    assert v.within_tolerance.tolist() == [True, False, True] and v.detected.all()
    assert v.level_ok.tolist() == [True, False, True]
    assert v.texts()[1].endswith(f"detected; flown: echo SNR {want:.2f} dB; slot 4 flown outside the 0.5 m "
                                 f"tolerance: the guarantee does not cover this answer (outside the sensing region)")


@settings(max_examples=60, deadline=None)
@given(tol=st.floats(0.0, 5.0), scale=st.floats(0.0, 3.0), seed=st.integers(0, 2**16))
def test_within_tolerance_is_the_largest_flown_error_against_the_tolerance(tol, scale, seed):
    rng = np.random.default_rng(seed)
    planned = rng.uniform(-60, 60, size=(8, L, 2))
    offsets = rng.normal(size=planned.shape) * scale
    has = rng.random((8, L)) < 0.7
    err = fl.tracking_errors_m(planned, fl.FlownPositions(np.where(has[..., None], planned + offsets, np.nan), has))
    largest = np.where(has, np.hypot(offsets[..., 0], offsets[..., 1]), 0.0).max(axis=1)
    assert fl.within_tolerance(err, tol).tolist() == (largest <= tol + fl.TOLERANCE_SLACK_M).tolist()
    states = fl.flown_state(has)
    assert ((states == "complete") == has.all(1)).all() and ((states == "none") == ~has.any(1)).all()
