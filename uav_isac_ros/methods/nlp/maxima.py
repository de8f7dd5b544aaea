"""The local maxima of every window's CRB over D, and where on D each one sits.

The NLP constrains the CRB of window m at the *local maxima* of ``Phi_m`` over D and
lets each such point follow its maximum (stationarity in the point's free coordinates,
``problem.py``). A maximum is interior (two free coordinates), on a polygon edge (one:
along the edge), on a circle of D (one: the angle), or at a polygon vertex (none). The
candidates come from the whole-region search (``RegionAudit``: grid maxima, the ridge
line of each window, pattern-search refinement), which here serves as a source of cheap
candidates only; the acceptance of a trajectory is decided by ``verify.exact_check``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.crb import crb_for_windows, crb_m2
from uav_isac_ros.model.system import Model
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.model.regions import Region, polygon_area
from uav_isac_ros.check.exact import REFINE_ROUNDS  # the same pattern-search cap as the exact check's candidates



@dataclass(frozen=True)
class Feature:
    """Where a point of D lies: ``kind`` is interior, edge, vertex or arc."""

    kind: str
    point_m: np.ndarray
    direction: Optional[np.ndarray] = None  # edge: unit vector along the edge
    center_m: Optional[np.ndarray] = None  # arc: the circle
    radius_m: float = 0.0


def window_maxima(model: Model, audit: RegionAudit, xy_m: np.ndarray, extra_slots: np.ndarray | None = None,
                  extra_points_m: np.ndarray | None = None, per_slot: int = 2,
                  separation_m: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refined local maxima of Phi_m over D for every start slot m: (slots, points (M, 2), values).

    Per slot at most ``per_slot`` maxima, best first, at least ``separation_m`` apart
    (default: a twentieth of the audit's grid spacing); ``extra_*`` adds starting points
    (e.g. witnesses of a refused candidate) to the search.
    """
    xy = np.asarray(xy_m, float)
    phi = crb_m2(model, xy, audit.samples_m)
    n = phi.shape[0]
    top = audit._separated_maxima(phi)  # (N, k) sample indices
    line_pts, _ = audit._ridge_candidates(model, xy)
    k = top.shape[1] + 1
    slots = np.repeat(np.arange(n), k)
    pts = np.concatenate((audit.samples_m[top], line_pts[:, None, :]), axis=1).reshape(-1, 2)
    if extra_slots is not None and len(extra_slots):
        slots = np.concatenate((slots, np.asarray(extra_slots, int)))
        pts = np.vstack((pts, audit.region.project(np.asarray(extra_points_m, float).reshape(-1, 2))))
    val = crb_for_windows(model, xy, slots, pts)
    val = np.where(np.isnan(val), -np.inf, val)
    pts, val = audit.refine(model, xy, slots, pts, val, max_rounds=REFINE_ROUNDS)
    sep = 0.05 * audit.spacing_m if separation_m is None else separation_m
    order = np.lexsort((-val, slots))  # by slot, best first
    keep: list[int] = []
    taken: dict[int, list[int]] = {}
    for i in order:
        mine = taken.setdefault(int(slots[i]), [])
        if len(mine) >= per_slot or not np.isfinite(val[i]):
            continue
        if all(np.linalg.norm(pts[i] - pts[j]) > sep for j in mine):
            mine.append(i)
            keep.append(i)
    keep_arr = np.asarray(keep, int)
    return slots[keep_arr], pts[keep_arr], val[keep_arr]


def crb_gradient_at_points(model: Model, xy_m: np.ndarray, slots: np.ndarray, points_m: np.ndarray,
                           step_m: float = 1e-3) -> np.ndarray:
    """d Phi / d s by central differences, (M, 2) (only used to classify boundary maxima)."""
    out = np.empty((points_m.shape[0], 2))
    for axis in range(2):  # two coordinates, vectorized over the points
        d = np.zeros(2)
        d[axis] = step_m
        out[:, axis] = (crb_for_windows(model, xy_m, slots, points_m + d)
                        - crb_for_windows(model, xy_m, slots, points_m - d)) / (2 * step_m)
    return out


def features(region: Region, points_m: np.ndarray, gradients: np.ndarray, tolerance_m: float) -> list[Feature]:
    """Classify each maximum (vectorized over the points, a loop over the region's parts).

    A point within ``tolerance_m`` of a part's boundary where the CRB still rises outward
    (the gradient has a positive outward component) is a vertex, edge or arc point; the
    nearest such boundary wins; any other point is interior.
    """
    p = np.asarray(points_m, float).reshape(-1, 2)
    g = np.asarray(gradients, float).reshape(-1, 2)
    m = p.shape[0]
    dist = np.full(m, float(tolerance_m))
    kind = np.array(["interior"] * m, dtype=object)
    foot = p.copy()
    direction = np.zeros((m, 2))
    center = np.zeros((m, 2))
    radius = np.zeros(m)
    for c in region.circles:
        c0 = np.asarray(c.center_m)
        r = np.linalg.norm(p - c0, axis=1)
        out = (p - c0) / np.maximum(r, 1e-300)[:, None]
        d = np.abs(r - c.radius_m)
        hit = (d <= dist) & (r > 0) & ((g * out).sum(1) > 0)
        dist[hit], kind[hit] = d[hit], "arc"
        foot[hit] = c0 + out[hit] * c.radius_m
        center[hit], radius[hit] = c0, c.radius_m
    for poly in region.polygons:
        v = poly.vertices
        a, ab = v, np.roll(v, -1, axis=0) - v
        unit = ab / np.linalg.norm(ab, axis=1, keepdims=True)
        sign = 1.0 if polygon_area(v) > 0 else -1.0
        outward = sign * np.column_stack((unit[:, 1], -unit[:, 0]))  # (E, 2)
        t = np.clip(((p[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)  # (M, E)
        f = a + t[..., None] * ab
        de = np.linalg.norm(f - p[:, None, :], axis=-1)
        je = np.argmin(de, axis=1)
        rows = np.arange(m)
        de_min = de[rows, je]
        dv = np.linalg.norm(p[:, None, :] - v, axis=-1)  # (M, V)
        jv = np.argmin(dv, axis=1)
        dv_min = dv[rows, jv]
        # a maximum within the tolerance of a vertex is the vertex (it cannot move along either edge)
        at_vertex = (dv_min <= tolerance_m) & (dv_min <= np.maximum(dist, de_min))
        kind[at_vertex], foot[at_vertex], dist[at_vertex] = "vertex", v[jv][at_vertex], dv_min[at_vertex]
        rising = (g * outward[je]).sum(1) > 0
        on_edge = ~at_vertex & (de_min <= dist) & rising
        dist[on_edge], kind[on_edge] = de_min[on_edge], "edge"
        foot[on_edge] = f[rows, je][on_edge]
        direction[on_edge] = unit[je][on_edge]
    return [Feature(str(kind[i]), foot[i].copy(), direction[i].copy() if kind[i] == "edge" else None,
                    center[i].copy() if kind[i] == "arc" else None, float(radius[i])) for i in range(m)]
