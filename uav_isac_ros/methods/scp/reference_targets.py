"""Reference target sets F of the seed (Section III-B): the randomized procedure and its random loops.

``paper_reference_targets``: random feasible trajectories (speed and Omega, not the CRB) are
tested at random points of D; a point is added to F when some trajectory that passes every
point of F fails at it. Rounds repeat with fresh samples until F stops growing. It gives a
representation "with sufficiently high probability", not a guarantee (the ``paper`` and
Taylor methods use it; ``scp`` and ``default`` take F from the exact check's witnesses).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from uav_isac_ros.model.crb import crb_m2
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.regions import Region


def random_trajectories(model: Model, omega: Omega, rng: np.random.Generator, count: int) -> np.ndarray:
    """Random closed trajectories that meet the speed limit and stay in Omega, (count, N, 2).

    Each is a randomly placed, rotated and phased ellipse with two random higher
    harmonics, shrunk toward a point of Omega until both constraints hold.
    """
    c0, r0 = omega.chebyshev()
    n = model.num_slots
    ang = 2.0 * np.pi * np.arange(n) / n
    out = np.empty((count, n, 2))
    for i in range(count):
        rr = r0 * np.sqrt(rng.uniform(0.0, 0.7))
        th = rng.uniform(0.0, 2.0 * np.pi)
        center = c0 + rr * np.array([np.cos(th), np.sin(th)])
        a, b = rng.uniform(0.05, 1.2, 2) * r0
        phase, rot = rng.uniform(0.0, 2.0 * np.pi, 2)
        direction = rng.choice([-1.0, 1.0])
        t = direction * ang + phase
        curve = np.column_stack((a * np.cos(t), b * np.sin(t)))
        for h in (2, 3):
            amp = rng.normal(0.0, 0.15 * r0, 2)
            curve += np.column_stack((amp[0] * np.cos(h * t + rng.uniform(0, 6.3)), amp[1] * np.sin(h * t + rng.uniform(0, 6.3))))
        rot_m = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
        q = curve @ rot_m.T
        step = model.step_lengths_m(q).max()
        lam = min(1.0, 0.999 * model.max_step_m / step) if step > 0 else 1.0
        lo, hi = 0.0, lam
        if not np.all(omega.contains(center + hi * q)):
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if np.all(omega.contains(center + mid * q)) else (lo, mid)
            hi = lo
        out[i] = center + hi * q
    return out


def paper_reference_targets(model: Model, region: Region, omega: Omega, rng: np.random.Generator, num_points: int = 200,
                            num_trajectories: int = 100, patience: int = 5, max_rounds: int = 60,
                            should_stop: Callable[[], bool] = lambda: False) -> np.ndarray:
    """F by the randomized procedure of Section III-B; (|F|, 2) in metres.

    Per round: fresh random points Gamma_l and trajectories Gamma_t; drop the
    trajectories that fail at a point of F; then, point by point, add s to F if a
    remaining trajectory fails at s (and drop those trajectories, which now fail
    at F). Stop when F has not grown for ``patience`` rounds.
    """
    xi = model.crb_max_m2
    f_pts = np.empty((0, 2))
    quiet = 0
    for _ in range(max_rounds):
        if should_stop():  # e.g. the plan's time limit: F as far as it got
            break
        pts = region.sample_uniform(num_points, rng)
        trajs = random_trajectories(model, omega, rng, num_trajectories)
        if f_pts.shape[0]:
            keep = np.array([np.all(crb_m2(model, q, f_pts) <= xi) for q in trajs])
            trajs = trajs[keep]
        grew = False
        if trajs.shape[0]:
            # fails[j, i]: trajectory j violates at point i for some start slot
            fails = np.stack([np.any(crb_m2(model, q, pts) > xi, axis=0) for q in trajs])
            alive = np.ones(trajs.shape[0], bool)
            for i in range(pts.shape[0]):
                hit = alive & fails[:, i]
                if np.any(hit):
                    f_pts = np.vstack((f_pts, pts[i]))
                    alive &= ~hit
                    grew = True
        quiet = 0 if grew else quiet + 1
        if quiet >= patience:
            break
    return f_pts
