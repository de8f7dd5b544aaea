"""Planner, sensing node and a test client on one executor in an isolated context.

The tests of this module share one set of nodes and run in file order: the
first ones see the nodes before any input or trajectory.
"""
from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonInstanceStamped, PolygonStamped, PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import Log, ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from uav_isac_ros.model.crb import crb_for_windows, crb_matrix_m2
from uav_isac_ros.paths import default_params_path
from uav_isac_ros.nodes.base import latched_qos
from uav_isac_ros.nodes.planner import PlannerNode
from uav_isac_ros.scenario import load_scenario, model_of
from uav_isac_ros.nodes.sensing import SensingNode

from .rostest_utils import PAPER, PARAMS, Collector, Spinner, call, wait_until

BOW_TIE = [(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 4.0)]
PLAN_TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def world():
    sc = load_scenario(PAPER)
    spinner = Spinner()
    try:
        planner = spinner.add(PlannerNode(context=spinner.context, parameter_overrides=[
            Parameter("max_iterations", value=3), Parameter("switch_lead_s", value=4.0)]))
        sensing = spinner.add(SensingNode(context=spinner.context))
        client = spinner.node("test_client")
        w = SimpleNamespace(
            sc=sc, spinner=spinner, planner=planner, sensing=sensing, client=client,
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            pub_det=client.create_publisher(PointStamped, "detection_requests", 10),
            pub_loc=client.create_publisher(PointStamped, "localization_requests", 10),
            path=Collector(client, Path, "trajectory", latched_qos()),
            schedule=Collector(client, Float64MultiArray, "schedule", latched_qos()),
            omega=Collector(client, PolygonStamped, "deployment_region", latched_qos()),
            reference=Collector(client, PoseArray, "reference_targets", latched_qos()),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 100),
            det=Collector(client, DiagnosticArray, "detection_results", 50),
            loc=Collector(client, DiagnosticArray, "localization_results", 50),
            est=Collector(client, PoseWithCovarianceStamped, "localization_estimates", 50),
            rosout=Collector(client, Log, "/rosout", 200),
            plan=client.create_client(Trigger, "/planner/plan"),
            check=client.create_client(Trigger, "/sensing/check_region"),
            planner_params=AsyncParameterClient(client, "/planner"),
            sensing_params=AsyncParameterClient(client, "/sensing"),
        )
        wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.pub_regions.get_subscription_count() >= 2
                   and w.pub_det.get_subscription_count() >= 1, 10.0, "discovery of the node subscriptions")
        yield w
    finally:
        spinner.close()


def now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def publish_users(w, users, frame="map"):
    w.pub_users.publish(cv.users_to_ros(np.asarray(users, float), frame, now_ns(w)))


def publish_paper_regions(w):
    for msg in cv.region_to_ros(w.sc.region, "map", now_ns(w)):
        w.pub_regions.publish(msg)


def request(w, pub, results, xy, stamp_ns):
    results.clear()
    pub.publish(cv.point_to_ros(xy, "map", stamp_ns))
    arr = results.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == stamp_ns, 10.0, f"the answer to {xy} at {stamp_ns}")
    return arr.status[0], dg.diagnostic_values(arr.status[0])


def set_param(w, params_client, name, value):
    assert params_client.wait_for_services(timeout_sec=10.0)
    future = params_client.set_parameters([Parameter(name, value=value)])
    return wait_until(lambda: future.done() and future.result(), 10.0, f"setting {name}").results[0]


def warned(w, needle: str, timeout_s: float = 10.0) -> Log:
    return w.rosout.wait_for(lambda m: needle in m.msg and m.level >= Log.WARN, timeout_s, f"a warning containing {needle!r}")


# -- before any input -------------------------------------------------------------------------------
def test_requests_before_any_trajectory_get_an_error_result(world):
    w = world
    st, v = request(w, w.pub_det, w.det, [0.0, 0.0], 123)
    assert st.level == dg.ERROR and "no active trajectory" in st.message and v["slot"] == "-1"
    assert v["request_stamp"] == "0.000000123"
    st, v = request(w, w.pub_loc, w.loc, [5.0, 5.0], 124)
    assert st.level == dg.ERROR and "no active trajectory" in st.message and v["crb_m2"] == "nan"
    assert w.est.messages == []
    res = call(w.check, Trigger.Request(), 10.0)
    assert not res.success and "no active trajectory" in res.message


def test_plan_without_users_or_region_fails_with_the_reason(world):
    w = world
    res = call(w.plan, Trigger.Request(), 10.0)
    assert not res.success and res.message.startswith("no users")
    publish_users(w, np.empty((0, 2)))  # the empty set is kept as "no users"
    wait_until(lambda: w.planner.inputs.users is not None, 10.0, "the planner to take the empty user set")
    res = call(w.plan, Trigger.Request(), 10.0)
    assert not res.success and "no users" in res.message and "empty" in res.message
    publish_users(w, w.sc.users_m)
    wait_until(lambda: w.planner.inputs.users is not None and w.planner.inputs.users.shape == (5, 2), 10.0, "the users")
    res = call(w.plan, Trigger.Request(), 10.0)
    assert not res.success and res.message.startswith("no region")
    assert w.path.messages == []  # nothing published on failure


def test_parameters_have_descriptors_defaults_and_on_set_validation(world):
    w = world
    assert w.planner._defaults_path == default_params_path() == PARAMS  # found without AMENT_PREFIX_PATH
    d = w.planner.describe_parameter("altitude_m")
    assert d.type == ParameterType.PARAMETER_DOUBLE and "[m]" in d.description and d.additional_constraints == "> 0"
    assert w.planner.get_parameter("altitude_m").value == 20.0 and w.planner.get_parameter("num_slots").value == 25
    assert w.sensing.get_parameter("crb_max_m2").value == 10.0
    r = set_param(w, w.planner_params, "altitude_m", -5.0)
    assert not r.successful and "altitude_m" in r.reason
    r = set_param(w, w.planner_params, "localization_slots", 30)
    assert not r.successful and "localization_slots" in r.reason and "num_slots" in r.reason
    r = set_param(w, w.planner_params, "method", "fastest")
    assert not r.successful and "method" in r.reason
    r = set_param(w, w.sensing_params, "range_noise_scale", 0.0)
    assert not r.successful and "range_noise_scale" in r.reason
    assert w.planner.get_parameter("altitude_m").value == 20.0 and w.planner.get_parameter("localization_slots").value == 5
    r = set_param(w, w.planner_params, "tolerance", 1e-3)
    assert r.successful and w.planner.get_parameter("tolerance").value == 1e-3


# -- planning ---------------------------------------------------------------------------------------
def test_plan_publishes_latched_outputs_and_refuses_a_concurrent_request(world):
    w = world
    publish_paper_regions(w)
    wait_until(lambda: len(w.planner.inputs.regions) == 1, 10.0, "the region")
    w.diag.clear()
    first = w.plan.call_async(Trigger.Request())
    wait_until(lambda: any(s.name == "planner: default" and dg.diagnostic_values(s)["state"] == "started"
                           for m in w.diag.messages for s in m.status), 10.0, "the plan to start")
    second = call(w.plan, Trigger.Request(), 10.0)
    assert not second.success and second.message.startswith("busy")
    params = w.planner_params.get_parameters(["max_iterations"])  # parameter services stay responsive
    wait_until(params.done, 10.0, "get_parameters during the plan")
    assert not first.done(), "the plan ended before the concurrent calls were answered: the test proves nothing"
    wait_until(first.done, PLAN_TIMEOUT_S, "the plan")
    res = first.result()
    assert res.success, res.message
    result = w.planner.active_result
    assert res.message.startswith(result.summary() + "; ") and res.message.endswith("first plan")
    assert "min throughput" in res.message and "whole-region max CRB" in res.message

    # a late subscriber still gets every output (latched)
    late = Collector(w.client, Path, "trajectory", latched_qos())
    path = late.wait_for(lambda m: True, 10.0, "the latched trajectory")
    traj = cv.path_from_ros(path, "map")
    np.testing.assert_array_equal(traj.xy_m, result.xy_m)
    assert traj.slot_s == pytest.approx(result.slot_s) and traj.altitude_m == 20.0
    np.testing.assert_array_equal(cv.schedule_from_ros(w.schedule.wait_for(lambda m: True, 10.0, "schedule")), result.schedule)
    omega = cv.boundary_from_ros(w.omega.wait_for(lambda m: True, 10.0, "deployment_region"), "map")
    assert omega.shape[0] > 10 and np.all(result.omega.max_violation_m(omega) <= 1e-3)
    ref = cv.points_from_ros(w.reference.wait_for(lambda m: True, 10.0, "reference_targets"), "map")
    np.testing.assert_allclose(ref, result.reference_targets_m)

    statuses = [s for m in w.diag.messages for s in m.status if s.name == "planner: default"
                and dg.diagnostic_values(s)["state"] not in dg.HEARTBEAT_STATES]
    states = [dg.diagnostic_values(s)["state"] for s in statuses]
    assert states.count("planning") == len(result.iterations) and states[-1] == "done"
    assert "busy" in states
    its = [dg.diagnostic_values(s) for s in statuses if dg.diagnostic_values(s)["state"] == "planning"]
    assert [int(v["iteration"]) for v in its] == [r.iteration for r in result.iterations]
    last_crb, want = float(its[-1]["max_crb_m2"]), result.iterations[-1].max_crb_m2
    assert last_crb == want or (math.isnan(last_crb) and math.isnan(want))  # a record of a search step has no CRB


def test_sensing_answers_are_the_cores_exact_values(world):
    w = world
    result = w.planner.active_result
    path = w.path.wait_for(lambda m: True, 10.0, "trajectory")
    traj = cv.path_from_ros(path, "map")
    wait_until(lambda: w.sensing.active_trajectory is not None and w.sensing.active_trajectory.start_ns == traj.start_ns, 10.0,
               "the sensing node to take the trajectory")
    model = model_of(result.scenario)
    for xy, dt_slots in (([0.0, 0.0], 0.5), ([40.0, -20.0], 7.2), ([300.0, 0.0], 30.0)):
        t = traj.start_ns + int(dt_slots * traj.slot_s * 1e9)
        n = int(dt_slots) % traj.num_slots
        st, v = request(w, w.pub_det, w.det, xy, t)
        snr = model.echo_snr(result.xy_m[n:n + 1], np.array([xy]))[0, 0]
        assert int(v["slot"]) == n and float(v["snr_db"]) == pytest.approx(10 * math.log10(snr), abs=1e-9)
        assert v["detected"] == ("true" if snr >= model.detection_snr_threshold else "false")
        assert v["inside_region"] == ("true" if result.scenario.region.contains(np.array(xy)) else "false")
        st, v = request(w, w.pub_loc, w.loc, xy, t)
        crb = crb_for_windows(model, result.xy_m, np.array([n]), np.array([xy]))[0]
        assert int(v["start_slot"]) == n and float(v["crb_m2"]) == pytest.approx(crb, rel=1e-9)
        assert v["slots"] == ",".join(str((n + i) % 25) for i in range(5))
        assert st.level == (dg.OK if crb <= 10.0 else dg.WARN)
        est = w.est.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the estimate")
        exy, cov = cv.estimate_from_ros(est)
        assert exy.tolist() == xy
        np.testing.assert_allclose(cov, crb_matrix_m2(model, result.xy_m, np.array(xy), n), rtol=1e-9)
    res = call(w.check, Trigger.Request(), 30.0)
    assert res.success and res.message.startswith("pass") and "worst CRB" in res.message


def test_simulated_measurements_publish_the_wls_estimate(world):
    w = world
    assert set_param(w, w.sensing_params, "simulate_measurements", True).successful
    try:
        traj = cv.path_from_ros(w.path.wait_for(lambda m: True, 10.0, "trajectory"), "map")
        xy, t = [10.0, 20.0], traj.start_ns + 1
        st, v = request(w, w.pub_loc, w.loc, xy, t)
        est = w.est.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the estimate")
        exy, cov = cv.estimate_from_ros(est)
        assert v["simulated"] == "true" and [float(v["estimate_x_m"]), float(v["estimate_y_m"])] == exy.tolist()
        err = np.linalg.norm(exy - xy)
        assert 0.0 < err < 10.0 * math.sqrt(np.trace(cov))  # noisy, and within 10 sigma of the CRB
    finally:
        assert set_param(w, w.sensing_params, "simulate_measurements", False).successful


# -- bad input --------------------------------------------------------------------------------------
def test_bad_inputs_are_dropped_with_a_warning_and_the_last_good_state_stays(world):
    w = world
    good = w.planner.active_result
    stamp_before = w.path.messages[-1].header.stamp
    nan_users = w.sc.users_m.copy()
    nan_users[2, 0] = np.nan
    publish_users(w, nan_users)
    warned(w, "users[2] has a non-finite coordinate")
    publish_users(w, w.sc.users_m + 1.0, frame="odom")
    warned(w, "frame_id is 'odom', expected 'map'")
    bow = cv.polygon_to_ros(cv.Polygon(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0))), 5, "map", now_ns(w))
    bow.polygon.polygon.points = [cv.RosPoint32(x=x, y=y) for x, y in BOW_TIE]
    w.pub_regions.publish(bow)
    warned(w, "sensing region 5: polygon is self-intersecting")
    np.testing.assert_array_equal(w.planner.inputs.users, w.sc.users_m)
    assert sorted(w.planner.inputs.regions) == [0] and sorted(w.sensing.regions.by_id) == [0]
    # a failed plan keeps the published outputs
    publish_users(w, np.empty((0, 2)))
    wait_until(lambda: w.planner.inputs.users.shape == (0, 2), 10.0, "the empty user set")
    res = call(w.plan, Trigger.Request(), 10.0)
    assert not res.success and "no users" in res.message
    late = Collector(w.client, Path, "trajectory", latched_qos())
    assert late.wait_for(lambda m: True, 10.0, "the latched trajectory").header.stamp == stamp_before
    assert w.planner.active_result is good
    publish_users(w, w.sc.users_m)
    wait_until(lambda: w.planner.inputs.users.shape == (5, 2), 10.0, "the users again")
    res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
    assert res.success, res.message
    np.testing.assert_array_equal(w.planner.active_result.scenario.users_m, w.sc.users_m)


def test_an_empty_polygon_removes_its_region(world):
    w = world
    w.pub_regions.publish(cv.region_removal_to_ros(0, "map", now_ns(w)))
    wait_until(lambda: not w.planner.inputs.regions and not w.sensing.regions.by_id, 10.0, "both nodes to drop region 0")
    res = call(w.plan, Trigger.Request(), 10.0)
    assert not res.success and res.message.startswith("no region")
    res = call(w.check, Trigger.Request(), 10.0)
    assert not res.success and "no sensing region" in res.message
    publish_paper_regions(w)
    wait_until(lambda: sorted(w.planner.inputs.regions) == [0] and sorted(w.sensing.regions.by_id) == [0], 10.0, "region 0 again")


def test_auto_replan_debounces_and_warm_starts(world):
    w = world
    before = cv.time_from_ros(w.path.messages[-1].header.stamp)
    # the burst's messages are 0.05 s apart; a debounce of 1.5 s keeps them one burst even when the machine stalls
    # the test for most of a second (0.5 s split it once in a loaded CI run: the plan took the burst's second users)
    assert set_param(w, w.planner_params, "auto_replan_delay_s", 1.5).successful
    assert set_param(w, w.planner_params, "auto_replan", True).successful
    try:
        w.diag.clear()
        moved = w.sc.users_m * 0.97
        for k in range(3):  # a burst of changes: one replan after the last
            publish_users(w, moved + 0.1 * k)
            time.sleep(0.05)
        final = moved + 0.2
        w.path.wait_for(lambda m: cv.time_from_ros(m.header.stamp) > before, PLAN_TIMEOUT_S, "the replanned trajectory")
        np.testing.assert_allclose(w.planner.active_result.scenario.users_m, final)
        statuses = [dg.diagnostic_values(s) | {"message": s.message} for m in w.diag.messages for s in m.status
                    if s.name == "planner: default"]
        assert sum(v["state"] == "started" for v in statuses) == 1
        notes = [v["note"] for v in statuses if v["state"] == "planning"]
        assert notes[0].startswith("warm"), notes  # the first record is the warm start's (default: "warm: start")
    finally:
        assert set_param(w, w.planner_params, "auto_replan", False).successful


def test_auto_replan_that_finds_a_plan_running_runs_when_it_ends(world):
    """A replan whose debounce fires while a plan runs is not lost: it is marked pending and the
    running plan restarts the debounce when it ends, so a newer trajectory follows. Deterministic: the
    running plan is held at the start of its solve until the test has fired the debounce (the rule itself is
    ``test/operations/test_plan_job.py``)."""
    w = world
    publish_users(w, w.sc.users_m)
    publish_paper_regions(w)
    wait_until(lambda: w.planner.inputs.users is not None and w.planner.inputs.users.shape == (5, 2)
               and w.planner.inputs.regions, 10.0, "the users and the region")
    assert set_param(w, w.planner_params, "auto_replan_delay_s", 0.3).successful
    entered, release = threading.Event(), threading.Event()
    solve = w.planner._worker.plan

    def held(*args, **kwargs):
        if not entered.is_set():  # only the first plan is held
            entered.set()
            assert release.wait(PLAN_TIMEOUT_S)
        return solve(*args, **kwargs)
    w.planner._worker.plan = held
    try:
        assert w.plan.wait_for_service(timeout_sec=20.0)
        running = w.plan.call_async(Trigger.Request())
        assert entered.wait(20.0), "the plan did not start"
        assert set_param(w, w.planner_params, "auto_replan", True).successful
        w.planner._on_replan_timer()  # the debounce fires during the plan: refused as busy, kept pending
        assert w.planner._job.pending and w.planner._job.running
        release.set()
        wait_until(running.done, PLAN_TIMEOUT_S, "the running plan")
        assert running.result().success, running.result().message
        after_first = cv.time_from_ros(w.path.messages[-1].header.stamp)
        w.path.wait_for(lambda m: cv.time_from_ros(m.header.stamp) > after_first, PLAN_TIMEOUT_S,
                        "the trajectory of the pending replan")
        assert not w.planner._job.pending
    finally:
        release.set()
        w.planner._worker.plan = solve
        assert set_param(w, w.planner_params, "auto_replan", False).successful


def test_the_planner_publishes_no_setpoint(world):
    """CONTRACT section 6: the trajectory server is the one source of setpoints; the planner has no publisher
    of them and no vehicle_pose subscription (its tracking monitor moved there too)."""
    w = world
    names = {name for name, _ in w.planner.get_publisher_names_and_types_by_node(w.planner.get_name(),
                                                                                   w.planner.get_namespace())}
    assert "/trajectory" in names and "/trajectory_timed" in names  # the graph is seen
    assert not names & {"/setpoint", "/setpoint_velocity", "/setpoint_trajectory"}
    subscribed = {name for name, _ in w.planner.get_subscriber_names_and_types_by_node(w.planner.get_name(),
                                                                                        w.planner.get_namespace())}
    assert "/users" in subscribed and "/vehicle_pose" not in subscribed
    statuses = wait_until(lambda: [s.name for m in w.diag.messages for s in m.status
                                   if s.hardware_id == w.planner.get_fully_qualified_name()], 10.0,
                          "a diagnostics status of the planner")  # (alone, no earlier test waited for one)
    assert "planner: tracking" not in statuses


def test_nodes_still_answer_after_everything(world):
    w = world
    st, v = request(w, w.pub_det, w.det, [0.0, 0.0], now_ns(w))
    assert st.level == dg.OK and v["detected"] == "true"
