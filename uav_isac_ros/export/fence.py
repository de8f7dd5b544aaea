"""An inclusion fence inside Omega (CONTRACT section 5): the geofence of a ``.plan``.

Omega (Lemma 1) is where every point of D is detected; it is convex, an intersection of discs.
The fence is the polygon through ``num_vertices`` points of Omega's boundary (ray casting from the
Chebyshev centre: counter-clockwise, inscribed, so inside Omega), each moved ``margin_m`` toward the
centre so that rounding the vertices to latitude and longitude cannot take them out. Every vertex is
then within the detection radius of every point of D; so is every point of the polygon (convexity).
"""
from __future__ import annotations

import numpy as np

from uav_isac_ros.model.omega import Omega

FENCE_VERTICES = 64
FENCE_MARGIN_M = 0.01  # 1 cm; 10 decimals of a degree are 1e-5 m


def inscribed_polygon_m(omega: Omega, num_vertices: int = FENCE_VERTICES, margin_m: float = FENCE_MARGIN_M) -> np.ndarray:
    """(n, 2) vertices, counter-clockwise, each at least ``margin_m`` inside every disc of Omega."""
    boundary = omega.boundary_polygon(num_vertices)
    if boundary.shape[0] == 0:
        raise ValueError("Omega is empty: no fence")
    c0, r0 = omega.chebyshev()
    d = boundary - c0
    dist = np.hypot(d[:, 0], d[:, 1])
    shrink = np.minimum(margin_m, 0.5 * r0) / dist
    return boundary - d * shrink[:, None]
