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
from .schedule import best_schedule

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
    best, best_key = circle(c0, 0.0, model.num_slots), None  # a point at the centre: inside Omega, within the speed limit
    for frac in RADIUS_FRACTIONS:
        xy = circle(c0, frac * r_max, model.num_slots)
        # rank on the grid CRB (no refinement); the feasibility phase checks the chosen circle exactly
        grid_max = ctx.audit.worst(model, xy, refine_above_m2=np.inf).max_crb_m2
        feasible = grid_max <= 0.99 * model.crb_max_m2
        score = best_schedule(ctx.slot_rates(xy))[1] if feasible else -grid_max
        if best_key is None or (feasible, score) > best_key:
            best, best_key = xy, (feasible, score)
    return best
