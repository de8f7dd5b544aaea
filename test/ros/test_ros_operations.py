"""Operations (issue 10), in process: continuous plan switches, managed nodes, cancel,
1 Hz diagnostics, one source of truth for the plan's parameters and frame, large polygons.

The tests share one planner, one sensing node and a client, and run in file order; the first
plan is made by the fixture. Every re-plan switches at ``now + switch_lead_s``.
"""
from __future__ import annotations

import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonInstanceStamped, PoseArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Path
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from uav_isac_ros.nodes import sensing as sensing_module
from uav_isac_ros.nodes.base import latched_qos, request_qos, results_qos
from uav_isac_ros.nodes.planner import PlannerNode
from uav_isac_ros.model.regions import Circle
from uav_isac_ros.scenario import load_scenario
from uav_isac_ros.nodes.sensing import SensingNode

from .rostest_utils import PAPER, Collector, Spinner, call, wait_until

LEAD_S = 4.0
PLAN_TIMEOUT_S = 90.0
CONTINUITY_M = 0.5  # the contract's bound on |p_new(t) - p_old(t)| at the publication time


@pytest.fixture(scope="module")
def world():
    sc = load_scenario(PAPER)
    spinner = Spinner()
    try:
        planner = spinner.add(PlannerNode(context=spinner.context, parameter_overrides=[
            Parameter("max_iterations", value=3), Parameter("switch_lead_s", value=LEAD_S)]))
        sensing = spinner.add(SensingNode(context=spinner.context))
        client = spinner.node("ops_client")
        w = SimpleNamespace(
            sc=sc, spinner=spinner, planner=planner, sensing=sensing, client=client,
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            pub_det=client.create_publisher(PointStamped, "detection_requests", request_qos()),
            pub_loc=client.create_publisher(PointStamped, "localization_requests", request_qos()),
            path=Collector(client, Path, "trajectory", latched_qos()),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 500),
            det=Collector(client, DiagnosticArray, "detection_results", results_qos()),
            loc=Collector(client, DiagnosticArray, "localization_results", results_qos()),
            rosout=Collector(client, Log, "/rosout", 500),
            plan=client.create_client(Trigger, "/planner/plan"),
            cancel=client.create_client(Trigger, "/planner/cancel"),
            planner_params=AsyncParameterClient(client, "/planner"),
            sensing_params=AsyncParameterClient(client, "/sensing"),
            lifecycle={name: (client.create_client(ChangeState, f"/{name}/change_state"),
                              client.create_client(GetState, f"/{name}/get_state")) for name in ("planner", "sensing")},
        )
        wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.pub_regions.get_subscription_count() >= 2
                   and w.pub_loc.get_subscription_count() >= 1, 10.0, "discovery of the node subscriptions")
        publish_inputs(w, sc.users_m)
        res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
        assert res.success and res.message.endswith("first plan"), res.message
        yield w
    finally:
        spinner.close()


def now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def publish_inputs(w, users, region=None, frame="map"):
    """Publish users and regions (ids 0, 1, ...) and wait until both nodes hold exactly these."""
    w.pub_users.publish(cv.users_to_ros(np.asarray(users, float), frame, now_ns(w)))
    msgs = cv.region_to_ros(region or w.sc.region, frame, now_ns(w))
    for m in msgs:
        w.pub_regions.publish(m)
    sent = {k: cv.Polygon(tuple((float(np.float32(x)), float(np.float32(y))) for x, y in p.vertices_m))  # as Point32 carries them
            for k, p in (cv.polygon_from_ros(m) for m in msgs)}
    wait_until(lambda: w.planner.inputs.users is not None and np.array_equal(w.planner.inputs.users, np.asarray(users, float))
               and all(w.planner.inputs.regions.get(k) == p and w.sensing.regions.by_id.get(k) == (frame, p) for k, p in sent.items()),
               10.0, "the inputs")


def set_param(params_client, name, value):
    assert params_client.wait_for_services(timeout_sec=10.0)
    future = params_client.set_parameters([Parameter(name, value=value)])
    return wait_until(lambda: future.done() and future.result(), 10.0, f"setting {name}").results[0]


def done_status(w, after_ns: int):
    """The planner's last ``done`` status stamped after ``after_ns``, as (status, values)."""
    def find():
        for m in reversed(w.diag.messages):
            for s in m.status:
                if s.name == "planner: default" and cv.time_from_ros(m.header.stamp) >= after_ns:
                    v = dg.diagnostic_values(s)
                    if v["state"] == "done":
                        return s, v
        return None
    return wait_until(find, 10.0, "the planner's done status")


def replan(w):
    """~/plan as a re-plan; returns (answer, old Published, new Published, done values, request time)."""
    old, asked = w.planner.published, now_ns(w)
    res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
    assert res.success, res.message
    new = w.planner.published
    assert new is not old
    return res, old, new, done_status(w, asked)[1], asked


def assert_continuous(w, old, new, done, asked):
    ts = new.loop.start_ns
    assert ts >= asked + int(LEAD_S * 1e9) - 1  # the switch is at the lead, never earlier
    np.testing.assert_allclose(new.loop.xy_m[0], old.loop.position_at(ts), atol=1e-6)  # pose 0 = p_old(t_s)
    assert done["switch"] == "continuous" and float(done["switch_gap_m"]) <= CONTINUITY_M, done
    # the received Path is the published one, stamped t_s, within the speed limit (cyclic)
    path = w.path.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == ts, 10.0, "the new Path")
    traj = cv.path_from_ros(path, new.frame_id)
    np.testing.assert_array_equal(traj.xy_m, new.loop.xy_m)
    sc = new.result.scenario
    assert np.linalg.norm(np.roll(traj.xy_m, -1, axis=0) - traj.xy_m, axis=1).max() <= sc.max_speed_mps * traj.slot_s * (1 + 1e-9)


# -- diagnostics between plans ------------------------------------------------------------------------
def test_both_nodes_publish_diagnostics_once_a_second_between_plans(world):
    w = world
    start = now_ns(w)

    def heartbeats(name, state):
        return [s for m in w.diag.messages if cv.time_from_ros(m.header.stamp) >= start for s in m.status
                if s.name == name and dg.diagnostic_values(s)["state"] == state]
    wait_until(lambda: len(heartbeats("planner: default", "idle")) >= 2 and len(heartbeats("sensing: node", "active")) >= 2,
               10.0, "two heartbeats of each node")
    v = dg.diagnostic_values(heartbeats("planner: default", "idle")[-1])
    assert v["lifecycle_state"] == "active" and v["switch"] == "first" and float(v["objective"]) > 100.0
    v = dg.diagnostic_values(heartbeats("sensing: node", "active")[-1])
    assert v["parameters"] == "plan_parameters" and v["crb_max_m2"] == "10.0"


# -- continuous switches ------------------------------------------------------------------------------
def test_replan_with_the_same_users_switches_continuously(world):
    w = world
    res, old, new, done, asked = replan(w)
    assert_continuous(w, old, new, done, asked)
    assert "continuous switch at" in res.message and done["start"] in ("warm", "cold") and f"{done['start']} start" in res.message
    # the setpoint stream across the switch is the trajectory server's (CONTRACT section 6): its tests fly it


def test_replan_with_changed_users_switches_continuously_by_auto_replan(world):
    w = world
    assert set_param(w.planner_params, "auto_replan_delay_s", 0.3).successful
    assert set_param(w.planner_params, "auto_replan", True).successful
    try:
        old, asked = w.planner.published, now_ns(w)
        moved = w.sc.users_m.copy()
        moved[0] += (60.0, 0.0)  # a user moved 60 m
        publish_inputs(w, moved)
        wait_until(lambda: w.planner.published is not old, PLAN_TIMEOUT_S, "the auto-replanned trajectory")
        new = w.planner.published
        np.testing.assert_array_equal(new.result.scenario.users_m, moved)
        assert_continuous(w, old, new, done_status(w, asked)[1], asked)
    finally:
        assert set_param(w.planner_params, "auto_replan", False).successful
    publish_inputs(w, w.sc.users_m)


def test_regions_that_move_omega_away_give_a_loud_discontinuous_switch(world):
    w = world
    far = type(w.sc.region)([Circle((600.0, 600.0), 50.0)])  # Omega far from where the UAV is commanded
    publish_inputs(w, w.sc.users_m, region=far)
    try:
        old, asked = w.planner.published, now_ns(w)
        res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
        assert res.success and "DISCONTINUOUS switch" in res.message and "fixed start" in res.message, res.message
        status, v = done_status(w, asked)
        assert status.level == dg.WARN and v["switch"] == "discontinuous"
        w.rosout.wait_for(lambda m: "DISCONTINUOUS switch" in m.msg and m.level >= Log.WARN, 10.0, "the warning")
        assert w.planner.published is not old
        assert np.linalg.norm(w.planner.published.loop.xy_m - [600.0, 600.0], axis=1).max() < 260
    finally:  # the later tests need the paper's region and a trajectory over it, whatever failed here
        publish_inputs(w, w.sc.users_m)
        res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)  # back: discontinuous again (Omega moved back)
    assert res.success, res.message


# -- cancel and lifecycle -----------------------------------------------------------------------------
def test_cancel_stops_a_running_plan_and_keeps_the_outputs(world):
    w = world
    before = w.planner.published
    assert set_param(w.planner_params, "method", "paper").successful  # slow: full (P2) at every iteration
    assert set_param(w.planner_params, "max_iterations", 50).successful
    try:
        w.diag.clear()
        pending = w.plan.call_async(Trigger.Request())
        wait_until(lambda: any(s.name == "planner: paper" and dg.diagnostic_values(s)["state"] == "planning"
                               for m in w.diag.messages for s in m.status), PLAN_TIMEOUT_S, "the plan's first iteration")
        assert not pending.done()
        res = call(w.cancel, Trigger.Request(), 10.0)
        assert res.success and "cancelling" in res.message
        wait_until(pending.done, 60.0, "the cancelled plan's answer")
        assert not pending.result().success and pending.result().message.startswith("cancelled: ~/cancel"), pending.result().message
        assert w.planner.published is before
        assert cv.time_from_ros(w.path.messages[-1].header.stamp) == before.loop.start_ns
        res = call(w.cancel, Trigger.Request(), 10.0)
        assert not res.success and res.message == "no plan is running"
    finally:
        assert set_param(w.planner_params, "method", "default").successful
        assert set_param(w.planner_params, "max_iterations", 3).successful


def change_state(w, node, transition):
    change, get = w.lifecycle[node]
    assert call(change, ChangeState.Request(transition=Transition(id=transition)), 20.0).success
    return call(get, GetState.Request(), 10.0).current_state.label


def test_inactive_nodes_refuse_and_active_nodes_serve(world):
    w = world
    assert change_state(w, "planner", Transition.TRANSITION_DEACTIVATE) == "inactive"
    assert change_state(w, "sensing", Transition.TRANSITION_DEACTIVATE) == "inactive"
    try:
        res = call(w.plan, Trigger.Request(), 10.0)
        assert not res.success and res.message.startswith("inactive")
        t = now_ns(w)
        w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "map", t))
        arr = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the answer while inactive")
        assert arr.status[0].level == dg.ERROR and arr.status[0].message.startswith("inactive")
        wait_until(lambda: any(s.name == "planner: default" and dg.diagnostic_values(s)["state"] == "inactive"
                               for m in w.diag.messages for s in m.status), 5.0, "the inactive heartbeat")
    finally:
        assert change_state(w, "planner", Transition.TRANSITION_ACTIVATE) == "active"
        assert change_state(w, "sensing", Transition.TRANSITION_ACTIVATE) == "active"
    t = now_ns(w)
    w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "map", t))
    arr = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the answer once active")
    assert arr.status[0].level == dg.OK


def test_without_autostart_a_node_waits_unconfigured_until_activated(world):
    w = world
    w.spinner.add(PlannerNode(context=w.spinner.context, namespace="/manual",
                              parameter_overrides=[Parameter("autostart", value=False)]))
    change = w.client.create_client(ChangeState, "/manual/planner/change_state")
    get = w.client.create_client(GetState, "/manual/planner/get_state")
    plan = w.client.create_client(Trigger, "/manual/planner/plan")
    assert call(get, GetState.Request(), 10.0).current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    res = call(plan, Trigger.Request(), 10.0)
    assert not res.success and res.message.startswith("inactive: the planner is unconfigured")
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert call(change, ChangeState.Request(transition=Transition(id=transition)), 10.0).success
    assert call(get, GetState.Request(), 10.0).current_state.id == State.PRIMARY_STATE_ACTIVE
    res = call(plan, Trigger.Request(), 10.0)
    assert not res.success and res.message.startswith("no users: publish at least one ground user on /manual/users")


# -- one source of truth ------------------------------------------------------------------------------
def test_the_sensing_node_judges_with_the_planners_crb_limit_and_frame(world):
    w = world
    assert w.sensing.get_parameter("crb_max_m2").value == 10.0
    assert set_param(w.planner_params, "auto_replan_delay_s", 0.3).successful
    assert set_param(w.planner_params, "auto_replan", True).successful
    try:
        old, asked = w.planner.published, now_ns(w)
        assert set_param(w.planner_params, "crb_max_m2", 5.0).successful  # a parameter change re-plans (auto_replan)
        wait_until(lambda: w.planner.published is not old, PLAN_TIMEOUT_S, "the re-plan of the parameter change")
        assert set_param(w.planner_params, "auto_replan", False).successful
        new = w.planner.published
        status, done = done_status(w, asked)
        assert_continuous(w, old, new, done, asked)
        wait_until(lambda: w.sensing.active_trajectory is not None
                   and w.sensing.active_trajectory.start_ns == new.loop.start_ns, 10.0, "the sensing node to take the Path")
        t = new.loop.start_ns + 1
        for xy in ([0.0, 0.0], [45.0, 10.0], [250.0, 250.0]):
            w.pub_loc.publish(cv.point_to_ros(xy, "map", t))
            arr = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t and
                                 dg.diagnostic_values(m.status[0])["target_x_m"] == repr(float(xy[0])), 10.0, "the answer")
            v = dg.diagnostic_values(arr.status[0])
            assert v["crb_max_m2"] == "5.0" and v["parameters"] == "plan_parameters"
            assert v["satisfied"] == ("true" if float(v["crb_m2"]) <= 5.0 else "false")
            t += 1
        assert new.result.scenario.crb_max_m2 == 5.0 and new.result.max_crb_m2 <= 5.0
        # with use_plan_parameters false the sensing node judges with its own crb_max_m2 (10), and back
        for follow, limit, source in ((False, "10.0", "own parameters"), (True, "5.0", "plan_parameters")):
            assert set_param(w.sensing_params, "use_plan_parameters", follow).successful
            wait_until(lambda: w.sensing.active.source == source, 10.0, f"the sensing node to judge with {source}")
            w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "map", t))
            arr = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the answer")
            v = dg.diagnostic_values(arr.status[0])
            assert (v["crb_max_m2"], v["parameters"]) == (limit, source)
            t += 1
        assert float(status.message.split("whole-region max CRB ")[1].split(" ")[0]) <= 5.0
    finally:
        assert set_param(w.planner_params, "auto_replan", False).successful
        assert set_param(w.planner_params, "crb_max_m2", 10.0).successful
    # a planner switched to another frame: its Path is taken, requests are judged in that frame
    assert set_param(w.planner_params, "frame_id", "odom").successful
    try:
        publish_inputs(w, w.sc.users_m, frame="odom")
        res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
        assert res.success and "DISCONTINUOUS switch: frame_id changed from 'map' to 'odom'" in res.message, res.message
        wait_until(lambda: w.sensing.active is not None and w.sensing.active.frame_id == "odom", 10.0, "the odom Path")
        t = now_ns(w)
        w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "odom", t))
        w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "map", t + 1))
        ok = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the odom answer")
        bad = w.loc.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t + 1, 10.0, "the map answer")
        assert ok.status[0].level == dg.OK and ok.header.frame_id == "odom"
        v = dg.diagnostic_values(ok.status[0])
        assert v["inside_region"] == "true" and v["region_known"] == "true"
        assert bad.status[0].level == dg.ERROR and "expected 'odom'" in bad.status[0].message
    finally:
        assert set_param(w.planner_params, "frame_id", "map").successful
        publish_inputs(w, w.sc.users_m)
    res = call(w.plan, Trigger.Request(), PLAN_TIMEOUT_S)
    assert res.success, res.message
    wait_until(lambda: w.sensing.active is not None and w.sensing.active.frame_id == "map", 10.0, "the map Path again")


# -- large polygons -----------------------------------------------------------------------------------
def test_a_1000_vertex_region_is_accepted_while_the_sensing_node_keeps_answering(world, monkeypatch):
    """The region check runs in the input callback group: answers flow while it is held."""
    w = world
    entered, release = threading.Event(), threading.Event()
    real = sensing_module.polygon_from_ros

    def held(msg, frame_id=None):
        if len(msg.polygon.polygon.points) > 100:
            entered.set()
            release.wait(30.0)
        return real(msg, frame_id)
    monkeypatch.setattr(sensing_module, "polygon_from_ros", held)
    rng = np.random.default_rng(5)
    n = 1000
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
    r = rng.uniform(30.0, 50.0, n)
    big = cv.Polygon(tuple(zip(200.0 + r * np.cos(ang), r * np.sin(ang))))
    w.pub_regions.publish(cv.polygon_to_ros(big, 7, "map", now_ns(w)))
    try:
        wait_until(entered.is_set, 10.0, "the sensing node to start checking the 1000-vertex region")
        stamps = [now_ns(w) + k for k in range(20)]
        for t in stamps:
            w.pub_loc.publish(cv.point_to_ros([0.0, 0.0], "map", t))
        for t in stamps:
            w.loc.wait_for(lambda m, t=t: cv.time_from_ros(m.header.stamp) == t, 10.0, "an answer during the region check")
        assert 7 not in w.sensing.regions.by_id  # still being checked: the answers did not wait for it
    finally:
        release.set()
    wait_until(lambda: 7 in w.sensing.regions.by_id and 7 in w.planner.inputs.regions, 10.0, "both nodes to accept the region")
    assert len(w.planner.inputs.regions[7].vertices_m) == n
    w.pub_regions.publish(cv.region_removal_to_ros(7, "map", now_ns(w)))
    wait_until(lambda: 7 not in w.sensing.regions.by_id and 7 not in w.planner.inputs.regions, 10.0, "region 7 removed")


def test_nodes_still_answer_after_everything(world):
    w = world
    t = now_ns(w)
    w.pub_det.publish(cv.point_to_ros([0.0, 0.0], "map", t))
    arr = w.det.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the answer")
    assert arr.status[0].level == dg.OK and math.isfinite(float(dg.diagnostic_values(arr.status[0])["snr_db"]))
