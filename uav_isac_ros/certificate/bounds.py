"""Upper bounds of Phi over square cells, valid at every point of the cell (or of its cut).

For a cell ``|s - p|_inf <= r`` and the window's echo positions q_n, with the Cauchy-Binet form
of ``terms.py`` (``trace J = sum g(t_n)``, ``det J = sum_{i<j} w_i w_j c_ij^2``):

1. Exact ranges of the terms. ``t_n`` over a square is exact (nearest point and farthest corner);
   w decreases in t; g has one peak ``t*`` (``terms.peak_t_m2``); the affine ``c_ij`` has the exact
   range ``c_ij(p) +- r (|dc/dx| + |dc/dy|)``. So ``trace <= sum max g`` and
   ``det >= sum w(t_hi,i) w(t_hi,j) min c_ij^2`` (every term non-negative: no cancellation).
2. Interval gradients of trace and det over the cell (``g'``, ``w'`` as monotone pieces, products
   of intervals), giving mean-value ranges ``f(p) +- r |grad f|_1`` that are intersected with 1.
3. The interval gradient of ``Phi = trace/det`` (quotient rule on the intervals of 1 and 2) and the
   mean-value form ``Phi(s) <= Phi(p) + max_{G in [grad Phi]} G . (s - p)``. Its width is O(r), so
   near a maximum (gradient ~ 0) the bound is O(r^2) above the maximum: second order, where 1 is
   first order. The right-hand side is convex and piecewise linear in s, so over the cell cut by
   a half-plane (``geometry.Cut``) its maximum is at a vertex of the cut cell.

4. The same mean-value form expanded at Baumann's point instead of the centre (per coordinate, where
   the slopes ``G_lo``, ``G_hi`` balance; a corner where Phi is monotone over the cell): measured
   17-23 % fewer cells on the reference plans.

The bound is ``min(trace_hi/det_lo, the two mean-value bounds)``, +inf where ``det_lo <= 0`` (the window's
echoes may be collinear with a point of the cell: the CRB is unbounded there, the cell is split).
Floating point: the cross products c_ij (the only quantities with cancellation) are widened by their
rounding error, and every bound is multiplied by ``1 + SAFETY``.

This departs from the seed, which evaluates Phi only at a finite set of reference targets F
(Section III-B); here the bound covers every point of D.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_isac_ros.model.system import Model
from uav_isac_ros.certificate import intervals as iv
from uav_isac_ros.certificate.geometry import Cut
from uav_isac_ros.certificate.terms import (EPS, pair_indices, peak_t_m2, rigorous_trace_det, trace_slope_parts, trace_term,
                                            weight, weight_slope)
from uav_isac_ros.model.crb import pair_incidence, window_terms_of_offsets

SAFETY = 1e-9  # relative safety factor on every upper bound (rounding of the few dozen operations)


@dataclass(frozen=True)
class CellBounds:
    """Per cell: the proven upper bound of Phi over the cell (``-inf`` if the cut leaves nothing),
    and rigorous bounds of Phi at the cell's centre."""

    upper_m2: np.ndarray
    centre_lower_m2: np.ndarray
    centre_upper_m2: np.ndarray
    below_level: np.ndarray  # (C,) bool: Phi <= level_m2 proven on the cell (trace - level det <= 0)


def cell_bounds(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float, cut: Cut | None = None,
                level_m2: np.ndarray | None = None) -> CellBounds:
    """Bounds for cells ``|s - centres[c]|_inf <= half_m`` with window positions ``q_m[c]`` (C, L, 2).

    With ``level_m2`` (C,), also the test ``trace - level det <= 0`` on the cell (its mean-value form
    needs no quotient, so it proves ``Phi <= level`` on more cells than the bound of Phi does).
    """
    h2 = model.altitude_m**2
    r = float(half_m)
    p = np.asarray(centres_m, float)
    u = q_m[:, :, 0] - p[:, 0:1]  # (C, L): q - p, so that q - s ranges over u +- r
    v = q_m[:, :, 1] - p[:, 1:2]
    au, av = np.abs(u), np.abs(v)
    du, dv = np.maximum(au - r, 0.0), np.maximum(av - r, 0.0)
    t_lo = du * du + dv * dv + h2
    t_hi = (au + r) ** 2 + (av + r) ** 2 + h2
    rel = 64.0 * EPS * model.localization_slots**2

    # trace J: exact ranges of g and the interval gradient sum g'(t_n) dt_n/ds, dt/ds = -2 (q - s)
    g_peak = trace_term(model, np.clip(peak_t_m2(model), t_lo, t_hi))
    g_low = np.minimum(trace_term(model, t_lo), trace_term(model, t_hi))
    inv_lo, inv_hi = 1.0 / t_hi, 1.0 / t_lo  # 1/t over the cell
    (pos_lo, neg_lo), (pos_hi, neg_hi) = trace_slope_parts(model, inv_lo), trace_slope_parts(model, inv_hi)
    gp = (pos_lo - neg_hi, pos_hi - neg_lo)  # g' = pos - neg, both parts decreasing in t
    dt = [((-2.0) * (u + r), (-2.0) * (u - r)), ((-2.0) * (v + r), (-2.0) * (v - r))]  # dt/ds_x, dt/ds_y
    dtr = [iv.sum_last(iv.mul(gp, d)) for d in dt]

    # det J: pair terms; c_ij(s) = cross(q_i - s, q_j - s), dc/ds_x = -(y_j - y_i), dc/ds_y = x_j - x_i
    i, j = pair_indices(model.localization_slots)
    inc_i, inc_j = _incidence(model.localization_slots)
    w = (weight(model, t_hi), weight(model, t_lo))
    wp = (weight_slope(model, t_lo), weight_slope(model, t_hi))  # negative, increasing in t
    ui, uj, vi, vj = u[:, i], u[:, j], v[:, i], v[:, j]
    a, b = ui * vj, uj * vi
    c_c = a - b
    dc = (vi - vj, uj - ui)
    rad = r * (np.abs(dc[0]) + np.abs(dc[1])) + 4.0 * EPS * (np.abs(a) + np.abs(b))
    cc2 = iv.square((c_c - rad, c_c + rad))
    wi = (w[0][:, i], w[1][:, i])
    wj = (w[0][:, j], w[1][:, j])
    ww = (wi[0] * wj[0], wi[1] * wj[1])
    det_nat = ((ww[0] * cc2[0]).sum(1), (ww[1] * cc2[1]).sum(1))
    # d det/ds = sum_i w_i' dt_i/ds A_i + 2 sum_{i<j} w_i w_j c_ij dc_ij/ds, A_i = sum_{j != i} w_j c_ij^2
    # (grouped by slot: fewer interval products, never wider than pair by pair)
    big_a = tuple((wj[k] * cc2[k]) @ inc_i + (wi[k] * cc2[k]) @ inc_j for k in (0, 1))
    wpa = (wp[0] * big_a[1], wp[1] * big_a[0])  # negative times positive
    ddet = []
    for k in (0, 1):
        first = iv.sum_last(iv.mul(wpa, dt[k]))
        cdc = c_c * dc[k]
        spread = rad * np.abs(dc[k])
        second = iv.sum_last(iv.mul_pos((cdc - spread, cdc + spread), ww))
        ddet.append(iv.add(first, iv.scale(second, 2.0)))

    # point values at the centre, ranges (natural intersected with mean-value), gradient of Phi
    tr_c, det_c = _point(model, u, v, i, j, rel)
    tr_rad = r * (iv.magnitude(dtr[0]) + iv.magnitude(dtr[1]))
    det_rad = r * (iv.magnitude(ddet[0]) + iv.magnitude(ddet[1]))
    tr = (np.maximum(g_low.sum(1), tr_c * (1.0 - rel) - tr_rad), np.minimum(g_peak.sum(1), tr_c * (1.0 + rel) + tr_rad))
    det = (np.maximum(det_nat[0], det_c[0] - det_rad), np.minimum(det_nat[1], det_c[1] + det_rad))
    verts = _cut_vertices(r, p, cut)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pos_det = det[0] > 0.0
        d_lo = np.where(pos_det, det[0], 1.0)
        centre_hi = np.where(det_c[0] > 0.0, tr_c * (1.0 + rel) / np.where(det_c[0] > 0.0, det_c[0], 1.0), np.inf)
        centre_lo = np.where(det_c[1] > 0.0, tr_c * (1.0 - rel) / np.where(det_c[1] > 0.0, det_c[1], 1.0), np.inf)
        inv_d = (1.0 / det[1], 1.0 / d_lo)
        inv_d2 = (inv_d[0] ** 2, inv_d[1] ** 2)
        grads = [iv.sub(iv.mul_pos(dtr[k], inv_d), iv.mul_pos(iv.mul_pos(ddet[k], tr), inv_d2)) for k in (0, 1)]
        lin = _linear_max(grads, r, verts)
        upper = np.where(pos_det, np.minimum(tr[1] / d_lo, centre_hi + lin), np.inf)
        # the same form expanded at Baumann's point (per coordinate, where the two slopes balance; the
        # upper corner where Phi is monotone): often tighter on cells away from a maximum
        off = [np.where(g[0] >= 0.0, r, np.where(g[1] <= 0.0, -r, r * (g[1] + g[0]) / np.where(g[1] > g[0], g[1] - g[0], 1.0)))
               for g in grads]
        tr_b, det_b = _point(model, u - off[0][:, None], v - off[1][:, None], i, j, rel)
        at_b = np.where(det_b[0] > 0.0, tr_b * (1.0 + rel) / np.where(det_b[0] > 0.0, det_b[0], 1.0), np.inf)
        upper = np.where(pos_det, np.minimum(upper, at_b + _linear_max(grads, r, verts, off)), np.inf)
        upper = np.where(verts.empty, -np.inf, upper)  # -inf: the cut leaves no point of the cell
        below = np.zeros(p.shape[0], bool)
        if level_m2 is not None:
            lam = np.asarray(level_m2, float)
            ok = np.isfinite(lam) & (lam > 0.0)
            lam = np.where(ok, lam, 1.0)
            gf = [iv.sub(dtr[k], (lam * ddet[k][0], lam * ddet[k][1])) for k in (0, 1)]
            f_hi = np.minimum(tr[1] - lam * det[0], tr_c * (1.0 + rel) - lam * det_c[0] + _linear_max(gf, r, verts))
            below = ok & (f_hi + SAFETY * (tr[1] + lam * det[1]) <= 0.0)
    return CellBounds(upper * (1.0 + SAFETY), centre_lo, centre_hi, below)


def _point(model: Model, u: np.ndarray, v: np.ndarray, i: np.ndarray, j: np.ndarray, rel: float):
    """trace J and a rigorous interval of det J at the points where q - s = (u, v) (Cauchy-Binet,
    ``terms.rigorous_trace_det``; ``i, j`` are ``pair_indices``)."""
    return rigorous_trace_det(window_terms_of_offsets(model, u, v), rel)


def _incidence(window: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, L) pair incidence (``model.crb.pair_incidence``)."""
    return pair_incidence(window)


@dataclass(frozen=True)
class CutVertices:
    """Candidate vertices (offsets from the centre) of the cut cells: the 4 corners that satisfy the
    half-plane and the crossings of its line with the 4 sides, masked by ``ok``."""

    index: np.ndarray  # (K,) rows of the cut cells
    dx: np.ndarray  # (K, 8)
    dy: np.ndarray  # (K, 8)
    ok: np.ndarray  # (K, 8)
    empty: np.ndarray  # (C,) the cut leaves no point of the cell


_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _cut_vertices(r: float, p: np.ndarray, cut: Cut | None) -> CutVertices:
    c = p.shape[0]
    if cut is None or not np.any(cut.active):
        z = np.zeros((0, 8))
        return CutVertices(np.zeros(0, int), z, z, z.astype(bool), np.zeros(c, bool))
    k = np.flatnonzero(cut.active)
    a, beta = cut.a[k], cut.b[k] - (cut.a[k] * p[k]).sum(1)  # a . delta <= beta, delta = s - p
    ax, ay = a[:, 0:1], a[:, 1:2]
    cx = np.broadcast_to(r * _CORNERS[None, :, 0], (k.size, 4))
    cy = np.broadcast_to(r * _CORNERS[None, :, 1], (k.size, 4))
    ok_c = ax * cx + ay * cy <= beta[:, None] + 1e-12 * r * (np.abs(ax) + np.abs(ay))
    sides = np.array([[-r, r]])
    with np.errstate(divide="ignore", invalid="ignore"):
        ey = (beta[:, None] - ax * sides) / ay  # crossings with the vertical sides delta_x = -r, r
        ex = (beta[:, None] - ay * sides) / ax  # crossings with the horizontal sides delta_y = -r, r
    ok_y = (ay != 0.0) & (np.abs(ey) <= r)
    ok_x = (ax != 0.0) & (np.abs(ex) <= r)
    dx = np.concatenate((cx, np.broadcast_to(sides, (k.size, 2)), np.where(ok_x, ex, 0.0)), axis=1)
    dy = np.concatenate((cy, np.where(ok_y, ey, 0.0), np.broadcast_to(sides, (k.size, 2))), axis=1)
    ok = np.concatenate((ok_c, ok_y, ok_x), axis=1)
    empty = np.zeros(c, bool)
    empty[k] = ~ok.any(axis=1)
    return CutVertices(k, dx, dy, ok, empty)


def _linear_max(grads, r: float, verts: CutVertices, offset=None) -> np.ndarray:
    """max over s in the cell (or its cut) of max_{G in grads} G . (s - p - offset)."""
    gx, gy = grads
    if offset is None:
        out = r * (iv.magnitude(gx) + iv.magnitude(gy))
        ox = oy = np.zeros(gx[0].shape)
    else:
        ox, oy = offset
        out = sum(np.maximum(np.maximum(g[1] * (r - o), g[0] * (r - o)), np.maximum(g[1] * (-r - o), g[0] * (-r - o)))
                  for g, o in ((gx, ox), (gy, oy)))
    k = verts.index
    if k.size:
        dx, dy = verts.dx - ox[k, None], verts.dy - oy[k, None]
        val = (np.maximum(gx[0][k, None] * dx, gx[1][k, None] * dx)
               + np.maximum(gy[0][k, None] * dy, gy[1][k, None] * dy))
        out[k] = np.where(verts.ok, val, -np.inf).max(axis=1)
    return out
