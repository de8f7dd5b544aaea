"""Initial loops for the NLP: where the local method starts decides which local optimum it finds.

Every start is a closed loop of N poses inside Omega within the speed limit (the CRB need not
hold: the exchange restores it). None depends on how the region or the users are described
(vertex order, orientation, first vertex): each is built from Omega's Chebyshev centre and
radius, the users' positions as a set, and the speed limit.

* ``circle``: the largest circle about the Chebyshev centre that the speed limit and Omega allow
  (Algorithm 1, step a, of the seed);
* ``tour``: the users' positions projected onto Omega, visited in angle order about their
  centroid, resampled at equal arc length, shrunk toward the Chebyshev centre until the loop
  fits the speed limit and Omega;
* ``star``: the star polygon that jumps two vertices of an N-gon per slot (more angular
  diversity per window than a circle, for strict CRB limits).

With a fixed start (a continuous plan switch) each loop is translated, then shrunk about the
fixed start, so that its first pose is the fixed start. With ``max_acceleration_mps2`` each loop is
then shrunk (about the Chebyshev centre, or the fixed start) until its spline meets the speed and
acceleration limits (``model.spline_limits.fit_motion``; a linear model's starts are unchanged).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.shapes import regular_loop
from uav_isac_ros.model.spline_limits import fit_motion

SHRINK = 0.999  # margin inside the speed limit
ZIGZAG = 0.2  # amplitude of the tour's zigzag, a fraction of the longest step delta*V


def _fit(model: Model, omega: Omega, loop: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """Shrink ``loop`` about ``anchor`` (in Omega) until it meets the speed limit and stays in Omega."""
    step = model.step_lengths_m(loop).max()
    lam = min(1.0, SHRINK * model.max_step_m / step) if step > 0 else 1.0
    q = anchor + lam * (loop - anchor)
    if np.all(omega.contains(q)):
        return q
    lo, hi = 0.0, 1.0  # Omega is convex and contains the anchor: bisect on the shrink factor
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.all(omega.contains(anchor + mid * (q - anchor))) else (lo, mid)
    return anchor + lo * (q - anchor)


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    """n points at equal arc length along the closed polygon through ``points``."""
    closed = np.vstack((points, points[:1]))
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    if seg.sum() <= 0:
        return np.repeat(points[:1], n, axis=0)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    t = np.arange(n) * s[-1] / n
    return np.column_stack((np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])))


def user_tour(model: Model, omega: Omega, users_m: np.ndarray) -> np.ndarray:
    """The loop through the users' projections onto Omega (angle order about their centroid)."""
    c0, _ = omega.chebyshev()
    users = np.asarray(users_m, float)
    proj = np.array([_project_into(omega, u, c0) for u in users])
    centroid = proj.mean(axis=0)
    ang = np.arctan2(proj[:, 1] - centroid[1], proj[:, 0] - centroid[0])
    order = np.lexsort((np.linalg.norm(proj - centroid, axis=1), ang))
    pts = proj[order]
    if pts.shape[0] == 1:  # one user: a circle about it (half the largest the speed limit allows), fitted into Omega
        loop = regular_loop(pts[0], 0.5 * model.max_step_m / (2.0 * math.sin(math.pi / model.num_slots)), model.num_slots)
        return _fit(model, omega, loop, pts[0])
    loop = _zigzag(_resample(pts, model.num_slots), ZIGZAG * model.max_step_m)
    return _fit(model, omega, loop, c0)


def _zigzag(loop: np.ndarray, amplitude_m: float) -> np.ndarray:
    """Alternate poses moved across the path: a straight tour leg would put L collinear echoes in a
    window, whose FIM is singular on their line (an infinite CRB where that line crosses D)."""
    n = loop.shape[0]
    d = np.roll(loop, -1, axis=0) - np.roll(loop, 1, axis=0)
    normal = np.column_stack((-d[:, 1], d[:, 0])) / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return loop + amplitude_m * sign[:, None] * normal


def _project_into(omega: Omega, p: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The point of the segment [inside, p] farthest toward p that lies in Omega."""
    if omega.contains(p)[0]:
        return np.asarray(p, float)
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if omega.contains(inside + mid * (p - inside))[0] else (lo, mid)
    return inside + lo * (p - inside)


def circle_start(model: Model, omega: Omega) -> np.ndarray:
    c0, r0 = omega.chebyshev()
    r_speed = model.max_step_m / (2.0 * math.sin(math.pi / model.num_slots))
    return regular_loop(c0, SHRINK * max(0.0, min(r0, r_speed)), model.num_slots)


def star_start(model: Model, omega: Omega, step: int = 2) -> Optional[np.ndarray]:
    if model.num_slots < 5:
        return None
    c0, r0 = omega.chebyshev()
    r_speed = model.max_step_m / (2.0 * math.sin(math.pi * step / model.num_slots))
    return regular_loop(c0, SHRINK * max(0.0, min(r0, r_speed)), model.num_slots, step)


def pin(model: Model, omega: Omega, loop: np.ndarray, fixed_start_m: np.ndarray) -> np.ndarray:
    """The loop moved so that its first pose is the fixed start, shrunk about it into Omega."""
    q = loop - loop[0] + fixed_start_m
    q = _fit(model, omega, q, np.asarray(fixed_start_m, float))
    q[0] = fixed_start_m
    return q


def starts(model: Model, omega: Omega, users_m: np.ndarray, warm_m: Optional[np.ndarray] = None,
           fixed_start_m: Optional[np.ndarray] = None) -> list[tuple[str, np.ndarray]]:
    """The named starts, the warm start first (when given)."""
    out: list[tuple[str, np.ndarray]] = []
    if warm_m is not None:
        out.append(("warm", np.asarray(warm_m, float)))
    out.append(("tour", user_tour(model, omega, users_m)))
    star = star_start(model, omega)
    out.append(("star", star) if star is not None else ("circle", circle_start(model, omega)))
    if fixed_start_m is not None:
        out = [(name, q if name == "warm" else pin(model, omega, q, fixed_start_m)) for name, q in out]
    anchor = omega.chebyshev()[0] if fixed_start_m is None else np.asarray(fixed_start_m, float)
    return [(name, q if name == "warm" else fit_motion(model, q, anchor)) for name, q in out]
