#!/usr/bin/env python3
"""A launch-free ground station for the uav_isac_ros planner and sensing nodes.

Copy it and adapt it. It uses standard ROS 2 messages only:

1. publishes the users and sensing regions of a scenario file (default: the
   reference scenario ``config/paper.yaml``) on the latched ``users`` and
   ``sensing_regions`` topics; circles are sent as circumscribed polygons, so the
   guarantee over the polygon covers the disc;
2. calls ``<ns>/planner/plan`` (std_srvs/Trigger) and waits for the latched
   ``trajectory`` (nav_msgs/Path) of that plan;
3. sends detection and localization requests (geometry_msgs/PointStamped) at a
   few points and times, matches each answer to its request by ``header.stamp``
   (the answer carries the request's stamp) and target, keeps only answers given
   for this plan's trajectory (``trajectory_stamp``), prints them as a table, and
   asks ``<ns>/sensing/check_region`` for the whole-region audit;
4. reads the same plan's latched ``trajectory_timed`` (trajectory_msgs/MultiDOFJointTrajectory),
   ``plan_parameters`` (rcl_interfaces/ParameterEvent) and, when the planner has an origin,
   ``origin`` (sensor_msgs/NavSatFix), prints the origin and the timed loop (points, lap time,
   fastest leg), and writes the plan as a PLAN.json that ``uav-isac-export`` reads (default
   ``demo_out/demo_plan.json``: trajectory, origin, and the scenario the planner planned: its
   parameters with the users and regions as published);
5. saves a plot of the planned trajectory (default ``demo_out/demo_plan.png``), with the
   latitude/longitude grid when there is an origin;
6. the flight (CONTRACT section 5, ``docs/flight.md``): once the first localization window (slots 0..L-1)
   has been flown by a ``vehicle_pose`` source (the ``follower``, or MAVROS), asks detection and
   localization at the centre and the right edge of the region for the period start and prints the planned
   ``snr_db`` / ``crb_m2`` beside the flown ``snr_flown_db`` / ``crb_flown_m2``, ``flown``,
   ``within_tolerance`` and the answer's level (WARN: a slot was flown outside its disc, the guarantee does
   not cover that answer); then prints the trajectory server's ``trajectory_server: tracking`` diagnostics
   (tracking error, max over the period, tolerance, slots flown outside their discs) and says whether the guarantee covers the
   flight.

Start the nodes first (four terminals, or ``make demo`` which does all of it)::

    .venv/bin/planner --ros-args --params-file config/params.yaml \
        -p origin_lat_deg:=47.3977 -p origin_lon_deg:=8.5456 -p origin_alt_m:=488.0
    .venv/bin/sensing --ros-args --params-file config/params.yaml
    .venv/bin/trajectory_server        # the setpoints (streams the planner's trajectory_timed)
    .venv/bin/follower                 # optional: a simulated vehicle publishing vehicle_pose
    .venv/bin/python examples/ground_station.py --scenario config/paper_geo.yaml

A scenario file with an origin must have the planner's origin (its users and regions are sent in
metres of the plan frame): a different one is refused.

Exit code 0 on success, 1 with a message on stderr otherwise.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonInstanceStamped, PolygonStamped, PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterEvent
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from msg_adapters.conversions import (boundary_from_ros, duration_from_ros, origin_from_ros, path_from_ros, point_to_ros, points_from_ros,
                                      polygon_from_ros, region_to_ros, schedule_from_ros, time_from_ros,
                                      trajectory_timed_from_ros, users_to_ros)
from msg_adapters.diagnostics import diagnostic_values
from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_from_ros
from msg_adapters.setpoints import SERVER_TRACKING_STATUS, server_tracking_from_ros
from uav_isac_ros.geo.origin import ORIGIN_KEYS, Origin
from uav_isac_ros.model.regions import Region
from uav_isac_ros.paths import default_scenario_path
from uav_isac_ros.cli.plotting import save_layout
from uav_isac_ros.scenario import Scenario, ScenarioError, load_scenario, region_to_list


class GroundStationError(RuntimeError):
    """Something the ground station waited for did not happen."""


def latched(depth: int = 1) -> QoSProfile:
    """The nodes' inputs and outputs are latched: reliable + transient local. A default-QoS (volatile)
    publisher of ``users`` or ``sensing_regions`` matches no planner subscription, silently."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def requests() -> QoSProfile:
    """Requests and their answers: reliable, KEEP_ALL, so a burst loses nothing on this side either
    (a depth-10 publisher drops requests it could not deliver yet)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class GroundStation:
    """Publishers, subscriptions and clients of one ground station node (spun by ``spin_until``)."""

    def __init__(self, node: Node):
        self.node = node
        # no QoS event handlers: with rclpy's default ones (incompatible QoS and type) Fast DDS' wait can spin a core
        # for seconds whenever another process joins or leaves the domain (docs/ros_interfaces.md, "QoS")
        publisher = lambda *a: node.create_publisher(  # noqa: E731
            *a, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        subscribe = lambda *a: node.create_subscription(  # noqa: E731
            *a, event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.pub_users = publisher(PoseArray, "users", latched(1))
        self.pub_regions = publisher(PolygonInstanceStamped, "sensing_regions", latched(32))
        self.pub_detection = publisher(PointStamped, "detection_requests", requests())
        self.pub_localization = publisher(PointStamped, "localization_requests", requests())
        self.latest: dict[str, object] = {}
        self.results: list = []
        self.estimates: list = []
        self.published_users: Optional[np.ndarray] = None  # as published: what the planner plans on
        self.region_msgs: list[PolygonInstanceStamped] = []
        for name, kind in (("trajectory", PathMsg), ("schedule", Float64MultiArray), ("deployment_region", PolygonStamped),
                           ("reference_targets", PoseArray), ("trajectory_timed", MultiDOFJointTrajectory),
                           ("origin", NavSatFix), (PLAN_PARAMETERS_TOPIC, ParameterEvent)):
            subscribe(kind, name, lambda msg, n=name: self.latest.__setitem__(n, msg), latched(1))
        subscribe(DiagnosticArray, "detection_results", self.results.append, requests())
        subscribe(DiagnosticArray, "localization_results", self.results.append, requests())
        subscribe(PoseWithCovarianceStamped, "localization_estimates", self.estimates.append, requests())
        self.tracking: list = []  # the trajectory server's ``trajectory_server: tracking`` statuses
        subscribe(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        self.plan_client = node.create_client(Trigger, "planner/plan")
        self.check_client = node.create_client(Trigger, "sensing/check_region")

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.tracking += [st for st in msg.status if st.name == SERVER_TRACKING_STATUS]

    def spin_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise GroundStationError(f"timed out after {timeout_s:g} s waiting for {what}")
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def call(self, client, timeout_s: float) -> Trigger.Response:
        if not client.wait_for_service(timeout_sec=min(timeout_s, 15.0)):
            raise GroundStationError(f"service {client.srv_name} is not available (is the node running?)")
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, timeout_s, f"the answer of {client.srv_name}")
        return future.result()


def publish_scenario(gs: GroundStation, scenario, timeout_s: float) -> None:
    """Publish users and regions, and wait until every matched subscriber acknowledged them."""
    stamp = gs.node.get_clock().now().nanoseconds
    gs.spin_until(lambda: gs.pub_users.get_subscription_count() >= 1 and gs.pub_regions.get_subscription_count() >= 1,
                  timeout_s, "a subscriber of users and sensing_regions (the planner)")
    gs.published_users = np.asarray(scenario.users_m, float).copy()
    gs.pub_users.publish(users_to_ros(gs.published_users, scenario.frame_id, stamp))
    gs.region_msgs = region_to_ros(scenario.region, scenario.frame_id, stamp)
    for msg in gs.region_msgs:
        gs.pub_regions.publish(msg)
    for pub in (gs.pub_users, gs.pub_regions):
        if not pub.wait_for_all_acked(rclpy.duration.Duration(seconds=timeout_s)):
            raise GroundStationError(f"{pub.topic_name}: not acknowledged by its subscribers")


def request_plan(gs: GroundStation, timeout_s: float) -> tuple[str, object]:
    """Call ~/plan (retrying while the planner has not processed the inputs yet) and wait for that plan's Path."""
    requested_ns = gs.node.get_clock().now().nanoseconds
    deadline = time.monotonic() + timeout_s
    while True:
        response = gs.call(gs.plan_client, max(deadline - time.monotonic(), 1.0))
        if response.success:
            break
        if not response.message.startswith(("no users", "no region", "busy", "inactive")) or time.monotonic() > deadline:
            raise GroundStationError(f"plan failed: {response.message}")
        gs.spin_for(0.2)
    gs.spin_until(lambda: "trajectory" in gs.latest and time_from_ros(gs.latest["trajectory"].header.stamp) >= requested_ns,
                  10.0, "the trajectory of the plan")
    return response.message, gs.latest["trajectory"]


def ask(gs: GroundStation, traj, targets, offsets_s, timeout_s: float) -> list[dict]:
    """Send a detection and a localization request per (target, time) and collect both answers."""
    pending = []
    for (x, y) in targets:
        for dt in offsets_s:
            pending.append(((float(x), float(y)), traj.start_ns + int(round(dt * 1e9)), dt))
    traj_stamp = f"{traj.start_ns // 1_000_000_000}.{traj.start_ns % 1_000_000_000:09d}"
    answers: dict[tuple, dict] = {}
    deadline = time.monotonic() + timeout_s
    while len(answers) < 2 * len(pending):
        for (xy, t_ns, dt) in pending:
            for kind, pub in (("detection", gs.pub_detection), ("localization", gs.pub_localization)):
                if (kind, xy, t_ns) not in answers:
                    pub.publish(point_to_ros(xy, traj_frame(gs), t_ns))
        gs.results.clear()
        end = time.monotonic() + 1.0
        while time.monotonic() < end and len(answers) < 2 * len(pending):
            rclpy.spin_once(gs.node, timeout_sec=0.05)
            for arr in list(gs.results):
                st = arr.status[0]
                v = diagnostic_values(st)
                kind = st.name.split(": ")[1]
                key = (kind, (float(v["target_x_m"]), float(v["target_y_m"])), time_from_ros(arr.header.stamp))
                if v.get("trajectory_stamp") == traj_stamp:  # answered with this plan's trajectory
                    answers[key] = dict(v, message=st.message, level=int.from_bytes(st.level, "little"))
            gs.results.clear()
        if time.monotonic() > deadline:
            raise GroundStationError(f"timed out waiting for sensing answers ({len(answers)} of {2 * len(pending)})")
    rows = []
    for (xy, t_ns, dt) in pending:
        rows.append({"x": xy[0], "y": xy[1], "dt": dt, "det": answers[("detection", xy, t_ns)],
                     "loc": answers[("localization", xy, t_ns)]})
    return rows


def stamped(msg) -> int:
    """The period start a plan output carries (``plan_parameters``: ``stamp``; the others: ``header.stamp``)."""
    return time_from_ros(msg.stamp if isinstance(msg, ParameterEvent) else msg.header.stamp)


def plan_outputs(gs: GroundStation, start_ns: int, timeout_s: float) -> tuple[object, dict, Optional[Origin]]:
    """The ``trajectory_timed``, ``plan_parameters`` and (if the plan has one) ``origin`` of the plan whose
    period starts at ``start_ns`` (the Path's stamp): (timed trajectory, parameters, origin or None)."""
    def of_plan(name: str) -> bool:
        return name in gs.latest and stamped(gs.latest[name]) == start_ns
    gs.spin_until(lambda: of_plan("trajectory_timed") and of_plan(PLAN_PARAMETERS_TOPIC), timeout_s,
                  "the trajectory_timed and plan_parameters of the plan")
    timed = trajectory_timed_from_ros(gs.latest["trajectory_timed"])
    _, params = plan_parameters_from_ros(gs.latest[PLAN_PARAMETERS_TOPIC])
    origin = None
    if any(k in params for k in ORIGIN_KEYS):  # a plan with an origin has the three keys, and an origin message
        gs.spin_until(lambda: of_plan("origin"), timeout_s, "the origin of the plan")
        origin = origin_from_ros(gs.latest["origin"])
    return timed, params, origin


def print_timed(msg: MultiDOFJointTrajectory, timed, origin: Optional[Origin], params: dict) -> None:
    """The origin and the timed loop: points, lap time (the sum of one lap's time steps: between the
    points' ``time_from_start``, then the closing leg back to point 0, one slot) and the fastest leg
    (``velocities``) against the speed limit."""
    if origin is None:
        print("origin: none (the planner has no origin_lat_deg/origin_lon_deg/origin_alt_m)")
    else:
        print(f"origin: {origin.lat_deg:.8f} deg N, {origin.lon_deg:.8f} deg E, {origin.alt_m:g} m AMSL (NavSatFix)")
    t_ns = np.array([duration_from_ros(p.time_from_start) for p in msg.points], dtype=np.int64)
    steps_s = np.append(np.diff(t_ns) / 1e9, timed.slot_s)  # the closing leg takes one slot
    speeds = np.hypot(timed.velocities_mps[:, 0], timed.velocities_mps[:, 1])
    print(f"trajectory_timed: {len(msg.points)} points every {timed.slot_s:g} s, lap {steps_s.sum():.3f} s "
          f"(sum of the {steps_s.size} time steps), max leg speed {speeds.max():.3f} m/s "
          f"(limit {float(params.get('max_speed_mps', float('nan'))):g} m/s)")


def plan_document(gs: GroundStation, summary: str, timed, params: dict, origin: Optional[Origin],
                  schedule: Optional[np.ndarray]) -> dict:
    """The plan received, as a PLAN.json (CONTRACT sections 2 and 5) that ``uav-isac-export`` and
    ``uav-isac-verify`` read: the trajectory of ``trajectory_timed``, the ``origin``, and the scenario the
    planner planned (``plan_parameters`` with the users and the regions as published)."""
    region = Region([polygon_from_ros(m)[1] for m in gs.region_msgs])
    values = dict(params, users=np.asarray(gs.published_users, float).tolist(), sensing_regions=region_to_list(region))
    try:
        scenario = Scenario.from_dict(values)
    except ScenarioError as exc:
        raise GroundStationError(f"plan_parameters and the published inputs do not make a scenario: {exc}") from None
    doc = {"status": summary.split(":")[0], "reason": "", "message": summary,
           "source": "ROS: trajectory_timed, origin, plan_parameters (examples/ground_station.py)",
           "scenario": scenario.to_dict(),
           "trajectory": {"x_m": timed.xy_m[:, 0].tolist(), "y_m": timed.xy_m[:, 1].tolist(),
                          "altitude_m": timed.altitude_m, "slot_s": timed.slot_s, "start_ns": timed.start_ns}}
    if origin is not None:
        doc["origin"] = origin.to_dict()
    if schedule is not None:
        doc["schedule"] = np.asarray(schedule, float).tolist()
    return doc


def traj_frame(gs: GroundStation) -> str:
    return gs.latest["trajectory"].header.frame_id


def print_table(rows: list[dict]) -> None:
    head = f"{'x [m]':>8} {'y [m]':>8} {'t-start [s]':>11} {'slot':>4} {'SNR [dB]':>9} {'thr [dB]':>8} {'detected':>8} " \
           f"{'slots':>14} {'CRB [m^2]':>10} {'limit':>6} {'satisfied':>9} {'in D':>5}"
    print(head)
    print("-" * len(head))
    for r in rows:
        d, loc = r["det"], r["loc"]
        print(f"{r['x']:8.1f} {r['y']:8.1f} {r['dt']:11.1f} {d['slot']:>4} {float(d['snr_db']):9.2f} {float(d['threshold_db']):8.2f} "
              f"{d['detected']:>8} {loc['slots']:>14} {float(loc['crb_m2']):10.4f} {float(loc['crb_max_m2']):6g} "
              f"{loc['satisfied']:>9} {d['inside_region']:>5}")


def print_tracking(gs: GroundStation, traj, timeout_s: float) -> None:
    """The trajectory server's latest ``trajectory_server: tracking`` once it judged flown poses of this plan (a few
    seconds of flight), or why there is none (no ``vehicle_pose`` source: not an error, the plan stands)."""
    def judged():
        return any(server_tracking_from_ros(st).poses_judged > 0 for st in gs.tracking)
    try:
        gs.spin_until(judged, timeout_s, "a trajectory_server: tracking status with flown poses")
    except GroundStationError:
        last = server_tracking_from_ros(gs.tracking[-1]).message if gs.tracking else "no trajectory_server: tracking status"
        print(f"tracking: no flown poses judged ({last}; is a follower or vehicle_pose source running?)")
        return
    gs.spin_for(1.2)  # one more 1 Hz status: more poses of the flight
    st = gs.tracking[-1]
    r = server_tracking_from_ros(st)
    level = LEVELS.get(int(r.level), str(int(r.level)))
    print(f"tracking: {level} {r.message} (error_m {r.error_m:.2f}, max_error_m {r.max_error_m:.2f}, tolerance_m "
          f"{r.tolerance_m:g}, slots_outside [{', '.join(map(str, r.slots_outside))}], {r.poses_judged} poses)")
    if r.tolerance_m == 0.0:
        print("tracking: tracking_tolerance_m is 0: the plan covers no deviation; set it to the eps of docs/flight.md")
    elif r.slots_outside:
        print(f"flight: WARN: slots {', '.join(map(str, r.slots_outside))} were flown outside the {r.tolerance_m:g} m discs "
              "of their poses: the plan's guarantee does not cover the answers for them")
    elif r.level == 0:
        print(f"flight: every slot judged so far was flown within {r.tolerance_m:g} m of its pose: the plan's guarantee "
              "covers the flight (max_error_m is over the whole loop: the swing out of the corners, after the slot times)")


LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}  # diagnostic_msgs/DiagnosticStatus levels


def print_flown(gs: GroundStation, traj, targets, window_slots: int, timeout_s: float) -> None:
    """Ask detection and localization at ``targets`` for the period start (t-start 0: slot 0, and the localization
    window of slots 0..L-1) once that window has been flown, and print the planned values beside the flown ones
    (``snr_flown_db``, ``crb_flown_m2``, ``flown``, ``within_tolerance``) with each answer's level (WARN: not covered
    by the plan's guarantee). Keys are read with ``.get``: an older sensing node reports none of them."""
    slot_ns = int(round(traj.slot_s * 1e9))
    flown_by_ns = traj.start_ns + (window_slots - 1) * slot_ns  # the window's last slot time
    gs.spin_until(lambda: gs.node.get_clock().now().nanoseconds >= flown_by_ns + 200_000_000,
                  window_slots * traj.slot_s + timeout_s, f"slots 0..{window_slots - 1} to be flown")
    deadline = time.monotonic() + timeout_s
    while True:  # a pose after the last slot time completes a partial window; until the sensing node has it, ask again
        rows = ask(gs, traj, targets, [0.0], timeout_s)
        if all(r["loc"].get("flown") != "partial" for r in rows) or time.monotonic() > deadline:
            break
        gs.spin_for(0.2)
    if not any(k in r["det"] or k in r["loc"] for r in rows for k in ("snr_flown_db", "crb_flown_m2", "flown")):
        print("flown answers: not reported by this sensing node (no snr_flown_db / crb_flown_m2)")
        return
    if all(r["loc"].get("flown") == "none" for r in rows):
        print("flown answers: none: the sensing node has no flown position of slots 0.."
              f"{window_slots - 1} (is a follower or vehicle_pose source running?)")
    eps = rows[0]["loc"].get("tracking_tolerance_m", "n/a")
    print(f"flown answers for t-start 0 s (slot 0; localization window of {window_slots} slots, flown by now; "
          f"tracking_tolerance_m {eps}):")
    for r in rows:
        det, loc = r["det"], r["loc"]
        where = f"({r['x']:.1f}, {r['y']:.1f}) m"
        print(f"  detection    at {where}, slot {det['slot']}: snr_db {float(det['snr_db']):.2f} planned, snr_flown_db "
              f"{float(det.get('snr_flown_db', 'nan')):.2f} flown, flown {det.get('flown', 'n/a')}, within_tolerance "
              f"{det.get('within_tolerance', 'n/a')}: {LEVELS.get(det['level'], det['level'])}")
        print(f"  localization at {where}, slots {loc['slots']}: crb_m2 {float(loc['crb_m2']):.4f} planned, crb_flown_m2 "
              f"{float(loc.get('crb_flown_m2', 'nan')):.4f} flown, flown {loc.get('flown', 'n/a')}, within_tolerance "
              f"{loc.get('within_tolerance', 'n/a')}: {LEVELS.get(loc['level'], loc['level'])}")
        for kind, answer in (("detection", det), ("localization", loc)):
            if answer["level"] != 0:
                print(f"    {kind} {LEVELS.get(answer['level'], answer['level'])}: {answer['message']}")


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=str(default_scenario_path()), help="scenario YAML (users and regions)")
    parser.add_argument("--namespace", default="", help="namespace of the nodes, e.g. /uav1")
    parser.add_argument("--plot", default="demo_out/demo_plan.png", help="where to save the plot")
    parser.add_argument("--plan-json", default="demo_out/demo_plan.json",
                        help="where to write the plan received, as a PLAN.json for uav-isac-export")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each step")
    args, ros_args = parser.parse_known_args(argv)
    scenario = load_scenario(args.scenario)
    rclpy.init(args=ros_args)
    node = Node("ground_station", namespace=args.namespace or None)
    try:
        gs = GroundStation(node)
        publish_scenario(gs, scenario, args.timeout)
        print(f"published {scenario.num_users} users and {len(scenario.region.parts)} regions from {args.scenario}")
        summary, path_msg = request_plan(gs, args.timeout)
        print(f"plan: {summary}")
        traj = path_from_ros(path_msg)
        print(f"trajectory: {traj.num_slots} poses, slot {traj.slot_s:g} s, altitude {traj.altitude_m:g} m, "
              f"period start {traj.start_ns / 1e9:.3f} s")
        timed, params, origin = plan_outputs(gs, traj.start_ns, args.timeout)
        if not np.array_equal(timed.xy_m, traj.xy_m):
            raise GroundStationError("trajectory_timed and trajectory of the same stamp have different poses")
        if scenario.origin is not None and scenario.origin != origin:
            raise GroundStationError(f"{args.scenario} has origin {scenario.origin}, the planner "
                                     f"{origin}: its users and regions were sent in metres at another origin "
                                     "(set the planner's origin_* parameters to the file's)")
        print_timed(gs.latest["trajectory_timed"], timed, origin, params)
        lo, hi = scenario.region.bounding_box()
        center = 0.5 * (lo + hi)
        targets = [center, np.array([hi[0], center[1]]), hi + np.array([100.0, 50.0])]  # centre, right edge, outside
        offsets = [0.0, 3.5 * traj.slot_s, traj.period_s + 10.0 * traj.slot_s]
        rows = ask(gs, traj, targets, offsets, args.timeout)
        print_table(rows)
        window = int(params.get("localization_slots", 1))
        print_flown(gs, traj, targets[:2], window, args.timeout)  # waits until the first window is flown (L slots)
        print_tracking(gs, traj, min(args.timeout, 15.0))
        audit = gs.call(gs.check_client, args.timeout)
        print(f"check_region: {audit.message}")
        gs.spin_until(lambda: all(k in gs.latest for k in ("schedule", "deployment_region", "reference_targets")), 10.0,
                      "schedule, deployment_region and reference_targets")
        schedule = schedule_from_ros(gs.latest["schedule"])
        plan_json = Path(args.plan_json)
        plan_json.parent.mkdir(parents=True, exist_ok=True)
        plan_json.write_text(json.dumps(plan_document(gs, summary, timed, params, origin, schedule), indent=1))
        print(f"plan file: {plan_json} (the plan received; uav-isac-export reads it)")
        out = save_layout(args.plot, f"uav_isac_ros ground station: {summary.split(',')[0]}", xy_m=traj.xy_m,
                          users_m=scenario.users_m, region=scenario.region,
                          omega_boundary_m=boundary_from_ros(gs.latest["deployment_region"]),
                          reference_m=points_from_ros(gs.latest["reference_targets"]),
                          schedule=schedule, origin=origin)
        print(f"plot: {out}")
        if not audit.success:
            raise GroundStationError(f"the whole-region audit failed: {audit.message}")
        return 0
    except (GroundStationError, ValueError, OSError) as exc:
        print(f"ground station: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
