"""The sensing node: on-demand detection and localization along the active trajectory (CONTRACT sections 3, 4).

Answers every request with the core's exact formulas (echo SNR, CRB of
``crb.fisher_for_windows``: Phi and its 2 x 2 matrix) for the slot, or window of L slots,
that the request time falls in, judged with the parameters the active trajectory
was planned with (the planner's latched ``plan_parameters``). Run it with
``ros2 run uav_isac_ros sensing --ros-args --params-file config/params.yaml``.

The node holds no sensing rule: the model, the slot of a request, the verdicts and the
``~/check_region`` audit are ``operations.sensing`` and ``operations.audit``; the node takes
parameters and messages, calls them and publishes what they return.

The flown positions (CONTRACT section 5) are ``operations.flown``: the node records the ``vehicle_pose``
messages in a ``FlownRecord`` (per slot of the active trajectory the pose nearest the slot's time: one period
of poses) and answers with the flown fields beside the planned ones. The record is cleared when a trajectory
with another slot grid (period start, slot length, N) or frame becomes active: its slots are times at or after
its own start, so no window of it uses a pose of the trajectory before (a continuous switch starts the new
trajectory at the switch time). The same trajectory again (a restored plan), or a change of parameters only,
keeps the record.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from rcl_interfaces.msg import ParameterEvent as RosParameterEvent
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PointStamped as RosPointStamped
from geometry_msgs.msg import PolygonInstanceStamped as RosPolygonInstanceStamped
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from nav_msgs.msg import Path as RosPath
from std_srvs.srv import Trigger as RosTrigger

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import (estimate_to_ros, path_from_ros, point_from_ros, polygon_from_ros,
                                      regions_from_polygons, stamp_to_text, time_to_ros, vehicle_pose_from_ros)
from msg_adapters.parameters import (MODEL_KEYS, PLAN_PARAMETERS_TOPIC, check_parameter, flag_descriptor,
                                     plan_parameters_from_ros, scenario_values)

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.model.loop import TimedTrajectory
from uav_isac_ros.model.regions import Polygon, Region
from uav_isac_ros.model.system import Model
from uav_isac_ros.nodes.base import (DROPPED, ManagedNode, convert_input, declare_scenario_parameters, latched_qos,
                                     request_qos, results_qos, run_node, take_pending, vehicle_pose_qos)
from uav_isac_ros.operations.audit import audit_for, audit_region, audit_summary
from uav_isac_ros.operations.flown import FlownPositions, FlownRecord, window_global_slots
from uav_isac_ros.operations.sensing import (detection_verdicts, localization_verdicts, plan_model, request_slots,
                                             request_times, sensing_model, simulated_estimates, simulated_ranges,
                                             trajectory_mismatches)
from uav_isac_ros.scenario import ScenarioError

NODE_STATUS = "sensing: node"
POSE_WARNING_INTERVAL_S = 1.0  # a stream of bad poses warns once a second per reason, not at its rate


@dataclass(frozen=True)
class Active:
    """The trajectory requests are answered for, with the model and frame it is judged with."""

    trajectory: TimedTrajectory
    model: Model
    frame_id: str
    source: str  # "plan_parameters" (the planner's, for this trajectory) or "own parameters"


class SensingNode(ManagedNode):
    """Detection and localization answers for the active trajectory."""

    def __init__(self, node_name: str = "sensing", **kwargs: Any):
        """Create the sensing node (a managed node: with ``autostart`` it configures and activates itself).

        Subscriptions:
          ``trajectory`` (nav_msgs/Path, latched): the trajectory. Its pose stamps give the period start and
            the slot length, its length N and its z the altitude. With ``use_plan_parameters`` (default) a Path
            becomes active together with the ``plan_parameters`` message of the same stamp, and its frame must
            be theirs; otherwise with this node's parameters and frame. A Path that fails validation
            (non-finite, non-uniform stamps, L > N, frame) is dropped with a warning; the previous stays.
          ``plan_parameters`` (rcl_interfaces/ParameterEvent, latched): the parameters the planner planned the
            trajectory of the same stamp with (``crb_max_m2``, detection, noise, ..., ``frame_id``).
          ``sensing_regions`` (geometry_msgs/PolygonInstanceStamped, latched, depth 32): the regions, for
            ``inside_region`` and ``~/check_region``; kept per id with their frame, those in the frame in force
            are used.
          ``detection_requests``, ``localization_requests`` (geometry_msgs/PointStamped, reliable, KEEP_ALL):
            a ground point and the request time ``header.stamp`` (zero: now); every request gets exactly one
            answer, pending ones are answered together. RViz: remap ``localization_requests`` from ``/clicked_point``.
          ``vehicle_pose`` (geometry_msgs/PoseStamped, best effort, volatile, depth 10): the flown position (x, y)
            at ``header.stamp``, in the frame in force; recorded for the active trajectory's slots (one period).
            A pose in another frame, non-finite or stamped zero is dropped with a warning (once a second per
            reason); poses before any active trajectory are not recorded.
        Publications (reliable, KEEP_LAST 2000):
          ``detection_results`` (diagnostic_msgs/DiagnosticArray): status ``sensing: detection`` with slot,
            snr_db, threshold_db, detected, inside_region, target_x_m, target_y_m, request_stamp, then
            snr_flown_db, flown, within_tolerance (CONTRACT section 5, ``operations.flown``).
          ``localization_results`` (diagnostic_msgs/DiagnosticArray): status ``sensing: localization`` with
            start_slot, slots, crb_m2, crb_max_m2, satisfied, inside_region, target_x_m, target_y_m, request_stamp,
            then crb_flown_m2, flown, within_tolerance.
          ``localization_estimates`` (geometry_msgs/PoseWithCovarianceStamped): the target (or, with
            ``simulate_measurements``, its WLS estimate) with the 2 x 2 CRB matrix as the x/y covariance block.
          Extra keys after the contract's: request_time_s, region_known, trajectory_stamp, parameters,
          tracking_tolerance_m, max_tracking_error_m (and for localization simulated, estimate_x_m, estimate_y_m);
          see docs/ros_interfaces.md. Results are stamped with the request's stamp. Level OK: detected /
          satisfied (the planned trajectory) and flown within tolerance; WARN: not, or a slot flown outside its
          disc; ERROR: inactive node, no active trajectory, or a bad request (the message says why; flown none).
          ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, 1 Hz while the node exists): status ``sensing: node``.
        Services:
          ``~/check_region`` (std_srvs/Trigger): exact audit of the active trajectory over the whole region.
          ``~/get_state``, ``~/change_state``, ... (lifecycle_msgs): the managed-node services.
        Parameters: the model's scalar scenario keys (used before any plan and with ``use_plan_parameters``
          false; defaults from the installed ``config/params.yaml``, validated on set), ``use_plan_parameters``
          (bool, true), ``simulate_measurements`` (bool, false), ``autostart`` (bool, true, read-only).
        ``kwargs`` go to ``rclpy.node.Node``.
        """
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        # one _reactivate at a time: the inputs group (Path, plan_parameters) and parameter changes both call it,
        # and a call on an older snapshot must not overwrite a newer active trajectory
        self._reactivate_lock = threading.Lock()
        self._active: Optional[Active] = None
        self._last_path: Optional[TimedTrajectory] = None  # the latest valid Path (waits for its plan parameters)
        self._last_path_frame = ""
        self._last_plan: Optional[tuple[int, dict]] = None  # (stamp ns, values) of the latest plan_parameters
        self._regions: dict[int, tuple[str, Polygon]] = {}
        self._region: Optional[Region] = None
        self._region_frame = ""
        self._audit: Optional[RegionAudit] = None
        self._answered = {"detection": 0, "localization": 0}
        self._flown: Optional[FlownRecord] = None  # the flown poses of the active trajectory's slots
        self._flown_key: Optional[tuple] = None  # (start ns, slot s, N, frame) the record belongs to
        self._poses = {"recorded": 0, "dropped": 0, "ignored": 0}  # ignored: no active trajectory yet
        self._pose_warning: tuple[str, float] = ("", -math.inf)  # (reason, monotonic time) of the last warning
        self._declare_parameters()
        self._rng = np.random.default_rng(self._param("random_seed"))
        self._hw = self.get_fully_qualified_name()

        inputs = MutuallyExclusiveCallbackGroup()  # trajectory, plan parameters, regions (a 1000-vertex check runs here)
        det_group, loc_group = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()  # answers in order
        self._audit_group = MutuallyExclusiveCallbackGroup()  # the audit must not hold up requests
        status_group = MutuallyExclusiveCallbackGroup()
        pose_group = MutuallyExclusiveCallbackGroup()  # poses never wait behind a region check or a burst
        self.create_subscription(RosPath, "trajectory", self._on_trajectory, latched_qos(1), callback_group=inputs)
        self.create_subscription(RosParameterEvent, PLAN_PARAMETERS_TOPIC, self._on_plan_parameters, latched_qos(1),
                                 callback_group=inputs)
        self.create_subscription(RosPolygonInstanceStamped, "sensing_regions", self._on_region, latched_qos(32),
                                 callback_group=inputs)
        self._sub_det = self.create_subscription(RosPointStamped, "detection_requests", self._on_detection, request_qos(),
                                                 callback_group=det_group)
        self._sub_loc = self.create_subscription(RosPointStamped, "localization_requests", self._on_localization,
                                                 request_qos(), callback_group=loc_group)
        self.create_subscription(RosPoseStamped, "vehicle_pose", self._on_vehicle_pose, vehicle_pose_qos(),
                                 callback_group=pose_group)
        self._pub_detection = self.create_publisher(RosDiagnosticArray, "detection_results", results_qos())
        self._pub_localization = self.create_publisher(RosDiagnosticArray, "localization_results", results_qos())
        self._pub_estimate = self.create_publisher(RosPoseWithCovarianceStamped, "localization_estimates", results_qos())
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/check_region", self._on_check_region, callback_group=self._audit_group)
        self.create_timer(1.0, self._publish_status, callback_group=status_group)
        self.ready_text = (f"sensing ready (defaults from {self._defaults_path}); waiting for "
                           f"{self.resolve_topic_name('trajectory')}")
        self.start_lifecycle()

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().info("configured")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = True
        self.get_logger().info("active: answering requests")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        self.get_logger().info("inactive: requests are answered with ERROR 'inactive'")
        return TransitionCallbackReturn.SUCCESS

    # -- parameters ---------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._defaults_path = declare_scenario_parameters(self, MODEL_KEYS)
        self.declare_parameter("simulate_measurements", False, flag_descriptor(
            "simulate_measurements", "publish the WLS estimate from simulated noisy ranges instead of the true point"))
        self.declare_parameter("use_plan_parameters", True, flag_descriptor(
            "use_plan_parameters", "judge requests with the parameters the active trajectory was planned with "
            "(the planner's plan_parameters topic); false: with this node's own parameters"))
        self.declare_autostart()
        self._own_frame = self._param("frame_id")
        self._simulate = bool(self._param("simulate_measurements"))
        self._follow_plan = bool(self._param("use_plan_parameters"))

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            if p.name in MODEL_KEYS:
                reason = check_parameter(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        changes = {p.name: p.value for p in params if p.name in MODEL_KEYS}
        follow = {p.name: p.value for p in params}.get("use_plan_parameters", getattr(self, "_follow_plan", True))
        with self._lock:  # validated against the trajectory in force, not a Path that was dropped
            path = self._active.trajectory if self._active is not None else None
        if changes and path is not None and not follow:
            # validate against the trajectory and build its model now, from the new values
            values = {k: self._param(k) for k in MODEL_KEYS}
            values.update(changes)
            try:
                self._model_from_own(values, path)
            except ScenarioError as exc:
                return SetParametersResult(successful=False, reason=f"{exc} (with the active trajectory's "
                                                                    f"{path.num_slots} slots)")
        for p in params:
            if p.name == "random_seed":
                self._rng = np.random.default_rng(p.value)
            elif p.name == "frame_id":
                self._own_frame = p.value
            elif p.name == "simulate_measurements":
                self._simulate = bool(p.value)
            elif p.name == "use_plan_parameters":
                self._follow_plan = bool(p.value)
        if changes and follow and self._active is not None and self._active.source == "plan_parameters":
            self.get_logger().info(f"{', '.join(changes)} changed: requests stay judged with the parameters the active "
                                   f"trajectory was planned with (use_plan_parameters is true)")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list) -> None:
        """Once set: the active trajectory is judged with the new values if they are the ones in force."""
        if any(p.name in MODEL_KEYS or p.name == "use_plan_parameters" for p in params):
            self._reactivate()

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    @staticmethod
    def _model_from_own(params: dict, traj: TimedTrajectory) -> Model:
        """The model of this node's parameters for the trajectory (its N, period and altitude win)."""
        return sensing_model(scenario_values(params), traj.num_slots, traj.period_s, traj.altitude_m)

    @staticmethod
    def _model_from_plan(values: dict, traj: TimedTrajectory) -> Model:
        """The model of the plan's parameters; they must agree with the Path on N, period and altitude."""
        return plan_model(scenario_values(values), traj.num_slots, traj.period_s, traj.altitude_m)

    # -- inputs -------------------------------------------------------------------------------------
    def _on_trajectory(self, msg: RosPath) -> None:
        traj = convert_input(self, "trajectory", "trajectory", lambda: path_from_ros(msg, None))
        if traj is DROPPED:
            return
        with self._lock:
            self._last_path = traj
            self._last_path_frame = msg.header.frame_id
        self._reactivate(announce=True)

    def _on_plan_parameters(self, msg: RosParameterEvent) -> None:
        parsed = convert_input(self, "plan_parameters", "plan parameters", lambda: plan_parameters_from_ros(msg))
        if parsed is DROPPED:
            return
        with self._lock:
            self._last_plan = parsed
        self._reactivate(announce=True)

    def _reactivate(self, announce: bool = False) -> None:
        """Make the latest Path active with the parameters it is judged with, if they are known."""
        with self._reactivate_lock:
            self._reactivate_locked(announce)

    def _reactivate_locked(self, announce: bool) -> None:
        with self._lock:
            traj, plan, frame = self._last_path, self._last_plan, self._last_path_frame
            current = self._active
        if traj is None:
            return
        try:
            if self._follow_plan:
                if plan is None or plan[0] != traj.start_ns:
                    if announce and (plan is None or plan[0] < traj.start_ns):  # else the Path is on its way
                        self.get_logger().debug(f"trajectory stamped {traj.start_ns / 1e9:.3f} s waits for its "
                                               f"{self.resolve_topic_name(PLAN_PARAMETERS_TOPIC)} (same stamp)")
                    return
                values = plan[1]
                if frame != values.get("frame_id", frame):
                    raise ValueError(f"trajectory: header.frame_id is '{frame}', the plan's frame_id is "
                                     f"'{values.get('frame_id')}'")
                active = Active(traj, self._model_from_plan(values, traj), frame, "plan_parameters")
            else:
                if frame != self._own_frame:
                    raise ValueError(f"trajectory: header.frame_id is '{frame}', expected '{self._own_frame}' "
                                     f"(the frame_id parameter; use_plan_parameters is false)")
                active = Active(traj, self._model_from_own({k: self._param(k) for k in MODEL_KEYS}, traj), frame,
                                "own parameters")
                differs = trajectory_mismatches({k: self._param(k) for k in ("num_slots", "period_s", "altitude_m")},
                                                traj.num_slots, traj.period_s, traj.altitude_m)
                if differs and announce:
                    self.get_logger().warning(f"trajectory differs from the parameters in {', '.join(differs)}: using "
                                              f"the trajectory's values")
        except ValueError as exc:  # ScenarioError is a ValueError
            self.get_logger().warning(f"dropped the trajectory stamped {traj.start_ns / 1e9:.3f} s: {exc}; keeping "
                                      f"the previous one")
            return
        if current is not None and current.trajectory is traj and current.source == active.source and \
                current.model == active.model:
            return
        with self._lock:
            self._active = active
            key = (traj.start_ns, traj.slot_s, traj.num_slots, frame)
            if key != self._flown_key:  # another slot grid or frame: no window of it uses the poses recorded so far
                self._flown, self._flown_key = FlownRecord(traj.start_ns, traj.slot_s, traj.num_slots), key
            self._refresh_region()
        m = active.model
        self.get_logger().info(f"active trajectory: {traj.num_slots} slots of {traj.slot_s:g} s at {traj.altitude_m:g} m "
                               f"in '{active.frame_id}', period start {traj.start_ns / 1e9:.3f} s; judged with "
                               f"{active.source} (crb_max_m2 {m.crb_max_m2:g})")

    def _refresh_region(self) -> None:
        """The union of the regions in the frame in force (call with the lock held)."""
        frame = self._active.frame_id if self._active is not None else self._own_frame
        polys = {k: p for k, (f, p) in self._regions.items() if f == frame}
        region = regions_from_polygons(polys)
        if frame != self._region_frame or region is None or self._region is None or \
                region.parts != self._region.parts:
            self._region, self._region_frame, self._audit = region, frame, None

    def _on_region(self, msg: RosPolygonInstanceStamped) -> None:
        parsed = convert_input(self, "sensing_regions", "regions", lambda: polygon_from_ros(msg, None))
        if parsed is DROPPED:
            return
        region_id, polygon = parsed
        with self._lock:
            if polygon is None:
                self._regions.pop(region_id, None)
            else:
                self._regions[region_id] = (msg.header.frame_id, polygon)
            self._refresh_region()
            frame, count = self._region_frame, len(self._region.parts) if self._region is not None else 0
        other = "" if polygon is None or msg.header.frame_id == frame else (
            f" (region {region_id} is in '{msg.header.frame_id}', not in the frame in force '{frame}': kept, used "
            f"once a trajectory in '{msg.header.frame_id}' is active)")
        self.get_logger().info(f"sensing_regions: {count} regions in '{frame}'{other}")

    def _on_vehicle_pose(self, msg: RosPoseStamped) -> None:
        """Record a flown position for the active trajectory's slots (a bad pose is dropped with a warning)."""
        try:
            with self._lock:
                record, frame = self._flown, self._frame_in_force()
            try:
                xy, stamp_ns = vehicle_pose_from_ros(msg, frame)
            except ValueError as exc:
                self._drop_pose(str(exc))
                return
            with self._lock:
                if record is None or record is not self._flown:  # none yet, or a new trajectory just became active
                    self._poses["ignored"] += 1
                    return
                record.add(np.array([stamp_ns], np.int64), xy[None, :])
                self._poses["recorded"] += 1
        except Exception as exc:  # never raise out of a callback
            self.get_logger().error(f"vehicle_pose callback failed: {exc!r}")

    def _drop_pose(self, reason: str) -> None:
        """Count a dropped pose; warn at once for a new reason, else at most once per ``POSE_WARNING_INTERVAL_S``."""
        now = time.monotonic()
        with self._lock:
            self._poses["dropped"] += 1
            last_reason, last_s = self._pose_warning
            due = reason != last_reason or now - last_s >= POSE_WARNING_INTERVAL_S
            if due:
                self._pose_warning = (reason, now)
            dropped = self._poses["dropped"]
        if due:
            self.get_logger().warning(f"dropped a vehicle_pose message: {reason}; keeping the previous flown positions "
                                      f"({dropped} poses dropped so far)")

    # -- requests -----------------------------------------------------------------------------------
    def _on_detection(self, msg: RosPointStamped) -> None:
        self._answer_all("detection", [msg] + take_pending(self._sub_det))

    def _on_localization(self, msg: RosPointStamped) -> None:
        self._answer_all("localization", [msg] + take_pending(self._sub_loc))

    def _answer_all(self, kind: str, msgs: list) -> None:
        """One answer per request, in order; the valid ones computed together."""
        with self._lock:  # the trajectory, its region and its frame from one moment (a Path switch may land now)
            active, region = self._active, self._region
        frame = active.frame_id if active is not None else self._own_frame
        try:
            answers = self._answers(kind, msgs, active, region, frame)
        except Exception as exc:  # never raise out of a callback; still one answer per request
            self.get_logger().error(f"{kind} requests failed: {exc!r}")
            answers = [(self._error(kind, m, (m.point.x, m.point.y), f"internal error: {exc!r}"), None) for m in msgs]
        pub = self._pub_detection if kind == "detection" else self._pub_localization
        for m, (status, estimate) in zip(msgs, answers):
            pub.publish(diag.array_to_ros([status], m.header.stamp, frame))
            if estimate is not None:
                self._pub_estimate.publish(estimate)
        self._answered[kind] += len(msgs)

    def _error(self, kind: str, msg: RosPointStamped, xy, text: str):
        build = diag.detection_status if kind == "detection" else diag.localization_status
        return build(diag.ERROR, text, msg.header.stamp, xy, hardware_id=self._hw, flown="none")

    def _frame_in_force(self) -> str:
        active = self._active
        return active.frame_id if active is not None else self._own_frame

    def _answers(self, kind: str, msgs: list, active: Optional[Active], region, frame: str) -> list:
        """(status, estimate or None) per request; requests must be in ``frame``, the frame of ``active``."""
        if not self._serving:
            text = self.inactive_text("sensing node")
            return [(self._error(kind, m, (m.point.x, m.point.y), text), None) for m in msgs]
        now_ns = self.get_clock().now().nanoseconds
        out: list = [None] * len(msgs)
        good, xys, stamps = [], [], []
        for i, m in enumerate(msgs):
            try:
                xy, t_ns = point_from_ros(m, frame)
            except ValueError as exc:
                out[i] = (self._error(kind, m, (m.point.x, m.point.y), str(exc)), None)
                continue
            if active is None:
                out[i] = (self._error(kind, m, xy, f"no active trajectory: nothing received on "
                                                   f"{self.resolve_topic_name('trajectory')} yet (call the planner's "
                                                   f"~/plan)" + self._waiting_note()), None)
                continue
            good.append(i)
            xys.append(xy)
            stamps.append(t_ns)
        if good:
            pts, traj = np.array(xys), active.trajectory
            times = request_times(np.array(stamps, dtype=np.int64), now_ns)
            slots = request_slots(times, traj.start_ns, traj.slot_s, traj.num_slots, traj.pose_offsets_ns)
            common = {"region_known": region is not None, "trajectory_stamp": stamp_to_text(time_to_ros(traj.start_ns)),
                      "parameters": active.source, "tracking_tolerance_m": active.model.tracking_tolerance_m}
            flown = self._flown_positions(active, times, active.model.localization_slots if kind == "localization" else 1)
            answer = self._detections if kind == "detection" else self._localizations
            rows = answer(active, pts, slots, region, times, common, [msgs[i] for i in good], flown)
            for i, row in zip(good, rows):
                out[i] = row
        return out

    def _flown_positions(self, active: Active, times: np.ndarray, window: int) -> FlownPositions:
        """The flown positions of each request's ``window`` slots (P, window), from the record of ``active``."""
        traj = active.trajectory
        slots = window_global_slots(times, traj.start_ns, traj.slot_s, traj.num_slots, window, traj.pose_offsets_ns)
        with self._lock:
            record, key = self._flown, self._flown_key
            if record is None or key != (traj.start_ns, traj.slot_s, traj.num_slots, active.frame_id):
                return FlownPositions.nothing(slots.shape)  # a trajectory switch landed since the request was taken
            return record.lookup(slots)

    def _waiting_note(self) -> str:
        with self._lock:
            traj, plan = self._last_path, self._last_plan
        if traj is not None and self._follow_plan and (plan is None or plan[0] < traj.start_ns):
            return f"; a trajectory waits for its {self.resolve_topic_name(PLAN_PARAMETERS_TOPIC)}"
        return ""

    def _detections(self, active: Active, pts, slots, region, times, common, msgs, flown: FlownPositions) -> list:
        v = detection_verdicts(active.model, active.trajectory.xy_m, slots, pts, region, flown)
        rows = []
        for k, (m, text) in enumerate(zip(msgs, v.texts())):
            status = diag.detection_status(diag.OK if v.level_ok[k] else diag.WARN, text, m.header.stamp, pts[k],
                                           slot=int(v.slot[k]), snr_db=float(v.snr_db[k]), threshold_db=v.threshold_db,
                                           detected=bool(v.detected[k]), inside_region=bool(v.inside_region[k]),
                                           snr_flown_db=float(v.snr_flown_db[k]), flown=str(v.flown[k]),
                                           within_tolerance=bool(v.within_tolerance[k]),
                                           extra={"request_time_s": times[k] / 1e9, **common,
                                                  "max_tracking_error_m": float(v.tracking_error_m[k])},
                                           hardware_id=self._hw)
            rows.append((status, None))
        return rows

    def _localizations(self, active: Active, pts, slots, region, times, common, msgs, flown: FlownPositions) -> list:
        model, xy = active.model, active.trajectory.xy_m
        v = localization_verdicts(model, xy, slots, pts, region, flown)
        max_error = np.fmax.reduce(v.tracking_errors_m, axis=1)  # NaN where nothing was flown
        simulate = self._simulate
        points = pts
        if simulate and v.has_estimate.any():  # the WLS estimate of simulated ranges instead of the true point
            sel = np.flatnonzero(v.has_estimate)
            with self._lock:
                measured = simulated_ranges(model, xy, v.slots[sel], pts[sel], self._rng)
            points = pts.copy()
            points[sel] = simulated_estimates(model, xy, v.slots[sel], measured, pts[sel])
        rows = []
        for k, (m, text) in enumerate(zip(msgs, v.texts())):
            satisfied = bool(v.satisfied[k])
            extra: dict[str, Any] = {"request_time_s": times[k] / 1e9, **common,
                                     "max_tracking_error_m": float(max_error[k]), "simulated": simulate}
            estimate = None
            if v.has_estimate[k]:
                if simulate:
                    extra.update(estimate_x_m=float(points[k][0]), estimate_y_m=float(points[k][1]))
                estimate = estimate_to_ros(points[k], v.crb_matrix_m2[k], active.frame_id, m.header.stamp)
            status = diag.localization_status(diag.OK if v.level_ok[k] else diag.WARN, text, m.header.stamp, pts[k],
                                              start_slot=int(v.start_slot[k]), slots=v.slots[k].tolist(),
                                              crb_m2=float(v.crb_m2[k]), crb_max_m2=v.crb_max_m2, satisfied=satisfied,
                                              inside_region=bool(v.inside_region[k]), extra=extra, hardware_id=self._hw,
                                              crb_flown_m2=float(v.crb_flown_m2[k]), flown=str(v.flown[k]),
                                              within_tolerance=bool(v.within_tolerance[k]))
            rows.append((status, estimate))
        return rows

    # -- audit --------------------------------------------------------------------------------------
    def _on_check_region(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        try:
            response.success, response.message = self._check_region()
        except Exception as exc:
            self.get_logger().error(f"~/check_region failed: {exc!r}")
            response.success, response.message = False, f"fail: internal error: {exc!r}"
        return response

    def _check_region(self) -> tuple[bool, str]:
        """The whole-region audit of the active trajectory: one call into the core (``operations.audit``)."""
        if not self._serving:
            return False, f"fail: inactive (the sensing node is {self.lifecycle_state()})"
        with self._lock:
            active, region = self._active, self._region
        if active is None:
            return False, "fail: no active trajectory (nothing received on trajectory yet)"
        if region is None:
            return False, f"fail: no sensing region in '{active.frame_id}' (nothing received on sensing_regions yet)"
        with self._lock:
            self._audit = audit = audit_for(region, self._audit)
        return audit_summary(audit_region(active.model, audit, active.trajectory.xy_m))

    @property
    def active(self) -> Optional[Active]:
        """The trajectory requests are answered for, with its model, frame and parameter source (None before one)."""
        return self._active

    @property
    def active_trajectory(self) -> Optional[TimedTrajectory]:
        active = self._active
        return active.trajectory if active is not None else None

    # -- diagnostics --------------------------------------------------------------------------------
    def _publish_status(self) -> None:
        try:
            with self._lock:
                active = self._active
            state = self.lifecycle_state()
            values: dict[str, Any] = {"state": state, "frame_id": self._frame_in_force(),
                                      "answered_detection": self._answered["detection"],
                                      "answered_localization": self._answered["localization"],
                                      "parameters": active.source if active is not None else "none",
                                      **{f"poses_{k}": n for k, n in self._poses.items()}}
            if active is not None:
                values.update(trajectory_stamp=stamp_to_text(time_to_ros(active.trajectory.start_ns)),
                              crb_max_m2=active.model.crb_max_m2)
            waiting = self._waiting_note()
            level = diag.OK if state == "active" and active is not None and not waiting else diag.WARN
            text = (f"{state}: " + ("answering for the trajectory stamped "
                                    f"{active.trajectory.start_ns / 1e9:.3f} s ({active.source})" if active is not None
                                    else "no active trajectory") + waiting)
            status = diag.status_to_ros(NODE_STATUS, level, text, values, self._hw)
            self._pub_diag.publish(diag.array_to_ros([status], self.get_clock().now().to_msg()))
        except Exception as exc:  # a status must never take the node down
            self.get_logger().error(f"status failed: {exc!r}")


def main(args: Optional[list[str]] = None) -> int:
    return run_node(SensingNode, "sensing", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
