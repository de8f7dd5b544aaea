"""The interval Hessian of ``f = trace J - lam det J`` in a window's offsets, over a box of offsets.

``robust.taylor_below_level`` and ``robust._piece_below_level`` bound the Taylor remainder of f with it. The offsets
are ``a_n = (u_n, v_n) + e_n``, ``|e_n|_inf <= rho_n`` (``rho`` a number or (C, L) per slot). The formulas
(``robust._second_order_proves``): trace, per slot, ``H_nn = 4 g'' a a^T + 2 g' I`` with ``g = w (t - H^2)``;
det, per pair (i, j), ``P = w_i w_j c^2`` with ``c = cross(a_i, a_j)``, ``p_i = (a_j,y, -a_j,x)``, ``p_j =
(-a_i,y, a_i,x)``, ``R = [[0, 1], [-1, 0]]``:

* ``H_ii = w_j (c^2 (4 w_i'' a_i a_i^T + 2 w_i' I) + 4 w_i' c (a_i p_i^T + p_i a_i^T)) + 2 w_i w_j p_i p_i^T``
  (``H_jj`` the same with i and j exchanged),
* ``H_ij = 4 w_i' w_j' c^2 a_i a_j^T + 4 w_i w_j' c p_i a_j^T + 4 w_i' w_j c a_i p_j^T + 2 w_i w_j (p_i p_j^T +
  c R)``.

Every geometric product in them is one of a slot's own (``a_n a_n^T``, and ``p p^T`` of the other slot's) or one
of the four cross products of a pair (``a_i,x a_j,x``, ``a_i,x a_j,y``, ``a_i,y a_j,x``, ``a_i,y a_j,y``), up to a
sign: they are evaluated once here (a product with a negated factor is the negated product, exactly), and the
weights' signs (w > 0, w' < 0, w'' > 0, c^2 >= 0) pick the corners of a product without comparing all four. The
result is the same interval, bit for bit, as the entry-by-entry evaluation it replaced (``test_robust.py``), in
about 0.8 of its time; most of what is left is numpy's passes over the (C, L(L-1)/2) arrays.

``hessian_parts`` holds what does not depend on lam (the trace's blocks, the det's diagonal sums and pair blocks),
``assemble`` puts them together for one lam per row: the gap ladder tries several levels on the same cells.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_isac_ros.certificate import intervals as iv
from uav_isac_ros.certificate.terms import EPS, pair_indices
from uav_isac_ros.model.crb import pair_incidence, slot_weight_curvatures, slot_weight_slopes, slot_weights
from uav_isac_ros.model.system import Model

Sym = tuple[iv.Interval, iv.Interval, iv.Interval]  # a symmetric 2 x 2 interval matrix as (xx, xy, yy)


@dataclass(frozen=True)
class HessianParts:
    """The lam-free parts of the interval Hessian of ``f = trace - lam det`` for C rows (windows of L slots)."""

    trace: Sym  # the trace's diagonal blocks, entries (C, L)
    det_diagonal: Sym  # the det's diagonal blocks, summed over the pairs of each slot, entries (C, L)
    det_pairs: tuple[tuple[iv.Interval, iv.Interval], tuple[iv.Interval, iv.Interval]]  # block (i, j) per pair (C, P)
    window: int

    @property
    def size(self) -> int:
        return self.trace[0][0].shape[0]

    def joined(self, other: "HessianParts") -> "HessianParts":
        """These rows, then ``other``'s."""
        cat = lambda x, y: (np.concatenate((x[0], y[0])), np.concatenate((x[1], y[1])))  # noqa: E731
        return HessianParts(tuple(cat(x, y) for x, y in zip(self.trace, other.trace)),
                            tuple(cat(x, y) for x, y in zip(self.det_diagonal, other.det_diagonal)),
                            tuple(tuple(cat(x, y) for x, y in zip(ra, rb)) for ra, rb in zip(self.det_pairs, other.det_pairs)),
                            self.window)

    def rows(self, keep: np.ndarray) -> "HessianParts":
        """The parts of the rows ``keep`` (an index or mask)."""
        pick = lambda x: (x[0][keep], x[1][keep])  # noqa: E731
        return HessianParts(tuple(pick(e) for e in self.trace), tuple(pick(e) for e in self.det_diagonal),
                            tuple(tuple(pick(e) for e in row) for row in self.det_pairs), self.window)


def hessian_interval(model: Model, u: np.ndarray, v: np.ndarray, rho, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The interval Hessian (lo, hi), (C, 2L, 2L), of ``f = trace J - lam det J`` (lam > 0, (C,)) in the offsets over
    the box ``a_n in (u_n, v_n) +- rho_n``; slot n at rows and columns 2n, 2n + 1."""
    return assemble(hessian_parts(model, u, v, rho), lam)


def hessian_parts(model: Model, u: np.ndarray, v: np.ndarray, rho) -> HessianParts:
    """The lam-free parts of ``hessian_interval`` (module docstring)."""
    h2 = model.altitude_m**2
    window = model.localization_slots
    norm_u = np.hypot(u, v)
    t_lo = np.maximum(norm_u - rho, 0.0) ** 2 + h2
    t_hi = (norm_u + rho) ** 2 + h2
    # the model's w, w', w'' at the ends of the range of t (w > 0 decreasing, w' < 0 increasing, w'' > 0 decreasing)
    w = (slot_weights(model, t_hi), slot_weights(model, t_lo))
    w1 = (slot_weight_slopes(model, t_lo), slot_weight_slopes(model, t_hi))
    w2 = (slot_weight_curvatures(model, t_hi), slot_weight_curvatures(model, t_lo))
    s2 = (t_lo - h2, t_hi - h2)  # |a|^2 >= 0
    g1 = iv.add(iv.mul_neg_pos(w1, s2), w)
    g2 = iv.add(iv.mul_pos_pos(w2, s2), iv.times(w1, 2.0))
    ax, ay = (u - rho, u + rho), (v - rho, v + rho)
    mul, add = iv.mul, iv.add
    # per slot: a a^T (squares where an entry is one: tighter), and the plain self products p q^T uses
    sxx, sxy, syy = iv.square(ax), mul(ax, ay), iv.square(ay)
    gxx, gyy = mul(ax, ax), mul(ay, ay)
    k4, k2 = iv.times(g2, 4.0), iv.times(g1, 2.0)
    trace = (add(iv.mul_pos(k4, sxx), k2), mul(sxy, k4), add(iv.mul_pos(k4, syy), k2))
    i, j = pair_indices(window)
    sub = lambda x, k: (x[0][:, k], x[1][:, k])  # noqa: E731
    axi, ayi, axj, ayj = sub(ax, i), sub(ay, i), sub(ax, j), sub(ay, j)
    xxx, xxy, xyx, xyy = mul(axi, axj), mul(axi, ayj), mul(ayi, axj), mul(ayi, ayj)  # the pair's cross products
    c0 = u[:, i] * v[:, j] - u[:, j] * v[:, i]
    if np.ndim(rho) == 0:
        crad = rho * (norm_u[:, i] + norm_u[:, j]) + rho * rho
    else:  # |cross(u_i + e_i, u_j + e_j) - cross(u_i, u_j)| <= |e_i| |u_j| + |u_i| |e_j| + |e_i| |e_j|
        crad = rho[:, i] * norm_u[:, j] + norm_u[:, i] * rho[:, j] + rho[:, i] * rho[:, j]
    crad = crad + 4.0 * EPS * (np.abs(u[:, i] * v[:, j]) + np.abs(u[:, j] * v[:, i]))
    c = (c0 - crad, c0 + crad)
    c2 = iv.square(c)
    wi, wj, w1i, w1j, w2i, w2j = (sub(x, k) for x, k in ((w, i), (w, j), (w1, i), (w1, j), (w2, i), (w2, j)))
    e2 = iv.times(iv.mul_pos_pos(wi, wj), 2.0)  # 2 w_i w_j
    s_i = (sub(sxx, i), sub(sxy, i), sub(syy, i))
    s_j = (sub(sxx, j), sub(sxy, j), sub(syy, j))

    def diag_block(w1_self, w2_self, w_other, s_self, pair: Sym, p_own: Sym) -> Sym:
        """``w_other (c^2 (4 w'' a a^T + 2 w' I) + 4 w' c pair) + 2 w_i w_j p_own``, pair = a p^T + p a^T."""
        a = iv.times(iv.mul_pos_pos(w2_self, c2), 4.0)
        b = iv.times(iv.mul_neg_pos(w1_self, c2), 2.0)
        d = iv.times(iv.mul_neg(c, w1_self), 4.0)
        inner = (add(iv.mul_pos_pos(s_self[0], a), b), iv.mul_pos(s_self[1], a), add(iv.mul_pos_pos(s_self[2], a), b))
        total = tuple(iv.mul_pos(add(x, mul(y, d)), w_other) for x, y in zip(inner, pair))
        own = (iv.mul_pos_pos(p_own[0], e2), iv.neg(iv.mul_pos(p_own[1], e2)), iv.mul_pos_pos(p_own[2], e2))  # xy: -(sxy) e2
        return tuple(add(x, y) for x, y in zip(total, own))

    # a_i p_i^T + p_i a_i^T = (2 Xxy, -Xxx + Xyy, -2 Xyx); p_i p_i^T = (Syy_j, -Sxy_j, Sxx_j)
    h_ii = diag_block(w1i, w2i, wj, s_i, (iv.times(xxy, 2.0), add(iv.neg(xxx), xyy), iv.times(iv.neg(xyx), 2.0)),
                      (s_j[2], s_j[1], s_j[0]))
    # a_j p_j^T + p_j a_j^T = (-2 Xyx, Xxx - Xyy, 2 Xxy); p_j p_j^T = (Syy_i, -Sxy_i, Sxx_i)
    h_jj = diag_block(w1j, w2j, wi, s_j, (iv.times(iv.neg(xyx), 2.0), add(xxx, iv.neg(xyy)), iv.times(xxy, 2.0)),
                      (s_i[2], s_i[1], s_i[0]))
    f1 = iv.times(iv.mul_pos_pos(mul(w1i, w1j), c2), 4.0)  # 4 w_i' w_j' c^2 >= 0
    f2 = iv.times(iv.mul_neg(c, iv.mul_neg_pos(w1j, wi)), 4.0)  # 4 w_i w_j' c
    f3 = iv.times(iv.mul_neg(c, iv.mul_neg_pos(w1i, wj)), 4.0)  # 4 w_i' w_j c
    o2_xy, o2_yy, o2_xx = mul(sub(sxy, j), f2), mul(sub(gyy, j), f2), mul(sub(gxx, j), f2)
    o3_xy, o3_xx, o3_yy = mul(sub(sxy, i), f3), mul(sub(gxx, i), f3), mul(sub(gyy, i), f3)
    terms = (
        ((iv.mul_pos(xxx, f1), iv.mul_pos(xxy, f1)), (iv.mul_pos(xyx, f1), iv.mul_pos(xyy, f1))),  # a_i a_j^T
        ((o2_xy, o2_yy), (iv.neg(o2_xx), iv.neg(o2_xy))),  # p_i a_j^T
        ((iv.neg(o3_xy), o3_xx), (iv.neg(o3_yy), o3_xy)),  # a_i p_j^T
        ((iv.neg(iv.mul_pos(xyy, e2)), iv.mul_pos(add(xxy, c), e2)),  # p_i p_j^T + c R
         (iv.mul_pos(add(xyx, iv.neg(c)), e2), iv.neg(iv.mul_pos(xxx, e2)))),
    )
    pairs = tuple(tuple(add(add(terms[0][r][k], terms[1][r][k]), add(terms[2][r][k], terms[3][r][k])) for k in (0, 1))
                  for r in (0, 1))
    inc_i, inc_j = pair_incidence(window)
    diagonal = tuple((h_ii[e][0] @ inc_i + h_jj[e][0] @ inc_j, h_ii[e][1] @ inc_i + h_jj[e][1] @ inc_j) for e in range(3))
    return HessianParts(trace, diagonal, pairs, window)


def assemble(parts: HessianParts, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The interval Hessian (lo, hi), (C, 2L, 2L), of ``f = trace - lam det`` from its parts, lam > 0 per row."""
    window = parts.window
    i, j = pair_indices(window)
    lam_ = np.asarray(lam, float)[:, None]
    lo = np.zeros((lam_.shape[0], 2 * window, 2 * window))
    hi = np.zeros_like(lo)
    diag = 2 * np.arange(window)
    sym_at = ((0, 1), (1, 2))  # the (xx, xy, yy) entry of row r, column c
    for r in (0, 1):
        for k in (0, 1):
            e = sym_at[r][k]
            lo[:, diag + r, diag + k] = parts.trace[e][0] - lam_ * parts.det_diagonal[e][1]
            hi[:, diag + r, diag + k] = parts.trace[e][1] - lam_ * parts.det_diagonal[e][0]
            o_lo, o_hi = -lam_ * parts.det_pairs[r][k][1], -lam_ * parts.det_pairs[r][k][0]
            lo[:, 2 * i + r, 2 * j + k], hi[:, 2 * i + r, 2 * j + k] = o_lo, o_hi
            lo[:, 2 * j + k, 2 * i + r], hi[:, 2 * j + k, 2 * i + r] = o_lo, o_hi  # the block (j, i) = (i, j)^T
    return lo, hi
