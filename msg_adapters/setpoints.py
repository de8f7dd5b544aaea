"""Conversions of the commanded trajectory (CONTRACT section 6): ``trajectory_timed`` with accelerations, the
received ``trajectory_timed`` as a Loop, and ``setpoint_trajectory``.

``trajectory_timed`` (trajectory_msgs/MultiDOFJointTrajectory, one joint): point n is pose n at
``time_from_start = n * slot``; ``velocities`` is the commanded trajectory's velocity there and ``accelerations``
its acceleration (model/commanded.py ``pose_velocities_mps``, ``pose_accelerations_mps2``):

- ``linear``: the leg velocity to the next pose and acceleration 0 (as before this contract section);
- ``cubic_spline``: p'(n delta) and p''(n delta) of the periodic cubic spline.

The interpolation is read from the message: **any nonzero acceleration means ``cubic_spline``**, all zero
means ``linear``. (This is exact: a periodic cubic spline with p'' = 0 at every pose is linear with continuous
velocity on a closed loop, hence constant: all poses coincide, where both readings are the same hover.) A
spline is rebuilt as Hermite segments from the carried velocities (``CommandedTrajectory.hermite``), and the
carried accelerations must agree with them (a check of the message, not a second source).

``setpoint_trajectory`` (MultiDOFJointTrajectory with one point, one joint): transform = the commanded
position (x, y, altitude) and heading, velocity and acceleration of p at ``header.stamp``, time_from_start 0.
Pure functions, messages under a ``Ros`` prefix; every ``*_from_ros`` raises ``ValueError`` naming the problem.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus
from geometry_msgs.msg import Transform as RosTransform
from geometry_msgs.msg import Twist as RosTwist
from geometry_msgs.msg import Vector3 as RosVector3
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory
from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint as RosMultiDOFJointTrajectoryPoint

from msg_adapters.conversions import (TRAJECTORY_JOINT, check_frame, duration_to_ros, header_to_ros, heading_from_ros,
                                      heading_to_ros, time_from_ros, trajectory_timed_points, trajectory_timed_to_ros)
from msg_adapters.diagnostics import status_to_ros
from msg_adapters.tracking import tracking_from_ros, tracking_status

from uav_isac_ros.flight.tracking_monitor import TrackingReport
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.model.loop import Loop

ACCELERATION_ATOL_MPS2 = 1e-6  # carried vs rebuilt accelerations (relative to max(1, largest))


class ReceivedTrajectory(NamedTuple):
    """A received ``trajectory_timed``: the loop in time (with its interpolation), altitude, frame, headings."""

    loop: Loop
    altitude_m: float
    frame_id: str
    headings_rad: np.ndarray


class SetpointState(NamedTuple):
    """One ``setpoint_trajectory``: position (2,), altitude, heading, velocity (2,), acceleration (2,), stamp."""

    xy_m: np.ndarray
    altitude_m: float
    yaw_rad: float
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    stamp_ns: int


def _vector(v: Sequence[float]) -> RosVector3:
    return RosVector3(x=float(v[0]), y=float(v[1]), z=0.0)


def _finite(a: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: a value is not finite")
    return a


def commanded_timed_to_ros(commanded: CommandedTrajectory, altitude_m: float, start_ns: int, frame_id: str,
                           joint_name: str = TRAJECTORY_JOINT) -> RosMultiDOFJointTrajectory:
    """``trajectory_timed`` of a commanded trajectory: one point per pose with its velocity and acceleration,
    time_from_start = n * slot (whole ns), header.stamp = period start (``conversions.trajectory_timed_to_ros``)."""
    return trajectory_timed_to_ros(commanded.xy_m, altitude_m, start_ns, commanded.slot_s, frame_id, joint_name,
                                   velocities_mps=commanded.pose_velocities_mps,
                                   accelerations_mps2=commanded.pose_accelerations_mps2)


def received_trajectory_from_ros(msg: RosMultiDOFJointTrajectory, frame_id: Optional[str] = None,
                                 min_points: int = 3) -> ReceivedTrajectory:
    """The loop a ``trajectory_timed`` commands (interpolation from its accelerations, module docstring); the
    message's arrays come from ``conversions.trajectory_timed_points``."""
    pts = trajectory_timed_points(msg, frame_id, min_points)
    xy, vel, acc, slot_s = pts.xy_m, pts.velocities_mps, pts.accelerations_mps2, pts.slot_s
    kind = Interpolation.CUBIC_SPLINE if np.any(acc != 0.0) else Interpolation.LINEAR
    rebuilt = (CommandedTrajectory.hermite(xy, vel, slot_s) if kind is Interpolation.CUBIC_SPLINE
               else CommandedTrajectory.linear(xy, slot_s))
    if kind is Interpolation.LINEAR:
        legs = rebuilt.pose_velocities_mps
        bad = np.flatnonzero(np.hypot(*(vel - legs).T) > 1e-6 * max(1.0, float(np.abs(legs).max())))
        if bad.size:
            raise ValueError(f"trajectory_timed point {int(bad[0])}: zero accelerations (linear) but the velocity is "
                             "not the leg to the next pose over the slot")
    else:
        gap = np.hypot(*(acc - rebuilt.pose_accelerations_mps2).T)
        bad = np.flatnonzero(gap > ACCELERATION_ATOL_MPS2 * max(1.0, float(np.abs(acc).max())))
        if bad.size:
            raise ValueError(f"trajectory_timed point {int(bad[0])}: the acceleration is not the spline's for the "
                             "carried positions and velocities")
    loop = Loop(xy, pts.stamp_s, slot_s, kind, vel if kind is Interpolation.CUBIC_SPLINE else None)
    return ReceivedTrajectory(loop, pts.altitude_m, msg.header.frame_id, pts.yaw_rad)


def setpoint_trajectory_to_ros(xy_m: Sequence[float], altitude_m: float, yaw_rad: float, velocity_mps: Sequence[float],
                               acceleration_mps2: Sequence[float], frame_id: str, stamp_ns: int,
                               joint_name: str = TRAJECTORY_JOINT) -> RosMultiDOFJointTrajectory:
    """``setpoint_trajectory``: one point, time_from_start 0, stamped like ``setpoint``."""
    values = np.array([*xy_m[:2], altitude_m, yaw_rad, *velocity_mps[:2], *acceleration_mps2[:2]], float)
    _finite(values, "setpoint_trajectory")
    msg = RosMultiDOFJointTrajectory(header=header_to_ros(frame_id, stamp_ns), joint_names=[joint_name])
    point = RosMultiDOFJointTrajectoryPoint(time_from_start=duration_to_ros(0))
    point.transforms = [RosTransform(translation=RosVector3(x=float(xy_m[0]), y=float(xy_m[1]), z=float(altitude_m)),
                                     rotation=heading_to_ros(yaw_rad))]
    point.velocities = [RosTwist(linear=_vector(velocity_mps))]
    point.accelerations = [RosTwist(linear=_vector(acceleration_mps2))]
    msg.points.append(point)
    return msg


def setpoint_trajectory_from_ros(msg: RosMultiDOFJointTrajectory, frame_id: Optional[str] = None) -> SetpointState:
    """The state a ``setpoint_trajectory`` commands; ValueError for another frame, not one point and one joint,
    or a non-finite value."""
    check_frame(msg.header.frame_id, frame_id, "setpoint_trajectory")
    if len(msg.joint_names) != 1 or len(msg.points) != 1:
        raise ValueError(f"setpoint_trajectory: needs one joint and one point, got {len(msg.joint_names)} and "
                         f"{len(msg.points)}")
    p = msg.points[0]
    if len(p.transforms) != 1 or len(p.velocities) != 1 or len(p.accelerations) != 1:
        raise ValueError("setpoint_trajectory: the point needs one transform, one velocity and one acceleration")
    t, v, a = p.transforms[0].translation, p.velocities[0].linear, p.accelerations[0].linear
    _finite(np.array([t.x, t.y, t.z, v.x, v.y, v.z, a.x, a.y, a.z]), "setpoint_trajectory")
    yaw = heading_from_ros(p.transforms[0].rotation)
    if not math.isfinite(yaw):
        raise ValueError("setpoint_trajectory: the heading is not finite")
    return SetpointState(np.array([t.x, t.y]), float(t.z), yaw, np.array([v.x, v.y]), np.array([a.x, a.y]),
                         time_from_ros(msg.header.stamp))


# -- the server's diagnostics ------------------------------------------------------------------------
STREAM_STATUS = "trajectory_server: stream"
SERVER_TRACKING_STATUS = "trajectory_server: tracking"  # the keys of section 5's ``planner: tracking``


def stream_status(mode: str, trajectory_stamp: str, level: bytes, message: str, hardware_id: str = "",
                  extra: Optional[dict] = None) -> RosDiagnosticStatus:
    """``trajectory_server: stream``: ``mode`` (idle, transfer, loop, hold), ``trajectory_stamp`` (the active
    trajectory's header stamp, empty before one), then ``extra``."""
    return status_to_ros(STREAM_STATUS, level, message, {"mode": mode, "trajectory_stamp": trajectory_stamp,
                                                         **(extra or {})}, hardware_id)


def server_tracking_status(report: TrackingReport, hardware_id: str = "") -> RosDiagnosticStatus:
    """``trajectory_server: tracking``: ``msg_adapters.tracking.tracking_status`` under the server's name."""
    return tracking_status(report, hardware_id, SERVER_TRACKING_STATUS)


def server_tracking_from_ros(status: RosDiagnosticStatus) -> TrackingReport:
    """The TrackingReport of a ``trajectory_server: tracking`` status (ValueError for another status)."""
    return tracking_from_ros(status, SERVER_TRACKING_STATUS)
