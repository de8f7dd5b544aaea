"""``planner`` and ``sensing`` as subprocesses (the venv's console scripts), driven over DDS from pytest.

The nodes run in the namespace ``/uav1`` (``-r __ns:=/uav1``), so this also checks
that every topic and service is relative. Tests run in file order and share the
two processes; the last one stops them with SIGINT and checks the exit codes.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonInstanceStamped, PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Path
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from uav_isac_ros.model.crb import crb_for_windows, crb_matrix_m2
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.nodes.base import latched_qos, request_qos, results_qos
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.scenario import load_scenario, model_of
from uav_isac_ros.check.exact import exact_check

from .rostest_utils import PAPER, PARAMS, Collector, NodeProcess, Spinner, call, repeat_until, wait_until

NS = "/uav1"
BOW_TIE = [(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 4.0)]
ROS_ARGS = ["--ros-args", "--params-file", str(PARAMS), "-r", f"__ns:={NS}"]


@pytest.fixture(scope="module")
def procs(tmp_path_factory):
    logs = tmp_path_factory.mktemp("nodes")
    planner = NodeProcess("planner", ROS_ARGS + ["-p", "max_iterations:=4"], logs)
    sensing = NodeProcess("sensing", ROS_ARGS, logs)
    p = SimpleNamespace(planner=planner, sensing=sensing, stopped=False)
    try:
        planner.wait_for_log("planner ready", 60.0)
        sensing.wait_for_log("sensing ready", 60.0)
        yield p
    finally:
        if not p.stopped:
            planner.stop()
            sensing.stop()


@pytest.fixture(scope="module")
def world(procs):
    spinner = Spinner()
    try:
        client = spinner.node("cross_process_client", namespace=NS)
        w = SimpleNamespace(
            procs=procs, client=client, sc=load_scenario(PAPER),
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            pub_det=client.create_publisher(PointStamped, "detection_requests", 10),
            pub_loc=client.create_publisher(PointStamped, "localization_requests", 10),
            path=Collector(client, Path, "trajectory", latched_qos()),
            schedule=Collector(client, Float64MultiArray, "schedule", latched_qos()),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 200),
            det=Collector(client, DiagnosticArray, "detection_results", 50),
            loc=Collector(client, DiagnosticArray, "localization_results", 50),
            est=Collector(client, PoseWithCovarianceStamped, "localization_estimates", 50),
            plan=client.create_client(Trigger, "planner/plan"),
            check=client.create_client(Trigger, "sensing/check_region"),
        )
        assert client.resolve_service_name(w.plan.srv_name) == f"{NS}/planner/plan"
        wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.pub_regions.get_subscription_count() >= 2
                   and w.pub_det.get_subscription_count() >= 1 and w.pub_loc.get_subscription_count() >= 1
                   and w.plan.service_is_ready() and w.check.service_is_ready(), 30.0, "discovery of both node processes")
        yield w
    finally:
        spinner.close()


def now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def region_messages(w):
    return cv.region_to_ros(w.sc.region, "map", now_ns(w))


def request(w, pub, results, xy, stamp_ns, timeout_s=10.0):
    results.clear()
    pub.publish(cv.point_to_ros(xy, "map", stamp_ns))
    arr = results.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == stamp_ns, timeout_s, f"the answer to {xy}")
    return arr.status[0], dg.diagnostic_values(arr.status[0])


def plan_until_inputs_arrive(w, timeout_s=60.0):
    """~/plan, retried while the planner has not processed the latched inputs yet."""
    def attempt():
        res = call(w.plan, Trigger.Request(), timeout_s)
        return res if not res.message.startswith(("no users", "no region")) else None
    return wait_until(attempt, timeout_s, "the planner to receive users and regions", poll_s=0.2)


def test_request_before_any_trajectory_gets_an_error_result(world):
    st, v = request(world, world.pub_det, world.det, [1.0, 2.0], 1000)
    assert st.level == dg.ERROR and "no active trajectory" in st.message
    st, v = request(world, world.pub_loc, world.loc, [1.0, 2.0], 1001)
    assert st.level == dg.ERROR and "no active trajectory" in st.message and v["start_slot"] == "-1"


def test_plan_before_inputs_fails_with_no_users(world):
    res = call(world.plan, Trigger.Request(), 20.0)
    assert not res.success and res.message.startswith("no users")


def test_plan_and_check_the_path_with_the_exact_core_formulas(world):
    w = world
    w.pub_users.publish(cv.users_to_ros(w.sc.users_m, "map", now_ns(w)))
    regions = region_messages(w)
    for m in regions:
        w.pub_regions.publish(m)
    requested = now_ns(w)
    res = plan_until_inputs_arrive(w)
    assert res.success, res.message
    path = w.path.wait_for(lambda m: cv.time_from_ros(m.header.stamp) >= requested, 10.0, "the new trajectory")
    traj = cv.path_from_ros(path, "map")
    region = cv.regions_from_polygons(dict(cv.polygon_from_ros(m, "map") for m in regions))
    sc = w.sc.with_updates(sensing_regions=[{"polygon": [list(v) for v in p.vertices_m]} for p in region.parts])
    model = model_of(sc)
    assert traj.num_slots == 25 and traj.slot_s == pytest.approx(4.0) and traj.altitude_m == 20.0
    assert all(p.header.frame_id == "map" and p.pose.position.z == 20.0 for p in path.poses)
    np.testing.assert_allclose(traj.headings_rad, cv.trajectory_headings(traj.xy_m), atol=1e-9)
    # speed, cyclic, with the exact formula
    assert model.step_lengths_m(traj.xy_m).max() <= 10.0 * 4.0 * (1 + 1e-9)
    # Omega (Lemma 1) and the whole-region CRB with the core's exact check
    omega = Omega.of(region, model.detection_radius_m)
    assert np.all(omega.max_violation_m(traj.xy_m) <= 1e-6)
    report = exact_check(model, RegionAudit(region), traj.xy_m, refine_above_m2=0.0)
    assert report.ok, report.failures()
    summary_crb = float(res.message.split("whole-region max CRB ")[1].split(" ")[0])
    assert summary_crb == pytest.approx(report.worst.max_crb_m2, abs=2e-4)
    schedule = cv.schedule_from_ros(w.schedule.wait_for(lambda m: True, 10.0, "the schedule"))
    assert schedule.shape == (25, 5) and np.allclose(schedule.sum(axis=1), 1.0) and schedule.min() >= -1e-9
    u = model.throughput_bits_per_hz(traj.xy_m, schedule, w.sc.users_m)
    summary_u = float(res.message.split("min throughput ")[1].split(" ")[0])
    assert u.min() == pytest.approx(summary_u, abs=1e-4)
    states = [dg.diagnostic_values(s)["state"] for m in w.diag.messages for s in m.status if s.name == "planner: default"
              and dg.diagnostic_values(s)["state"] not in dg.HEARTBEAT_STATES]  # the 1 Hz heartbeat may come after
    assert "planning" in states and states[-1] == "done"
    # the sensing node is another process: the latched Path reaches it on its own schedule; the tests after this
    # one query it, so wait until it has this trajectory (its audit stops answering "no active trajectory")
    wait_until(lambda: not call(w.check, Trigger.Request(), 30.0).message.startswith("fail: no active trajectory"), 30.0,
               "the sensing node to receive the trajectory")
    w.traj, w.model, w.region = traj, model, region


def test_detection_and_localization_answers_match_the_core(world):
    w = world
    traj, model = w.traj, w.model
    for xy, t_rel_s in (([0.0, 0.0], 1.0), ([-30.0, 35.0], 37.9), ([49.0, 0.0], 199.0), ([250.0, -100.0], -2.0)):
        t = traj.start_ns + int(round(t_rel_s * 1e9))
        n = int(math.floor((t_rel_s % traj.period_s) / traj.slot_s))
        st, v = request(w, w.pub_det, w.det, xy, t)
        snr = model.echo_snr(traj.xy_m[n:n + 1], np.array([xy]))[0, 0]
        assert int(v["slot"]) == n
        assert float(v["snr_db"]) == pytest.approx(10 * math.log10(snr), abs=1e-9)
        assert float(v["threshold_db"]) == pytest.approx(10 * math.log10(model.detection_snr_threshold), abs=1e-9)
        inside = bool(w.region.contains(np.array(xy)))
        assert v["inside_region"] == ("true" if inside else "false")
        if inside:
            assert v["detected"] == "true" and st.level == dg.OK  # the guarantee over D
        st, v = request(w, w.pub_loc, w.loc, xy, t)
        crb = crb_for_windows(model, traj.xy_m, np.array([n]), np.array([xy]))[0]
        assert int(v["start_slot"]) == n and float(v["crb_m2"]) == pytest.approx(crb, rel=1e-9)
        assert v["satisfied"] == ("true" if crb <= 10.0 else "false")
        if inside:
            assert v["satisfied"] == "true"
        est = w.est.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == t, 10.0, "the estimate")
        exy, cov = cv.estimate_from_ros(est)
        assert exy.tolist() == xy and est.header.frame_id == "map"
        np.testing.assert_allclose(cov, crb_matrix_m2(model, traj.xy_m, np.array(xy), n), rtol=1e-9)
    # stamp zero means "now"
    w.det.clear()
    w.pub_det.publish(cv.point_to_ros([0.0, 0.0], "map", 0))
    arr = w.det.wait_for(lambda m: True, 10.0, "the answer to a request stamped 0")
    v = dg.diagnostic_values(arr.status[0])
    assert v["request_stamp"] == "0.000000000" and float(v["request_time_s"]) > traj.start_ns / 1e9 - 1.0


def test_check_region_audits_the_whole_region(world):
    res = call(world.check, Trigger.Request(), 30.0)
    assert res.success and res.message.startswith("pass: worst CRB")
    bound = float(res.message.split("proven <= ")[1].split(" ")[0])  # the certificate's upper bound, in the answer
    worst = float(res.message.split("worst CRB ")[1].split(" ")[0])
    assert worst <= bound <= worst * (1 + 1e-3) + 1e-4 and bound <= 10.0


def test_a_burst_of_1000_requests_gets_every_answer_exactly_once(world):
    """1000 localization and 1000 detection requests published at once by one reliable KEEP_ALL publisher
    each: every request is answered exactly once (counted after a last request whose answer comes after
    every other: one publisher, answers in order), with the core's values."""
    w = world
    traj, model = w.traj, w.model
    rng = np.random.default_rng(7)
    for kind in ("localization", "detection"):
        pub = w.client.create_publisher(PointStamped, f"{kind}_requests", request_qos())
        got = Collector(w.client, DiagnosticArray, f"{kind}_results", results_qos())
        wait_until(lambda: pub.get_subscription_count() >= 1 and got.sub.get_publisher_count() >= 1, 20.0, "discovery")
        base = traj.start_ns + 3_000_000_000 + (0 if kind == "localization" else 500_000_000)
        probe = base - 1_000_000  # one answered request first: the node's side has matched the new reader too
        repeat_until(lambda: pub.publish(cv.point_to_ros([0.0, 0.0], "map", probe)),
                     lambda: any(cv.time_from_ros(m.header.stamp) == probe for m in got.messages),
                     20.0, f"the answer to a probe {kind} request")
        got.clear()
        stamps = base + np.arange(1001, dtype=np.int64) * 1000  # unique request times, 1 us apart
        points = rng.uniform(-80.0, 80.0, size=(1001, 2))
        for p, t in zip(points, stamps):
            pub.publish(cv.point_to_ros(p, "map", int(t)))
        last = int(stamps[-1])
        got.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == last, 120.0, f"the answer to the last {kind} request")
        answered = [t for t in (cv.time_from_ros(m.header.stamp) for m in got.messages) if t != probe]  # late probes aside
        assert len(answered) == 1001 and sorted(answered) == stamps.tolist(), (len(answered), len(set(answered)))
        by_stamp = {cv.time_from_ros(m.header.stamp): dg.diagnostic_values(m.status[0]) for m in got.messages}
        for i in (0, 499, 1000):
            v, xy = by_stamp[int(stamps[i])], points[i]
            n = traj.slot_at(int(stamps[i]))
            if kind == "localization":
                crb = crb_for_windows(model, traj.xy_m, np.array([n]), xy[None, :])[0]
                assert int(v["start_slot"]) == n and float(v["crb_m2"]) == pytest.approx(crb, rel=1e-9)
            else:
                snr = model.echo_snr(traj.xy_m[n:n + 1], xy[None, :])[0, 0]
                assert int(v["slot"]) == n and float(v["snr_db"]) == pytest.approx(10 * math.log10(snr), abs=1e-9)
        w.client.destroy_subscription(got.sub)
        w.client.destroy_publisher(pub)


def test_bad_inputs_are_dropped_and_the_node_keeps_its_last_good_state(world):
    w = world
    log = w.procs.planner
    stamp_before = w.path.messages[-1].header.stamp
    nan_users = w.sc.users_m.copy()
    nan_users[1, 1] = np.inf
    w.pub_users.publish(cv.users_to_ros(nan_users, "map", now_ns(w)))
    log.wait_for_log("dropped a users message: users[1] has a non-finite coordinate", 10.0)
    w.pub_users.publish(cv.users_to_ros(w.sc.users_m + 5000.0, "odom", now_ns(w)))
    log.wait_for_log("users: header.frame_id is 'odom', expected 'map'", 10.0)
    bow = cv.polygon_to_ros(cv.Polygon(((0.0, 0.0), (1.0, 0.0), (0.0, 1.0))), 9, "map", now_ns(w))
    bow.polygon.polygon.points = [cv.RosPoint32(x=x, y=y) for x, y in BOW_TIE]
    w.pub_regions.publish(bow)
    log.wait_for_log("sensing region 9: polygon is self-intersecting", 10.0)
    w.procs.sensing.wait_for_log("sensing region 9: polygon is self-intersecting", 10.0)
    bad_request = cv.point_to_ros([0.0, 0.0], "map", 4242)
    bad_request.point.x = float("nan")
    w.det.clear()
    w.pub_det.publish(bad_request)
    arr = w.det.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == 4242, 10.0, "the answer to a NaN request")
    assert arr.status[0].level == dg.ERROR and "non-finite" in arr.status[0].message
    # the previous users and region are still the inputs: the plan succeeds with the paper's throughput
    res = call(w.plan, Trigger.Request(), 60.0)
    assert res.success, res.message
    assert float(res.message.split("min throughput ")[1].split(" ")[0]) > 100.0  # users 5 km away would give far less
    stamp_good = w.path.wait_for(lambda m: m.header.stamp != stamp_before, 10.0, "the new trajectory").header.stamp
    # an empty user set: ~/plan fails with "no users" and the last trajectory stays latched
    w.pub_users.publish(cv.users_to_ros(np.empty((0, 2)), "map", now_ns(w)))
    log.wait_for_log("users: 0 ground users", 10.0)
    res = call(w.plan, Trigger.Request(), 20.0)
    assert not res.success and res.message.startswith("no users")
    late = Collector(w.client, Path, "trajectory", latched_qos())
    assert late.wait_for(lambda m: True, 10.0, "the latched trajectory").header.stamp == stamp_good
    w.pub_users.publish(cv.users_to_ros(w.sc.users_m, "map", now_ns(w)))
    log.wait_for_log("users: 5 ground users", 10.0, count=2)


def test_a_second_plan_request_while_planning_is_refused_at_once(world):
    w = world
    w.diag.clear()
    first = w.plan.call_async(Trigger.Request())
    wait_until(lambda: any(dg.diagnostic_values(s)["state"] == "started" and s.hardware_id == f"{NS}/planner"
                           for m in w.diag.messages for s in m.status), 10.0, "the plan to start")
    second = call(w.plan, Trigger.Request(), 10.0)
    assert not second.success and second.message.startswith("busy")
    assert not first.done(), "the plan ended before the second request was answered: the test proves nothing"
    wait_until(first.done, 60.0, "the first plan")
    assert first.result().success, first.result().message


def test_nodes_stop_cleanly_on_sigint_even_while_planning(world):
    w, p = world, world.procs
    assert p.planner.alive() and p.sensing.alive()
    w.diag.clear()
    pending = w.plan.call_async(Trigger.Request())
    wait_until(lambda: any(dg.diagnostic_values(s)["state"] == "started" for m in w.diag.messages for s in m.status), 10.0,
               "the plan to start")
    p.stopped = True
    codes = (p.planner.stop(), p.sensing.stop())
    assert codes == (0, 0), f"exit codes {codes}\n{p.planner.text()[-2000:]}\n{p.sensing.text()[-2000:]}"
    for proc in (p.planner, p.sensing):
        assert "Traceback" not in proc.text(), proc.text()[-3000:]
    if pending.done():  # the answer may or may not have left before the node went down
        assert pending.result().success or pending.result().message.startswith("cancelled"), pending.result().message
