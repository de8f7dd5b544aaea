"""``msg_adapters.setpoints`` both ways: ``trajectory_timed`` with accelerations (linear and spline),
``setpoint_trajectory``, the server's diagnostics (round trips and messages built by hand)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from msg_adapters import setpoints as sp
from msg_adapters.conversions import heading_to_ros, time_from_ros, trajectory_timed_to_ros
from msg_adapters.diagnostics import diagnostic_values
from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingReport
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation

NS = 1_000_000_000
XY = np.array([[0.0, 0.0], [10.0, 0.0], [12.0, 8.0], [2.0, 9.0], [-3.0, 4.0]])


@pytest.mark.parametrize("kind", list(Interpolation))
def test_trajectory_timed_round_trip(kind):
    commanded = CommandedTrajectory.from_poses(XY, 2.5, kind)
    msg = sp.commanded_timed_to_ros(commanded, 30.0, 5 * NS + 7, "map")
    assert len(msg.points) == 5 and msg.joint_names == ["base_link"]
    acc = np.array([[p.accelerations[0].linear.x, p.accelerations[0].linear.y] for p in msg.points])
    assert np.array_equal(acc, commanded.pose_accelerations_mps2)
    assert np.any(acc != 0) == (kind is Interpolation.CUBIC_SPLINE)
    got = sp.received_trajectory_from_ros(msg, "map")
    assert got.loop.interpolation is kind and got.altitude_m == 30.0 and got.frame_id == "map"
    assert got.loop.start_ns == 5 * NS + 7 and got.loop.slot_s == 2.5 and np.array_equal(got.loop.xy_m, XY)
    t = 5 * NS + 7 + np.arange(0, 13 * NS, NS // 3)
    for a, b in zip(got.loop.state_at(t), commanded.state_at((t - (5 * NS + 7)) / NS)):
        assert np.allclose(a, b, atol=1e-9)


def test_the_planner_s_linear_message_reads_as_linear():
    msg = trajectory_timed_to_ros(XY, 30.0, NS, 2.0, "map")
    got = sp.received_trajectory_from_ros(msg)
    assert got.loop.interpolation is Interpolation.LINEAR and np.array_equal(got.loop.xy_m, XY)


def hand_built(velocities, accelerations, slot_ns=2 * NS):
    msg = MultiDOFJointTrajectory(joint_names=["body"])
    msg.header.frame_id, msg.header.stamp.sec = "odom", 3
    for n, (x, y) in enumerate([(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)]):
        point = MultiDOFJointTrajectoryPoint()
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(n * slot_ns, NS)
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = x, y, 20.0
        tf.rotation = heading_to_ros(0.0)
        point.transforms = [tf]
        vel, acc = Twist(), Twist()
        vel.linear.x, vel.linear.y = velocities[n]
        acc.linear.x, acc.linear.y = accelerations[n]
        point.velocities, point.accelerations = [vel], [acc]
        msg.points.append(point)
    return msg


def test_a_hand_built_spline_and_linear_message():
    # linear: the legs over 2 s: (2, 0), (-2, 2), (0, -2); accelerations 0
    legs = [(2.0, 0.0), (-2.0, 2.0), (0.0, -2.0)]
    got = sp.received_trajectory_from_ros(hand_built(legs, [(0.0, 0.0)] * 3))
    assert got.loop.interpolation is Interpolation.LINEAR and got.loop.start_ns == 3 * NS and got.loop.slot_s == 2.0
    assert np.allclose(got.loop.state_at(3 * NS + NS)[0], [2.0, 0.0])
    # the spline of the same poses, its velocities and accelerations written out by hand from the formulas
    spline = CommandedTrajectory.spline([(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)], 2.0)
    v, a = spline.pose_velocities_mps.tolist(), spline.pose_accelerations_mps2.tolist()
    got = sp.received_trajectory_from_ros(hand_built(v, a))
    assert got.loop.interpolation is Interpolation.CUBIC_SPLINE
    p, vel, acc = got.loop.state_at(3 * NS + 2 * NS)
    assert np.allclose(p, [4.0, 0.0]) and np.allclose(vel, v[1]) and np.allclose(acc, a[1])
    bad = [list(x) for x in a]
    bad[2][0] += 0.5
    with pytest.raises(ValueError, match="point 2: the acceleration is not the spline's"):
        sp.received_trajectory_from_ros(hand_built(v, bad))
    with pytest.raises(ValueError, match="not the leg"):
        sp.received_trajectory_from_ros(hand_built([(1.0, 0.0)] * 3, [(0.0, 0.0)] * 3))
    with pytest.raises(ValueError, match="frame_id is 'odom'"):
        sp.received_trajectory_from_ros(hand_built(legs, [(0.0, 0.0)] * 3), "map")
    with pytest.raises(ValueError, match="at least 4 points"):
        sp.received_trajectory_from_ros(hand_built(legs, [(0.0, 0.0)] * 3), min_points=4)


def test_setpoint_trajectory_round_trip_and_by_hand():
    msg = sp.setpoint_trajectory_to_ros([1.5, -2.0], 25.0, 0.75, [3.0, 4.0], [-0.5, 0.25], "map", 9 * NS + 1)
    assert len(msg.points) == 1 and time_from_ros(msg.header.stamp) == 9 * NS + 1
    state = sp.setpoint_trajectory_from_ros(msg, "map")
    assert state.xy_m.tolist() == [1.5, -2.0] and state.altitude_m == 25.0 and state.yaw_rad == pytest.approx(0.75)
    assert state.velocity_mps.tolist() == [3.0, 4.0] and state.acceleration_mps2.tolist() == [-0.5, 0.25]
    assert state.stamp_ns == 9 * NS + 1
    hand = hand_built([(1.0, 2.0)] * 3, [(0.1, 0.2)] * 3)
    hand.points = hand.points[1:2]
    state = sp.setpoint_trajectory_from_ros(hand)
    assert state.xy_m.tolist() == [4.0, 0.0] and state.velocity_mps.tolist() == [1.0, 2.0]
    assert state.acceleration_mps2.tolist() == [0.1, 0.2] and state.stamp_ns == 3 * NS and state.yaw_rad == 0.0
    hand.points[0].accelerations[0].linear.x = math.nan
    with pytest.raises(ValueError, match="not finite"):
        sp.setpoint_trajectory_from_ros(hand)
    hand.points = []
    with pytest.raises(ValueError, match="one point"):
        sp.setpoint_trajectory_from_ros(hand)
    with pytest.raises(ValueError, match="not finite"):
        sp.setpoint_trajectory_to_ros([math.inf, 0.0], 1.0, 0.0, [0, 0], [0, 0], "map", 1)


def test_server_diagnostics():
    status = sp.stream_status("transfer", "12.000000000", b"\x00", "transfer", "/ts", {"lifecycle_state": "active"})
    values = diagnostic_values(status)
    assert status.name == "trajectory_server: stream" and values["mode"] == "transfer"
    assert values["trajectory_stamp"] == "12.000000000" and values["lifecycle_state"] == "active"
    report = TrackingReport(TrackingLevel.WARN, "outside", 1.5, 2.5, 1.0, (3, 7), 40)
    status = sp.server_tracking_status(report, "/ts")
    assert status.name == "trajectory_server: tracking"
    assert sp.server_tracking_from_ros(status) == report
    with pytest.raises(ValueError, match="not a 'trajectory_server: tracking'"):
        sp.server_tracking_from_ros(DiagnosticStatus(name="planner: tracking"))
