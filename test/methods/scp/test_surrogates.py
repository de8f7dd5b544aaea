"""The convex bounds of Section IV (``surrogates.py``) and the ERRATA.

For every bound: equal to the exact value at the local point r; valid (the right
side of the inequality) on random samples of its domain; the expected
convexity/concavity by CVXPY's DCP analysis; and, for the first-order bounds, the
gradient at r equal to the exact gradient (central differences).

Everything is in the scaled length unit of ``surrogates.Scaled`` (the paper's
model: eta ~ 2e5 unit^2, g0 = 100 unit^2, H = 0.2 unit with the default 100 m).
Reference values are computed here from the paper's formulas (with the ERRATA),
not from the core.
"""
from __future__ import annotations

import dataclasses
import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from uav_isac_ros.model import crb
from uav_isac_ros.methods.scp import surrogates as sg

N, L = 5, 3  # 5 slots, windows of 3: every pair of slots shares a window
HSET = settings(max_examples=150, deadline=None, derandomize=True)


def _coords(shape, lo, hi):
    return arrays(np.float64, shape, elements=st.floats(lo, hi, allow_nan=False, allow_infinity=False))


@pytest.fixture(scope="module")
def sc(paper_model):
    return sg.Scaled.of(paper_model)


# ----------------------------------------------------------------------------------------------
# exact references (scaled units)


def exact_throughput(sc_, users, x, y, a):
    """a_{n,k} * delta * log2(1 + g0/d_n(w_k)^2), (N, K)."""
    t = (x[:, None] - users[None, :, 0]) ** 2 + (y[:, None] - users[None, :, 1]) ** 2 + sc_.altitude**2
    return a * sc_.slot_s * np.log2(1.0 + sc_.g0 / t)


def exact_windows(sc_, rows, x, y):
    """(trace, det) of the FIM of every row (start slot, target), explicit windows."""
    tr, det = np.empty(rows.size), np.empty(rows.size)
    n = x.size
    L_ = int(np.asarray(rows.slot_matrix[0].sum()))  # slots per window
    for i, (m, j) in enumerate(zip(rows.start_slot, rows.target)):
        idx = (m + np.arange(L_)) % n
        u, v = x[idx] - rows.targets[j, 0], y[idx] - rows.targets[j, 1]
        t = u * u + v * v + sc_.altitude**2
        w = sc_.eta / t**3 + 8.0 / t**2
        a, b, c = np.sum(w * u * u), np.sum(w * v * v), np.sum(w * u * v)
        tr[i], det[i] = a + b, a * b - c * c
    return tr, det


def make_rows(xy_r, targets, psi_floor=1e-6, sc_=None):
    rows = sg.all_rows(xy_r.shape[0], L, targets)
    k = sg.crb_coeffs(sc_, rows, xy_r, psi_floor)
    return rows, k


def fd_grad(fun, z0, h):
    """Central-difference gradient of a vector function (rows) in every coordinate of z0 (flattened)."""
    z0 = np.asarray(z0, float)
    cols = []
    for i in range(z0.size):
        e = np.zeros(z0.size)
        e[i] = h
        cols.append((fun((z0.ravel() + e).reshape(z0.shape)) - fun((z0.ravel() - e).reshape(z0.shape))) / (2 * h))
    return np.stack(cols, axis=-1)


# ----------------------------------------------------------------------------------------------
# objective bound f_{n,k} (Section IV-A, ERRATA 1 and 5)


def a1_erratum(sc_, t_r):
    return sc_.slot_s * sc_.g0 / (math.log(2.0) * t_r * (t_r + sc_.g0))


def a1_printed(sc_, t_r):
    """The paper's A1: multiplied by ln2 instead of divided (ERRATA 1)."""
    return sc_.slot_s * sc_.g0 * math.log(2.0) / (t_r * (t_r + sc_.g0))


def coeffs_from_a1(sc_, t_r, a_r, a1, a_floor=1e-6):
    """A2, A3 of Section IV-A for a given A1 (the construction of ``eq:obj_app1`` and the mean inequality)."""
    a2 = sc_.slot_s * np.log2(1.0 + sc_.g0 / t_r) + a1 * t_r
    a3 = np.maximum(a_r, a_floor) / t_r
    return sg.ObjectiveCoeffs(quad_a=a1 / (2 * a3), quad_t=a1 * a3 / 2, lin=a2)


def _sched(raw):
    raw = np.abs(raw) + 1e-3
    return raw / raw.sum(axis=1, keepdims=True)


objective_case = st.tuples(_coords((N, 2), -2.0, 2.0), _coords((2, 2), -2.0, 2.0), _coords((N, 2), 0.0, 1.0),
                           _coords((N, 2), -3.0, 3.0), _coords((N, 2), 0.0, 1.0))


def test_objective_coefficient_a1_is_the_erratum_slope(sc):
    rng = np.random.default_rng(1)
    users, xy_r = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 3)))
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    t_r = sg.squared_distance(sc, xy_r, users)
    a1_core = 2.0 * np.sqrt(k.quad_a * k.quad_t)  # quad_a = A1/(2 A3), quad_t = A1 A3 / 2
    assert a1_core == pytest.approx(a1_erratum(sc, t_r), rel=1e-12)
    assert not np.allclose(a1_core, a1_printed(sc, t_r), rtol=0.1)
    assert k.quad_t / k.quad_a == pytest.approx((a_r / t_r) ** 2, rel=1e-12)  # A3 = a_r / t_r
    # exact derivative of delta*log2(1 + g0/t) in t is -A1 (central differences, t ~ 0.04..16)
    h = 1e-7 * t_r
    fd = (sc.slot_s * np.log2(1 + sc.g0 / (t_r + h)) - sc.slot_s * np.log2(1 + sc.g0 / (t_r - h))) / (2 * h)
    assert -fd == pytest.approx(a1_erratum(sc, t_r), rel=1e-6)


@HSET
@given(t_r=st.floats(0.04, 20.0), ratio=st.floats(0.05, 20.0))
def test_erratum_a1_tangent_is_a_lower_bound_and_printed_a1_is_not_a_tangent(sc, t_r, ratio):
    """-A1 t + A2 <= delta log2(1 + g0/t) for every t > 0 with the erratum's A1 (a tangent of a convex
    function); with the printed A1 the same line crosses the function at t_r (it is not a tangent)."""
    g = lambda t: sc.slot_s * np.log2(1.0 + sc.g0 / t)
    t = t_r * ratio
    for a1fun, valid in ((a1_erratum, True), (a1_printed, False)):
        a1 = a1fun(sc, t_r)
        a2 = g(t_r) + a1 * t_r
        assert -a1 * t_r + a2 == pytest.approx(g(t_r), rel=1e-12)  # both pass through the point
        if valid:
            assert -a1 * t + a2 <= g(t) + 1e-9 * abs(g(t))
        else:
            # just right of t_r the printed line is above the function: not a lower bound. The excess is
            # (1 - ln2^2) * A1 * t_r * 1e-3 ~ 1e-4 of g, the curvature term ~1e-7 of g, round-off ~1e-15
            tt = t_r * (1.0 + 1e-3)
            assert -a1 * tt + a2 > g(tt) * (1 + 1e-6)


@HSET
@given(case=objective_case)
def test_objective_bound_below_exact_throughput(sc, case):
    xy_r, users, a_raw, xy, a = case
    a_r = _sched(a_raw)
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    f = sg.objective_terms(sg.NUMPY, sc, users, xy[:, 0], xy[:, 1], a, k)
    exact = exact_throughput(sc, users, xy[:, 0], xy[:, 1], a)
    assert np.all(f <= exact + 1e-9 * (1.0 + np.abs(exact)))


@HSET
@given(case=objective_case)
def test_objective_bound_equals_exact_at_local_point(sc, case):
    xy_r, users, a_raw, _, _ = case
    a_r = _sched(a_raw)
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    f = sg.objective_terms(sg.NUMPY, sc, users, xy_r[:, 0], xy_r[:, 1], a_r, k)
    assert f == pytest.approx(exact_throughput(sc, users, xy_r[:, 0], xy_r[:, 1], a_r), rel=1e-10, abs=1e-10)


def test_printed_a1_makes_the_objective_bound_invalid(sc):
    """The validity test above would catch the printed A1: f exceeds the exact throughput nearby."""
    rng = np.random.default_rng(2)
    users, xy_r = rng.uniform(-2, 2, (2, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 2)))
    t_r = sg.squared_distance(sc, xy_r, users)
    bad = coeffs_from_a1(sc, t_r, a_r, a1_printed(sc, t_r))
    good = coeffs_from_a1(sc, t_r, a_r, a1_erratum(sc, t_r))
    violated = 0
    for _ in range(200):
        xy = xy_r + rng.normal(0, 0.05, (N, 2))
        a = np.clip(a_r + rng.normal(0, 0.02, a_r.shape), 0, 1)
        exact = exact_throughput(sc, users, xy[:, 0], xy[:, 1], a)
        assert np.all(sg.objective_terms(sg.NUMPY, sc, users, xy[:, 0], xy[:, 1], a, good) <= exact + 1e-9)
        violated += np.count_nonzero(sg.objective_terms(sg.NUMPY, sc, users, xy[:, 0], xy[:, 1], a, bad) > exact + 1e-9)
    assert violated > 0


def test_objective_bound_gradient_equals_exact_gradient_at_local_point(sc):
    rng = np.random.default_rng(3)
    users, xy_r = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 3)))
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    z0 = np.concatenate((xy_r[:, 0], xy_r[:, 1], a_r.ravel()))

    def split(z):
        return z[:N], z[N:2 * N], z[2 * N:].reshape(N, 3)

    bound = lambda z: sg.objective_terms(sg.NUMPY, sc, users, *split(z), k).sum(0)  # sum_n f_{n,k} per user
    exact = lambda z: exact_throughput(sc, users, *split(z)).sum(0)
    g_b, g_e = fd_grad(bound, z0, 1e-6), fd_grad(exact, z0, 1e-6)
    # both are smooth on the unit scale; central differences with h = 1e-6 are exact to ~1e-8 relative
    assert g_b == pytest.approx(g_e, rel=1e-5, abs=1e-5 * np.abs(g_e).max())


def test_objective_bound_with_zero_share_is_finite_and_valid(sc):
    """ERRATA 5: A3 = a_r/t_r vanishes for a zero share; the floor keeps A1/(2 A3) finite and the bound valid."""
    rng = np.random.default_rng(4)
    users, xy_r = rng.uniform(-2, 2, (2, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = np.zeros((N, 2))
    a_r[:, 0] = 1.0  # user 1 has no share of any slot
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    assert np.all(np.isfinite(k.quad_a)) and np.all(np.isfinite(k.quad_t)) and np.all(k.quad_t > 0)
    for _ in range(300):
        xy = xy_r + rng.uniform(-1, 1, (N, 2))
        a = rng.uniform(0, 1, (N, 2))
        exact = exact_throughput(sc, users, xy[:, 0], xy[:, 1], a)
        assert np.all(sg.objective_terms(sg.NUMPY, sc, users, xy[:, 0], xy[:, 1], a, k) <= exact + 1e-9)
    # at r the zero-share term is -A1*A3*t_r^2/2 = -A1*a_floor*t_r/2: zero up to the floor
    f_r = sg.objective_terms(sg.NUMPY, sc, users, xy_r[:, 0], xy_r[:, 1], a_r, k)
    t_r = sg.squared_distance(sc, xy_r, users)
    assert f_r[:, 1] == pytest.approx(-a1_erratum(sc, t_r[:, 1]) * 1e-6 * t_r[:, 1] / 2, rel=1e-9)
    assert f_r[:, 0] == pytest.approx(exact_throughput(sc, users, xy_r[:, 0], xy_r[:, 1], a_r)[:, 0], rel=1e-10)


def test_objective_bound_is_concave_by_dcp(sc):
    rng = np.random.default_rng(5)
    users, xy_r = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 3)))
    ops = sg.CvxpyOps()
    x, y, a = cp.Variable(N), cp.Variable(N), cp.Variable((N, 3))
    f = sg.objective_terms(ops, sc, users, x, y, a, sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6))
    assert f.is_concave() and not f.is_affine()
    assert cp.sum(f, axis=0).is_concave()
    assert all(c.is_dcp() for c in ops.constraints)


# ----------------------------------------------------------------------------------------------
# CRB numerator g1 >= Theta_a + Theta_b (Section IV-B-1)

# local point (within 150 m), targets (within 50 m) and a perturbation direction times a scale: far
# perturbations (1 unit) make g1 = +inf or g2 << 0 (valid but vacuous); near ones (1e-3 .. 0.1 unit)
# keep both bounds finite and g2 > 0 in most samples, where validity is a real test
crb_case = st.tuples(_coords((N, 2), -1.5, 1.5), _coords((2, 2), -0.5, 0.5),
                     st.builds(lambda d, s: d * s, _coords((N, 2), -1.0, 1.0), st.sampled_from([1e-3, 1e-2, 3e-2, 0.1, 1.0])))


@HSET
@given(case=crb_case)
def test_trace_bound_above_exact_trace(sc, case):
    xy_r, targets, dxy = case
    rows, k = make_rows(xy_r, targets, sc_=sc)
    xy = xy_r + dxy
    g1 = sg.trace_bound(sc, rows, k, xy[:, 0], xy[:, 1])
    tr, _ = exact_windows(sc, rows, xy[:, 0], xy[:, 1])
    # g1 may be +inf where the tangent plane of d^2 is <= 0; round-off is relative to the slot terms
    # eta/d^4 + 8/d^2 (the trace is their difference with the -H^2 terms, exactly 0 right above the target)
    assert np.all(g1 >= tr - 1e-9 * (tr + rows.slot_matrix @ k.slot_scale))


@HSET
@given(case=crb_case)
def test_trace_bound_equals_exact_trace_at_local_point(sc, case):
    xy_r, targets, _ = case
    rows, k = make_rows(xy_r, targets, sc_=sc)
    tr, det = exact_windows(sc, rows, xy_r[:, 0], xy_r[:, 1])
    tol = 1e-10 * (rows.slot_matrix @ k.slot_scale)  # round-off of the slot terms (see above)
    assert np.all(np.abs(sg.trace_bound(sc, rows, k, xy_r[:, 0], xy_r[:, 1]) - tr) <= 1e-9 * tr + tol)
    assert np.all(np.abs(k.trace_r - tr) <= 1e-9 * tr + tol)
    assert np.all(np.abs(k.det_r - det) <= 1e-7 * det + 1e-9 * tr**2 + tol**2)  # Cauchy-Binet at r


def test_trace_bound_gradient_equals_exact_gradient_at_local_point(sc):
    rng = np.random.default_rng(6)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (2, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    split = lambda z: (z[:N], z[N:])
    z0 = np.concatenate((xy_r[:, 0], xy_r[:, 1]))
    g_b = fd_grad(lambda z: sg.trace_bound(sc, rows, k, *split(z)), z0, 1e-6)
    g_e = fd_grad(lambda z: exact_windows(sc, rows, *split(z))[0], z0, 1e-6)
    assert g_b == pytest.approx(g_e, rel=1e-4, abs=1e-6 * np.abs(g_e).max())


def test_trace_bound_is_convex_by_dcp(sc):
    rng = np.random.default_rng(7)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (2, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    ops = sg.CvxpyOps()
    x, y = cp.Variable(N), cp.Variable(N)
    t_hat = sg.slot_distances(ops, sc, rows, k, x, y)
    g1 = sg.slot_terms(ops, rows, k, x, y, t_hat)
    assert g1.is_convex() and not g1.is_affine()
    assert all(c.is_dcp() for c in ops.constraints)
    assert np.all(k.c1 > 0)  # B1 > 0: the epigraph variable t_hat enters increasingly, so v >= t is exact


# ----------------------------------------------------------------------------------------------
# CRB denominator g2 <= Theta_a*Theta_b - Theta_c^2 (Section IV-B-2, ERRATA 2, 3, 5)


@HSET
@given(case=crb_case)
def test_det_bound_below_exact_det(sc, case):
    xy_r, targets, dxy = case
    rows, k = make_rows(xy_r, targets, sc_=sc)
    xy = xy_r + dxy
    g2 = sg.det_bound(sc, rows, k, xy[:, 0], xy[:, 1])
    _, det = exact_windows(sc, rows, xy[:, 0], xy[:, 1])
    # round-off: g2 is a sum of terms of the size of the local point's determinant
    assert np.all(g2 <= det + 1e-9 * (np.abs(det) + k.det_r + np.abs(g2)))


@HSET
@given(case=crb_case)
def test_det_bound_equals_exact_det_at_local_point(sc, case):
    xy_r, targets, _ = case
    rows, k = make_rows(xy_r, targets, sc_=sc)
    # equality needs psi above its floor (ERRATA 5) for every pair: not collinear with the target
    z = k.z_r
    assume(np.all((z[0] * z[3] - z[2] * z[1]) ** 2 > 1e-4))
    _, det = exact_windows(sc, rows, xy_r[:, 0], xy_r[:, 1])
    assert sg.det_bound(sc, rows, k, xy_r[:, 0], xy_r[:, 1]) == pytest.approx(det, rel=1e-7)


def test_det_bound_gradient_equals_exact_gradient_at_local_point(sc):
    rng = np.random.default_rng(8)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (2, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    split = lambda z: (z[:N], z[N:])
    z0 = np.concatenate((xy_r[:, 0], xy_r[:, 1]))
    g_b = fd_grad(lambda z: sg.det_bound(sc, rows, k, *split(z)), z0, 1e-6)
    g_e = fd_grad(lambda z: exact_windows(sc, rows, *split(z))[1], z0, 1e-6)
    assert g_b == pytest.approx(g_e, rel=1e-4, abs=1e-6 * np.abs(g_e).max())


def test_det_bound_is_concave_by_dcp(sc):
    rng = np.random.default_rng(9)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (2, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    ops = sg.CvxpyOps()
    x, y = cp.Variable(N), cp.Variable(N)
    gp = sg.pair_terms(ops, rows, k, x, y, sg.slot_distances(ops, sc, rows, k, x, y))
    assert gp.is_concave() and not gp.is_affine()
    assert all(c.is_dcp() for c in ops.constraints)
    row = sg.crb_row_values(ops, sc, rows, k, x, y, 1.0, 1.0)
    assert row.is_convex()


# -- the paper's pair bound, written here from eq:crb_c_app1 to eq:crb_c_app3 with the ERRATA


def h2_fun(eta, t1, t2):
    return eta**2 / (t1**3 * t2**3) + 8 * eta / (t1**3 * t2**2) + 8 * eta / (t1**2 * t2**3) + 64 / (t1**2 * t2**2)


def e1_e2(eta, t1, t2):
    """E1, E2 as printed (the negated partial derivatives of h2 at r)."""
    e1 = 3 * eta**2 / (t1**4 * t2**3) + 24 * eta / (t1**4 * t2**2) + 16 * eta / (t1**3 * t2**3) + 128 / (t1**3 * t2**2)
    e2 = 3 * eta**2 / (t1**3 * t2**4) + 16 * eta / (t1**3 * t2**3) + 24 * eta / (t1**2 * t2**4) + 128 / (t1**2 * t2**3)
    return e1, e2


def lemma2_parts(z, zr):
    """h3, h4, h5 at z and the tangent planes h4~, h5~ of Lemma 2 at zr; z = (x1, x2, y1, y2) (paper order)."""
    x1, x2, y1, y2 = z
    a1, a2, b1, b2 = zr
    h4 = 0.5 * ((x1 + y2) ** 2 + x2**2 + y1**2)
    h5 = 0.5 * (x1**2 + y2**2 + (x2 + y1) ** 2)
    h4r = 0.5 * ((a1 + b2) ** 2 + a2**2 + b1**2)
    h5r = 0.5 * (a1**2 + b2**2 + (a2 + b1) ** 2)
    h4t = (a1 + b2) * (x1 + y2) + a2 * x2 + b1 * y1 - h4r
    h5t = a1 * x1 + b2 * y2 + (a2 + b1) * (x2 + y1) - h5r
    h3 = (x1 * y2 - x2 * y1) ** 2
    return h3, h4, h5, h4r, h5r, h4t, h5t


def lemma2_left(z, zr, constants=True):
    h3, h4, h5, h4r, h5r, h4t, h5t = lemma2_parts(z, zr)
    c = (-2 * h4r**2 - 2 * h5r**2) if constants else 0.0
    return 4 * h4r * h4t + 4 * h5r * h5t + c - (h4 + h5) ** 2


def lemma2_right(z, zr):
    h3, h4, h5, h4r, h5r, h4t, h5t = lemma2_parts(z, zr)
    return np.maximum(h4 - h5t, h5 - h4t) ** 2


def paper_pair_bound(eta, H2, q1r, q2r, q1, q2, constants=True):
    """g_c of ``eq:crb_c_app3`` for one pair (n1, n2) and target at the origin, positions relative to it."""
    t1r, t2r = q1r @ q1r + H2, q2r @ q2r + H2
    t1, t2 = q1 @ q1 + H2, q2 @ q2 + H2
    e1, e2 = e1_e2(eta, t1r, t2r)
    e3 = h2_fun(eta, t1r, t2r) + e1 * t1r + e2 * t2r  # ERRATA 2
    zr = (q1r[0], q2r[0], q1r[1], q2r[1])
    z = (q1[0], q2[0], q1[1], q2[1])
    psi_r = lemma2_parts(zr, zr)[0]
    e4 = psi_r / (e1 * t1r + e2 * t2r)
    psi_hat = lemma2_right(z, zr)
    psi_tilde = lemma2_left(z, zr, constants)
    return -e4 / 2 * (e1 * t1 + e2 * t2) ** 2 - psi_hat**2 / (2 * e4) + e3 * psi_tilde


def test_paper_e1_e2_are_the_gradient_of_h2(sc):
    rng = np.random.default_rng(10)
    for _ in range(20):
        t1, t2 = rng.uniform(0.04, 5.0, 2)
        e1, e2 = e1_e2(sc.eta, t1, t2)
        h = 1e-7
        assert -(h2_fun(sc.eta, t1 * (1 + h), t2) - h2_fun(sc.eta, t1 * (1 - h), t2)) / (2 * h * t1) == pytest.approx(e1, rel=1e-6)
        assert -(h2_fun(sc.eta, t1, t2 * (1 + h)) - h2_fun(sc.eta, t1, t2 * (1 - h))) / (2 * h * t2) == pytest.approx(e2, rel=1e-6)


@HSET
@given(t1r=st.floats(0.04, 5.0), t2r=st.floats(0.04, 5.0), t1=st.floats(0.04, 10.0), t2=st.floats(0.04, 10.0))
def test_e3_tangent_plane_is_a_lower_bound_of_h2(sc, t1r, t2r, t1, t2):
    """ERRATA 2: h2(t1, t2) >= E3 - E1 t1 - E2 t2 with E3 = h2(r) + E1 t1_r + E2 t2_r, equality at r."""
    e1, e2 = e1_e2(sc.eta, t1r, t2r)
    e3 = h2_fun(sc.eta, t1r, t2r) + e1 * t1r + e2 * t2r
    assert e3 - e1 * t1r - e2 * t2r == pytest.approx(h2_fun(sc.eta, t1r, t2r), rel=1e-12)
    h = h2_fun(sc.eta, t1, t2)
    assert e3 - e1 * t1 - e2 * t2 <= h + 1e-9 * (abs(h) + e3)


def test_printed_e3_is_not_tight_at_local_point(sc):
    """The paper's E3 (E1 t1 twice) misses h2(r) by E1 t1_r - E2 t2_r = 8 eta (t2 - t1)/(t1^3 t2^3) > 0
    for t1 < t2: the 'lower bound' plane is above h2 at r, so it is not a lower bound."""
    for t1r, t2r in ((0.05, 2.0), (0.3, 0.9), (1.0, 4.0)):
        e1, e2 = e1_e2(sc.eta, t1r, t2r)
        h = h2_fun(sc.eta, t1r, t2r)
        e3_printed = h + 2 * e1 * t1r
        excess = e3_printed - e1 * t1r - e2 * t2r - h
        assert excess == pytest.approx(8 * sc.eta * (t2r - t1r) / (t1r**3 * t2r**3), rel=1e-6)
        assert excess > 1e-6 * h  # far above round-off (1e-16 relative)
        e3 = h + e1 * t1r + e2 * t2r
        assert abs(e3 - e1 * t1r - e2 * t2r - h) <= 1e-12 * h


def test_core_pair_terms_equal_the_paper_formula_with_errata(sc):
    """The normalised pair terms of the core, times their scale, are g_c of ``eq:crb_c_app3``
    (E3 of ERRATA 2, Lemma 2's left side with the constants of ERRATA 3), at r and away from it."""
    rng = np.random.default_rng(11)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (2, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    H2 = sc.altitude**2
    for scale in (0.0, 0.01, 0.3):
        xy = xy_r + scale * rng.normal(size=xy_r.shape)
        t_hat = sg.slot_distances(sg.NUMPY, sc, rows, k, xy[:, 0], xy[:, 1])
        core = k.pair_scale * sg.pair_terms(sg.NUMPY, rows, k, xy[:, 0], xy[:, 1], t_hat)
        ref = np.array([paper_pair_bound(sc.eta, H2, xy_r[n1] - targets[s], xy_r[n2] - targets[s], xy[n1] - targets[s], xy[n2] - targets[s])
                        for n1, n2, s in zip(rows.pair_n1, rows.pair_n2, rows.pair_s)])
        assert core == pytest.approx(ref, rel=1e-7, abs=1e-9 * np.abs(ref).max())


@HSET
@given(zr=_coords((4,), -2.0, 2.0), z=_coords((4,), -3.0, 3.0))
def test_lemma2_left_inequality_with_erratum_constants(zr, z):
    h3 = lemma2_parts(z, zr)[0]
    left = lemma2_left(z, zr)
    scale = 1.0 + np.abs(z).max() ** 4 + np.abs(zr).max() ** 4
    assert left <= h3 + 1e-10 * scale
    assert lemma2_left(zr, zr) == pytest.approx(lemma2_parts(zr, zr)[0], abs=1e-10 * scale)


@HSET
@given(zr=_coords((4,), -2.0, 2.0), z=_coords((4,), -3.0, 3.0))
def test_lemma2_right_inequality(zr, z):
    h3 = lemma2_parts(z, zr)[0]
    scale = 1.0 + np.abs(z).max() ** 4 + np.abs(zr).max() ** 4
    assert lemma2_right(z, zr) >= h3 - 1e-10 * scale
    assert lemma2_right(zr, zr) == pytest.approx(lemma2_parts(zr, zr)[0], abs=1e-10 * scale)


def test_lemma2_without_erratum_constants_exceeds_psi_at_local_point(sc):
    """ERRATA 3: dropping -2 h4(r)^2 - 2 h5(r)^2 over-states psi at r by exactly that amount, and the
    resulting 'lower bound' of the FIM determinant is above the determinant."""
    rng = np.random.default_rng(12)
    for _ in range(50):
        zr = rng.uniform(-2, 2, 4)
        h3, _, _, h4r, h5r, _, _ = lemma2_parts(zr, zr)
        printed = lemma2_left(zr, zr, constants=False)
        assert printed > h3
        assert printed - h3 == pytest.approx(2 * h4r**2 + 2 * h5r**2, rel=1e-9)
    q1, q2 = np.array([0.3, -0.4]), np.array([-0.2, 0.5])
    H2 = sc.altitude**2
    exact = h2_fun(sc.eta, q1 @ q1 + H2, q2 @ q2 + H2) * (q1[0] * q2[1] - q2[0] * q1[1]) ** 2
    assert paper_pair_bound(sc.eta, H2, q1, q2, q1, q2, constants=True) == pytest.approx(exact, rel=1e-9)
    assert paper_pair_bound(sc.eta, H2, q1, q2, q1, q2, constants=False) > 2 * exact


def test_lemma2_gradients_equal_h3_gradient_at_local_point():
    zr = np.array([0.7, -0.3, 0.4, 1.1])
    g3 = fd_grad(lambda z: np.atleast_1d(lemma2_parts(z, zr)[0]), zr, 1e-6)
    assert fd_grad(lambda z: np.atleast_1d(lemma2_left(z, zr)), zr, 1e-6) == pytest.approx(g3, rel=1e-6, abs=1e-8)
    assert fd_grad(lambda z: np.atleast_1d(lemma2_right(z, zr)), zr, 1e-6) == pytest.approx(g3, rel=1e-6, abs=1e-8)


def test_lemma2_sides_are_concave_and_convex_by_dcp():
    zr = np.array([0.7, -0.3, 0.4, 1.1])
    z = cp.Variable(4)
    x1, x2, y1, y2 = z[0], z[1], z[2], z[3]
    a1, a2, b1, b2 = zr
    h4 = 0.5 * (cp.square(x1 + y2) + cp.square(x2) + cp.square(y1))
    h5 = 0.5 * (cp.square(x1) + cp.square(y2) + cp.square(x2 + y1))
    h4r = 0.5 * ((a1 + b2) ** 2 + a2**2 + b1**2)
    h5r = 0.5 * (a1**2 + b2**2 + (a2 + b1) ** 2)
    h4t = (a1 + b2) * (x1 + y2) + a2 * x2 + b1 * y1 - h4r
    h5t = a1 * x1 + b2 * y2 + (a2 + b1) * (x2 + y1) - h5r
    left = 4 * h4r * h4t - 2 * h4r**2 + 4 * h5r * h5t - 2 * h5r**2 - cp.square(h4 + h5)
    right = cp.square(cp.pos(cp.maximum(h4 - h5t, h5 - h4t)))  # the max is >= |h4 - h5| >= 0: pos is exact
    assert left.is_concave() and not left.is_convex()
    assert right.is_convex() and not right.is_concave()
    z.value = np.array([0.1, 0.9, -1.2, 0.3])
    assert left.value == pytest.approx(lemma2_left(z.value, zr), rel=1e-12)
    assert right.value == pytest.approx(lemma2_right(z.value, zr), rel=1e-12)


def test_det_bound_with_collinear_echoes_is_finite_and_valid(sc):
    """ERRATA 5: E4 = psi(r)/(...) is 0 when two echo positions are collinear with the target;
    the floor keeps the bound finite and valid."""
    rng = np.random.default_rng(13)
    targets = np.array([[0.1, -0.2]])
    xy_r = rng.uniform(-1.5, 1.5, (N, 2))
    xy_r[1] = targets[0] + 0.5 * (xy_r[0] - targets[0])  # slots 0, 1 and the target on one line
    xy_r[2] = targets[0] - 1.3 * (xy_r[0] - targets[0])  # slot 2 too: the whole window (0, 1, 2) is collinear
    rows, k = make_rows(xy_r, targets, sc_=sc)
    z = k.z_r
    assert np.min((z[0] * z[3] - z[2] * z[1]) ** 2) < 1e-20
    for arr in (k.inv_sqrt_psi, k.kb, k.beta1, k.beta2, k.pair_scale, k.det_r):
        assert np.all(np.isfinite(arr))
    g2_r = sg.det_bound(sc, rows, k, xy_r[:, 0], xy_r[:, 1])
    _, det_r = exact_windows(sc, rows, xy_r[:, 0], xy_r[:, 1])
    assert np.all(np.isfinite(g2_r))
    assert np.all(g2_r <= det_r + 1e-9 * np.abs(det_r).max())
    # the gap at r is of the floor's size: psi_floor (1e-6) of the pair's own scale, not absolute
    assert np.all(det_r - g2_r <= 1e-5 * k.pair_scale.max())
    for _ in range(300):
        xy = xy_r + rng.uniform(-1, 1, xy_r.shape) * rng.choice([1e-3, 0.1, 1.0])
        g2 = sg.det_bound(sc, rows, k, xy[:, 0], xy[:, 1])
        _, det = exact_windows(sc, rows, xy[:, 0], xy[:, 1])
        assert np.all(np.isfinite(g2))
        assert np.all(g2 <= det + 1e-9 * (np.abs(det) + k.det_r + np.abs(g2)))


# ----------------------------------------------------------------------------------------------
# ERRATA 4: units


@pytest.mark.parametrize("collinear", [False, True])
def test_two_length_units_give_the_same_crb_and_normalised_rows(paper_model, collinear):
    rng = np.random.default_rng(14)
    xy_r_m = rng.uniform(-150, 150, (N, 2))
    targets_m = rng.uniform(-50, 50, (2, 2))
    if collinear:
        xy_r_m[1] = targets_m[0] + 0.4 * (xy_r_m[0] - targets_m[0])
    xy_m = xy_r_m + rng.normal(0, 10, (N, 2))
    phi_m2 = crb.crb_m2(dataclasses.replace(paper_model, localization_slots=L), xy_r_m, targets_m)
    xi_m2 = 3.0
    out = []
    for unit in (1.0, 100.0, 37.0):
        sc_u = sg.Scaled.of(paper_model, unit)
        assert sc_u.eta == pytest.approx(paper_model.eta_m2 / unit**2, rel=1e-15)
        assert sc_u.g0 == pytest.approx(paper_model.g0_m2 / unit**2, rel=1e-15)
        assert sc_u.altitude == pytest.approx(paper_model.altitude_m / unit, rel=1e-15)
        rows, k = make_rows(xy_r_m / unit, targets_m / unit, sc_=sc_u)
        # CRB in m^2 from the scaled FIM
        assert (k.trace_r / k.det_r) * unit**2 == pytest.approx(phi_m2[rows.start_slot, rows.target], rel=1e-8)
        xi = xi_m2 / unit**2
        row_r = sg.crb_row_values(sg.NUMPY, sc_u, rows, k, xy_r_m[:, 0] / unit, xy_r_m[:, 1] / unit, xi, xi)
        row = sg.crb_row_values(sg.NUMPY, sc_u, rows, k, xy_m[:, 0] / unit, xy_m[:, 1] / unit, xi, xi)
        out.append((row_r, row))
    for row_r, row in out[1:]:
        assert row_r == pytest.approx(out[0][0], rel=1e-8, abs=1e-10)
        assert row == pytest.approx(out[0][1], rel=1e-8, abs=1e-10)


def test_eta_scaled_by_unit_to_the_fourth_would_change_the_crb(paper_model):
    """The check above has power: with eta/unit^4 (the wrong units) the CRB in m^2 is not preserved."""
    xy_m = np.array([[50.0, 0.0], [0.0, 60.0], [-40.0, -30.0]])
    s_m = np.array([5.0, 5.0])
    unit = 100.0
    ok = sg.Scaled.of(paper_model, unit)
    phi = crb.crb_m2(dataclasses.replace(paper_model, localization_slots=3), xy_m, s_m[None, :])[0, 0]

    def crb_scaled(eta):
        q = xy_m / unit - s_m / unit
        t = (q**2).sum(1) + ok.altitude**2
        w = eta / t**3 + 8 / t**2
        a, b, c = np.sum(w * q[:, 0] ** 2), np.sum(w * q[:, 1] ** 2), np.sum(w * q[:, 0] * q[:, 1])
        return (a + b) / (a * b - c * c) * unit**2

    assert crb_scaled(ok.eta) == pytest.approx(phi, rel=1e-10)
    assert crb_scaled(paper_model.eta_m2 / unit**4) > 100 * phi


def test_objective_terms_do_not_depend_on_the_length_unit(paper_model):
    rng = np.random.default_rng(15)
    users_m, xy_r_m = rng.uniform(-200, 200, (3, 2)), rng.uniform(-200, 200, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 3)))
    xy_m, a = xy_r_m + rng.normal(0, 20, (N, 2)), _sched(rng.uniform(size=(N, 3)))
    vals = []
    for unit in (1.0, 100.0):
        sc_u = sg.Scaled.of(paper_model, unit)
        k = sg.objective_coeffs(sc_u, users_m / unit, xy_r_m / unit, a_r, 1e-6)
        vals.append(sg.objective_terms(sg.NUMPY, sc_u, users_m / unit, xy_m[:, 0] / unit, xy_m[:, 1] / unit, a, k))
    assert vals[0] == pytest.approx(vals[1], rel=1e-9)


def test_default_unit_is_four_tenths_of_the_detection_radius(paper_model):
    assert sg.default_unit_m(paper_model) == pytest.approx(0.4 * paper_model.detection_radius_m)
    assert sg.Scaled.of(paper_model).unit_m == pytest.approx(100.0)


# ----------------------------------------------------------------------------------------------
# numpy evaluator == CVXPY expression


def _assign_epigraphs(ops):
    """Give every epigraph variable of a CvxpyOps the value of its expression (v >= f becomes v = f)."""
    for con in ops.constraints:
        expr, var = con.args  # ``v >= f`` is stored as ``f <= v``
        assert isinstance(var, cp.Variable)
        var.value = np.asarray(expr.value, float).reshape(var.shape)


def test_numpy_and_cvxpy_crb_rows_agree(sc):
    rng = np.random.default_rng(16)
    xy_r, targets = rng.uniform(-1.5, 1.5, (N, 2)), rng.uniform(-0.5, 0.5, (3, 2))
    rows, k = make_rows(xy_r, targets, sc_=sc)
    ops = sg.CvxpyOps()
    x, y = cp.Variable(N), cp.Variable(N)
    expr = sg.crb_row_values(ops, sc, rows, k, x, y, 0.5, 0.5 * (1 - 1e-6))
    for scale in (0.0, 0.003, 0.03):  # small enough that every tangent plane of d^2 stays > 0 (the domain)
        xy = xy_r + scale * rng.normal(size=xy_r.shape)
        x.value, y.value = xy[:, 0], xy[:, 1]
        _assign_epigraphs(ops)
        ref = sg.crb_row_values(sg.NUMPY, sc, rows, k, xy[:, 0], xy[:, 1], 0.5, 0.5 * (1 - 1e-6))
        assert np.all(np.isfinite(ref))
        assert expr.value == pytest.approx(ref, rel=1e-9, abs=1e-9 * (1 + np.abs(ref).max()))


def test_numpy_and_cvxpy_objective_terms_agree(sc):
    rng = np.random.default_rng(17)
    users, xy_r = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (N, 2))
    a_r = _sched(rng.uniform(size=(N, 3)))
    k = sg.objective_coeffs(sc, users, xy_r, a_r, 1e-6)
    ops = sg.CvxpyOps()
    x, y, a = cp.Variable(N), cp.Variable(N), cp.Variable((N, 3))
    expr = sg.objective_terms(ops, sc, users, x, y, a, k)
    for _ in range(3):
        xy, av = xy_r + rng.normal(0, 0.5, (N, 2)), _sched(rng.uniform(size=(N, 3)))
        x.value, y.value, a.value = xy[:, 0], xy[:, 1], av
        _assign_epigraphs(ops)
        ref = sg.objective_terms(sg.NUMPY, sc, users, xy[:, 0], xy[:, 1], av, k)
        assert expr.value == pytest.approx(ref, rel=1e-10, abs=1e-10)


# ----------------------------------------------------------------------------------------------
# row indexing


@pytest.mark.parametrize("n,l", [(5, 3), (8, 4), (6, 6)])
def test_window_pairs_are_exactly_the_pairs_sharing_a_window(n, l):
    pairs = {tuple(p) for p in sg.window_pairs(n, l)}
    ref = {(i, j) for i in range(n) for j in range(i + 1, n) if any(((i - m) % n < l) and ((j - m) % n < l) for m in range(n))}
    assert pairs == ref


def test_row_incidence_counts_slots_and_pairs_of_each_window():
    targets = np.zeros((2, 2))
    rows = sg.crb_rows(8, 4, targets, np.array([0, 6, 7, 3]), np.array([0, 1, 0, 1]))
    assert np.all(np.asarray(rows.slot_matrix.sum(1)).ravel() == 4)
    assert np.all(np.asarray(rows.pair_matrix.sum(1)).ravel() == 6)  # C(4, 2)
    # row 1 (start 6) uses slots 6, 7, 0, 1 of target 1
    used = rows.slot_matrix[1].toarray().ravel() > 0
    assert sorted(rows.slot_n[used].tolist()) == [0, 1, 6, 7] and np.all(rows.slot_s[used] == 1)
