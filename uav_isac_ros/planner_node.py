"""The planner node: ROS glue around ``uav_isac_ros.scp.plan`` (CONTRACT section 3).

Parameters in, one core call, messages out. Run it with
``ros2 run uav_isac_ros planner --ros-args --params-file config/params.yaml``
(or ``.venv/bin/planner``); without a parameter file the defaults are the
values of the installed ``config/params.yaml``.
"""
from __future__ import annotations

import math
import sys
import threading
from typing import Any, Optional

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped as RosPolygonInstanceStamped
from geometry_msgs.msg import PolygonStamped as RosPolygonStamped
from geometry_msgs.msg import PoseArray as RosPoseArray
from nav_msgs.msg import Path as RosPath
from std_msgs.msg import Float64MultiArray as RosFloat64MultiArray
from std_srvs.srv import Trigger as RosTrigger

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import (boundary_to_ros, path_to_ros, points_to_ros, polygon_from_ros, schedule_to_ros,
                                      time_to_ros, users_from_ros)
from msg_adapters.parameters import PLANNER_KEYS, check_parameter, flag_descriptor, positive_descriptor, scenario_values

from .node_main import DROPPED, convert_input, declare_scenario_parameters, latched_qos, run_node
from .regions import Polygon
from .result import PlanResult
from .scenario import Scenario, ScenarioError
from .scp import plan

OMEGA_BOUNDARY_POINTS = 90


class PlanCancelled(Exception):
    """The node is shutting down: stop the running plan at its next iteration."""


class PlannerNode(Node):
    """Plans the UAV trajectory and schedule for the current users, regions and parameters."""

    def __init__(self, node_name: str = "planner", **kwargs: Any):
        """Create the planner.

        Subscriptions (latched: reliable + transient local):
          ``users`` (geometry_msgs/PoseArray, depth 1): all ground users, replaces the previous set;
            an empty PoseArray is accepted as "no users" (``~/plan`` then fails with "no users").
          ``sensing_regions`` (geometry_msgs/PolygonInstanceStamped, depth 32): one region per
            ``polygon.id``; an empty polygon removes that id.
          A message with a non-finite coordinate, a wrong ``frame_id`` or a polygon the core refuses
          (fewer than 3 vertices, degenerate, self-intersecting) is dropped with a warning naming the
          problem; the previous valid input stays.
        Service:
          ``~/plan`` (std_srvs/Trigger): plan with a snapshot of the inputs and parameters; the answer
            is the one-line summary or the reason of failure; "busy" at once while a plan runs.
        Publications (latched, depth 1), all stamped with the publication time:
          ``trajectory`` (nav_msgs/Path): N poses, header.stamp = period start = the time of publication,
            pose n stamped start + n*slot, z = altitude, orientation = heading toward the next pose.
          ``schedule`` (std_msgs/Float64MultiArray): N x K shares, layout dims ``slot``, ``user``.
          ``deployment_region`` (geometry_msgs/PolygonStamped): boundary of Omega.
          ``reference_targets`` (geometry_msgs/PoseArray): the reference target set F.
          ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, volatile): status ``planner: scp`` at the
            start of a plan, after every iteration (iteration, objective, max_crb_m2, state, ...) and at its end.
          On failure nothing but diagnostics is published: the last good outputs stay latched.
        Parameters:
          every scalar scenario key (``msg_adapters.parameters.scalar_descriptor``: description with unit,
            range), defaults from the installed ``config/params.yaml``, solver keys ``method``,
            ``max_iterations``, ``tolerance``, ``time_limit_s`` with the core's defaults, and
            ``detection_snr_db`` (NaN: unused; finite: overrides ``detection_radius_m``); validated on
            set with the core's ``check_scalar``;
          ``auto_replan`` (bool, false): replan when users or regions change, warm-started from the active
            trajectory (the core keeps it only if it still passes the exact check);
          ``auto_replan_delay_s`` (double, 1.0): debounce of ``auto_replan``.
        ``kwargs`` go to ``rclpy.node.Node`` (``context``, ``namespace``, ``parameter_overrides``, ...).
        """
        super().__init__(node_name, **kwargs)
        self._state_lock = threading.Lock()
        self._plan_lock = threading.Lock()
        self._cancel = threading.Event()
        self._users: Optional[np.ndarray] = None  # None: never received; (0, 2): the empty set
        self._regions: dict[int, Polygon] = {}
        self._active: Optional[PlanResult] = None
        self._replan_timer = None
        self._replan_pending = False
        self._declare_parameters()

        self._plan_group = ReentrantCallbackGroup()  # ~/plan and auto-replan: may run while another is refused
        self._io_group = MutuallyExclusiveCallbackGroup()  # input subscriptions
        self.create_subscription(RosPoseArray, "users", self._on_users, latched_qos(1), callback_group=self._io_group)
        self.create_subscription(RosPolygonInstanceStamped, "sensing_regions", self._on_region, latched_qos(32),
                                 callback_group=self._io_group)
        self._pub_path = self.create_publisher(RosPath, "trajectory", latched_qos())
        self._pub_schedule = self.create_publisher(RosFloat64MultiArray, "schedule", latched_qos())
        self._pub_omega = self.create_publisher(RosPolygonStamped, "deployment_region", latched_qos())
        self._pub_reference = self.create_publisher(RosPoseArray, "reference_targets", latched_qos())
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/plan", self._on_plan, callback_group=self._plan_group)
        self.get_logger().info(f"planner ready (defaults from {self._defaults_path}); call {self.resolve_service_name('~/plan')}")

    # -- parameters ---------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._defaults_path = declare_scenario_parameters(self, PLANNER_KEYS)
        self.declare_parameter("auto_replan", False, flag_descriptor(
            "auto_replan", "replan when users or sensing regions change (after auto_replan_delay_s)"))
        self.declare_parameter("auto_replan_delay_s", 1.0, positive_descriptor(
            "auto_replan_delay_s", "debounce of auto_replan: quiet time after the last input change [s]"))
        reason = self._check_combination({})
        if reason:
            raise ValueError(reason)

    def _check_combination(self, changes: dict[str, Any]) -> Optional[str]:
        """Cross-key rule checked at set time: localization_slots <= num_slots."""
        names = ("num_slots", "localization_slots")
        if not all(self.has_parameter(n) or n in changes for n in names):
            return None
        get = {n: changes.get(n, self.get_parameter(n).value if self.has_parameter(n) else None) for n in names}
        if get["localization_slots"] > get["num_slots"]:
            return f"scenario key 'localization_slots': must be <= num_slots ({get['num_slots']}), got {get['localization_slots']}"
        return None

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in PLANNER_KEYS:
                reason = check_parameter(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                changes[p.name] = p.value
            elif p.name == "auto_replan_delay_s" and not (isinstance(p.value, float) and math.isfinite(p.value) and p.value > 0):
                return SetParametersResult(successful=False, reason=f"auto_replan_delay_s must be a finite number > 0, got {p.value!r}")
        reason = self._check_combination(changes)
        return SetParametersResult(successful=reason is None, reason=reason or "")

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    # -- inputs -------------------------------------------------------------------------------------
    def _on_users(self, msg: RosPoseArray) -> None:
        users = convert_input(self, "users", "users", lambda: users_from_ros(msg, self._param("frame_id")))
        if users is DROPPED:
            return
        with self._state_lock:
            changed = self._users is None or not np.array_equal(self._users, users)
            self._users = users
        self.get_logger().info(f"users: {users.shape[0]} ground users" + ("" if users.shape[0] else " (empty set: ~/plan will fail)"))
        if changed:
            self._input_changed()

    def _on_region(self, msg: RosPolygonInstanceStamped) -> None:
        parsed = convert_input(self, "sensing_regions", "regions", lambda: polygon_from_ros(msg, self._param("frame_id")))
        if parsed is DROPPED:
            return
        region_id, polygon = parsed
        with self._state_lock:
            before = self._regions.get(region_id)
            if polygon is None:
                self._regions.pop(region_id, None)
            else:
                self._regions[region_id] = polygon
            count = len(self._regions)
        what = f"removed region {region_id}" if polygon is None else f"region {region_id}: {len(polygon.vertices_m)} vertices"
        self.get_logger().info(f"sensing_regions: {what} ({count} regions)")
        if before != polygon:
            self._input_changed()

    def _input_changed(self) -> None:
        if not self._param("auto_replan"):
            return
        with self._state_lock:
            if self._replan_timer is not None:
                self._replan_timer.cancel()
                self.destroy_timer(self._replan_timer)
            self._replan_timer = self.create_timer(self._param("auto_replan_delay_s"), self._on_replan_timer,
                                                   callback_group=self._plan_group)

    def _on_replan_timer(self) -> None:
        with self._state_lock:
            if self._replan_timer is not None:
                self._replan_timer.cancel()
        try:
            ok, message = self._plan_once(warm_start=True, replan=True)
        except Exception as exc:
            self.get_logger().error(f"auto replan failed: {exc!r}")
            return
        self.get_logger().info(f"auto replan: {message}" + (" (replans when the running plan ends)" if not ok and
                                                             message.startswith("busy") else ""))

    # -- planning -----------------------------------------------------------------------------------
    def _on_plan(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        try:
            response.success, response.message = self._plan_once(warm_start=False)
        except Exception as exc:  # never raise out of a callback
            self.get_logger().error(f"~/plan failed: {exc!r}")
            response.success, response.message = False, f"failed: internal error: {exc!r}"
        return response

    def _snapshot(self) -> tuple[Optional[Scenario], str]:
        """The scenario of the current inputs and parameters, or the reason there is none."""
        with self._state_lock:
            users = None if self._users is None else self._users.copy()
            regions = dict(self._regions)
        if users is None or users.shape[0] == 0:
            topic = self.resolve_topic_name("users")
            return None, f"no users: publish at least one ground user on {topic} (geometry_msgs/PoseArray)" + (
                "" if users is None else "; the last users message was empty")
        if not regions:
            return None, (f"no region: publish at least one polygon on {self.resolve_topic_name('sensing_regions')} "
                          f"(geometry_msgs/PolygonInstanceStamped)")
        values = scenario_values({k: self._param(k) for k in PLANNER_KEYS})
        values["users"] = users.tolist()
        values["sensing_regions"] = [{"polygon": [list(v) for v in regions[k].vertices_m]} for k in sorted(regions)]
        try:
            return Scenario.from_dict(values), ""
        except ScenarioError as exc:
            return None, f"bad scenario: {exc}"

    def _plan_once(self, warm_start: bool, replan: bool = False) -> tuple[bool, str]:
        """Run one plan unless one is running; returns (success, one-line message).

        An auto-replan that finds a plan running is not lost: it marks itself pending
        (before trying the lock, so the running plan's ``finally`` cannot miss it) and
        the running plan restarts the debounce when it ends.
        """
        if replan:
            self._replan_pending = True
        if not self._plan_lock.acquire(blocking=False):
            self._publish_state("busy", diag.WARN, "plan request refused: a plan is running")
            return False, "busy: a plan is already running"
        self._replan_pending = False  # this plan takes the latest inputs
        try:
            return self._plan_locked(warm_start)
        finally:
            self._plan_lock.release()
            if self._replan_pending and not self._cancel.is_set():
                self._replan_pending = False
                self._input_changed()

    def _plan_locked(self, warm_start: bool) -> tuple[bool, str]:
        scenario, reason = self._snapshot()
        if scenario is None:
            self._publish_state("failed", diag.ERROR, reason)
            self.get_logger().warning(f"plan refused: {reason}")
            return False, reason
        initial = None
        if warm_start and self._active is not None and self._active.xy_m.shape == (scenario.num_slots, 2):
            initial = self._active.xy_m
        self._publish_state("started", diag.OK, f"planning for {scenario.num_users} users, {len(scenario.region.parts)} regions"
                            + (" (warm start)" if initial is not None else ""))
        try:
            result = plan(scenario, progress=lambda rec: self._on_progress(rec, scenario.crb_max_m2), initial_xy_m=initial)
        except PlanCancelled:
            return False, "cancelled: the node is shutting down"
        except Exception as exc:  # a solver crash must not take the node down
            message = f"failed: solver failure: {exc!r}"
            self.get_logger().error(message)
            self._publish_state("failed", diag.ERROR, message)
            return False, message
        message = result.summary()
        if not result.feasible:
            self.get_logger().warning(f"plan failed, keeping the previous outputs: {message}")
            self._publish_state("failed", diag.ERROR, message)
            return False, message
        self._publish_outputs(result)
        self._publish_state("done", diag.OK, message, result.scp_iterations, result.min_throughput_bits_per_hz, result.max_crb_m2)
        self.get_logger().info(f"plan: {message}")
        return True, message

    def _on_progress(self, record, crb_max: float) -> None:
        if self._cancel.is_set():
            raise PlanCancelled()
        self._pub_diag.publish(diag.array_to_ros([diag.iteration_status(record, crb_max, self.get_fully_qualified_name())],
                                                 self.get_clock().now().to_msg()))

    def _publish_state(self, state: str, level: bytes, message: str, iteration: int = -1,
                       objective: float = float("nan"), max_crb_m2: float = float("nan")) -> None:
        status = diag.plan_state_status(state, level, message, iteration, objective, max_crb_m2, self.get_fully_qualified_name())
        self._pub_diag.publish(diag.array_to_ros([status], self.get_clock().now().to_msg()))

    def _publish_outputs(self, result: PlanResult) -> None:
        """Publish a PlanResult (every trajectory in one passed the core's exact check)."""
        frame = result.scenario.frame_id
        start_ns = self.get_clock().now().nanoseconds
        path = path_to_ros(result.xy_m, result.scenario.altitude_m, start_ns, result.slot_s, frame)
        schedule = schedule_to_ros(result.schedule)
        omega = boundary_to_ros(result.omega.boundary_polygon(OMEGA_BOUNDARY_POINTS), frame, start_ns)
        reference = points_to_ros(result.reference_targets_m, frame, start_ns)
        with self._state_lock:
            self._active = result
        self._pub_path.publish(path)
        self._pub_schedule.publish(schedule)
        self._pub_omega.publish(omega)
        self._pub_reference.publish(reference)
        self.get_logger().info(f"published trajectory ({result.xy_m.shape[0]} poses, period start "
                               f"{time_to_ros(start_ns).sec}.{time_to_ros(start_ns).nanosec:09d})")

    @property
    def active_result(self) -> Optional[PlanResult]:
        """The PlanResult whose outputs are published (None before the first successful plan)."""
        return self._active

    def destroy_node(self) -> None:
        """Stop a running plan at its next iteration, wait for it (10 s at most), then destroy."""
        self._cancel.set()
        if self._plan_lock.acquire(timeout=10.0):
            self._plan_lock.release()
        super().destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    return run_node(PlannerNode, "planner", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
