"""The flight topics across processes (CONTRACT sections 5 and 6): ``planner``, ``trajectory_server`` and ``follower``
as separate processes.

The server streams the planner's trajectory: ``setpoint_velocity`` arrives with the stamps of ``setpoint`` and is the
leg velocity of the published Path; the follower publishes ``vehicle_pose`` on the setpoint; the server's
``trajectory_server: tracking`` (section 5's ``planner: tracking`` keys, section 6) goes OK, then WARN when a test
publisher sends poses far off (the follower stopped), STALE when poses stop; poses in another frame or with NaN are
dropped with a warning and never crash the server. Tests run in file order and share the
processes (the module's own ROS domain from ``conftest.py``, discovery on this machine).
"""
from __future__ import annotations

import sys
from pathlib import Path as FilePath
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped, PoseArray, PoseStamped, TwistStamped
from nav_msgs.msg import Path
from std_srvs.srv import Trigger

from msg_adapters import conversions as cv
from msg_adapters import tracking as tr
from msg_adapters.setpoints import SERVER_TRACKING_STATUS, server_tracking_from_ros
from uav_isac_ros.flight.tracking_monitor import TrackingLevel
from uav_isac_ros.model.loop import NS_PER_S, leg_velocities_mps, slots_at
from uav_isac_ros.nodes.base import latched_qos, vehicle_pose_qos
from uav_isac_ros.scenario import load_scenario

from .rostest_utils import (BIN, PAPER, PARAMS, Collector, NodeProcess, Spinner, call, console_script, repeat_until,
                            wait_until)

NS = "/flight"
# eps the plan is planned and proven for (the planner plans at eps: the paper scenario at 15 m is infeasible), above
# the follower's slot-time error: 1 Hz with feed-forward, no noise, 2.0 m at most over the first period with the
# start from rest (bench_follower.py's dynamics; docs/flight.md "Choosing eps from the measured tracking error")
TOLERANCE_M = 3.0
# the continuous error |q(t) - p(t)|: up to ~10 m between the slot times, where a 5 m/s^2 vehicle swings out of the
# loop's sharpest corners (bench_follower.py's max column)
CONTINUOUS_ERROR_BOUND_M = 15.0
ROS_ARGS = ["--ros-args", "--params-file", str(PARAMS), "-r", f"__ns:={NS}"]


def follower_process(logs) -> NodeProcess:
    """The follower console script; a venv installed before the follower existed lacks it: then the same entry
    point through this Python."""
    args = ROS_ARGS + ["-p", "bandwidth_hz:=1.0", "-p", "max_acceleration_mps2:=5.0"]
    if (BIN / "follower").exists():
        return NodeProcess("follower", args, logs)
    code = "import sys; from uav_isac_ros.nodes.launch import follower; sys.exit(follower())"
    return NodeProcess("follower", ["-c", code, *args], logs, exe=FilePath(sys.executable))


@pytest.fixture(scope="module")
def procs(tmp_path_factory):
    logs = tmp_path_factory.mktemp("nodes")
    planner = NodeProcess("planner", ROS_ARGS + ["-p", "max_iterations:=4", "-p", f"tracking_tolerance_m:={TOLERANCE_M}"],
                          logs)
    server = NodeProcess("trajectory_server", ROS_ARGS, logs, exe=console_script("trajectory_server", logs))
    follower = follower_process(logs)
    p = SimpleNamespace(planner=planner, server=server, follower=follower)
    try:
        planner.wait_for_log("planner ready", 60.0)
        server.wait_for_log("trajectory_server ready", 60.0)
        follower.wait_for_log("follower ready", 60.0)
        yield p
    finally:
        follower.stop()
        server.stop()
        planner.stop()


@pytest.fixture(scope="module")
def world(procs):
    spinner = Spinner()
    try:
        client = spinner.node("tracking_client", namespace=NS)
        w = SimpleNamespace(
            procs=procs, client=client, sc=load_scenario(PAPER),
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            pub_pose=client.create_publisher(PoseStamped, "vehicle_pose", 10),
            path=Collector(client, Path, "trajectory", latched_qos()),
            setpoint=Collector(client, PoseStamped, "setpoint", 100),
            velocity=Collector(client, TwistStamped, "setpoint_velocity", 100),
            pose=Collector(client, PoseStamped, "vehicle_pose", vehicle_pose_qos()),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 200),
            plan=client.create_client(Trigger, "planner/plan"),
        )
        wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.pub_regions.get_subscription_count() >= 1
                   and w.pub_pose.get_subscription_count() >= 1 and w.plan.service_is_ready(), 30.0,
                   "discovery of the planner and the trajectory server")
        w.pub_users.publish(cv.users_to_ros(w.sc.users_m, "map", now_ns(w)))
        for m in cv.region_to_ros(w.sc.region, "map", now_ns(w)):
            w.pub_regions.publish(m)

        def attempt():
            res = call(w.plan, Trigger.Request(), 60.0)
            return res if not res.message.startswith(("no users", "no region")) else None
        res = wait_until(attempt, 60.0, "the planner to receive users and regions", poll_s=0.2)
        assert res.success, res.message
        w.traj = cv.path_from_ros(w.path.wait_for(lambda m: True, 10.0, "the trajectory"), "map")
        yield w
    finally:
        spinner.close()


def now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def tracking_reports(w) -> list:
    return [server_tracking_from_ros(s) for m in w.diag.messages for s in m.status if s.name == SERVER_TRACKING_STATUS]


def wait_for_report(w, predicate, timeout_s: float, what: str):
    def find():
        reports = [r for r in tracking_reports(w) if predicate(r)]
        return reports[-1] if reports else None
    return wait_until(find, timeout_s, what)


def test_setpoint_velocity_has_the_setpoint_stamps_and_is_the_leg_velocity(world):
    w = world
    w.setpoint.clear()
    w.velocity.clear()
    wait_until(lambda: len(w.velocity.messages) >= 15 and len(w.setpoint.messages) >= 15, 10.0, "15 setpoints and velocities")
    setpoints = {cv.time_from_ros(m.header.stamp): m for m in w.setpoint.messages}
    velocities = {cv.time_from_ros(m.header.stamp): m for m in w.velocity.messages}
    common = sorted(set(setpoints) & set(velocities))
    # the two topics are published together, so all but the first or last few (in flight at clear/read) pair up
    assert len(common) >= 12 and len(common) >= min(len(setpoints), len(velocities)) - 2, (len(setpoints), len(velocities))
    legs = leg_velocities_mps(w.traj.xy_m, w.traj.slot_s)
    stamps = np.array(common, np.int64)
    slots = slots_at(stamps, w.traj.start_ns, w.traj.slot_s, w.traj.num_slots, w.traj.pose_offsets_ns)
    for t, n in zip(common, slots):
        v, stamp = tr.setpoint_velocity_from_ros(velocities[t], "map")
        assert stamp == t and setpoints[t].header.frame_id == "map"
        np.testing.assert_allclose(v, legs[n], rtol=0, atol=1e-9)
    assert np.abs(legs).max() > 0  # the loop moves: the check above compares real velocities


def test_the_follower_publishes_vehicle_pose_on_the_setpoint(world):
    w = world
    w.pose.clear()
    wait_until(lambda: len(w.pose.messages) >= 20, 10.0, "20 vehicle poses")
    poses = w.pose.messages
    stamps = np.array([cv.time_from_ros(m.header.stamp) for m in poses], np.int64)
    xy = np.array([[m.pose.position.x, m.pose.position.y] for m in poses])
    assert all(m.header.frame_id == "map" and m.pose.position.z == pytest.approx(20.0) for m in poses)
    assert np.all(np.diff(stamps) > 0) and abs(int(stamps[-1]) - now_ns(w)) < 2 * NS_PER_S  # stamped now
    rate_hz = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / NS_PER_S)
    assert 10.0 < rate_hz < 30.0, rate_hz  # rate_hz 20
    errors = np.hypot(*(xy - w.traj.loop().position_at(stamps)).T)
    assert errors.max() < CONTINUOUS_ERROR_BOUND_M, errors.max()  # within the ~10 m of the sharp corners


def test_the_tracking_status_is_ok_while_the_follower_flies(world):
    w = world
    w.diag.clear()
    r = wait_for_report(w, lambda r: r.poses_judged > 0, 10.0, "a tracking status with judged poses")
    assert r.level == TrackingLevel.OK, r.message
    assert r.tolerance_m == TOLERANCE_M and r.slots_outside == ()
    assert 0.0 <= r.error_m <= r.max_error_m < CONTINUOUS_ERROR_BOUND_M, r
    assert r.message.startswith("within the tolerance")


def test_poses_far_off_make_it_warn_naming_the_slots(world):
    w = world
    assert w.procs.follower.stop() == 0, w.procs.follower.text()[-2000:]
    assert "Traceback" not in w.procs.follower.text()
    loop = w.traj.loop()
    w.diag.clear()

    def send_far():
        t = now_ns(w)
        xy = loop.position_at(t) + np.array([TOLERANCE_M + 10.0, 0.0])
        w.pub_pose.publish(tr.vehicle_pose_to_ros(xy, 20.0, 0.0, "map", t))
    # far poses at 20 Hz until a slot time passed with them (a slot is 4 s)
    r = repeat_until(send_far, lambda: next((r for r in tracking_reports(w) if r.level == TrackingLevel.WARN), None),
                     3 * w.traj.slot_s, "a WARN tracking status", every_s=0.05)
    assert r.message.startswith("the guarantee does not cover slots") and r.slots_outside, r.message
    assert r.error_m == pytest.approx(TOLERANCE_M + 10.0, abs=0.5) and r.max_error_m >= r.error_m
    assert "tracking: the guarantee does not cover slots" in w.procs.server.text()


def test_bad_poses_are_dropped_with_a_warning_and_poses_that_stop_go_stale(world):
    w = world
    w.diag.clear()
    xy = w.traj.loop().position_at(now_ns(w))
    other = tr.vehicle_pose_to_ros(xy, 20.0, 0.0, "odom", now_ns(w))
    nan = tr.vehicle_pose_to_ros([float("nan"), 0.0], 20.0, 0.0, "map", now_ns(w))
    for msg in (other, nan):
        repeat_until(lambda m=msg: w.pub_pose.publish(m), lambda: "dropped a vehicle_pose message" in
                     w.procs.server.text(), 10.0, "the warning of a dropped pose", every_s=0.2)
    log = w.procs.server.text()
    assert "vehicle_pose: header.frame_id is 'odom', expected 'map'" in log
    # the NaN pose's warning is throttled behind the frame's (every 5 s): it comes on a later send
    wait_until(lambda: (w.pub_pose.publish(nan), "vehicle_pose: position has a non-finite coordinate" in
                        w.procs.server.text())[1], 15.0, "the warning of a NaN pose", poll_s=0.5)
    # dropped poses are no poses: the status goes stale (level 3) a second after the last good one
    r = wait_for_report(w, lambda r: r.level == TrackingLevel.STALE, 10.0, "a STALE tracking status")
    assert r.message.startswith("no vehicle_pose for") and r.slots_outside  # still says which slots left their disc
    arr = next(m for m in reversed(w.diag.messages) for s in m.status if s.name == SERVER_TRACKING_STATUS)
    assert next(s for s in arr.status if s.name == SERVER_TRACKING_STATUS).level == b"\x03"
    assert w.procs.server.alive() and "Traceback" not in w.procs.server.text()


def test_the_server_and_the_planner_stop_cleanly(world):
    # the follower appears at the first setpoint: no pose before it, so the stream started on the loop and said so
    assert "[WARN]" in world.procs.server.text() and "the stream starts ON THE LOOP" in world.procs.server.text()
    for proc in (world.procs.server, world.procs.planner):
        assert proc.stop() == 0, proc.text()[-3000:]
        assert "Traceback" not in proc.text()
