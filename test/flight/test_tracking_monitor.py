"""The decisions of ``planner: tracking`` (``uav_isac_ros.flight.tracking_monitor``): error, max over the last
period, the slots flown outside their discs (nearest pose to each slot time), staleness, bounded memory."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingMonitor
from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.model.nearest_pose import TOLERANCE_SLACK_M

N, SLOT_S = 8, 2.0
START_NS = 1_000 * NS_PER_S
RATE_HZ = 20.0


def square_loop() -> Loop:
    """8 poses on a square of side 40 m (legs of 20 m: 10 m/s over a 2 s slot)."""
    side = np.array([[0, 0], [20, 0], [40, 0], [40, 20], [40, 40], [20, 40], [0, 40], [0, 20]], float)
    return Loop(side, START_NS, SLOT_S)


def times_ns(t0_s: float, t1_s: float) -> np.ndarray:
    """Pose stamps at RATE_HZ from START + t0 to START + t1 (s)."""
    return START_NS + np.round(np.arange(t0_s, t1_s, 1.0 / RATE_HZ) * NS_PER_S).astype(np.int64)


def monitor(tolerance_m: float) -> TrackingMonitor:
    m = TrackingMonitor()
    m.set_plan(square_loop(), tolerance_m)
    return m


def feed(m: TrackingMonitor, stamps: np.ndarray, offset=lambda t: np.zeros((t.size, 2))) -> None:
    """Poses p(t) + offset(t) one at a time, each received at its stamp."""
    xy = m.loop.position_at(stamps) + offset(stamps)
    for p, t in zip(xy, stamps):
        m.add_pose(p, int(t), int(t))


def test_a_vehicle_on_its_setpoint_is_within_a_small_tolerance():
    m = monitor(0.01)
    stamps = times_ns(0.0, 2 * N * SLOT_S)
    feed(m, stamps)
    r = m.report(int(stamps[-1]) + 10_000_000)
    assert r.level == TrackingLevel.OK and r.slots_outside == () and r.max_error_m < 1e-9 and r.error_m < 1e-9
    assert r.poses_judged == stamps.size and r.tolerance_m == 0.01 and r.message.startswith("within the tolerance")


def test_a_constant_offset_beyond_the_tolerance_warns_for_every_decided_slot():
    m = monitor(2.0)
    stamps = times_ns(0.0, N * SLOT_S + 0.5)  # one period and the time of slot 0 again
    feed(m, stamps, lambda t: np.tile([3.0, 0.0], (t.size, 1)))
    r = m.report(int(stamps[-1]))
    assert r.level == TrackingLevel.WARN and r.slots_outside == tuple(range(N))
    assert r.message.startswith("the guarantee does not cover slots 0, 1, 2, 3, 4, 5, 6, 7")
    assert r.error_m == pytest.approx(3.0) and r.max_error_m == pytest.approx(3.0)


def test_only_the_slot_flown_off_near_its_time_is_listed():
    m = monitor(2.0)
    slot3_ns = START_NS + 3 * SLOT_S * NS_PER_S
    # 5 m off, but only within 0.3 s of slot 3's time: the pose nearest that time is off
    off = lambda t: np.where((np.abs(t - slot3_ns) < 0.3 * NS_PER_S)[:, None], [0.0, 5.0], [0.0, 0.0])  # noqa: E731
    stamps = times_ns(0.0, N * SLOT_S)
    feed(m, stamps, off)
    r = m.report(int(stamps[-1]))
    assert r.slots_outside == (3,) and r.level == TrackingLevel.WARN and "slots 3:" in r.message
    assert r.max_error_m == pytest.approx(5.0)


def test_far_from_the_slot_time_the_vehicle_may_be_a_leg_away_from_pose_n():
    """p(t) moves from pose n to pose n+1 during slot n: only the pose nearest the slot time is judged."""
    m = monitor(0.5)
    stamps = times_ns(0.0, N * SLOT_S)
    feed(m, stamps)
    assert m.report(int(stamps[-1])).level == TrackingLevel.OK
    # the commanded position at the middle of a slot is half a leg (10 m) from pose n
    mid = np.array([START_NS + int(1.0 * NS_PER_S)])
    assert np.linalg.norm(m.loop.position_at(mid)[0] - m.loop.xy_m[0]) == pytest.approx(10.0)


def test_a_slot_is_decided_only_once_its_time_has_come():
    m = monitor(1.0)
    # poses of slot 2's window before its time, all 4 m off: no decision yet
    stamps = times_ns(2 * SLOT_S - 0.9, 2 * SLOT_S - 0.01)
    feed(m, stamps, lambda t: np.tile([4.0, 0.0], (t.size, 1)))
    assert m.report(int(stamps[-1])).slots_outside == ()
    # the pose at the slot time is on the pose: it is the nearest, the slot is inside
    feed(m, np.array([START_NS + int(2 * SLOT_S * NS_PER_S)]))
    r = m.report(START_NS + int(2 * SLOT_S * NS_PER_S))
    assert r.slots_outside == () and r.level == TrackingLevel.OK


def test_an_outside_slot_is_forgotten_after_a_period_on_track():
    m = monitor(1.0)
    feed(m, times_ns(0.0, 0.5), lambda t: np.tile([2.0, 0.0], (t.size, 1)))
    assert m.report(START_NS + NS_PER_S // 2).slots_outside == (0,)
    stamps = times_ns(0.5, N * SLOT_S + 0.5 * SLOT_S)
    feed(m, stamps)  # back on track: slot 0 of the next period is inside again
    r = m.report(int(stamps[-1]))
    assert r.level == TrackingLevel.OK and r.slots_outside == () and r.max_error_m < 1e-9
    # memory is one period: arrays of N entries whatever the number of poses
    assert all(a.size == N for a in (m._err_index, m._err_max, m._near_index, m._near_dt, m._near_outside))


def test_poses_that_stop_make_the_status_stale_after_one_second():
    m = monitor(1.0)
    stamps = times_ns(0.0, 1.0)
    feed(m, stamps)
    last = int(stamps[-1])
    assert m.report(last + int(0.99 * NS_PER_S)).level == TrackingLevel.OK
    r = m.report(last + NS_PER_S)
    assert r.level == TrackingLevel.STALE and int(r.level) == 3 and r.message.startswith("no vehicle_pose for 1.0 s")


def test_before_any_pose_or_plan_the_status_is_ok_and_says_so():
    m = TrackingMonitor()
    r = m.report(START_NS)
    assert r.level == TrackingLevel.OK and "no trajectory" in r.message and np.isnan(r.error_m)
    m.add_pose([0.0, 0.0], START_NS, START_NS)  # a pose without a plan counts for staleness only
    assert m.report(START_NS + 2 * NS_PER_S).level == TrackingLevel.STALE
    m = monitor(1.0)
    assert m.report(START_NS).message == "no vehicle_pose yet"


def test_poses_before_the_plan_start_are_not_judged():
    m = monitor(0.1)
    m.add_pose([500.0, 500.0], START_NS - NS_PER_S, START_NS)
    r = m.report(START_NS)
    assert r.poses_judged == 0 and r.slots_outside == () and r.message == "no vehicle_pose of this trajectory yet"


def test_a_new_plan_starts_a_new_record():
    m = monitor(1.0)
    feed(m, times_ns(0.0, 0.5), lambda t: np.tile([2.0, 0.0], (t.size, 1)))
    assert m.report(START_NS).level == TrackingLevel.WARN
    m.set_plan(square_loop(), 3.0)
    r = m.report(START_NS)
    assert r.level == TrackingLevel.OK and r.tolerance_m == 3.0 and r.poses_judged == 0


def test_bad_input_is_refused():
    m = monitor(1.0)
    with pytest.raises(ValueError, match="non-finite"):
        m.add_pose([float("nan"), 0.0], START_NS, START_NS)
    with pytest.raises(ValueError, match="tolerance_m"):
        m.set_plan(square_loop(), -1.0)
    with pytest.raises(ValueError, match="stale_after_s"):
        TrackingMonitor(stale_after_s=0.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 3 * N * SLOT_S), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
                min_size=1, max_size=60), st.floats(0.0, 2.5))
def test_a_batch_gives_the_same_record_as_the_poses_one_by_one(samples, tolerance_m):
    samples.sort()
    stamps = START_NS + np.round(np.array([s[0] for s in samples]) * NS_PER_S).astype(np.int64)
    loop = square_loop()
    xy = loop.position_at(stamps) + np.array([[s[1], s[2]] for s in samples])
    one, batch = monitor(tolerance_m), monitor(tolerance_m)
    for p, t in zip(xy, stamps):
        one.add_pose(p, int(t), int(stamps[-1]))
    batch.add_poses(xy, stamps, int(stamps[-1]))
    a, b = one.report(int(stamps[-1])), batch.report(int(stamps[-1]))
    assert a == b
    # and the record agrees with a direct computation over the last period
    errors = np.hypot(*(xy - loop.position_at(stamps)).T)
    since = (stamps - START_NS) / (SLOT_S * NS_PER_S)
    latest = np.floor(since[-1])
    assert a.max_error_m == pytest.approx(errors[np.floor(since) > latest - N].max())


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 3 * N * SLOT_S), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
                min_size=1, max_size=60, unique_by=lambda s: s[0]), st.floats(0.0, 2.5))
@example(samples=[(0.0, 0.0, 2.225073858507e-311)], tolerance_m=0.0)  # issue 22: a subnormal offset on a 0 m disc
def test_slots_outside_are_the_decided_slots_whose_nearest_pose_left_its_disc(samples, tolerance_m):
    """Against a direct computation: per slot time of the last period already reached, the nearest pose, outside
    its disc when farther than tolerance + TOLERANCE_SLACK_M (the documented boundary rule)."""
    samples.sort()
    stamps = START_NS + np.round(np.array([s[0] for s in samples]) * NS_PER_S).astype(np.int64)
    loop = square_loop()
    xy = loop.position_at(stamps) + np.array([[s[1], s[2]] for s in samples])
    m = monitor(tolerance_m)
    m.add_poses(xy, stamps, int(stamps[-1]))
    slot_ns = SLOT_S * NS_PER_S
    since = stamps - START_NS
    latest = int(np.round(since[-1] / slot_ns))
    expected = set()
    for j in range(max(latest - N + 1, 0), latest + 1):
        t_j = round(j * slot_ns)
        if t_j > since[-1]:
            continue  # not decided yet
        near = np.abs(since - t_j)
        k = int(np.argmin(near))
        if near[k] > slot_ns / 2 or int(np.round(since[k] / slot_ns)) != j:
            continue  # no pose within half a slot of this slot time
        if np.linalg.norm(xy[k] - loop.xy_m[j % N]) > tolerance_m + TOLERANCE_SLACK_M:
            expected.add(j % N)
    assert m.report(int(stamps[-1])).slots_outside == tuple(sorted(expected))


def test_a_position_on_the_disc_edge_or_within_rounding_of_it_is_inside():
    """The boundary rule (``model.nearest_pose``): at most tolerance + 1 nm from the pose is inside, for the monitor
    as for the flown answers (``operations.flown.within_tolerance``); the issue-22 case is a subnormal offset at 0 m."""
    from uav_isac_ros.operations.flown import within_tolerance

    pose0 = START_NS
    for tol, offset, outside in ((0.0, 2.225073858507e-311, False), (0.0, 0.5e-9, False), (0.0, 2e-9, True),
                                 (1.0, 1.0, False), (1.0, 1.0 + 0.5e-9, False), (1.0, 1.0 + 2e-9, True)):
        m = monitor(tol)
        m.add_pose(m.loop.xy_m[0] + [0.0, offset], pose0, pose0)
        assert m.report(pose0).slots_outside == ((0,) if outside else ()), (tol, offset)
        assert bool(within_tolerance(np.array([[offset]]), tol)[0]) is (not outside), (tol, offset)


def test_poses_outside_the_judged_span_are_not_judged():
    """A transfer or a hold is not the loop: poses stamped outside ``set_judged_span`` count for staleness only, so a
    vehicle far off the loop while it transfers raises no WARN, and one far off after the join does."""
    m = monitor(1.0)
    join_ns = START_NS + int(3 * SLOT_S * NS_PER_S)
    m.set_judged_span(join_ns, None)
    before = times_ns(0.0, 3 * SLOT_S)
    feed(m, before, lambda t: np.tile([50.0, 0.0], (t.size, 1)))  # 50 m off: transferring
    r = m.report(int(before[-1]))
    assert r.level == TrackingLevel.OK and r.poses_judged == 0 and r.slots_outside == ()
    assert "transfer or a hold is not judged" in r.message
    after = times_ns(3 * SLOT_S, 5 * SLOT_S + 0.5)
    feed(m, after)
    r = m.report(int(after[-1]))
    assert r.level == TrackingLevel.OK and r.poses_judged == after.size and r.max_error_m < 1e-9
    held_ns = int(after[-1]) + 1
    m.set_judged_span(join_ns, held_ns)  # a hold: later poses, wherever they are, are not judged
    late = times_ns(5 * SLOT_S + 0.55, 7 * SLOT_S)
    feed(m, late, lambda t: np.tile([50.0, 0.0], (t.size, 1)))
    r = m.report(int(late[-1]))
    assert r.level == TrackingLevel.OK and r.poses_judged == after.size
    m.set_judged_span(0, None)  # open again: off the loop now warns
    feed(m, times_ns(7 * SLOT_S, 8 * SLOT_S + 0.5), lambda t: np.tile([50.0, 0.0], (t.size, 1)))
    assert m.report(START_NS + int(8.5 * SLOT_S * NS_PER_S)).level == TrackingLevel.WARN
    m.set_judged_span(None, None)  # the loop not streamed at all: nothing judged
    judged = m.poses_judged
    feed(m, times_ns(8.6 * SLOT_S, 9 * SLOT_S))
    assert m.poses_judged == judged
