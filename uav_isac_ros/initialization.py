"""Algorithm 1, step a: an initial circular trajectory inside Omega.

The circle is centred at the Chebyshev centre of Omega (the centre of the largest
disc inside it). Its radius is chosen among fractions of the largest radius that
both Omega and the speed limit allow (a regular N-gon of radius r has chord
``2*r*sin(pi/N)``): the best max-min throughput among circles that meet the CRB
over the whole region, or else the smallest whole-region CRB, so that the
feasibility phase starts as close to feasible as a circle can.
"""
from __future__ import annotations

import math

import numpy as np

from .context import PlanContext

RADIUS_FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)


def circle(center_m: np.ndarray, radius_m: float, num_slots: int) -> np.ndarray:
    ang = 2.0 * np.pi * np.arange(num_slots) / num_slots
    return np.asarray(center_m) + radius_m * np.column_stack((np.cos(ang), np.sin(ang)))


def initial_circle(ctx: PlanContext) -> np.ndarray:
    """The initial trajectory (N, 2) in metres; Omega must be non-empty."""
    model = ctx.model
    c0, r_omega = ctx.omega.chebyshev()
    r_speed = model.max_step_m / (2.0 * math.sin(math.pi / model.num_slots))
    r_max = max(0.0, min(r_omega, r_speed)) * (1.0 - 1e-3)
    best, best_key = None, None
    for frac in RADIUS_FRACTIONS:
        xy = circle(c0, frac * r_max, model.num_slots)
        chk = ctx.check(xy)
        if not (chk.speed_ok and chk.detection_ok):
            continue
        feasible = chk.crb_ok
        score = ctx.iterate(xy, None, optimal_schedule=True, check=chk).min_throughput if feasible else -chk.worst.max_crb_m2
        key = (feasible, score)
        if best_key is None or key > best_key:
            best, best_key = xy, key
    if best is None:  # a single point at the centre is always inside Omega and within the speed limit
        best = circle(c0, 0.0, model.num_slots)
    return best
