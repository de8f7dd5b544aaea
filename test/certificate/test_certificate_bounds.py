"""The certificate's building blocks: the Cauchy-Binet form, interval products, and the soundness of
a cell's bound (``certificate.bounds``) and of the cell geometry (``certificate.geometry``).

Soundness is tested against *exact* rational arithmetic: Phi is a rational function of the float
inputs (t = u^2 + v^2 + H^2, w = eta/t^3 + 8/t^2, trace and det in the Cauchy-Binet form), so the
true value at a float point is computed with ``fractions.Fraction``; a bound must be at least that
value at every sampled point of the cell (corners, edges, random interior points, points of D).
"""
from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_isac_ros.certificate import intervals as iv
from uav_isac_ros.certificate.bounds import cell_bounds
from uav_isac_ros.certificate.geometry import BOUNDARY, INSIDE, OUTSIDE, RegionCells
from uav_isac_ros.certificate.terms import crb_bounds, peak_t_m2, trace_det, trace_term
from uav_isac_ros.model.crb import crb_for_windows, crb_m2
from uav_isac_ros.model.regions import Circle, Polygon, Region

HSET = settings(max_examples=60, deadline=None, derandomize=True)


def exact_crb(q_m: np.ndarray, point_m: np.ndarray, altitude_m: float, eta_m2: float) -> Fraction | float:
    """Phi at one point, exactly (rational arithmetic on the float inputs); inf where det J = 0."""
    h2, eta = Fraction(altitude_m) ** 2, Fraction(eta_m2)
    sx, sy = Fraction(point_m[0]), Fraction(point_m[1])
    u = [Fraction(x) - sx for x in q_m[:, 0]]
    v = [Fraction(y) - sy for y in q_m[:, 1]]
    t = [a * a + b * b + h2 for a, b in zip(u, v)]
    w = [eta / (x * x * x) + 8 / (x * x) for x in t]
    tr = sum(wi * (ti - h2) for wi, ti in zip(w, t))
    det = sum(w[i] * w[j] * (u[i] * v[j] - u[j] * v[i]) ** 2 for i in range(len(t)) for j in range(i + 1, len(t)))
    return tr / det if det > 0 else float("inf")


def exact_max(q_m, points_m, altitude_m, eta_m2, model, top: int = 6):
    """The exact maximum of Phi over the points, taken among the ``top`` largest float values."""
    _, hi = crb_bounds(model, q_m, np.zeros(len(points_m), int), points_m)
    order = np.argsort(-np.where(np.isnan(hi), np.inf, hi))[:top]
    return max(exact_crb(q_m, points_m[k], altitude_m, eta_m2) for k in order)


@pytest.fixture(scope="module")
def base_model(paper_model):
    return paper_model


@st.composite
def windows(draw):
    """(L, H, eta, window positions): spread positions, or nearly collinear ones (a line plus noise
    from 1e-6 m to 1 m), the case where the CRB has a narrow ridge."""
    L = draw(st.integers(3, 6))
    h = draw(st.floats(2.0, 120.0))
    eta = 10.0 ** draw(st.floats(1.0, 10.0))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):
        q = rng.normal(0.0, draw(st.floats(1.0, 80.0)), (L, 2))
    else:
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        q = rng.normal(0.0, 20.0, 2) + np.outer(rng.uniform(-60.0, 60.0, L), d)
        q += rng.normal(0.0, 10.0 ** draw(st.floats(-6.0, 0.0)), (L, 2))
    return L, h, eta, q, rng


def _model(base, L, h, eta):
    return replace(base, localization_slots=L, num_slots=L, altitude_m=h, eta_m2=eta)


def _cell_points(p, r, rng, n_random=150):
    t = np.linspace(-1.0, 1.0, 11)
    edges = np.vstack([np.column_stack((t, np.full_like(t, s))) for s in (-1.0, 1.0)]
                      + [np.column_stack((np.full_like(t, s), t)) for s in (-1.0, 1.0)])
    return p + r * np.vstack((edges, rng.uniform(-1.0, 1.0, (n_random, 2))))


# -- the Cauchy-Binet form ----------------------------------------------------------------------


@HSET
@given(case=windows())
def test_cauchy_binet_trace_and_det_equal_the_fim_of_crb_py(base_model, case):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    pts = q.mean(0) + rng.normal(0.0, 40.0, (50, 2))
    tr, det = trace_det(model, q, np.zeros(50, int), pts)
    from uav_isac_ros.model.crb import fisher

    f = fisher(model, q, pts)
    assert tr == pytest.approx(f.trace[0], rel=1e-12)
    # Theta_a Theta_b - Theta_c^2 cancels; it equals the non-negative sum to its rounding error
    scale = f.theta_a[0] * f.theta_b[0]
    assert np.all(np.abs(det - f.det[0]) <= 1e-12 * scale)
    phi = crb_for_windows(model, q, np.zeros(50, int), pts)
    good = f.det[0] > 1e-6 * scale  # well-conditioned points: the two formulas agree to rounding
    assert tr[good] / det[good] == pytest.approx(phi[good], rel=1e-9)


def test_cauchy_binet_equals_crb_py_on_the_paper_model(paper_model):
    rng = np.random.default_rng(4)
    xy = rng.uniform(-150.0, 150.0, (paper_model.num_slots, 2))
    pts = rng.uniform(-50.0, 50.0, (300, 2))
    slots = rng.integers(0, paper_model.num_slots, 300)
    tr, det = trace_det(paper_model, xy, slots, pts)
    assert tr / det == pytest.approx(crb_for_windows(paper_model, xy, slots, pts), rel=1e-12)
    assert tr / det == pytest.approx(crb_m2(paper_model, xy, pts)[slots, np.arange(300)], rel=1e-12)


@HSET
@given(case=windows())
def test_point_bounds_bracket_the_exact_value(base_model, case):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    pts = q.mean(0) + rng.normal(0.0, 30.0, (8, 2))
    lo, hi = crb_bounds(model, q, np.zeros(8, int), pts)
    for k in range(8):
        exact = exact_crb(q, pts[k], h, eta)
        assert lo[k] <= exact <= hi[k]


@HSET
@given(h=st.floats(1.0, 200.0), eta=st.floats(1.0, 1e10))
def test_trace_term_peaks_at_the_closed_form_t_star(base_model, h, eta):
    model = replace(base_model, altitude_m=h, eta_m2=eta)
    ts = peak_t_m2(model)
    assert ts > h * h
    grid = h * h * (1.0 + np.geomspace(1e-6, 1e6, 4001))
    assert trace_term(model, np.array([ts]))[0] >= trace_term(model, grid).max() * (1 - 1e-12)


# -- interval products --------------------------------------------------------------------------


@HSET
@given(seed=st.integers(0, 2**31 - 1))
def test_interval_operations_contain_every_result_of_members(seed):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.normal(0, 3, (2, 200)), axis=0)
    b = np.sort(rng.normal(0, 3, (2, 200)), axis=0)
    p = np.sort(np.abs(rng.normal(0, 3, (2, 200))), axis=0) + 0.1
    x = (a[0], a[1])
    y = (b[0], b[1])
    pp = (p[0], p[1])
    lam = rng.uniform(0, 1, (2, 50, 1))
    xs = a[0] + lam[0] * (a[1] - a[0])  # 50 members of each interval
    ys = b[0] + lam[1] * (b[1] - b[0])
    ps = p[0] + lam[1] * (p[1] - p[0])
    for (lo, hi), vals in ((iv.mul(x, y), xs * ys), (iv.mul_pos(x, pp), xs * ps), (iv.sub(x, y), xs - ys),
                           (iv.square(x), xs * xs), (iv.reciprocal_pos(pp), 1.0 / ps), (iv.scale(x, -2.5), -2.5 * xs)):
        assert np.all(lo <= vals) and np.all(vals <= hi)
    assert np.all(iv.magnitude(x) >= np.abs(xs))


# -- a cell's bound -----------------------------------------------------------------------------


@settings(max_examples=120, deadline=None, derandomize=True)
@given(case=windows(), log_half=st.floats(-3.0, 1.5), offset=st.floats(0.0, 60.0))
def test_cell_bound_is_at_least_phi_at_every_sampled_point_of_the_cell(base_model, case, log_half, offset):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    r = 10.0**log_half
    p = q[rng.integers(L)] + offset * rng.normal(size=2) / np.sqrt(2)  # near an echo position, or farther out
    if rng.random() < 0.3:  # on the window's line: the ridge
        p = q[0] + rng.uniform(-1, 2) * (q[-1] - q[0])
    cb = cell_bounds(model, q[None], p[None], r)
    pts = _cell_points(p, r, rng)
    assert cb.upper_m2[0] >= exact_max(q, pts, h, eta, model)
    assert cb.centre_lower_m2[0] <= exact_crb(q, p, h, eta) <= cb.centre_upper_m2[0]


def test_cell_bound_converges_at_second_order_inside_d_and_on_its_rim(paper_model):
    """The bound's excess over the cell's maximum falls about 4x per halving of the cell (first-order
    bounds halve it): at a point inside D, and at the rim maximum of a disc, where the cut matters."""
    q = np.array([[60.0, 0.0], [40.0, 45.0], [-5.0, 60.0], [-48.0, 35.0], [-60.0, -5.0]])
    model = replace(paper_model, num_slots=5)
    region = Region([Circle((0.0, 0.0), 30.0)])
    cells = RegionCells(region)
    ang = np.linspace(0.0, 2.0 * np.pi, 3601)
    rim = 30.0 * np.column_stack((np.cos(ang), np.sin(ang)))
    rim_max = rim[np.argmax(crb_for_windows(model, q, np.zeros(len(rim), int), rim))]
    t = np.linspace(-1.0, 1.0, 81)
    square = np.array(np.meshgrid(t, t)).reshape(2, -1).T
    for c in (np.array([3.0, -7.0]), rim_max):
        excess = []
        for r in (1.0, 0.5, 0.25, 0.125):
            kind, cut = cells.classify(c[None], r)
            pts = np.vstack((c + r * square, region.boundary(r / 200.0)))
            pts = pts[np.all(np.abs(pts - c) <= r, axis=1) & region.contains(pts)]
            cell_max = crb_for_windows(model, q, np.zeros(len(pts), int), pts).max()
            excess.append(cell_bounds(model, q[None], c[None], r, cut).upper_m2[0] / cell_max - 1.0)
        assert kind[0] == (INSIDE if c is not rim_max else BOUNDARY) and cut.active[0] == (c is rim_max)
        ratios = np.array(excess[:-1]) / np.array(excess[1:])
        assert np.all(excess) and np.all(ratios > 3.0), (c, excess, ratios)


def test_cell_whose_window_is_collinear_with_a_point_has_no_finite_bound(paper_model):
    model = replace(paper_model, num_slots=5)
    q = np.column_stack((np.linspace(-40, 40, 5), np.zeros(5)))  # all on y = 0: Phi = inf on that line
    cb = cell_bounds(model, q[None], np.array([[3.0, 0.2]]), 0.5)
    assert cb.upper_m2[0] == np.inf
    far = cell_bounds(model, q[None], np.array([[3.0, 30.0]]), 0.5)
    assert np.isfinite(far.upper_m2[0])


# -- cells against D: inside / outside / boundary with a cut ------------------------------------

REGIONS = {
    "disc": Region([Circle((0.0, 0.0), 20.0)]),
    "triangle": Region([Polygon(((-20.0, -10.0), (25.0, -5.0), (0.0, 22.0)))]),
    "l_shape_cw": Region([Polygon(tuple(reversed(((0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (10.0, 10.0), (10.0, 30.0), (0.0, 30.0)))))]),
    "star": Region([Polygon(tuple((12 * (1 + 0.6 * (k % 2)) * np.cos(a), 12 * (1 + 0.6 * (k % 2)) * np.sin(a))
                                  for k, a in enumerate(np.linspace(0, 2 * np.pi, 10, endpoint=False))))]),
    "disc_and_polygon": Region([Circle((-15.0, 0.0), 8.0),
                                Polygon(((0.0, -10.0), (20.0, -10.0), (20.0, -2.0), (8.0, -2.0), (8.0, 12.0), (0.0, 12.0)))]),
    "overlapping": Region([Circle((0.0, 0.0), 10.0), Polygon(((5.0, -5.0), (25.0, -5.0), (25.0, 5.0), (5.0, 5.0)))]),
}


def _boundary_near(region, p, r, n=60):
    """Points of D's boundary within reach of the cell: arcs of the circles and pieces of the edges."""
    out = []
    for c in region.circles:
        centre = np.asarray(c.center_m)
        a0 = np.arctan2(*(p - centre)[::-1])
        da = min(np.pi, 2.0 * r / c.radius_m)
        ang = a0 + np.linspace(-da, da, n)
        out.append(centre + c.radius_m * np.column_stack((np.cos(ang), np.sin(ang))))
    for part in region.polygons:
        v = part.vertices
        for a, b in zip(v, np.roll(v, -1, axis=0)):
            e = b - a
            t0 = np.dot(p - a, e) / np.dot(e, e)
            dt = 2.0 * r / np.linalg.norm(e)
            t = np.clip(np.linspace(t0 - dt, t0 + dt, n), 0.0, 1.0)
            out.append(a + t[:, None] * e)
        out.append(v)
    return np.vstack(out)


def _points_of_d_in_cell(region, p, r, rng):
    """Random points of the cell, D's boundary and vertices inside it; with a flag: in D."""
    pts = np.vstack((_cell_points(p, r, rng, 400), _boundary_near(region, p, r)))
    pts = pts[np.all(np.abs(pts - p) <= r, axis=1)]
    return pts, region.contains(pts)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(name=st.sampled_from(sorted(REGIONS)), seed=st.integers(0, 2**31 - 1), log_half=st.floats(-2.0, 1.0))
def test_cell_kind_and_cut_hold_every_point_of_d_in_the_cell(name, seed, log_half):
    region = REGIONS[name]
    cells = RegionCells(region)
    rng = np.random.default_rng(seed)
    r = 10.0**log_half
    rim = region.boundary(0.5)
    centres = rim[rng.integers(len(rim), size=40)] + rng.normal(0.0, 2.0 * r, (40, 2))  # mostly boundary cells
    kind, cut = cells.classify(centres, r)
    for c in range(40):
        pts, in_d = _points_of_d_in_cell(region, centres[c], r, rng)
        if kind[c] == OUTSIDE:
            assert not np.any(in_d)
        if kind[c] == INSIDE:
            assert np.all(in_d)
        if cut.active[c]:  # every point of D in the cell satisfies the half-plane
            assert np.all(pts[in_d] @ cut.a[c] <= cut.b[c] + 1e-9 * np.linalg.norm(cut.a[c]))
    assert set(np.unique(kind)) <= {OUTSIDE, INSIDE, BOUNDARY}


def test_small_cells_on_a_rim_are_cut_and_cells_at_a_vertex_are_not():
    cells = RegionCells(REGIONS["triangle"])
    edge_mid = np.array([[2.5, -7.5], [-10.0, 6.0]])  # midpoints of two edges
    kind, cut = cells.classify(edge_mid, 0.5)
    assert np.all(kind == BOUNDARY) and np.all(cut.active)
    kind, cut = cells.classify(np.array([[25.0, -5.0]]), 0.5)  # a vertex
    assert kind[0] == BOUNDARY and not cut.active[0]
    disc = RegionCells(REGIONS["disc"])
    kind, cut = disc.classify(np.array([[20.0, 0.0], [0.0, 0.0], [40.0, 0.0]]), 0.5)
    assert kind.tolist() == [BOUNDARY, INSIDE, OUTSIDE] and cut.active.tolist() == [True, False, False]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(name=st.sampled_from(sorted(REGIONS)), case=windows(), log_half=st.floats(-2.0, 1.0))
def test_bound_of_a_boundary_cell_with_its_cut_covers_every_point_of_d_in_it(base_model, name, case, log_half):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    region = REGIONS[name]
    cells = RegionCells(region)
    r = 10.0**log_half
    rim = region.boundary(0.5)
    centres = rim[rng.integers(len(rim), size=12)] + rng.normal(0.0, r, (12, 2))
    q = q - q.mean(0) + rim.mean(0) + rng.normal(0.0, 20.0, 2)  # the window over the region
    kind, cut = cells.classify(centres, r)
    cb = cell_bounds(model, np.repeat(q[None], 12, axis=0), centres, r, cut)
    for c in np.flatnonzero(kind != OUTSIDE):
        pts, in_d = _points_of_d_in_cell(region, centres[c], r, rng)
        if np.any(in_d):
            assert cb.upper_m2[c] >= exact_max(q, pts[in_d], h, eta, model)
