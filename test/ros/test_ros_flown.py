"""The sensing node's answers from the flown positions (CONTRACT section 5), across processes.

The ``sensing`` console script runs in its own process in the namespace ``/flown1``; the test publishes the
trajectory and its ``plan_parameters`` itself (no planner: a 60 m circle, the paper's parameters with
``tracking_tolerance_m`` 0.5), then flies it by publishing ``vehicle_pose``: one period exactly on the plan,
one displaced by 1 m (outside the discs), one by 0.3 m (inside), and bad poses that must be dropped. Poses are
stamped at the slots' times (any clock: the record uses the stamps only) and published as a 200 Hz stream;
best effort may lose some, so a period is flown again until the answer shows it recorded. Tests run in file
order and share the process; the last one stops it and checks its exit code and output.
"""
from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterEvent

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_to_ros
from uav_isac_ros.model.crb import crb_for_positions, crb_for_windows, window_indices
from uav_isac_ros.nodes.base import latched_qos, request_qos, results_qos
from uav_isac_ros.operations.flown import FLOWN_STATES
from uav_isac_ros.scenario import load_scenario, model_of

from .rostest_utils import PAPER, PARAMS, Collector, NodeProcess, Spinner, wait_until

NS = "/flown1"
ROS_ARGS = ["--ros-args", "--params-file", str(PARAMS), "-r", f"__ns:={NS}"]
TOLERANCE_M = 0.5
START_NS = 1_700_000_000_000_000_123  # the trajectory's period start (the poses' clock, not the node's)
POSE_INTERVAL_S = 0.005  # the test's pose stream: 200 Hz
TARGET = [5.0, -3.0]


# -- the diagnostics builders (in process) ----------------------------------------------------------
def test_the_flown_keys_follow_the_contract_keys_only_when_given():
    st = dg.localization_status(dg.WARN, "w", Time(), (0.0, 0.0), start_slot=1, slots=[1, 2], crb_m2=2.0,
                                crb_max_m2=10.0, crb_flown_m2=3.5, flown="partial", within_tolerance=True,
                                extra={"request_time_s": 1.0})
    keys = [kv.key for kv in st.values]
    assert keys == list(dg.LOCALIZATION_KEYS) + list(dg.LOCALIZATION_FLOWN_KEYS) + ["request_time_s"]
    v = dg.diagnostic_values(st)
    assert (v["crb_flown_m2"], v["flown"], v["within_tolerance"], v["crb_m2"]) == ("3.5", "partial", "true", "2.0")
    st = dg.detection_status(dg.OK, "ok", Time(), (0.0, 0.0), slot=2, snr_db=20.0, snr_flown_db=19.5, flown="complete",
                             within_tolerance=False)
    assert [kv.key for kv in st.values] == list(dg.DETECTION_KEYS) + list(dg.DETECTION_FLOWN_KEYS)
    assert dg.diagnostic_values(st)["within_tolerance"] == "false"
    assert "flown" not in dg.diagnostic_values(dg.detection_status(dg.ERROR, "e", Time(), (0.0, 0.0)))
    assert dg.diagnostic_values(dg.detection_status(dg.ERROR, "e", Time(), (0.0, 0.0), flown="none"))["snr_flown_db"] == "nan"
    assert dg.FLOWN_STATES == FLOWN_STATES
    with pytest.raises(ValueError, match="flown must be one of complete, partial, none, got 'some'"):
        dg.localization_status(dg.OK, "x", Time(), (0.0, 0.0), flown="some")


# -- the node in its own process --------------------------------------------------------------------
@pytest.fixture(scope="module")
def proc(tmp_path_factory):
    sensing = NodeProcess("sensing", ROS_ARGS, tmp_path_factory.mktemp("nodes"))
    p = SimpleNamespace(sensing=sensing, stopped=False)
    try:
        sensing.wait_for_log("sensing ready", 60.0)
        yield p
    finally:
        if not p.stopped:
            sensing.stop()


@pytest.fixture(scope="module")
def world(proc):
    sc = load_scenario(PAPER).with_updates(tracking_tolerance_m=TOLERANCE_M)
    model = model_of(sc)
    ang = 2 * np.pi * np.arange(sc.num_slots) / sc.num_slots
    xy = 60.0 * np.column_stack((np.cos(ang), np.sin(ang)))
    spinner = Spinner()
    try:
        client = spinner.node("flown_client", namespace=NS)
        w = SimpleNamespace(
            proc=proc, client=client, sc=sc, model=model, xy=xy, slot_ns=round(model.slot_s * 1e9), stamp=0,
            pub_path=client.create_publisher(Path, "trajectory", latched_qos(1)),
            pub_params=client.create_publisher(ParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos(1)),
            pub_pose=client.create_publisher(PoseStamped, "vehicle_pose", 10),  # reliable: matches best effort
            pub={"detection": client.create_publisher(PointStamped, "detection_requests", request_qos()),
                 "localization": client.create_publisher(PointStamped, "localization_requests", request_qos())},
            results={"detection": Collector(client, DiagnosticArray, "detection_results", results_qos()),
                     "localization": Collector(client, DiagnosticArray, "localization_results", results_qos())},
        )
        assert model.tracking_tolerance_m == TOLERANCE_M and model.num_slots == 25 and model.slot_s == 4.0
        wait_until(lambda: all(p.get_subscription_count() >= 1 for p in (w.pub_path, w.pub_params, w.pub_pose,
                                                                         *w.pub.values())),
                   30.0, "discovery of the sensing node's subscriptions")
        w.pub_params.publish(plan_parameters_to_ros(sc.to_dict(), f"{NS}/planner", START_NS))
        w.pub_path.publish(cv.path_to_ros(xy, sc.altitude_m, START_NS, model.slot_s, "map"))
        # the latched trajectory and parameters reach the node on their own schedule: wait until it answers for them
        wait_until(lambda: ask(w, "localization", START_NS + 1)[0].level != dg.ERROR, 30.0,
                   "the sensing node to make the trajectory active", poll_s=0.1)
        yield w
    finally:
        spinner.close()


def slot_time_ns(w, k: int, start_ns: int = START_NS) -> int:
    """The time of global slot k (slot k mod N of occurrence k div N)."""
    return start_ns + k * w.slot_ns


def ask(w, kind: str, t_ns: int, xy=TARGET):
    """One request at ``t_ns`` (+ a few ns, unique per request: the answer is matched by its stamp)."""
    w.stamp += 1
    stamp = t_ns + w.stamp
    results = w.results[kind]
    w.pub[kind].publish(cv.point_to_ros(xy, "map", stamp))
    arr = results.wait_for(lambda m: cv.time_from_ros(m.header.stamp) == stamp, 10.0, f"the {kind} answer at {stamp}")
    return arr.status[0], dg.diagnostic_values(arr.status[0])


def pose_msg(xy, stamp_ns: int, frame: str = "map") -> PoseStamped:
    msg = PoseStamped(header=cv.header_to_ros(frame, stamp_ns))
    msg.pose = cv.pose_to_ros(float(xy[0]), float(xy[1]), 20.0)
    return msg


def fly(w, occurrence: int, offset_m=(0.0, 0.0), xy=None, start_ns: int = START_NS) -> np.ndarray:
    """Publish one period of poses at the slots' times of ``occurrence``, each pose displaced by ``offset_m``."""
    flown = (w.xy if xy is None else xy) + np.asarray(offset_m, float)
    for n in range(w.model.num_slots):
        w.pub_pose.publish(pose_msg(flown[n], slot_time_ns(w, occurrence * w.model.num_slots + n, start_ns)))
        time.sleep(POSE_INTERVAL_S)  # the pace of a pose stream (a depth-10 best-effort reader), not a wait
    return flown


def ask_after_flying(w, kind: str, t_ns: int, occurrence: int, offset_m=(0.0, 0.0), timeout_s: float = 30.0,
                     until: str = "complete", **trajectory):
    """Fly ``occurrence`` (again, while best effort lost a pose) until the answer at ``t_ns`` is flown ``until``."""
    deadline = time.monotonic() + timeout_s
    while True:
        fly(w, occurrence, offset_m, **trajectory)
        st, v = ask(w, kind, t_ns)
        if v["flown"] == until:
            return st, v
        assert time.monotonic() < deadline, f"the flown positions of occurrence {occurrence} never arrived: {v}"


def planned_crb(w, start_slot: int) -> float:
    return float(crb_for_windows(w.model, w.xy, np.array([start_slot]), np.array([TARGET]))[0])


def flown_crb(w, positions) -> float:
    return float(crb_for_positions(w.model, np.asarray(positions, float)[None], np.array([TARGET]))[0])


def test_before_any_pose_the_answers_are_flown_none(world):
    w = world
    st, v = ask(w, "localization", START_NS + 10 * 10**9)  # slot 2
    crb = planned_crb(w, 2)
    assert (v["flown"], v["crb_flown_m2"], v["within_tolerance"], v["slots"]) == ("none", "nan", "true", "2,3,4,5,6")
    assert float(v["crb_m2"]) == pytest.approx(crb, rel=1e-12) and crb <= w.model.crb_max_m2
    assert st.level == dg.OK and v["satisfied"] == "true" and v["tracking_tolerance_m"] == "0.5"
    st, v = ask(w, "detection", START_NS + 10 * 10**9)
    assert (v["flown"], v["snr_flown_db"], v["within_tolerance"], st.level) == ("none", "nan", "true", dg.OK)


def test_flown_on_the_plan_is_complete_within_tolerance_and_the_planned_crb(world):
    w = world
    st, v = ask_after_flying(w, "localization", START_NS + 10 * 10**9, occurrence=0)
    assert v["within_tolerance"] == "true" and st.level == dg.OK and v["satisfied"] == "true"
    assert float(v["crb_flown_m2"]) == pytest.approx(float(v["crb_m2"]), rel=1e-12)
    assert float(v["max_tracking_error_m"]) == 0.0 and "; flown: CRB " in st.message
    st, v = ask(w, "detection", START_NS + 10 * 10**9)
    assert (v["flown"], v["within_tolerance"], st.level) == ("complete", "true", dg.OK)
    assert float(v["snr_flown_db"]) == pytest.approx(float(v["snr_db"]), abs=1e-12)
    # slots 23, 24 flown, 25.. (the next occurrence) still to come: partial, the plan for the missing ones
    st, v = ask_after_flying(w, "localization", slot_time_ns(w, 23) + 10**9, occurrence=0, until="partial")
    assert (v["flown"], v["slots"], v["within_tolerance"]) == ("partial", "23,24,0,1,2", "true")
    assert float(v["crb_flown_m2"]) == pytest.approx(planned_crb(w, 23), rel=1e-12)
    # a window of the next occurrence: none
    st, v = ask(w, "localization", slot_time_ns(w, 25 + 2) + 10**9)
    assert (v["flown"], v["crb_flown_m2"]) == ("none", "nan")


def test_flown_outside_the_discs_is_warn_and_the_crb_of_the_positions_flown(world):
    w = world
    offset = (1.0, 0.0)  # 1 m > the 0.5 m tolerance
    t = slot_time_ns(w, 25 + 2) + 10**9  # occurrence 1, slots 2..6
    st, v = ask_after_flying(w, "localization", t, occurrence=1, offset_m=offset)
    flown = w.xy[window_indices(25, 5, np.array([2]))[0]] + offset
    assert st.level == dg.WARN and v["within_tolerance"] == "false"
    assert v["satisfied"] == "true" and float(v["crb_m2"]) == pytest.approx(planned_crb(w, 2), rel=1e-12)  # planned
    assert float(v["crb_flown_m2"]) == pytest.approx(flown_crb(w, flown), rel=1e-12)
    assert float(v["crb_flown_m2"]) != pytest.approx(float(v["crb_m2"]), rel=1e-6)
    assert float(v["max_tracking_error_m"]) == pytest.approx(1.0, abs=1e-12)
    assert "flown outside the 0.5 m tolerance: the guarantee does not cover this answer" in st.message
    st, v = ask(w, "detection", t)
    snr = w.model.echo_snr_paired(w.xy[2:3] + offset, np.array([TARGET]))[0]
    assert (st.level, v["detected"], v["within_tolerance"], v["flown"]) == (dg.WARN, "true", "false", "complete")
    assert float(v["snr_flown_db"]) == pytest.approx(10 * math.log10(snr), abs=1e-9)
    # one period of poses: occurrence 0 is forgotten
    st, v = ask(w, "localization", START_NS + 10 * 10**9)
    assert v["flown"] == "none"


def test_flown_within_the_discs_is_ok_with_its_own_crb(world):
    w = world
    offset = (0.0, -0.3)
    t = slot_time_ns(w, 50) + 10**9  # occurrence 2, slots 0..4
    st, v = ask_after_flying(w, "localization", t, occurrence=2, offset_m=offset)
    flown = w.xy[:5] + offset
    assert st.level == dg.OK and v["within_tolerance"] == "true" and v["slots"] == "0,1,2,3,4"
    assert float(v["crb_flown_m2"]) == pytest.approx(flown_crb(w, flown), rel=1e-12)
    assert float(v["crb_flown_m2"]) != pytest.approx(float(v["crb_m2"]), rel=1e-9)


def test_a_pose_in_another_frame_or_with_nan_is_dropped_with_a_warning_and_the_node_keeps_answering(world):
    w = world
    log = w.proc.sensing
    t3 = slot_time_ns(w, 75)  # occurrence 3, slot 0: accepted, it would make occurrence 2's slot 0 forgotten
    other = "dropped a vehicle_pose message: vehicle_pose: header.frame_id is 'odom'"
    nan = "dropped a vehicle_pose message: vehicle_pose: position has a non-finite coordinate"
    for needle, msg in ((other, pose_msg(w.xy[0], t3, "odom")), (nan, pose_msg([math.nan, 0.0], t3))):
        wait_until(lambda msg=msg, needle=needle: w.pub_pose.publish(msg) or needle in log.text(), 20.0,
                   f"'{needle}' in the sensing node's output", poll_s=0.2)
    st, v = ask(w, "localization", slot_time_ns(w, 50) + 10**9)
    assert (v["flown"], v["within_tolerance"], st.level) == ("complete", "true", dg.OK)
    assert log.alive()


def publish_trajectory(w, xy, start_ns: int) -> None:
    w.pub_params.publish(plan_parameters_to_ros(w.sc.to_dict(), f"{NS}/planner", start_ns))
    w.pub_path.publish(cv.path_to_ros(xy, w.sc.altitude_m, start_ns, w.model.slot_s, "map"))


def test_the_same_trajectory_again_keeps_the_flown_positions(world):
    w = world
    log = w.proc.sensing
    before = log.text().count("active trajectory:")
    publish_trajectory(w, w.xy, START_NS)  # as a restored plan: the same stamps and poses
    log.wait_for_log("active trajectory:", 20.0, count=before + 1)
    st, v = ask(w, "localization", slot_time_ns(w, 50) + 10**9)
    assert (v["flown"], v["within_tolerance"], st.level) == ("complete", "true", dg.OK)


def test_a_trajectory_with_another_start_clears_the_record(world):
    w = world
    # a new trajectory whose start (occurrence 1 of the old one) precedes the poses flown for occurrence 2: kept,
    # they would count for its slots, although they were flown following the old trajectory
    start = START_NS + 25 * w.slot_ns
    xy = np.roll(w.xy, 3, axis=0)
    publish_trajectory(w, xy, start)
    stamp = cv.stamp_to_text(cv.time_to_ros(start))
    wait_until(lambda: ask(w, "localization", start + 1)[1]["trajectory_stamp"] == stamp, 20.0,
               "the sensing node to make the new trajectory active", poll_s=0.1)
    t = slot_time_ns(w, 25, start) + 10**9  # the new trajectory's occurrence 1, slots 0..4: the old occurrence 2
    st, v = ask(w, "localization", t)
    assert (v["flown"], v["crb_flown_m2"], v["start_slot"]) == ("none", "nan", "0")
    st, v = ask_after_flying(w, "localization", t, occurrence=1, xy=xy, start_ns=start)
    assert (v["within_tolerance"], st.level) == ("true", dg.OK)
    assert float(v["crb_flown_m2"]) == pytest.approx(float(v["crb_m2"]), rel=1e-12)


def test_the_node_stops_cleanly(world):
    w = world
    w.proc.stopped = True
    assert w.proc.sensing.stop() == 0
    text = w.proc.sensing.text()
    assert "Traceback" not in text and "callback failed" not in text
