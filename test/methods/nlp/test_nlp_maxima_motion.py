"""Where the NLP's CRB rows sit: ``maxima_motion`` (first-order motion of a window's CRB maximum) and
``maxima.features`` (interior / edge / vertex / arc classification).

The motion maps are checked against a direct numerical maximization that shares nothing with the
CasADi kernels: Phi in numpy (complex arithmetic), exact gradients by the complex step,
Newton's method to the maximum. For random windows, the maximum of the perturbed window must
sit where ``s* + B dq`` (interior, edge) or ``theta* + b . dq`` (circle) predicts, to second
order: the prediction error shrinks ~4x when dq is halved (a wrong map leaves a first-order
error that only halves).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from uav_isac_ros.methods.nlp.maxima import crb_gradient_at_points, features
from uav_isac_ros.methods.nlp.maxima_motion import arc_maps, point_maps
from uav_isac_ros.model.regions import Circle, Polygon, Region
from uav_isac_ros.model.scaling import default_unit_m

L = 5
CS = 1e-30  # complex step
NOISE = 1e-8  # position error of the direct maximization (scaled unit), far below the remainders


@pytest.fixture(scope="module")
def scaled(paper_model):
    u = default_unit_m(paper_model)
    return paper_model.altitude_m / u, paper_model.eta_m2 / u**2


def _phi(s, qw, alt, eta):
    """Phi(s; q_w) in numpy; works for complex s (complex-step derivatives)."""
    u, v = qw[:L] - s[0], qw[L:] - s[1]
    t = u * u + v * v + alt**2
    w = eta / t**3 + 8.0 / t**2
    a, b, c = (w * u * u).sum(), (w * v * v).sum(), (w * u * v).sum()
    return (a + b) / (a * b - c * c)


def _logphi(s, qw, alt, eta):
    return np.log(_phi(s, qw, alt, eta))


def _grad(f, x):
    """Exact gradient by the complex step."""
    out = np.empty(x.size)
    for i in range(x.size):
        e = np.zeros(x.size, complex)
        e[i] = 1j * CS
        out[i] = f(x + e).imag / CS
    return out


def _hess(f, x, h=1e-6):
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        cols.append((_grad(f, x + e) - _grad(f, x - e)) / (2 * h))
    hm = np.column_stack(cols)
    return 0.5 * (hm + hm.T)


def _newton_max(f, x0, iters=80):
    """Local maximum of f from x0: Newton on the exact (complex-step) gradient, damped far from it."""
    x = np.asarray(x0, float).copy()
    for _ in range(iters):
        g, h = _grad(f, x), _hess(f, x)
        if np.any(np.linalg.eigvalsh(h) >= 0):
            raise ValueError("not in a region of strict concavity")
        step = -np.linalg.solve(h, g)
        if np.linalg.norm(step) > 0.02:
            step *= 0.02 / np.linalg.norm(step)
        x = x + step
        if np.linalg.norm(step) < 1e-13:
            break
    g, h = _grad(f, x), _hess(f, x)
    if np.linalg.norm(np.linalg.solve(h, g)) > 1e-11 or np.any(np.linalg.eigvalsh(h) >= 0):
        raise ValueError("no strict maximum reached")
    return x


def _random_window(rng):
    """L echo positions along a noisy arc (scaled unit), [x.., y..]."""
    r = rng.uniform(0.5, 1.0)
    th = rng.uniform(0, 2 * np.pi) + np.cumsum(np.full(L, rng.uniform(0.2, 0.35)))
    xy = r * np.column_stack((np.cos(th), np.sin(th))) + rng.normal(scale=0.02, size=(L, 2))
    return np.concatenate((xy[:, 0], xy[:, 1]))


def _grid_max_1d(f, grid):
    """The strict local maximum of a 1-D function nearest the middle of a grid (polished by Newton)."""
    vals = np.array([f(np.array([t])) for t in grid])
    idx = [i for i in range(1, grid.size - 1) if vals[i] > vals[i - 1] and vals[i] > vals[i + 1]]
    for i in sorted(idx, key=lambda i: abs(i - grid.size // 2)):
        try:
            return _newton_max(f, np.array([grid[i]]))
        except ValueError:
            continue
    return None


def _window_with_interior_max(seed, alt, eta):
    """A random window and a strict interior local maximum of log Phi (most windows have none: Phi
    grows away from the echoes; some have one under the flight path). Deterministic in the seed."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    for _ in range(40):
        qw = _random_window(rng)
        f = lambda s, q=qw: _logphi(s, q, alt, eta)  # noqa: E731
        path = np.column_stack((qw[:L], qw[L:]))
        for s0 in np.vstack((path, 0.5 * (path[1:] + path[:-1]))):
            with np.errstate(all="ignore"):
                r = minimize(lambda s: -f(s).real, s0, method="Nelder-Mead", options=dict(xatol=1e-7, fatol=1e-12))
            if np.linalg.norm(r.x - path.mean(axis=0)) > 1.0:
                continue  # run off to where Phi grows without bound
            try:
                s = _newton_max(f, r.x)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if np.linalg.norm(s - path.mean(axis=0)) < 1.0:
                return rng, qw, s
    raise AssertionError("no window with an interior maximum found")


def _errors_shrink_quadratically(errs, moves):
    e = np.asarray(errs)
    assert moves[0] > 1e-5, moves  # the maximum did move
    assert e[0] <= 0.05 * moves[0], (e, moves)  # first order right
    for a, b in zip(e[:-1], e[1:]):  # and the remainder is second order (down to the maximizer's noise)
        assert b < NOISE or a / b > 3.0, e


def _unit_dq(rng, size=4e-3):
    dq = rng.normal(size=2 * L)
    return dq * size / np.linalg.norm(dq)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_interior_maximum_moves_as_point_maps_predicts(scaled, seed):
    alt, eta = scaled
    rng, qw, s_star = _window_with_interior_max(seed, alt, eta)
    b = point_maps(qw[None, :], s_star[None, :], np.array(["interior"], dtype=object), np.zeros((1, 2)), alt, eta)[0]
    assert b.shape == (2, 2 * L) and np.any(b != 0)
    dq = _unit_dq(rng)
    errs, moves = [], []
    for scale in (1.0, 0.5, 0.25):
        q1 = qw + scale * dq
        s1 = _newton_max(lambda s: _logphi(s, q1, alt, eta), s_star)
        moves.append(np.linalg.norm(s1 - s_star))
        errs.append(np.linalg.norm(s1 - s_star - b @ (scale * dq)))
    _errors_shrink_quadratically(errs, moves)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_edge_maximum_moves_along_the_edge_as_predicted(scaled, seed):
    alt, eta = scaled
    rng = np.random.default_rng(20 + seed)
    for _ in range(40):
        qw = _random_window(rng)
        ang = rng.uniform(0, np.pi)
        e_dir = np.array([math.cos(ang), math.sin(ang)])
        p0 = np.array([qw[:L].mean(), qw[L:].mean()]) + rng.normal(scale=0.2, size=2)

        def along(q, p0=p0, e_dir=e_dir):
            return lambda lam: _logphi(p0 + lam[0] * e_dir, q, alt, eta)

        lam0 = _grid_max_1d(along(qw), np.linspace(-1.0, 1.0, 401))
        if lam0 is not None:
            break
    assert lam0 is not None
    s_star = p0 + lam0[0] * e_dir
    normal = np.array([-e_dir[1], e_dir[0]])
    dq = _unit_dq(rng)
    maps = []
    for d in (e_dir, -e_dir):  # the edge's orientation (the polygon's vertex order) does not matter
        b = point_maps(qw[None, :], s_star[None, :], np.array(["edge"], dtype=object), d[None, :], alt, eta)[0]
        assert np.allclose(normal @ b, 0.0, atol=1e-12)  # along the edge only
        maps.append(b)
    np.testing.assert_allclose(maps[0], maps[1], rtol=1e-12, atol=1e-15)
    errs, moves = [], []
    for scale in (1.0, 0.5, 0.25):
        lam1 = _newton_max(along(qw + scale * dq), lam0)
        s1 = p0 + lam1[0] * e_dir
        moves.append(np.linalg.norm(s1 - s_star))
        errs.append(np.linalg.norm(s1 - s_star - maps[0] @ (scale * dq)))
    _errors_shrink_quadratically(errs, moves)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_circle_maximum_moves_along_the_circle_as_arc_maps_predicts(scaled, seed):
    alt, eta = scaled
    rng = np.random.default_rng(40 + seed)
    for _ in range(40):
        qw = _random_window(rng)
        center = np.array([qw[:L].mean(), qw[L:].mean()]) + rng.normal(scale=0.2, size=2)
        rho = rng.uniform(0.15, 0.5)

        def on_circle(q, center=center, rho=rho):
            return lambda th: _logphi(center + rho * np.array([np.cos(th[0]), np.sin(th[0])]), q, alt, eta)

        th0 = _grid_max_1d(on_circle(qw), np.linspace(-np.pi, np.pi, 721))
        if th0 is not None:
            break
    assert th0 is not None
    th0 = th0[0]
    b = arc_maps(qw[None, :], np.array([th0]), center[None, :], np.array([rho]), alt, eta)[0]
    assert b.shape == (2 * L,) and np.any(b != 0)
    dq = _unit_dq(rng)
    errs, moves = [], []
    for scale in (1.0, 0.5, 0.25):
        th1 = _newton_max(on_circle(qw + scale * dq), np.array([th0]))[0]
        moves.append(abs(th1 - th0))
        errs.append(abs(th1 - th0 - b @ (scale * dq)))
    _errors_shrink_quadratically(errs, moves)


def test_maps_are_zero_where_the_point_is_fixed_or_not_a_strict_maximum(scaled):
    """A point moves only where the curvature of Phi shows a strict maximum (independent Hessian here)."""
    alt, eta = scaled
    rng, qw, s_int = _window_with_interior_max(0, alt, eta)
    pts = np.vstack((s_int, s_int, s_int, s_int + rng.normal(scale=0.3, size=(12, 2))))
    kinds = np.array(["vertex", "fixed", "interior"] + ["interior"] * 12, dtype=object)
    b = point_maps(np.repeat(qw[None, :], pts.shape[0], axis=0), pts, kinds, np.zeros((pts.shape[0], 2)), alt, eta)
    assert np.all(b[:2] == 0.0) and np.any(b[2] != 0.0)
    strict = [bool(np.all(np.linalg.eigvalsh(_hess(lambda s: _phi(s, qw, alt, eta), p)) < 0)) for p in pts[3:]]
    assert 0 < sum(strict) < len(strict) or not all(strict)  # both cases occur among the random points
    for p, ok, bi in zip(pts[3:], strict, b[3:]):
        assert np.any(bi != 0.0) == ok, p
    # on a circle, a point where Phi has a minimum along the circle does not move
    center, rho = s_int + np.array([0.05, 0.0]), 0.05
    f = lambda th: -_logphi(center + rho * np.array([np.cos(th[0]), np.sin(th[0])]), qw, alt, eta)  # noqa: E731
    th_min = _grid_max_1d(f, np.linspace(-np.pi, np.pi, 721))  # a maximum of -log Phi
    assert th_min is not None
    assert np.all(arc_maps(qw[None, :], th_min, center[None, :], np.array([rho]), alt, eta) == 0.0)
    assert point_maps(np.zeros((0, 2 * L)), np.zeros((0, 2)), np.array([], dtype=object), np.zeros((0, 2)),
                      alt, eta).shape == (0, 2, 2 * L)
    assert arc_maps(np.zeros((0, 2 * L)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), alt, eta).shape == (0, 2 * L)


# ---------------------------------------------------------------------------------------------
# features: where a maximum sits on D

TOL = 0.5


def _classify(region, pts, grads):
    return features(region, np.asarray(pts, float), np.asarray(grads, float), tolerance_m=TOL)


def test_features_on_a_circle():
    region = Region([Circle((10.0, -5.0), 20.0)])
    c = np.array([10.0, -5.0])
    ang = 0.7
    out = np.array([math.cos(ang), math.sin(ang)])
    near = c + (20.0 - 0.2) * out  # 0.2 m inside the boundary
    pts = [near, near, c + 5.0 * out, c + 19.0 * out]
    grads = [out, -out, out, out]  # rising outward, falling outward, well inside, 1 m inside (beyond TOL)
    f = _classify(region, pts, grads)
    assert [x.kind for x in f] == ["arc", "interior", "interior", "interior"]
    assert np.allclose(f[0].point_m, c + 20.0 * out)  # projected onto the circle
    assert np.allclose(f[0].center_m, c) and f[0].radius_m == 20.0 and f[0].direction is None
    assert np.allclose(f[1].point_m, near) and f[1].center_m is None


RECT = [(0.0, 0.0), (60.0, 0.0), (60.0, 40.0), (0.0, 40.0)]


@pytest.mark.parametrize("vertices", [RECT, RECT[::-1], RECT[2:] + RECT[:2], (RECT[2:] + RECT[:2])[::-1]],
                         ids=["ccw", "cw", "ccw-other-first", "cw-other-first"])
def test_features_on_a_convex_polygon_in_any_orientation(vertices):
    region = Region([Polygon(tuple(vertices))])
    pts = [(30.0, 0.2), (30.0, 0.2), (59.8, 20.0), (0.0, 40.0), (30.0, 20.0), (30.0, 39.7)]
    grads = [(0.0, -1.0),  # bottom edge, rising outward (down)
             (0.0, 1.0),  # bottom edge, falling outward: interior
             (1.0, 0.3),  # right edge, rising outward
             (-1.0, 1.0),  # at the top-left vertex, rising out through both edges
             (1.0, 1.0),  # the middle
             (0.0, 1.0)]  # top edge, rising outward
    f = _classify(region, pts, grads)
    assert [x.kind for x in f] == ["edge", "interior", "edge", "vertex", "interior", "edge"]
    assert np.allclose(f[0].point_m, (30.0, 0.0)) and np.allclose(np.abs(f[0].direction), (1.0, 0.0))
    assert np.allclose(f[2].point_m, (60.0, 20.0)) and np.allclose(np.abs(f[2].direction), (0.0, 1.0))
    assert np.allclose(f[3].point_m, (0.0, 40.0)) and f[3].direction is None
    assert np.allclose(f[5].point_m, (30.0, 40.0))
    assert np.allclose(f[1].point_m, (30.0, 0.2)) and np.allclose(f[4].point_m, (30.0, 20.0))
    for x in (f[0], f[2], f[5]):
        assert np.linalg.norm(x.direction) == pytest.approx(1.0)


L_SHAPE = [(0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (10.0, 10.0), (10.0, 30.0), (0.0, 30.0)]  # reflex vertex (10, 10)


@pytest.mark.parametrize("vertices", [L_SHAPE, L_SHAPE[::-1], L_SHAPE[3:] + L_SHAPE[:3]], ids=["ccw", "cw", "other-first"])
def test_features_on_a_non_convex_polygon(vertices):
    region = Region([Polygon(tuple(vertices))])
    pts = [(25.0, 9.8),  # below the inner horizontal edge y = 10 (x in 10..40): outward is +y
           (25.0, 9.8),
           (10.2, 20.0),  # left of the inner vertical edge x = 10 (y in 10..30): outward is +x
           (9.8, 9.8),  # at the reflex vertex
           (5.0, 5.0),  # inside, far from every edge
           (39.8, 5.0)]  # the right edge x = 40: outward +x
    grads = [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (1.0, 1.0), (1.0, 0.0), (1.0, 0.0)]
    f = _classify(region, pts, grads)
    assert [x.kind for x in f] == ["edge", "interior", "edge", "vertex", "interior", "edge"]
    assert np.allclose(f[0].point_m, (25.0, 10.0)) and np.allclose(np.abs(f[0].direction), (1.0, 0.0))
    assert np.allclose(f[2].point_m, (10.0, 20.0)) and np.allclose(np.abs(f[2].direction), (0.0, 1.0))
    assert np.allclose(f[3].point_m, (10.0, 10.0))
    assert np.allclose(f[5].point_m, (40.0, 5.0))


def test_features_several_parts_the_nearest_boundary_wins():
    region = Region([Circle((0.0, 0.0), 10.0), Polygon(((9.0, -5.0), (30.0, -5.0), (30.0, 5.0), (9.0, 5.0)))])
    # (9.8, 0): 0.2 m inside the circle's boundary and 0.8 m right of the polygon's left edge (beyond TOL);
    # (29.9, 0): the polygon's right edge
    f = _classify(region, [(9.8, 0.0), (29.9, 0.0), (9.4, 0.0)], [(1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)])
    assert [x.kind for x in f] == ["arc", "edge", "edge"]
    assert np.allclose(f[0].point_m, (10.0, 0.0)) and np.allclose(f[0].center_m, (0.0, 0.0))
    assert np.allclose(f[1].point_m, (30.0, 0.0))
    assert np.allclose(f[2].point_m, (9.0, 0.0))  # the polygon's left edge, rising outward (-x)


@pytest.mark.parametrize("vertices", [RECT, RECT[::-1]], ids=["ccw", "cw"])
def test_features_a_maximum_next_to_a_corner_is_the_vertex(vertices):
    region = Region([Polygon(tuple(vertices))])
    near = (1e-6, 40.0 - 2e-6)  # 1e-6 m from the left edge, 2e-6 m from the top edge, well within TOL of (0, 40)
    f = _classify(region, [near], [(-1.0, 1.0)])  # the CRB rises out of D through both edges: the maximum is the corner
    assert f[0].kind == "vertex" and np.allclose(f[0].point_m, (0.0, 40.0))


def test_crb_gradient_at_points_matches_the_exact_gradient(paper_model):
    """The central differences that decide 'rising outward' against the complex-step gradient of Phi (metres)."""
    rng = np.random.default_rng(8)
    model = paper_model
    n, l = model.num_slots, model.localization_slots
    ang = 2 * np.pi * np.arange(n) / n
    xy = 80.0 * np.column_stack((np.cos(ang), np.sin(ang))) + rng.normal(scale=5.0, size=(n, 2))
    pts = rng.uniform(-40, 40, size=(6, 2))
    slots = rng.integers(0, n, size=6)
    g = crb_gradient_at_points(model, xy, slots, pts)
    for i in range(6):
        idx = (slots[i] + np.arange(l)) % n
        qw = np.concatenate((xy[idx, 0], xy[idx, 1]))
        ref = _grad(lambda s: _phi(s, qw, model.altitude_m, model.eta_m2), pts[i])
        np.testing.assert_allclose(g[i], ref, rtol=1e-5, atol=1e-7 * np.abs(ref).max())
