"""The deployment region Omega of Lemma 1, exact, as discs.

Detection at every s in D and every slot needs ``|q - s| <= d0_bar`` for all s in D
(Section III-A), i.e. ``max_{s in D} |q - s| <= d0_bar``. The maximum over a
polygon is attained at a vertex of its convex hull, and over a circle (c, rho) it
is ``|q - c| + rho``. So (ERRATA 6; the paper's ``r0`` is d0_bar)::

    Omega = {q : |q - v| <= d0_bar for every hull vertex v of the polygons}
          ∩ {q : |q - c| <= d0_bar - rho for every circle (c, rho)}

an intersection of discs: convex, whether D is convex or not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from .regions import Region


@dataclass(frozen=True)
class Omega:
    """Intersection of the discs (centers_m[j], radii_m[j])."""

    centers_m: np.ndarray
    radii_m: np.ndarray

    @classmethod
    def of(cls, region: Region, detection_radius_m: float) -> "Omega":
        centers, radii = [], []
        verts = [p.vertices for p in region.polygons]
        if verts:
            pts = np.vstack(verts)
            hull = ConvexHull(pts)
            centers.append(pts[hull.vertices])
            radii.append(np.full(hull.vertices.size, detection_radius_m))
        for c in region.circles:
            centers.append(np.asarray(c.center_m)[None, :])
            radii.append(np.array([detection_radius_m - c.radius_m]))
        return cls(np.vstack(centers), np.concatenate(radii))

    def max_violation_m(self, xy_m: np.ndarray) -> np.ndarray:
        """max_j (|q - c_j| - r_j) per point: <= 0 inside Omega."""
        q = np.atleast_2d(np.asarray(xy_m, float))
        d = np.linalg.norm(q[:, None, :] - self.centers_m[None, :, :], axis=-1)
        return (d - self.radii_m).max(axis=1)

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        return self.max_violation_m(xy_m) <= 0.0

    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the largest disc inside Omega; radius < 0 means Omega is empty."""
        if self.centers_m.shape[0] == 1:
            return self.centers_m[0].copy(), float(self.radii_m[0])
        import cvxpy as cp  # here, not at module level: the sensing node uses Omega without the solver

        scale = float(max(np.max(np.abs(self.radii_m)), 1.0))
        c = cp.Variable(2)
        r = cp.Variable()
        rep = np.ones((self.centers_m.shape[0], 1)) @ cp.reshape(c, (1, 2), order="C")
        cons = [cp.norm(rep - self.centers_m / scale, 2, axis=1) + r <= self.radii_m / scale]
        prob = cp.Problem(cp.Maximize(r), cons)
        prob.solve(solver=cp.CLARABEL)
        if c.value is None:
            raise RuntimeError(f"Chebyshev centre of Omega: solver status {prob.status}")
        return np.asarray(c.value) * scale, float(r.value) * scale

    def boundary_polygon(self, num_points: int = 180) -> np.ndarray:
        """Points on the boundary of Omega by ray casting from its Chebyshev centre, (n, 2)."""
        c0, r0 = self.chebyshev()
        if r0 < 0:
            return np.empty((0, 2))
        ang = np.linspace(0.0, 2.0 * np.pi, num_points, endpoint=False)
        u = np.column_stack((np.cos(ang), np.sin(ang)))
        p = c0 - self.centers_m  # (J, 2)
        b = u @ p.T  # (n, J): u . (c0 - c_j)
        cc = (p**2).sum(1) - self.radii_m**2  # (J,)
        lam = -b + np.sqrt(np.maximum(b**2 - cc, 0.0))
        return c0 + u * lam.min(axis=1, keepdims=True)

    def cvxpy_constraint(self, x, y, unit_m: float, margin: float = 0.0):
        """q_n in Omega for every slot, vectorized over (slot, disc), in scaled units.

        ``margin`` shrinks every disc by that fraction of its radius, so that the
        solver's tolerance cannot leave the exact check outside Omega.
        """
        import cvxpy as cp

        n, j = x.shape[0], self.radii_m.size
        nn = np.repeat(np.arange(n), j)
        jj = np.tile(np.arange(j), n)
        c = self.centers_m / unit_m
        dx = x[nn] - c[jj, 0]
        dy = y[nn] - c[jj, 1]
        return cp.norm(cp.vstack([dx, dy]), 2, axis=0) <= (self.radii_m[jj] / unit_m) * (1.0 - margin)
