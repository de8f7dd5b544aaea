"""Sensing regions: circles, simple polygons and their union D (Section II-B).

D is the set of ground points at which detection and localization must be
guaranteed. It may be non-convex and disconnected. This module validates the
parts, tests membership, samples D (uniformly, or densely with its boundary for
the worst-case CRB search) and projects points back onto D. Omega only needs
the *extreme* points of D, which ``deployment.py`` takes from ``Circle`` and
``Polygon`` directly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np


@dataclass(frozen=True)
class Circle:
    """A closed disc ``|s - center| <= radius``, metres."""

    center_m: tuple[float, float]
    radius_m: float

    def __post_init__(self) -> None:
        c = np.asarray(self.center_m, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"circle center must be two finite numbers [x, y], got {self.center_m!r}")
        if not np.isfinite(self.radius_m) or self.radius_m <= 0.0:
            raise ValueError(f"circle radius must be a finite number > 0, got {self.radius_m!r}")
        object.__setattr__(self, "center_m", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius_m", float(self.radius_m))

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        d = np.asarray(points_m, dtype=float) - np.asarray(self.center_m)
        return np.einsum("...i,...i->...", d, d) <= self.radius_m**2 * (1.0 + 1e-12)

    def boundary(self, spacing_m: float) -> np.ndarray:
        n = max(16, int(np.ceil(2.0 * np.pi * self.radius_m / spacing_m)))
        ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        return np.asarray(self.center_m) + self.radius_m * np.column_stack((np.cos(ang), np.sin(ang)))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        c = np.asarray(self.center_m)
        d = np.asarray(points_m, dtype=float) - c
        r = np.linalg.norm(d, axis=-1, keepdims=True)
        scale = np.where(r > self.radius_m, self.radius_m / np.maximum(r, 1e-300), 1.0)
        return c + d * scale

    def circumscribed_polygon(self, num_vertices: int = 32) -> "Polygon":
        """Regular polygon whose inscribed circle is this disc (it contains the disc).

        Used where only polygons can be expressed (ROS messages): the polygon
        is a superset of the disc, so a guarantee over it is a guarantee over the disc.
        """
        r_out = self.radius_m / np.cos(np.pi / num_vertices)
        ang = np.linspace(0.0, 2.0 * np.pi, num_vertices, endpoint=False)
        v = np.asarray(self.center_m) + r_out * np.column_stack((np.cos(ang), np.sin(ang)))
        return Polygon(tuple(map(tuple, v)))


def _segments_intersect(p1, p2, q1, q2) -> bool:
    """Closed-segment intersection test (touching counts)."""

    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        scale = max(1.0, abs(b[0] - a[0]) + abs(b[1] - a[1])) * max(1.0, abs(c[0] - a[0]) + abs(c[1] - a[1]))
        return 0 if abs(v) <= 1e-12 * scale else (1 if v > 0 else -1)

    def on_seg(a, b, c):
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on_seg(p1, p2, q1)) or (o2 == 0 and on_seg(p1, p2, q2)) or (
        o3 == 0 and on_seg(q1, q2, p1)) or (o4 == 0 and on_seg(q1, q2, p2))


def validate_polygon(vertices_m: Sequence[Sequence[float]]) -> np.ndarray:
    """Return the vertices as an (n, 2) array, or raise ``ValueError`` saying what is wrong.

    A valid polygon has at least 3 finite vertices, no repeated consecutive vertex,
    non-zero area and no two non-adjacent edges that touch (a simple polygon).
    """
    try:
        v = np.asarray(vertices_m, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"polygon must be a list of [x, y] vertices, got {vertices_m!r}") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"polygon must be a list of [x, y] vertices, got {vertices_m!r}")
    if v.shape[0] < 3:
        raise ValueError(f"polygon needs at least 3 vertices, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ValueError("polygon vertices must be finite numbers")
    n = v.shape[0]
    edges = np.roll(v, -1, axis=0) - v
    if np.any(np.linalg.norm(edges, axis=1) == 0.0):
        raise ValueError("polygon has a repeated consecutive vertex")
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # adjacent edges share a vertex
            if _segments_intersect(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                raise ValueError(f"polygon is self-intersecting (edges {i} and {j} cross)")
    extent = float(np.max(np.ptp(v, axis=0)))
    if abs(polygon_area(v)) <= 1e-9 * extent**2:
        raise ValueError("polygon is degenerate (zero area)")
    return v


def polygon_area(vertices_m: np.ndarray) -> float:
    """Signed shoelace area (positive for counter-clockwise vertices)."""
    x, y = vertices_m[:, 0], vertices_m[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@dataclass(frozen=True)
class Polygon:
    """A simple (non-self-intersecting) polygon, convex or not, metres."""

    vertices_m: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        v = validate_polygon(self.vertices_m)
        object.__setattr__(self, "vertices_m", tuple((float(a), float(b)) for a, b in v))

    @property
    def vertices(self) -> np.ndarray:
        return np.asarray(self.vertices_m, dtype=float)

    def _even_odd(self, flat: np.ndarray) -> np.ndarray:
        """Strictly-inside test by the even-odd rule for (P, 2) points (edges undecided)."""
        v = self.vertices
        a, b = v, np.roll(v, -1, axis=0)
        px, py = flat[:, 0:1], flat[:, 1:2]
        cond = (a[:, 1] > py) != (b[:, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        return (np.count_nonzero(cond & (px < x_cross), axis=1) % 2) == 1

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """Even-odd rule, vectorized over points; points on an edge count as inside."""
        p = np.asarray(points_m, dtype=float)
        flat = p.reshape(-1, 2)
        inside = self._even_odd(flat)
        v = self.vertices
        tol = 1e-9 * max(1.0, float(np.max(np.abs(v))))
        # only points the even-odd rule puts outside, within the bounding box, can still lie on an edge
        near = ~inside & np.all((flat >= v.min(0) - tol) & (flat <= v.max(0) + tol), axis=1)
        rest = np.flatnonzero(near)
        if rest.size:
            inside[rest] = _distance_to_segments(flat[rest], v, np.roll(v, -1, axis=0)).min(axis=1) <= tol
        return inside.reshape(p.shape[:-1])

    def boundary(self, spacing_m: float) -> np.ndarray:
        v = self.vertices
        pts = []
        for a, b in zip(v, np.roll(v, -1, axis=0)):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing_m)))
            t = np.arange(n)[:, None] / n
            pts.append(a + t * (b - a))
        return np.vstack(pts)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Nearest point of the polygon: inside points unchanged, others to their nearest edge point."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        out = p.copy()
        rest = np.flatnonzero(~self._even_odd(p))
        if rest.size:
            v = self.vertices
            a, ab = v, np.roll(v, -1, axis=0) - v
            q = p[rest]
            t = np.clip(((q[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
            foot = a + t[..., None] * ab
            d2 = ((q[:, None, :] - foot) ** 2).sum(-1)
            out[rest] = foot[np.arange(rest.size), np.argmin(d2, axis=1)]
        return out.reshape(np.shape(points_m))


def _distance_to_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    foot = a + t[..., None] * ab
    return np.sqrt(((p[:, None, :] - foot) ** 2).sum(-1))


Part = Union[Circle, Polygon]


class Region:
    """The union D of circles and polygons."""

    def __init__(self, parts: Sequence[Part]):
        if len(parts) == 0:
            raise ValueError("a sensing region needs at least one circle or polygon")
        self.parts: tuple[Part, ...] = tuple(parts)

    @property
    def circles(self) -> list[Circle]:
        return [p for p in self.parts if isinstance(p, Circle)]

    @property
    def polygons(self) -> list[Polygon]:
        return [p for p in self.parts if isinstance(p, Polygon)]

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        p = np.asarray(points_m, dtype=float)
        out = np.zeros(p.shape[:-1], dtype=bool)
        for part in self.parts:
            out |= part.contains(p)
        return out

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        for part in self.parts:
            if isinstance(part, Circle):
                c = np.asarray(part.center_m)
                lo, hi = np.minimum(lo, c - part.radius_m), np.maximum(hi, c + part.radius_m)
            else:
                lo, hi = np.minimum(lo, part.vertices.min(0)), np.maximum(hi, part.vertices.max(0))
        return lo, hi

    def diameter_m(self) -> float:
        lo, hi = self.bounding_box()
        return float(np.linalg.norm(hi - lo))

    def sample_uniform(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n points uniformly distributed over D (rejection from the bounding box)."""
        lo, hi = self.bounding_box()
        out = np.empty((0, 2))
        while out.shape[0] < n:
            cand = rng.uniform(lo, hi, size=(max(64, 2 * (n - out.shape[0])), 2))
            out = np.vstack((out, cand[self.contains(cand)]))
        return out[:n]

    def boundary(self, spacing_m: float) -> np.ndarray:
        return np.vstack([p.boundary(spacing_m) for p in self.parts])

    def dense_samples(self, spacing_m: float) -> np.ndarray:
        """A square grid of spacing ``spacing_m`` clipped to D, plus every boundary at that spacing."""
        lo, hi = self.bounding_box()
        xs = np.arange(lo[0], hi[0] + spacing_m, spacing_m)
        ys = np.arange(lo[1], hi[1] + spacing_m, spacing_m)
        gx, gy = np.meshgrid(xs, ys)
        grid = np.column_stack((gx.ravel(), gy.ravel()))
        return np.vstack((grid[self.contains(grid)], self.boundary(spacing_m)))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Nearest point of D to each point (points already in D are unchanged)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        cands = np.stack([part.project(p) for part in self.parts])  # (parts, n, 2)
        d2 = ((cands - p) ** 2).sum(-1)
        return cands[np.argmin(d2, axis=0), np.arange(p.shape[0])].reshape(np.shape(points_m))


def canonical_region(region: Region) -> Region:
    """The same set D, described one way: every polygon counter-clockwise from its lowest-leftmost
    vertex, circles and polygons sorted. The planner works on this form, so its result does not
    depend on how the region was written down (vertex order, orientation, first vertex, order of
    the parts): the samples, the hull of Omega and every search see the same description."""
    polys = []
    for p in region.polygons:
        v = p.vertices
        if polygon_area(v) < 0:
            v = v[::-1]
        first = int(np.lexsort((v[:, 1], v[:, 0]))[0])
        polys.append(Polygon(tuple(map(tuple, np.roll(v, -first, axis=0)))))
    circles = sorted(region.circles, key=lambda c: (c.center_m, c.radius_m))
    polys.sort(key=lambda p: (p.vertices_m[0], len(p.vertices_m), p.vertices_m))
    return Region(circles + polys)
