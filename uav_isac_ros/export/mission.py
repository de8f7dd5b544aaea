"""The MAVLink mission of a plan, as both ``wpl`` and ``qgc`` write it (CONTRACT section 5).

Sequence 0 is home (the origin, altitude AMSL), 1 a TAKEOFF to the plan's altitude above home, then
per pose n a NAV_WAYPOINT (frame 3: altitude relative to home; hold time one slot for a leg of
length 0, acceptance radius R, yaw the heading of leg n) followed by a DO_CHANGE_SPEED to the leg's
speed ``L_n / slot`` (ground speed), so that each leg takes one slot. For ``laps`` K > 1 a DO_JUMP
back to pose 0's waypoint repeats K - 1 times; a last waypoint at pose 0 closes the last lap.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_isac_ros.model.loop import headings_rad
from uav_isac_ros.export.source import ExportError, ExportPlan
from uav_isac_ros.export.timing import leg_speeds_mps

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_JUMP = 177
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0  # altitude AMSL (home)
MAV_FRAME_MISSION = 2  # a command without a position
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
SPEED_TYPE_GROUND = 1.0
NO_CHANGE = -1.0  # DO_CHANGE_SPEED's "no change" (throttle, or the speed of a hold)
MAX_JUMP_REPEAT = 32767  # ArduPilot keeps DO_JUMP's repeat count in an int16 (PX4: uint16)
FIRST_POSE_SEQ = 2  # home 0, takeoff 1


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item: command, frame, param1..param7 (5, 6, 7 = lat, lon, alt), autocontinue."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool = True


def compass_yaw_deg(xy_m: np.ndarray) -> np.ndarray:
    """MAVLink yaw of every leg: degrees clockwise from north, [0, 360)."""
    return np.mod(90.0 - np.degrees(headings_rad(xy_m)), 360.0)


def home_item(plan: ExportPlan) -> MissionItem:
    """Sequence 0: the planned home, the origin at its altitude AMSL (frame 0)."""
    o = plan.origin
    return MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0, o.lat_deg, o.lon_deg, o.alt_m))


def mission_items(plan: ExportPlan, laps: int, acceptance_radius_m: float, leg_speed_mps=None) -> list[MissionItem]:
    """Sequence 1 on: takeoff, the poses with their speeds, the DO_JUMP for ``laps``, the closing waypoint.
    ``leg_speed_mps`` (N,): every leg's DO_CHANGE_SPEED (a spline plan's cruise speeds, ``timing.predict_lap``);
    default L_n / slot (0: a hold)."""
    if isinstance(laps, bool) or not isinstance(laps, int) or not 1 <= laps <= MAX_JUMP_REPEAT + 1:
        raise ExportError("--laps", f"must be an integer in [1, {MAX_JUMP_REPEAT + 1}] (DO_JUMP repeats laps - 1 times), "
                          f"got {laps!r}")
    speed = leg_speeds_mps(plan.xy_m, plan.slot_s) if leg_speed_mps is None else np.asarray(leg_speed_mps, float)
    yaw = compass_yaw_deg(plan.xy_m)
    ll = plan.latlon_deg
    h = plan.altitude_m
    r = float(acceptance_radius_m)
    items = [MissionItem(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                         (0.0, 0.0, 0.0, float(yaw[0]), plan.origin.lat_deg, plan.origin.lon_deg, h))]

    def waypoint(n: int) -> MissionItem:
        hold_s = plan.slot_s if speed[n] == 0.0 else 0.0
        lat, lon = map(float, ll[n])
        return MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, (hold_s, r, 0.0, float(yaw[n]), lat, lon, h))

    for n in range(plan.num_slots):
        items.append(waypoint(n))
        v = float(speed[n]) if speed[n] > 0.0 else NO_CHANGE
        items.append(MissionItem(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, (SPEED_TYPE_GROUND, v, NO_CHANGE) + (0.0,) * 4))
    if laps > 1:
        items.append(MissionItem(MAV_CMD_DO_JUMP, MAV_FRAME_MISSION, (float(FIRST_POSE_SEQ), float(laps - 1)) + (0.0,) * 5))
    items.append(waypoint(0))
    return items
