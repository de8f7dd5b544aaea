"""The sensing node: on-demand detection and localization along the active trajectory (CONTRACT section 3).

Answers every request with the core's exact formulas (echo SNR of
``Model.echo_snr``, CRB of ``crb.crb_for_windows`` / ``crb.crb_matrix_m2``) for
the slot, or window of L slots, that the request time falls in. Run it with
``ros2 run uav_isac_ros sensing --ros-args --params-file config/params.yaml``.
"""
from __future__ import annotations

import math
import sys
import threading
from typing import Any, Optional

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PointStamped as RosPointStamped
from geometry_msgs.msg import PolygonInstanceStamped as RosPolygonInstanceStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from nav_msgs.msg import Path as RosPath
from std_srvs.srv import Trigger as RosTrigger

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import (Trajectory, estimate_to_ros, path_from_ros, point_from_ros, polygon_from_ros,
                                      regions_from_polygons, stamp_to_text, time_to_ros)
from msg_adapters.parameters import MODEL_KEYS, check_parameter, flag_descriptor, scenario_values

from .crb import crb_for_windows, crb_matrix_m2, window_indices
from .localization import simulate_ranges, window_positions, wls_estimate
from .model import Model
from .node_main import DROPPED, convert_input, declare_scenario_parameters, latched_qos, run_node
from .reference_targets import RegionAudit
from .regions import Polygon, Region
from .scenario import Scenario, ScenarioError
from .verify import exact_check

# The sensing model does not depend on the users; Scenario.from_dict needs one, so this stands in.
_PLACEHOLDER_USERS = [[0.0, 0.0]]
_PLACEHOLDER_REGION = [{"circle": {"center": [0.0, 0.0], "radius": 1.0}}]


def _db(linear: float) -> float:
    return 10.0 * math.log10(linear) if linear > 0 else -math.inf


class SensingNode(Node):
    """Detection and localization answers for the active trajectory."""

    def __init__(self, node_name: str = "sensing", **kwargs: Any):
        """Create the sensing node.

        Subscriptions:
          ``trajectory`` (nav_msgs/Path, latched): the active trajectory. Its pose stamps give the period
            start and the slot length, its length N and its z the altitude; they override the parameters
            ``num_slots``, ``period_s`` and ``altitude_m`` (a warning says when they differ). A Path that
            fails validation (frame, non-finite, non-uniform stamps, L > N) is dropped; the previous stays.
          ``sensing_regions`` (geometry_msgs/PolygonInstanceStamped, latched, depth 32): the same region
            topic as the planner, needed for ``inside_region`` and ``~/check_region``.
          ``detection_requests``, ``localization_requests`` (geometry_msgs/PointStamped): a ground point
            and the request time ``header.stamp`` (zero: now). RViz: remap ``localization_requests``
            from ``/clicked_point``.
        Publications (reliable, depth 10):
          ``detection_results`` (diagnostic_msgs/DiagnosticArray): status ``sensing: detection`` with slot,
            snr_db, threshold_db, detected, inside_region, target_x_m, target_y_m, request_stamp.
          ``localization_results`` (diagnostic_msgs/DiagnosticArray): status ``sensing: localization`` with
            start_slot, slots (the L slot indices, comma-separated), crb_m2, crb_max_m2, satisfied,
            inside_region, target_x_m, target_y_m, request_stamp.
          ``localization_estimates`` (geometry_msgs/PoseWithCovarianceStamped): the target (or, with
            ``simulate_measurements``, its weighted least-squares estimate) with the 2 x 2 CRB matrix as
            the x/y covariance block.
          Extra keys after the contract's: request_time_s, region_known, trajectory_stamp (and for
          localization simulated, estimate_x_m, estimate_y_m); see docs/ros_interfaces.md.
          Results are stamped with the request's stamp. Level OK: detected / CRB satisfied; WARN: not;
          ERROR: no active trajectory yet, or a bad request (the message says why).
        Service:
          ``~/check_region`` (std_srvs/Trigger): exact audit of the active trajectory over the whole region
            (worst CRB over every start slot and every point, worst echo SNR, speed): pass or fail.
        Parameters: the model's scalar scenario keys (defaults from the installed ``config/params.yaml``,
          validated on set like the planner's) and ``simulate_measurements`` (bool, false): draw noisy ranges
          from the model (seeded by ``random_seed``) and publish the WLS estimate instead of the true point.
        ``kwargs`` go to ``rclpy.node.Node``.
        """
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._trajectory: Optional[Trajectory] = None
        self._model: Optional[Model] = None
        self._regions: dict[int, Polygon] = {}
        self._region: Optional[Region] = None
        self._audit: Optional[RegionAudit] = None
        self._declare_parameters()
        self._rng = np.random.default_rng(self._param("random_seed"))

        io = MutuallyExclusiveCallbackGroup()
        self._audit_group = MutuallyExclusiveCallbackGroup()  # the audit must not hold up requests
        self.create_subscription(RosPath, "trajectory", self._on_trajectory, latched_qos(1), callback_group=io)
        self.create_subscription(RosPolygonInstanceStamped, "sensing_regions", self._on_region, latched_qos(32), callback_group=io)
        self.create_subscription(RosPointStamped, "detection_requests", self._on_detection, 10, callback_group=io)
        self.create_subscription(RosPointStamped, "localization_requests", self._on_localization, 10, callback_group=io)
        self._pub_detection = self.create_publisher(RosDiagnosticArray, "detection_results", 10)
        self._pub_localization = self.create_publisher(RosDiagnosticArray, "localization_results", 10)
        self._pub_estimate = self.create_publisher(RosPoseWithCovarianceStamped, "localization_estimates", 10)
        self.create_service(RosTrigger, "~/check_region", self._on_check_region, callback_group=self._audit_group)
        self.get_logger().info(f"sensing ready (defaults from {self._defaults_path}); waiting for {self.resolve_topic_name('trajectory')}")

    # -- parameters ---------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._defaults_path = declare_scenario_parameters(self, MODEL_KEYS)
        self.declare_parameter("simulate_measurements", False, flag_descriptor(
            "simulate_measurements", "publish the WLS estimate from simulated noisy ranges instead of the true point"))

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            if p.name in MODEL_KEYS:
                reason = check_parameter(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        changes = {p.name: p.value for p in params if p.name in MODEL_KEYS}
        with self._lock:
            traj = self._trajectory
        if changes and traj is not None:
            # validate against the active trajectory and build its model now, from the new values
            # (not later from get_parameter, which could still read the old ones)
            values = {k: self._param(k) for k in MODEL_KEYS}
            values.update(changes)
            try:
                model = self._model_from(values, traj)
            except ScenarioError as exc:
                return SetParametersResult(successful=False, reason=f"{exc} (with the active trajectory's "
                                                                    f"{traj.num_slots} slots)")
            with self._lock:
                if self._trajectory is traj:
                    self._model = model
        if any(p.name == "random_seed" for p in params):
            self._rng = np.random.default_rng([p for p in params if p.name == "random_seed"][0].value)
        return SetParametersResult(successful=True)

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _build_model(self, traj: Trajectory) -> Model:
        """The model of the current parameters with the trajectory's N, slot length and altitude (raises ScenarioError)."""
        return self._model_from({k: self._param(k) for k in MODEL_KEYS}, traj)

    @staticmethod
    def _model_from(params: dict, traj: Trajectory) -> Model:
        values = scenario_values(params)
        values.update(num_slots=traj.num_slots, period_s=traj.period_s, altitude_m=traj.altitude_m,
                      users=_PLACEHOLDER_USERS, sensing_regions=_PLACEHOLDER_REGION)
        return Model.from_scenario(Scenario.from_dict(values))

    def _current(self) -> tuple[Optional[Trajectory], Optional[Model], Optional[Region]]:
        """Active trajectory, its model and the region."""
        with self._lock:
            return self._trajectory, self._model, self._region

    # -- inputs -------------------------------------------------------------------------------------
    def _on_trajectory(self, msg: RosPath) -> None:
        def convert():
            traj = path_from_ros(msg, self._param("frame_id"))
            return traj, self._build_model(traj)

        parsed = convert_input(self, "trajectory", "trajectory", convert)
        if parsed is DROPPED:
            return
        traj, model = parsed
        differs = [k for k, v in (("num_slots", traj.num_slots), ("period_s", traj.period_s), ("altitude_m", traj.altitude_m))
                   if not math.isclose(float(self._param(k)), float(v), rel_tol=1e-6)]
        if differs:
            self.get_logger().warning(f"trajectory differs from the parameters in {', '.join(differs)}: using the trajectory's values")
        with self._lock:
            self._trajectory, self._model = traj, model
        self.get_logger().info(f"active trajectory: {traj.num_slots} slots of {traj.slot_s:g} s at {traj.altitude_m:g} m, "
                               f"period start {traj.start_ns / 1e9:.3f} s")

    def _on_region(self, msg: RosPolygonInstanceStamped) -> None:
        parsed = convert_input(self, "sensing_regions", "regions", lambda: polygon_from_ros(msg, self._param("frame_id")))
        if parsed is DROPPED:
            return
        region_id, polygon = parsed
        with self._lock:
            if polygon is None:
                self._regions.pop(region_id, None)
            else:
                self._regions[region_id] = polygon
            self._region = regions_from_polygons(self._regions)
            self._audit = None
        self.get_logger().info(f"sensing_regions: {len(self._regions)} regions")

    # -- requests -----------------------------------------------------------------------------------
    def _request(self, msg: RosPointStamped):
        """Common part: (xy, time ns, trajectory, model, region) or an error message."""
        raw = (msg.point.x, msg.point.y)
        try:
            xy, t_ns = point_from_ros(msg, self._param("frame_id"))
        except ValueError as exc:
            return raw, None, None, None, None, str(exc)
        if t_ns == 0:
            t_ns = self.get_clock().now().nanoseconds
        traj, model, region = self._current()
        if traj is None or model is None:
            return xy, t_ns, None, None, None, (f"no active trajectory: nothing received on {self.resolve_topic_name('trajectory')} "
                                                f"yet (call the planner's ~/plan)")
        return xy, t_ns, traj, model, region, ""

    @staticmethod
    def _inside(region: Optional[Region], xy: np.ndarray) -> bool:
        return bool(region.contains(xy[None, :])[0]) if region is not None else False

    def _on_detection(self, msg: RosPointStamped) -> None:
        try:
            status = self._detection(msg)
        except Exception as exc:  # never raise out of a callback
            status = diag.detection_status(diag.ERROR, f"internal error: {exc!r}", msg.header.stamp, (msg.point.x, msg.point.y),
                                           hardware_id=self.get_fully_qualified_name())
        self._pub_detection.publish(diag.array_to_ros([status], msg.header.stamp, self._param("frame_id")))

    def _detection(self, msg: RosPointStamped):
        xy, t_ns, traj, model, region, error = self._request(msg)
        hw = self.get_fully_qualified_name()
        if error:
            self.get_logger().warning(f"detection request: {error}")
            return diag.detection_status(diag.ERROR, error, msg.header.stamp, xy, hardware_id=hw)
        n = traj.slot_at(t_ns)
        snr = float(model.echo_snr(traj.xy_m[n:n + 1], xy[None, :])[0, 0])
        threshold = model.detection_snr_threshold
        detected = snr >= threshold
        inside = self._inside(region, xy)
        message = (f"slot {n}: echo SNR {_db(snr):.2f} dB {'>=' if detected else '<'} {_db(threshold):.2f} dB: "
                   f"{'detected' if detected else 'not detected'}" + ("" if inside else " (outside the sensing region)"))
        return diag.detection_status(diag.OK if detected else diag.WARN, message, msg.header.stamp, xy, slot=n, snr_db=_db(snr),
                                     threshold_db=_db(threshold), detected=detected, inside_region=inside,
                                     extra={"request_time_s": t_ns / 1e9, "region_known": region is not None,
                                            "trajectory_stamp": stamp_to_text(time_to_ros(traj.start_ns))}, hardware_id=hw)

    def _on_localization(self, msg: RosPointStamped) -> None:
        estimate = None
        try:
            status, estimate = self._localization(msg)
        except Exception as exc:
            status = diag.localization_status(diag.ERROR, f"internal error: {exc!r}", msg.header.stamp, (msg.point.x, msg.point.y),
                                              hardware_id=self.get_fully_qualified_name())
        self._pub_localization.publish(diag.array_to_ros([status], msg.header.stamp, self._param("frame_id")))
        if estimate is not None:
            self._pub_estimate.publish(estimate)

    def _localization(self, msg: RosPointStamped):
        xy, t_ns, traj, model, region, error = self._request(msg)
        hw = self.get_fully_qualified_name()
        if error:
            self.get_logger().warning(f"localization request: {error}")
            return diag.localization_status(diag.ERROR, error, msg.header.stamp, xy, hardware_id=hw), None
        m = traj.slot_at(t_ns)
        slots = window_indices(traj.num_slots, model.localization_slots, m)
        crb = float(crb_for_windows(model, traj.xy_m, np.array([m]), xy[None, :])[0])
        satisfied = crb <= model.crb_max_m2
        inside = self._inside(region, xy)
        extra: dict[str, Any] = {"request_time_s": t_ns / 1e9, "region_known": region is not None,
                                 "trajectory_stamp": stamp_to_text(time_to_ros(traj.start_ns)),
                                 "simulated": bool(self._param("simulate_measurements"))}
        estimate = None
        if math.isfinite(crb):
            cov = crb_matrix_m2(model, traj.xy_m, xy, m)
            cov = 0.5 * (cov + cov.T)
            point = xy
            if self._param("simulate_measurements"):
                positions = window_positions(model, traj.xy_m, m)
                with self._lock:
                    measured = simulate_ranges(model, positions, xy, self._rng)
                point = wls_estimate(model, positions, measured, xy)
                extra.update(estimate_x_m=float(point[0]), estimate_y_m=float(point[1]))
            estimate = estimate_to_ros(point, cov, self._param("frame_id"), msg.header.stamp)
        message = (f"slots {slots[0]}..{slots[-1]}: CRB {crb:.4g} m^2 {'<=' if satisfied else '>'} {model.crb_max_m2:g} m^2: "
                   f"{'satisfied' if satisfied else 'not satisfied'}" + ("" if inside else " (outside the sensing region)"))
        status = diag.localization_status(diag.OK if satisfied else diag.WARN, message, msg.header.stamp, xy, start_slot=m,
                                          slots=slots.tolist(), crb_m2=crb, crb_max_m2=model.crb_max_m2, satisfied=satisfied,
                                          inside_region=inside, extra=extra, hardware_id=hw)
        return status, estimate

    # -- audit --------------------------------------------------------------------------------------
    def _on_check_region(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        try:
            response.success, response.message = self._check_region()
        except Exception as exc:
            self.get_logger().error(f"~/check_region failed: {exc!r}")
            response.success, response.message = False, f"fail: internal error: {exc!r}"
        return response

    def _check_region(self) -> tuple[bool, str]:
        traj, model, region = self._current()
        if traj is None or model is None:
            return False, "fail: no active trajectory (nothing received on trajectory yet)"
        if region is None:
            return False, "fail: no sensing region (nothing received on sensing_regions yet)"
        with self._lock:
            if self._audit is None or self._audit.region is not region:
                self._audit = RegionAudit(region)
            audit = self._audit
        rep = exact_check(model, audit, traj.xy_m)
        worst_slot = int(np.argmax(rep.worst.per_slot_crb_m2))
        wx, wy = rep.worst.per_slot_point_m[worst_slot]
        text = (f"worst CRB {rep.worst.max_crb_m2:.4f} m^2 (limit {rep.crb_limit_m2:g}) at ({wx:.2f}, {wy:.2f}) for start slot "
                f"{worst_slot}, worst echo SNR {_db(rep.min_snr):.2f} dB (threshold {_db(rep.snr_threshold):.2f} dB), "
                f"max step {rep.max_step_m:.3f} m (limit {rep.max_step_limit_m:.3f} m)")
        if rep.ok:
            return True, "pass: " + text
        return False, "fail: " + "; ".join(rep.failures()) + "; " + text


def main(args: Optional[list[str]] = None) -> int:
    return run_node(SensingNode, "sensing", num_threads=3, args=args)


if __name__ == "__main__":
    sys.exit(main())
