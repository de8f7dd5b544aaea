"""The latched messages of one plan (CONTRACT sections 3-5), built ahead so that publishing at the switch time is
quick: ``plan_outputs`` of a ``PlanResult`` with its period start. Pure: messages in, messages out."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from rcl_interfaces.msg import ParameterEvent as RosParameterEvent

from geometry_msgs.msg import PolygonStamped as RosPolygonStamped
from geometry_msgs.msg import PoseArray as RosPoseArray
from nav_msgs.msg import Path as RosPath
from sensor_msgs.msg import NavSatFix as RosNavSatFix
from std_msgs.msg import Float64MultiArray as RosFloat64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory as RosMultiDOFJointTrajectory

from msg_adapters.conversions import (boundary_to_ros, origin_to_ros, path_to_ros, points_to_ros, schedule_to_ros,
                                      trajectory_timed_to_ros)
from msg_adapters.parameters import plan_parameters_to_ros

from uav_isac_ros.model.loop import Loop
from uav_isac_ros.planner.result import PlanResult

OMEGA_BOUNDARY_POINTS = 90


@dataclass(frozen=True)
class Published:
    """The trajectory on ``trajectory`` now: the plan and when its period started."""

    result: PlanResult
    loop: Loop
    frame_id: str
    altitude_m: float


@dataclass(frozen=True)
class PlanOutputs:
    """The messages of one plan, ready to publish."""

    published: Published
    plan_parameters: RosParameterEvent
    path: RosPath
    timed: RosMultiDOFJointTrajectory
    origin: Optional[RosNavSatFix]  # with a geo-referenced plan
    schedule: RosFloat64MultiArray
    omega: RosPolygonStamped
    reference: RosPoseArray


def plan_outputs(result: PlanResult, start_ns: int, node_fqn: str) -> PlanOutputs:
    """The messages of a PlanResult (its trajectory passed the core's exact check) with period start ``start_ns``."""
    sc, frame = result.scenario, result.scenario.frame_id
    return PlanOutputs(
        Published(result, Loop(np.asarray(result.xy_m, float), start_ns, result.slot_s), frame, sc.altitude_m),
        plan_parameters_to_ros(sc.to_dict(), node_fqn, start_ns),
        path_to_ros(result.xy_m, sc.altitude_m, start_ns, result.slot_s, frame),
        trajectory_timed_to_ros(result.xy_m, sc.altitude_m, start_ns, result.slot_s, frame),
        origin_to_ros(sc.origin, frame, start_ns) if sc.origin is not None else None,
        schedule_to_ros(result.schedule),
        boundary_to_ros(result.omega.boundary_polygon(OMEGA_BOUNDARY_POINTS), frame, start_ns),
        points_to_ros(result.reference_targets_m, frame, start_ns))
