"""The trajectory server node (CONTRACT section 6): the one source of setpoints, made to run on the vehicle.

It streams the planner's latched ``trajectory_timed`` whatever the planner does (stopped, killed, restarted,
unreachable): the stream's decisions (transfer, loop, hold, resume, a new trajectory at its stamp) are
``uav_isac_ros.operations.streaming``, the curves and their proven limits ``operations.transfer``, the
tracking verdicts ``flight.tracking_monitor``; this node converts, calls and publishes. Run it with
``ros2 run uav_isac_ros trajectory_server`` (or ``.venv/bin/trajectory_server``), in the planner's namespace.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import threading
import time
from typing import Any, Optional

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import TwistStamped as RosTwistStamped
from rcl_interfaces.msg import IntegerRange as RosIntegerRange
from rcl_interfaces.msg import ParameterDescriptor as RosParameterDescriptor
from rcl_interfaces.msg import ParameterEvent as RosParameterEvent
from rcl_interfaces.msg import ParameterType as RosParameterType
from rcl_interfaces.msg import SetParametersResult
from std_srvs.srv import Trigger as RosTrigger
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import setpoint_to_ros, stamp_to_text, time_to_ros, vehicle_pose_from_ros
from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_from_ros, positive_descriptor, text_descriptor
from msg_adapters.setpoints import (received_trajectory_from_ros, server_tracking_status, setpoint_trajectory_to_ros,
                                    stream_status)
from msg_adapters.tracking import setpoint_velocity_to_ros

from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingMonitor
from uav_isac_ros.nodes.base import (DROPPED, ManagedNode, convert_input, latched_qos, log_callback_error, run_node,
                                     vehicle_pose_qos)
from uav_isac_ros.operations.streaming import Stream, StreamEvent, StreamMode, StreamTarget, VehicleState

SETPOINT_GAP_WARN_S = 0.5  # a longer pause between two setpoints is logged (PX4 leaves OFFBOARD below 2 Hz)
EVENT_TEXT = {
    StreamEvent.TRANSFER_STARTED: "transfer from the vehicle's position onto the loop",
    StreamEvent.STARTED_WITHOUT_POSE: "no vehicle_pose younger than 1 s: the stream starts ON THE LOOP, not at the "
                                      "vehicle (a vehicle far from it is commanded a jump)",
    StreamEvent.SCHEDULED: "a new trajectory takes over at its stamp",
    StreamEvent.SAME_TRAJECTORY: "the trajectory received is the active one: nothing changes",
    StreamEvent.HOLDING: "holding: decelerating to a stop within the acceleration limit",
    StreamEvent.NOT_HOLDING: "not holding: nothing to resume",
    StreamEvent.NO_TRAJECTORY: "no trajectory yet",
    StreamEvent.RESUMED: "resumed: transfer back onto the loop",
    StreamEvent.TRANSFER_FAILED: "no transfer within the limits was proven: the stream starts ON THE LOOP",
    StreamEvent.WAITING: "trajectory kept: the server is not active",
    StreamEvent.NONE: "",
}
WARN_EVENTS = (StreamEvent.STARTED_WITHOUT_POSE, StreamEvent.TRANSFER_FAILED)


POSITIVE_PARAMETERS = ("setpoint_rate_hz", "transfer_acceleration_mps2")
STREAM_NICE = -10  # the setpoint thread's niceness (``stream_nice``)


def _positive_reason(name: str, value: Any) -> str:
    """Why ``value`` is not a valid ``name`` (a finite double > 0); empty when it is."""
    if isinstance(value, float) and math.isfinite(value) and value > 0:
        return ""
    return f"{name} must be a finite double > 0, got {value!r}"


class TrajectoryServerNode(ManagedNode):
    """Streams the active trajectory as setpoints, with transfers, holds and the tracking monitor."""

    def __init__(self, node_name: str = "trajectory_server", **kwargs: Any):
        """Create the server (a managed node: with ``autostart`` it configures and activates itself).

        Subscriptions, taken in every lifecycle state:
          ``trajectory_timed`` (trajectory_msgs/MultiDOFJointTrajectory, latched: reliable, transient local, depth 1):
            the planner's loop (``msg_adapters.setpoints.received_trajectory_from_ros``: interpolation from its
            accelerations); it takes over at its header.stamp. A bad one is dropped with a warning.
          ``plan_parameters`` (rcl_interfaces/ParameterEvent, latched): ``max_speed_mps``, ``max_acceleration_mps2``
            and ``tracking_tolerance_m`` of the trajectory with the same stamp.
          ``vehicle_pose`` (geometry_msgs/PoseStamped, best effort, volatile, depth 10): the flown position (the
            transfer's start, the tracking monitor's input); another frame or a zero stamp is dropped.
        Publications while active (reliable, volatile, depth 10), at ``setpoint_rate_hz`` from a thread of their own,
          all with one stamp (now):
          ``setpoint`` (geometry_msgs/PoseStamped): commanded position at the altitude, heading along the velocity;
          ``setpoint_velocity`` (geometry_msgs/TwistStamped): the commanded velocity;
          ``setpoint_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory, one point): position, velocity and
            acceleration of the commanded trajectory at the stamp.
          On deactivation it holds (decelerates to a stop) and streams until stopped, then stops.
          ``/diagnostics`` once a second: ``trajectory_server: stream`` (``mode``: idle, transfer, loop, hold;
            ``trajectory_stamp``; WARN while idle with a trajectory or after starting without a pose) and
            ``trajectory_server: tracking`` (section 5's ``planner: tracking`` keys: OK, WARN, STALE).
        Services (std_srvs/Trigger): ``~/hold`` (stop within the acceleration limit and hold, streaming on),
          ``~/resume`` (transfer back onto the loop); both answer "inactive" when not active.
        Parameters: ``setpoint_rate_hz`` (double, 10, > 0, taken at the next activation);
          ``transfer_acceleration_mps2`` (double, 2, > 0: A when the plan has no ``max_acceleration_mps2``, taken by
          the next transfer or hold); ``tracking_tolerance_m`` (double,
          NaN: the plan's; >= 0 overrides it); ``frame_id`` (string, "map": the frame of vehicle poses before a
          trajectory); ``stream_nice`` (int, -10, read-only: the setpoint thread's niceness, applied where
          permitted); ``autostart`` (bool, true, read-only).
        """
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._declare()
        self._stream = Stream(float(self._param("transfer_acceleration_mps2")), enabled=False)
        self._plan_values: dict[int, dict] = {}  # plan_parameters by stamp (the last few)
        self._vehicle: Optional[VehicleState] = None
        self._monitor = TrackingMonitor()
        self._monitored = None  # the target the monitor judges against
        self._tracking_level = TrackingLevel.OK
        self._last_event = StreamEvent.NONE
        self._last_setpoint_s: Optional[float] = None
        self._stream_thread: Optional[threading.Thread] = None  # the setpoint stream: a thread of its own
        self._stream_stop = threading.Event()
        io, pose, srv, status = (MutuallyExclusiveCallbackGroup() for _ in range(4))
        self.create_subscription(RosMultiDOFJointTrajectory, "trajectory_timed", self._on_trajectory, latched_qos(),
                                 callback_group=io)
        self.create_subscription(RosParameterEvent, PLAN_PARAMETERS_TOPIC, self._on_plan_parameters, latched_qos(),
                                 callback_group=io)
        self.create_subscription(RosPoseStamped, "vehicle_pose", self._on_vehicle_pose, vehicle_pose_qos(),
                                 callback_group=pose)
        self._pub_setpoint = self.create_publisher(RosPoseStamped, "setpoint", 10)
        self._pub_velocity = self.create_publisher(RosTwistStamped, "setpoint_velocity", 10)
        self._pub_trajectory = self.create_publisher(RosMultiDOFJointTrajectory, "setpoint_trajectory", 10)
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/hold", self._on_hold, callback_group=srv)
        self.create_service(RosTrigger, "~/resume", self._on_resume, callback_group=srv)
        self.create_timer(1.0, self._publish_status, callback_group=status)
        self.watch_publisher_qos(callback_group=status)
        self.ready_text = "trajectory_server ready: streaming setpoints of trajectory_timed"
        self.start_lifecycle()

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _declare(self) -> None:
        self.declare_parameter("setpoint_rate_hz", 10.0, positive_descriptor(
            "setpoint_rate_hz", "rate of setpoint, setpoint_velocity and setpoint_trajectory [Hz] (taken at the next activation)"))
        self.declare_parameter("transfer_acceleration_mps2", 2.0, positive_descriptor(
            "transfer_acceleration_mps2", "acceleration limit of transfers and holds when the plan has no "
                                          "max_acceleration_mps2 [m/s^2] (taken by the next transfer or hold)"))
        self.declare_parameter("tracking_tolerance_m", float("nan"), RosParameterDescriptor(
            name="tracking_tolerance_m", type=RosParameterType.PARAMETER_DOUBLE, read_only=True,
            description="disc radius of the tracking monitor [m]; NaN: the plan's tracking_tolerance_m",
            additional_constraints=">= 0, or NaN (the plan's)"))
        self.declare_parameter("frame_id", "map", text_descriptor("frame_id", "frame of vehicle poses before a trajectory"))
        d = RosParameterDescriptor(
            name="stream_nice", type=RosParameterType.PARAMETER_INTEGER, read_only=True,
            description="niceness of the setpoint stream's thread (-20..19, lower runs first); below the process's "
                        "needs root or CAP_SYS_NICE, else the thread keeps the process's (logged); read at activation",
            additional_constraints="-20 to 19")
        d.integer_range = [RosIntegerRange(from_value=-20, to_value=19, step=1)]
        self.declare_parameter("stream_nice", STREAM_NICE, d)
        self.declare_autostart()
        for name in POSITIVE_PARAMETERS:
            reason = _positive_reason(name, self._param(name))
            if reason:
                raise ValueError(reason)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        """Refuse a rate or an acceleration that is not a finite number > 0 (the reason names the parameter)."""
        for p in params:
            reason = _positive_reason(p.name, p.value) if p.name in POSITIVE_PARAMETERS else ""
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list) -> None:
        """A new ``transfer_acceleration_mps2`` is the stream's from its next transfer or hold."""
        for p in params:
            if p.name == "transfer_acceleration_mps2":
                with self._lock:
                    self._stream.default_acceleration_mps2 = float(p.value)

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = True
        with self._lock:
            self._note(self._stream.activate(self._now(), self._vehicle))
        if self._stream_thread is None:
            self._stream_thread = threading.Thread(target=self._stream_loop, name="setpoints", daemon=True,
                                                   args=(1.0 / float(self._param("setpoint_rate_hz")),))
            self._stream_thread.start()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        with self._lock:
            self._stream.deactivate(self._now())  # the timer streams the stop, then the stream is idle
        self.get_logger().info("inactive: holding, then the stream stops")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._stream.deactivate(self._now())
        return super().on_shutdown(state)

    def destroy_node(self) -> None:
        self._stream_stop.set()  # the stream's thread ends before its publishers do
        if self._stream_thread is not None and self._stream_thread is not threading.current_thread():
            self._stream_thread.join(timeout=5.0)
        super().destroy_node()

    # -- inputs -------------------------------------------------------------------------------------
    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _target(self, received, values: dict) -> StreamTarget:
        tol = float(self._param("tracking_tolerance_m"))
        if not (math.isfinite(tol) and tol >= 0):
            tol = float(values.get("tracking_tolerance_m", 0.0) or 0.0)
        return StreamTarget(received.loop, received.altitude_m, received.frame_id,
                            float(values.get("max_speed_mps", math.nan)),
                            float(values.get("max_acceleration_mps2", math.nan) or math.nan), tol)

    def _on_trajectory(self, msg: RosMultiDOFJointTrajectory) -> None:
        received = convert_input(self, "trajectory_timed", "trajectory", lambda: received_trajectory_from_ros(msg))
        if received is DROPPED:
            return
        with self._lock:
            target = self._target(received, self._plan_values.get(received.loop.start_ns, {}))
            self._note(self._stream.take(target, self._now(), self._vehicle))
        self.get_logger().info(f"trajectory_timed: {received.loop.num_slots} poses "
                               f"({received.loop.interpolation.value}), stamp {stamp_to_text(msg.header.stamp)}")

    def _on_plan_parameters(self, msg: RosParameterEvent) -> None:
        got = convert_input(self, PLAN_PARAMETERS_TOPIC, "limits", lambda: plan_parameters_from_ros(msg))
        if got is DROPPED:
            return
        stamp, values = got
        with self._lock:
            self._plan_values = {**dict(list(self._plan_values.items())[-3:]), stamp: values}
            for name in ("active", "pending"):  # the trajectory came first: give it its limits now
                target = getattr(self._stream, name)
                if target is not None and target.loop.start_ns == stamp:
                    new = self._target(target, values)
                    setattr(self._stream, name, dataclasses.replace(target, max_speed_mps=new.max_speed_mps,
                                                                    max_acceleration_mps2=new.max_acceleration_mps2,
                                                                    tolerance_m=new.tolerance_m))

    def _on_vehicle_pose(self, msg: RosPoseStamped) -> None:
        active = self._stream.active
        frame = active.frame_id if active is not None else str(self._param("frame_id"))
        try:
            xy, stamp = vehicle_pose_from_ros(msg, frame)
        except ValueError as exc:
            self.get_logger().warning(f"dropped a vehicle_pose message: {exc}", throttle_duration_sec=5.0)
            return
        with self._lock:
            self._vehicle = VehicleState(xy, stamp)
            self._monitor.add_pose(xy, stamp, self._now())

    # -- services -----------------------------------------------------------------------------------
    def _on_hold(self, request, response):
        return self._answer(response, lambda now: self._stream.hold(now), StreamEvent.HOLDING)

    def _on_resume(self, request, response):
        return self._answer(response, lambda now: self._stream.resume(now, self._vehicle), StreamEvent.RESUMED)

    def _answer(self, response, act, success: StreamEvent):
        if not self._serving:
            response.success, response.message = False, self.inactive_text("trajectory server")
            return response
        with self._lock:
            event = act(self._now())
            self._note(event)
        response.success, response.message = event == success, EVENT_TEXT[event]
        return response

    def _note(self, event: StreamEvent) -> None:
        """Log a stream event (a WARN for a start on the loop); called with the lock held."""
        if event in (StreamEvent.NONE, StreamEvent.SAME_TRAJECTORY):
            return
        self._last_event = event
        if event in WARN_EVENTS:  # one severity per call site: rclpy refuses a change (ValueError)
            self.get_logger().warning(EVENT_TEXT[event])
        else:
            self.get_logger().info(EVENT_TEXT[event])

    # -- the stream ---------------------------------------------------------------------------------
    def _stream_loop(self, period_s: float) -> None:
        """Tick every ``period_s`` on a monotonic grid, in this thread rather than an executor timer: a setpoint
        waits for no executor dispatch and no other callback (measured: the executor's timer let 0.27 s pass
        between two setpoints on a loaded 2-core machine while a planner process started beside the server)."""
        self._raise_stream_priority(int(self._param("stream_nice")))
        next_s = time.monotonic()
        while not self._stream_stop.is_set():
            self._on_tick()
            next_s += period_s
            late_s = time.monotonic() - next_s
            if late_s > period_s:  # held up for over a period: the grid restarts now (no burst to catch up)
                next_s += late_s
            if self._stream_stop.wait(max(next_s - time.monotonic(), 0.0)):
                return

    def _raise_stream_priority(self, nice: int) -> None:
        """Give this thread (only: Linux applies a thread id's priority to that thread) the niceness ``nice``, so
        a loaded computer runs the setpoints first (measured: with 12 runnable processes on 2 cores, a planner
        starting beside the server held the stream up for 0.40 s at the default niceness)."""
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
        except (PermissionError, OSError) as exc:
            self.get_logger().info(f"setpoint stream at the process's priority: niceness {nice} refused ({exc})")

    def _on_tick(self) -> None:
        try:
            with self._lock:  # the time is read under the lock: a hold or resume never starts after it
                now = self._now()
                sp = self._stream.setpoint(now)
                active = self._stream.active
                if active is not None and active is not self._monitored:
                    self._monitored = active
                    self._monitor.set_plan(active.loop, active.tolerance_m)
                self._monitor.set_judged_span(*self._stream.loop_span_ns())  # transfers and holds are not judged
            if sp is None or not self.context.ok():
                self._last_setpoint_s = None
                return
            self._pub_setpoint.publish(setpoint_to_ros(sp.xy_m, sp.altitude_m, sp.yaw_rad, sp.frame_id, now))
            self._pub_velocity.publish(setpoint_velocity_to_ros(sp.velocity_mps, sp.frame_id, now))
            self._pub_trajectory.publish(setpoint_trajectory_to_ros(sp.xy_m, sp.altitude_m, sp.yaw_rad, sp.velocity_mps,
                                                                    sp.acceleration_mps2, sp.frame_id, now))
            mono, last = time.monotonic(), self._last_setpoint_s
            self._last_setpoint_s = mono
            if last is not None and mono - last > SETPOINT_GAP_WARN_S:
                self.get_logger().warning(f"setpoint: {mono - last:.2f} s since the previous one: the stream was held up",
                                          throttle_duration_sec=5.0)
        except Exception as exc:  # never raise out of a timer
            log_callback_error(self, "setpoint", exc, throttle_duration_sec=5.0)

    def _publish_status(self) -> None:
        try:
            now = self._now()
            with self._lock:
                self._stream.advance(now)
                mode, active, transfer = self._stream.mode, self._stream.active, self._stream.transfer
                report = self._monitor.report(now)
            extra: dict[str, Any] = {"lifecycle_state": self.lifecycle_state()}
            if active is not None:
                extra.update(zip(("max_speed_mps", "max_acceleration_mps2"), self._stream.limits(active)))
            if transfer is not None:  # the proven bounds of the transfer flown now, and when it joins the loop
                extra.update(transfer_speed_bound_mps=transfer.speed_bound_mps, transfer_join=stamp_to_text(
                    time_to_ros(transfer.join_ns)), transfer_acceleration_bound_mps2=transfer.acceleration_bound_mps2)
            stamp = stamp_to_text(time_to_ros(active.loop.start_ns)) if active is not None else ""
            warn = (active is not None and mode == StreamMode.IDLE and self._serving) or (
                mode == StreamMode.LOOP and self._last_event in WARN_EVENTS)
            text = EVENT_TEXT[self._last_event] or (f"mode {mode.value}" if active is not None else "no trajectory yet")
            statuses = [stream_status(mode.value, stamp, diag.WARN if warn else diag.OK, text,
                                      self.get_fully_qualified_name(), extra),
                        server_tracking_status(report, self.get_fully_qualified_name())]
            if report.level != self._tracking_level and report.level == TrackingLevel.WARN:
                self.get_logger().warning(f"tracking: {report.message}")  # one severity per call site (rclpy)
            elif report.level != self._tracking_level and report.level != TrackingLevel.OK:
                self.get_logger().info(f"tracking: {report.message}")
            self._tracking_level = report.level
            if self.context.ok():
                self._pub_diag.publish(diag.array_to_ros(statuses, self.get_clock().now().to_msg()))
        except Exception as exc:  # a status must never take the node down
            log_callback_error(self, "status", exc, throttle_duration_sec=5.0)


def main(args: Optional[list[str]] = None) -> int:
    return run_node(TrajectoryServerNode, "trajectory_server", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
