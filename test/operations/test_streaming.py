"""The trajectory server's decisions: the proven transfer and stop curves, and the stream's modes."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.operations.streaming import FRESH_POSE_S, Stream, StreamEvent, StreamMode, StreamTarget, VehicleState
from uav_isac_ros.operations.transfer import HermitePiece, plan_transfer, speed_bounds, stop_piece

S = NS_PER_S


def circle_loop(radius_m=50.0, n=20, slot_s=2.0, start_ns=0, kind=Interpolation.CUBIC_SPLINE, center=(0.0, 0.0)):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.c_[center[0] + radius_m * np.cos(th), center[1] + radius_m * np.sin(th)]
    return Loop(xy, start_ns, slot_s, kind)


def sampled(curve, t0_ns, t1_ns, k=3000):
    ts = np.linspace(t0_ns, t1_ns, k).astype(np.int64)
    states = [curve.state_at(int(t)) for t in ts]
    return (np.array([s[0] for s in states]), np.array([s[1] for s in states]), np.array([s[2] for s in states]))


def test_speed_bound_is_exact_for_rest_to_rest_and_holds_for_any_piece():
    # rest to rest over d in T: the true peak is 1.5 d / T (at the middle); the split hull attains it
    d, T = 100.0, 20.0
    bound = speed_bounds(np.zeros(2), np.zeros(2), np.array([[d, 0.0]]), np.zeros((1, 2)), np.array([T]))[0]
    assert bound == pytest.approx(1.5 * d / T, rel=1e-8) and bound >= 1.5 * d / T
    rng = np.random.default_rng(3)
    for _ in range(50):
        p0, v0, p1, v1 = (rng.normal(0, 10, 2) for _ in range(4))
        piece = HermitePiece(0, float(rng.uniform(0.5, 20)), p0, v0, p1, v1)
        _, v, a = sampled(piece, 0, piece.end_ns, k=400)
        assert np.linalg.norm(v, axis=1).max() <= piece.speed_bound_mps
        assert np.linalg.norm(a, axis=1).max() <= piece.acceleration_bound_mps2
        assert piece.acceleration_bound_mps2 <= np.linalg.norm(a, axis=1).max() * (1 + 1e-6)  # exact at the ends


def test_stop_piece_decelerates_along_the_velocity_within_a():
    piece = stop_piece([3.0, 4.0], [6.0, 8.0], 5 * S, 2.0)
    assert piece.duration_s == pytest.approx(5.0)
    p, v, a = sampled(piece, piece.t0_ns, piece.end_ns)
    assert np.allclose(np.linalg.norm(a, axis=1), 2.0, rtol=1e-6) and piece.acceleration_bound_mps2 <= 2.0
    speed = np.linalg.norm(v, axis=1)
    assert np.all(np.diff(speed) <= 1e-9) and speed[-1] == pytest.approx(0.0, abs=1e-9)
    direction = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
    assert np.allclose(direction, [0.6, 0.8]) and np.allclose(piece.p1, [3 + 6 * 2.5, 4 + 8 * 2.5])


def check_transfer(transfer, loop, p0, V, A):
    assert np.allclose(transfer.state_at(transfer.start_ns)[0], p0, atol=1e-9)
    assert transfer.speed_bound_mps <= V and transfer.acceleration_bound_mps2 <= A
    _, v, a = sampled(transfer, transfer.start_ns, transfer.join_ns, k=1500)
    assert np.linalg.norm(v, axis=1).max() <= transfer.speed_bound_mps
    assert np.linalg.norm(a, axis=1).max() <= transfer.acceleration_bound_mps2
    pe, ve, _ = transfer.state_at(transfer.join_ns)
    pl, vl, _ = loop.state_at(transfer.join_ns)
    assert np.linalg.norm(pe - pl) < 1e-6 and np.linalg.norm(ve - vl) < 1e-6


@pytest.mark.parametrize("kind", list(Interpolation))
def test_transfer_from_200_m_off_the_loop(kind):
    loop = circle_loop(kind=kind)
    V, A = 20.0, 2.0
    p0 = np.array([250.0, 0.0])
    transfer = plan_transfer(p0, np.zeros(2), 3 * S, loop, V, A)
    check_transfer(transfer, loop, p0, V, A)
    # not needlessly slow: a rest-to-rest straight line over 200 m within A takes 2 sqrt(200 / A) = 20 s
    assert (transfer.join_ns - transfer.start_ns) / S < 60.0


def test_transfer_scales_a_start_velocity_above_v():
    loop = circle_loop()
    transfer = plan_transfer([0.0, 0.0], [30.0, 0.0], 0, loop, 20.0, 2.0)
    assert np.linalg.norm(transfer.state_at(0)[1]) <= 20.0
    check_transfer(transfer, loop, [0.0, 0.0], 20.0, 2.0)


def test_transfer_refuses_a_loop_faster_than_v():
    loop = circle_loop(radius_m=200.0, slot_s=1.0)  # about 63 m/s
    with pytest.raises(ValueError, match="no transfer"):
        plan_transfer([0.0, 0.0], [0.0, 0.0], 0, loop, 10.0, 2.0)
    with pytest.raises(ValueError, match="finite and > 0"):
        plan_transfer([0.0, 0.0], [0.0, 0.0], 0, loop, 10.0, 0.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(4, 12), st.floats(2.0, 4.0), st.integers(0, 2**31 - 1), st.sampled_from(list(Interpolation)),
       st.floats(0.5, 5.0))
# a start speed above V, scaled to V: the stop piece's widened bound was V + 1 ulp (found by hypothesis)
@example(n=10, slot_s=3.5, seed=208, kind=Interpolation.CUBIC_SPLINE, A=1.0)
def test_transfer_is_proven_on_random_loops(n, slot_s, seed, kind, A):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-40, 40, (n, 2))
    loop = Loop(xy, int(rng.integers(0, 10 * S)), slot_s, kind)
    V = 1.05 * loop.commanded.max_speed_bound_mps
    p0 = rng.uniform(-250, 250, 2)
    v0 = rng.normal(0, V / 2, 2)
    transfer = plan_transfer(p0, v0, int(rng.integers(0, 100 * S)), loop, V, A)
    check_transfer(transfer, loop, p0, V, A)


# -- the stream ---------------------------------------------------------------------------------------
def target(loop, V=20.0, A=2.0):
    return StreamTarget(loop, 10.0, "map", V, A)


def test_first_trajectory_with_a_fresh_pose_transfers_from_the_vehicle():
    stream, loop = Stream(2.0), circle_loop()
    now = 100 * S
    event = stream.take(target(loop), now, VehicleState(np.array([250.0, 0.0]), now - S // 2))
    assert event == StreamEvent.TRANSFER_STARTED and stream.mode == StreamMode.TRANSFER
    sp = stream.setpoint(now)
    assert np.allclose(sp.xy_m, [250.0, 0.0]) and sp.mode == StreamMode.TRANSFER
    join = stream.transfer.join_ns
    sp = stream.setpoint(join + 1)
    assert stream.mode == StreamMode.LOOP and np.allclose(sp.xy_m, loop.state_at(join + 1)[0])


def test_first_trajectory_without_a_fresh_pose_starts_on_the_loop():
    stream, loop = Stream(2.0), circle_loop()
    now = 100 * S
    stale = VehicleState(np.array([250.0, 0.0]), now - int(FRESH_POSE_S * S))
    assert stream.take(target(loop), now, stale) == StreamEvent.STARTED_WITHOUT_POSE
    assert stream.mode == StreamMode.LOOP and np.allclose(stream.setpoint(now).xy_m, loop.state_at(now)[0])
    assert Stream(2.0).take(target(loop), now, None) == StreamEvent.STARTED_WITHOUT_POSE


def test_a_new_trajectory_takes_over_at_its_stamp_and_a_repeat_changes_nothing():
    stream, old = Stream(2.0), circle_loop()
    stream.take(target(old), 0, None)
    new = circle_loop(radius_m=40.0, start_ns=30 * S)
    assert stream.take(target(old), S, None) == StreamEvent.SAME_TRAJECTORY
    assert stream.take(target(new), 10 * S, None) == StreamEvent.SCHEDULED
    assert np.allclose(stream.setpoint(30 * S - 1).xy_m, old.state_at(30 * S - 1)[0])
    assert np.allclose(stream.setpoint(30 * S).xy_m, new.state_at(30 * S)[0])
    assert stream.active.loop is new and stream.pending is None


def test_a_trajectory_during_a_transfer_replans_it_continuously():
    stream, old = Stream(2.0), circle_loop()
    stream.take(target(old), 0, VehicleState(np.array([300.0, 0.0]), 0))
    new = circle_loop(radius_m=40.0, start_ns=5 * S)
    before = stream.setpoint(5 * S - 1)
    stream.take(target(new), 4 * S, None)
    after = stream.setpoint(5 * S)
    assert stream.mode == StreamMode.TRANSFER and stream.active.loop is new
    assert np.linalg.norm(after.xy_m - before.xy_m) < 1e-3
    check_transfer(stream.transfer, new, before.xy_m, 20.0, 2.0)


def test_hold_stops_within_a_and_holds_then_resume_transfers_back():
    stream, loop = Stream(2.0), circle_loop()
    stream.take(target(loop, A=3.0), 0, None)
    t_hold = 7 * S
    speed0 = np.linalg.norm(stream.setpoint(t_hold).velocity_mps)
    assert stream.hold(t_hold) == StreamEvent.HOLDING and stream.mode == StreamMode.HOLD
    piece = stream.hold_piece
    assert piece.duration_s == pytest.approx(speed0 / 3.0, rel=1e-6) and piece.acceleration_bound_mps2 <= 3.0
    _, v, a = sampled(stream.hold_piece, t_hold, piece.end_ns)
    assert np.linalg.norm(a, axis=1).max() <= 3.0 and np.all(np.diff(np.linalg.norm(v, axis=1)) <= 1e-9)
    late = stream.setpoint(piece.end_ns + 5 * S)
    assert np.allclose(late.velocity_mps, 0) and np.allclose(late.xy_m, piece.p1) and late.mode == StreamMode.HOLD
    t_resume = piece.end_ns + 6 * S
    assert stream.resume(t_resume, None) == StreamEvent.RESUMED and stream.mode == StreamMode.TRANSFER
    check_transfer(stream.transfer, loop, piece.p1, 20.0, 3.0)
    assert stream.resume(t_resume, None) == StreamEvent.NOT_HOLDING
    stream.setpoint(stream.transfer.join_ns)
    assert stream.mode == StreamMode.LOOP


def test_resume_with_a_fresh_pose_starts_at_the_vehicle():
    stream, loop = Stream(2.0), circle_loop()
    stream.take(target(loop), 0, None)
    stream.hold(S)
    now = 20 * S
    assert stream.resume(now, VehicleState(np.array([45.0, 5.0]), now)) == StreamEvent.RESUMED
    assert np.allclose(stream.setpoint(now).xy_m, [45.0, 5.0])


def test_deactivate_holds_then_goes_idle_and_activate_transfers_back():
    stream, loop = Stream(2.0), circle_loop()
    assert stream.hold(0) == StreamEvent.NO_TRAJECTORY and stream.resume(0, None) == StreamEvent.NO_TRAJECTORY
    stream.take(target(loop), 0, None)
    stream.deactivate(3 * S)
    end = stream.hold_piece.end_ns
    assert stream.setpoint(end - 1).mode == StreamMode.HOLD
    assert stream.setpoint(end) is None and stream.mode == StreamMode.IDLE
    assert stream.activate(end + S, None) == StreamEvent.RESUMED and stream.mode == StreamMode.TRANSFER
    assert np.allclose(stream.setpoint(end + S).xy_m, stream.hold_piece.p1 if stream.hold_piece else
                       stream.transfer.pieces[0].p0)


def test_a_disabled_stream_keeps_the_trajectory_and_starts_on_activation():
    stream, loop = Stream(2.0, enabled=False), circle_loop()
    assert stream.take(target(loop), 0, None) == StreamEvent.WAITING
    assert stream.setpoint(S) is None
    now = 2 * S
    assert stream.activate(now, VehicleState(np.array([100.0, 0.0]), now)) == StreamEvent.TRANSFER_STARTED
    assert np.allclose(stream.setpoint(now).xy_m, [100.0, 0.0])


def test_limits_fall_back_to_the_loop_bound_and_the_default_acceleration():
    loop = circle_loop(kind=Interpolation.LINEAR)
    stream = Stream(1.5)
    V, A = stream.limits(StreamTarget(loop, 10.0, "map", float("nan"), float("nan")))
    assert V == loop.commanded.max_speed_bound_mps and A == 1.5
    with pytest.raises(ValueError, match="transfer_acceleration_mps2"):
        Stream(0.0)


def test_the_loop_span_excludes_transfers_and_holds():
    """The span the tracking monitor judges: from a transfer's join (or the start on the loop) until a hold."""
    stream, loop = Stream(2.0), circle_loop()
    assert stream.loop_span_ns() == (None, None)  # nothing streamed yet
    now = 100 * S
    stream.take(target(loop), now, VehicleState(np.array([250.0, 0.0]), now))
    join = stream.transfer.join_ns
    assert join > now and stream.loop_span_ns() == (join, None)
    stream.setpoint(join + 1)
    assert stream.mode == StreamMode.LOOP and stream.loop_span_ns() == (join, None)
    t_hold = join + 10 * S
    stream.hold(t_hold)
    assert stream.loop_span_ns() == (join, t_hold)
    t_resume = stream.hold_piece.end_ns + S
    stream.resume(t_resume, None)
    assert stream.loop_span_ns() == (stream.transfer.join_ns, None) and stream.transfer.join_ns > t_resume
    # held during a transfer: the loop was never streamed
    held = Stream(2.0)
    held.take(target(loop), now, VehicleState(np.array([250.0, 0.0]), now))
    held.hold(now + S)
    assert held.loop_span_ns() == (None, now + S)
    # started on the loop without a pose: from then on
    plain = Stream(2.0)
    plain.take(target(loop), now, None)
    assert plain.loop_span_ns() == (now, None)
