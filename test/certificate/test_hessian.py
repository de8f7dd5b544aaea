"""``certificate/hessian.py``: the interval Hessian of f = trace J - lam det J, its parts, and the ladder that reuses
them (``robust.taylor_ladder``).

The enclosure itself (the interval holds the Hessian at sampled points of its box) is in ``test_robust.py``. Here:
the shared-product evaluation is the entry-by-entry interval evaluation it replaced, bit for bit (that reference is
written out below, product by product, as the formulas read); the parts of some rows are those rows' parts; and the
ladder decides at every level what ``taylor_below_level`` decides there alone.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uav_isac_ros.certificate import intervals as iv
from uav_isac_ros.certificate.hessian import assemble, hessian_interval, hessian_parts
from uav_isac_ros.certificate.robust import taylor_below_level, taylor_ladder
from uav_isac_ros.certificate.terms import EPS, pair_indices
from uav_isac_ros.model.crb import pair_incidence, slot_weight_curvatures, slot_weight_slopes, slot_weights


def reference_hessian(model, u, v, rho, lam):
    """The interval Hessian entry by entry: every product of the formulas (``hessian.py``'s docstring) with
    ``iv.mul`` as written, no product shared, no sign used."""
    h2 = model.altitude_m**2
    window = model.localization_slots
    norm_u = np.hypot(u, v)
    t_lo = np.maximum(norm_u - rho, 0.0) ** 2 + h2
    t_hi = (norm_u + rho) ** 2 + h2
    w = (slot_weights(model, t_hi), slot_weights(model, t_lo))
    w1 = (slot_weight_slopes(model, t_lo), slot_weight_slopes(model, t_hi))
    w2 = (slot_weight_curvatures(model, t_hi), slot_weight_curvatures(model, t_lo))
    s2 = (t_lo - h2, t_hi - h2)
    g1 = iv.add(iv.mul_pos(w1, s2), w)
    g2 = iv.add(iv.mul_pos(w2, s2), iv.scale(w1, 2.0))
    ax, ay = (u - rho, u + rho), (v - rho, v + rho)
    mul, add = iv.mul, iv.add
    neg = lambda x: (-x[1], -x[0])  # noqa: E731
    sym_self = lambda p: (iv.square(p[0]), mul(p[0], p[1]), iv.square(p[1]))  # noqa: E731
    sym_pair = lambda p, q: (iv.scale(mul(p[0], q[0]), 2.0), add(mul(p[0], q[1]), mul(p[1], q[0])),  # noqa: E731
                             iv.scale(mul(p[1], q[1]), 2.0))
    sym_scale = lambda x, k: tuple(mul(e, k) for e in x)  # noqa: E731
    sym_scale_pos = lambda x, k: tuple(iv.mul_pos(e, k) for e in x)  # noqa: E731
    sym_add = lambda x, y: tuple(add(a, b) for a, b in zip(x, y))  # noqa: E731
    sym_eye = lambda k: (k, (np.zeros_like(k[0]), np.zeros_like(k[0])), k)  # noqa: E731
    outer = lambda p, q: [[mul(p[0], q[0]), mul(p[0], q[1])], [mul(p[1], q[0]), mul(p[1], q[1])]]  # noqa: E731
    madd = lambda x, y: [[add(x[r][c], y[r][c]) for c in (0, 1)] for r in (0, 1)]  # noqa: E731
    mscale = lambda x, k: [[mul(x[r][c], k) for c in (0, 1)] for r in (0, 1)]  # noqa: E731
    h_tr = sym_add(sym_scale(sym_self((ax, ay)), iv.scale(g2, 4.0)), sym_eye(iv.scale(g1, 2.0)))
    i, j = pair_indices(window)
    sub = lambda x, k: (x[0][:, k], x[1][:, k])  # noqa: E731
    ai, aj = (sub(ax, i), sub(ay, i)), (sub(ax, j), sub(ay, j))
    pi, pj = (aj[1], neg(aj[0])), (neg(ai[1]), ai[0])
    c0 = u[:, i] * v[:, j] - u[:, j] * v[:, i]
    if np.ndim(rho) == 0:
        crad = rho * (norm_u[:, i] + norm_u[:, j]) + rho * rho
    else:
        crad = rho[:, i] * norm_u[:, j] + norm_u[:, i] * rho[:, j] + rho[:, i] * rho[:, j]
    crad = crad + 4.0 * EPS * (np.abs(u[:, i] * v[:, j]) + np.abs(u[:, j] * v[:, i]))
    c = (c0 - crad, c0 + crad)
    c2 = iv.square(c)
    wi, wj, w1i, w1j, w2i, w2j = (sub(x, k) for x, k in ((w, i), (w, j), (w1, i), (w1, j), (w2, i), (w2, j)))
    wij = iv.mul_pos(wi, wj)

    def diag_block(w1_s, w2_s, w_o, a_s, p_s):
        inner = sym_add(sym_scale(sym_self(a_s), iv.scale(iv.mul_pos(w2_s, c2), 4.0)),
                        sym_eye(iv.scale(iv.mul_pos(w1_s, c2), 2.0)))
        cross = sym_scale(sym_pair(a_s, p_s), iv.scale(mul(w1_s, c), 4.0))
        return sym_add(sym_scale_pos(sym_add(inner, cross), w_o), sym_scale_pos(sym_self(p_s), iv.scale(wij, 2.0)))

    h_ii, h_jj = diag_block(w1i, w2i, wj, ai, pi), diag_block(w1j, w2j, wi, aj, pj)
    zero = (np.zeros_like(c0), np.zeros_like(c0))
    h_ij = madd(madd(mscale(outer(ai, aj), iv.scale(iv.mul_pos(mul(w1i, w1j), c2), 4.0)),
                     mscale(outer(pi, aj), iv.scale(mul(iv.mul_pos(w1j, wi), c), 4.0))),
                madd(mscale(outer(ai, pj), iv.scale(mul(iv.mul_pos(w1i, wj), c), 4.0)),
                     [[iv.mul_pos(e, iv.scale(wij, 2.0)) for e in row] for row in madd(outer(pi, pj), [[zero, c], [neg(c), zero]])]))
    inc_i, inc_j = pair_incidence(window)
    lo = np.zeros((u.shape[0], 2 * window, 2 * window))
    hi = np.zeros_like(lo)
    lam_ = lam[:, None]
    diag = 2 * np.arange(window)
    sym_at = ((0, 1), (1, 2))
    for r in (0, 1):
        for k in (0, 1):
            e = sym_at[r][k]
            lo[:, diag + r, diag + k] = h_tr[e][0] - lam_ * (h_ii[e][1] @ inc_i + h_jj[e][1] @ inc_j)
            hi[:, diag + r, diag + k] = h_tr[e][1] - lam_ * (h_ii[e][0] @ inc_i + h_jj[e][0] @ inc_j)
            o_lo, o_hi = -lam_ * h_ij[r][k][1], -lam_ * h_ij[r][k][0]
            lo[:, 2 * i + r, 2 * j + k], hi[:, 2 * i + r, 2 * j + k] = o_lo, o_hi
            lo[:, 2 * j + k, 2 * i + r], hi[:, 2 * j + k, 2 * i + r] = o_lo, o_hi
    return lo, hi


def _cells(model, rng, rows, spread_m=40.0):
    L = model.localization_slots
    return rng.normal(0.0, spread_m, (rows, L)), rng.normal(0.0, spread_m, (rows, L))


@pytest.mark.parametrize("window, altitude_m", [(5, 20.0), (3, 35.0), (6, 10.0)])
@pytest.mark.parametrize("per_slot_rho", [False, True])
def test_the_shared_products_give_the_entry_by_entry_interval_bit_for_bit(paper_model, window, altitude_m, per_slot_rho):
    """Near (rho 1e-4 m) and wide (rho 8 m) boxes, offsets from 0 to 100 m: every entry of lo and hi is the
    reference's, bit for bit (a product with a sign dropped, a corner picked wrongly or a term shared with the wrong
    slot would differ)."""
    model = replace(paper_model, localization_slots=window, num_slots=window, altitude_m=altitude_m)
    rng = np.random.default_rng(window * 100 + int(altitude_m) + per_slot_rho)
    u, v = _cells(model, rng, 400)
    rho = (10.0 ** rng.uniform(-4.0, 0.9, (400, window))) if per_slot_rho else 2.7
    lam = rng.uniform(0.3, 12.0, 400)
    lo, hi = hessian_interval(model, u, v, rho, lam)
    ref_lo, ref_hi = reference_hessian(model, u, v, rho, lam)
    assert np.array_equal(lo, ref_lo) and np.array_equal(hi, ref_hi)
    assert np.all(lo <= hi) and np.all(np.isfinite(lo))


def test_the_parts_of_some_rows_are_those_rows_parts(paper_model):
    """``HessianParts.rows`` and ``joined``: the parts of rows picked from two batches assemble, at any lam, to the
    Hessian of those rows computed on their own."""
    rng = np.random.default_rng(7)
    u, v = _cells(paper_model, rng, 90)
    rho = rng.uniform(0.1, 3.0, (90, paper_model.localization_slots))
    first, second = hessian_parts(paper_model, u[:50], v[:50], rho[:50]), hessian_parts(paper_model, u[50:], v[50:], rho[50:])
    both = first.joined(second)
    assert both.size == 90 and both.window == paper_model.localization_slots
    pick = np.array([3, 77, 50, 0, 89, 12])
    lam = rng.uniform(0.5, 5.0, pick.size)
    lo, hi = assemble(both.rows(pick), lam)
    ref_lo, ref_hi = hessian_interval(paper_model, u[pick], v[pick], rho[pick], lam)
    np.testing.assert_allclose(lo, ref_lo, rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(hi, ref_hi, rtol=1e-14, atol=0.0)


def test_the_ladder_decides_each_level_as_the_taylor_test_alone(paper_model):
    """Cells of half-width 0.05 m to 2 m inside a circle loop, eps 2 m, levels from below the CRB at the cell's
    centre (flown at the poses) to 10 times it: ``taylor_ladder``'s first proven level is the first level that
    ``taylor_below_level`` proves on its own, and cells are proven at several levels (the test is not vacuous)."""
    from uav_isac_ros.model.crb import window_positions

    rng = np.random.default_rng(11)
    n = paper_model.num_slots
    ang = 2.0 * np.pi * np.arange(n) / n
    xy = np.column_stack((60.0 * np.cos(ang), 60.0 * np.sin(ang)))
    q_all = window_positions(paper_model, xy, np.arange(n))
    rows = 300
    q = q_all[rng.integers(0, n, rows)]
    centres = rng.uniform(-45.0, 45.0, (rows, 2))
    from uav_isac_ros.certificate.terms import crb_bounds_of_positions

    value = crb_bounds_of_positions(paper_model, q, centres)[1]
    levels = value[:, None] * np.array([0.98, 1.0, 1.05, 1.2, 1.5, 2.0, 4.0, 10.0])[None, :]
    proven_at = set()
    for half_m in (0.05, 0.2, 0.7, 2.0):
        first = taylor_ladder(paper_model, q, centres, half_m, 2.0, levels)
        alone = np.stack([taylor_below_level(paper_model, q, centres, half_m, 2.0, levels[:, k])
                          for k in range(levels.shape[1])], axis=1)
        expect = np.where(alone.any(axis=1), np.argmax(alone, axis=1), -1)
        assert np.array_equal(first, expect)
        assert not np.any((first == 0) | (first == 1))  # at or below the value at the poses nothing is proven
        proven_at |= set(first[first >= 0].tolist())
    assert len(proven_at) >= 3  # the ladder proves cells at several of its levels
