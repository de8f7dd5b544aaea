"""msg_adapters without a node: every converter both ways, round trip and hand-built messages."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import (Point32, PointStamped, PolygonInstanceStamped, PolygonStamped, Pose, PoseArray, PoseStamped,
                               PoseWithCovarianceStamped, Quaternion)
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterType
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from msg_adapters import conversions as cv
from msg_adapters import diagnostics as dg
from msg_adapters import parameters as pa
from uav_isac_ros.planner.records import IterationRecord
from uav_isac_ros.model.regions import Circle, Polygon, Region
from uav_isac_ros.scenario import MACHINE_DEFAULT_KEYS, SCALAR_KEYS, UNSET_KEYS, load_scenario

from .rostest_utils import PAPER, PARAMS

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


# -- time, headings ---------------------------------------------------------------------------------
def test_time_round_trip_and_by_hand():
    assert cv.time_from_ros(cv.time_to_ros(1_700_000_000_123_456_789)) == 1_700_000_000_123_456_789
    t = cv.time_to_ros(5_250_000_000)
    assert (t.sec, t.nanosec) == (5, 250_000_000)
    assert cv.time_from_ros(Time(sec=3, nanosec=7)) == 3_000_000_007
    assert cv.stamp_to_text(Time(sec=3, nanosec=7)) == "3.000000007"
    with pytest.raises(ValueError, match=">= 0"):
        cv.time_to_ros(-1)


def test_heading_round_trip_and_by_hand():
    for yaw in (0.0, 0.3, -2.0, math.pi / 2, 3.0):
        assert cv.heading_from_ros(cv.heading_to_ros(yaw)) == pytest.approx(yaw, abs=1e-12)
    q = Quaternion(x=0.0, y=0.0, z=math.sin(math.pi / 4), w=math.cos(math.pi / 4))
    assert cv.heading_from_ros(q) == pytest.approx(math.pi / 2)
    q = cv.heading_to_ros(math.pi)
    assert (q.z, q.w) == pytest.approx((1.0, 0.0), abs=1e-12)


def test_trajectory_headings_point_to_the_next_pose_cyclically():
    yaw = cv.trajectory_headings(np.array(SQUARE))
    assert yaw == pytest.approx([0.0, math.pi / 2, math.pi, -math.pi / 2])
    yaw = cv.trajectory_headings(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    assert yaw[1] == pytest.approx(0.0)  # standing still: keeps the previous heading


# -- users / reference targets ----------------------------------------------------------------------
def test_users_round_trip_and_by_hand():
    users = np.array([[-150.0, 140.0], [160.0, 150.0], [0.5, -3.25]])
    msg = cv.users_to_ros(users, "map", 42)
    assert msg.header.frame_id == "map" and cv.time_from_ros(msg.header.stamp) == 42
    np.testing.assert_array_equal(cv.users_from_ros(msg, "map"), users)
    hand = PoseArray()
    hand.header.frame_id = "map"
    for x, y in ((1.0, 2.0), (-3.0, 4.5)):
        p = Pose()
        p.position.x, p.position.y, p.position.z = x, y, 7.0
        hand.poses.append(p)
    np.testing.assert_array_equal(cv.users_from_ros(hand, "map"), [[1.0, 2.0], [-3.0, 4.5]])
    assert cv.users_from_ros(PoseArray(), None).shape == (0, 2)


def test_users_validation_names_the_problem():
    msg = cv.users_to_ros(np.array([[0.0, 0.0], [1.0, 1.0]]), "map", 0)
    with pytest.raises(ValueError, match="frame_id is 'map', expected 'odom'"):
        cv.users_from_ros(msg, "odom")
    msg.poses[1].position.y = float("nan")
    with pytest.raises(ValueError, match=r"users\[1\] has a non-finite coordinate"):
        cv.users_from_ros(msg, "map")


# -- Path -------------------------------------------------------------------------------------------
def test_path_round_trip():
    xy = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [0.0, 30.0], [-10.0, 15.0]])
    start = 1_700_000_000_500_000_000
    msg = cv.path_to_ros(xy, 20.0, start, 4.0, "map")
    traj = cv.path_from_ros(msg, "map")
    np.testing.assert_array_equal(traj.xy_m, xy)
    assert (traj.altitude_m, traj.start_ns, traj.slot_s, traj.num_slots, traj.period_s) == (20.0, start, 4.0, 5, 20.0)
    np.testing.assert_allclose(traj.headings_rad, cv.trajectory_headings(xy), atol=1e-12)
    assert [cv.time_from_ros(p.header.stamp) - start for p in msg.poses] == [n * 4_000_000_000 for n in range(5)]
    assert all(p.pose.position.z == 20.0 for p in msg.poses)


def _hand_path(stamps, xyz, frame="map", start=(10, 0)):
    msg = Path()
    msg.header.frame_id = frame
    msg.header.stamp = Time(sec=start[0], nanosec=start[1])
    for (sec, nsec), (x, y, z) in zip(stamps, xyz):
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.header.stamp = Time(sec=sec, nanosec=nsec)
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x, y, z
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def test_path_by_hand_gives_slot_from_stamps():
    msg = _hand_path([(10, 0), (12, 500_000_000), (15, 0)], [(0, 0, 20), (1, 0, 20), (1, 1, 20)])
    traj = cv.path_from_ros(msg, "map")
    assert traj.slot_s == 2.5 and traj.start_ns == 10 * cv.NS_PER_S and traj.altitude_m == 20.0
    np.testing.assert_array_equal(traj.xy_m, [[0, 0], [1, 0], [1, 1]])
    assert traj.slot_at(10 * cv.NS_PER_S + 2_600_000_000) == 1


@pytest.mark.parametrize("stamps, xyz, frame, expected, match", [
    ([(10, 0), (12, 0), (15, 0)], [(0, 0, 20)] * 3, "map", "map", "not stamped start"),
    ([(10, 0), (10, 0), (10, 0)], [(0, 0, 20)] * 3, "map", "map", "must increase"),
    ([(11, 0), (12, 0), (13, 0)], [(0, 0, 20)] * 3, "map", "map", "pose 0 must be stamped"),
    ([(10, 0), (11, 0), (12, 0)], [(0, 0, 20), (0, 0, 21), (0, 0, 20)], "map", "map", "same altitude"),
    ([(10, 0), (11, 0), (12, 0)], [(0, 0, 20), (float("nan"), 0, 20), (0, 0, 20)], "map", "map", "non-finite"),
    ([(10, 0), (11, 0), (12, 0)], [(0, 0, 20)] * 3, "odom", "map", "frame_id is 'odom'"),
    ([(10, 0), (11, 0)], [(0, 0, 20)] * 2, "map", "map", "at least 3 poses"),
])
def test_path_validation_names_the_problem(stamps, xyz, frame, expected, match):
    with pytest.raises(ValueError, match=match):
        cv.path_from_ros(_hand_path(stamps, xyz, frame), expected)


def _slot(t_ns, start_ns, slot_s, num_slots):
    from uav_isac_ros.model.loop import slots_at

    return int(slots_at([t_ns], start_ns, slot_s, num_slots)[0])


def test_slot_index_wraps_every_period_and_before_start():
    s, start = 4.0, 1_000 * cv.NS_PER_S
    assert _slot(start, start, s, 25) == 0
    assert _slot(start + 3_999_999_999, start, s, 25) == 0
    assert _slot(start + 4 * cv.NS_PER_S, start, s, 25) == 1
    assert _slot(start + 99 * cv.NS_PER_S, start, s, 25) == 24
    assert _slot(start + 100 * cv.NS_PER_S, start, s, 25) == 0
    assert _slot(start + 314 * cv.NS_PER_S, start, s, 25) == 3  # 314 mod 100 = 14 -> slot 3
    assert _slot(start - 1 * cv.NS_PER_S, start, s, 25) == 24  # just before start: last slot


@pytest.mark.parametrize("num_slots, period_s", [(30, 100.0), (7, 100.0), (3, 1.0), (25, 100.0)])
def test_a_request_stamped_at_a_pose_is_answered_for_that_pose(num_slots, period_s):
    """Pose stamps are whole nanoseconds; a slot of T/N seconds usually is not: a request stamped
    exactly at pose n must still map to slot n (not n-1, where floor would put it)."""
    xy = np.column_stack((np.cos(np.arange(num_slots)), np.sin(np.arange(num_slots))))
    msg = cv.path_to_ros(xy, 20.0, 1_234 * cv.NS_PER_S, period_s / num_slots, "map")
    traj = cv.path_from_ros(msg, "map")
    for n, pose in enumerate(msg.poses):
        assert traj.slot_at(cv.time_from_ros(pose.header.stamp)) == n


# -- regions ----------------------------------------------------------------------------------------
def test_polygon_round_trip_and_by_hand():
    poly = Polygon(((100.0, 0.0), (140.0, 0.0), (140.0, 40.0)))
    msg = cv.polygon_to_ros(poly, 7, "map", 5)
    assert msg.polygon.id == 7 and msg.header.frame_id == "map"
    rid, back = cv.polygon_from_ros(msg, "map")
    assert rid == 7 and back == poly
    hand = PolygonInstanceStamped()
    hand.header.frame_id = "map"
    hand.polygon.id = 3
    hand.polygon.polygon.points = [Point32(x=x, y=y, z=0.0) for x, y in SQUARE]
    rid, back = cv.polygon_from_ros(hand, "map")
    assert rid == 3 and back.vertices_m == tuple(SQUARE)
    rid, back = cv.polygon_from_ros(cv.region_removal_to_ros(3, "map", 0), "map")
    assert (rid, back) == (3, None)


@pytest.mark.parametrize("points, match", [
    ([(0, 0), (10, 10), (10, 0), (0, 4)], "self-intersecting"),  # bow-tie
    ([(0, 0), (10, 0)], "at least 3 vertices"),
    ([(0, 0), (10, 0), (float("nan"), 5)], "finite"),
    ([(0, 0), (5, 0), (10, 0)], "degenerate"),
])
def test_polygon_validation_is_the_cores(points, match):
    msg = PolygonInstanceStamped()
    msg.header.frame_id = "map"
    msg.polygon.id = 4
    msg.polygon.polygon.points = [Point32(x=float(x), y=float(y)) for x, y in points]
    with pytest.raises(ValueError, match=f"sensing region 4: .*{match}"):
        cv.polygon_from_ros(msg, "map")


def test_polygon_wrong_frame():
    msg = cv.polygon_to_ros(Polygon(tuple(SQUARE)), 1, "odom", 0)
    with pytest.raises(ValueError, match="sensing region 1: header.frame_id is 'odom', expected 'map'"):
        cv.polygon_from_ros(msg, "map")


@pytest.mark.parametrize("center, radius", [((0.0, 0.0), 50.0), ((12345.6, -98765.4), 3.0), ((0.1, 0.2), 1e-3)])
def test_circle_becomes_a_polygon_that_still_contains_the_disc_after_float32(center, radius):
    circle = Circle(center, radius)
    region = Region([circle])
    (msg,) = cv.region_to_ros(region, "map", 0)
    _, poly = cv.polygon_from_ros(msg, "map")
    assert len(poly.vertices_m) == cv.CIRCLE_POLYGON_VERTICES
    # every edge is at least the radius from the centre: the polygon contains the disc
    v = poly.vertices - np.asarray(center)
    w = np.roll(v, -1, axis=0)
    edge_dist = np.abs(v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0]) / np.linalg.norm(w - v, axis=1)
    assert edge_dist.min() >= radius
    assert edge_dist.max() <= radius * (1 + 1e-4) + 1e-3 * max(abs(center[0]), abs(center[1])) * 1e-3  # barely larger
    ang = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    boundary = np.asarray(center) + radius * np.column_stack((np.cos(ang), np.sin(ang)))
    assert poly.contains(boundary).all()


def test_region_to_ros_numbers_the_parts():
    region = Region([Circle((0.0, 0.0), 50.0), Polygon(((100.0, 0.0), (140.0, 0.0), (140.0, 40.0)))])
    msgs = cv.region_to_ros(region, "map", 9, first_id=10)
    assert [m.polygon.id for m in msgs] == [10, 11]
    polys = dict(cv.polygon_from_ros(m, "map") for m in msgs)
    assert polys[11] == region.parts[1]
    d = cv.regions_from_polygons(polys)
    assert d.contains(np.array([[0.0, 0.0], [135.0, 10.0]])).all() and not d.contains(np.array([[80.0, 0.0]]))[0]
    assert cv.regions_from_polygons({}) is None


# -- Omega boundary ---------------------------------------------------------------------------------
def test_boundary_round_trip_and_by_hand():
    pts = np.array([[1.5, 2.25], [3.0, -4.0], [-5.0, 0.0]])
    msg = cv.boundary_to_ros(pts, "map", 1)
    np.testing.assert_array_equal(cv.boundary_from_ros(msg, "map"), pts)  # exactly representable in float32
    hand = PolygonStamped()
    hand.header.frame_id = "map"
    hand.polygon.points = [Point32(x=0.1, y=0.2), Point32(x=3.0, y=4.0)]
    np.testing.assert_allclose(cv.boundary_from_ros(hand), [[0.1, 0.2], [3.0, 4.0]], rtol=1e-7)
    with pytest.raises(ValueError, match="non-finite"):
        cv.boundary_to_ros(np.array([[0.0, np.inf]]), "map", 0)


# -- schedule ---------------------------------------------------------------------------------------
def test_schedule_round_trip_and_by_hand():
    a = np.array([[0.2, 0.8], [1.0, 0.0], [0.5, 0.5]])
    msg = cv.schedule_to_ros(a)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("slot", 3, 6), ("user", 2, 2)]
    np.testing.assert_array_equal(cv.schedule_from_ros(msg), a)
    hand = Float64MultiArray()
    hand.layout.dim = [MultiArrayDimension(label="slot", size=2, stride=6), MultiArrayDimension(label="user", size=3, stride=3)]
    hand.data = [0.1, 0.2, 0.7, 0.0, 0.0, 1.0]
    np.testing.assert_array_equal(cv.schedule_from_ros(hand), [[0.1, 0.2, 0.7], [0.0, 0.0, 1.0]])


def test_schedule_validation():
    msg = cv.schedule_to_ros(np.eye(2))
    msg.layout.dim[0].label = "time"
    with pytest.raises(ValueError, match="labelled"):
        cv.schedule_from_ros(msg)
    msg = cv.schedule_to_ros(np.eye(2))
    msg.data = [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="3 values for a 2 x 2"):
        cv.schedule_from_ros(msg)
    msg = cv.schedule_to_ros(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="finite"):
        cv.schedule_from_ros(msg)
    with pytest.raises(ValueError, match="N x K"):
        cv.schedule_to_ros(np.ones(3))


# -- requests and estimates -------------------------------------------------------------------------
def test_point_round_trip_and_by_hand():
    xy, t = cv.point_from_ros(cv.point_to_ros([3.0, -4.0], "map", 77), "map")
    assert xy.tolist() == [3.0, -4.0] and t == 77
    hand = PointStamped()
    hand.header.frame_id = "map"
    hand.header.stamp = Time(sec=2, nanosec=5)
    hand.point.x, hand.point.y, hand.point.z = 1.0, 2.0, 99.0
    xy, t = cv.point_from_ros(hand, "map")
    assert xy.tolist() == [1.0, 2.0] and t == 2_000_000_005
    hand.point.x = float("inf")
    with pytest.raises(ValueError, match="non-finite"):
        cv.point_from_ros(hand, "map")
    with pytest.raises(ValueError, match="expected 'odom'"):
        cv.point_from_ros(cv.point_to_ros([0, 0], "map", 0), "odom")


def test_estimate_round_trip_and_by_hand():
    c = np.array([[2.0, 0.5], [0.5, 1.0]])
    msg = cv.estimate_to_ros([3.0, 4.0], c, "map", Time(sec=1, nanosec=2))
    cov = np.asarray(msg.pose.covariance)
    assert (cov[0], cov[1], cov[6], cov[7]) == (2.0, 0.5, 0.5, 1.0)  # row-major x/y block of the 6 x 6
    assert np.count_nonzero(cov[[0, 1, 6, 7]]) == 4 and msg.pose.pose.position.z == 0.0
    # z and the rotations are unknown: a large variance on the diagonal (never 0: "perfectly known"), no cross terms
    full = cov.reshape(6, 6)
    assert cv.UNKNOWN_VARIANCE >= 1e6 and np.diag(full)[2:].tolist() == [cv.UNKNOWN_VARIANCE] * 4
    off = full - np.diag(np.diag(full))
    off[:2, :2] = 0.0
    assert not off.any() and np.count_nonzero(cov) == 8
    assert np.diag(np.asarray(cv.estimate_to_ros([0, 0], c, "map", Time(), other_variance=7.0).pose.covariance)
                           .reshape(6, 6))[2:].tolist() == [7.0] * 4
    xy, back = cv.estimate_from_ros(msg)
    assert xy.tolist() == [3.0, 4.0] and np.array_equal(back, c)
    hand = PoseWithCovarianceStamped()
    hand.pose.pose.position.x, hand.pose.pose.position.y = -1.0, 5.0
    full = np.zeros(36)
    full[[0, 1, 6, 7, 14]] = [4.0, -1.0, -1.0, 3.0, 9.0]
    hand.pose.covariance = full.tolist()
    xy, back = cv.estimate_from_ros(hand)
    assert xy.tolist() == [-1.0, 5.0] and back.tolist() == [[4.0, -1.0], [-1.0, 3.0]]
    with pytest.raises(ValueError, match="symmetric 2 x 2"):
        cv.estimate_to_ros([0, 0], np.array([[1.0, 2.0], [0.0, 1.0]]), "map", Time())


# -- diagnostics ------------------------------------------------------------------------------------
def test_value_text_and_status_round_trip():
    assert [dg.value_to_text(v) for v in (True, np.bool_(False), 0.1, float("nan"), np.float64(2.5), np.int64(3), "x")] == [
        "true", "false", "0.1", "nan", "2.5", "3", "x"]
    st = dg.status_to_ros("n", dg.WARN, "m", {"a": 1, "b": 0.25, "c": True}, "hw")
    assert st.level == DiagnosticStatus.WARN and st.hardware_id == "hw"
    assert dg.diagnostic_values(st) == {"a": "1", "b": "0.25", "c": "true"}
    hand = DiagnosticStatus(name="x", values=[KeyValue(key="k", value="v"), KeyValue(key="k", value="w")])
    with pytest.raises(ValueError, match="'k' appears twice"):
        dg.diagnostic_values(hand)
    assert dg.text_to_bool("true") and not dg.text_to_bool("false")
    with pytest.raises(ValueError):
        dg.text_to_bool("yes")
    with pytest.raises(ValueError, match="level"):
        dg.status_to_ros("n", b"\x09", "m", {})


def test_iteration_status_carries_the_contract_keys():
    rec = IterationRecord(3, "scp", 12.5, 4.25, 1.5, 0.5, 40, 12, "optimal", True, "", 13.25)
    st = dg.iteration_status(rec, 10.0, "/planner")
    v = dg.diagnostic_values(st)
    assert st.name == "planner: default" and st.level == dg.OK
    assert (v["iteration"], v["objective"], v["max_crb_m2"], v["state"]) == ("3", "12.5", "4.25", "planning")
    assert v["best_objective"] == "13.25"
    assert v["crb_rows"] == "40" and v["accepted"] == "true" and v["crb_max_m2"] == "10.0"
    v = dg.diagnostic_values(dg.iteration_status(IterationRecord(0, "feasibility", float("nan"), 9.0, 0, 0, 0, 0, "", False), 10.0))
    assert v["objective"] == "nan" and v["accepted"] == "false"


def test_detection_and_localization_status_keys_in_contract_order():
    st = dg.detection_status(dg.OK, "ok", Time(sec=5, nanosec=1), (1.0, 2.0), slot=3, snr_db=20.0, threshold_db=17.0,
                             detected=True, inside_region=True, extra={"request_time_s": 5.0})
    assert [kv.key for kv in st.values][:8] == list(dg.DETECTION_KEYS) and st.name == "sensing: detection"
    v = dg.diagnostic_values(st)
    assert (v["slot"], v["detected"], v["request_stamp"], v["request_time_s"]) == ("3", "true", "5.000000001", "5.0")
    st = dg.localization_status(dg.WARN, "no", Time(), (0.0, 0.0), start_slot=24, slots=[24, 0, 1], crb_m2=12.0, crb_max_m2=10.0)
    assert [kv.key for kv in st.values] == list(dg.LOCALIZATION_KEYS) and st.name == "sensing: localization"
    assert dg.diagnostic_values(st)["slots"] == "24,0,1"
    assert dg.diagnostic_values(dg.detection_status(dg.ERROR, "e", Time(), (0.0, 0.0)))["slot"] == "-1"


# -- parameters -------------------------------------------------------------------------------------
def test_every_scalar_key_has_a_descriptor_with_unit_and_range():
    for key, (kind, lower, inclusive, description) in SCALAR_KEYS.items():
        d = pa.scalar_descriptor(key)
        assert d.name == key and d.description == description
        assert d.type == {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
                          "str": ParameterType.PARAMETER_STRING}[kind]
        if key in UNSET_KEYS:  # NaN means not given: no range (it would refuse the NaN default), the bound in text
            assert not d.floating_point_range and d.additional_constraints.endswith(f"> {lower:g}")
        elif key in MACHINE_DEFAULT_KEYS:  # 0 means not given (the machine's value): the range starts at 0
            assert d.integer_range[0].from_value == 0 and d.additional_constraints.endswith(f">= {lower:g}")
        elif lower is not None and kind == "int":
            assert d.integer_range[0].from_value == lower and d.additional_constraints == f">= {lower:g}"
        elif lower is not None:
            assert d.floating_point_range[0].from_value == lower
            assert d.additional_constraints == f"{'>=' if inclusive else '>'} {lower:g}"
    assert "[m]" in pa.scalar_descriptor("altitude_m").description
    assert "paper" in pa.scalar_descriptor("method").additional_constraints


def test_check_parameter_names_the_key():
    assert pa.check_parameter("altitude_m", 20.0) is None
    assert "altitude_m" in pa.check_parameter("altitude_m", 0.0) and "> 0" in pa.check_parameter("altitude_m", 0.0)
    assert "localization_slots" in pa.check_parameter("localization_slots", 2)
    assert "method" in pa.check_parameter("method", "fastest")
    assert "frame_id" in pa.check_parameter("frame_id", "  ")
    assert pa.check_parameter("detection_snr_db", float("nan")) is None  # unset
    assert "crb_max_m2" in pa.check_parameter("crb_max_m2", float("inf"))
    assert pa.check_parameter("max_acceleration_mps2", float("nan")) is None  # unset
    assert "max_acceleration_mps2" in pa.check_parameter("max_acceleration_mps2", 0.0)
    assert pa.scenario_values({"max_acceleration_mps2": float("nan"), "altitude_m": 20.0}) == {"altitude_m": 20.0}
    assert pa.scenario_values({"max_acceleration_mps2": 3.0}) == {"max_acceleration_mps2": 3.0}
    assert pa.check_parameter("workers", 0) is None  # not given: the machine's cores
    assert "workers" in pa.check_parameter("workers", -1) and "workers" in pa.check_parameter("workers", 1.5)
    assert pa.scenario_values({"workers": 0, "altitude_m": 20.0}) == {"altitude_m": 20.0}
    assert pa.scenario_values({"workers": 3}) == {"workers": 3}


def test_params_file_equals_the_paper_scenario():
    params = pa.load_params_file(PARAMS, "planner")
    paper = yaml.safe_load(PAPER.read_text())
    scalars = {k: v for k, v in paper.items() if k in SCALAR_KEYS}
    assert params == scalars
    defaults = pa.parameter_defaults(params, pa.PLANNER_KEYS)
    assert math.isnan(defaults["detection_snr_db"]) and defaults["method"] == "default"
    sc = load_scenario(PAPER)
    values = pa.scenario_values({k: defaults[k] for k in pa.PLANNER_KEYS})
    assert "detection_snr_db" not in values and values["detection_radius_m"] == sc.detection_radius_m
    values = pa.scenario_values({"detection_radius_m": 250.0, "detection_snr_db": 12.0})
    assert values == {"detection_snr_db": 12.0}


def test_params_file_errors(tmp_path):
    bad = tmp_path / "p.yaml"
    bad.write_text("planner:\n  other: 1\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        pa.load_params_file(bad)
    own = tmp_path / "q.yaml"
    own.write_text("/**:\n  ros__parameters:\n    a: 1\n/planner:\n  ros__parameters:\n    a: 2\n")
    assert pa.load_params_file(own, "planner") == {"a": 2} and pa.load_params_file(own, "sensing") == {"a": 1}
    with pytest.raises(ValueError, match="no value for 'altitude_m'"):
        pa.parameter_defaults({}, ("altitude_m",))


# -- plan parameters, setpoint ----------------------------------------------------------------------
def test_plan_parameters_round_trip_and_by_hand():
    from rcl_interfaces.msg import Parameter as RosParameter
    from rcl_interfaces.msg import ParameterEvent, ParameterValue

    values = load_scenario(PAPER).to_dict()
    msg = pa.plan_parameters_to_ros(values, "/uav1/planner", 1_700_000_000_000_000_123)
    stamp, back = pa.plan_parameters_from_ros(msg)
    assert stamp == 1_700_000_000_000_000_123 and msg.node == "/uav1/planner"
    assert back == {k: v for k, v in values.items() if isinstance(v, (bool, int, float, str))}
    assert "users" not in back and "sensing_regions" not in back  # lists are not parameters
    assert type(back["num_slots"]) is int and type(back["crb_max_m2"]) is float and back["frame_id"] == "map"
    by_hand = ParameterEvent(stamp=Time(sec=5, nanosec=1), node="/planner", new_parameters=[
        RosParameter(name="crb_max_m2", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.0)),
        RosParameter(name="frame_id", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="odom")),
        RosParameter(name="num_slots", value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=20)),
        RosParameter(name="auto", value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))])
    assert pa.plan_parameters_from_ros(by_hand) == (5_000_000_001, {"crb_max_m2": 2.0, "frame_id": "odom", "num_slots": 20,
                                                                     "auto": True})
    by_hand.new_parameters.append(RosParameter(name="xs", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0])))
    with pytest.raises(ValueError, match="'xs'"):
        pa.plan_parameters_from_ros(by_hand)
    with pytest.raises(ValueError, match="bool, int, float or str"):
        pa.parameter_value_to_ros([1.0])


def test_setpoint_round_trip_and_by_hand():
    msg = cv.setpoint_to_ros([3.0, -4.0], 20.0, 0.5, "map", 2_000_000_001)
    xy, z, yaw, t = cv.setpoint_from_ros(msg)
    assert xy.tolist() == [3.0, -4.0] and z == 20.0 and yaw == pytest.approx(0.5) and t == 2_000_000_001
    assert msg.header.frame_id == "map"
    by_hand = PoseStamped()
    by_hand.header.stamp = Time(sec=1, nanosec=2)
    by_hand.pose.position.x, by_hand.pose.position.y, by_hand.pose.position.z = 1.0, 2.0, 30.0
    by_hand.pose.orientation = Quaternion(z=1.0, w=0.0)  # yaw pi
    xy, z, yaw, t = cv.setpoint_from_ros(by_hand)
    assert xy.tolist() == [1.0, 2.0] and z == 30.0 and abs(yaw) == pytest.approx(math.pi) and t == 1_000_000_002


def test_trajectory_loop_is_the_path_in_time():
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    traj = cv.path_from_ros(cv.path_to_ros(xy, 20.0, 1_000_000_000, 2.0, "map"), "map")
    loop = traj.loop()
    assert loop.start_ns == 1_000_000_000 and loop.slot_s == 2.0
    np.testing.assert_allclose(loop.position_at(2_000_000_000), [5.0, 0.0])  # half way from pose 0 to pose 1
