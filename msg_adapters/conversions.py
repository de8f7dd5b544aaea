"""Pure conversions between core arrays/regions and standard ROS 2 messages.

One function per conversion, ``thing_to_ros`` / ``thing_from_ros``. Message
types are imported under a ``Ros`` prefix so that core and message names never
collide. Nothing here creates a node: these functions only build and read
messages, and every ``*_from_ros`` raises ``ValueError`` naming the problem
(non-finite coordinate, wrong ``frame_id``, bad polygon, inconsistent stamps).

Times are integer nanoseconds (``builtin_interfaces/Time`` without loss).
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence, Union

import numpy as np
from builtin_interfaces.msg import Duration as RosDuration
from builtin_interfaces.msg import Time as RosTime
from geometry_msgs.msg import Point as RosPoint
from geometry_msgs.msg import Point32 as RosPoint32
from geometry_msgs.msg import PointStamped as RosPointStamped
from geometry_msgs.msg import Polygon as RosPolygon
from geometry_msgs.msg import PolygonInstance as RosPolygonInstance
from geometry_msgs.msg import PolygonInstanceStamped as RosPolygonInstanceStamped
from geometry_msgs.msg import PolygonStamped as RosPolygonStamped
from geometry_msgs.msg import Pose as RosPose
from geometry_msgs.msg import PoseArray as RosPoseArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from geometry_msgs.msg import Quaternion as RosQuaternion
from geometry_msgs.msg import Transform as RosTransform
from geometry_msgs.msg import Twist as RosTwist
from geometry_msgs.msg import Vector3 as RosVector3
from nav_msgs.msg import Path as RosPath
from sensor_msgs.msg import NavSatFix as RosNavSatFix
from sensor_msgs.msg import NavSatStatus as RosNavSatStatus
from std_msgs.msg import Float64MultiArray as RosFloat64MultiArray
from std_msgs.msg import Header as RosHeader
from std_msgs.msg import MultiArrayDimension as RosMultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory
from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint as RosMultiDOFJointTrajectoryPoint

from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.model.loop import TimedTrajectory, headings_rad, leg_velocities_mps  # noqa: F401 (re-exported)
from uav_isac_ros.model.regions import Circle, Polygon, Region

NS_PER_S = 1_000_000_000
CIRCLE_POLYGON_VERTICES = 32
_FLOAT32_EPS = float(np.finfo(np.float32).eps)


# -- time and header -------------------------------------------------------------------------------
def time_to_ros(ns: int) -> RosTime:
    """A ``builtin_interfaces/Time`` from integer nanoseconds (>= 0)."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"time must be >= 0 ns, got {ns}")
    return RosTime(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def time_from_ros(stamp: RosTime) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_to_text(stamp: RosTime) -> str:
    """``sec.nanosec`` with 9 decimals, e.g. ``1715000000.250000000`` (exact, for matching)."""
    return f"{int(stamp.sec)}.{int(stamp.nanosec):09d}"


def header_to_ros(frame_id: str, ns: int) -> RosHeader:
    return RosHeader(frame_id=frame_id, stamp=time_to_ros(ns))


def check_frame(frame_id: str, expected: Optional[str], what: str) -> None:
    """Raise ``ValueError`` if ``frame_id`` differs from ``expected`` (``None``: any frame)."""
    if expected is not None and frame_id != expected:
        raise ValueError(f"{what}: header.frame_id is '{frame_id}', expected '{expected}' (the frame_id parameter)")


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    bad = np.flatnonzero(~np.all(np.isfinite(values.reshape(values.shape[0], -1)), axis=1)) if values.size else []
    if len(bad):
        raise ValueError(f"{what}[{int(bad[0])}] has a non-finite coordinate")
    return values


# -- poses and headings ----------------------------------------------------------------------------
def heading_to_ros(yaw_rad: float) -> RosQuaternion:
    """A rotation about +z by ``yaw_rad``."""
    return RosQuaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def heading_from_ros(q: RosQuaternion) -> float:
    """Yaw (rotation about +z) of a quaternion, radians in (-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def trajectory_headings(xy_m: np.ndarray) -> np.ndarray:
    """Yaw of each slot position toward the next one (cyclic: the last points at the first), (N,).

    A slot whose next position coincides with it keeps the previous heading (0 if none).
    """
    return headings_rad(xy_m)


def pose_to_ros(x_m: float, y_m: float, z_m: float = 0.0, yaw_rad: float = 0.0) -> RosPose:
    pose = RosPose()
    pose.position = RosPoint(x=float(x_m), y=float(y_m), z=float(z_m))
    pose.orientation = heading_to_ros(yaw_rad)
    return pose


# -- users, reference targets: PoseArray <-> (K, 2) ------------------------------------------------
def points_to_ros(points_m: np.ndarray, frame_id: str, stamp_ns: int) -> RosPoseArray:
    """A PoseArray of ground points (z = 0, identity orientation)."""
    msg = RosPoseArray(header=header_to_ros(frame_id, stamp_ns))
    msg.poses = [pose_to_ros(x, y) for x, y in np.asarray(points_m, float).reshape(-1, 2)]
    return msg


def points_from_ros(msg: RosPoseArray, frame_id: Optional[str] = None, what: str = "poses") -> np.ndarray:
    """The (K, 2) horizontal positions of a PoseArray (K may be 0); z and orientation are ignored."""
    check_frame(msg.header.frame_id, frame_id, what)
    xy = np.array([[p.position.x, p.position.y] for p in msg.poses], float).reshape(-1, 2)
    return _finite(xy, what)


def users_to_ros(users_m: np.ndarray, frame_id: str, stamp_ns: int) -> RosPoseArray:
    """The ``users`` message: one pose per ground user."""
    return points_to_ros(users_m, frame_id, stamp_ns)


def users_from_ros(msg: RosPoseArray, frame_id: Optional[str] = None) -> np.ndarray:
    """User positions (K, 2); an empty PoseArray gives the empty (0, 2) set."""
    return points_from_ros(msg, frame_id, what="users")


# -- trajectory: nav_msgs/Path <-> arrays and timing -----------------------------------------------
def path_to_ros(xy_m: np.ndarray, altitude_m: float, start_ns: int, slot_s: float, frame_id: str) -> RosPath:
    """Path with header.stamp = period start, pose n stamped start + n*slot, z = altitude, heading as yaw."""
    xy = _finite(np.asarray(xy_m, float).reshape(-1, 2), "trajectory")
    if not (math.isfinite(slot_s) and slot_s > 0):
        raise ValueError(f"slot length must be a finite number > 0, got {slot_s!r}")
    msg = RosPath(header=header_to_ros(frame_id, start_ns))
    yaw = trajectory_headings(xy)
    for n, (x, y) in enumerate(xy):
        ps = RosPoseStamped(header=header_to_ros(frame_id, int(start_ns) + round(n * slot_s * NS_PER_S)))
        ps.pose = pose_to_ros(x, y, altitude_m, yaw[n])
        msg.poses.append(ps)
    return msg


def path_from_ros(msg: RosPath, frame_id: Optional[str] = None, min_poses: int = 3) -> TimedTrajectory:
    """The timed trajectory of a Path; the slot length comes from the pose stamps, which must be uniform."""
    check_frame(msg.header.frame_id, frame_id, "trajectory")
    n = len(msg.poses)
    if n < min_poses:
        raise ValueError(f"trajectory: needs at least {min_poses} poses, got {n}")
    for i, ps in enumerate(msg.poses):
        check_frame(ps.header.frame_id, msg.header.frame_id if frame_id is None else frame_id, f"trajectory pose {i}")
    xyz = _finite(np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses]), "trajectory pose")
    start = time_from_ros(msg.header.stamp)
    stamps = np.array([time_from_ros(p.header.stamp) for p in msg.poses], dtype=np.int64) - start
    slot_ns = stamps[-1] / (n - 1)
    if stamps[0] != 0:
        raise ValueError("trajectory: pose 0 must be stamped with header.stamp (the period start)")
    if slot_ns <= 0:
        raise ValueError("trajectory: pose stamps must increase (pose n at start + n*slot)")
    off = np.abs(stamps - np.arange(n) * slot_ns)
    if off.max() > 1000:  # 1 us
        raise ValueError(f"trajectory: pose {int(np.argmax(off))} is not stamped start + n*slot (stamps must be uniform)")
    z = xyz[:, 2]
    if not (z[0] > 0 and np.allclose(z, z[0], rtol=0, atol=1e-6)):
        raise ValueError(f"trajectory: every pose must have the same altitude z > 0, got {z.min():g}..{z.max():g} m")
    yaw = np.array([heading_from_ros(p.pose.orientation) for p in msg.poses])
    return TimedTrajectory(xyz[:, :2].copy(), float(z[0]), start, float(slot_ns) / NS_PER_S, yaw, stamps)


def setpoint_to_ros(xy_m: Sequence[float], altitude_m: float, yaw_rad: float, frame_id: str, stamp_ns: int) -> RosPoseStamped:
    """The ``setpoint``: the commanded position p(t) at altitude and the heading, stamped t."""
    msg = RosPoseStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.pose = pose_to_ros(xy_m[0], xy_m[1], altitude_m, yaw_rad)
    return msg


def vehicle_pose_from_ros(msg: RosPoseStamped, frame_id: Optional[str] = None) -> tuple[np.ndarray, int]:
    """``(xy (2,), stamp ns)`` of a ``vehicle_pose`` (CONTRACT section 5): the flown horizontal position.

    Raises ValueError naming the problem (another frame, a non-finite coordinate, a zero stamp) so the node
    drops the pose with a warning; z and the orientation are not used."""
    check_frame(msg.header.frame_id, frame_id, "vehicle_pose")
    p = msg.pose.position
    xy = np.array([p.x, p.y], float)
    if not (np.all(np.isfinite(xy)) and np.isfinite(p.z)):
        raise ValueError("vehicle_pose: position has a non-finite coordinate")
    stamp = time_from_ros(msg.header.stamp)
    if stamp <= 0:
        raise ValueError("vehicle_pose: header.stamp is zero (a flown position needs its time)")
    return xy, stamp


def setpoint_from_ros(msg: RosPoseStamped) -> tuple[np.ndarray, float, float, int]:
    """``(xy (2,), z, yaw, stamp ns)`` of a setpoint."""
    p = msg.pose.position
    return np.array([p.x, p.y], float), float(p.z), heading_from_ros(msg.pose.orientation), time_from_ros(msg.header.stamp)


# -- regions: PolygonInstanceStamped <-> core Polygon ----------------------------------------------
def circle_to_polygon(circle: Circle, num_vertices: int = CIRCLE_POLYGON_VERTICES) -> Polygon:
    """A polygon containing the disc even after its vertices are rounded to float32 (Point32).

    ``Circle.circumscribed_polygon`` is enlarged by the largest float32 rounding of a
    vertex, so each edge stays at least ``radius`` from the centre: a guarantee over
    the polygon is still a guarantee over the disc.
    """
    scale = max(abs(circle.center_m[0]), abs(circle.center_m[1])) + 2.0 * circle.radius_m
    margin = 4.0 * _FLOAT32_EPS * scale
    return Circle(circle.center_m, circle.radius_m + margin).circumscribed_polygon(num_vertices)


def polygon_to_ros(polygon: Polygon, region_id: int, frame_id: str, stamp_ns: int) -> RosPolygonInstanceStamped:
    """One ``sensing_regions`` message: the polygon under ``polygon.id = region_id``."""
    msg = RosPolygonInstanceStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.polygon = RosPolygonInstance(id=int(region_id))
    msg.polygon.polygon = RosPolygon(points=[RosPoint32(x=float(x), y=float(y), z=0.0) for x, y in polygon.vertices])
    return msg


def region_removal_to_ros(region_id: int, frame_id: str, stamp_ns: int) -> RosPolygonInstanceStamped:
    """A ``sensing_regions`` message with an empty polygon: removes region ``region_id``."""
    msg = RosPolygonInstanceStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.polygon = RosPolygonInstance(id=int(region_id))
    return msg


def region_part_to_ros(part: Union[Circle, Polygon], region_id: int, frame_id: str, stamp_ns: int) -> RosPolygonInstanceStamped:
    """A circle is sent as its float32-safe circumscribed polygon (``circle_to_polygon``)."""
    poly = circle_to_polygon(part) if isinstance(part, Circle) else part
    return polygon_to_ros(poly, region_id, frame_id, stamp_ns)


def region_to_ros(region: Region, frame_id: str, stamp_ns: int, first_id: int = 0) -> list[RosPolygonInstanceStamped]:
    """One message per part of the region, with ids ``first_id, first_id + 1, ...``."""
    return [region_part_to_ros(p, first_id + i, frame_id, stamp_ns) for i, p in enumerate(region.parts)]


def polygon_from_ros(msg: RosPolygonInstanceStamped, frame_id: Optional[str] = None) -> tuple[int, Optional[Polygon]]:
    """``(id, Polygon)``, or ``(id, None)`` for an empty polygon (remove that id); the core validates it."""
    region_id = int(msg.polygon.id)
    check_frame(msg.header.frame_id, frame_id, f"sensing region {region_id}")
    pts = msg.polygon.polygon.points
    if len(pts) == 0:
        return region_id, None
    try:
        return region_id, Polygon(tuple((float(p.x), float(p.y)) for p in pts))
    except ValueError as exc:
        raise ValueError(f"sensing region {region_id}: {exc}") from None


def regions_from_polygons(polygons: dict[int, Polygon]) -> Optional[Region]:
    """The union D of the polygons in id order, or ``None`` when there are none."""
    return Region([polygons[k] for k in sorted(polygons)]) if polygons else None


# -- deployment region Omega: PolygonStamped -------------------------------------------------------
def boundary_to_ros(boundary_m: np.ndarray, frame_id: str, stamp_ns: int) -> RosPolygonStamped:
    """A PolygonStamped through the boundary points (e.g. ``Omega.boundary_polygon(n)``), z = 0."""
    b = _finite(np.asarray(boundary_m, float).reshape(-1, 2), "boundary")
    msg = RosPolygonStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.polygon = RosPolygon(points=[RosPoint32(x=float(x), y=float(y), z=0.0) for x, y in b])
    return msg


def boundary_from_ros(msg: RosPolygonStamped, frame_id: Optional[str] = None) -> np.ndarray:
    """The (n, 2) boundary points of a PolygonStamped (float32 precision, as sent)."""
    check_frame(msg.header.frame_id, frame_id, "polygon")
    return _finite(np.array([[p.x, p.y] for p in msg.polygon.points], float).reshape(-1, 2), "polygon point")


# -- schedule: Float64MultiArray <-> (N, K) --------------------------------------------------------
def schedule_to_ros(schedule: np.ndarray) -> RosFloat64MultiArray:
    """N x K shares, row-major, layout dims ``slot`` (N) and ``user`` (K)."""
    a = np.asarray(schedule, float)
    if a.ndim != 2:
        raise ValueError(f"schedule must be an N x K array, got shape {a.shape}")
    n, k = a.shape
    msg = RosFloat64MultiArray()
    msg.layout.dim = [RosMultiArrayDimension(label="slot", size=n, stride=n * k),
                      RosMultiArrayDimension(label="user", size=k, stride=k)]
    msg.layout.data_offset = 0
    msg.data = a.ravel().tolist()
    return msg


def schedule_from_ros(msg: RosFloat64MultiArray) -> np.ndarray:
    """The (N, K) shares of a ``schedule`` message; checks the layout and that every value is finite."""
    dims = list(msg.layout.dim)
    if [d.label for d in dims] != ["slot", "user"]:
        raise ValueError(f"schedule: layout dims must be labelled ['slot', 'user'], got {[d.label for d in dims]}")
    n, k = int(dims[0].size), int(dims[1].size)
    if dims[1].stride != k or dims[0].stride != n * k:
        raise ValueError(f"schedule: strides must be [{n * k}, {k}] for a dense N x K array, got [{dims[0].stride}, {dims[1].stride}]")
    data = np.asarray(msg.data, float)
    if data.size != msg.layout.data_offset + n * k:
        raise ValueError(f"schedule: {data.size} values for a {n} x {k} layout with offset {msg.layout.data_offset}")
    a = data[msg.layout.data_offset:].reshape(n, k)
    if not np.all(np.isfinite(a)):
        raise ValueError("schedule: values must be finite")
    return a


# -- requests and estimates ------------------------------------------------------------------------
def point_from_ros(msg: RosPointStamped, frame_id: Optional[str] = None) -> tuple[np.ndarray, int]:
    """``(xy (2,), stamp ns)`` of a request; z is ignored (targets are on the ground)."""
    check_frame(msg.header.frame_id, frame_id, "request")
    xy = np.array([msg.point.x, msg.point.y], float)
    if not np.all(np.isfinite(xy)):
        raise ValueError("request: point has a non-finite coordinate")
    return xy, time_from_ros(msg.header.stamp)


UNKNOWN_VARIANCE = 1e9  # [m^2, rad^2] a covariance entry nothing measures (z, rotations of an estimate)


def point_to_ros(xy_m: Sequence[float], frame_id: str, stamp_ns: int) -> RosPointStamped:
    """A detection or localization request: ground point and request time (0: now)."""
    return RosPointStamped(header=header_to_ros(frame_id, stamp_ns), point=RosPoint(x=float(xy_m[0]), y=float(xy_m[1]), z=0.0))


def estimate_to_ros(xy_m: Sequence[float], covariance_m2: np.ndarray, frame_id: str, stamp: RosTime,
                    other_variance: float = UNKNOWN_VARIANCE) -> RosPoseWithCovarianceStamped:
    """Target pose with the 2 x 2 CRB matrix as the x/y block of the 6 x 6 covariance (row-major).

    The CRB says nothing about z and the three rotations: their diagonal entries get ``other_variance``
    (``UNKNOWN_VARIANCE``, 1e9: a variance so large that a consumer fusing the estimate takes these axes as
    unknown; a 0 would claim them perfectly known), their cross terms 0.
    """
    c = np.asarray(covariance_m2, float)
    if c.shape != (2, 2) or not np.all(np.isfinite(c)) or abs(c[0, 1] - c[1, 0]) > 1e-9 * max(1.0, abs(c).max()):
        raise ValueError(f"covariance must be a finite symmetric 2 x 2 matrix, got {c.tolist()}")
    cov = np.diag([0.0, 0.0] + [float(other_variance)] * 4)
    cov[:2, :2] = c
    msg = RosPoseWithCovarianceStamped(header=RosHeader(frame_id=frame_id, stamp=stamp))
    msg.pose.pose = pose_to_ros(xy_m[0], xy_m[1])
    msg.pose.covariance = cov.ravel().tolist()
    return msg


def estimate_from_ros(msg: RosPoseWithCovarianceStamped) -> tuple[np.ndarray, np.ndarray]:
    """``(xy (2,), 2 x 2 covariance)`` of a PoseWithCovarianceStamped."""
    xy = np.array([msg.pose.pose.position.x, msg.pose.pose.position.y], float)
    cov = np.asarray(msg.pose.covariance, float).reshape(6, 6)
    return xy, cov[:2, :2].copy()


# -- geo-referenced plans: the timed loop and the origin (CONTRACT section 5) ----------------------
TRAJECTORY_JOINT = "base_link"  # the one joint of ``trajectory_timed``: the vehicle's body




def duration_to_ros(ns: int) -> RosDuration:
    """A ``builtin_interfaces/Duration`` of integer nanoseconds (>= 0)."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"duration must be >= 0 ns, got {ns}")
    return RosDuration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def duration_from_ros(d: RosDuration) -> int:
    return int(d.sec) * NS_PER_S + int(d.nanosec)


def trajectory_timed_to_ros(xy_m: np.ndarray, altitude_m: float, start_ns: int, slot_s: float, frame_id: str,
                            joint_name: str = TRAJECTORY_JOINT, velocities_mps: Optional[np.ndarray] = None,
                            accelerations_mps2: Optional[np.ndarray] = None) -> RosMultiDOFJointTrajectory:
    """``trajectory_timed``: one point per slot, transform = pose (x, y, altitude; rotation = heading),
    time_from_start = n * slot (whole ns, as the Path's stamps), header.stamp = period start; velocity and
    acceleration the commanded trajectory's at the pose's time (CONTRACT section 6; the linear path's by default:
    the leg velocity to the next pose and acceleration zero, constant within a leg;
    ``msg_adapters.setpoints.commanded_timed_to_ros`` gives the spline's)."""
    xy = _finite(np.asarray(xy_m, float).reshape(-1, 2), "trajectory")
    if not (math.isfinite(slot_s) and slot_s > 0):
        raise ValueError(f"slot length must be a finite number > 0, got {slot_s!r}")
    msg = RosMultiDOFJointTrajectory(header=header_to_ros(frame_id, start_ns), joint_names=[joint_name])
    yaw = trajectory_headings(xy)
    vel = leg_velocities_mps(xy, slot_s) if velocities_mps is None else _finite(
        np.asarray(velocities_mps, float).reshape(-1, 2), "trajectory_timed velocity")
    acc = None if accelerations_mps2 is None else _finite(
        np.asarray(accelerations_mps2, float).reshape(-1, 2), "trajectory_timed acceleration")
    for n, (x, y) in enumerate(xy):
        point = RosMultiDOFJointTrajectoryPoint(time_from_start=duration_to_ros(round(n * slot_s * NS_PER_S)))
        point.transforms = [RosTransform(translation=RosVector3(x=float(x), y=float(y), z=float(altitude_m)),
                                         rotation=heading_to_ros(yaw[n]))]
        point.velocities = [RosTwist(linear=RosVector3(x=float(vel[n, 0]), y=float(vel[n, 1]), z=0.0))]
        point.accelerations = [RosTwist() if acc is None else
                               RosTwist(linear=RosVector3(x=float(acc[n, 0]), y=float(acc[n, 1]), z=0.0))]
        msg.points.append(point)
    return msg


def trajectory_timed_slot_s(msg: RosMultiDOFJointTrajectory) -> float:
    """The slot length of a ``trajectory_timed``: its points at time_from_start = n * slot (0 first, uniform to 1 us)."""
    n = len(msg.points)
    t = np.array([duration_from_ros(p.time_from_start) for p in msg.points], dtype=np.int64)
    slot_ns = t[-1] / (n - 1)
    if t[0] != 0 or slot_ns <= 0:
        raise ValueError("trajectory_timed: time_from_start must be n * slot (0 for point 0, increasing)")
    off = np.abs(t - np.arange(n) * slot_ns)
    if off.max() > 1000:  # 1 us
        raise ValueError(f"trajectory_timed: point {int(np.argmax(off))} is not at n * slot (times must be uniform)")
    return float(slot_ns) / NS_PER_S


class TimedPoints(NamedTuple):
    """The arrays of a ``trajectory_timed`` message, validated once for every reader (``trajectory_timed_points``)."""
    xy_m: np.ndarray  # (N, 2) poses
    altitude_m: float
    velocities_mps: np.ndarray  # (N, 2) as carried
    accelerations_mps2: np.ndarray  # (N, 2) as carried (0 where a point has none)
    slot_s: float
    yaw_rad: np.ndarray
    stamp_s: float


def trajectory_timed_points(msg: RosMultiDOFJointTrajectory, frame_id: Optional[str] = None,
                            min_points: int = 3) -> TimedPoints:
    """The arrays of a ``trajectory_timed`` message; checks the frame, one joint, at least ``min_points`` points with
    one transform, one velocity and at most one acceleration each, finite values, one altitude z > 0 and uniform
    times from 0 (``trajectory_timed_slot_s``). What the path means (linear or spline) is the caller's check."""
    check_frame(msg.header.frame_id, frame_id, "trajectory_timed")
    if len(msg.joint_names) != 1:
        raise ValueError(f"trajectory_timed: needs exactly one joint, got {list(msg.joint_names)}")
    n = len(msg.points)
    if n < min_points:
        raise ValueError(f"trajectory_timed: needs at least {min_points} points, got {n}")
    for i, p in enumerate(msg.points):
        if len(p.transforms) != 1 or len(p.velocities) != 1 or len(p.accelerations) > 1:
            raise ValueError(f"trajectory_timed point {i}: needs one transform, one velocity, at most one acceleration")
    tr = [p.transforms[0].translation for p in msg.points]
    xyz = _finite(np.array([[q.x, q.y, q.z] for q in tr]), "trajectory_timed point")
    vel = _finite(np.array([[p.velocities[0].linear.x, p.velocities[0].linear.y] for p in msg.points]),
                  "trajectory_timed velocity")
    acc = _finite(np.array([[p.accelerations[0].linear.x, p.accelerations[0].linear.y] if p.accelerations else [0.0, 0.0]
                            for p in msg.points]), "trajectory_timed acceleration")
    slot_s = trajectory_timed_slot_s(msg)
    z = xyz[:, 2]
    if not (z[0] > 0 and np.allclose(z, z[0], rtol=0, atol=1e-6)):
        raise ValueError(f"trajectory_timed: every point must have the same altitude z > 0, got {z.min():g}..{z.max():g} m")
    yaw = np.array([heading_from_ros(p.transforms[0].rotation) for p in msg.points])
    return TimedPoints(xyz[:, :2].copy(), float(z[0]), vel, acc, slot_s, yaw, time_from_ros(msg.header.stamp))


def trajectory_timed_from_ros(msg: RosMultiDOFJointTrajectory, frame_id: Optional[str] = None,
                              min_points: int = 3) -> TimedTrajectory:
    """The loop of a ``trajectory_timed`` message (``trajectory_timed_points``) and, for the linear path (every
    acceleration zero), the check that each velocity is the leg to the next pose over the slot. A message with
    accelerations is the commanded spline (CONTRACT section 6): its velocities are taken as carried
    (``msg_adapters.setpoints.received_trajectory_from_ros`` checks them against the spline)."""
    pts = trajectory_timed_points(msg, frame_id, min_points)
    legs = leg_velocities_mps(pts.xy_m, pts.slot_s)
    spline = bool(np.any(pts.accelerations_mps2 != 0.0))
    bad = np.flatnonzero(np.hypot(*(pts.velocities_mps - legs).T) > 1e-6 * max(1.0, float(np.abs(legs).max())))
    if bad.size and not spline:
        raise ValueError(f"trajectory_timed point {int(bad[0])}: velocity is not the leg to the next pose over the slot")
    return TimedTrajectory(pts.xy_m, pts.altitude_m, pts.stamp_s, pts.slot_s, pts.yaw_rad,
                           velocities_mps=pts.velocities_mps)


def origin_to_ros(origin: Origin, frame_id: str, stamp_ns: int) -> RosNavSatFix:
    """``origin``: the plan frame's (0, 0) as a NavSatFix (status FIX, covariance unknown: a definition,
    not a measurement). ``altitude`` carries ``origin_alt_m`` as given (AMSL in the contract, where
    NavSatFix means the WGS84 ellipsoid: they differ by the geoid separation)."""
    msg = RosNavSatFix(header=header_to_ros(frame_id, stamp_ns), latitude=origin.lat_deg, longitude=origin.lon_deg,
                       altitude=origin.alt_m)
    msg.status = RosNavSatStatus(status=RosNavSatStatus.STATUS_FIX, service=RosNavSatStatus.SERVICE_GPS)
    msg.position_covariance_type = RosNavSatFix.COVARIANCE_TYPE_UNKNOWN
    return msg


def origin_from_ros(msg: RosNavSatFix, frame_id: Optional[str] = None) -> Origin:
    """The Origin of an ``origin`` message; ``ValueError`` for no fix or a coordinate out of range."""
    check_frame(msg.header.frame_id, frame_id, "origin")
    if msg.status.status < RosNavSatStatus.STATUS_FIX:
        raise ValueError(f"origin: status {msg.status.status} is no fix")
    try:
        return Origin(float(msg.latitude), float(msg.longitude), float(msg.altitude))
    except ValueError as exc:
        raise ValueError(f"origin: {exc}") from None
