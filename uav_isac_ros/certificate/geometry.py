"""Square cells against the sensing region D: outside, inside, or on the boundary with a cut.

A cell is the closed square ``|s - p|_inf <= r``. Against the union D of circles and simple
polygons (``regions.Region``) each cell is

* ``OUTSIDE``: it meets no part of D (dropped);
* ``INSIDE``: it lies in one part (the bound is taken over the whole cell);
* ``BOUNDARY``: anything else. When the cell meets the boundary of exactly one part, and for a
  polygon exactly one of its edges, the points of D in the cell lie in one half-plane
  ``a . s <= b`` (a disc lies in every supporting half-plane; a cell crossed by one edge and
  no vertex is split by that edge's line into an inside and an outside piece), and the bound is
  maximised over the cell cut by it, so maxima on the rim of D converge as fast as interior
  ones. Otherwise (a vertex, two parts, or an undecided test) the whole cell is kept.

Every test errs on the safe side: "outside" and "inside" need a clear margin, a cut is used
only when the edge surely crosses the cell, and the half-planes are shifted outward by a
relative 1e-9 (``regions.Polygon.contains`` counts points within 1e-9 of an edge as inside).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_isac_ros.model.regions import Circle, Polygon, Region

OUTSIDE, INSIDE, BOUNDARY = 0, 1, 2
_REL = 1e-9  # relative slack of every geometric test (in units of the region's extent)


@dataclass(frozen=True)
class Cut:
    """Per cell, the half-plane ``a . s <= b`` that holds every point of D in the cell
    (``active`` false: no cut, the whole cell)."""

    active: np.ndarray  # (C,) bool
    a: np.ndarray  # (C, 2)
    b: np.ndarray  # (C,)

    def subset(self, keep: np.ndarray) -> "Cut":
        return Cut(self.active[keep], self.a[keep], self.b[keep])


class RegionCells:
    """The parts of D as arrays, for classifying many cells at once."""

    def __init__(self, region: Region):
        self.region = region
        lo, hi = region.bounding_box()
        self.extent_m = float(np.max(hi - lo))
        self.scale_m = float(max(np.max(np.abs(lo)), np.max(np.abs(hi)), self.extent_m, 1.0))  # for rounding slack
        self.tol_m = _REL * self.scale_m
        self.circles = [(np.asarray(c.center_m, float), float(c.radius_m)) for c in region.parts if isinstance(c, Circle)]
        self.polygons = []
        for p in region.parts:
            if isinstance(p, Polygon):
                v = p.vertices
                if _signed_area(v) < 0.0:  # counter-clockwise: the inside is left of every edge
                    v = v[::-1]
                self.polygons.append(v)

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.region.bounding_box()

    def classify(self, centres_m: np.ndarray, half_m: float) -> tuple[np.ndarray, Cut]:
        """Kind of every cell (OUTSIDE / INSIDE / BOUNDARY) and its cut, for cells of half-width ``half_m``."""
        p = np.asarray(centres_m, float)
        c = p.shape[0]
        r = float(half_m) + self.tol_m
        inside = np.zeros(c, bool)
        meets = np.zeros(c, np.int64)  # parts whose boundary may meet the cell
        cut_a = np.zeros((c, 2))
        cut_b = np.full(c, np.inf)
        cut_ok = np.zeros(c, bool)  # the last part that may meet the cell gives a valid cut
        for centre, radius in self.circles:
            d = p - centre
            near = np.hypot(np.maximum(np.abs(d[:, 0]) - r, 0.0), np.maximum(np.abs(d[:, 1]) - r, 0.0))
            far = np.hypot(np.abs(d[:, 0]) + r, np.abs(d[:, 1]) + r)
            ins = far <= radius - self.tol_m
            out = near > radius + self.tol_m
            m = ~ins & ~out
            inside |= ins
            meets += m
            dist = np.hypot(d[:, 0], d[:, 1])
            n = np.where(dist[:, None] > 0.0, d / np.where(dist > 0.0, dist, 1.0)[:, None], np.array([1.0, 0.0]))
            norm = np.hypot(n[:, 0], n[:, 1])
            cut_a = np.where(m[:, None], n, cut_a)
            cut_b = np.where(m, n @ centre + radius * norm * (1.0 + 1e-12) + self.tol_m, cut_b)
            cut_ok = np.where(m, True, cut_ok)
        for v in self.polygons:
            a_pts, e = v, np.roll(v, -1, axis=0) - v  # edges a -> a + e, (E, 2)
            dist = _segment_distance(p, a_pts, e)  # (C, E)
            near = dist <= r * np.sqrt(2.0) * (1.0 + 1e-12) + self.tol_m  # may meet the cell
            k = near.sum(axis=1)
            centre_in = _even_odd(p, v)
            ins = (k == 0) & centre_in
            m = k > 0
            inside |= ins
            meets += m
            one = np.flatnonzero(k == 1)
            ok = np.zeros(c, bool)
            if one.size:
                j = np.argmax(near[one], axis=1)
                crosses = _segment_crosses_box(p[one], half_m, a_pts[j], e[j], self.tol_m)
                ok[one] = crosses
                # inside is left of a -> a + e: -cross(e, s - a) <= 0, i.e. (e_y, -e_x) . s <= e_y a_x - e_x a_y
                ev, av = e[j], a_pts[j]
                normal = np.column_stack((ev[:, 1], -ev[:, 0]))
                cut_a[one] = np.where((m[one] & crosses)[:, None], normal, cut_a[one])
                bb = ev[:, 1] * av[:, 0] - ev[:, 0] * av[:, 1] + self.tol_m * np.hypot(ev[:, 0], ev[:, 1])
                cut_b[one] = np.where(m[one] & crosses, bb, cut_b[one])
            cut_ok = np.where(m, ok, cut_ok)
        kind = np.where(inside, INSIDE, np.where(meets == 0, OUTSIDE, BOUNDARY))
        active = (kind == BOUNDARY) & (meets == 1) & cut_ok
        return kind, Cut(active, np.where(active[:, None], cut_a, 0.0), np.where(active, cut_b, np.inf))


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _even_odd(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Strictly-inside test by the even-odd rule (only used for cells far from every edge)."""
    a, b = v, np.roll(v, -1, axis=0)
    px, py = p[:, 0:1], p[:, 1:2]
    cond = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(cond & (px < x_cross), axis=1) % 2) == 1


def _segment_distance(p: np.ndarray, a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Distance from every point (C, 2) to every segment a + [0, 1] e (E, 2), shape (C, E)."""
    dx = p[:, None, 0] - a[None, :, 0]
    dy = p[:, None, 1] - a[None, :, 1]
    ee = (e * e).sum(1)
    t = np.clip((dx * e[:, 0] + dy * e[:, 1]) / ee, 0.0, 1.0)
    return np.hypot(dx - t * e[:, 0], dy - t * e[:, 1])


def _segment_crosses_box(p: np.ndarray, half_m: float, a: np.ndarray, e: np.ndarray, tol_m: float) -> np.ndarray:
    """Does the segment a + [0, 1] e (one per cell) surely cross the square |s - p|_inf <= half?

    Liang-Barsky clipping against the square shrunk by ``tol_m``: a clipped piece of positive
    length means the segment meets the cell's interior.
    """
    h = max(half_m - tol_m, 0.0)
    t0 = np.zeros(p.shape[0])
    t1 = np.ones(p.shape[0])
    ok = np.ones(p.shape[0], bool)
    for k in (0, 1):
        d = e[:, k]
        lo = p[:, k] - h - a[:, k]
        hi = p[:, k] + h - a[:, k]
        par = np.abs(d) <= 1e-300
        ok &= ~par | ((lo <= 0.0) & (hi >= 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = lo / d, hi / d
        enter = np.where(par, -np.inf, np.minimum(ta, tb))
        leave = np.where(par, np.inf, np.maximum(ta, tb))
        t0 = np.maximum(t0, enter)
        t1 = np.minimum(t1, leave)
    return ok & (t1 - t0 > 1e-12)
