"""The planner node: ROS glue around the plan job (CONTRACT sections 3-6).

Parameters in, one job call, messages out: a plan request is ``operations.plan_job.PlanJob``, solved in
``planner.worker.PlanWorker``; the kept plan is ``operations.plan_store.PlanStore``, the inputs
``operations.plan_inputs`` and ``msg_adapters.scenario_inputs``, the messages ``msg_adapters.plan_outputs``.
It publishes no setpoint: the ``trajectory_server`` streams ``trajectory_timed`` and owns the tracking
monitor (CONTRACT section 6). Run: ``ros2 run uav_isac_ros planner --ros-args --params-file config/params.yaml``.
"""
from __future__ import annotations

import sys
import threading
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
from nav_msgs.msg import Path as RosPath
from sensor_msgs.msg import NavSatFix as RosNavSatFix
from std_msgs.msg import Float64MultiArray as RosFloat64MultiArray
from std_srvs.srv import Trigger as RosTrigger
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import polygon_from_ros, stamp_to_text, time_to_ros, users_from_ros
from msg_adapters.node_parameters import PLANNER_PARAMETERS, table_error
from msg_adapters.parameters import (MODEL_KEYS, PLAN_PARAMETERS_TOPIC, PLANNER_KEYS, check_parameter, origin_descriptor,
                                     origin_parameter_error)
from msg_adapters.plan_outputs import PlanOutputs, Published, plan_outputs
from msg_adapters.planner_status import event_status, heartbeat_status
from msg_adapters.scenario_inputs import scenario_from_inputs

from uav_isac_ros.geo.origin import ORIGIN_KEYS
from uav_isac_ros.nodes.base import (DROPPED, ManagedNode, convert_input, declare_scenario_parameters, latched_qos,
                                     log_callback_error, run_node)
from uav_isac_ros.operations.plan_job import (JobEvent, JobOutcomeKind, JobPorts, JobState, Level, PlanJob, PublishedLoop,
                                              PublishReport, SystemClock)
from uav_isac_ros.operations.plan_inputs import PlanInputs
from uav_isac_ros.operations.plan_store import KeptState, PlanStore, default_state_dir
from uav_isac_ros.planner import PlanResult
from uav_isac_ros.planner.worker import PlanWorker
from uav_isac_ros.scenario import combination_error

class PlannerNode(ManagedNode):
    """Plans the UAV trajectory and schedule for the current users, regions and parameters."""

    def __init__(self, node_name: str = "planner", **kwargs: Any):
        """Create the planner (a managed node: with ``autostart`` it configures and activates itself).

        Inputs (latched, in every state): ``users``, ``sensing_regions`` (a bad message is dropped with a warning,
        the previous input stays). Services: ``~/plan`` (answers once published; "busy", "inactive", "cancelled",
        "failed: ..."), ``~/cancel``, the lifecycle services. Latched outputs (stamped with the period start):
        ``trajectory``, ``trajectory_timed``, ``origin``, ``schedule``, ``deployment_region``,
        ``reference_targets``, ``plan_parameters``; ``/diagnostics`` ``planner: <method>`` at 1 Hz and at every
        plan event. Parameters: the scalar scenario keys, the origin keys and the rows of
        ``msg_adapters.node_parameters.PLANNER_PARAMETERS``; ``autostart``. docs/ros_interfaces.md has the
        details. ``kwargs`` go to ``rclpy.node.Node``.
        """
        super().__init__(node_name, **kwargs)
        self._state_lock = threading.Lock()
        self.inputs = PlanInputs()  # the latest users and regions
        self._published: Optional[Published] = None
        self._replan_timer = None
        self._worker = PlanWorker()  # the process starts at configure (in the background)
        self._declare_parameters()
        self._store = PlanStore(Path(self._param("state_dir") or default_state_dir(self.get_fully_qualified_name())))
        self._worker.set_memory_limit(float(self._param("worker_memory_limit_mb")) or None)  # 0: no cap
        self._job = PlanJob(JobPorts(
            serving=lambda: self._serving, inactive_text=lambda: self.inactive_text("planner"), snapshot=self._snapshot,
            published=self._published_loop, switch_lead_s=lambda: float(self._param("switch_lead_s")),
            auto_replan=lambda: bool(self._param("auto_replan")), solve=self._solve, prepare=self._prepare,
            publish=self._publish_outputs, report=self._report, progress=self._on_progress,
            restart_debounce=self._input_changed, alive=self.context.ok),
            SystemClock(lambda: self.get_clock().now().nanoseconds))

        self._plan_group = ReentrantCallbackGroup()  # ~/plan and auto-replan: one plans while another is refused
        io_group = MutuallyExclusiveCallbackGroup()  # input subscriptions
        cancel_group = MutuallyExclusiveCallbackGroup()  # ~/cancel answers during a plan
        status_group = MutuallyExclusiveCallbackGroup()  # the 1 Hz status
        self.create_subscription(RosPoseArray, "users", self._on_users, latched_qos(1), callback_group=io_group)
        self.create_subscription(RosPolygonInstanceStamped, "sensing_regions", self._on_region, latched_qos(32),
                                 callback_group=io_group)
        self._pub_path = self.create_publisher(RosPath, "trajectory", latched_qos())
        self._pub_timed = self.create_publisher(RosMultiDOFJointTrajectory, "trajectory_timed", latched_qos())
        self._pub_origin = self.create_publisher(RosNavSatFix, "origin", latched_qos())
        self._pub_schedule = self.create_publisher(RosFloat64MultiArray, "schedule", latched_qos())
        self._pub_omega = self.create_publisher(RosPolygonStamped, "deployment_region", latched_qos())
        self._pub_reference = self.create_publisher(RosPoseArray, "reference_targets", latched_qos())
        self._pub_plan_parameters = self.create_publisher(RosParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos())
        self._pub_diag = self.create_publisher(RosDiagnosticArray, "/diagnostics", 10)
        self.create_service(RosTrigger, "~/plan", self._on_plan, callback_group=self._plan_group)
        self.create_service(RosTrigger, "~/cancel", self._on_cancel, callback_group=cancel_group)
        self.create_timer(1.0, self._publish_heartbeat, callback_group=status_group)
        self.watch_publisher_qos(callback_group=status_group)
        self.ready_text = f"planner ready (defaults from {self._defaults_path}); call {self.resolve_service_name('~/plan')}"
        self.start_lifecycle()

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        reason = self._check_combination({})
        if reason:
            self.get_logger().error(f"configure failed: {reason}")
            return TransitionCallbackReturn.FAILURE
        # the worker starts in the background (its imports take a second; the first plan waits for it)
        threading.Thread(target=self._start_worker, name="planner-worker-start", daemon=True).start()
        return TransitionCallbackReturn.SUCCESS

    def _start_worker(self) -> None:
        try:
            self._worker.warm_up()
        except Exception as exc:  # noqa: BLE001 - the first plan tries again and fails with the reason
            if not self._worker.closed:  # closed: the node is going away, nothing to warn about
                self.get_logger().warning(f"planning worker did not start: {exc}")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = True
        if self._published is None and self._param("restore_plan"):
            self._restore_kept_plan()
        self.get_logger().info(f"active: {self.resolve_service_name('~/plan')} plans")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        self._job.cancel("the planner was deactivated")
        self.get_logger().info("inactive: ~/plan answers 'inactive'")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_shutdown(state)  # stops serving first: a plan that ends now publishes nothing
        self._job.cancel("the planner is shutting down")
        return result

    # -- parameters ---------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._defaults_path = declare_scenario_parameters(self, PLANNER_KEYS)
        for row in PLANNER_PARAMETERS.values():
            self.declare_parameter(row.name, row.default, row.descriptor)
        for key in ORIGIN_KEYS:
            self.declare_parameter(key, float("nan"), origin_descriptor(key))
        self.declare_autostart()
        reason = self._check_combination({})
        if reason:
            raise ValueError(reason)

    def _check_combination(self, changes: dict[str, Any]) -> Optional[str]:
        """The scenario's rules between keys (``scenario.combination_error``), checked at set time."""
        error = combination_error({**{n: self._param(n) for n in PLANNER_KEYS if self.has_parameter(n)}, **changes})
        return str(error) if error is not None else None

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            reason = (check_parameter(p.name, p.value) if p.name in PLANNER_KEYS else
                      origin_parameter_error(p.name, p.value) if p.name in ORIGIN_KEYS else
                      table_error(PLANNER_PARAMETERS, p.name, p.value))
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        reason = self._check_combination({p.name: p.value for p in params if p.name in PLANNER_KEYS})
        return SetParametersResult(successful=reason is None, reason=reason or "")

    def _after_set_parameters(self, params: list) -> None:
        names = {p.name for p in params}
        if "worker_memory_limit_mb" in names:
            self._worker.set_memory_limit(float(self._param("worker_memory_limit_mb")) or None)  # 0: no cap
        if names & set(PLANNER_KEYS) and self.has_parameter("auto_replan") and self._param("auto_replan"):
            self._input_changed()

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    # -- inputs -------------------------------------------------------------------------------------
    def _on_users(self, msg: RosPoseArray) -> None:
        users = convert_input(self, "users", "users", lambda: users_from_ros(msg, self._param("frame_id")))
        if users is DROPPED:
            return
        changed = self.inputs.set_users(users)
        self.get_logger().info(f"users: {users.shape[0]} ground users" + ("" if users.shape[0] else " (empty set: ~/plan will fail)"))
        if changed:
            self._input_changed()

    def _on_region(self, msg: RosPolygonInstanceStamped) -> None:
        parsed = convert_input(self, "sensing_regions", "regions", lambda: polygon_from_ros(msg, self._param("frame_id")))
        if parsed is DROPPED:
            return
        region_id, polygon = parsed
        changed, count = self.inputs.set_region(region_id, polygon)
        what = f"removed region {region_id}" if polygon is None else f"region {region_id}: {len(polygon.vertices_m)} vertices"
        self.get_logger().info(f"sensing_regions: {what} ({count} regions)")
        if changed:
            self._input_changed()

    def _input_changed(self) -> None:
        """(Re)start the auto-replan debounce."""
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
            outcome = self._job.run(replan=True)
        except Exception as exc:
            log_callback_error(self, "auto replan", exc)
            return
        busy = outcome.kind == JobOutcomeKind.BUSY
        self.get_logger().info(f"auto replan: {outcome.message}" + (" (replans when the running plan ends)" if busy else ""))

    def _snapshot(self):
        """The scenario of the current inputs and parameters, or the reason there is none."""
        users, regions = self.inputs.snapshot()
        return scenario_from_inputs({k: self._param(k) for k in PLANNER_KEYS + ORIGIN_KEYS}, users, regions,
                                    self.resolve_topic_name("users"), self.resolve_topic_name("sensing_regions"))

    # -- planning -----------------------------------------------------------------------------------
    def _on_plan(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        try:
            outcome = self._job.run()
            response.success, response.message = outcome.success, outcome.message
        except Exception as exc:  # never raise out of a callback
            log_callback_error(self, "~/plan", exc)
            response.success, response.message = False, f"failed: internal error: {exc!r}"
        return response

    def _on_cancel(self, request: RosTrigger.Request, response: RosTrigger.Response) -> RosTrigger.Response:
        response.success = self._job.cancel("~/cancel was called")
        response.message = "cancelling the running plan (it answers 'cancelled')" if response.success else "no plan is running"
        return response

    def _solve(self, scenario, warm_xy_m, fixed_start_m, should_stop, progress) -> PlanResult:
        """One plan in the worker process (looked up at each call, so a test may wrap ``_worker.plan``)."""
        return self._worker.plan(scenario, progress=progress, initial_xy_m=warm_xy_m, fixed_start_m=fixed_start_m,
                                 should_stop=should_stop)

    def _published_loop(self) -> Optional[PublishedLoop]:
        pub = self._published
        return PublishedLoop(pub.loop, pub.frame_id) if pub is not None else None

    def _prepare(self, result: PlanResult, start_ns: Optional[int]) -> PlanOutputs:
        start_ns = self.get_clock().now().nanoseconds if start_ns is None else start_ns
        return plan_outputs(result, start_ns, self.get_fully_qualified_name())

    def _publish_outputs(self, out: PlanOutputs) -> PublishReport:
        """Publish prepared outputs and keep the plan; |p_new - p_old| at the publication time for a switch."""
        prev, new = self._published, out.published
        self._pub_plan_parameters.publish(out.plan_parameters)
        self._pub_path.publish(out.path)
        self._pub_timed.publish(out.timed)
        if out.origin is not None:
            self._pub_origin.publish(out.origin)
        t_pub = self.get_clock().now().nanoseconds
        with self._state_lock:
            self._published = new
        for pub, msg in ((self._pub_schedule, out.schedule), (self._pub_omega, out.omega), (self._pub_reference, out.reference)):
            pub.publish(msg)
        self.get_logger().info(f"published trajectory ({new.loop.num_slots} poses, period start "
                               f"{stamp_to_text(time_to_ros(new.loop.start_ns))})")
        try:
            self._store.save(new.result, new.loop.start_ns)
        except Exception as exc:  # noqa: BLE001 - a full disk must not stop the planner
            self.get_logger().warning(f"could not keep the plan in {self._store.directory}: {exc!r}")
        same_frame = prev is not None and prev.frame_id == new.frame_id
        gap = float(np.linalg.norm(new.loop.position_at(t_pub) - prev.loop.position_at(t_pub))) if same_frame else None
        return PublishReport(gap, (t_pub - new.loop.start_ns) / 1e6)

    def _restore_kept_plan(self) -> None:
        """Publish the kept plan again, unchanged (its loop goes on in time); report and ignore a bad one."""
        load = self._store.load({k: self._param(k) for k in MODEL_KEYS + ORIGIN_KEYS})
        if load.state != KeptState.RESTORED:
            if load.state == KeptState.NONE:  # a first start (rclpy: one severity per call site)
                self.get_logger().info(load.why)
            else:
                self.get_logger().warning(load.why)
            return
        self._publish_outputs(self._prepare(load.plan.result, load.plan.start_ns))
        self._job.last_switch = {"switch": "restored"}
        self.get_logger().info(f"restored the kept plan of {self._store.directory} (period start "
                               f"{stamp_to_text(time_to_ros(load.plan.start_ns))}): {load.plan.result.summary()}")

    # -- diagnostics --------------------------------------------------------------------------------
    def _report(self, event: JobEvent) -> None:
        """A plan event: ``planner: <method>`` on ``/diagnostics``, and the log for failures and publications."""
        self._publish_diag(event_status(event, self._job.last_switch, self.get_fully_qualified_name(),
                                        str(self._param("method"))))
        if event.state == JobState.DONE and event.level == Level.OK:  # (rclpy: one severity per call site)
            self.get_logger().info(f"plan: {event.message}")
        elif event.state in (JobState.DONE, JobState.FAILED, JobState.STARTED) and event.level != Level.OK:
            self.get_logger().warning(f"plan: {event.message}")

    def _on_progress(self, record, scenario) -> None:
        self._publish_diag(diag.iteration_status(record, scenario.crb_max_m2, self.get_fully_qualified_name(),
                                                 method=scenario.method))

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

    def _publish_heartbeat(self) -> None:
        """``planner: <method>`` once a second in every state, so an aggregator never marks the node stale."""
        try:
            self._publish_diag(heartbeat_status(self.lifecycle_state(), str(self._job.phase), self._published,
                                                self._job.last_record, self._job.last_switch,
                                                self.get_fully_qualified_name(), str(self._param("method"))))
        except Exception as exc:  # a status must never take the node down
            log_callback_error(self, "status", exc)

    @property
    def active_result(self) -> Optional[PlanResult]:
        """The PlanResult whose outputs are published (None before the first successful plan)."""
        return self._published.result if self._published is not None else None

    @property
    def published(self) -> Optional[Published]:
        """The published trajectory with its period start (None before the first successful plan)."""
        return self._published

    def destroy_node(self) -> None:
        """Stop a running plan at its next poll, wait for it (10 s at most), then destroy."""
        self._serving = False
        self._job.cancel("the node is shutting down")
        self._job.wait_idle(10.0)
        self._worker.close()
        super().destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    return run_node(PlannerNode, "planner", num_threads=4, args=args)


if __name__ == "__main__":
    sys.exit(main())
