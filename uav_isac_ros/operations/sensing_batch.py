"""A batch of valid requests of one kind for the active trajectory, judged at once, without ROS (CONTRACT 3-5).

The request times (a zero stamp is now), their slots (or the L-slot windows starting there), the flown
positions of those slots from the node's ``SensingPoses``, the verdicts of ``operations.sensing``, and for
localization with ``simulate`` the WLS estimates of simulated noisy ranges in place of the true points.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from uav_isac_ros.model.regions import Region
from uav_isac_ros.operations.flown import window_global_slots
from uav_isac_ros.operations.sensing import (detection_verdicts, localization_verdicts, request_slots, request_times,
                                             simulated_estimates, simulated_ranges)
from uav_isac_ros.operations.sensing_activation import Active, flown_key
from uav_isac_ros.operations.sensing_poses import SensingPoses


@dataclass(frozen=True)
class BatchVerdicts:
    """The verdicts of a batch (``DetectionVerdicts`` or ``LocalizationVerdicts``), the request times, and the
    points an estimate is reported at (the targets, or the simulated estimates)."""

    verdicts: Any
    times_ns: np.ndarray
    points_m: np.ndarray


def judge_batch(localization: bool, active: Active, targets_m: np.ndarray, stamps_ns: np.ndarray, now_ns: int,
                region: Optional[Region], poses: SensingPoses, simulate: bool = False,
                rng: Optional[np.random.Generator] = None, rng_lock: Optional[threading.Lock] = None) -> BatchVerdicts:
    """Judge (P, 2) targets requested at ``stamps_ns`` (P,) for ``active`` (``localization``: else detection)."""
    traj, model = active.trajectory, active.model
    times = request_times(np.asarray(stamps_ns, dtype=np.int64), now_ns)
    slots = request_slots(times, traj.start_ns, traj.slot_s, traj.num_slots, traj.pose_offsets_ns)
    window = model.localization_slots if localization else 1
    flown = poses.lookup(flown_key(active), window_global_slots(times, traj.start_ns, traj.slot_s, traj.num_slots,
                                                                 window, traj.pose_offsets_ns))
    if not localization:
        return BatchVerdicts(detection_verdicts(model, traj.xy_m, slots, targets_m, region, flown), times, targets_m)
    v = localization_verdicts(model, traj.xy_m, slots, targets_m, region, flown)
    points = targets_m
    if simulate and v.has_estimate.any():  # the WLS estimate of simulated ranges instead of the true point
        sel = np.flatnonzero(v.has_estimate)
        with rng_lock or threading.Lock():
            measured = simulated_ranges(model, traj.xy_m, v.slots[sel], targets_m[sel], rng)
        points = targets_m.copy()
        points[sel] = simulated_estimates(model, traj.xy_m, v.slots[sel], measured, targets_m[sel])
    return BatchVerdicts(v, times, points)
