"""The planner node: ROS glue around ``uav_isac_ros.planner.plan`` (CONTRACT sections 3, 4).

Parameters in, one core call, messages out. Every re-plan continues the active
trajectory: the new one takes over at ``t_s = now + switch_lead_s`` from the
position the old one commands then; when and from where is decided by
``uav_isac_ros.operations.switching``, the scenario is assembled by
``msg_adapters.scenario_inputs``. Run it with
``ros2 run uav_isac_ros planner --ros-args --params-file config/params.yaml``
(or ``.venv/bin/planner``); without a parameter file the defaults are the values
of the installed ``config/params.yaml``.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
from rcl_interfaces.msg import ParameterEvent as RosParameterEvent
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped as RosPolygonInstanceStamped
from geometry_msgs.msg import PolygonStamped as RosPolygonStamped
from geometry_msgs.msg import PoseArray as RosPoseArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import TwistStamped as RosTwistStamped
from nav_msgs.msg import Path as RosPath
from sensor_msgs.msg import NavSatFix as RosNavSatFix
from std_msgs.msg import Float64MultiArray as RosFloat64MultiArray
from std_srvs.srv import Trigger as RosTrigger
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import (boundary_to_ros, origin_to_ros, path_to_ros, points_to_ros, polygon_from_ros,
                                      schedule_to_ros, setpoint_to_ros, stamp_to_text, time_to_ros, trajectory_timed_to_ros,
                                      users_from_ros, vehicle_pose_from_ros)
from msg_adapters.parameters import (MODEL_KEYS, PLAN_PARAMETERS_TOPIC, PLANNER_KEYS, check_parameter, flag_descriptor,
                                     origin_descriptor, origin_parameter_error, plan_parameters_to_ros,
                                     positive_descriptor, text_descriptor)
from msg_adapters.scenario_inputs import scenario_from_inputs
from msg_adapters.tracking import setpoint_velocity_to_ros, tracking_status

from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingMonitor
from uav_isac_ros.geo.origin import ORIGIN_KEYS
from uav_isac_ros.model.loop import NS_PER_S, Loop, leg_velocities_mps, slots_at
from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.nodes.base import (DROPPED, ManagedNode, convert_input, declare_scenario_parameters, latched_qos, run_node,
                                     vehicle_pose_qos)
from uav_isac_ros.operations.plan_store import default_state_dir, load_plan, save_plan
from uav_isac_ros.operations.switching import (Switch, SwitchKind, decide_switch, failure_hint, late_by_s,
                                               needs_unpinned_plan, next_overrun_s, planned_scenario, unpinned_text)
from uav_isac_ros.planner import PlanResult, PlanStatus, ReasonCode
from uav_isac_ros.planner.worker import PlanWorker
from uav_isac_ros.scenario import Scenario, combination_error

OMEGA_BOUNDARY_POINTS = 90
SETPOINT_GAP_WARN_S = 0.5  # a longer pause between two setpoints is logged (PX4 leaves OFFBOARD below 2 Hz)
MIN_SWITCH_LEAD_S = 1.0


@dataclass(frozen=True)
class Published:
    """The trajectory on ``trajectory`` now: the plan and when its period started."""

    result: PlanResult
    loop: Loop
    frame_id: str
    altitude_m: float

    def velocity_at(self, t_ns: int) -> np.ndarray:
        """The commanded velocity at time t (2,): the constant velocity of leg n, n the slot of t (the
        ``trajectory_timed`` velocity of point n)."""
        n = slots_at(np.array([t_ns]), self.loop.start_ns, self.loop.slot_s, self.loop.num_slots)[0]
        return leg_velocities_mps(self.loop.xy_m, self.loop.slot_s)[n]

    @property
    def tolerance_m(self) -> float:
        """``tracking_tolerance_m`` the plan was planned (and proven) with."""
        return float(getattr(self.result.scenario, "tracking_tolerance_m", 0.0))


@dataclass(frozen=True)
class Outputs:
    """The messages of one plan, ready to publish."""

    published: Published
    plan_parameters: RosParameterEvent
    path: RosPath
    timed: RosMultiDOFJointTrajectory
    origin: Optional[RosNavSatFix]  # with a geo-referenced plan
    schedule: RosFloat64MultiArray
    omega: RosPolygonStamped
    reference: RosPoseArray


class PlannerNode(ManagedNode):
    """Plans the UAV trajectory and schedule for the current users, regions and parameters."""

    def __init__(self, node_name: str = "planner", **kwargs: Any):
        """Create the planner (a managed node: with ``autostart`` it configures and activates itself).

        Subscriptions (latched: reliable + transient local), taken in every lifecycle state:
          ``users`` (geometry_msgs/PoseArray, depth 1): all ground users, replaces the previous set;
            an empty PoseArray is accepted as "no users" (``~/plan`` then fails with "no users").
          ``sensing_regions`` (geometry_msgs/PolygonInstanceStamped, depth 32): one region per
            ``polygon.id``; an empty polygon removes that id.
          A message with a non-finite coordinate, a wrong ``frame_id`` or a polygon the core refuses
          (fewer than 3 vertices, degenerate, self-intersecting) is dropped with a warning naming the
          problem; the previous valid input stays.
        Services:
          ``~/plan`` (std_srvs/Trigger): plan with a snapshot of the inputs and parameters; a re-plan switches
            continuously at ``now + switch_lead_s`` and answers after the new trajectory is published;
            "busy" at once while a plan runs, "inactive" when the node is not active.
          ``~/cancel`` (std_srvs/Trigger): stop the running plan (it answers "cancelled"; nothing is published).
          ``~/get_state``, ``~/change_state``, ... (lifecycle_msgs): the managed-node services.
        Publications (latched, depth 1), all stamped with the trajectory's period start:
          ``trajectory`` (nav_msgs/Path): N poses, header.stamp = period start, pose n stamped start + n*slot,
            z = altitude, orientation = heading toward the next pose.
          ``trajectory_timed`` (trajectory_msgs/MultiDOFJointTrajectory): the same loop for trajectory-tracking
            controllers: one point per slot, transform = pose, velocity = the leg's velocity, time_from_start = n*slot.
          ``origin`` (sensor_msgs/NavSatFix): the plan frame's (0, 0), when the plan has an origin.
          ``schedule`` (std_msgs/Float64MultiArray): N x K shares, layout dims ``slot``, ``user``.
          ``deployment_region`` (geometry_msgs/PolygonStamped): boundary of Omega.
          ``reference_targets`` (geometry_msgs/PoseArray): the reference target set F.
          ``plan_parameters`` (rcl_interfaces/ParameterEvent): the scenario's scalar parameters the trajectory
            was planned with, stamp = its period start (the sensing node judges requests with them).
        Other publications:
          ``setpoint`` (geometry_msgs/PoseStamped, reliable, depth 10, at ``setpoint_rate_hz`` while active):
            the commanded position p(now) and heading of the published trajectory.
          ``setpoint_velocity`` (geometry_msgs/TwistStamped, reliable, depth 10, with every ``setpoint``, same stamp):
            the commanded velocity, the constant velocity of the leg flown at that time (the feed-forward).
          ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, depth 10): status ``planner: <method>`` once a second
            while the node exists (state idle, running, waiting, inactive, unconfigured) and at every plan
            event (started, planning (one per iteration), done, failed, busy, cancelled).
          ``/diagnostics`` status ``planner: tracking`` once a second (and at once when a slot is first flown
            outside its disc): ``error_m``, ``max_error_m``, ``tolerance_m``, ``slots_outside``, ``poses_judged``;
            OK, WARN ("the guarantee does not cover slots ...") or STALE (no ``vehicle_pose`` for 1 s after one
            was seen); decided by ``uav_isac_ros.flight.tracking_monitor``.
          On failure nothing but diagnostics is published: the last good outputs stay latched.
        Subscription ``vehicle_pose`` (geometry_msgs/PoseStamped, best effort, volatile, depth 10), in every
          lifecycle state: the flown position, in the plan's frame (before a plan: ``frame_id``); a pose in another
          frame, with a non-finite coordinate or a zero stamp is dropped with a warning (throttled: every 5 s).
        Parameters:
          every scalar scenario key (``msg_adapters.parameters.scalar_descriptor``: description with unit,
            range), defaults from the installed ``config/params.yaml``, solver keys ``method``,
            ``max_iterations``, ``tolerance``, ``time_limit_s`` with the core's defaults, and
            ``detection_snr_db`` (NaN: unused; finite: overrides ``detection_radius_m``); validated on
            set with the core's ``check_scalar``;
          ``auto_replan`` (bool, false): replan when users, regions or scenario parameters change;
          ``auto_replan_delay_s`` (double, 1.0): debounce of ``auto_replan``;
          ``switch_lead_s`` (double, 5.0, >= 1): a re-plan's new trajectory starts at the first pose time of the
            old one at least this long after the request; the plan's time limit is half of it, and the lead is
            max(switch_lead_s, switch_lead_s / 2 + 2 overrun + 0.5 s), overrun = how far recent plans ran past their
            limit (the core checks it between iterations); a plan that still ends after the switch
            time publishes nothing and fails (auto_replan retries);
          ``setpoint_rate_hz`` (double, 10.0, > 0): rate of ``setpoint``;
          ``origin_lat_deg``, ``origin_lon_deg``, ``origin_alt_m`` (double, NaN: none): the WGS84 origin of the plan
            frame (ENU tangent plane; all three or none, CONTRACT section 5);
          ``state_dir`` (string, read-only, "": ``$ROS_HOME/uav_isac_ros/<fully qualified name>/``): where the active
            plan is kept, written atomically at every publication;
          ``restore_plan`` (bool, true, read-only): on activation, publish the kept plan again, unchanged (same
            stamps and poses), so setpoints resume and the next re-plan continues it; a kept plan that is
            unreadable, planned with other parameters or no longer proven is reported and ignored;
          ``worker_memory_limit_mb`` (double, 0: none): address-space cap of the planning worker process (each plan
            solves in a worker: a plan that needs more fails cleanly; a worker that dies fails its plan only);
          ``autostart`` (bool, true, read-only): configure and activate at start.
        ``kwargs`` go to ``rclpy.node.Node`` (``context``, ``namespace``, ``parameter_overrides``, ...).
        """
        super().__init__(node_name, **kwargs)
        self._state_lock = threading.Lock()
        self._plan_lock = threading.Lock()
        self._cancel_mutex = threading.Lock()  # guards _plan_running with the cancel flag: no cancel is lost
        self._plan_running = False
        self._cancel = threading.Event()
        self._cancel_reason = ""
        self._users: Optional[np.ndarray] = None  # None: never received; (0, 2): the empty set
        self._regions: dict[int, Polygon] = {}
        self._published: Optional[Published] = None
        self._published_late_ms = 0.0  # publication time - period start of the last trajectory
        self._overrun_s = 0.0  # how far recent re-plans ran past their time limit (decays by half per plan)
        self._last_record = None  # the running plan's latest IterationRecord
        self._last_switch: dict[str, Any] = {"switch": "none"}
        self._phase = "idle"  # idle, running, waiting (for the switch time)
        self._replan_timer = None
        self._replan_pending = False
        self._setpoint_timer = None
        self._setpoint_last_s: Optional[float] = None  # monotonic time of the last setpoint published
        self._worker = PlanWorker()  # the process starts at configure (in the background)
        self._tracking = TrackingMonitor()
        self._tracking_lock = threading.Lock()
        self._tracking_level = TrackingLevel.OK  # the level last published (a new WARN is published at once)
        self._declare_parameters()
        self._state_dir = Path(self._param("state_dir") or default_state_dir(self.get_fully_qualified_name()))
        limit = float(self._param("worker_memory_limit_mb"))
        self._worker.set_memory_limit(limit if limit > 0 else None)

        self._plan_group = ReentrantCallbackGroup()  # ~/plan and auto-replan: may run while another is refused
        self._io_group = MutuallyExclusiveCallbackGroup()  # input subscriptions
        self._cancel_group = MutuallyExclusiveCallbackGroup()  # ~/cancel answers during a plan
        self._status_group = MutuallyExclusiveCallbackGroup()  # setpoint and the 1 Hz status
        self._pose_group = MutuallyExclusiveCallbackGroup()  # vehicle_pose (20 Hz or more: never behind a plan's input)
        self.create_subscription(RosPoseArray, "users", self._on_users, latched_qos(1), callback_group=self._io_group)
        self.create_subscription(RosPolygonInstanceStamped, "sensing_regions", self._on_region, latched_qos(32),
                                 callback_group=self._io_group)
        self._pub_path = self.create_publisher(RosPath, "trajectory", latched_qos())
        self._pub_timed = self.create_publisher(RosMultiDOFJointTrajectory, "trajectory_timed", latched_qos())
        self._pub_origin = self.create_publisher(RosNavSatFix, "origin", latched_qos())
        self._pub_schedule = self.create_publisher(RosFloat64MultiArray, "schedule", latched_qos())
        self._pub_omega = self.create_publisher(RosPolygonStamped, "deployment_region", latched_qos())
        self._pub_reference = self.create_publisher(RosPoseArray, "reference_targets", latched_qos())
        self._pub_plan_parameters = self.create_publisher(RosParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos())
        self._pub_setpoint = self.create_publisher(RosPoseStamped, "setpoint", 10)
        self._pub_setpoint_velocity = self.create_publisher(RosTwistStamped, "setpoint_velocity", 10)
        self.create_subscription(RosPoseStamped, "vehicle_pose", self._on_vehicle_pose, vehicle_pose_qos(),
                                 callback_group=self._pose_group)
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/plan", self._on_plan, callback_group=self._plan_group)
        self.create_service(RosTrigger, "~/cancel", self._on_cancel, callback_group=self._cancel_group)
        self.create_timer(1.0, self._publish_heartbeat, callback_group=self._status_group)
        self.ready_text = f"planner ready (defaults from {self._defaults_path}); call {self.resolve_service_name('~/plan')}"
        self.start_lifecycle()

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        reason = self._check_combination({})
        if reason:
            self.get_logger().error(f"configure failed: {reason}")
            return TransitionCallbackReturn.FAILURE
        self.on_configure_worker()
        return TransitionCallbackReturn.SUCCESS

    def on_configure_worker(self) -> None:
        """Start the planning worker in the background (its imports take a second; the first plan waits for it)."""
        threading.Thread(target=self._start_worker, name="planner-worker-start", daemon=True).start()

    def _start_worker(self) -> None:
        try:
            self._worker.warm_up()
        except Exception as exc:  # noqa: BLE001 - the first plan tries again and fails with the reason
            self.get_logger().warning(f"planning worker did not start: {exc}")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = True
        if self._published is None and self._param("restore_plan"):
            self._restore_kept_plan()
        self._start_setpoint()
        self.get_logger().info(f"active: {self.resolve_service_name('~/plan')} plans")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        self._stop_setpoint()
        self._cancel_running("the planner was deactivated")
        self.get_logger().info("inactive: ~/plan answers 'inactive'")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_shutdown(state)  # stops serving first: a plan that ends now publishes nothing
        self._stop_setpoint()
        self._cancel_running("the planner is shutting down")
        return result

    # -- parameters ---------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._defaults_path = declare_scenario_parameters(self, PLANNER_KEYS)
        self.declare_parameter("auto_replan", False, flag_descriptor(
            "auto_replan", "replan when users, sensing regions or scenario parameters change (after auto_replan_delay_s)"))
        self.declare_parameter("auto_replan_delay_s", 1.0, positive_descriptor(
            "auto_replan_delay_s", "debounce of auto_replan: quiet time after the last change [s]"))
        lead = positive_descriptor("switch_lead_s", "a re-plan's trajectory takes over this long after the request; "
                                                    "the plan's time limit ends before [s]")
        lead.additional_constraints = f">= {MIN_SWITCH_LEAD_S:g}"
        lead.floating_point_range[0].from_value = MIN_SWITCH_LEAD_S
        self.declare_parameter("switch_lead_s", 5.0, lead)
        self.declare_parameter("setpoint_rate_hz", 10.0, positive_descriptor(
            "setpoint_rate_hz", "rate of the setpoint topic (commanded position and heading) [Hz]"))
        self.declare_parameter("state_dir", "", text_descriptor(
            "state_dir", "folder of the kept plan (empty: $ROS_HOME/uav_isac_ros/<node's fully qualified name>/)",
            read_only=True))
        self.declare_parameter("restore_plan", True, flag_descriptor(
            "restore_plan", "on activation, publish the kept plan again (same stamps and poses)", read_only=True))
        memory = positive_descriptor("worker_memory_limit_mb", "address-space cap of the planning worker [MB]; 0: none")
        memory.floating_point_range[0].from_value = 0.0
        memory.additional_constraints = ">= 0 (0: no cap)"
        self.declare_parameter("worker_memory_limit_mb", 0.0, memory)
        for key in ORIGIN_KEYS:
            self.declare_parameter(key, float("nan"), origin_descriptor(key))
        self.declare_autostart()
        reason = self._check_combination({})
        if reason:
            raise ValueError(reason)

    def _check_combination(self, changes: dict[str, Any]) -> Optional[str]:
        """The scenario's rules between keys (``scenario.combination_error``), checked at set time."""
        values = {n: self.get_parameter(n).value for n in PLANNER_KEYS if self.has_parameter(n)}
        error = combination_error({**values, **changes})
        return str(error) if error is not None else None

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in PLANNER_KEYS:
                reason = check_parameter(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                changes[p.name] = p.value
            elif p.name == "worker_memory_limit_mb":
                if not (isinstance(p.value, float) and math.isfinite(p.value) and p.value >= 0.0):
                    return SetParametersResult(successful=False, reason=f"worker_memory_limit_mb must be a finite double "
                                                                        f">= 0 (0: no cap), got {p.value!r}")
            elif p.name in ORIGIN_KEYS:
                reason = origin_parameter_error(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
            elif p.name in ("auto_replan_delay_s", "setpoint_rate_hz", "switch_lead_s"):
                low = MIN_SWITCH_LEAD_S if p.name == "switch_lead_s" else 0.0
                if not (isinstance(p.value, float) and math.isfinite(p.value) and p.value > low
                        or p.name == "switch_lead_s" and isinstance(p.value, float) and p.value == low):
                    bound = f">= {low:g}" if p.name == "switch_lead_s" else "> 0"
                    return SetParametersResult(successful=False,
                                               reason=f"{p.name} must be a finite number {bound} (a double: write 5.0, "
                                                      f"not 5), got {p.value!r}")
        reason = self._check_combination(changes)
        return SetParametersResult(successful=reason is None, reason=reason or "")

    def _after_set_parameters(self, params: list) -> None:
        names = {p.name for p in params}
        if "worker_memory_limit_mb" in names:
            limit = float(self._param("worker_memory_limit_mb"))
            self._worker.set_memory_limit(limit if limit > 0 else None)
        if "setpoint_rate_hz" in names and self._serving:
            self._start_setpoint()
        if names & set(PLANNER_KEYS) and self.has_parameter("auto_replan") and self._param("auto_replan"):
            self._input_changed()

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
            ok, message = self._plan_once(replan=True)
        except Exception as exc:
            self.get_logger().error(f"auto replan failed: {exc!r}")
            return
        self.get_logger().info(f"auto replan: {message}" + (" (replans when the running plan ends)" if not ok and
                                                             message.startswith("busy") else ""))

    # -- planning -----------------------------------------------------------------------------------
    def _on_plan(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        try:
            response.success, response.message = self._plan_once()
        except Exception as exc:  # never raise out of a callback
            self.get_logger().error(f"~/plan failed: {exc!r}")
            response.success, response.message = False, f"failed: internal error: {exc!r}"
        return response

    def _on_cancel(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        if self._cancel_running("~/cancel was called"):
            response.success, response.message = True, "cancelling the running plan (it answers 'cancelled')"
        else:
            response.success, response.message = False, "no plan is running"
        return response

    def _cancel_running(self, reason: str) -> bool:
        """Ask the running plan (or its wait for the switch time) to stop; False if none runs.

        Under ``_cancel_mutex`` with the plan's own start, so a cancel is either seen by the plan or
        answered "no plan is running", never acknowledged and then cleared.
        """
        with self._cancel_mutex:
            if not self._plan_running:
                return False
            self._cancel_reason = reason
            self._cancel.set()
            return True

    def _snapshot(self) -> tuple[Optional[Scenario], str]:
        """The scenario of the current inputs and parameters, or the reason there is none."""
        with self._state_lock:
            users = None if self._users is None else self._users.copy()
            regions = dict(self._regions)
        return scenario_from_inputs({k: self._param(k) for k in PLANNER_KEYS + ORIGIN_KEYS}, users, regions,
                                    self.resolve_topic_name("users"), self.resolve_topic_name("sensing_regions"))

    def _plan_once(self, replan: bool = False) -> tuple[bool, str]:
        """Run one plan unless one is running; returns (success, one-line message).

        An auto-replan that finds a plan running is not lost: it marks itself pending
        (before trying the lock, so the running plan's ``finally`` cannot miss it) and
        the running plan restarts the debounce when it ends.
        """
        if not self._serving:
            state = self.lifecycle_state()
            self._publish_state("failed", diag.WARN, f"plan request refused: the planner is {state}")
            return False, self.inactive_text("planner")
        if replan:
            self._replan_pending = True
        if not self._plan_lock.acquire(blocking=False):
            self._publish_state("busy", diag.WARN, "plan request refused: a plan is running")
            return False, "busy: a plan is already running"
        self._replan_pending = False  # this plan takes the latest inputs
        with self._cancel_mutex:
            self._cancel.clear()
            self._cancel_reason = ""
            self._plan_running = True
        self._phase = "running"
        try:
            if not self._serving:  # deactivated between the check above and the lock: on_deactivate set it first
                return False, f"inactive: the planner is {self.lifecycle_state()}"
            return self._plan_locked()
        finally:
            with self._cancel_mutex:
                self._plan_running = False
            self._phase = "idle"
            self._last_record = None
            self._plan_lock.release()
            if self._replan_pending and self._serving:  # destroy_node clears _serving first
                self._replan_pending = False
                self._input_changed()

    def _plan_locked(self) -> tuple[bool, str]:
        scenario, reason = self._snapshot()
        if scenario is None:
            self._publish_state("failed", diag.ERROR, reason)
            self.get_logger().warning(f"plan refused: {reason}")
            return False, reason
        began = time.monotonic()
        prev = self._published
        decision = decide_switch(prev.loop if prev is not None else None, prev.frame_id if prev is not None else "",
                                 scenario, self.get_clock().now().nanoseconds, float(self._param("switch_lead_s")),
                                 self._overrun_s)
        switch, kind, why = decision.switch, decision.kind, decision.why
        planned = planned_scenario(scenario, switch)
        what = (f"planning for {scenario.num_users} users, {len(scenario.region.parts)} regions; " +
                (f"switch at {switch.time_ns / 1e9:.3f} s from ({switch.fixed_start_m[0]:.2f}, {switch.fixed_start_m[1]:.2f}) m,"
                 f" time limit {planned.time_limit_s:g} s" if switch is not None else why))
        self._publish_state("started", diag.OK, what)
        result = self._run(planned, switch)
        if result is None:
            return False, self._cancelled_text()
        if needs_unpinned_plan(switch, result):
            why, kind = unpinned_text(switch, result), SwitchKind.DISCONTINUOUS
            self.get_logger().warning(why)
            self._publish_state("started", diag.WARN, why)
            switch = None
            result = self._run(scenario, None, warm_xy_m=self._published.loop.resampled(
                self.get_clock().now().nanoseconds, scenario.num_slots, scenario.period_s / scenario.num_slots))
            if result is None:
                return False, self._cancelled_text()
        message = result.summary()
        if not result.feasible:
            message += failure_hint(switch, result, planned.time_limit_s)
            self.get_logger().warning(f"plan failed, keeping the previous outputs: {message}")
            self._publish_state("failed", diag.ERROR, message)
            return False, message
        took_s = time.monotonic() - began
        if switch is not None:  # how far past its time limit this plan ran (the next lead allows twice that)
            self._overrun_s = next_overrun_s(self._overrun_s, took_s, planned.time_limit_s)
        outputs = self._prepare_outputs(result, switch.time_ns if switch is not None else None)
        if switch is not None:
            late_s = late_by_s(switch, self.get_clock().now().nanoseconds)
            if late_s is not None:
                message = (f"failed: the plan ended {late_s:.2f} s after its switch time (it took {took_s:.2f} s; the "
                           f"lead was {switch.lead_s:.2f} s): nothing published, the "
                           f"previous trajectory stays; the next re-plan allows {2 * self._overrun_s:.2f} s more")
                self.get_logger().warning(message)
                self._publish_state("failed", diag.ERROR, message)
                self._replan_pending = self._replan_pending or bool(self._param("auto_replan"))
                return False, message
            self._phase = "waiting"
            if not self._wait_until(switch.time_ns):
                self._publish_state("cancelled", diag.WARN, f"cancelled before the switch: {self._cancel_reason}")
                return False, self._cancelled_text()
        if self._should_stop():  # cancelled or deactivated after the solve: an inactive node publishes nothing
            self._publish_state("cancelled", diag.WARN, f"cancelled before publishing: {self._cancel_reason}")
            return False, self._cancelled_text()
        gap = self._publish_outputs(outputs)
        switch_text = self._switch_text(switch, kind, why, gap)
        message = f"{message}; {result.start or 'cold'} start; {switch_text}"
        level = diag.WARN if kind == SwitchKind.DISCONTINUOUS else diag.OK
        self._publish_state("done", level, message, result.accepted_iterations, result.min_throughput_bits_per_hz,
                            result.max_crb_m2, extra={"start": result.start or "cold", **self._last_switch})
        if level == diag.WARN:
            self.get_logger().warning(f"plan: {message}")
        else:
            self.get_logger().info(f"plan: {message}")
        return True, message

    def _run(self, scenario: Scenario, switch: Optional[Switch], warm_xy_m: Optional[np.ndarray] = None
             ) -> Optional[PlanResult]:
        """One core call; None if it was cancelled. A solver crash is a failed result, never an exception."""
        try:
            result = self._worker.plan(scenario, progress=lambda rec: self._on_progress(rec, scenario.crb_max_m2, scenario.method),
                                       initial_xy_m=switch.warm_xy_m if switch is not None else warm_xy_m,
                                       fixed_start_m=switch.fixed_start_m if switch is not None else None,
                                       should_stop=self._should_stop)
        except Exception as exc:  # a solver crash must not take the node down
            message = f"solver failure: {exc!r}"
            self.get_logger().error(message)
            return PlanResult(status=PlanStatus.FAILED, method=scenario.method, scenario=scenario, omega=None, reason=message,
                              reason_code=ReasonCode.SOLVER_FAILURE)
        if result.status == PlanStatus.CANCELLED or self._should_stop():
            self._publish_state("cancelled", diag.WARN, f"cancelled: {self._cancel_reason}")
            return None
        return result

    def _cancelled_text(self) -> str:
        return f"cancelled: {self._cancel_reason or 'the plan was stopped'}"

    def _should_stop(self) -> bool:
        """The core's ``should_stop``: ~/cancel, deactivation, destruction, or the context shutting down (Ctrl-C)."""
        if not self._cancel.is_set() and not self.context.ok():
            self._cancel_reason = "the node is shutting down"
            self._cancel.set()
        return self._cancel.is_set()

    SPIN_LAST_NS = 3_000_000  # the last 3 ms before the switch time are waited without sleeping (timer slack)

    def _wait_until(self, t_ns: int) -> bool:
        """Wait on the node's clock (sim time too: it is read again at least every 0.1 s) until ``t_ns``;
        False if cancelled or shut down. (``Clock.sleep_until`` is not used: it can miss its wake-up.)"""
        clock = self.get_clock()
        while True:
            remaining = t_ns - clock.now().nanoseconds
            if remaining <= 0:
                return True
            if self._should_stop():
                return False
            if remaining <= self.SPIN_LAST_NS:
                time.sleep(0)  # the last few ms without sleeping: timers oversleep by about 1 ms
            else:
                self._cancel.wait(min((remaining - self.SPIN_LAST_NS) / NS_PER_S, 0.1))

    def _switch_text(self, switch: Optional[Switch], kind: SwitchKind, why: str, gap_m: Optional[float]) -> str:
        if switch is None:
            self._last_switch = {"switch": str(kind)}
            return why
        self._last_switch = {"switch": str(kind), "switch_time": stamp_to_text(time_to_ros(switch.time_ns)),
                             "switch_gap_m": gap_m, "switch_published_after_ms": self._published_late_ms,
                             "switch_lead_s": switch.lead_s}
        return (f"continuous switch at {self._published.loop.start_ns / 1e9:.3f} s: |p_new - p_old| = {gap_m:.3f} m "
                f"at publication ({self._published_late_ms:.1f} ms after the switch time)")

    def _on_progress(self, record, crb_max: float, method: str) -> None:
        self._last_record = record
        self._publish_diag(diag.iteration_status(record, crb_max, self.get_fully_qualified_name(), method=method))

    def _publish_diag(self, status) -> None:
        """Publish one status; once the context is shut down (Ctrl-C during a plan) there is nothing to publish to."""
        if not self.context.ok():
            return
        try:
            self._pub_diag.publish(diag.array_to_ros([status], self.get_clock().now().to_msg()))
        except Exception as exc:  # noqa: BLE001 - the context went down between the check and the publish
            if self.context.ok():
                raise
            self.get_logger().debug(f"diagnostics not published at shutdown: {exc!r}")

    def _publish_state(self, state: str, level: bytes, message: str, iteration: int = -1,
                       objective: float = float("nan"), max_crb_m2: float = float("nan"),
                       extra: Optional[dict] = None) -> None:
        self._publish_diag(diag.plan_state_status(state, level, message, iteration, objective, max_crb_m2,
                                                  self.get_fully_qualified_name(), extra=extra,
                                                  method=str(self._param("method"))))

    def _prepare_outputs(self, result: PlanResult, start_ns: Optional[int]) -> "Outputs":
        """The messages of a PlanResult (its trajectory passed the core's exact check) with period start
        ``start_ns`` (None: now), built ahead so that publishing at the switch time is quick."""
        frame = result.scenario.frame_id
        start_ns = self.get_clock().now().nanoseconds if start_ns is None else start_ns
        return Outputs(
            Published(result, Loop(np.asarray(result.xy_m, float), start_ns, result.slot_s), frame, result.scenario.altitude_m),
            plan_parameters_to_ros(result.scenario.to_dict(), self.get_fully_qualified_name(), start_ns),
            path_to_ros(result.xy_m, result.scenario.altitude_m, start_ns, result.slot_s, frame),
            trajectory_timed_to_ros(result.xy_m, result.scenario.altitude_m, start_ns, result.slot_s, frame),
            origin_to_ros(result.scenario.origin, frame, start_ns) if result.scenario.origin is not None else None,
            schedule_to_ros(result.schedule),
            boundary_to_ros(result.omega.boundary_polygon(OMEGA_BOUNDARY_POINTS), frame, start_ns),
            points_to_ros(result.reference_targets_m, frame, start_ns))

    def _publish_outputs(self, out: "Outputs") -> Optional[float]:
        """Publish prepared outputs; returns |p_new - p_old| at the publication time for a switch (None for
        the first plan or a new frame)."""
        prev, new = self._published, out.published
        self._pub_plan_parameters.publish(out.plan_parameters)
        self._pub_path.publish(out.path)
        self._pub_timed.publish(out.timed)
        if out.origin is not None:
            self._pub_origin.publish(out.origin)
        t_pub = self.get_clock().now().nanoseconds
        self._published_late_ms = (t_pub - new.loop.start_ns) / 1e6
        with self._state_lock:
            self._published = new
        with self._tracking_lock:
            self._tracking.set_plan(new.loop, new.tolerance_m)
        self._pub_schedule.publish(out.schedule)
        self._pub_omega.publish(out.omega)
        self._pub_reference.publish(out.reference)
        self.get_logger().info(f"published trajectory ({new.loop.num_slots} poses, period start "
                               f"{stamp_to_text(time_to_ros(new.loop.start_ns))})")
        self._keep(new)
        if prev is None or prev.frame_id != new.frame_id:
            return None
        return float(np.linalg.norm(new.loop.position_at(t_pub) - prev.loop.position_at(t_pub)))

    # -- the kept plan ------------------------------------------------------------------------------
    def _keep(self, published: Published) -> None:
        """Write the published plan to ``state_dir`` (atomically); a failure is a warning, never fatal."""
        try:
            save_plan(self._state_dir, published.result, published.loop.start_ns)
        except Exception as exc:  # noqa: BLE001 - a full disk must not stop the planner
            self.get_logger().warning(f"could not keep the plan in {self._state_dir}: {exc!r}")

    def _restore_kept_plan(self) -> None:
        """Publish the kept plan again, unchanged (its loop goes on in time); report and ignore a bad one."""
        try:
            kept, why = load_plan(self._state_dir, {k: self._param(k) for k in MODEL_KEYS + ORIGIN_KEYS})
        except Exception as exc:  # noqa: BLE001 - a kept plan never stops the node
            kept, why = None, f"kept plan in {self._state_dir} could not be read: {exc!r}; ignored"
        if kept is None:
            (self.get_logger().info if why.startswith("no kept plan") else self.get_logger().warning)(why)
            return
        outputs = self._prepare_outputs(kept.result, kept.start_ns)
        self._publish_outputs(outputs)
        self._last_switch = {"switch": "restored"}
        self.get_logger().info(f"restored the kept plan of {self._state_dir} (period start "
                               f"{stamp_to_text(time_to_ros(kept.start_ns))}): {kept.result.summary()}")

    # -- setpoint and status ------------------------------------------------------------------------
    def _start_setpoint(self) -> None:
        self._stop_setpoint()
        self._setpoint_timer = self.create_timer(1.0 / float(self._param("setpoint_rate_hz")), self._publish_setpoint,
                                                 callback_group=self._status_group)

    def _stop_setpoint(self) -> None:
        self._setpoint_last_s = None
        if self._setpoint_timer is not None:
            self._setpoint_timer.cancel()
            self.destroy_timer(self._setpoint_timer)
            self._setpoint_timer = None

    def _publish_setpoint(self) -> None:
        pub = self._published
        if pub is None or not self._serving:
            self._setpoint_last_s = None
            return
        try:
            now = self.get_clock().now().nanoseconds
            xy, yaw = pub.loop.pose_at(now)
            self._pub_setpoint.publish(setpoint_to_ros(xy, pub.altitude_m, yaw, pub.frame_id, now))
            self._pub_setpoint_velocity.publish(setpoint_velocity_to_ros(pub.velocity_at(now), pub.frame_id, now))
            mono, last = time.monotonic(), self._setpoint_last_s
            self._setpoint_last_s = mono
            if last is not None and mono - last > SETPOINT_GAP_WARN_S:  # the node was held up (a loaded machine)
                self.get_logger().warning(f"setpoint: {mono - last:.2f} s since the previous one (rate "
                                          f"{float(self._param('setpoint_rate_hz')):g} Hz): the stream was held up; a "
                                          "vehicle on it lost its reference meanwhile", throttle_duration_sec=5.0)
        except Exception as exc:  # never raise out of a timer
            self.get_logger().error(f"setpoint failed: {exc!r}")

    # -- the flown poses -----------------------------------------------------------------------------
    def _on_vehicle_pose(self, msg: RosPoseStamped) -> None:
        """Judge a flown pose against the published trajectory (``planner: tracking``); a bad pose is dropped."""
        try:
            pub = self._published
            frame = pub.frame_id if pub is not None else str(self._param("frame_id"))
            try:
                xy, stamp = vehicle_pose_from_ros(msg, frame)
            except ValueError as exc:
                self.get_logger().warning(f"dropped a vehicle_pose message: {exc}", throttle_duration_sec=5.0)
                return
            now = self.get_clock().now().nanoseconds
            with self._tracking_lock:
                self._tracking.add_pose(xy, stamp, now)
                report = self._tracking.report(now)
            if report.level == TrackingLevel.WARN and self._tracking_level != TrackingLevel.WARN:
                self._publish_tracking(report)
        except Exception as exc:  # never raise out of a callback
            self.get_logger().error(f"vehicle_pose callback failed: {exc!r}")

    def _publish_tracking(self, report=None) -> None:
        """``planner: tracking`` (the monitor's report now, unless given)."""
        with self._tracking_lock:  # the pose callback and the 1 Hz status may both publish
            if report is None:
                report = self._tracking.report(self.get_clock().now().nanoseconds)
            changed = report.level != self._tracking_level
            self._tracking_level = report.level
        if changed and report.level != TrackingLevel.OK:
            log = self.get_logger().warning if report.level == TrackingLevel.WARN else self.get_logger().info
            log(f"tracking: {report.message}")
        self._publish_diag(tracking_status(report, self.get_fully_qualified_name()))

    def _publish_heartbeat(self) -> None:
        """``planner: <method>`` once a second in every state, so an aggregator never marks the node stale;
        then ``planner: tracking``."""
        try:
            self._publish_tracking()
        except Exception as exc:  # a status must never take the node down
            self.get_logger().error(f"tracking status failed: {exc!r}")
        try:
            state = self.lifecycle_state()
            pub, rec = self._published, self._last_record
            phase = self._phase if state == "active" else state
            extra: dict[str, Any] = {"lifecycle_state": state, **self._last_switch}
            if pub is not None:
                extra.update(trajectory_stamp=stamp_to_text(time_to_ros(pub.loop.start_ns)), start=pub.result.start or "cold")
            if rec is not None:
                iteration, objective, crb = rec.iteration, rec.min_throughput_bits_per_hz, rec.max_crb_m2
            elif pub is not None:
                iteration, objective, crb = pub.result.accepted_iterations, pub.result.min_throughput_bits_per_hz, pub.result.max_crb_m2
            else:
                iteration, objective, crb = -1, float("nan"), float("nan")
            text = {"idle": "idle" + (" (a trajectory is published)" if pub is not None else " (no trajectory yet)"),
                    "running": "a plan is running", "waiting": "waiting for the switch time"}.get(
                phase, f"{state}: ~/plan answers 'inactive'")
            level = diag.OK if state == "active" else diag.WARN
            self._publish_state(phase, level, text, iteration, objective, crb, extra=extra)
        except Exception as exc:  # a status must never take the node down
            self.get_logger().error(f"status failed: {exc!r}")

    @property
    def active_result(self) -> Optional[PlanResult]:
        """The PlanResult whose outputs are published (None before the first successful plan)."""
        pub = self._published
        return pub.result if pub is not None else None

    @property
    def published(self) -> Optional[Published]:
        """The published trajectory with its period start (None before the first successful plan)."""
        return self._published

    def destroy_node(self) -> None:
        """Stop a running plan at its next poll, wait for it (10 s at most), then destroy."""
        self._serving = False
        self._cancel_running("the node is shutting down")
        if self._plan_lock.acquire(timeout=10.0):
            self._plan_lock.release()
        self._worker.close()
        super().destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    return run_node(PlannerNode, "planner", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
