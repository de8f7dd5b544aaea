"""The simulated vehicle node ``follower`` (CONTRACT sections 5, 6): flies the trajectory server's setpoints and
publishes ``vehicle_pose``, so the tracking monitor and the flown answers can be tried without a vehicle.

Two vehicle models (``vehicle_model``, read at start): ``second_order`` (the default, for fast tests):
``uav_isac_ros.flight.follower_dynamics`` (a critically damped second-order response per axis, acceleration
limit, Gaussian position noise), fed by ``setpoint`` and ``setpoint_velocity``; ``rotorpy``: RotorPy's
multirotor under its SE(3) controller with a tilt limit and wind (``uav_isac_ros.flight.rotorpy_vehicle``;
RotorPy is imported only then), fed by ``setpoint_trajectory`` (position, velocity, acceleration). This node
only converts, steps and publishes. Run it with
``ros2 run uav_isac_ros follower`` (or ``.venv/bin/follower``), in the planner's namespace.
"""
from __future__ import annotations

import math
import sys
import threading
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor as RosParameterDescriptor
from rcl_interfaces.msg import ParameterType as RosParameterType
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import TwistStamped as RosTwistStamped

from rcl_interfaces.msg import FloatingPointRange as RosFloatingPointRange
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters.conversions import setpoint_from_ros
from msg_adapters.parameters import positive_descriptor, text_descriptor
from msg_adapters.setpoints import setpoint_trajectory_from_ros
from msg_adapters.tracking import setpoint_velocity_from_ros, vehicle_pose_to_ros

from uav_isac_ros.flight import rotorpy_vehicle as rotorpy_model
from uav_isac_ros.flight.follower_dynamics import SimulatedVehicle, check_parameters
from uav_isac_ros.model.loop import NS_PER_S
from uav_isac_ros.nodes.base import DROPPED, QuietEvents, convert_input, log_callback_error, run_node

FEEDFORWARD_MATCH_S = 0.5  # a setpoint_velocity is the feed-forward of a setpoint stamped within this of it
SETPOINT_TIMEOUT_S = 1.0  # a setpoint older than this is held, without feed-forward (the stream stopped)
VEHICLE_MODELS = ("second_order", "rotorpy")
MAX_STEP_S = 1.0  # a longer gap between ticks (a paused process) is integrated as this much
TICK_GAP_WARN_S = 0.5  # a longer gap between ticks is logged (the process was held up)


@dataclass(frozen=True)
class Setpoint:
    """The last ``setpoint``: position, altitude, heading, stamp, frame."""

    xy_m: np.ndarray
    z_m: float
    yaw_rad: float
    stamp_ns: int
    frame_id: str


class FollowerNode(QuietEvents, Node):
    """A simulated vehicle that follows ``setpoint`` (and ``setpoint_velocity``) and publishes ``vehicle_pose``.

    A plain node, not a managed one: it stands in for a vehicle (or MAVROS), which no lifecycle manager
    configures; it has nothing to prepare, holds no resource, and "active" would only mean "flying", which it
    does as soon as setpoints arrive. Stopping the setpoints stops it in place (it then holds its position).
    """

    def __init__(self, node_name: str = "follower", **kwargs: Any):
        """Create the follower.

        Subscriptions (reliable, volatile, depth 10: the planner's publishers):
          ``setpoint`` (geometry_msgs/PoseStamped): the reference position, altitude and heading; the first one
            puts the vehicle there at rest; before it nothing is published.
          ``setpoint_velocity`` (geometry_msgs/TwistStamped): the feed-forward velocity; used with the setpoint
            stamped within 0.5 s of it, the reference then moves along it between setpoints. Without it the
            last setpoint is held (and followed with the lag ``2 v / omega``). When setpoints stop for 1 s the
            vehicle holds the last one (no feed-forward) and goes on publishing, with a warning (and one for a
            step more than 0.5 s late: the process was held up).
          A setpoint or velocity with a non-finite value (or a velocity in another frame than the setpoint)
          is dropped with a warning.
        Publication ``vehicle_pose`` (geometry_msgs/PoseStamped, reliable, volatile, depth 10: matches the
          nodes' best-effort subscriptions and reliable ones alike), at ``rate_hz`` once a setpoint arrived:
          the simulated position plus noise, z and heading of the setpoint, in the setpoint's frame, stamped
          with the current time.
        Parameters (validated on set; all but ``random_seed`` can change while it flies):
          ``bandwidth_hz`` (double, 1.0, > 0): natural frequency / 2 pi of the critically damped response;
          ``max_acceleration_mps2`` (double, 5.0, > 0): limit of the horizontal acceleration's norm;
          ``noise_std_m`` (double, 0.0, >= 0): standard deviation of the Gaussian noise per axis of the pose;
          ``random_seed`` (int, 0, read-only): seed of the noise;
          ``rate_hz`` (double, 20.0, > 0): integration and publication rate;
          ``vehicle_model`` (string, ``second_order``, read-only): ``second_order`` (the parameters above) or
            ``rotorpy``: RotorPy's multirotor (``airframe``, ``wind_mps``, ``tilt_max_deg``, all read-only:
            ``airframe`` a RotorPy preset, default ``hummingbird``; ``wind_mps`` [x, y], default [0, 0];
            ``tilt_max_deg`` in (0, 90), default 45 as PX4's MPC_TILTMAX_AIR). It then subscribes
            ``setpoint_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory, one point: transform, velocity,
            acceleration) instead of ``setpoint`` and ``setpoint_velocity``: the first one puts the vehicle
            there, level and moving with its velocity; between messages the setpoint moves on at constant
            acceleration; after 1 s without one the last position is held without feed-forward. The published
            pose is the flown position (x, y and altitude) and heading, without noise.
          ``initial_pose`` (bool, false, read-only): with true the vehicle waits at rest at ``initial_position_m``
            ([x, y, z], [0, 0, 20], read-only) and publishes ``vehicle_pose`` there (in ``frame_id``, ``map``,
            read-only) from the start, both models, so a trajectory server starts with a transfer from it; the
            first setpoint is then flown from there instead of putting the vehicle on it.
        ``kwargs`` go to ``rclpy.node.Node`` (``context``, ``namespace``, ``parameter_overrides``, ...).
        """
        super().__init__(node_name, **kwargs)
        self._lock, self._vehicle_lock = threading.Lock(), threading.Lock()  # inputs; RotorPy's state (steps, reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.declare_parameter("bandwidth_hz", 1.0, positive_descriptor(
            "bandwidth_hz", "natural frequency / 2 pi of the critically damped position response [Hz]"))
        self.declare_parameter("max_acceleration_mps2", 5.0, positive_descriptor(
            "max_acceleration_mps2", "limit of the norm of the horizontal acceleration [m/s^2]"))
        noise = positive_descriptor("noise_std_m", "standard deviation of the Gaussian position noise per axis [m]")
        noise.additional_constraints = ">= 0"
        self.declare_parameter("noise_std_m", 0.0, noise)
        self.declare_parameter("random_seed", 0, RosParameterDescriptor(
            name="random_seed", type=RosParameterType.PARAMETER_INTEGER, read_only=True,
            description="seed of the position noise; read at start only"))
        self.declare_parameter("rate_hz", 20.0, positive_descriptor(
            "rate_hz", "integration and vehicle_pose publication rate [Hz]"))
        self.declare_parameter("vehicle_model", "second_order", text_descriptor(
            "vehicle_model", "second_order (today's simulated response) or rotorpy (RotorPy's multirotor, SE(3) "
            "controller, fed by setpoint_trajectory); read at start", read_only=True))
        self.declare_parameter("airframe", rotorpy_model.DEFAULT_AIRFRAME, text_descriptor(
            "airframe", f"RotorPy preset with vehicle_model rotorpy: one of {', '.join(rotorpy_model.AIRFRAMES)}",
            read_only=True))
        self.declare_parameter("wind_mps", [0.0, 0.0], RosParameterDescriptor(
            name="wind_mps", type=RosParameterType.PARAMETER_DOUBLE_ARRAY, read_only=True,
            description="constant wind [x, y] in the setpoint frame with vehicle_model rotorpy [m/s]"))
        tilt = RosParameterDescriptor(name="tilt_max_deg", type=RosParameterType.PARAMETER_DOUBLE, read_only=True,
                                      description="limit of the commanded thrust direction's angle from vertical with "
                                                  "vehicle_model rotorpy (as PX4's MPC_TILTMAX_AIR) [deg]",
                                      additional_constraints="> 0 and < 90")
        tilt.floating_point_range = [RosFloatingPointRange(from_value=0.0, to_value=90.0, step=0.0)]
        self.declare_parameter("tilt_max_deg", rotorpy_model.DEFAULT_TILT_MAX_DEG, tilt)
        self.declare_parameter("initial_pose", False, RosParameterDescriptor(
            name="initial_pose", type=RosParameterType.PARAMETER_BOOL, read_only=True,
            description="publish vehicle_pose from the start, the vehicle at rest at initial_position_m, and fly the "
                        "first setpoint from there (false: appear at the first setpoint); read at start"))
        self.declare_parameter("initial_position_m", [0.0, 0.0, 20.0], RosParameterDescriptor(
            name="initial_position_m", type=RosParameterType.PARAMETER_DOUBLE_ARRAY, read_only=True,
            description="[x, y, z] where the vehicle waits with initial_pose true [m]"))
        self.declare_parameter("frame_id", "map", text_descriptor(
            "frame_id", "frame of the initial pose (with initial_pose true; later poses are in the setpoint's frame)",
            read_only=True))
        self._model = str(self._param("vehicle_model"))
        try:
            if self._model not in VEHICLE_MODELS:
                raise ValueError(f"vehicle_model must be one of {', '.join(VEHICLE_MODELS)}, got {self._model!r}")
            if self._model == "rotorpy":
                rotorpy_model.check_parameters(str(self._param("airframe")), list(self._param("wind_mps")),
                                               float(self._param("tilt_max_deg")))
            self._initial = self._initial_pose()  # (xyz, frame) or None
        except ValueError:
            self.destroy_node()  # it cannot start: leave no node behind in the caller's context
            raise
        self._rotorpy: Optional[rotorpy_model.RotorPyVehicle] = None  # made (RotorPy imported) here, not in a callback
        if self._model == "rotorpy":
            self._rotorpy = rotorpy_model.RotorPyVehicle(str(self._param("airframe")), list(self._param("wind_mps")),
                                                         float(self._param("tilt_max_deg")))
        # the latest setpoint_trajectory: (setpoint, stamp, frame)
        self._trajectory_setpoint: Optional[tuple[rotorpy_model.VehicleSetpoint, int, str]] = None
        self._vehicle = SimulatedVehicle(float(self._param("bandwidth_hz")), float(self._param("max_acceleration_mps2")),
                                         float(self._param("noise_std_m")), int(self._param("random_seed")))
        self._setpoint: Optional[Setpoint] = None
        if self._initial is not None:  # the vehicle waits at rest at its initial position
            if self._rotorpy is not None:
                self._rotorpy.reset(self._initial[0])
            self._vehicle.start_at(self._initial[0][:2])
        self._velocity: Optional[tuple[np.ndarray, int, str]] = None  # (velocity, stamp, frame)
        self._last_tick_ns: Optional[int] = None
        self._holding = False  # the setpoint stream stopped: the last setpoint is held without feed-forward
        # the inputs in a callback group of their own (the timer is in the node's default one): with the executor's two
        # threads a setpoint is taken while a long step runs (RotorPy catching up after the process was held up)
        inputs = MutuallyExclusiveCallbackGroup()
        if self._model == "rotorpy":
            self.create_subscription(RosMultiDOFJointTrajectory, "setpoint_trajectory", self._on_setpoint_trajectory, 10,
                                     callback_group=inputs)
        else:
            self.create_subscription(RosPoseStamped, "setpoint", self._on_setpoint, 10, callback_group=inputs)
            self.create_subscription(RosTwistStamped, "setpoint_velocity", self._on_velocity, 10, callback_group=inputs)
        self._pub_pose = self.create_publisher(RosPoseStamped, "vehicle_pose", 10)
        self._timer = None
        self._start_timer()
        self.watch_publisher_qos(callback_group=MutuallyExclusiveCallbackGroup())
        if self._model == "rotorpy":
            self.ready_text = (f"follower ready: RotorPy {self._param('airframe')}, tilt limit {self._param('tilt_max_deg'):g} "
                               f"deg, wind {list(self._param('wind_mps'))} m/s, {self._param('rate_hz'):g} Hz; waiting for "
                               f"{self.resolve_topic_name('setpoint_trajectory')}")
        else:
            self.ready_text = (f"follower ready: {self._param('bandwidth_hz'):g} Hz, {self._param('max_acceleration_mps2'):g} "
                               f"m/s^2, noise {self._param('noise_std_m'):g} m, {self._param('rate_hz'):g} Hz; waiting for "
                               f"{self.resolve_topic_name('setpoint')}")

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _initial_pose(self) -> Optional[tuple[np.ndarray, str]]:
        """(initial position (3,), frame) with ``initial_pose`` true, else None; ValueError when it is not three
        finite numbers."""
        if not bool(self._param("initial_pose")):
            return None
        xyz = np.asarray(list(self._param("initial_position_m")), float).reshape(-1)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise ValueError(f"initial_position_m must be three finite numbers [x, y, z], got {list(xyz)!r}")
        return xyz, str(self._param("frame_id"))

    def _publish_initial(self, xy_m: np.ndarray, now: int) -> None:
        """Before the first setpoint with ``initial_pose``: the vehicle waiting at its initial position."""
        xyz, frame = self._initial
        self._pub_pose.publish(vehicle_pose_to_ros(xy_m, float(xyz[2]), 0.0, frame, now))

    # -- parameters ---------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = {n: self._param(n) for n in ("bandwidth_hz", "max_acceleration_mps2", "noise_std_m")
                  if self.has_parameter(n)}
        for p in params:
            if p.name in ("bandwidth_hz", "max_acceleration_mps2", "noise_std_m", "rate_hz"):  # doubles (rclpy checks the type)
                if p.name == "rate_hz" and not (math.isfinite(p.value) and p.value > 0):
                    return SetParametersResult(successful=False, reason=f"rate_hz must be a finite number > 0, got {p.value!r}")
                if p.name != "rate_hz":
                    values[p.name] = p.value
        try:
            check_parameters(values.get("bandwidth_hz", 1.0), values.get("max_acceleration_mps2", 1.0),
                             values.get("noise_std_m", 0.0))
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list) -> None:
        if not hasattr(self, "_vehicle"):
            return  # declaring, before the vehicle exists
        names = {p.name for p in params}
        with self._lock:
            self._vehicle.bandwidth_hz = float(self._param("bandwidth_hz"))
            self._vehicle.max_acceleration_mps2 = float(self._param("max_acceleration_mps2"))
            self._vehicle.noise_std_m = float(self._param("noise_std_m"))
        if "rate_hz" in names:
            self._start_timer()

    def _start_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(1.0 / float(self._param("rate_hz")), self._tick)

    # -- inputs -------------------------------------------------------------------------------------
    def _on_setpoint(self, msg: RosPoseStamped) -> None:
        def convert() -> Setpoint:
            xy, z, yaw, stamp = setpoint_from_ros(msg)
            if not (np.all(np.isfinite(xy)) and math.isfinite(z) and math.isfinite(yaw)):
                raise ValueError("setpoint: non-finite position or heading")
            return Setpoint(xy, z, yaw, stamp, msg.header.frame_id)
        sp = convert_input(self, "setpoint", "setpoint", convert)
        if sp is DROPPED:
            return
        with self._lock:
            first = self._setpoint is None
            self._setpoint = sp
        if first:
            self.get_logger().info(f"first setpoint ({sp.xy_m[0]:.2f}, {sp.xy_m[1]:.2f}) m in '{sp.frame_id}': flying")

    def _on_velocity(self, msg: RosTwistStamped) -> None:
        parsed = convert_input(self, "setpoint_velocity", "feed-forward", lambda: setpoint_velocity_from_ros(msg))
        if parsed is DROPPED:
            return
        with self._lock:
            self._velocity = (parsed[0], parsed[1], msg.header.frame_id)

    def _on_setpoint_trajectory(self, msg: RosMultiDOFJointTrajectory) -> None:
        state = convert_input(self, "setpoint_trajectory", "setpoint", lambda: setpoint_trajectory_from_ros(msg))
        if state is DROPPED:
            return
        sp = rotorpy_model.VehicleSetpoint.horizontal(state.xy_m, state.velocity_mps, state.acceleration_mps2,
                                                      state.altitude_m, state.yaw_rad)
        first = self._trajectory_setpoint is None  # (one subscription: no other writer)
        if first and self._initial is None:  # the vehicle starts at the first setpoint, level, moving with its velocity
            with self._vehicle_lock:
                self._rotorpy.reset(sp.position_m, sp.velocity_mps, sp.yaw_rad)
        with self._lock:
            self._trajectory_setpoint = (sp, state.stamp_ns, msg.header.frame_id)
        if first:
            x, y, z = sp.position_m
            self.get_logger().info(f"first setpoint_trajectory ({x:.2f}, {y:.2f}, {z:.2f}) m in "
                                   f"'{msg.header.frame_id}': flying RotorPy {self._param('airframe')}")

    def _feedforward(self, sp: Setpoint) -> Optional[np.ndarray]:
        """The velocity that goes with the setpoint (same frame, stamped within 0.5 s of it), else None."""
        vel = self._velocity
        if vel is None or vel[2] != sp.frame_id or abs(vel[1] - sp.stamp_ns) > FEEDFORWARD_MATCH_S * NS_PER_S:
            return None
        return vel[0]

    # -- the vehicle --------------------------------------------------------------------------------
    def _tick(self) -> None:
        """Step the vehicle to now and publish its pose (nothing before the first setpoint)."""
        if self._model == "rotorpy":
            self._tick_rotorpy()
            return
        try:
            now = self.get_clock().now().nanoseconds
            with self._lock:
                sp = self._setpoint
                if sp is None:
                    if self._initial is not None:  # waiting at rest at the initial position (noise on the pose)
                        _, dt_s = self._step_s(now)
                        self._publish_initial(self._vehicle.advance(self._initial[0][:2], None, dt_s), now)
                    return
                age_s = (now - sp.stamp_ns) / NS_PER_S
                stale = age_s > SETPOINT_TIMEOUT_S
                ff = self._feedforward(sp) if not stale else None
                gap_s = None if self._last_tick_ns is None else (now - self._last_tick_ns) / NS_PER_S
                dt_s = 1.0 / float(self._param("rate_hz")) if gap_s is None else min(max(gap_s, 1e-6), MAX_STEP_S)
                self._last_tick_ns = now
                holding_changed, self._holding = stale != self._holding, stale
                reference = sp.xy_m
                if ff is not None:  # the setpoint moves along its leg since its stamp
                    reference = sp.xy_m + ff * max(age_s, 0.0)
                flown = self._vehicle.advance(reference, ff, dt_s)
            self._pub_pose.publish(vehicle_pose_to_ros(flown, sp.z_m, sp.yaw_rad, sp.frame_id, now))
            if gap_s is not None and gap_s > TICK_GAP_WARN_S:
                self.get_logger().warning(f"{gap_s:.2f} s since the previous step (rate {self._param('rate_hz'):g} Hz): "
                                          f"the process was held up (integrated as {dt_s:.2f} s)",
                                          throttle_duration_sec=5.0)
            if holding_changed:
                if stale:
                    self.get_logger().warning(f"no setpoint for {age_s:.2f} s: holding the last one without feed-forward")
                else:
                    self.get_logger().info("setpoints resumed: flying them")
        except Exception as exc:  # never raise out of a timer
            log_callback_error(self, "follower step", exc)

    def _step_s(self, now: int) -> tuple[Optional[float], float]:
        """(gap since the previous tick or None, the time to integrate: the gap capped at MAX_STEP_S)."""
        gap_s = None if self._last_tick_ns is None else (now - self._last_tick_ns) / NS_PER_S
        self._last_tick_ns = now
        return gap_s, 1.0 / float(self._param("rate_hz")) if gap_s is None else min(max(gap_s, 1e-6), MAX_STEP_S)

    def _tick_rotorpy(self) -> None:
        """Step RotorPy to now on the latest setpoint_trajectory (moved on since its stamp; held once stale); publish."""
        try:
            now = self.get_clock().now().nanoseconds
            with self._lock:  # the setpoint read together; RotorPy steps outside this lock, so a long step
                latest, vehicle = self._trajectory_setpoint, self._rotorpy  # never holds up setpoint_trajectory
                if vehicle is None:
                    return
                if latest is None:
                    if self._initial is not None:  # hovering at the initial position
                        _, dt_s = self._step_s(now)
                        with self._vehicle_lock:
                            state = vehicle.step(rotorpy_model.VehicleSetpoint(self._initial[0], np.zeros(3),
                                                                               np.zeros(3)), dt_s)
                        self._publish_initial(state.position_m[:2], now)
                    return
                sp, stamp_ns, frame_id = latest
                age_s = (now - stamp_ns) / NS_PER_S
                stale = age_s > SETPOINT_TIMEOUT_S
                gap_s, dt_s = self._step_s(now)
                holding_changed, self._holding = stale != self._holding, stale
            with self._vehicle_lock:
                if stale:  # hold the last position, no feed-forward
                    state = vehicle.step(sp.held(), dt_s)
                else:  # each control period flies the setpoint moved on to that period's start
                    period_s = vehicle.control_period_s
                    periods = max(int(math.floor(dt_s / period_s + 1e-9)), 1)
                    for i in range(periods):
                        state = vehicle.step(sp.moved_on(age_s - dt_s + i * period_s),
                                             period_s if i < periods - 1 else dt_s - (periods - 1) * period_s)
            q = state.quaternion_xyzw
            yaw = math.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
            self._pub_pose.publish(vehicle_pose_to_ros(state.position_m[:2], float(state.position_m[2]), yaw, frame_id, now))
            if gap_s is not None and gap_s > TICK_GAP_WARN_S:
                self.get_logger().warning(f"{gap_s:.2f} s since the previous step (rate {self._param('rate_hz'):g} Hz): "
                                          f"the process was held up (integrated as {dt_s:.2f} s)",
                                          throttle_duration_sec=5.0)
            if holding_changed and stale:
                self.get_logger().warning(f"no setpoint_trajectory for {age_s:.2f} s: holding the last position")
            elif holding_changed:
                self.get_logger().info("setpoint_trajectory resumed: flying it")
        except Exception as exc:  # never raise out of a timer
            log_callback_error(self, "follower step", exc)

    @property
    def rotorpy_vehicle(self) -> Optional[rotorpy_model.RotorPyVehicle]:
        """The RotorPy vehicle with ``vehicle_model: rotorpy`` (its true state, for tests), else None."""
        return self._rotorpy

    @property
    def vehicle(self) -> SimulatedVehicle:
        """The simulated vehicle (its true position and velocity, for tests)."""
        return self._vehicle


def main(args: Optional[list[str]] = None) -> int:
    return run_node(FollowerNode, "follower", num_threads=2, args=args)


if __name__ == "__main__":
    sys.exit(main())
