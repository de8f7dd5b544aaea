"""The sensing node: on-demand detection and localization along the active trajectory (CONTRACT sections 3-5).

Parameters in, core calls, messages out: the activation rule (which Path, judged with which model) and the
region in force are ``operations.sensing_activation``, a batch of requests ``operations.sensing_batch``, the
flown poses ``operations.sensing_poses``, the audit ``operations.audit``, the answers' messages
``msg_adapters.sensing_answers``. Answers never wait for an input: a region is validated and its indexes built
in the inputs callback group before it replaces the old one; the audit runs in its own group.
Run: ``ros2 run uav_isac_ros sensing --ros-args --params-file config/params.yaml``.
"""
from __future__ import annotations

import sys
import threading
import time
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
from msg_adapters.conversions import (path_from_ros, polygon_from_ros, stamp_to_text, time_to_ros,
                                      vehicle_pose_from_ros)
from msg_adapters.parameters import (MODEL_KEYS, PLAN_PARAMETERS_TOPIC, check_parameter, flag_descriptor,
                                     plan_parameters_from_ros, scenario_values)
from msg_adapters.sensing_answers import detection_rows, localization_rows, node_status, parse_requests

from uav_isac_ros.model.loop import TimedTrajectory
from uav_isac_ros.nodes.base import (DROPPED, ManagedNode, convert_input, declare_scenario_parameters, latched_qos,
                                     log_callback_error, request_qos, results_qos, run_node, take_pending, vehicle_pose_qos)
from uav_isac_ros.operations.audit import audit_for, audit_region, audit_summary
from uav_isac_ros.operations.flown import FlownRecord
from uav_isac_ros.operations.sensing_batch import judge_batch
from uav_isac_ros.operations.sensing_activation import (Active, ActivationKind, SensingRegions, activate, flown_key,
                                                        own_model, waits_for_plan, warm_region_indexes)
from uav_isac_ros.operations.sensing_poses import SensingPoses
from uav_isac_ros.scenario import ScenarioError

_MIRRORED = {"frame_id": "_own_frame", "simulate_measurements": "_simulate", "use_plan_parameters": "_follow_plan"}


class SensingNode(ManagedNode):
    """Detection and localization answers for the active trajectory."""

    def __init__(self, node_name: str = "sensing", **kwargs: Any):
        """Create the sensing node (a managed node: with ``autostart`` it configures and activates itself).

        Inputs (latched): ``trajectory``, ``plan_parameters``, ``sensing_regions``; requests (reliable, KEEP_ALL,
        each answered exactly once): ``detection_requests``, ``localization_requests``; ``vehicle_pose``. Answers:
        ``detection_results``, ``localization_results``, ``localization_estimates``; ``/diagnostics`` at 1 Hz;
        ``~/check_region``. Parameters: the model's scalar scenario keys, ``use_plan_parameters``,
        ``simulate_measurements``, ``autostart``. docs/ros_interfaces.md has the details; ``kwargs`` go to
        ``rclpy.node.Node``.
        """
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()  # held only to read or swap state: never around a computation
        self._reactivate_lock = threading.Lock()  # one activation at a time (inputs and parameter changes)
        self._active: Optional[Active] = None
        self._last_path: Optional[TimedTrajectory] = None  # the latest valid Path (waits for its plan parameters)
        self._last_path_frame = ""
        self._last_plan: Optional[tuple[int, dict]] = None  # (stamp ns, values) of the latest plan_parameters
        self.regions = SensingRegions()  # by id with their frames; the region in force
        self._answered = {"detection": 0, "localization": 0}
        self._poses = SensingPoses()  # the flown poses of the active trajectory's slots
        self._declare_parameters()
        self._rng = np.random.default_rng(self._param("random_seed"))
        self._hw = self.get_fully_qualified_name()

        inputs = MutuallyExclusiveCallbackGroup()  # trajectory, plan parameters, regions (a 1000-vertex check runs here)
        det_group, loc_group = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()  # answers in order
        audit_group, status_group, pose_group = (MutuallyExclusiveCallbackGroup() for _ in range(3))
        for msg_type, topic, callback, depth in ((RosPath, "trajectory", self._on_trajectory, 1),
                                                 (RosParameterEvent, PLAN_PARAMETERS_TOPIC, self._on_plan_parameters, 1),
                                                 (RosPolygonInstanceStamped, "sensing_regions", self._on_region, 32)):
            self.create_subscription(msg_type, topic, callback, latched_qos(depth), callback_group=inputs)
        self._sub_det = self.create_subscription(  # a burst: the pending requests answered together
            RosPointStamped, "detection_requests", lambda m: self._answer_all("detection", [m] + take_pending(self._sub_det)),
            request_qos(), callback_group=det_group)
        self._sub_loc = self.create_subscription(
            RosPointStamped, "localization_requests",
            lambda m: self._answer_all("localization", [m] + take_pending(self._sub_loc)), request_qos(),
            callback_group=loc_group)
        self.create_subscription(RosPoseStamped, "vehicle_pose", self._on_vehicle_pose, vehicle_pose_qos(),
                                 callback_group=pose_group)
        self._pub_detection = self.create_publisher(RosDiagnosticArray, "detection_results", results_qos())
        self._pub_localization = self.create_publisher(RosDiagnosticArray, "localization_results", results_qos())
        self._pub_estimate = self.create_publisher(RosPoseWithCovarianceStamped, "localization_estimates", results_qos())
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/check_region", self._on_check_region, callback_group=audit_group)
        self.create_timer(1.0, self._publish_status, callback_group=status_group)
        self.watch_publisher_qos(callback_group=status_group)
        self.ready_text = f"sensing ready (defaults from {self._defaults_path}); waiting for {self.resolve_topic_name('trajectory')}"
        self.start_lifecycle()

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        threading.Thread(target=warm_region_indexes, name="sensing-warm-up", daemon=True).start()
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

    def _own_values(self, changes: Optional[dict] = None) -> dict:
        return scenario_values({**{k: self._param(k) for k in MODEL_KEYS}, **(changes or {})})

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        reason = next((r for p in params if p.name in MODEL_KEYS and (r := check_parameter(p.name, p.value))), None)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        changes = {p.name: p.value for p in params if p.name in MODEL_KEYS}
        follow = {p.name: p.value for p in params}.get("use_plan_parameters", getattr(self, "_follow_plan", True))
        path = self._active.trajectory if self._active is not None else None  # the trajectory in force
        if changes and path is not None and not follow:
            try:  # the new values must make a model for the active trajectory
                own_model(self._own_values(changes), path)
            except ScenarioError as exc:
                return SetParametersResult(successful=False, reason=f"{exc} (with the active trajectory's "
                                                                    f"{path.num_slots} slots)")
        for p in params:
            if p.name == "random_seed":
                self._rng = np.random.default_rng(p.value)
            elif p.name in _MIRRORED:
                setattr(self, _MIRRORED[p.name], p.value)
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

    # -- inputs -------------------------------------------------------------------------------------
    def _on_trajectory(self, msg: RosPath) -> None:
        traj = convert_input(self, "trajectory", "trajectory", lambda: path_from_ros(msg, None))
        if traj is not DROPPED:
            with self._lock:
                self._last_path, self._last_path_frame = traj, msg.header.frame_id
            self._reactivate(announce=True)

    def _on_plan_parameters(self, msg: RosParameterEvent) -> None:
        parsed = convert_input(self, "plan_parameters", "plan parameters", lambda: plan_parameters_from_ros(msg))
        if parsed is not DROPPED:
            with self._lock:
                self._last_plan = parsed
            self._reactivate(announce=True)

    def _reactivate(self, announce: bool = False) -> None:
        """Make the latest Path active with the parameters it is judged with, if they are known (one at a time:
        a call on an older snapshot must not overwrite a newer active trajectory)."""
        with self._reactivate_lock:
            with self._lock:
                traj, plan, frame, current = self._last_path, self._last_plan, self._last_path_frame, self._active
            if traj is None:  # (also while the parameters are declared)
                return
            got = activate(traj, frame, plan, self._follow_plan, self._own_values(), self._own_frame, current)
            if got.kind == ActivationKind.DROPPED:
                self.get_logger().warning(f"dropped the trajectory stamped {traj.start_ns / 1e9:.3f} s: {got.why}; "
                                          "keeping the previous one")
            if got.kind != ActivationKind.ACTIVE:
                return
            if got.differs and announce:
                self.get_logger().warning(f"trajectory differs from the parameters in {', '.join(got.differs)}: using "
                                          "the trajectory's values")
            active = got.active
            self._poses.follow(flown_key(active), lambda: FlownRecord(traj.start_ns, traj.slot_s, traj.num_slots))
            with self._lock:
                self._active = active
            self.regions.refresh(active.frame_id)
        self.get_logger().info(f"active trajectory: {traj.num_slots} slots of {traj.slot_s:g} s at {traj.altitude_m:g} m "
                               f"in '{active.frame_id}', period start {traj.start_ns / 1e9:.3f} s; judged with "
                               f"{active.source} (crb_max_m2 {active.model.crb_max_m2:g})")

    def _on_region(self, msg: RosPolygonInstanceStamped) -> None:
        """Validate the polygon and build its indexes here (the inputs group), then swap it in."""
        parsed = convert_input(self, "sensing_regions", "regions", lambda: polygon_from_ros(msg, None))
        if parsed is DROPPED:
            return
        region_id, polygon = parsed
        frame = self._frame_in_force()
        region = self.regions.set(region_id, msg.header.frame_id, polygon, frame)
        other = "" if polygon is None or msg.header.frame_id == frame else (
            f" (region {region_id} is in '{msg.header.frame_id}', not in the frame in force '{frame}': kept, used "
            f"once a trajectory in '{msg.header.frame_id}' is active)")
        self.get_logger().info(f"sensing_regions: {len(region.parts) if region is not None else 0} regions in "
                               f"'{frame}'{other}")

    def _on_vehicle_pose(self, msg: RosPoseStamped) -> None:
        """Record a flown position for the active trajectory's slots (a bad pose is dropped with a warning)."""
        try:
            active = self._active
            try:
                xy, stamp_ns = vehicle_pose_from_ros(msg, active.frame_id if active is not None else self._own_frame)
            except ValueError as exc:
                dropped = self._poses.drop(str(exc), time.monotonic())
                if dropped is not None:
                    self.get_logger().warning(f"dropped a vehicle_pose message: {exc}; keeping the previous flown "
                                              f"positions ({dropped} poses dropped so far)")
                return
            self._poses.add(flown_key(active) if active is not None else None, stamp_ns, xy)
        except Exception as exc:  # never raise out of a callback
            log_callback_error(self, "vehicle_pose callback", exc)

    # -- requests -----------------------------------------------------------------------------------
    def _answer_all(self, kind: str, msgs: list) -> None:
        """One answer per request, in order; the valid ones computed together."""
        active, (region, _) = self._active, self.regions.in_force()
        frame = active.frame_id if active is not None else self._own_frame
        try:
            answers = self._answers(kind, msgs, active, region, frame)
        except Exception as exc:  # never raise out of a callback; still one answer per request
            log_callback_error(self, f"{kind} requests", exc)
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
        good, xys, stamps, bad = parse_requests(msgs, frame)
        out: list = [None] * len(msgs)
        for i, text in bad.items():
            out[i] = (self._error(kind, msgs[i], (msgs[i].point.x, msgs[i].point.y), text), None)
        if active is None:
            text = (f"no active trajectory: nothing received on {self.resolve_topic_name('trajectory')} yet (call the "
                    f"planner's ~/plan)" + self._waiting_note())
            for i, xy in zip(good, xys):
                out[i] = (self._error(kind, msgs[i], xy, text), None)
            return out
        if not good:
            return out
        pts, traj, localization = np.asarray(xys), active.trajectory, kind == "localization"
        got = judge_batch(localization, active, pts, np.array(stamps, np.int64), now_ns, region, self._poses,
                          self._simulate, self._rng, self._lock)
        common = {"region_known": region is not None, "trajectory_stamp": stamp_to_text(time_to_ros(traj.start_ns)),
                  "parameters": str(active.source), "tracking_tolerance_m": active.model.tracking_tolerance_m}
        good_msgs = [msgs[i] for i in good]
        rows = (localization_rows(got.verdicts, good_msgs, pts, got.points_m, self._simulate, got.times_ns, common,
                                  active.frame_id, self._hw) if localization else
                detection_rows(got.verdicts, good_msgs, pts, got.times_ns, common, self._hw))
        for i, row in zip(good, rows):
            out[i] = row
        return out

    def _waiting_note(self) -> str:
        with self._lock:
            traj, plan = self._last_path, self._last_plan
        if waits_for_plan(traj, plan, self._follow_plan):
            return f"; a trajectory waits for its {self.resolve_topic_name(PLAN_PARAMETERS_TOPIC)}"
        return ""

    # -- audit --------------------------------------------------------------------------------------
    def _on_check_region(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        """The whole-region audit of the active trajectory (``operations.audit``), built outside any lock."""
        try:
            active, (region, previous) = self._active, self.regions.in_force()
            if not self._serving:
                response.message = f"fail: inactive (the sensing node is {self.lifecycle_state()})"
            elif active is None:
                response.message = "fail: no active trajectory (nothing received on trajectory yet)"
            elif region is None:
                response.message = f"fail: no sensing region in '{active.frame_id}' (nothing received on sensing_regions yet)"
            else:
                audit = audit_for(region, previous)
                self.regions.keep_audit(region, audit)
                response.success, response.message = audit_summary(audit_region(active.model, audit, active.trajectory.xy_m))
        except Exception as exc:
            log_callback_error(self, "~/check_region", exc)
            response.success, response.message = False, f"fail: internal error: {exc!r}"
        return response

    @property
    def active(self) -> Optional[Active]:
        """The trajectory requests are answered for, with its model, frame and parameter source (None before one)."""
        return self._active

    @property
    def active_trajectory(self) -> Optional[TimedTrajectory]:
        return self._active.trajectory if self._active is not None else None

    # -- diagnostics --------------------------------------------------------------------------------
    def _publish_status(self) -> None:
        try:
            active = self._active
            stamp = stamp_to_text(time_to_ros(active.trajectory.start_ns)) if active is not None else ""
            status = node_status(self.lifecycle_state(), self._frame_in_force(), self._answered, self._poses.counts, active,
                                 self._waiting_note(), stamp, self._hw)
            self._pub_diag.publish(diag.array_to_ros([status], self.get_clock().now().to_msg()))
        except Exception as exc:  # a status must never take the node down
            log_callback_error(self, "status", exc)


def main(args: Optional[list[str]] = None) -> int:
    return run_node(SensingNode, "sensing", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
