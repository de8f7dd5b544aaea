"""The planner's origin parameters and its geo topics (CONTRACT section 5, issue 17), in process.

``origin_lat_deg``, ``origin_lon_deg``, ``origin_alt_m`` (NaN: none; all three or none, checked when
planning), the latched ``trajectory_timed`` (MultiDOFJointTrajectory) and, with an origin, the latched
``origin`` (NavSatFix). The tests share one planner and run in file order: the first sees no origin.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import PolygonInstanceStamped, PoseArray
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from msg_adapters import conversions as cv
from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_from_ros
from uav_isac_ros.geo.origin import ORIGIN_KEYS, Origin
from uav_isac_ros.nodes.base import latched_qos
from uav_isac_ros.nodes.planner import PlannerNode
from uav_isac_ros.scenario import load_scenario

from .rostest_utils import PAPER, ROOT, Collector, Spinner, call, wait_until

PAPER_GEO = ROOT / "config" / "paper_geo.yaml"
PLAN_TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    sc = load_scenario(PAPER)
    origin = load_scenario(PAPER_GEO).origin  # the paper scenario's origin (PX4 SITL's home)
    spinner = Spinner()
    try:
        planner = spinner.add(PlannerNode(context=spinner.context, parameter_overrides=[
            Parameter("max_iterations", value=3),
            # CONTRACT section 5 (faults): no plan kept by an earlier run is restored into this one
            Parameter("restore_plan", value=False),
            Parameter("state_dir", value=str(tmp_path_factory.mktemp("planner_state")))]))
        client = spinner.node("geo_test_client")
        w = SimpleNamespace(
            sc=sc, origin=origin, spinner=spinner, planner=planner, client=client,
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            path=Collector(client, Path, "trajectory", latched_qos()),
            timed=Collector(client, MultiDOFJointTrajectory, "trajectory_timed", latched_qos()),
            fix=Collector(client, NavSatFix, "origin", latched_qos()),
            plan_parameters=Collector(client, ParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos()),
            plan=client.create_client(Trigger, "/planner/plan"),
            params=AsyncParameterClient(client, "/planner"),
        )
        wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.pub_regions.get_subscription_count() >= 1,
                   10.0, "discovery of the planner's subscriptions")
        stamp = client.get_clock().now().nanoseconds
        w.pub_users.publish(cv.users_to_ros(sc.users_m, "map", stamp))
        for msg in cv.region_to_ros(sc.region, "map", stamp):
            w.pub_regions.publish(msg)
        wait_until(lambda: planner.inputs.users is not None and planner.inputs.users.shape == (5, 2) and len(planner.inputs.regions) == 1,
                   10.0, "the planner to take the users and the region")
        yield w
    finally:
        spinner.close()


def set_params(w, **values):
    """Set parameters in one call (atomically); the SetParametersResult."""
    assert w.params.wait_for_services(timeout_sec=10.0)
    future = w.params.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
    return wait_until(lambda: future.done() and future.result(), 10.0, f"setting {sorted(values)}").result


def origin_values(w) -> dict[str, float]:
    return {k: w.planner.get_parameter(k).value for k in ORIGIN_KEYS}


def test_one_origin_parameter_alone_makes_plan_fail_naming_the_missing_key(world):
    w = world
    assert all(math.isnan(v) for v in origin_values(w).values())  # the default: no origin
    assert set_params(w, origin_lat_deg=w.origin.lat_deg).successful  # each value is valid on its own
    res = call(w.plan, Trigger.Request(), 20.0)
    assert not res.success and "'origin_lon_deg'" in res.message and "all three" in res.message, res.message
    assert set_params(w, origin_lon_deg=w.origin.lon_deg).successful
    res = call(w.plan, Trigger.Request(), 20.0)
    assert not res.success and "'origin_alt_m'" in res.message, res.message
    assert w.path.messages == [] and w.timed.messages == [] and w.fix.messages == []  # nothing published


def test_an_out_of_range_origin_is_refused_by_the_parameter_set(world):
    w = world
    for key, value, needle in (("origin_lat_deg", 95.0, "(-90, 90)"), ("origin_lat_deg", -90.0, "pole"),
                               ("origin_lon_deg", 181.0, "[-180, 180]"), ("origin_alt_m", math.inf, "finite")):
        r = set_params(w, **{key: value})
        assert not r.successful and key in r.reason and needle in r.reason, (key, value, r.reason)
    r = set_params(w, origin_lat_deg=47)  # an integer: refused by rclpy's type check (descriptor: double)
    assert not r.successful and "DOUBLE" in r.reason, r.reason
    values = origin_values(w)
    assert values["origin_lat_deg"] == w.origin.lat_deg and values["origin_lon_deg"] == w.origin.lon_deg
    assert math.isnan(values["origin_alt_m"])


def test_plan_publishes_trajectory_timed_and_origin(world):
    w = world
    assert set_params(w, origin_alt_m=w.origin.alt_m).successful
    assert origin_values(w) == {"origin_lat_deg": 47.3977, "origin_lon_deg": 8.5456, "origin_alt_m": 488.0}
    res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
    assert res.success, res.message
    result = w.planner.active_result
    assert result.scenario.origin == w.origin
    path = w.path.wait_for(lambda m: True, 10.0, "the trajectory")
    start_ns = cv.time_from_ros(path.header.stamp)
    timed = w.timed.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == start_ns, 10.0, "the trajectory_timed of the plan")
    fix = w.fix.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == start_ns, 10.0, "the origin of the plan")

    n_slots, slot_s = w.sc.num_slots, result.slot_s
    assert slot_s == 4.0 and len(path.poses) == n_slots
    assert timed.header.stamp == path.header.stamp and timed.header.frame_id == path.header.frame_id == "map"
    assert len(timed.points) == n_slots and len(timed.joint_names) == 1
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    np.testing.assert_array_equal(xy, result.xy_m)
    for n, (point, pose) in enumerate(zip(timed.points, path.poses)):
        assert cv.duration_from_ros(point.time_from_start) == round(n * slot_s * 1e9)  # n * slot, whole ns
        assert cv.duration_from_ros(point.time_from_start) == cv.time_from_ros(pose.header.stamp) - start_ns
        (tf,), (vel,) = point.transforms, point.velocities
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == \
            (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z)
        assert tf.rotation == pose.pose.orientation
        leg = (xy[(n + 1) % n_slots] - xy[n]) / slot_s  # the leg flown during slot n, the loop closing
        assert (vel.linear.x, vel.linear.y, vel.linear.z) == pytest.approx((leg[0], leg[1], 0.0), rel=1e-12, abs=1e-12)
        assert vel.angular.z == 0.0
    speeds = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T) / slot_s
    assert speeds.max() <= w.sc.max_speed_mps * (1 + 1e-9)

    assert (fix.latitude, fix.longitude, fix.altitude) == (47.3977, 8.5456, 488.0)
    assert fix.header.frame_id == "map" and fix.status.status == NavSatStatus.STATUS_FIX
    assert cv.origin_from_ros(fix, "map") == Origin(47.3977, 8.5456, 488.0)
    params = w.plan_parameters.wait_for(lambda m: cv.time_from_ros(m.stamp) == start_ns, 10.0, "the plan_parameters")
    _, values = plan_parameters_from_ros(params)
    assert {k: values[k] for k in ORIGIN_KEYS} == origin_values(w)

    # latched: a subscriber that comes later gets both
    late_timed = Collector(w.client, MultiDOFJointTrajectory, "trajectory_timed", latched_qos())
    late_fix = Collector(w.client, NavSatFix, "origin", latched_qos())
    assert late_timed.wait_for(lambda m: True, 10.0, "the latched trajectory_timed").header.stamp == path.header.stamp
    assert late_fix.wait_for(lambda m: True, 10.0, "the latched origin").latitude == 47.3977
