"""The certificate's interval versions against the model's one definition of the CRB formulas (``model/crb.py``).

The weight w(t) = eta/t^3 + 8/t^2, its derivatives, the Cauchy-Binet FIM and the CRB's gradient are defined once in
``model.crb``; ``certificate/`` derives its intervals from them. Each interval must enclose the point value of the
model's definition at random points of its range (and the definitions match exact rational arithmetic).
"""
from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

from uav_isac_ros.certificate import terms
from uav_isac_ros.certificate.bounds import cell_bounds
from uav_isac_ros.certificate.robust import robust_cell_bounds
from uav_isac_ros.model import crb, localization

ULP = float(np.finfo(float).eps)


@pytest.fixture(scope="module", params=[(20.0, None), (5.0, 1e3), (80.0, 1e9)], ids=["paper", "low", "high-eta"])
def model(request, paper_model):
    h, eta = request.param
    return replace(paper_model, altitude_m=h, eta_m2=paper_model.eta_m2 if eta is None else eta)


def _t_ranges(model, rng, n=400):
    h2 = model.altitude_m**2
    t_lo = h2 + 10.0 ** rng.uniform(-3, 5, n)
    t_hi = t_lo * (1.0 + 10.0 ** rng.uniform(-6, 1, n))
    t = t_lo + rng.uniform(0, 1, n) * (t_hi - t_lo)
    return t_lo, np.clip(t, t_lo, t_hi), t_hi


def test_the_weight_and_its_derivatives_equal_exact_arithmetic(model):
    rng = np.random.default_rng(1)
    _, t, _ = _t_ranges(model, rng, 60)
    eta = Fraction(model.eta_m2)
    w, w1, w2 = crb.slot_weights(model, t), crb.slot_weight_slopes(model, t), crb.slot_weight_curvatures(model, t)
    pw, pw1 = crb.slot_weights_by_powers(model, t)
    for k, tk in enumerate(t):
        x = Fraction(float(tk))
        exact = (eta / x**3 + 8 / x**2, -3 * eta / x**4 - 16 / x**3, 12 * eta / x**5 + 48 / x**4)
        for got, want in ((w[k], exact[0]), (w1[k], exact[1]), (w2[k], exact[2]), (pw[k], exact[0]), (pw1[k], exact[1])):
            assert abs(Fraction(float(got)) - want) <= 8 * ULP * abs(want)


def test_the_two_evaluations_of_the_weight_agree_to_a_few_ulps(model):
    """``slot_weights_by_powers`` is the operation order kept for the Taylor benchmarks: the same definition."""
    rng = np.random.default_rng(2)
    _, t, _ = _t_ranges(model, rng)
    pw, pw1 = crb.slot_weights_by_powers(model, t)
    np.testing.assert_allclose(pw, crb.slot_weights(model, t), rtol=8 * ULP, atol=0)
    np.testing.assert_allclose(pw1, crb.slot_weight_slopes(model, t), rtol=8 * ULP, atol=0)


def test_the_interval_weight_slope_and_curvature_enclose_the_model_values(model):
    """w decreasing, w' increasing, w'' decreasing: the ends of a range of t bound every value inside it."""
    rng = np.random.default_rng(3)
    t_lo, t, t_hi = _t_ranges(model, rng)
    for f, increasing in ((crb.slot_weights, False), (crb.slot_weight_slopes, True), (crb.slot_weight_curvatures, False)):
        lo, hi = (f(model, t_lo), f(model, t_hi)) if increasing else (f(model, t_hi), f(model, t_lo))
        val = f(model, t)
        slack = 4 * ULP * np.abs(val)
        assert np.all(lo <= val + slack) and np.all(val <= hi + slack)


def test_the_monotone_parts_of_g_slope_are_the_model_derivative_and_enclose_it(model):
    """g'(t) = w'(t)(t - H^2) + w(t) = pos - neg (``terms.trace_slope_parts``), and the interval of ``bounds``."""
    rng = np.random.default_rng(4)
    t_lo, t, t_hi = _t_ranges(model, rng)
    h2 = model.altitude_m**2
    g1 = crb.slot_weight_slopes(model, t) * (t - h2) + crb.slot_weights(model, t)
    pos, neg = terms.trace_slope_parts(model, 1.0 / t)
    scale = pos + neg
    assert np.all(np.abs((pos - neg) - g1) <= 16 * ULP * scale)
    (pos_lo, neg_lo), (pos_hi, neg_hi) = terms.trace_slope_parts(model, 1.0 / t_hi), terms.trace_slope_parts(model, 1.0 / t_lo)
    lo, hi = pos_lo - neg_hi, pos_hi - neg_lo
    assert np.all(lo <= g1 + 16 * ULP * scale) and np.all(g1 <= hi + 16 * ULP * scale)


def _windows(model, rng, rows=200):
    L = model.localization_slots
    q = rng.uniform(-150, 150, size=(rows, L, 2))
    s = rng.uniform(-100, 100, size=(rows, 2))
    return q, s


def test_the_cauchy_binet_terms_are_the_fim_of_the_model(model):
    rng = np.random.default_rng(5)
    q, s = _windows(model, rng)
    wt = crb.window_terms(model, q, s)
    f = crb.fisher_for_positions(model, q, s)
    np.testing.assert_allclose(wt.trace, f.trace, rtol=1e-12)
    np.testing.assert_allclose(wt.det, f.det, rtol=1e-7)  # the Theta form cancels; Cauchy-Binet does not
    xy = q.reshape(-1, 2)[: model.num_slots]  # a trajectory: ``terms.trace_det`` of its windows is the same form
    slots = np.arange(model.num_slots)
    tr, det = terms.trace_det(model, xy, slots, s[: model.num_slots])
    same = crb.window_terms(model, crb.window_positions(model, xy, slots), s[: model.num_slots])
    np.testing.assert_array_equal(tr, same.trace)
    np.testing.assert_array_equal(det, same.det)


def test_the_point_bounds_enclose_the_exact_crb_of_the_model(model):
    rng = np.random.default_rng(6)
    q, s = _windows(model, rng, 40)
    lo, hi = terms.crb_bounds_of_positions(model, q, s)
    h2, eta = Fraction(model.altitude_m) ** 2, Fraction(model.eta_m2)
    phi = crb.crb_for_positions(model, q, s)
    for r in range(q.shape[0]):
        u = [Fraction(float(x)) - Fraction(float(s[r, 0])) for x in q[r, :, 0]]
        v = [Fraction(float(y)) - Fraction(float(s[r, 1])) for y in q[r, :, 1]]
        t = [a * a + b * b + h2 for a, b in zip(u, v)]
        w = [eta / x**3 + 8 / x**2 for x in t]
        tr = sum(wi * (ti - h2) for wi, ti in zip(w, t))
        det = sum(w[i] * w[j] * (u[i] * v[j] - u[j] * v[i]) ** 2 for i in range(len(t)) for j in range(i + 1, len(t)))
        exact = tr / det
        assert Fraction(float(lo[r])) <= exact <= Fraction(float(hi[r]))
        assert abs(float(exact) - phi[r]) <= 1e-9 * float(exact)


def test_cell_bounds_hold_at_random_points_of_the_cell_with_the_model_crb(model):
    """The interval bound of a cell (``bounds.cell_bounds``; ``robust_cell_bounds`` with displacements within eps)
    is at least the model's Phi at random targets of the cell (and random displacements)."""
    rng = np.random.default_rng(7)
    q, p = _windows(model, rng, 60)
    L = model.localization_slots
    for half in (0.05, 2.0):
        up = cell_bounds(model, q, p, half).upper_m2
        for _ in range(20):
            s = p + rng.uniform(-half, half, size=p.shape)
            phi = crb.crb_for_positions(model, q, s)
            assert np.all(phi <= up * (1 + 1e-12))
        eps = 1.5
        up_r = robust_cell_bounds(model, q, p, half, eps).upper_m2
        for _ in range(20):
            s = p + rng.uniform(-half, half, size=p.shape)
            ang, rad = rng.uniform(0, 2 * np.pi, (q.shape[0], L)), eps * np.sqrt(rng.uniform(0, 1, (q.shape[0], L)))
            moved = q + np.stack((rad * np.cos(ang), rad * np.sin(ang)), -1)
            assert np.all(crb.crb_for_positions(model, moved, s) <= up_r * (1 + 1e-12))


def test_the_position_gradient_is_the_trajectory_gradient_of_the_model(paper_model):
    """``crb_position_gradient`` (Cauchy-Binet, by a window's echo positions) and ``crb_gradient`` (Theta form, by
    the trajectory's poses): one derivative, two layouts."""
    model = paper_model
    rng = np.random.default_rng(8)
    n, L = model.num_slots, model.localization_slots
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.column_stack((80 * np.cos(ang), 60 * np.sin(ang))) + rng.normal(0, 3, (n, 2))
    targets = rng.uniform(-40, 40, (3, 2))
    phi, gx, gy = crb.crb_gradient(model, xy, targets)
    m = np.repeat(np.arange(n), targets.shape[0])
    k = np.tile(np.arange(targets.shape[0]), n)
    phi_q, g = crb.crb_position_gradient(model, crb.window_positions(model, xy, m), targets[k])
    np.testing.assert_allclose(phi_q, phi[m, k], rtol=1e-9)
    idx = crb.window_indices(n, L, m)  # (R, L): the trajectory pose of each echo position
    for axis, full in ((0, gx), (1, gy)):
        dense = np.zeros((m.size, n))
        np.add.at(dense, (np.repeat(np.arange(m.size), L), idx.ravel()), g[..., axis].ravel())
        np.testing.assert_allclose(dense, full[m, k], rtol=1e-7, atol=1e-12 * np.abs(full).max())


def test_window_positions_are_one_definition(paper_model):
    xy = np.random.default_rng(9).normal(size=(paper_model.num_slots, 2))
    slots = np.array([0, 7, paper_model.num_slots - 1])
    q = crb.window_positions(paper_model, xy, slots)
    for r, m in enumerate(slots):
        np.testing.assert_array_equal(localization.window_positions(paper_model, xy, int(m)), q[r])
    pts = np.zeros((3, 2))
    a, b = crb.fisher_for_windows(paper_model, xy, slots, pts), crb.fisher_for_positions(paper_model, q, pts)
    for x, y in ((a.theta_a, b.theta_a), (a.theta_b, b.theta_b), (a.theta_c, b.theta_c)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(terms.window_positions(paper_model, xy, slots), q)
