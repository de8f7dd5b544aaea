"""The deployment region Omega of Lemma 1, exact, as discs.

Detection at every s in D and every slot needs ``|q - s| <= d0_bar`` for all s in D
(Section III-A), i.e. ``max_{s in D} |q - s| <= d0_bar``. The maximum over a
polygon is attained at a vertex of its convex hull, and over a circle (c, rho) it
is ``|q - c| + rho``. So (ERRATA 6; the paper's ``r0`` is d0_bar)::

    Omega = {q : |q - v| <= d0_bar for every hull vertex v of the polygons}
          ∩ {q : |q - c| <= d0_bar - rho for every circle (c, rho)}

an intersection of discs: convex, whether D is convex or not.

Most of those discs usually do not shape Omega: a disc that contains the
intersection of the others is redundant. ``Omega.of`` keeps only the discs that
contribute an arc of positive length to the boundary of Omega (``essential_discs``),
which is exactly the same set; the solver then gets a few discs instead of one per
hull vertex (a 1000-vertex polygon has hundreds).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import numpy as np

from uav_isac_ros.model.regions import Region


@dataclass(frozen=True)
class Omega:
    """Intersection of the discs (centers_m[j], radii_m[j])."""

    centers_m: np.ndarray
    radii_m: np.ndarray

    @classmethod
    def of(cls, region: Region, detection_radius_m: float, prune: bool = True) -> "Omega":
        """Omega of Lemma 1 for the region; with ``prune`` only its essential discs (the same set)."""
        centers, radii = [], []
        verts = [p.vertices for p in region.polygons]
        if verts:
            from scipy.spatial import ConvexHull  # here: only polygons need it, and scipy.spatial is slow to import

            pts = np.vstack(verts)
            hull = ConvexHull(pts)
            centers.append(pts[hull.vertices])
            radii.append(np.full(hull.vertices.size, detection_radius_m))
        for c in region.circles:
            centers.append(np.asarray(c.center_m)[None, :])
            radii.append(np.array([detection_radius_m - c.radius_m]))
        centers_m, radii_m = np.vstack(centers), np.concatenate(radii)
        if prune:
            keep = essential_discs(centers_m, radii_m)
            centers_m, radii_m = centers_m[keep], radii_m[keep]
        return cls(centers_m, radii_m)

    def max_violation_m(self, xy_m: np.ndarray) -> np.ndarray:
        """max_j (|q - c_j| - r_j) per point: <= 0 inside Omega."""
        q = np.atleast_2d(np.asarray(xy_m, float))
        d = np.linalg.norm(q[:, None, :] - self.centers_m[None, :, :], axis=-1)
        return (d - self.radii_m).max(axis=1)

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        return self.max_violation_m(xy_m) <= 0.0

    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the largest disc inside Omega; radius < 0 means Omega is empty.
        Solved once per Omega (the starts, the initial loop and the node all ask)."""
        c, r = self._chebyshev
        return c.copy(), r

    @cached_property
    def _chebyshev(self) -> tuple[np.ndarray, float]:
        if self.centers_m.shape[0] == 1:
            return self.centers_m[0].copy(), float(self.radii_m[0])
        found = self._chebyshev_slsqp()
        return found if found is not None else self._chebyshev_conic()

    def _chebyshev_slsqp(self) -> Optional[tuple[np.ndarray, float]]:
        """max r s.t. |c - c_j| + r <= R_j (a smooth convex program in 3 variables), by SLSQP from the
        centres' mean; None unless it converged and its point checks out, then the conic program decides."""
        from scipy.optimize import minimize

        scale = float(max(np.max(np.abs(self.radii_m)), 1.0))
        centers, radii = self.centers_m / scale, self.radii_m / scale
        start = centers.mean(axis=0)
        r0 = float(np.min(radii - np.linalg.norm(centers - start, axis=1)))

        def slack(z):
            return radii - np.sqrt(((centers - z[:2]) ** 2).sum(axis=1) + 1e-30) - z[2]

        def slack_jac(z):
            d = z[:2] - centers
            norm = np.sqrt((d**2).sum(axis=1) + 1e-30)
            return np.column_stack((-d / norm[:, None], -np.ones(len(radii))))

        best = None
        z0 = np.array([*start, r0])
        for ftol in (1e-12, 1e-14):  # a second pass from the first one's point polishes its last digits
            res = minimize(lambda z: -z[2], z0, jac=lambda z: np.array([0.0, 0.0, -1.0]),
                           constraints=[{"type": "ineq", "fun": slack, "jac": slack_jac}], method="SLSQP",
                           options={"maxiter": 200, "ftol": ftol})
            if not res.success or not np.all(np.isfinite(res.x)):
                break
            c = res.x[:2]
            r = float(np.min(radii - np.linalg.norm(centers - c, axis=1)))  # the radius the point really has
            if best is None or r > best[1]:
                best = (c, r)
            z0 = np.array([*c, r])
        if best is None:
            return None
        return best[0] * scale, best[1] * scale

    def _chebyshev_conic(self) -> tuple[np.ndarray, float]:
        """The same program as a second-order cone program (CVXPY, Clarabel): the fallback."""
        import cvxpy as cp  # here, not at module level: only when SLSQP did not converge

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


ARC_EPS_RAD = 1e-9  # angular slack: a disc whose arc on the boundary is within this of existing is kept


def essential_discs(centers_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Indices of the discs that shape the intersection of the discs (centers_m[j], radii_m[j]).

    Disc i is kept when an arc of its circle of positive length lies in every other disc: that
    arc is then part of the boundary of the intersection. The others are dropped; the kept
    discs have exactly the same intersection (a point in the intersection of the kept discs
    but outside the full one would need a dropped disc on a piece of boundary of positive
    length). Per circle i, the arc inside disc j is ``cos(theta - phi_ij) >= kappa_ij``; the
    complements of those arcs (shrunk by ``ARC_EPS_RAD`` at each end, so that in doubt a disc
    is kept) are swept in angle order, and i is dropped when they cover the whole circle.

    Everything is kept when the intersection is empty, a single point, or a disc has radius
    <= 0 (nothing to prune; the planner reports such an Omega as infeasible), and when
    there are duplicate discs only one copy of each is considered.
    """
    c = np.asarray(centers_m, float).reshape(-1, 2)
    r = np.asarray(radii_m, float).ravel()
    every = np.arange(r.size)
    if r.size <= 2 or np.any(r <= 0.0) or not np.all(np.isfinite(c)) or not np.all(np.isfinite(r)):
        return every
    _, first = np.unique(np.column_stack((c, r)), axis=0, return_index=True)
    first = np.sort(first)
    gaps = _free_arc(c[first], r[first])
    if not np.any(gaps > 4.0 * ARC_EPS_RAD):  # no arc of positive length: empty or a single point
        return every
    return first[gaps > 0.0]


def _free_arc(c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Per circle i, the longest arc of circle i inside every other disc, radians (<= 0: none),
    with the other discs' complement arcs shrunk by ``ARC_EPS_RAD`` at each end."""
    two_pi = 2.0 * np.pi
    out = np.empty(r.size)
    chunk = max(1, 2_000_000 // (4 * r.size))
    for lo in range(0, r.size, chunk):
        i = np.arange(lo, min(lo + chunk, r.size))
        d_vec = c[None, :, :] - c[i, None, :]  # (m, J, 2)
        d = np.hypot(d_vec[..., 0], d_vec[..., 1])
        phi = np.arctan2(d_vec[..., 1], d_vec[..., 0])
        ri, rj = r[i, None], r[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = (ri**2 + d**2 - rj**2) / (2.0 * ri * d)
        # half-width of the arc of circle i inside disc j: pi (whole circle) ... 0; -1 marks "none"
        alpha = np.where(d == 0.0, np.where(ri <= rj, np.pi, -1.0),
                         np.where(kappa <= -1.0, np.pi, np.where(kappa > 1.0, -1.0, np.arccos(np.clip(kappa, -1.0, 1.0)))))
        alpha[np.arange(i.size), i] = np.pi  # a circle is inside its own disc
        # complement arc of disc j on circle i: from phi + alpha to phi + 2 pi - alpha, shrunk by eps
        start = np.mod(phi + np.maximum(alpha, 0.0) + ARC_EPS_RAD, two_pi)
        length = np.where(alpha < 0.0, np.inf, two_pi - 2.0 * alpha - 2.0 * ARC_EPS_RAD)
        covered_all = np.any(np.isinf(length), axis=1)
        length = np.where(np.isinf(length), 0.0, np.maximum(length, 0.0))
        end = start + length
        # split the arcs that wrap past 2 pi into [start, 2 pi) and [0, end - 2 pi)
        wrap = end > two_pi
        starts = np.concatenate((start, np.where(wrap, 0.0, start)), axis=1)
        ends = np.concatenate((np.minimum(end, two_pi), np.where(wrap, end - two_pi, start)), axis=1)
        order = np.argsort(starts, axis=1, kind="stable")
        starts = np.take_along_axis(starts, order, axis=1)
        ends = np.take_along_axis(ends, order, axis=1)
        reach = np.maximum.accumulate(ends, axis=1)
        inner = starts[:, 1:] - reach[:, :-1]
        gap = np.maximum(np.max(inner, axis=1), starts[:, 0] + (two_pi - reach[:, -1]))  # the wrap-around gap
        gap = np.where(np.all(length == 0.0, axis=1), two_pi, gap)
        out[i] = np.where(covered_all, -1.0, gap)
    return out
