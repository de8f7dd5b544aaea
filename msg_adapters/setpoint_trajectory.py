"""``setpoint_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory, one point) <-> a vehicle setpoint (CONTRACT 6).

One point: ``transforms[0]`` the position (x, y, altitude) and heading (rotation about +z), ``velocities[0]
.linear`` the velocity and ``accelerations[0].linear`` the acceleration of the commanded trajectory at the
header stamp, ``time_from_start`` 0, joint ``base_link`` (the convention of multirotor position controllers
with feed-forward). The follower's ``vehicle_model: rotorpy`` reads it here; the trajectory server publishes it.
A missing velocity or acceleration is read as zero; a message with no point or a non-finite value is refused.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from geometry_msgs.msg import Transform as RosTransform
from geometry_msgs.msg import Twist as RosTwist
from geometry_msgs.msg import Vector3 as RosVector3
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory
from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint as RosMultiDOFJointTrajectoryPoint

from msg_adapters.conversions import TRAJECTORY_JOINT, check_frame, header_to_ros, heading_from_ros, heading_to_ros, time_from_ros


@dataclass(frozen=True)
class TrajectorySetpoint:
    """One ``setpoint_trajectory`` point: position (3,), velocity (3,), acceleration (3,), heading, stamp, frame."""

    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    yaw_rad: float
    stamp_ns: int
    frame_id: str

    def at(self, age_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) ``age_s`` after the stamp, extrapolated at constant acceleration
        (the setpoint moves along the trajectory between messages)."""
        t = max(float(age_s), 0.0)
        a = self.acceleration_mps2
        return self.position_m + self.velocity_mps * t + 0.5 * a * t * t, self.velocity_mps + a * t, a


def setpoint_trajectory_to_ros(position_m: Sequence[float], velocity_mps: Sequence[float],
                               acceleration_mps2: Sequence[float], yaw_rad: float, frame_id: str,
                               stamp_ns: int) -> RosMultiDOFJointTrajectory:
    """One ``setpoint_trajectory`` message (3-vectors; horizontal 2-vectors get z = 0 for the derivatives)."""
    def vec(values: Sequence[float]) -> RosVector3:
        v = [float(x) for x in values] + [0.0] * (3 - len(values))
        return RosVector3(x=v[0], y=v[1], z=v[2])
    p = [float(x) for x in position_m]
    point = RosMultiDOFJointTrajectoryPoint(
        transforms=[RosTransform(translation=RosVector3(x=p[0], y=p[1], z=p[2]), rotation=heading_to_ros(yaw_rad))],
        velocities=[RosTwist(linear=vec(velocity_mps))], accelerations=[RosTwist(linear=vec(acceleration_mps2))])
    return RosMultiDOFJointTrajectory(header=header_to_ros(frame_id, stamp_ns), joint_names=[TRAJECTORY_JOINT], points=[point])


def setpoint_trajectory_from_ros(msg: RosMultiDOFJointTrajectory, frame_id: Optional[str] = None) -> TrajectorySetpoint:
    """The setpoint of a ``setpoint_trajectory`` message (its first point); ``ValueError`` for no point, no
    transform, a non-finite value or (with ``frame_id``) another frame."""
    check_frame(msg.header.frame_id, frame_id, "setpoint_trajectory")
    if not msg.points or not msg.points[0].transforms:
        raise ValueError("setpoint_trajectory: no point with a transform")
    point = msg.points[0]
    t = point.transforms[0].translation
    position = np.array([t.x, t.y, t.z], float)
    velocity = np.zeros(3) if not point.velocities else np.array(
        [point.velocities[0].linear.x, point.velocities[0].linear.y, point.velocities[0].linear.z], float)
    acceleration = np.zeros(3) if not point.accelerations else np.array(
        [point.accelerations[0].linear.x, point.accelerations[0].linear.y, point.accelerations[0].linear.z], float)
    yaw = heading_from_ros(point.transforms[0].rotation)
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity)) and np.all(np.isfinite(acceleration))
            and math.isfinite(yaw)):
        raise ValueError("setpoint_trajectory: non-finite position, velocity, acceleration or heading")
    return TrajectorySetpoint(position, velocity, acceleration, yaw, time_from_ros(msg.header.stamp), msg.header.frame_id)
