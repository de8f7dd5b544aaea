"""msg_adapters for geo-referenced plans without a node (CONTRACT section 5): ``trajectory_timed``
(MultiDOFJointTrajectory) and ``origin`` (NavSatFix), each both ways: a round trip and a message
built by hand from plain numbers."""
from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist, Vector3
from sensor_msgs.msg import NavSatFix, NavSatStatus
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from msg_adapters import conversions as cv
from uav_isac_ros.geo import Origin

SQUARE_M = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
START_NS = 1_700_000_000_000_000_000


def test_trajectory_timed_carries_poses_headings_leg_velocities_and_slot_times():
    slot_s = 4.0 / 3.0  # not a whole number of nanoseconds
    msg = cv.trajectory_timed_to_ros(SQUARE_M, 20.0, START_NS, slot_s, "map")
    assert msg.header.frame_id == "map" and cv.time_from_ros(msg.header.stamp) == START_NS
    assert list(msg.joint_names) == [cv.TRAJECTORY_JOINT] and len(msg.points) == 4
    p1 = msg.points[1]
    assert (p1.transforms[0].translation.x, p1.transforms[0].translation.y, p1.transforms[0].translation.z) == (10.0, 0.0, 20.0)
    assert cv.heading_from_ros(p1.transforms[0].rotation) == pytest.approx(math.pi / 2)  # toward (10, 10): north
    assert (p1.velocities[0].linear.x, p1.velocities[0].linear.y) == pytest.approx((0.0, 10.0 / slot_s))
    assert [cv.duration_from_ros(p.time_from_start) for p in msg.points] == [round(n * slot_s * 1e9) for n in range(4)]
    # the last leg closes the loop: velocity from pose 3 back to pose 0
    assert (msg.points[3].velocities[0].linear.x, msg.points[3].velocities[0].linear.y) == pytest.approx((0.0, -10.0 / slot_s))
    back = cv.trajectory_timed_from_ros(msg, frame_id="map")
    np.testing.assert_array_equal(back.xy_m, SQUARE_M)
    assert back.altitude_m == 20.0 and back.start_ns == START_NS and back.slot_s == pytest.approx(slot_s, rel=1e-12)
    np.testing.assert_allclose(back.velocities_mps, cv.leg_velocities_mps(SQUARE_M, slot_s), rtol=1e-12)
    np.testing.assert_allclose(back.headings_rad, cv.trajectory_headings(SQUARE_M), atol=1e-12)


def _point(x, y, vx, vy, t_ns, yaw=0.0):
    return MultiDOFJointTrajectoryPoint(
        transforms=[Transform(translation=Vector3(x=x, y=y, z=15.0), rotation=cv.heading_to_ros(yaw))],
        velocities=[Twist(linear=Vector3(x=vx, y=vy, z=0.0))], time_from_start=Duration(sec=t_ns // 10**9, nanosec=t_ns % 10**9))


def test_trajectory_timed_from_a_hand_built_message_and_its_refusals():
    # a 3-pose triangle, slot 2 s, built from plain numbers
    pts = [_point(0.0, 0.0, 3.0, 0.0, 0), _point(6.0, 0.0, -3.0, 2.0, 2 * 10**9), _point(0.0, 4.0, 0.0, -2.0, 4 * 10**9)]
    msg = MultiDOFJointTrajectory(joint_names=["uav"], points=pts)
    msg.header.frame_id = "map"
    got = cv.trajectory_timed_from_ros(msg)
    assert got.slot_s == 2.0 and got.altitude_m == 15.0
    np.testing.assert_array_equal(got.velocities_mps, [[3.0, 0.0], [-3.0, 2.0], [0.0, -2.0]])
    with pytest.raises(ValueError, match="frame_id is 'map', expected 'odom'"):
        cv.trajectory_timed_from_ros(msg, frame_id="odom")
    wrong_velocity = MultiDOFJointTrajectory(joint_names=["uav"], points=[pts[0], _point(6.0, 0.0, 1.0, 1.0, 2 * 10**9), pts[2]])
    with pytest.raises(ValueError, match="point 1: velocity is not the leg"):
        cv.trajectory_timed_from_ros(wrong_velocity)
    uneven = MultiDOFJointTrajectory(joint_names=["uav"], points=[pts[0], _point(6.0, 0.0, -3.0, 2.0, 3 * 10**9), pts[2]])
    with pytest.raises(ValueError, match="point 1 is not at n \\* slot"):
        cv.trajectory_timed_from_ros(uneven)
    with pytest.raises(ValueError, match="exactly one joint"):
        cv.trajectory_timed_from_ros(MultiDOFJointTrajectory(joint_names=["a", "b"], points=pts))
    with pytest.raises(ValueError, match="finite number > 0"):
        cv.trajectory_timed_to_ros(SQUARE_M, 20.0, 0, 0.0, "map")


def test_origin_round_trip_and_by_hand():
    origin = Origin(47.3977, 8.5456, 488.0)
    msg = cv.origin_to_ros(origin, "map", START_NS)
    assert (msg.latitude, msg.longitude, msg.altitude) == (47.3977, 8.5456, 488.0)
    assert msg.status.status == NavSatStatus.STATUS_FIX and msg.header.frame_id == "map"
    assert msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_UNKNOWN
    assert cv.origin_from_ros(msg, frame_id="map") == origin
    by_hand = NavSatFix(latitude=-33.5, longitude=151.25, altitude=12.0)
    by_hand.status.status = NavSatStatus.STATUS_GBAS_FIX
    assert cv.origin_from_ros(by_hand) == Origin(-33.5, 151.25, 12.0)
    no_fix = NavSatFix(latitude=1.0, longitude=2.0, altitude=3.0)
    no_fix.status.status = NavSatStatus.STATUS_NO_FIX
    with pytest.raises(ValueError, match="no fix"):
        cv.origin_from_ros(no_fix)
    pole = NavSatFix(latitude=90.0, longitude=0.0, altitude=0.0)
    pole.status.status = NavSatStatus.STATUS_FIX
    with pytest.raises(ValueError, match="lat_deg must be in"):
        cv.origin_from_ros(pole)
