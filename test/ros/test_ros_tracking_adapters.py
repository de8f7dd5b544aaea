"""``msg_adapters.tracking`` both ways (round trips and messages built by hand) and the follower node in process
(nothing before a setpoint, its parameters validated on set)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.parameter import Parameter

from msg_adapters import tracking as tr
from msg_adapters.conversions import setpoint_to_ros, time_from_ros, vehicle_pose_from_ros
from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingReport
from uav_isac_ros.nodes.base import vehicle_pose_qos
from uav_isac_ros.nodes.follower import FollowerNode

from .rostest_utils import Collector, Spinner, repeat_until, wait_until


def test_setpoint_velocity_round_trip_and_by_hand():
    msg = tr.setpoint_velocity_to_ros([3.5, -1.25], "map", 1_700_000_000_123_456_789)
    assert msg.header.frame_id == "map" and time_from_ros(msg.header.stamp) == 1_700_000_000_123_456_789
    assert (msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z) == (3.5, -1.25, 0.0)
    v, stamp = tr.setpoint_velocity_from_ros(msg, "map")
    assert v.tolist() == [3.5, -1.25] and stamp == 1_700_000_000_123_456_789
    hand = TwistStamped()
    hand.header.frame_id, hand.header.stamp.sec, hand.header.stamp.nanosec = "odom", 7, 5
    hand.twist.linear.x, hand.twist.linear.y = -2.0, 4.0
    v, stamp = tr.setpoint_velocity_from_ros(hand)
    assert v.tolist() == [-2.0, 4.0] and stamp == 7_000_000_005
    with pytest.raises(ValueError, match="frame_id is 'odom'"):
        tr.setpoint_velocity_from_ros(hand, "map")
    hand.twist.linear.y = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        tr.setpoint_velocity_from_ros(hand)
    with pytest.raises(ValueError, match="non-finite"):
        tr.setpoint_velocity_to_ros([math.inf, 0.0], "map", 1)


def test_vehicle_pose_round_trip_through_the_planner_reader():
    msg = tr.vehicle_pose_to_ros([12.5, -3.0], 20.0, 0.5, "map", 42_000_000_001)
    xy, stamp = vehicle_pose_from_ros(msg, "map")
    assert xy.tolist() == [12.5, -3.0] and stamp == 42_000_000_001 and msg.pose.position.z == 20.0
    assert msg.pose.orientation.z == pytest.approx(math.sin(0.25))


@pytest.mark.parametrize("level", [TrackingLevel.OK, TrackingLevel.WARN, TrackingLevel.STALE])
def test_tracking_status_round_trip(level):
    report = TrackingReport(level, "text", 1.25, 3.5, 2.0, (3, 17) if level != TrackingLevel.OK else (), 40)
    status = tr.tracking_status(report, "/flight/planner")
    assert status.name == "planner: tracking" and status.hardware_id == "/flight/planner"
    assert [kv.key for kv in status.values][:4] == list(tr.TRACKING_KEYS)
    assert status.level == bytes([int(level)])
    assert tr.tracking_from_ros(status) == report


def test_a_tracking_status_built_by_hand_is_read():
    values = {"error_m": "0.5", "max_error_m": "nan", "tolerance_m": "2.0", "slots_outside": "4,5"}
    status = DiagnosticStatus(level=b"\x01", name="planner: tracking", message="m",
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    r = tr.tracking_from_ros(status)
    assert r.level == TrackingLevel.WARN and r.slots_outside == (4, 5) and r.error_m == 0.5 and math.isnan(r.max_error_m)
    assert r.poses_judged == 0
    with pytest.raises(ValueError, match="lacks slots_outside"):
        tr.tracking_from_ros(DiagnosticStatus(name="planner: tracking", values=status.values[:3]))
    with pytest.raises(ValueError, match="not a 'planner: tracking' status"):
        tr.tracking_from_ros(DiagnosticStatus(name="planner: default"))


@pytest.fixture
def spinner():
    s = Spinner(num_threads=6)  # 3 threads starved the 50 Hz follower timer here (5 to 10 steps in 1.7 s)
    yield s
    s.close()


def test_the_follower_waits_for_a_setpoint_then_flies_from_it(spinner):
    follower = spinner.add(FollowerNode(context=spinner.context, namespace="/inproc",
                                        parameter_overrides=[Parameter("rate_hz", value=50.0)]))
    client = spinner.node("follower_client")
    pub = client.create_publisher(PoseStamped, "/inproc/setpoint", 10)
    poses = Collector(client, PoseStamped, "/inproc/vehicle_pose", vehicle_pose_qos())
    wait_until(lambda: pub.get_subscription_count() >= 1 and poses.sub.get_publisher_count() >= 1, 10.0, "discovery")
    # half a second at 50 Hz without a setpoint: nothing is published
    with pytest.raises(AssertionError, match="timed out"):
        wait_until(lambda: poses.messages, 0.5, "a pose before any setpoint")
    t = client.get_clock().now().nanoseconds
    pub.publish(setpoint_to_ros([30.0, 40.0], 20.0, 0.0, "map", t))
    first = poses.wait_for(lambda m: True, 5.0, "a pose after the setpoint")
    xy, _ = vehicle_pose_from_ros(first, "map")
    np.testing.assert_allclose(xy, [30.0, 40.0], atol=1e-9)  # it starts at rest on the setpoint
    assert first.pose.position.z == 20.0 and not follower.vehicle.velocity_mps.any()


def test_the_follower_refuses_bad_parameters(spinner):
    follower = spinner.add(FollowerNode(context=spinner.context, namespace="/inproc2"))
    for name, value, why in (("bandwidth_hz", 0.0, "bandwidth_hz must be a finite number > 0"),
                             ("noise_std_m", -0.1, "noise_std_m"),  # the descriptor's range refuses it first
                             ("max_acceleration_mps2", 5, "expected 'Type.DOUBLE'"),  # a double parameter: rclpy refuses an int
                             ("rate_hz", math.inf, "rate_hz must be a finite number > 0")):
        result = follower.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and why in result.reason, (name, result.reason)
    assert follower.set_parameters([Parameter("noise_std_m", value=0.5)])[0].successful
    assert follower.vehicle.noise_std_m == 0.5
    assert not follower.set_parameters([Parameter("random_seed", value=3)])[0].successful  # read-only


def test_the_follower_holds_the_last_setpoint_when_the_stream_stops(spinner):
    spinner.add(FollowerNode(context=spinner.context, namespace="/inproc3",
                                        parameter_overrides=[Parameter("rate_hz", value=50.0)]))
    client = spinner.node("follower_client3")
    pub = client.create_publisher(PoseStamped, "/inproc3/setpoint", 10)
    pub_v = client.create_publisher(TwistStamped, "/inproc3/setpoint_velocity", 10)
    poses = Collector(client, PoseStamped, "/inproc3/vehicle_pose", vehicle_pose_qos())
    wait_until(lambda: pub.get_subscription_count() >= 1 and pub_v.get_subscription_count() >= 1
               and poses.sub.get_publisher_count() >= 1, 10.0, "discovery")
    sent = []

    def send():  # one setpoint moving at 5 m/s, stamped now (sent again until the vehicle moves: on a loaded machine
        # the follower's first steps can come after the setpoint's 1 s, when it is held without its feed-forward)
        t = client.get_clock().now().nanoseconds
        sent.append(t)
        pub_v.publish(tr.setpoint_velocity_to_ros([5.0, 0.0], "map", t))
        pub.publish(setpoint_to_ros([0.0, 0.0], 20.0, 0.0, "map", t))
    # first it flies along the feed-forward, then (1 s after the last setpoint) holds the setpoint: it comes back
    repeat_until(send, lambda: any(vehicle_pose_from_ros(m)[0][0] > 1.0 for m in poses.messages), 15.0,
                 "the vehicle moving along the feed-forward", every_s=1.5)
    t = sent[-1]
    last = poses.wait_for(lambda m: time_from_ros(m.header.stamp) > t + 5 * 10**9, 10.0, "5 s of flight")
    xy, _ = vehicle_pose_from_ros(last, "map")
    # back near the setpoint (the saturated response still swings about it); flying on would be 25 m away
    assert np.linalg.norm(xy) < 2.0, xy


@pytest.mark.parametrize("model", ["second_order", "rotorpy"])
def test_with_initial_pose_the_follower_publishes_before_a_setpoint_and_flies_from_there(spinner, model):
    """``initial_pose``: poses at ``initial_position_m`` before any setpoint (so a trajectory server starts with a
    transfer), and the first setpoint, 50 m away, is flown from there (no jump onto it)."""
    if model == "rotorpy":
        pytest.importorskip("rotorpy")
    ns = f"/inproc_initial_{model}"
    spinner.add(FollowerNode(context=spinner.context, namespace=ns, parameter_overrides=[
        Parameter("rate_hz", value=50.0), Parameter("vehicle_model", value=model),
        Parameter("initial_pose", value=True), Parameter("initial_position_m", value=[5.0, -3.0, 20.0])]))
    client = spinner.node(f"follower_client_initial_{model}")
    poses = Collector(client, PoseStamped, f"{ns}/vehicle_pose", vehicle_pose_qos())
    if model == "rotorpy":
        from msg_adapters.setpoints import setpoint_trajectory_to_ros
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        pub = client.create_publisher(MultiDOFJointTrajectory, f"{ns}/setpoint_trajectory", 10)

        def send(xy, t):
            pub.publish(setpoint_trajectory_to_ros(np.asarray(xy, float), 20.0, 0.0, np.zeros(2), np.zeros(2), "map", t))
    else:
        pub = client.create_publisher(PoseStamped, f"{ns}/setpoint", 10)

        def send(xy, t):
            pub.publish(setpoint_to_ros(xy, 20.0, 0.0, "map", t))
    wait_until(lambda: pub.get_subscription_count() >= 1 and poses.sub.get_publisher_count() >= 1, 10.0, "discovery")
    before = poses.wait_for(lambda m: True, 5.0, "a pose before any setpoint")
    xy, _ = vehicle_pose_from_ros(before, "map")
    np.testing.assert_allclose(xy, [5.0, -3.0], atol=1e-3)
    assert before.pose.position.z == pytest.approx(20.0, abs=1e-3)
    t = client.get_clock().now().nanoseconds
    send([55.0, -3.0], t)
    after = poses.wait_for(lambda m: time_from_ros(m.header.stamp) > t + 50_000_000, 5.0, "a pose after the setpoint")
    xy_after, _ = vehicle_pose_from_ros(after, "map")
    assert np.linalg.norm(xy_after - [5.0, -3.0]) < 5.0  # flown from the initial position, not put on the setpoint
    later = poses.wait_for(lambda m: vehicle_pose_from_ros(m, "map")[0][0] > 10.0, 10.0, "the vehicle moving to it")
    assert abs(vehicle_pose_from_ros(later, "map")[0][1] + 3.0) < 2.0
