"""The trajectory server across processes (CONTRACT section 6): transfer from a vehicle 200 m off the loop, hold,
resume, a new trajectory at its stamp, and continuity through a planner ``kill -9``.

The server runs as its own process; this test plays the planner (latched ``trajectory_timed`` and
``plan_parameters``) and the vehicle (``vehicle_pose``) for the first tests, then a real planner process is
started beside it and killed. Tests run in file order and share the processes (the module's own ROS domain).
"""
from __future__ import annotations

import signal
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped, PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.msg import ParameterEvent
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from msg_adapters import conversions as cv
from msg_adapters import setpoints as sp
from msg_adapters.diagnostics import diagnostic_values
from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_to_ros
from msg_adapters.tracking import vehicle_pose_to_ros
from uav_isac_ros.model.commanded import CommandedTrajectory
from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.nodes.base import latched_qos
from uav_isac_ros.scenario import load_scenario

from .rostest_utils import BIN, PAPER, PARAMS, Collector, NodeProcess, Spinner, call, console_script, wait_until

NS = "/serve"
ROS_ARGS = ["--ros-args", "--params-file", str(PARAMS), "-r", f"__ns:={NS}"]
V_MPS, A_MPS2 = 25.0, 6.0  # the hand-made plan's limits
ALTITUDE_M = 30.0
MAX_GAP_S = 0.45  # between two setpoints at 10 Hz: below PX4's 0.5 s OFFBOARD timeout (the server's
# SETPOINT_GAP_WARN_S). Gaps of 0.6 to 2.4 s around a planner's kill or restart (1 CI run in 5) were the executor
# thread spinning in Fast DDS' wait, which the QoS event handlers set off, and starving the stream thread of the GIL
# (nodes.base.QuietEvents); without the handlers 28 kills and restarts in a row kept every gap at 0.10 s
VEHICLE_START_M = (250.0, 0.0)  # 200 m outside the circle of 50 m the first trajectory flies


def circle(radius_m: float, center=(0.0, 0.0), n: int = 20) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[center[0] + radius_m * np.cos(th), center[1] + radius_m * np.sin(th)]


class Vehicle:
    """A perfect vehicle: it publishes ``vehicle_pose`` at 20 Hz, at ``start_xy_m`` until the first setpoint, then at
    the last setpoint received (the tracking monitor sees a vehicle on the commanded path)."""

    def __init__(self, node, start_xy_m):
        self.node, self.xy_m, self.sent = node, np.asarray(start_xy_m, float), 0
        self.pub = node.create_publisher(PoseStamped, "vehicle_pose", 10)
        node.create_subscription(PoseStamped, "setpoint", self._on_setpoint, 10)
        node.create_timer(0.05, self._tick)

    def _on_setpoint(self, msg) -> None:
        self.xy_m = np.asarray(cv.setpoint_from_ros(msg)[0], float)

    def _tick(self) -> None:
        self.pub.publish(vehicle_pose_to_ros(self.xy_m, ALTITUDE_M, 0.0, "map", self.node.get_clock().now().nanoseconds))
        self.sent += 1


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    logs = tmp_path_factory.mktemp("nodes")
    server = NodeProcess("trajectory_server", ROS_ARGS, logs, exe=console_script("trajectory_server", logs))
    spinner = Spinner()
    w = SimpleNamespace(planner=None)
    try:
        server.wait_for_log("trajectory_server ready", 60.0)
        client = spinner.node("server_client", namespace=NS)
        vehicle_node = spinner.node("vehicle", namespace=NS)
        w = SimpleNamespace(
            server=server, client=client, logs=logs, planner=None,  # the planner of the kill test
            pub_timed=client.create_publisher(MultiDOFJointTrajectory, "trajectory_timed", latched_qos()),
            pub_params=client.create_publisher(ParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos()),
            vehicle=Vehicle(vehicle_node, VEHICLE_START_M),
            setpoint=Collector(client, PoseStamped, "setpoint", 100),
            velocity=Collector(client, TwistStamped, "setpoint_velocity", 100),
            traj=Collector(client, MultiDOFJointTrajectory, "setpoint_trajectory", 100),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 200),
            hold=client.create_client(Trigger, "trajectory_server/hold"),
            resume=client.create_client(Trigger, "trajectory_server/resume"),
        )
        wait_until(lambda: w.pub_timed.get_subscription_count() >= 1 and w.vehicle.pub.get_subscription_count() >= 1
                   and w.pub_params.get_subscription_count() >= 1 and w.hold.service_is_ready()
                   and w.resume.service_is_ready(), 30.0, "discovery of the trajectory server")
        yield w
    finally:
        spinner.close()
        if w.planner is not None:
            w.planner.stop()
        server.stop()


def now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def publish_plan(w, xy_m: np.ndarray, start_ns: int, slot_s: float = 2.0) -> Loop:
    w.pub_params.publish(plan_parameters_to_ros({"max_speed_mps": V_MPS, "max_acceleration_mps2": A_MPS2,
                                                 "tracking_tolerance_m": 3.0}, "/test_planner", start_ns))
    commanded = CommandedTrajectory.spline(xy_m, slot_s)
    w.pub_timed.publish(sp.commanded_timed_to_ros(commanded, ALTITUDE_M, start_ns, "map"))
    return Loop(commanded.xy_m, start_ns, slot_s, commanded.interpolation, commanded.pose_velocities_mps)


def states(w, since_ns: int = 0) -> list:
    out = [sp.setpoint_trajectory_from_ros(m, "map") for m in w.traj.messages]
    return sorted((s for s in out if s.stamp_ns >= since_ns), key=lambda s: s.stamp_ns)


def stream_values(w, predicate) -> list[dict]:
    return [diagnostic_values(s) for m in w.diag.messages for s in m.status
            if s.name == sp.STREAM_STATUS and predicate(diagnostic_values(s))]


def check_limits_observed(seq, V: float, A: float) -> None:
    """Every setpoint's commanded speed and acceleration within the limits, and the positions and velocities
    consistent with them between setpoints (the curve, not only the carried derivatives)."""
    v = np.array([s.velocity_mps for s in seq])
    a = np.array([s.acceleration_mps2 for s in seq])
    p = np.array([s.xy_m for s in seq])
    assert np.linalg.norm(v, axis=1).max() <= V and np.linalg.norm(a, axis=1).max() <= A
    dt = np.diff(np.array([s.stamp_ns for s in seq], np.int64)) / NS_PER_S  # (differences first: ns are exact)
    dp, dv = np.linalg.norm(np.diff(p, axis=0), axis=1), np.linalg.norm(np.diff(v, axis=0), axis=1)
    assert np.all(dp <= V * dt * (1 + 1e-6) + 1e-6), (np.max(dp / dt), np.argmax(dp / dt), len(dt))
    assert np.all(dv <= A * dt * (1 + 1e-6) + 1e-6), (np.max(dv / dt), np.argmax(dv / dt), len(dt))


def test_transfer_from_a_vehicle_200_m_off_the_loop(world):
    w = world
    vehicle = np.array(VEHICLE_START_M)
    sent = w.vehicle.sent
    wait_until(lambda: w.vehicle.sent >= sent + 10, 10.0, "half a second of vehicle poses")  # (best effort: some)
    w.loop = publish_plan(w, circle(50.0), now_ns(w))
    first = w.traj.wait_for(lambda m: True, 10.0, "the first setpoint_trajectory")
    first = sp.setpoint_trajectory_from_ros(first, "map")
    assert np.linalg.norm(first.xy_m - vehicle) <= 0.5 and first.altitude_m == ALTITUDE_M
    assert "transfer from the vehicle's position onto the loop" in w.server.text()
    # trajectory_timed and plan_parameters are two latched topics: their order is not given, and a trajectory that
    # comes first streams at the fallback limits until its plan_parameters arrive (then the server gives it them)
    info = wait_until(lambda: stream_values(w, lambda v: v["mode"] == "transfer"
                                                 and float(v.get("max_speed_mps", "nan")) == V_MPS),
                      5.0, "the transfer's status with the plan's limits")[-1]
    assert float(info["transfer_speed_bound_mps"]) <= V_MPS
    assert float(info["transfer_acceleration_bound_mps2"]) <= A_MPS2
    assert float(info["max_speed_mps"]) == V_MPS and float(info["max_acceleration_mps2"]) == A_MPS2
    join_ns = int(info["transfer_join"].replace(".", ""))
    wait_until(lambda: states(w) and states(w)[-1].stamp_ns > join_ns + 2 * NS_PER_S, 60.0, "the join with the loop")
    seq = states(w, first.stamp_ns)
    check_limits_observed([s for s in seq if s.stamp_ns <= join_ns], V_MPS, A_MPS2)
    on_loop = [s for s in seq if s.stamp_ns >= join_ns]
    for s in on_loop:  # on the loop after the join: its position and velocity
        p, v, a = w.loop.state_at(s.stamp_ns)
        assert np.allclose(s.xy_m, p, atol=1e-6) and np.allclose(s.velocity_mps, v, atol=1e-6)
    check_limits_observed(seq, V_MPS, A_MPS2)  # across the join too: matching position and velocity there
    assert stream_values(w, lambda v: v["mode"] == "loop") or wait_until(
        lambda: stream_values(w, lambda v: v["mode"] == "loop"), 3.0, "mode loop")
    # setpoint, setpoint_velocity and setpoint_trajectory carry the same stamps and the same state
    by_stamp = {s.stamp_ns: s for s in seq}
    poses = {cv.time_from_ros(m.header.stamp): cv.setpoint_from_ros(m) for m in w.setpoint.messages}
    common = sorted(set(poses) & set(by_stamp))
    assert len(common) >= len(seq) - 3
    for t in common:
        assert np.allclose(poses[t][0], by_stamp[t].xy_m) and poses[t][1] == ALTITUDE_M


def test_hold_stops_within_the_acceleration_limit_and_resume_returns_to_the_loop(world):
    w = world
    w.traj.clear()
    w.diag.clear()
    asked = now_ns(w)
    res = call(w.hold, Trigger.Request(), 10.0)
    answered = now_ns(w)  # the hold began between asked and answered
    assert res.success, res.message
    stop_s = V_MPS / A_MPS2 + 1.0
    wait_until(lambda: states(w) and states(w)[-1].stamp_ns > asked + int(stop_s * NS_PER_S), stop_s + 10.0, "the stop")
    seq = states(w, asked)
    check_limits_observed(seq, V_MPS, A_MPS2)  # the loop, the deceleration and the stop: within V and A
    speeds = np.array([np.linalg.norm(s.velocity_mps) for s in seq])
    after = speeds[[s.stamp_ns >= answered for s in seq]]
    assert after[-1] == 0.0 and np.all(np.diff(after) <= 1e-9)  # down to 0 and never up again
    stopped = np.flatnonzero(speeds == 0.0)[0]
    # the commanded speed falls at A: it reaches 0 within |v(asked)| / A of the hold (one setpoint period of slack)
    assert (seq[stopped].stamp_ns - answered) / NS_PER_S <= speeds[0] / A_MPS2 + 0.15, (speeds[0], stopped)
    held = np.array([s.xy_m for s in seq[stopped:]])
    assert np.ptp(held, axis=0).max() == 0.0  # holding one position, streaming on
    wait_until(lambda: stream_values(w, lambda v: v["mode"] == "hold"), 3.0, "mode hold")
    # resume: a transfer back onto the loop (from the vehicle's fresh pose, or the held position)
    w.traj.clear()
    w.diag.clear()
    resumed = now_ns(w)
    res = call(w.resume, Trigger.Request(), 10.0)
    assert res.success, res.message
    assert not call(w.resume, Trigger.Request(), 10.0).success  # not holding any more
    info = wait_until(lambda: stream_values(w, lambda v: v["mode"] == "transfer" and v.get("transfer_join")), 5.0,
                      "the resume's transfer")[-1]
    join_ns = int(info["transfer_join"].replace(".", ""))
    assert join_ns > resumed
    wait_until(lambda: states(w) and states(w)[-1].stamp_ns > join_ns + NS_PER_S, 60.0, "the loop again")
    seq = states(w)
    check_limits_observed(seq, V_MPS, A_MPS2)
    last = seq[-1]
    assert np.allclose(last.xy_m, w.loop.state_at(last.stamp_ns)[0], atol=1e-6)


def test_a_new_trajectory_takes_over_at_its_stamp(world):
    w = world
    switch_ns = now_ns(w) + 3 * NS_PER_S
    new = publish_plan(w, circle(45.0, center=(5.0, 0.0)), switch_ns)
    w.traj.clear()
    wait_until(lambda: states(w) and states(w)[-1].stamp_ns > switch_ns + NS_PER_S, 10.0, "setpoints past the switch")
    seq = states(w)
    before = [s for s in seq if s.stamp_ns < switch_ns]
    after = [s for s in seq if s.stamp_ns >= switch_ns]
    assert before and after
    assert all(np.allclose(s.xy_m, w.loop.state_at(s.stamp_ns)[0], atol=1e-6) for s in before)
    assert all(np.allclose(s.xy_m, new.state_at(s.stamp_ns)[0], atol=1e-6) for s in after)
    wait_until(lambda: stream_values(w, lambda v: v["trajectory_stamp"] == cv.stamp_to_text(cv.time_to_ros(switch_ns))),
               3.0, "the new trajectory's stamp in the status")


def assert_no_gap(w, event_ns: int, what: str) -> None:
    """No pause over ``MAX_GAP_S`` between two setpoints (their stamps) since the collection began."""
    t = np.array(sorted(cv.time_from_ros(m.header.stamp) for m in w.setpoint.messages), np.int64)
    assert t.size > 10
    gaps = np.diff(t) / NS_PER_S
    k = int(np.argmax(gaps))
    print(f"setpoints around {what}: largest gap {gaps[k]:.3f} s, median {np.median(gaps):.3f} s, {t.size} setpoints")
    assert gaps[k] <= MAX_GAP_S, (f"a {gaps[k]:.3f} s gap between setpoints, {(t[k] - event_ns) / NS_PER_S:+.2f} s from "
                                  f"{what} (median gap {np.median(gaps):.3f} s)")


def test_streaming_goes_on_through_a_planner_kill_9(world):
    w = world
    sc = load_scenario(PAPER)
    w.planner = NodeProcess("planner", ROS_ARGS + ["-p", "max_iterations:=4"], w.logs)
    w.planner.wait_for_log("planner ready", 60.0)
    pub_users = w.client.create_publisher(PoseArray, "users", latched_qos(1))
    pub_regions = w.client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32))
    plan = w.client.create_client(Trigger, "planner/plan")
    wait_until(lambda: pub_users.get_subscription_count() >= 1 and plan.service_is_ready(), 30.0, "the planner")
    pub_users.publish(cv.users_to_ros(sc.users_m, "map", now_ns(w)))
    for m in cv.region_to_ros(sc.region, "map", now_ns(w)):
        pub_regions.publish(m)

    def attempt():
        res = call(plan, Trigger.Request(), 60.0)
        return res if not res.message.startswith(("no users", "no region")) else None
    before = stream_values(w, lambda v: True)[-1]["trajectory_stamp"]  # the hand-made trajectory's
    w.diag.clear()
    assert wait_until(attempt, 60.0, "a plan", poll_s=0.2).success
    stamp = wait_until(lambda: stream_values(w, lambda v: v["mode"] in ("transfer", "loop") and
                                             v["trajectory_stamp"] != before), 10.0, "the planner's trajectory")
    w.setpoint.clear()
    wait_until(lambda: len(w.setpoint.messages) >= 10, 5.0, "setpoints")
    killed = now_ns(w)
    w.planner.proc.send_signal(signal.SIGKILL)
    w.planner.proc.wait(timeout=10)
    wait_until(lambda: cv.time_from_ros(w.setpoint.messages[-1].header.stamp) > killed + 3 * NS_PER_S, 10.0,
               "3 s of setpoints after the kill")
    assert_no_gap(w, killed, "the kill")
    # a restarted planner publishes its kept plan again: the same trajectory, nothing changes, no gap
    w.planner = NodeProcess("planner-2", ROS_ARGS + ["-p", "max_iterations:=4"], w.logs, exe=BIN / "planner")
    w.planner.wait_for_log("restored the kept plan", 60.0)
    restarted = now_ns(w)
    wait_until(lambda: cv.time_from_ros(w.setpoint.messages[-1].header.stamp) > restarted + 2 * NS_PER_S, 10.0,
               "setpoints after the restart")
    assert_no_gap(w, restarted, "the restart")
    assert stamp[-1]["trajectory_stamp"] == stream_values(w, lambda v: True)[-1]["trajectory_stamp"]
    assert w.server.alive() and "Traceback" not in w.server.text() and "failed:" not in w.server.text()


def test_the_server_stops_cleanly(world):
    assert world.server.stop() == 0, world.server.text()[-3000:]
    assert "Traceback" not in world.server.text()
