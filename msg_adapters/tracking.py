"""Conversions of the flight topics (CONTRACT section 5): ``setpoint_velocity``, ``vehicle_pose`` (the
follower's side; the planner reads it with ``conversions.vehicle_pose_from_ros``) and the ``planner: tracking``
diagnostics status.

Pure functions, messages under a ``Ros`` prefix; every ``*_from_ros`` raises ``ValueError`` naming the problem.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import TwistStamped as RosTwistStamped
from geometry_msgs.msg import Vector3 as RosVector3

from msg_adapters.conversions import check_frame, header_to_ros, pose_to_ros, time_from_ros
from msg_adapters.diagnostics import diagnostic_values, status_to_ros

from uav_isac_ros.flight.tracking_monitor import TrackingLevel, TrackingReport, slots_text

TRACKING_STATUS = "planner: tracking"
TRACKING_KEYS = ("error_m", "max_error_m", "tolerance_m", "slots_outside")  # CONTRACT section 5, in this order


def setpoint_velocity_to_ros(velocity_mps: Sequence[float], frame_id: str, stamp_ns: int) -> RosTwistStamped:
    """``setpoint_velocity``: the commanded horizontal velocity (the current leg's) in the plan's frame, stamped
    like the ``setpoint`` it goes with; z and the angular rates are 0."""
    v = np.asarray(velocity_mps, float).reshape(2)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"setpoint_velocity: non-finite velocity {v.tolist()}")
    msg = RosTwistStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.twist.linear = RosVector3(x=float(v[0]), y=float(v[1]), z=0.0)
    return msg


def setpoint_velocity_from_ros(msg: RosTwistStamped, frame_id: Optional[str] = None) -> tuple[np.ndarray, int]:
    """``(velocity (2,), stamp ns)`` of a ``setpoint_velocity``; ValueError for another frame or a non-finite value."""
    check_frame(msg.header.frame_id, frame_id, "setpoint_velocity")
    lin = msg.twist.linear
    v = np.array([lin.x, lin.y], float)
    if not (np.all(np.isfinite(v)) and np.isfinite(lin.z)):
        raise ValueError("setpoint_velocity: the velocity has a non-finite component")
    return v, time_from_ros(msg.header.stamp)


def vehicle_pose_to_ros(xy_m: Sequence[float], z_m: float, yaw_rad: float, frame_id: str, stamp_ns: int) -> RosPoseStamped:
    """A ``vehicle_pose``: the flown position (x, y, z) and heading, stamped with the time it was flown."""
    msg = RosPoseStamped(header=header_to_ros(frame_id, stamp_ns))
    msg.pose = pose_to_ros(xy_m[0], xy_m[1], z_m, yaw_rad)
    return msg


def level_to_ros(level: TrackingLevel) -> bytes:
    """The DiagnosticStatus level byte of a TrackingLevel (OK 0, WARN 1, STALE 3)."""
    return bytes([int(level)])


def tracking_status(report: TrackingReport, hardware_id: str = "", name: str = TRACKING_STATUS) -> RosDiagnosticStatus:
    """``planner: tracking`` (or the status ``name``: the trajectory server's) with the contract's keys
    (``slots_outside`` comma-separated, empty for none), then ``poses_judged``."""
    values = {"error_m": report.error_m, "max_error_m": report.max_error_m, "tolerance_m": report.tolerance_m,
              "slots_outside": slots_text(report.slots_outside), "poses_judged": report.poses_judged}
    return status_to_ros(name, level_to_ros(report.level), report.message, values, hardware_id)


def tracking_from_ros(status: RosDiagnosticStatus, name: str = TRACKING_STATUS) -> TrackingReport:
    """The TrackingReport a ``planner: tracking`` status (or the status ``name``) carries (ValueError for another
    status or a missing key)."""
    if status.name != name:
        raise ValueError(f"not a '{name}' status: '{status.name}'")
    values = diagnostic_values(status)
    missing = [k for k in TRACKING_KEYS if k not in values]
    if missing:
        raise ValueError(f"'{name}' status lacks {', '.join(missing)}")
    level = int.from_bytes(status.level, "little") if isinstance(status.level, bytes) else int(status.level)
    slots = tuple(int(s) for s in values["slots_outside"].split(",") if s.strip())
    return TrackingReport(TrackingLevel(level), status.message, float(values["error_m"]), float(values["max_error_m"]),
                          float(values["tolerance_m"]), slots, int(values.get("poses_judged", "0")))
