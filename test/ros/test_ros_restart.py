"""Faults across processes (CONTRACT section 5): a planner killed mid-flight comes back with its plan,
and a planning worker killed during a solve fails that plan only.

The planner runs as its console script with its own ``state_dir``, the ``trajectory_server`` (CONTRACT section 6:
the one source of ``setpoint``) beside it; a client publishes the paper scenario, plans, follows ``setpoint``, then
SIGKILLs the planner and starts it again with the same parameters: the Path must come back unasked with the same
stamps and poses, and the commanded position must continue the same loop (no jump beyond what the speed limit allows
over a silence; the server streams on through the restart).
"""
from __future__ import annotations

import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped, PoseArray, PoseStamped
from nav_msgs.msg import Path
from std_srvs.srv import Trigger

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from uav_isac_ros.model.loop import NS_PER_S
from uav_isac_ros.nodes.base import latched_qos
from uav_isac_ros.scenario import load_scenario

from .rostest_utils import PAPER, PARAMS, Collector, NodeProcess, Spinner, call, child_pids, console_script, wait_until


def _start(logs, state_dir, tag):
    return NodeProcess("planner", ["--ros-args", "--params-file", str(PARAMS), "-p", f"state_dir:={state_dir}",
                                   "-p", "max_iterations:=4"], logs / tag)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    logs = tmp_path_factory.mktemp("restart")
    for tag in ("first", "second", "third"):
        (logs / tag).mkdir()
    state_dir = logs / "state"
    spinner = Spinner()
    procs = []
    server = NodeProcess("trajectory_server", ["--ros-args", "--params-file", str(PARAMS)], logs,
                         exe=console_script("trajectory_server", logs))
    try:
        client = spinner.node("restart_client")
        w = SimpleNamespace(
            logs=logs, state_dir=state_dir, procs=procs, sc=load_scenario(PAPER),
            pub_users=client.create_publisher(PoseArray, "users", latched_qos(1)),
            pub_regions=client.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32)),
            path=Collector(client, Path, "trajectory", latched_qos()),
            setpoint=Collector(client, PoseStamped, "setpoint", 10),
            diag=Collector(client, DiagnosticArray, "/diagnostics", 200),
            plan=client.create_client(Trigger, "planner/plan"), client=client, server=server)
        server.wait_for_log("trajectory_server ready", 60.0)
        procs.append(_start(logs, state_dir, "first"))
        procs[-1].wait_for_log("planner ready", 60.0)
        yield w
    finally:
        spinner.close()
        for p in procs:
            p.stop()
        server.stop()


def _plan_once_inputs_arrived(w):
    """``~/plan``, again while the (re)started planner has not yet received the latched users and regions."""
    wait_until(lambda: w.pub_users.get_subscription_count() >= 1 and w.plan.service_is_ready(), 30.0, "discovery")
    res = None
    for _ in range(50):
        res = call(w.plan, Trigger.Request(), 60.0)
        if res.success or not res.message.startswith(("no users", "no region")):
            break
        time.sleep(0.2)
    return res


def _now_ns(w) -> int:
    return w.client.get_clock().now().nanoseconds


def _setpoints_after(w, t_ns):
    return [cv.setpoint_from_ros(m) for m in w.setpoint.messages if cv.time_from_ros(m.header.stamp) >= t_ns]


def test_a_planner_killed_mid_flight_republishes_its_plan_and_the_setpoint_continues_the_same_loop(world):
    w = world
    w.pub_users.publish(cv.users_to_ros(w.sc.users_m, "map", _now_ns(w)))
    for i, part in enumerate(w.sc.region.parts):
        poly = cv.circle_to_polygon(part) if isinstance(part, cv.Circle) else part
        w.pub_regions.publish(cv.polygon_to_ros(poly, i, "map", _now_ns(w)))
    res = _plan_once_inputs_arrived(w)
    assert res.success, res.message
    before = w.path.wait_for(lambda m: True, 10.0, "the planned trajectory")
    t_flight = _now_ns(w)
    wait_until(lambda: len(_setpoints_after(w, t_flight)) >= 10, 10.0, "a second of setpoints")
    kept = w.state_dir / "plan.json"
    assert kept.is_file()

    w.procs[0].proc.send_signal(signal.SIGKILL)  # as the kernel's OOM killer or a crash would
    w.procs[0].proc.wait(10.0)
    killed_ns = _now_ns(w)
    last_before = _setpoints_after(w, t_flight)[-1]
    w.path.clear()
    restarted = time.monotonic()
    w.procs.append(_start(w.logs, w.state_dir, "second"))
    w.procs[-1].wait_for_log("restored the kept plan", 60.0)
    after = w.path.wait_for(lambda m: True, 30.0, "the re-published trajectory (unasked)")
    wait_until(lambda: len(_setpoints_after(w, killed_ns)) >= 1, 30.0, "the first setpoint after the restart")
    to_first_setpoint_s = time.monotonic() - restarted
    assert after.header.stamp == before.header.stamp  # the same period start: the loop goes on in time
    np.testing.assert_array_equal(cv.path_from_ros(after, "map").xy_m, cv.path_from_ros(before, "map").xy_m)
    assert [p.header.stamp for p in after.poses] == [p.header.stamp for p in before.poses]
    first_after = _setpoints_after(w, killed_ns)[0]
    # the same loop: the new setpoint is where the old loop commands at its stamp
    loop = cv.path_from_ros(before, "map").loop()
    np.testing.assert_allclose(first_after[0], loop.position_at(first_after[3]), atol=1e-6)
    gap_s = (first_after[3] - last_before[3]) / NS_PER_S
    jump_m = float(np.linalg.norm(first_after[0] - last_before[0]))
    assert jump_m <= w.sc.max_speed_mps * gap_s + 1e-6, (jump_m, gap_s)
    assert to_first_setpoint_s < 30.0
    print(f"restart: first setpoint {to_first_setpoint_s:.2f} s after the restart; {jump_m:.2f} m over {gap_s:.2f} s "
          f"of silence (speed limit {w.sc.max_speed_mps:g} m/s)")


def test_the_next_re_plan_continues_the_restored_plan(world):
    w = world
    res = _plan_once_inputs_arrived(w)
    assert res.success, res.message
    assert "continuous switch" in res.message, res.message


def test_a_killed_planning_worker_fails_its_plan_and_the_node_and_its_setpoint_go_on(world):
    w = world
    node = w.procs[-1]
    children = child_pids(node.proc.pid)
    assert len(children) == 1, f"the planner should have one planning worker process, has {children}"
    w.diag.clear()
    # the worker is stopped before the plan is asked for, so it is killed with the plan in its hands whatever the
    # machine's speed (killed once it reported its first iteration, the paper's warm plan, 0.19 s on a fast machine,
    # had already answered); SIGKILL ends a stopped process as the OOM killer or an abort in IPOPT would
    os.kill(children[0], signal.SIGSTOP)
    try:
        pending = w.plan.call_async(Trigger.Request())
        wait_until(lambda: any(s.name == "planner: default" and dg.diagnostic_values(s)["state"] == "started"
                               for m in w.diag.messages for s in m.status), 30.0, "the plan handed to the worker")
    finally:
        os.kill(children[0], signal.SIGKILL)
    wait_until(pending.done, 60.0, "the plan's answer")
    res = pending.result()
    assert not res.success and "planning worker died (killed by SIGKILL)" in res.message, res.message
    t0 = _now_ns(w)
    wait_until(lambda: len(_setpoints_after(w, t0)) >= 5, 10.0, "setpoints after the worker died")
    assert node.alive() and "Traceback" not in node.text()
    res = call(w.plan, Trigger.Request(), 60.0)  # a new worker plans the next one
    assert res.success, res.message


def test_a_corrupt_kept_plan_is_reported_and_ignored_and_the_planner_starts(world):
    w = world
    w.procs[-1].stop()
    (w.state_dir / "plan.json").write_text('{"format": "uav_isac_ros kept plan", "version": 1, "period_start_ns": 3, "pl')
    w.procs.append(_start(w.logs, w.state_dir, "third"))
    w.procs[-1].wait_for_log("planner ready", 60.0)
    assert "is unreadable" in w.procs[-1].text() and "ignored" in w.procs[-1].text()
    assert w.procs[-1].alive()
    assert w.server.alive() and "Traceback" not in w.server.text()  # the setpoints streamed through all of it
