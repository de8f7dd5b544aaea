"""The spline's limits as linear maps of the poses, and the shrink that makes a loop meet them (CONTRACT section 6).

With ``max_acceleration_mps2`` the commanded trajectory is the periodic cubic spline through the poses
(``model/commanded.py``). Its pose velocities ``v = V q``, the middle control points of every segment's
hodograph ``c1 = H q`` and its pose accelerations ``M = A q`` are linear in the poses q (per axis), and

    |v_n| <= V, |c1_n| <= V  for every n  =>  |p'(t)| <= V at every t (convex hull of the Bezier points),
    |M_n| <= A               for every n  <=> |p''(t)| <= A at every t (p'' is linear on a segment),

convex (second-order-cone) constraints of a plan. ``spline_rows_matrix`` stacks the three maps at
delta = 1: at slot length delta they are ``G[:2N] q / delta`` and ``G[2N:] q / delta^2``.

Every row of the three maps sums to zero (a translated loop has the same spline derivatives), so a
loop shrunk by ``lam`` about any point has its velocities and accelerations times ``lam``:
``motion_scale`` is the largest ``lam <= 1`` that meets both limits, in closed form.
"""
from __future__ import annotations

import functools

import numpy as np

from uav_isac_ros.model.commanded import (CommandedTrajectory, hodograph_middle_matrix,
                                          spline_acceleration_matrix, spline_velocity_matrix)

SHRINK = 0.999  # a start shrunk onto the limits keeps this margin inside them


@functools.lru_cache(maxsize=64)
def spline_rows_matrix(num_slots: int) -> np.ndarray:
    """G (3N, N): pose velocities, middle hodograph control points and pose accelerations per axis at delta = 1
    (built once per N, read-only)."""
    n = int(num_slots)
    out = np.vstack((spline_velocity_matrix(n, 1.0), hodograph_middle_matrix(n, 1.0), spline_acceleration_matrix(n, 1.0)))
    out.flags.writeable = False
    return out


def motion_scale(xy_m: np.ndarray, slot_s: float, max_speed_mps: float, max_acceleration_mps2: float) -> float:
    """The largest factor <= 1 by which ``xy_m`` shrunk about any point has its spline within ``SHRINK`` of the
    speed and acceleration limits (the proven bounds of ``CommandedTrajectory``; 1 if they hold already)."""
    traj = CommandedTrajectory.spline(xy_m, slot_s)
    # the bounds are widened by commanded.BOUND_SAFETY already (``CommandedTrajectory``): not once more
    speed, accel = traj.max_speed_bound_mps, traj.max_acceleration_bound_mps2
    lam = 1.0
    if speed > 0.0:
        lam = min(lam, SHRINK * max_speed_mps / speed)
    if accel > 0.0:
        lam = min(lam, SHRINK * max_acceleration_mps2 / accel)
    return float(lam)


def fit_motion(model, xy_m: np.ndarray, anchor_m: np.ndarray) -> np.ndarray:
    """``xy_m`` shrunk about ``anchor_m`` until its spline meets the model's limits; unchanged for a linear model
    (no ``max_acceleration_mps2``) or a loop that meets them. Shrinking about a point of a convex Omega that
    holds the loop keeps it in Omega, and it shortens every step."""
    xy = np.asarray(xy_m, float)
    if not model.spline:
        return xy
    lam = motion_scale(xy, model.slot_s, model.max_speed_mps, model.max_acceleration_mps2)
    if lam >= 1.0:
        return xy
    anchor = np.asarray(anchor_m, float).reshape(1, 2)
    return anchor + lam * (xy - anchor)
