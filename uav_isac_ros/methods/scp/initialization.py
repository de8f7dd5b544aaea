"""Algorithm 1, step a: an initial trajectory inside Omega.

Candidates are regular loops centred at the Chebyshev centre of Omega (the
centre of the largest disc inside it): the circle (the seed's choice) and, only
if no circle meets the CRB over the whole region, the star polygons that jump
``k`` vertices of an N-gon per slot (k = 2 .. N/2; with gcd(k, N) > 1 the loop
visits N/gcd points gcd times). Consecutive echoes from far-apart positions give
the L-slot windows more angular diversity than a circle can, so a star polygon
can meet a CRB limit that no circle meets. Each radius is a fraction of the
largest that Omega and the speed limit allow (chord ``2*r*sin(pi*k/N) <= delta*V``).
With a fixed start (a continuous plan switch), every loop is placed so that its
first pose is that point, centred toward the Chebyshev centre; loops that leave
Omega are skipped (the smallest ones shrink onto the fixed start, which is in
Omega). With ``max_acceleration_mps2`` every loop is shrunk until its spline meets the speed and
acceleration limits (``model.spline_limits.fit_motion``). The pick: the best max-min throughput (exact LP schedule) among candidates whose
grid CRB meets the limit, else the smallest grid CRB, so that the feasibility
phase starts as close to feasible as such a loop can. This step always completes
(at most 10 * N/2 grid audits, no solver) unless its caller's ``should_stop`` says stop (the plan's
deadline, issue 24): then the best loop seen so far is returned; with ``largest_feasible`` (a quick search) each
k stops at its largest feasible radius (the loops are tried circle first, then the
star polygons by k ascending, where the best ones lie on the scale scenarios: k = 3 to 5 of 50).
"""
from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.model.crb import crb_m2
from uav_isac_ros.model.shapes import circle, loop_through, regular_loop
from uav_isac_ros.model.spline_limits import fit_motion
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.model.schedule import best_schedule

RADIUS_FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)
QUICK_PATIENCE = 3  # a quick search (``largest_feasible``) stops after this many k in a row that gave no better loop
# (the value falls with k beyond its best: k = 4 of 50 on 100 slots, xi 2.5)
SCREEN_STRIDE = 25  # the screen: every this many of the audit's grid samples (a part of the grid: a loop whose CRB
# exceeds the limit there exceeds it on the grid, so the screen only skips loops the grid would call infeasible)


def _best(ctx: PlanContext, steps, should_stop: Optional[Callable[[], bool]] = None,
          largest_feasible: bool = False) -> tuple[np.ndarray, tuple[bool, float]]:
    model = ctx.model
    c0, r_omega = ctx.omega.chebyshev()
    pin = ctx.fixed_start_m
    # the centre (or the fixed start): in Omega, within the speed limit
    best, best_key = circle(c0 if pin is None else pin, 0.0, model.num_slots), (False, -np.inf)
    screen_m = ctx.audit.samples_m[::SCREEN_STRIDE]
    behind, last_best = 0, -np.inf  # a quick search: the k in a row that did not raise the best value
    for k in steps:
        r_max = max(0.0, min(r_omega, model.max_step_m / (2.0 * math.sin(math.pi * k / model.num_slots)))) * (1.0 - 1e-3)
        for frac in RADIUS_FRACTIONS:
            if should_stop is not None and should_stop():
                return best, best_key
            if pin is None:
                xy = regular_loop(c0, frac * r_max, model.num_slots, k)
            else:
                xy = loop_through(pin, c0, frac * r_max, model.num_slots, k)
                if not np.all(ctx.omega.contains(xy[1:])):
                    continue
            xy = fit_motion(model, xy, c0 if pin is None else pin)  # the spline's limits (unchanged when linear)
            if (largest_feasible or best_key[0]) and crb_m2(model, xy, screen_m).max() > 0.99 * model.crb_max_m2:
                continue  # infeasible on part of the grid: once a feasible loop is known its key cannot win (issue 24)
            # rank on the grid CRB (no refinement); the feasibility phase checks the chosen loop exactly
            grid_max = ctx.audit.worst(model, xy, refine_above_m2=np.inf).max_crb_m2
            feasible = grid_max <= 0.99 * model.crb_max_m2
            key = (feasible, best_schedule(ctx.slot_rates(xy))[1] if feasible else -grid_max)
            if key > best_key:
                best, best_key = xy, key
            if feasible and largest_feasible:  # a quick search: the largest feasible radius of this k
                break  # (the throughput grows with the radius on the scale scenarios), then the next k
        if largest_feasible and best_key[0]:  # a quick search ends after QUICK_PATIENCE k in a row below the best
            behind = 0 if best_key[1] > last_best else behind + 1
            last_best = best_key[1]
            if behind >= QUICK_PATIENCE:
                break
    return best, best_key


def initial_trajectory(ctx: PlanContext, should_stop: Optional[Callable[[], bool]] = None,
                       largest_feasible: bool = False) -> np.ndarray:
    """The initial trajectory (N, 2) in metres; Omega must be non-empty. ``should_stop``: polled before every
    loop; once True, the best loop so far is returned. ``largest_feasible``: each k stops at its first (largest)
    feasible radius (the throughput grows with the radius on the scale scenarios: about half the audits), and the
    star polygons stop after ``QUICK_PATIENCE`` k in a row that gave no better loop."""
    best, key = _best(ctx, (1,), should_stop, largest_feasible)
    if key[0] or ctx.model.num_slots < 4:
        return best
    star, star_key = _best(ctx, range(2, ctx.model.num_slots // 2 + 1), should_stop, largest_feasible)
    return star if star_key > key else best
