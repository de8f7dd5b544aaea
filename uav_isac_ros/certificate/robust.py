"""The CRB of a window whose echo positions may each lie anywhere within eps of their poses (CONTRACT section 5).

During slot n the vehicle is at some q_n with ``|q_n - x_n| <= eps`` (x_n the planned pose), independently per
slot. The guarantee is ``max_{s in D} max_{|delta_n| <= eps} Phi(s; x + delta) <= xi_l`` (``eq:crb``). Phi depends
on the offsets ``a_n = q_n - s`` only, so for a cell ``|s - p|_inf <= r`` the offsets are
``a_n = (x_n - p) - sigma + delta_n``: the target shift sigma (``|sigma|_inf <= r``) is shared by the window's
slots, the displacements delta_n (``|delta_n| <= eps``) are not.

``robust_cell_bounds`` extends ``bounds.cell_bounds`` (its steps 1 to 4, same notation) to this set:

1. Natural ranges over the whole set: ``|a_n|`` within ``[dist(x_n, cell) - eps, far(x_n, cell) + eps]`` (so the
   exact ranges of t_n, w, g widen by eps), and the cross products ``c_ij = cross(a_i, a_j)``, which are no longer
   affine in the unknowns: ``c_ij = c_ij(p) + cross(sigma, u_i - u_j) + cross(u_i - sigma, delta_j)
   - cross(u_j - sigma, delta_i) + cross(delta_i, delta_j)`` with ``u = x - p``, so
   ``|c_ij - c_ij(p)| <= r (|du| + |dv|) + eps (|u_i| + |u_j| + 2 sqrt(2) r) + eps^2``.
2. Interval gradients of trace and det with respect to sigma (grouped by pair as in ``bounds``: ``dc_ij/dsigma =
   (v_i - v_j, u_j - u_i) + (delta_i - delta_j)`` rotated, so only ``+- 2 eps`` wider than at eps = 0) and with
   respect to every delta_n (``d c_ij / d a_i = (a_j,y, -a_j,x)``, ``d c_ij / d a_j = (-a_i,y, a_i,x)``, summed
   per slot).
3. The mean-value form at (sigma_0, 0), a point of the set (the cell's centre, or Baumann's point):
   ``Phi(sigma, delta) <= Phi(sigma_0, 0) + max_G G_sigma . (sigma - sigma_0) + eps sum_n max_{G_n} |G_n|``:
   the maximum of a linear form over a disc of radius eps is eps times the norm of its slope, and the largest
   norm over an interval box is the norm of its magnitudes. The segment from (sigma_0, 0) to any point of the
   set stays in it (a product of convex sets), so the enclosures hold along it.

The bound is first order in eps with the true slopes (``eps sum_n |dPhi/dq_n|`` is the first-order worst case),
and its excess is O(eps (r + eps)): splitting cells shrinks the r part only, so a slot whose worst case lies
within about ``eps^2 |Hessian|`` of the limit stays undecided (never proven). A proof, not a sample: the tests
compare it with local maximisers over targets and displacements.

``taylor_below_level`` narrows that excess to second order over the whole discs, which at eps of a quarter of the
altitude (5 m at 20 m) is still too wide near the limit. ``split_displacements_below_level`` then branches over the
displacement discs (issue 24): the discs of the window's L slots are split into quarter boxes, one slot at a time
where the remainder's share is widest, and the Taylor model is expanded at each piece's centres with per-slot
radii (``_piece_below_level``), so its remainder shrinks with the pieces; the pieces of a cell cover its discs
(a box that misses its disc is the only piece dropped), and the cell is decided when all of them are.

``worst_displacements`` gives the other side: displacements delta_n on the discs that (locally) maximise Phi at
given targets, by a few fixed-point steps ``delta_n = eps G_n / |G_n|`` (the maximiser of the linearisation);
the value there is attained by an allowed flight, so it is a lower bound of the robust maximum.
"""
from __future__ import annotations

import math

import numpy as np

from uav_isac_ros.model.system import Model
from uav_isac_ros.certificate import intervals as iv
from uav_isac_ros.certificate.bounds import SAFETY, CellBounds, _cut_vertices, _linear_max, _point
from uav_isac_ros.certificate.geometry import Cut
from uav_isac_ros.certificate.hessian import assemble, hessian_interval as _hessian_interval, hessian_parts
from uav_isac_ros.certificate.terms import (EPS, crb_bounds_of_positions, pair_indices, peak_t_m2, trace_slope_parts,
                                           trace_term, weight, weight_slope)
from uav_isac_ros.model.crb import (crb_position_gradient, fim_position_slopes, pair_incidence)

INSIDE_DISC = 1.0 - 1e-9  # displaced positions are put this fraction of eps from their poses (rounding stays inside)
ASCENT_STEPS = 4  # fixed-point steps of ``worst_displacements``
PIECES_PER_CELL = 256  # ``split_displacements_below_level``: most open pieces of one cell
PIECE_DEPTH = 12  # ... and most splits of the displacement discs
EVALUATIONS_PER_PIECE_BUDGET = 1  # ... and most pieces judged for one cell, times PIECES_PER_CELL
HOPELESS_FRACTION = 1e-3  # ... and a cell stops (undecided) once a flight attains this fraction below the level
_QUARTERS = np.array([[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])  # centres of a box's quarters / half


def robust_cell_bounds(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float, tolerance_m: float,
                       cut: Cut | None = None, level_m2: np.ndarray | None = None) -> CellBounds:
    """``bounds.cell_bounds`` for cells ``|s - centres[c]|_inf <= half_m`` and window poses ``q_m[c]`` (C, L, 2)
    whose echo positions may each move within ``tolerance_m`` (module docstring). ``centre_*`` are bounds of
    Phi at the centre from the poses themselves (an allowed flight: a lower bound of the robust maximum)."""
    h2 = model.altitude_m**2
    r, e = float(half_m), float(tolerance_m)
    big_r = r + e  # per coordinate, a_n lies in u_n +- big_r (the box around the cell's offsets and the disc)
    p = np.asarray(centres_m, float)
    u = q_m[:, :, 0] - p[:, 0:1]
    v = q_m[:, :, 1] - p[:, 1:2]
    au, av = np.abs(u), np.abs(v)
    near = np.maximum(np.hypot(np.maximum(au - r, 0.0), np.maximum(av - r, 0.0)) - e, 0.0)
    far = np.hypot(au + r, av + r) + e
    t_lo, t_hi = near * near + h2, far * far + h2
    rel = 64.0 * EPS * model.localization_slots**2
    a_int = [(u - big_r, u + big_r), (v - big_r, v + big_r)]  # a_n,x and a_n,y over the set

    # trace J: ranges of g, its slope g'(t), and dtr/da_n = g'(t_n) 2 a_n; dtr/dsigma = -sum_n dtr/da_n
    g_peak = trace_term(model, np.clip(peak_t_m2(model), t_lo, t_hi))
    g_low = np.minimum(trace_term(model, t_lo), trace_term(model, t_hi))
    inv_lo, inv_hi = 1.0 / t_hi, 1.0 / t_lo
    (pos_lo, neg_lo), (pos_hi, neg_hi) = trace_slope_parts(model, inv_lo), trace_slope_parts(model, inv_hi)
    gp = (pos_lo - neg_hi, pos_hi - neg_lo)  # g' = pos - neg, both parts decreasing in t (as in bounds.py)
    dtr_a = [iv.mul(gp, iv.scale(a_int[k], 2.0)) for k in (0, 1)]  # (C, L) per slot
    dtr_s = [iv.neg(iv.sum_last(dtr_a[k])) for k in (0, 1)]

    # det J: pair terms with the widened cross products
    i, j = pair_indices(model.localization_slots)
    inc_i, inc_j = pair_incidence(model.localization_slots)
    w = (weight(model, t_hi), weight(model, t_lo))
    wp = (weight_slope(model, t_lo), weight_slope(model, t_hi))
    ui, uj, vi, vj = u[:, i], u[:, j], v[:, i], v[:, j]
    a, b = ui * vj, uj * vi
    c_c = a - b
    norm_i, norm_j = np.hypot(ui, vi), np.hypot(uj, vj)
    rad = (r * (np.abs(vi - vj) + np.abs(uj - ui)) + e * (norm_i + norm_j + 2.0 * math.sqrt(2.0) * r) + e * e
           + 4.0 * EPS * (np.abs(a) + np.abs(b)))
    c_int = (c_c - rad, c_c + rad)
    cc2 = iv.square(c_int)
    wi, wj = (w[0][:, i], w[1][:, i]), (w[0][:, j], w[1][:, j])
    ww = (wi[0] * wj[0], wi[1] * wj[1])
    det_nat = ((ww[0] * cc2[0]).sum(1), (ww[1] * cc2[1]).sum(1))
    big_a = tuple((wj[k] * cc2[k]) @ inc_i + (wi[k] * cc2[k]) @ inc_j for k in (0, 1))
    wpa = (wp[0] * big_a[1], wp[1] * big_a[0])  # w'_n A_n: negative times positive, (C, L)
    # d det/d sigma: sum_n w'_n A_n (-2 a_n) + 2 sum_pairs w_i w_j c_ij dc_ij/dsigma, dc/dsigma within +- 2 eps of
    # its value at eps = 0
    dcs = [(vi - vj - 2.0 * e, vi - vj + 2.0 * e), (uj - ui - 2.0 * e, uj - ui + 2.0 * e)]
    ddet_s = []
    for k in (0, 1):
        first = iv.neg(iv.sum_last(iv.mul(wpa, iv.scale(a_int[k], 2.0))))
        second = iv.sum_last(iv.mul_pos(iv.mul(c_int, dcs[k]), ww))
        ddet_s.append(iv.add(first, iv.scale(second, 2.0)))
    # d det/d a_n: w'_n A_n 2 a_n + 2 sum_{pairs with n} w_i w_j c_ij dc_ij/da_n
    ajy, ajx = (a_int[1][0][:, j], a_int[1][1][:, j]), (a_int[0][0][:, j], a_int[0][1][:, j])
    aiy, aix = (a_int[1][0][:, i], a_int[1][1][:, i]), (a_int[0][0][:, i], a_int[0][1][:, i])
    wc = lambda d: iv.mul_pos(iv.mul(c_int, d), ww)  # noqa: E731 (w_i w_j c_ij times a slope, per pair)
    to_slots = lambda x_i, x_j: (x_i[0] @ inc_i + x_j[0] @ inc_j, x_i[1] @ inc_i + x_j[1] @ inc_j)  # noqa: E731
    pair_x = to_slots(wc(ajy), wc(iv.neg(aiy)))  # dc/da_i,x = a_j,y; dc/da_j,x = -a_i,y
    pair_y = to_slots(wc(iv.neg(ajx)), wc(aix))  # dc/da_i,y = -a_j,x; dc/da_j,y = a_i,x
    ddet_a = [iv.add(iv.mul(wpa, iv.scale(a_int[k], 2.0)), iv.scale(pair, 2.0)) for k, pair in ((0, pair_x), (1, pair_y))]

    # ranges (natural intersected with mean-value), gradients of Phi, the bound
    tr_c, det_c = _point(model, u, v, i, j, rel)
    disc = lambda gx, gy: e * np.hypot(iv.magnitude(gx), iv.magnitude(gy)).sum(1)  # noqa: E731 (eps sum_n max |G_n|)
    tr_rad = r * (iv.magnitude(dtr_s[0]) + iv.magnitude(dtr_s[1])) + disc(*dtr_a)
    det_rad = r * (iv.magnitude(ddet_s[0]) + iv.magnitude(ddet_s[1])) + disc(*ddet_a)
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

        def phi_slope(dtr, ddet):
            """Interval of dPhi = (dtr det - tr ddet) / det^2 (any trailing shape of the slopes)."""
            ext = (lambda x: (x[0][:, None], x[1][:, None])) if dtr[0].ndim == 2 else (lambda x: x)
            return iv.sub(iv.mul_pos(dtr, ext(inv_d)), iv.mul_pos(iv.mul_pos(ddet, ext(tr)), ext(inv_d2)))

        grads = [phi_slope(dtr_s[k], ddet_s[k]) for k in (0, 1)]
        moves = disc(*[phi_slope(dtr_a[k], ddet_a[k]) for k in (0, 1)])
        upper = np.where(pos_det, np.minimum(tr[1] / d_lo, centre_hi + _linear_max(grads, r, verts) + moves), np.inf)
        off = [np.where(g[0] >= 0.0, r, np.where(g[1] <= 0.0, -r, r * (g[1] + g[0]) / np.where(g[1] > g[0], g[1] - g[0], 1.0)))
               for g in grads]
        tr_b, det_b = _point(model, u - off[0][:, None], v - off[1][:, None], i, j, rel)
        at_b = np.where(det_b[0] > 0.0, tr_b * (1.0 + rel) / np.where(det_b[0] > 0.0, det_b[0], 1.0), np.inf)
        upper = np.where(pos_det, np.minimum(upper, at_b + _linear_max(grads, r, verts, off) + moves), np.inf)
        upper = np.where(verts.empty, -np.inf, upper)
        below = np.zeros(p.shape[0], bool)
        if level_m2 is not None:
            lam = np.asarray(level_m2, float)
            ok = np.isfinite(lam) & (lam > 0.0)
            lam = np.where(ok, lam, 1.0)
            gf = [iv.sub(dtr_s[k], (lam * ddet_s[k][0], lam * ddet_s[k][1])) for k in (0, 1)]
            lam2 = lam[:, None]
            gf_a = [iv.sub(dtr_a[k], (lam2 * ddet_a[k][0], lam2 * ddet_a[k][1])) for k in (0, 1)]
            f_hi = np.minimum(tr[1] - lam * det[0],
                              tr_c * (1.0 + rel) - lam * det_c[0] + _linear_max(gf, r, verts) + disc(*gf_a))
            below = ok & (f_hi + SAFETY * (tr[1] + lam * det[1]) <= 0.0)
    if level_m2 is not None:  # the Taylor test where the interval forms did not already decide
        todo = np.flatnonzero(ok & ~below & ~(upper * (1.0 + SAFETY) <= lam) & ~verts.empty)
        if todo.size:
            below[todo] = taylor_below_level(model, q_m[todo], p[todo], r, e, lam[todo],
                                             None if cut is None else cut.subset(todo))
    return CellBounds(upper * (1.0 + SAFETY), centre_lo, centre_hi, below)


def taylor_below_level(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float, tolerance_m: float,
                       level_m2: np.ndarray, cut: Cut | None = None) -> np.ndarray:
    """Per cell, True where ``trace J - level det J <= 0`` (so Phi <= level) is proven for every target of the cell
    (or of its cut) and every displacement within ``tolerance_m``: a second-order Taylor model in the offsets.

    ``f(sigma, delta) = trace - lambda det`` at offsets ``a_n = u_n - sigma + delta_n`` is at most ``f(0) +
    max_sigma grad_sigma f(0) . sigma + eps sum_n |grad_n f(0)| + rho^2 / 2 sum_{n,m} |H_nm|`` with exact slopes at
    the centre, ``rho = eps + sqrt(2) r`` (every offset moves at most rho) and ``|H_nm|`` bounds of the norms of the
    2 x 2 Hessian blocks over the whole set (``_second_order_proves``): the Lagrange remainder along the segment, and
    ``|e^T H e| <= sum |e_n| |H_nm| |e_m|``. Its excess over the true worst case is second order in rho, where
    the interval slopes of ``robust_cell_bounds`` leave a first-order excess."""
    lam = np.asarray(level_m2, float)
    return taylor_ladder(model, q_m, centres_m, half_m, tolerance_m, lam[:, None], cut) == 0


def taylor_ladder(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float, tolerance_m: float,
                  levels_m2: np.ndarray, cut: Cut | None = None) -> np.ndarray:
    """``taylor_below_level`` at the levels ``levels_m2`` (C, K) of each cell, tried in their order: per cell the
    index of the first level proven, -1 where none is. The same test at every level; what does not depend on the
    level (the values and slopes at the centre, the cut's vertices, the interval Hessian's parts: ``hessian.py``)
    is evaluated once, so a ladder of K levels costs little more than one (the gap's ladder in ``certify``)."""
    r, e = float(half_m), float(tolerance_m)
    rho = e + math.sqrt(2.0) * r
    p = np.asarray(centres_m, float)
    levels = np.asarray(levels_m2, float)
    u = q_m[:, :, 0] - p[:, 0:1]
    v = q_m[:, :, 1] - p[:, 1:2]
    rel = 64.0 * EPS * model.localization_slots**2
    i, j = pair_indices(model.localization_slots)
    tr_c, det_c = _point(model, u, v, i, j, rel)
    dtr, ddet = fim_position_slopes(model, u, v)  # (C, L, 2) each
    verts = _cut_vertices(r, p, cut)
    out = np.full(p.shape[0], -1)
    parts, at = None, np.full(p.shape[0], -1)  # the Hessian's parts of the rows that needed them; row -> its index
    for k in range(levels.shape[1]):
        lam = levels[:, k]
        gf = dtr - lam[:, None, None] * ddet
        gs = -gf.sum(1)  # d f / d sigma (C, 2)
        lin = _linear_max([(gs[:, 0], gs[:, 0]), (gs[:, 1], gs[:, 1])], r, verts)
        moves = e * np.linalg.norm(gf, axis=-1).sum(1)
        first = tr_c * (1.0 + rel) - lam * det_c[0] + lin + moves
        # the second-order part only adds: rows whose first-order part is negative (and not yet proven)
        todo = np.flatnonzero(np.isfinite(first) & (first < 0.0) & ~verts.empty & (out < 0))
        if not todo.size:
            continue
        new = todo[at[todo] < 0]
        if new.size:  # the Hessian's parts, once per row (the first level whose first-order part lets it prove)
            fresh = hessian_parts(model, u[new], v[new], rho)
            at[new] = np.arange(new.size) + (0 if parts is None else parts.size)
            parts = fresh if parts is None else parts.joined(fresh)
        base = tr_c[todo] + lam[todo] * det_c[1][todo] + r * np.abs(gs[todo]).sum(1) + moves[todo]  # rounding scale
        idx = at[todo]
        whole = idx.size == parts.size and np.array_equal(idx, np.arange(idx.size))  # one level: no copy
        lo, hi = assemble(parts if whole else parts.rows(idx), lam[todo])
        proven = _second_order_proves(lo, hi, model.localization_slots, rho, first[todo], base)
        out[todo[proven]] = k
    return out


def split_displacements_below_level(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float,
                                    tolerance_m: float, level_m2: np.ndarray, cut: Cut | None = None,
                                    piece_budget: int = PIECES_PER_CELL, max_depth: int = PIECE_DEPTH,
                                    centre_in_d: np.ndarray | None = None
                                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cell, True where ``Phi <= level`` is proven for every target of the cell (or its cut) and every choice of
    the window's L echo positions in their discs, by branch and bound over the displacement discs.

    A *piece* is one box per slot, ``delta_n in c_n + [-b_n, b_n]^2``, intersected with the slot's disc ``|delta_n|
    <= eps``; the first piece of a cell is the whole disc (``c = 0``, ``b = eps``). Each piece is judged by
    ``_piece_below_level`` (the second-order Taylor model of ``taylor_below_level`` expanded at the piece's
    centres, with per-slot radii); a piece not proven is split in four on the slot whose term contributes the
    widest remainder (``b -> b / 2``, the four quarter boxes), children whose box misses the disc are dropped (the
    others still cover the parent's part of the disc), until every piece of the cell is proven, the cell would
    hold more than ``piece_budget`` open pieces, have judged ``EVALUATIONS_PER_PIECE_BUDGET`` times that many, or
    ``max_depth`` splits were made (then False: undecided). Whole-array numpy over cells x pieces; the loop is over
    depths only.

    Where ``centre_in_d`` (C,) says the cell's centre is a point of D, each open piece also gives a flight: its
    boxes' corners that the linearisation favours, pulled into the discs; a rigorous lower bound of Phi there is an
    attained value, and a cell whose attained value exceeds the level stops (it cannot be proven), as does one
    within ``HOPELESS_FRACTION`` below it (its proof would need pieces finer than the budget allows). Returns (proven
    (C,), the best attained value per cell (C,) (-inf: none), its echo positions (C, L, 2))."""
    e = float(tolerance_m)
    nc, window = q_m.shape[0], q_m.shape[1]
    proven = np.zeros(nc, bool)
    best = np.full(nc, -np.inf)
    best_q = np.array(q_m, float)
    if nc == 0 or e <= 0.0:
        return proven, best, best_q
    in_d = np.zeros(nc, bool) if centre_in_d is None else np.asarray(centre_in_d, bool)
    judged = np.zeros(nc, int)
    p = np.asarray(centres_m, float)
    lam_all = np.asarray(level_m2, float)
    owner = np.arange(nc)
    pc = np.zeros((nc, window, 2))
    pb = np.full((nc, window), e)
    for depth in range(max_depth + 1):
        # depth 0, the whole discs: ``taylor_below_level``'s test (what the caller already tried), the shares only
        ok, contrib, _, probe = _piece_below_level(model, q_m[owner], p[owner], half_m, e, lam_all[owner], pc, pb,
                                                   None if cut is None else cut.subset(owner), shares_only=depth == 0)
        judged += np.bincount(owner, minlength=nc)
        open_ = ~ok
        look = np.flatnonzero(open_ & in_d[owner] & (depth > 0))
        if look.size:  # the flights the open pieces point at: attained values
            q_look = q_m[owner[look]] + probe[look]
            val = crb_bounds_of_positions(model, q_look, p[owner[look]])[0]
            top, arg = segment_argmax(owner[look], val, nc)
            better = top > best
            best[better], best_q[better] = top[better], q_look[arg[better]]
        n_open = np.bincount(owner[open_], minlength=nc)
        had = np.bincount(owner, minlength=nc) > 0
        proven |= had & (n_open == 0)  # every piece of the cell proven at this depth (the others were before)
        # a cell with open pieces stops (undecided) when a flight comes near the level or its budget is spent
        hopeless = (best > lam_all * (1.0 - HOPELESS_FRACTION)) | (judged >= EVALUATIONS_PER_PIECE_BUDGET * piece_budget)
        open_ &= ~hopeless[owner]
        if depth == max_depth or not np.any(open_):
            break
        owner, pc, pb, contrib = owner[open_], pc[open_], pb[open_], contrib[open_]
        k = np.argmax(np.where(np.isfinite(contrib), contrib, np.inf), axis=1)  # the slot to split, per piece
        rows = np.arange(owner.size)
        half_new = 0.5 * pb[rows, k]
        owner = np.repeat(owner, 4)
        pc = np.repeat(pc, 4, axis=0)
        pb = np.repeat(pb, 4, axis=0)
        k4, rows4 = np.repeat(k, 4), np.arange(owner.size)
        pc[rows4, k4] += np.tile(_QUARTERS, (rows.size, 1)) * np.repeat(half_new, 4)[:, None]
        pb[rows4, k4] = np.repeat(half_new, 4)
        # keep the children whose box meets the disc |delta| <= eps (the nearest point of the box to the pose)
        near = np.maximum(np.abs(pc[rows4, k4]) - pb[rows4, k4, None], 0.0)
        meets = np.hypot(near[:, 0], near[:, 1]) <= e * (1.0 + 1e-12)
        owner, pc, pb = owner[meets], pc[meets], pb[meets]
        over = np.bincount(owner, minlength=nc) > piece_budget  # too many pieces: the cell stays undecided
        keep = ~over[owner]
        owner, pc, pb = owner[keep], pc[keep], pb[keep]
        if owner.size == 0:
            break
    return proven & ~(best > lam_all), best, best_q


def segment_argmax(keys: np.ndarray, vals: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per key, the largest value and the index of one row that has it (-inf, 0 for absent keys)."""
    best = np.full(n, -np.inf)
    arg = np.zeros(n, int)
    if keys.size:
        order = np.lexsort((vals, keys))
        ks = keys[order]
        last = order[np.r_[ks[1:] != ks[:-1], True]]
        best[keys[last]] = vals[last]
        arg[keys[last]] = last
    return best, arg


def _piece_below_level(model: Model, q_m: np.ndarray, centres_m: np.ndarray, half_m: float, tolerance_m: float,
                       level_m2: np.ndarray, piece_centre_m: np.ndarray, piece_half_m: np.ndarray,
                       cut: Cut | None = None, shares_only: bool = False
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``taylor_below_level`` on pieces: per row, the cell ``|s - centres| <= half`` and the echo positions
    ``q_n + delta_n`` with ``delta_n`` in the box ``piece_centre[n] +- piece_half[n]`` and in the disc ``|delta_n|
    <= eps``. Returns (proven (P,), the slots' shares of the remainder (P, L), the bound of ``f = trace - level det``
    over the piece (P,), before the rounding allowance that ``proven`` adds, and a displacement (P, L, 2) in the
    discs: per slot the corner of its box that the linearisation of f favours, pulled into the disc).

    Expanded at the offsets ``u_n = q_n + c_n - p`` (c the piece's centre, as rounded: ``d = fl(q + c) - q``):
    ``f <= f(u) + max_sigma grad_sigma f . sigma + sum_n max_{delta_n} grad_n f . (delta_n - d_n) + 1/2 sum_{n,m}
    rho_n rho_m |H_nm|``, where the displacement's linear term is the smaller of its maximum over the box
    (``b_n (|g_x| + |g_y|)``) and over the disc (``eps |g_n| - g_n . d_n``), ``rho_n = min(sqrt(2) b_n, eps + |d_n|)
    + sqrt(2) r`` bounds how far slot n's offset moves, and the Hessian blocks are bounded over the box ``a_n in
    u_n +- rho_n`` (``_hessian_interval``; the spectral form ``lambda_max(M)^+ sum rho_n^2 + rho^T |Rad| rho`` when
    smaller). b and eps are widened by the rounding of the shifted positions. The share of slot n is ``(rho_n -
    sqrt(2) r) (|H| rho)_n``: what halving its box removes, roughly. ``shares_only``: the shares, nothing proven."""
    r, e = float(half_m), float(tolerance_m)
    p = np.asarray(centres_m, float)
    lam = np.asarray(level_m2, float)
    qs = q_m + piece_centre_m
    d = qs - q_m
    slack = 8.0 * EPS * (np.abs(q_m).max(axis=(1, 2)) + e)[:, None]  # (P, 1): rounding of q + c and of d
    e_s = e + slack
    b_s = piece_half_m + slack
    u = qs[:, :, 0] - p[:, 0:1]
    v = qs[:, :, 1] - p[:, 1:2]
    window = model.localization_slots
    rel = 64.0 * EPS * window**2
    i, j = pair_indices(window)
    tr_c, det_c = _point(model, u, v, i, j, rel)
    dtr, ddet = fim_position_slopes(model, u, v)  # (P, L, 2) each
    gf = dtr - lam[:, None, None] * ddet
    gs = -gf.sum(1)
    verts = _cut_vertices(r, p, cut)
    lin = _linear_max([(gs[:, 0], gs[:, 0]), (gs[:, 1], gs[:, 1])], r, verts)
    box_lin = b_s * (np.abs(gf[..., 0]) + np.abs(gf[..., 1]))
    disc_lin = e_s * np.linalg.norm(gf, axis=-1) - (gf * d).sum(-1) + np.linalg.norm(gf, axis=-1) * slack
    moves = np.minimum(box_lin, disc_lin).sum(1)
    first = tr_c * (1.0 + rel) - lam * det_c[0] + lin + moves
    rho = np.minimum(math.sqrt(2.0) * b_s, e_s + np.hypot(d[..., 0], d[..., 1])) + math.sqrt(2.0) * r
    lo, hi = _hessian_interval(model, u, v, rho, lam)
    nc = u.shape[0]
    blocks = _block_norms
    quad = lambda b, k: np.einsum("pn,pnm,pm->p", rho[k], b, rho[k])  # noqa: E731 (rho^T B rho, rows k)
    b_mag = blocks(np.maximum(np.abs(lo), np.abs(hi)))  # (P, L, L) norms of the blocks' magnitudes
    with np.errstate(invalid="ignore"):
        contrib = (rho - math.sqrt(2.0) * r) * np.einsum("pnm,pm->pn", b_mag, rho)
    ok = np.zeros(nc, bool)
    if shares_only:
        return ok, contrib, np.full(nc, np.inf), np.zeros_like(piece_centre_m)
    every = np.arange(nc)
    second = 0.5 * quad(b_mag, every)
    second = np.where(np.isfinite(second), second, np.inf)
    base = tr_c + lam * det_c[1] + r * np.abs(gs).sum(1) + moves  # rounding scale, without the remainder
    with np.errstate(invalid="ignore"):
        # the spectral form (an eigenvalue per row) only where the magnitudes do not prove it and could:
        # spectral >= rho^T |Rad| rho / 2
        k = np.flatnonzero(np.isfinite(first) & ~verts.empty & ~(first + second + 1e3 * SAFETY * (base + second) <= 0.0))
        if k.size:
            mid, rad = 0.5 * (lo[k] + hi[k]), 0.5 * (hi[k] - lo[k])
            part = 0.5 * quad(blocks(rad), k)
            k2 = np.flatnonzero(first[k] + part < 0.0)
            if k2.size:
                top = np.linalg.eigvalsh(0.5 * (mid[k2] + np.swapaxes(mid[k2], 1, 2)))[:, -1]
                spectral = 0.5 * np.maximum(top, 0.0) * (rho[k[k2]] ** 2).sum(1) + part[k2]
                rows = k[k2]
                second[rows] = np.minimum(second[rows], np.where(np.isfinite(spectral), spectral, np.inf))
        f_hi = first + second
        ok = np.isfinite(f_hi) & (f_hi + 1e3 * SAFETY * (base + second) <= 0.0) & ~verts.empty
    # the flight this piece points at: per slot the box corner that the linearisation of f favours, in the disc
    probe = piece_centre_m + piece_half_m[..., None] * np.sign(gf)
    norm = np.hypot(probe[..., 0], probe[..., 1])
    probe = probe * np.minimum(1.0, e * INSIDE_DISC / np.where(norm > 0.0, norm, 1.0))[..., None]
    return ok, contrib, np.where(verts.empty, -np.inf, np.where(np.isnan(f_hi), np.inf, f_hi)), probe


def _second_order_proves(lo: np.ndarray, hi: np.ndarray, window: int, rho: float, first: np.ndarray,
                         base: np.ndarray) -> np.ndarray:
    """Per row, True where ``first + Q + 1e3 SAFETY (base + Q) <= 0`` (finite) for ``Q`` the bound of
    ``e^T H e / 2`` below: ``taylor_below_level``'s test, ``first`` its first-order part, ``base`` its rounding
    scale without the remainder.

    ``Q`` is an upper bound of ``e^T H e / 2`` for the Hessian H of ``f = trace J - lam det J`` in the offsets, over
    every offsets within ``rho`` of (u, v) (each ``|a_n - (u_n, v_n)| <= rho``) and every ``|e_n| <= rho``.
    (lo, hi), (C, 2L, 2L) for windows of L = ``window`` slots, is H in interval arithmetic over the box ``a_n in
    (u_n, v_n) +- rho`` (``hessian.py``, which also gives its formulas), H = M + [-Rad, Rad] with M the midpoint, and
    ``e^T H e <= L rho^2 max(lambda_max(M), 0) + rho^2 sum_{n,m} |Rad_nm|_F`` or, by the triangle inequality on the
    blocks, ``rho^2 sum_{n,m} |H_nm|_F``: the smaller. The test is monotone in Q, so the block form is tried first
    and the spectral form (an eigenvalue per row, most of the cost) only on the rows it leaves and could prove (it
    is at least ``rho^2 sum |Rad_nm|_F / 2``): the same decisions as the smaller of the two everywhere."""
    nc = lo.shape[0]
    blocks = lambda x: _block_norms(x).sum(axis=(1, 2))  # noqa: E731
    coef = 0.5 * rho * rho

    def proves(rows: np.ndarray, second: np.ndarray) -> np.ndarray:
        second = np.where(np.isfinite(second), second, np.inf)
        f_hi = first[rows] + second
        return np.isfinite(f_hi) & (f_hi + 1e3 * SAFETY * (base[rows] + second) <= 0.0)

    every = np.arange(nc)
    by_blocks = coef * blocks(np.maximum(np.abs(lo), np.abs(hi)))
    ok = proves(every, by_blocks)
    k = np.flatnonzero(~ok)
    if k.size:
        rad_k = blocks(0.5 * (hi[k] - lo[k]))
        with np.errstate(invalid="ignore"):
            could = ~(first[k] + coef * rad_k > 0.0)  # the spectral form is at least this: it cannot prove the others
        k, rad_k = k[could], rad_k[could]
    if k.size:
        mid = 0.5 * (lo[k] + hi[k])
        with np.errstate(invalid="ignore"):
            top = np.linalg.eigvalsh(0.5 * (mid + np.swapaxes(mid, 1, 2)))[:, -1]
        spectral = window * np.maximum(top, 0.0) + rad_k
        # coef * min(spectral, blocks) is min(coef * spectral, coef * blocks) exactly (rounding is monotone)
        ok[k] = proves(k, np.minimum(coef * np.where(np.isfinite(spectral), spectral, np.inf), by_blocks[k]))
    return ok


def _block_norms(x: np.ndarray) -> np.ndarray:
    """The Frobenius norms of the 2 x 2 blocks of (C, 2L, 2L) matrices, (C, L, L): ``sqrt((x_00^2 + x_01^2) +
    (x_10^2 + x_11^2))`` per block, in the order numpy's reduction over both block axes adds them (the same bits as
    ``(x.reshape(C, L, 2, L, 2) ** 2).sum(axis=(2, 4))``, several times faster on these small blocks)."""
    sq = x * x
    return np.sqrt((sq[:, 0::2, 0::2] + sq[:, 0::2, 1::2]) + (sq[:, 1::2, 0::2] + sq[:, 1::2, 1::2]))


position_slopes = crb_position_gradient  # Phi and dPhi/dq_n of windows of echo positions (``model.crb``)


def worst_displacements(model: Model, q_m: np.ndarray, targets_m: np.ndarray, tolerance_m: float,
                        steps: int = ASCENT_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Displaced echo positions (R, L, 2), each within ``tolerance_m`` of ``q_m``, that locally maximise Phi at the
    targets, and a rigorous lower bound of Phi there (R,) (module docstring; the best of the steps is kept)."""
    e = float(tolerance_m) * INSIDE_DISC
    best_q = np.array(q_m, float)
    best = crb_bounds_of_positions(model, best_q, targets_m)[0]
    if e <= 0.0:
        return best_q, best
    cur = best_q.copy()
    for _ in range(steps):
        _, g = position_slopes(model, cur, targets_m)
        norm = np.linalg.norm(g, axis=-1, keepdims=True)
        ok = np.isfinite(norm) & (norm > 0.0)
        step = np.where(ok, g / np.where(ok, norm, 1.0), 0.0)
        cur = q_m + e * step
        val = crb_bounds_of_positions(model, cur, targets_m)[0]
        better = val > best
        best[better], best_q[better] = val[better], cur[better]
    return best_q, best
