"""The follower with ``vehicle_model: rotorpy`` (CONTRACT section 6): it flies a ``setpoint_trajectory`` stream
published by the test and publishes ``vehicle_pose``; its parameters are checked at start; the default model
never imports RotorPy."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as RosClock
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters.conversions import time_to_ros
from msg_adapters.setpoints import setpoint_trajectory_to_ros
from .rostest_utils import Collector, Spinner, repeat_until, wait_until

pytest.importorskip("rotorpy")

ALT_M = 20.0
SPEED_MPS = 3.0  # the stream moves along +x at this speed from (0, 5) after a 1 s hold


def reference(t_s: float) -> tuple[list[float], list[float], list[float]]:
    """The stream's (position, velocity, acceleration) t seconds after its start: hold 1 s, then 3 m/s along +x."""
    moving = max(t_s - 1.0, 0.0)
    return [SPEED_MPS * moving, 5.0, ALT_M], [SPEED_MPS if t_s > 1.0 else 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]


@pytest.fixture
def world():
    from uav_isac_ros.nodes.follower import FollowerNode

    spinner = Spinner()
    try:
        # simulated time (/clock from the test): the flight advances in lock-step with the test, so a loaded
        # machine slows the test down but does not change what is flown
        follower = spinner.add(FollowerNode(context=spinner.context, parameter_overrides=[
            Parameter("use_sim_time", value=True), Parameter("vehicle_model", value="rotorpy"),
            Parameter("wind_mps", value=[0.0, 0.0]), Parameter("tilt_max_deg", value=45.0), Parameter("rate_hz", value=20.0)]))
        client = spinner.node("rotorpy_stream")
        yield spinner, follower, client
    finally:
        spinner.close()


def stamp_s(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def test_a_rotorpy_follower_flies_a_setpoint_trajectory_stream(world):
    """A 20 Hz stream (hold 1 s at (0, 5), then 3 m/s along +x) in simulated time: the follower's poses hold the
    first setpoint, then follow the moving one within 1 m (drag offset, no integral action) at the altitude."""
    spinner, follower, client = world
    poses = Collector(client, RosPoseStamped, "vehicle_pose", 10)
    pub = client.create_publisher(RosMultiDOFJointTrajectory, "setpoint_trajectory", 10)
    clock = client.create_publisher(RosClock, "/clock", 10)
    wait_until(lambda: pub.get_subscription_count() > 0 and clock.get_subscription_count() > 0 and
               poses.sub.get_publisher_count() > 0, 20.0, "the follower's subscriptions and its vehicle_pose")
    start_s, tick_s = 100.0, 0.05

    def advance(t_s: float) -> None:
        """Set the clock to start + t and send the stream's setpoint of that time."""
        ns = int(round((start_s + t_s) * 1e9))
        clock.publish(RosClock(clock=time_to_ros(ns)))
        p, v, a = reference(t_s)
        pub.publish(setpoint_trajectory_to_ros(p[:2], p[2], 0.0, v[:2], a[:2], "map", ns))

    # the first setpoint and clock, repeated until the follower flies (discovery may drop the first ones)
    repeat_until(lambda: advance(0.0), lambda: follower.rotorpy_vehicle is not None and follower._trajectory_setpoint
                 is not None, 20.0, "the follower's first setpoint_trajectory")
    for k in range(1, 121):  # 6 s in 20 Hz ticks, each waiting for the follower's pose of that tick
        advance(k * tick_s)
        poses.wait_for(lambda m, t=start_s + k * tick_s: stamp_s(m) >= t - 1e-6, 30.0, f"the pose of tick {k}")
    flown = [m for m in poses.messages if stamp_s(m) > start_s]
    held = [m for m in flown if stamp_s(m) - start_s < 0.9]
    moving = [m for m in flown if stamp_s(m) - start_s > 3.0]
    assert held and moving
    assert max(math.hypot(m.pose.position.x, m.pose.position.y - 5.0) for m in held) < 0.05
    errors = [math.hypot(m.pose.position.x - reference(stamp_s(m) - start_s)[0][0], m.pose.position.y - 5.0) for m in moving]
    assert max(errors) < 1.0, errors
    assert max(abs(m.pose.position.z - ALT_M) for m in flown) < 0.3
    state = follower.rotorpy_vehicle.state
    assert abs(state.velocity_mps[0] - SPEED_MPS) < 0.3 and abs(state.velocity_mps[1]) < 0.1
    assert math.degrees(state.tilt_rad) < 45.0


@pytest.mark.parametrize("override", [Parameter("vehicle_model", value="quadratic"),
                                      Parameter("airframe", value="blimp"),
                                      Parameter("tilt_max_deg", value=95.0),
                                      Parameter("wind_mps", value=[1.0, 2.0, 3.0])])
def test_bad_vehicle_parameters_refuse_to_start(override):
    from uav_isac_ros.nodes.follower import FollowerNode

    spinner = Spinner(num_threads=1)
    try:
        overrides = [Parameter("vehicle_model", value="rotorpy"), override]
        # a value outside a declared range is refused by rclpy itself, the others by the node
        with pytest.raises((ValueError, InvalidParameterValueException)):
            FollowerNode(context=spinner.context, parameter_overrides=overrides)
    finally:
        spinner.close()


def test_the_default_model_never_imports_rotorpy():
    code = ("import sys, rclpy; from uav_isac_ros.nodes.follower import FollowerNode; ctx = rclpy.Context(); "
            "rclpy.init(context=ctx); n = FollowerNode(context=ctx); n.destroy_node(); rclpy.try_shutdown(context=ctx); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'rotorpy'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
