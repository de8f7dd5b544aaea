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
from functools import cached_property
from typing import Optional, Sequence, Union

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


def _orientations(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Sign of the turn a -> b -> c per row (-1, 0, 1), zero within a relative tolerance of 1e-12."""
    ab, ac = b - a, c - a
    v = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    scale = np.maximum(1.0, np.abs(ab).sum(1)) * np.maximum(1.0, np.abs(ac).sum(1))
    return np.where(np.abs(v) <= 1e-12 * scale, 0, np.sign(v)).astype(np.int8)


def _on_segments(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether c lies in the bounding box of segment a-b (with a 1e-12 slack), per row."""
    return np.all((np.minimum(a, b) - 1e-12 <= c) & (c <= np.maximum(a, b) + 1e-12), axis=1)


def _segments_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Closed-segment intersection test (touching counts), vectorized over rows of (m, 2) arrays."""
    o1, o2 = _orientations(p1, p2, q1), _orientations(p1, p2, q2)
    o3, o4 = _orientations(q1, q2, p1), _orientations(q1, q2, p2)
    proper = (o1 != o2) & (o3 != o4)
    touch = ((o1 == 0) & _on_segments(p1, p2, q1)) | ((o2 == 0) & _on_segments(p1, p2, q2)) | (
        (o3 == 0) & _on_segments(q1, q2, p1)) | ((o4 == 0) & _on_segments(q1, q2, p2))
    return proper | touch


def _candidate_edge_pairs(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j), i < j, of edges whose bounding boxes (lo, hi: (n, 2)) overlap: a sweep.

    Edges sorted by their lower end along one axis; each edge pairs with the later ones whose
    lower end is not past its upper end (``searchsorted``); the other axis then filters the
    pairs. The sweep runs along the axis that gives fewer pairs. The boxes are widened by a
    relative 1e-9, so every pair the exact test could flag is a candidate.
    """
    slack = 1e-9 * max(1.0, float(np.max(np.abs(hi))), float(np.max(np.abs(lo))))
    lo, hi = lo - slack, hi + slack
    n = lo.shape[0]
    first = np.arange(1, n + 1)
    sweeps = []
    for axis in (0, 1):
        order = np.argsort(lo[:, axis], kind="stable")
        stop = np.searchsorted(lo[order, axis], hi[order, axis], side="right")  # sorted k < stop[s] start before s ends
        counts = np.maximum(stop - first, 0)
        sweeps.append((int(counts.sum()), axis, order, counts))
    total, axis, order, counts = min(sweeps, key=lambda t: t[0])
    if total == 0:
        return np.empty(0, int), np.empty(0, int)
    i, j = order[np.repeat(np.arange(n), counts)], order[_ranges(first, counts)]
    other = 1 - axis
    keep = (lo[i, other] <= hi[j, other]) & (lo[j, other] <= hi[i, other])
    i, j = i[keep], j[keep]
    return np.minimum(i, j), np.maximum(i, j)


def _first_crossing(v: np.ndarray) -> Optional[tuple[int, int]]:
    """The first pair (i, j), i < j, of non-adjacent edges of the closed polygon ``v`` that touch, or None."""
    n = v.shape[0]
    a, b = v, np.roll(v, -1, axis=0)
    i, j = _candidate_edge_pairs(np.minimum(a, b), np.maximum(a, b))
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    i, j = i[~adjacent], j[~adjacent]
    hit = _segments_intersect(a[i], b[i], a[j], b[j])
    if not np.any(hit):
        return None
    first = np.lexsort((j[hit], i[hit]))[0]
    return int(i[hit][first]), int(j[hit][first])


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
    edges = np.roll(v, -1, axis=0) - v
    if np.any(np.linalg.norm(edges, axis=1) == 0.0):
        raise ValueError("polygon has a repeated consecutive vertex")
    crossing = _first_crossing(v)  # adjacent edges share a vertex and are not compared
    if crossing is not None:
        raise ValueError(f"polygon is self-intersecting (edges {crossing[0]} and {crossing[1]} cross)")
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
        return self._edges.a.copy()

    @cached_property
    def _edges(self) -> "_Edges":
        return _Edges(np.asarray(self.vertices_m, dtype=float))

    def _even_odd(self, flat: np.ndarray) -> np.ndarray:
        """Strictly-inside test by the even-odd rule for (P, 2) points (edges undecided)."""
        e = self._edges
        if e.direct:  # every point against every edge, broadcast (P, n)
            a, b = e.a, e.b
            px, py = flat[:, 0:1], flat[:, 1:2]
        else:  # only the edges of each point's strip, as (point, edge) pairs
            pt, ed = e.pairs_spanning(flat[:, 1])
            a, b = e.a[ed], e.b[ed]
            px, py = flat[pt, 0], flat[pt, 1]
        cond = (a[..., 1] > py) != (b[..., 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[..., 0] + (py - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
        if e.direct:
            return (np.count_nonzero(cond & (px < x_cross), axis=1) % 2) == 1
        return (np.bincount(pt[cond & (px < x_cross)], minlength=flat.shape[0]) % 2) == 1

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """Even-odd rule, vectorized over points; points on an edge count as inside."""
        p = np.asarray(points_m, dtype=float)
        flat = p.reshape(-1, 2)
        inside = self._even_odd(flat)
        e = self._edges
        tol = e.tol
        # only points the even-odd rule puts outside, within the bounding box, can still lie on an edge
        near = ~inside & np.all((flat >= e.lo - tol) & (flat <= e.hi + tol), axis=1)
        rest = np.flatnonzero(near)
        if rest.size and e.direct:
            inside[rest] = _distance_to_segments(flat[rest], e.a, e.b).min(axis=1) <= tol
        elif rest.size:
            pt, ed = e.pairs_spanning(flat[rest, 1])
            ok = np.all((flat[rest][pt] >= e.box_lo[ed] - tol) & (flat[rest][pt] <= e.box_hi[ed] + tol), axis=1)
            pt, ed = pt[ok], ed[ok]
            d = _distance_to_segment_pairs(flat[rest][pt], e.a[ed], e.b[ed])
            inside[rest[np.unique(pt[d <= tol])]] = True
        return inside.reshape(p.shape[:-1])

    def boundary(self, spacing_m: float) -> np.ndarray:
        e = self._edges
        counts = np.maximum(1, np.ceil(np.linalg.norm(e.ab, axis=1) / spacing_m).astype(int))
        edge = np.repeat(np.arange(counts.size), counts)
        t = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / counts[edge]
        return e.a[edge] + t[:, None] * e.ab[edge]

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Nearest point of the polygon: inside points unchanged, others to their nearest edge point."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        out = p.copy()
        rest = np.flatnonzero(~self._even_odd(p))
        if rest.size:
            out[rest] = self._edges.nearest_points(p[rest])
        return out.reshape(np.shape(points_m))


class _Edges:
    """The edges of a polygon with two indexes that keep the geometry near O(points) for
    polygons with many vertices: horizontal strips (the edges whose y-range meets each strip)
    for the even-odd rule and the on-edge test; for the nearest edge, a k-d tree of the edge
    midpoints (the nearest midpoint's edge bounds the distance) and square cells listing the
    edges that meet them (only the edges within that bound are measured). The results are
    exactly those of testing every edge."""

    DIRECT_EDGES = 48  # up to this many edges every point is tested against every edge

    def __init__(self, v: np.ndarray):
        self.a, self.b = v, np.roll(v, -1, axis=0)
        self.ab = self.b - self.a
        self.n = v.shape[0]
        self.lo, self.hi = v.min(0), v.max(0)
        self.tol = 1e-9 * max(1.0, float(np.max(np.abs(v))))
        self.box_lo, self.box_hi = np.minimum(self.a, self.b), np.maximum(self.a, self.b)
        self.direct = self.n <= self.DIRECT_EDGES
        if not self.direct:
            self._strips()
            self._grid()
            from scipy.spatial import cKDTree

            self.mid = 0.5 * (self.a + self.b)
            self.half = 0.5 * np.linalg.norm(self.ab, axis=1)
            self.tree = cKDTree(self.mid)

    def _strips(self) -> None:
        k = self.n
        self.y0 = self.lo[1] - 2.0 * self.tol
        self.h = max((self.hi[1] + 2.0 * self.tol - self.y0) / k, 1e-300)
        self.k = k
        first = self._strip(self.box_lo[:, 1] - self.tol)
        last = self._strip(self.box_hi[:, 1] + self.tol)
        counts = last - first + 1
        edge = np.repeat(np.arange(self.n), counts)
        strip = _ranges(first, counts)
        order = np.argsort(strip, kind="stable")
        self.strip_edges = edge[order]
        self.strip_ptr = np.searchsorted(strip[order], np.arange(k + 1))

    def _strip(self, y: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((y - self.y0) / self.h), 0, self.k - 1).astype(int)

    def pairs_spanning(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point, edge) index pairs that include every edge whose y-range (+ tol) contains the point's y
        (for more than ``DIRECT_EDGES`` edges)."""
        m = y.shape[0]
        s = self._strip(y)
        start = self.strip_ptr[s]
        counts = self.strip_ptr[s + 1] - start
        return np.repeat(np.arange(m), counts), self.strip_edges[_ranges(start, counts)]

    def _grid(self) -> None:
        """Square cells (about one per edge) listing the edges whose box (+ tol) meets them, row by row."""
        ext = np.maximum(self.hi - self.lo, 1e-300) + 4.0 * self.tol
        self.cell = float(ext.max() / np.ceil(np.sqrt(self.n)))  # at most n cells
        self.origin = self.lo - 2.0 * self.tol
        self.dims = np.maximum(np.ceil(ext / self.cell).astype(int), 1)
        c0, c1 = self._cells(self.box_lo - self.tol), self._cells(self.box_hi + self.tol)
        nx, ny = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
        edge = np.repeat(np.arange(self.n), nx * ny)
        local = _ranges(np.zeros(self.n, int), nx * ny)
        cx, cy = c0[edge, 0] + local % nx[edge], c0[edge, 1] + local // nx[edge]
        key = cy * self.dims[0] + cx
        order = np.argsort(key, kind="stable")
        self.cell_edges = edge[order]
        self.cell_ptr = np.searchsorted(key[order], np.arange(self.dims[0] * self.dims[1] + 1))

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((xy - self.origin) / self.cell), 0, self.dims - 1).astype(int)

    def pairs_near(self, q: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point, edge) pairs that include every edge meeting the square of half side ``radius``
        around the point (an edge may appear more than once)."""
        c0, c1 = self._cells(q - radius[:, None]), self._cells(q + radius[:, None])
        rows = c1[:, 1] - c0[:, 1] + 1
        pt = np.repeat(np.arange(q.shape[0]), rows)
        row = c0[pt, 1] + _ranges(np.zeros(q.shape[0], int), rows)
        start = self.cell_ptr[row * self.dims[0] + c0[pt, 0]]  # the cells of one row are contiguous
        counts = self.cell_ptr[row * self.dims[0] + c1[pt, 0] + 1] - start
        return np.repeat(pt, counts), self.cell_edges[_ranges(start, counts)]

    def nearest_points(self, q: np.ndarray) -> np.ndarray:
        """The nearest point of the boundary to each point (the lowest edge index on a tie)."""
        if self.direct:  # every point against every edge, broadcast (P, n); argmin takes the lowest edge on a tie
            t = np.clip(((q[:, None, :] - self.a) * self.ab).sum(-1) / (self.ab * self.ab).sum(-1), 0.0, 1.0)
            foot = self.a + t[..., None] * self.ab
            d2 = ((q[:, None, :] - foot) ** 2).sum(-1)
            return foot[np.arange(q.shape[0]), np.argmin(d2, axis=1)]
        # the edge of the nearest midpoint is at some distance u; every nearer edge meets the square
        # of half side u around the point
        _, near = self.tree.query(q)
        u = np.sqrt(_squared_distance_pairs(q, self.a[near], self.ab[near])[0]) * (1.0 + 1e-9) + self.tol
        pt, ed = self.pairs_near(q, u)
        ok = np.all((self.box_lo[ed] <= q[pt] + u[pt, None]) & (self.box_hi[ed] >= q[pt] - u[pt, None]), axis=1)
        pt, ed = np.concatenate((pt[ok], np.arange(q.shape[0]))), np.concatenate((ed[ok], near))
        d2, foot = _squared_distance_pairs(q[pt], self.a[ed], self.ab[ed])
        order = np.lexsort((ed, d2, pt))
        pt_sorted = pt[order]
        first = order[np.r_[True, pt_sorted[1:] != pt_sorted[:-1]]]
        return foot[first]


def _ranges(start: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(start[i], start[i] + counts[i])`` for every i."""
    total = int(counts.sum())
    return np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(total)


def _squared_distance_pairs(p: np.ndarray, a: np.ndarray, ab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared distance from p[i] to segment a[i] -> a[i] + ab[i], and the nearest point, per row."""
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    foot = a + t[:, None] * ab
    return ((p - foot) ** 2).sum(-1), foot


def _distance_to_segment_pairs(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(_squared_distance_pairs(p, a, b - a)[0])


def _distance_to_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from every point to every segment a[j] -> b[j], (P, n)."""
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
