"""Soundness of the robust CRB certificate (``certificate.robust``, ``certify(tracking_tolerance_m=eps)``).

The guarantee: ``max_{s in D} max_{|q_n - x_n| <= eps} Phi(s; q) <= bound``. Every bound here is compared
with values *found* by an independent search: dense samples of targets in the cell and displacements in the
discs (uniform and on the circles), then a local maximiser (a batched projected ascent written here, polished by
scipy's SLSQP) over the target and all L displacements. Phi and its gradient come from this file's own FIM in
matrix form (``J = sum_n w_n a_n a_n^T``, ``Phi = tr J^-1``, ``dPhi = -tr(J^-2 dJ)``), not from the project's
Cauchy-Binet terms, and the value at the best point found is re-evaluated *exactly* in rational arithmetic
(``fractions.Fraction`` on the float inputs), so rounding in the probe cannot make a sound bound look unsound.

A bound below a found value is an unsoundness: such a test must stay failing (never xfail).
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from uav_isac_ros.certificate.robust import (
    position_slopes,
    robust_cell_bounds,
    taylor_below_level,
    worst_displacements,
)
from uav_isac_ros.certificate.terms import crb_bounds_of_positions

EPS_CHOICES = (0.25, 0.5, 1.0, 2.0, 5.0)
HALF_CHOICES = (10.0, 1.0, 0.1, 0.01)
SHRINK = 1.0 - 1e-9  # found points are kept this fraction inside the cell and the discs (checked exactly)
STATS: dict = defaultdict(list)  # (kind, eps) -> ratios bound / found, printed at the end of the module


# -- independent physics -------------------------------------------------------------------------


def phi_and_grad(q: np.ndarray, s: np.ndarray, h: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi (R,) and dPhi/da_n (R, L, 2) for echo positions q (R, L, 2) and targets s (R, 2), a_n = q_n - s.

    J = sum_n w(t_n) a_n a_n^T, w(t) = eta/t^3 + 8/t^2, t = |a|^2 + H^2; Phi = tr J^-1 by the explicit 2 x 2
    inverse; dPhi/da_n = -(2 w'_n (a_n^T M a_n) a_n + 2 w_n M a_n) with M = J^-2. +inf / NaN where det <= 0."""
    a = q - s[:, None, :]
    t = (a * a).sum(-1) + h * h
    w = eta / t**3 + 8.0 / t**2
    wp = -3.0 * eta / t**4 - 16.0 / t**3
    jm = np.einsum("rl,rli,rlj->rij", w, a, a)
    det = jm[:, 0, 0] * jm[:, 1, 1] - jm[:, 0, 1] ** 2
    tr = jm[:, 0, 0] + jm[:, 1, 1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ok = det > 0.0
        phi = np.where(ok, tr / np.where(ok, det, 1.0), np.inf)
        inv = np.stack((np.stack((jm[:, 1, 1], -jm[:, 0, 1]), -1), np.stack((-jm[:, 0, 1], jm[:, 0, 0]), -1)), -2)
        inv = inv / det[:, None, None]
        m2 = inv @ inv
        ma = np.einsum("rij,rlj->rli", m2, a)
        ama = (a * ma).sum(-1)
        ga = -(2.0 * wp * ama)[..., None] * a - 2.0 * w[..., None] * ma
    return phi, ga


def exact_phi(q: np.ndarray, s: np.ndarray, h: float, eta: float) -> Fraction | float:
    """Phi at one window (L, 2) and target (2,), exactly on the float inputs (matrix form); inf if det J = 0."""
    h2, e = Fraction(h) ** 2, Fraction(eta)
    sx, sy = Fraction(float(s[0])), Fraction(float(s[1]))
    jxx = jyy = jxy = Fraction(0)
    for x, y in q:
        u, v = Fraction(float(x)) - sx, Fraction(float(y)) - sy
        t = u * u + v * v + h2
        w = e / (t * t * t) + 8 / (t * t)
        jxx, jyy, jxy = jxx + w * u * u, jyy + w * v * v, jxy + w * u * v
    det = jxx * jyy - jxy * jxy
    return (jxx + jyy) / det if det > 0 else float("inf")


def within_exactly(q: np.ndarray, x: np.ndarray, eps: float) -> bool:
    """Every |q_n - x_n| <= eps in exact arithmetic."""
    e2 = Fraction(eps) ** 2
    return all((Fraction(float(a)) - Fraction(float(b))) ** 2 + (Fraction(float(c)) - Fraction(float(d))) ** 2 <= e2
               for (a, c), (b, d) in zip(q, x))


# -- an independent local maximiser over targets x displacements ----------------------------------


class Feasible:
    """Targets ``s = c + scale z`` with z in the unit box ("box") or unit disc ("disc"), displacements
    ``delta_n = eps y_n`` with |y_n| <= 1; everything kept ``SHRINK`` inside."""

    def __init__(self, poses, centre, scale, eps, shape, h, eta):
        self.x, self.c, self.k, self.eps, self.shape, self.h, self.eta = poses, centre, scale, eps, shape, h, eta

    def project(self, z, y):
        if self.shape == "box":
            z = np.clip(z, -SHRINK, SHRINK)
        else:
            nz = np.linalg.norm(z, axis=-1, keepdims=True)
            z = z * np.minimum(1.0, SHRINK / np.maximum(nz, 1e-300))
        ny = np.linalg.norm(y, axis=-1, keepdims=True)
        return z, y * np.minimum(1.0, SHRINK / np.maximum(ny, 1e-300))

    def points(self, z, y):
        return self.x + self.eps * y, self.c + self.k * z

    def value_grad(self, z, y):
        q, s = self.points(z, y)
        phi, ga = phi_and_grad(q, s, self.h, self.eta)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(np.isfinite(phi) & (phi > 0), np.log(phi), np.inf)
            g = ga / phi[:, None, None]
        return f, -self.k * g.sum(1), self.eps * g


def ascend(fs: Feasible, z, y, iters: int = 250):
    """Batched projected ascent of log Phi with a normalised step per row (grown on success, halved on failure)."""
    z, y = fs.project(z, y)
    f, gz, gy = fs.value_grad(z, y)
    alpha = np.full(z.shape[0], 0.25)
    for _ in range(iters):
        norm = np.sqrt((gz * gz).sum(-1) + (gy * gy).sum((-1, -2)))
        good = np.isfinite(norm) & (norm > 0) & np.isfinite(f) & (alpha > 1e-13)
        if not np.any(good):
            break
        step = np.where(good, alpha / np.where(good, norm, 1.0), 0.0)
        z2, y2 = fs.project(z + step[:, None] * gz, y + step[:, None, None] * gy)
        f2, gz2, gy2 = fs.value_grad(z2, y2)
        up = good & (f2 > f)
        z[up], y[up], f[up], gz[up], gy[up] = z2[up], y2[up], f2[up], gz2[up], gy2[up]
        alpha = np.where(up, alpha * 1.6, alpha * 0.5)
    return z, y, f


def polish(fs: Feasible, z0, y0):
    """SLSQP from one start (one row), box bounds on z, disc constraints on every y_n (and z for a disc)."""
    L = y0.shape[0]

    def unpack(v):
        return v[:2][None], v[2:].reshape(1, L, 2)

    def fun(v):
        f, gz, gy = fs.value_grad(*unpack(v))
        if not np.isfinite(f[0]):
            return 1e30, np.zeros_like(v)
        return -f[0], -np.concatenate((gz[0], gy[0].ravel()))

    cons = [{"type": "ineq", "fun": (lambda v, n=n: 1.0 - v[2 + 2 * n] ** 2 - v[3 + 2 * n] ** 2),
             "jac": (lambda v, n=n: _unit(v.size, 2 + 2 * n, -2.0 * v[2 + 2 * n], -2.0 * v[3 + 2 * n]))}
            for n in range(L)]
    if fs.shape == "disc":
        cons.append({"type": "ineq", "fun": lambda v: 1.0 - v[0] ** 2 - v[1] ** 2,
                     "jac": lambda v: _unit(v.size, 0, -2.0 * v[0], -2.0 * v[1])})
    bounds = [(-1.0, 1.0)] * 2 + [(-1.0, 1.0)] * (2 * L)
    v0 = np.concatenate((z0, y0.ravel()))
    try:
        res = minimize(fun, v0, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"maxiter": 200, "ftol": 1e-14})
        v = res.x
    except (ValueError, FloatingPointError):
        v = v0
    z, y = fs.project(*unpack(v))
    return z[0], y[0]


def _unit(size, k, a, b):
    g = np.zeros(size)
    g[k], g[k + 1] = a, b
    return g


def search(fs: Feasible, rng, extra_starts=(), samples: int = 3000, top: int = 4, iters: int = 250):
    """Dense samples (targets uniform in the set; displacements uniform in the discs and on their circles), then
    the ascent from the best samples and the extra (z, y) starts, then SLSQP from the best: the best feasible
    point found, (q, s) and its float Phi."""
    L = fs.x.shape[-2]
    if fs.shape == "box":
        z = rng.uniform(-1.0, 1.0, (samples, 2))
    else:
        ang, rad = rng.uniform(0, 2 * np.pi, samples), np.sqrt(rng.uniform(0, 1, samples))
        z = np.column_stack((rad * np.cos(ang), rad * np.sin(ang)))
    ang = rng.uniform(0, 2 * np.pi, (samples, L))
    rad = np.where(np.arange(samples)[:, None] % 2 == 0, np.sqrt(rng.uniform(0, 1, (samples, L))), 1.0)
    y = np.stack((rad * np.cos(ang), rad * np.sin(ang)), -1)
    z, y = fs.project(z, y)
    xs = np.broadcast_to(fs.x, (samples, L, 2))
    fsm = Feasible(xs, fs.c, fs.k, fs.eps, fs.shape, fs.h, fs.eta)
    f = fsm.value_grad(z, y)[0]
    order = np.argsort(-np.where(np.isnan(f), -np.inf, f))[:top]
    zs = [z[order]] + [np.asarray(a, float)[None] for a, _ in extra_starts]
    ys = [y[order]] + [np.asarray(b, float)[None] for _, b in extra_starts]
    z0, y0 = np.vstack(zs), np.vstack(ys)
    fsa = Feasible(np.broadcast_to(fs.x, (z0.shape[0], L, 2)), fs.c, fs.k, fs.eps, fs.shape, fs.h, fs.eta)
    za, ya, fa = ascend(fsa, z0.copy(), y0.copy(), iters)
    best = int(np.argmax(np.where(np.isnan(fa), -np.inf, fa)))
    one = Feasible(fs.x[None], fs.c, fs.k, fs.eps, fs.shape, fs.h, fs.eta)
    zp, yp = polish(one, za[best], ya[best])
    fp = one.value_grad(zp[None], yp[None])[0][0]
    if fp > fa[best]:
        za[best], ya[best] = zp, yp
    q, s = one.points(za[best][None], ya[best][None])
    q, s = _exactly_feasible(fs, q[0], s[0])
    return q, s, float(np.exp(max(fp, fa[best])))


def _exactly_feasible(fs: Feasible, q, s):
    """Pull a rounded point into the set in exact arithmetic (tiny eps or half next to large coordinates)."""
    q = q.copy()
    for n in range(q.shape[0]):
        k = 1.0
        while not within_exactly(q[n:n + 1], fs.x[n:n + 1], fs.eps):
            k *= 0.5
            q[n] = fs.x[n] + (q[n] - fs.x[n]) * k
    if fs.shape == "box":
        for d in (0, 1):
            while Fraction(float(s[d])) - Fraction(float(fs.c[d])) > Fraction(fs.k):
                s[d] = np.nextafter(s[d], -np.inf)
            while Fraction(float(fs.c[d])) - Fraction(float(s[d])) > Fraction(fs.k):
                s[d] = np.nextafter(s[d], np.inf)
    return q, s


# -- windows, cells, tolerances --------------------------------------------------------------------


@pytest.fixture(scope="module")
def base_model(paper_model):
    return paper_model


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    if STATS:
        print("\n== robust certificate: bound / found maximum ==")
        for key in sorted(STATS, key=str):
            r = np.array(STATS[key])
            print(f"{key}: n={r.size} median={np.median(r):.6g} max={r.max():.6g} min={r.min():.12g}")


def _model(base, L, h, eta):
    return replace(base, localization_slots=L, num_slots=L, altitude_m=h, eta_m2=eta)


@st.composite
def windows(draw, collinear_target=False):
    """(L, H, eta, poses, rng): spread poses, or nearly collinear ones (a line plus noise 1e-4 m to 1 m)."""
    L = draw(st.integers(3, 6))
    h = draw(st.sampled_from((20.0, 5.0, 60.0)))
    eta = draw(st.sampled_from((1995262314.968879, 1e6, 1e9, 1e10)))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    if draw(st.booleans()):
        q = rng.normal(0.0, draw(st.floats(5.0, 80.0)), (L, 2))
    else:
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        q = rng.normal(0.0, 20.0, 2) + np.outer(rng.uniform(-60.0, 60.0, L), d)
        q += rng.normal(0.0, 10.0 ** draw(st.floats(-4.0, 0.0)), (L, 2))
    return L, h, eta, q, rng


def _cell_centre(q, rng, kind):
    if kind == 0:  # near an echo position
        return q[rng.integers(len(q))] + rng.normal(0.0, 5.0, 2)
    if kind == 1:  # anywhere around the window
        return q.mean(0) + rng.normal(0.0, 40.0, 2)
    if kind == 3:  # right under an echo position: the discs pass over the target
        return q[rng.integers(len(q))] + rng.normal(0.0, 0.5, 2)
    # off the window's line by a few metres (large, fast-varying Phi)
    d = q[-1] - q[0]
    n = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-12)
    return q[0] + rng.uniform(-0.5, 1.5) * d + rng.choice((-1.0, 1.0)) * rng.uniform(2.0, 15.0) * n


# -- 1. position_slopes ------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None, derandomize=True)
@given(case=windows(), near_line=st.booleans())
def test_position_slopes_equal_central_differences_of_exact_phi(base_model, case, near_line):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    s = _cell_centre(q, rng, 2 if near_line else 1)
    phi, g = position_slopes(model, q[None], s[None])
    ex = exact_phi(q, s, h, eta)
    assert phi[0] == pytest.approx(float(ex), rel=1e-8)
    # own analytic gradient (matrix form) as a second opinion
    _, ga = phi_and_grad(q[None], s[None], h, eta)
    # central differences of the exact Phi: no cancellation, only the O(step^2) truncation
    dist = np.min(np.linalg.norm(q - s, axis=1)) + h
    step = 1e-5 * dist
    fd = np.zeros((L, 2))
    for n in range(L):
        for k in range(2):
            qp, qm = q.copy(), q.copy()
            qp[n, k] += step
            qm[n, k] -= step
            denom = Fraction(float(qp[n, k])) - Fraction(float(qm[n, k]))
            fd[n, k] = float((Fraction(exact_phi(qp, s, h, eta)) - Fraction(exact_phi(qm, s, h, eta))) / denom)
    scale = np.abs(fd).max()
    assert np.all(np.isfinite(g[0]))
    assert np.abs(g[0] - fd).max() <= 1e-5 * scale, (g[0], fd)
    assert np.abs(ga[0] - fd).max() <= 1e-5 * scale, (ga[0], fd)


# -- 2. robust_cell_bounds against the search --------------------------------------------------------


def _search_cell(model, q, p, r, eps, rng):
    """The best value found over the cell x discs, from samples, from the centre with ``worst_displacements``'
    displacements, and from the centre undisplaced; exact Phi there, and the point."""
    wq, _ = worst_displacements(model, q[None], p[None], eps)
    starts = [(np.zeros(2), (wq[0] - q) / eps), (np.zeros(2), np.zeros_like(q))]
    fs = Feasible(q, p, r, eps, "box", model.altitude_m, model.eta_m2)
    qb, sb, _ = search(fs, rng, starts)
    assert within_exactly(qb, q, eps)
    assert all(abs(Fraction(float(sb[k])) - Fraction(float(p[k]))) <= Fraction(r) for k in (0, 1))
    return exact_phi(qb, sb, model.altitude_m, model.eta_m2), qb, sb


@settings(max_examples=120, deadline=None, derandomize=True)
@given(case=windows(), half=st.sampled_from(HALF_CHOICES), eps=st.sampled_from(EPS_CHOICES),
       kind=st.integers(0, 3), k_level=st.sampled_from((-0.01, 0.0, 1e-3, 1e-2, 0.1, 1.0)))
def test_robust_cell_bound_is_at_least_the_best_found_over_cell_and_discs(base_model, case, half, eps, kind, k_level):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    p = _cell_centre(q, rng, kind)
    found, qb, sb = _search_cell(model, q, p, half, eps, rng)
    cb = robust_cell_bounds(model, q[None], p[None], half, eps)
    upper = cb.upper_m2[0]
    if found == float("inf"):
        assert upper == np.inf, ("UNSOUND: singular FIM found in the set but a finite bound", q, p, half, eps, qb, sb)
        return
    assert upper >= found, ("UNSOUND robust_cell_bounds", q.tolist(), p.tolist(), half, eps, h, eta, qb.tolist(),
                            sb.tolist(), float(found), upper)
    if np.isfinite(upper):
        STATS[("cell_bound eps, half", eps, half)].append(upper / float(found))
    # the centre values are of the undisplaced poses: bounds of Phi there
    ex_c = exact_phi(q, p, h, eta)
    assert cb.centre_lower_m2[0] <= ex_c <= cb.centre_upper_m2[0]
    # with a level: below_level True means the level is proven over the whole set
    level = float(found) * (1.0 + k_level)
    lb = robust_cell_bounds(model, q[None], p[None], half, eps, level_m2=np.array([level]))
    assert lb.upper_m2[0] == upper
    if lb.below_level[0]:
        STATS[("below_level_true", eps)].append(level / float(found))
        assert found <= level, ("UNSOUND below_level", q.tolist(), p.tolist(), half, eps, h, eta, level, float(found))


# -- 3. taylor_below_level ------------------------------------------------------------------------------


def test_taylor_below_level_true_only_where_the_found_maximum_is_below_the_level(base_model):
    counts = {"true": 0, "cases": 0}

    @settings(max_examples=100, deadline=None, derandomize=True)
    @given(case=windows(), half=st.sampled_from((1.0, 0.1, 0.01, 0.001)), eps=st.sampled_from(EPS_CHOICES),
           kind=st.integers(0, 3))
    def run(case, half, eps, kind):
        L, h, eta, q, rng = case
        model = _model(base_model, L, h, eta)
        p = _cell_centre(q, rng, kind)
        found, qb, sb = _search_cell(model, q, p, half, eps, rng)
        if found == float("inf"):
            return
        ks = np.array([-1e-3, 0.0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0])
        levels = float(found) * (1.0 + ks)
        n = ks.size
        ok = taylor_below_level(model, np.repeat(q[None], n, 0), np.repeat(p[None], n, 0), half, eps, levels)
        counts["cases"] += n
        counts["true"] += int(ok.sum())
        for lvl, yes in zip(levels, ok):
            if yes:
                STATS[("taylor proved level / found: eps, half", eps, half)].append(lvl / float(found))
                assert found <= Fraction(lvl), ("UNSOUND taylor_below_level", q.tolist(), p.tolist(), half, eps, h,
                                                eta, lvl, float(found), qb.tolist(), sb.tolist())

    run()
    STATS[("taylor: levels tried, proven", counts["cases"], counts["true"])].append(1.0)
    assert counts["true"] >= 20, counts  # the test is not vacuous: the Taylor test proves many of the levels


# -- 4. worst_displacements ---------------------------------------------------------------------------


@settings(max_examples=40, deadline=None, derandomize=True)
@given(case=windows(), eps=st.sampled_from(EPS_CHOICES + (0.0, 1e-3)), kind=st.integers(0, 3))
def test_worst_displacements_stay_in_the_discs_and_bound_phi_there_from_below(base_model, case, eps, kind):
    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    targets = np.array([_cell_centre(q, rng, kind) for _ in range(4)])
    qs = np.repeat(q[None], 4, 0)
    wq, val = worst_displacements(model, qs, targets, eps)
    lo0 = crb_bounds_of_positions(model, qs, targets)[0]
    lo, hi = crb_bounds_of_positions(model, wq, targets)
    ph, _ = phi_and_grad(wq, targets, h, eta)
    for r in range(4):
        assert np.all(np.linalg.norm(wq[r] - q, axis=1) <= eps)
        assert within_exactly(wq[r], q, eps)
        ex = exact_phi(wq[r], targets[r], h, eta)
        assert val[r] <= ex, ("worst_displacements value above Phi at its positions", q.tolist(), targets[r], eps)
        assert val[r] == lo[r] and lo[r] <= hi[r]  # the value is crb_bounds_of_positions' lower bound there
        if ex != float("inf"):
            assert val[r] == pytest.approx(float(ex), rel=1e-9)
            assert val[r] <= ph[r] * (1 + 1e-9) and val[r] == pytest.approx(ph[r], rel=1e-6)
        assert val[r] >= lo0[r]  # the best of the steps is kept, the undisplaced flight among them
    if eps > 0.0:  # a local ascent: compare with this file's maximiser over the displacements at a fixed target
        r = 0
        if np.isfinite(val[r]):
            fs = Feasible(q, targets[r], 0.0, eps, "box", h, eta)
            _, _, best = search(fs, rng, [(np.zeros(2), (wq[r] - q) / eps)], samples=500, top=2, iters=150)
            STATS[("worst_displacements_vs_search", eps)].append(val[r] / best)


# -- 6. exact checks on small, rational configurations -------------------------------------------------


def _rational_windows():
    """L = 3 windows at dyadic rational coordinates (exact floats): nearly collinear poses with cells just off
    their line, and an equilateral-ish triangle with the cell at its centre (a symmetric maximum)."""
    out = []
    line = np.array([[-40.0, 0.0], [0.0, 0.0078125], [40.0, -0.00390625]])
    for off in (0.5, 2.0, 8.0):
        for half in (0.0625, 0.25):
            for eps in (0.25, 0.5, 1.0):
                if off > half + eps:
                    out.append((line, np.array([3.0, off]), half, eps))
    tri = np.array([[30.0, 0.0], [-15.0, 26.0], [-15.0, -26.0]])
    for half in (0.015625, 0.25, 2.0):
        for eps in (0.25, 1.0, 5.0):
            out.append((tri, np.array([0.0, 0.0]), half, eps))
    return out


@pytest.mark.parametrize("q,p,half,eps", _rational_windows())
def test_rational_l3_windows_bounds_and_taylor_cover_the_exact_maximum_found(base_model, q, p, half, eps):
    model = _model(base_model, 3, 20.0, base_model.eta_m2)
    rng = np.random.default_rng(7)
    found, qb, sb = _search_cell(model, q, p, half, eps, rng)
    assert np.isfinite(float(found))
    cb = robust_cell_bounds(model, q[None], p[None], half, eps)
    assert cb.upper_m2[0] >= found, ("UNSOUND (rational L=3)", q.tolist(), p.tolist(), half, eps, qb.tolist(),
                                     sb.tolist(), float(found), cb.upper_m2[0])
    STATS[("rational_cell_bound", eps)].append(cb.upper_m2[0] / float(found))
    # a level a hair above the exact maximum found: whatever the Taylor test says, True must be right
    ks = np.array([1e-9, 1e-6, 1e-4, 1e-3, 1e-2, 0.1, 1.0])
    levels = float(found) * (1.0 + ks)
    ok = taylor_below_level(model, np.repeat(q[None], ks.size, 0), np.repeat(p[None], ks.size, 0), half, eps, levels)
    for lvl, yes in zip(levels, ok):
        if yes:
            assert found <= Fraction(lvl)
    # the levels just below the exact maximum found are never proven
    below = np.array([float(found) * (1.0 - 1e-12), float(found) * (1.0 - 1e-6)])
    nope = taylor_below_level(model, np.repeat(q[None], 2, 0), np.repeat(p[None], 2, 0), half, eps, below)
    assert not np.any(nope)
    lb = robust_cell_bounds(model, np.repeat(q[None], 2, 0), np.repeat(p[None], 2, 0), half, eps, level_m2=below)
    assert not np.any(lb.below_level)
    if q[0, 0] == 30.0 and half <= 0.25 and eps <= 1.0:  # the triangle, small sets: twice the maximum is proven
        assert ok[-1], (ok, q.tolist(), p.tolist(), half, eps)


TINY = [(q, p, half, eps)
        for q, p in ((np.array([[-40.0, 0.0], [0.0, 0.0078125], [40.0, -0.00390625]]), np.array([3.0, 0.5])),
                     (np.array([[-40.0, 0.0], [0.0, 0.0078125], [40.0, -0.00390625]]), np.array([3.0, 0.03125])),
                     (np.array([[30.0, 0.0], [-15.0, 26.0], [-15.0, -26.0]]), np.array([0.0, 0.0])),
                     (np.array([[30.0, 0.0], [-15.0, 26.0], [-15.0, -26.0]]), np.array([1.0, 29.0])))
        for half, eps in ((1e-6, 1e-6), (2.0**-20, 2.0**-24), (1e-9, 1e-8))]


@pytest.mark.parametrize("q,p,half,eps", TINY)
def test_tiny_sets_rounding_is_covered_at_relative_margins_of_1e_9(base_model, q, p, half, eps):
    """Cells and tolerances of 1e-9 m to 1e-6 m: the set's variation is below the rounding of the float Phi, so
    only the bounds' rounding allowances separate them from the exact maximum found (a Fraction value)."""
    model = _model(base_model, 3, 20.0, base_model.eta_m2)
    found, qb, sb = _search_cell(model, q, p, half, eps, np.random.default_rng(11))
    cb = robust_cell_bounds(model, q[None], p[None], half, eps)
    assert cb.upper_m2[0] >= found, ("UNSOUND (tiny)", q.tolist(), p.tolist(), half, eps, qb.tolist(), sb.tolist())
    STATS[("tiny: bound / found - 1", eps, half)].append(cb.upper_m2[0] / float(found) - 1.0)
    assert cb.upper_m2[0] <= float(found) * (1.0 + 1e-7)  # and tight: the allowances are of the order of 1e-9
    ks = np.array([-1e-9, -1e-12, 1e-12, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-4])
    levels = float(found) * (1.0 + ks)
    reps = (np.repeat(q[None], ks.size, 0), np.repeat(p[None], ks.size, 0))
    ok_t = taylor_below_level(model, *reps, half, eps, levels)
    ok_b = robust_cell_bounds(model, *reps, half, eps, level_m2=levels).below_level
    for lvl, a, b in zip(levels, ok_t, ok_b):
        if a or b:
            assert found <= Fraction(lvl), ("UNSOUND level (tiny)", q.tolist(), p.tolist(), half, eps, lvl, a, b)
    assert ok_b[-1] and ok_t[-1]  # 1e-4 above the maximum is proven by both tests


# -- 7. branch and bound over the displacement discs ---------------------------------------------------


def _exact_f(q, s, h, eta, lam):
    """trace J - lam det J at one window (L, 2) and target (2,), exactly on the float inputs (matrix form)."""
    h2, e = Fraction(h) ** 2, Fraction(eta)
    sx, sy = Fraction(float(s[0])), Fraction(float(s[1]))
    jxx = jyy = jxy = Fraction(0)
    for x, y in q:
        u, v = Fraction(float(x)) - sx, Fraction(float(y)) - sy
        t = u * u + v * v + h2
        w = e / (t * t * t) + 8 / (t * t)
        jxx, jyy, jxy = jxx + w * u * u, jyy + w * v * v, jxy + w * u * v
    return (jxx + jyy) - Fraction(lam) * (jxx * jyy - jxy * jxy)


def _random_piece(rng, L, eps):
    """One piece as ``split_displacements_below_level`` makes them: per slot a box of half eps / 2^k (k = 0..3)
    on the dyadic grid of the disc's bounding box, meeting the disc."""
    pc, pb = np.zeros((L, 2)), np.full(L, eps)
    for n in range(L):
        k = int(rng.integers(0, 4))
        while True:
            b = eps / 2.0**k
            cells = 2**k
            idx = rng.integers(0, cells, 2)
            c = -eps + b + 2.0 * b * idx
            near = np.maximum(np.abs(c) - b, 0.0)
            if np.hypot(*near) <= eps:
                pc[n], pb[n] = c, b
                break
    return pc, pb


def _piece_samples(rng, pc, pb, eps, count):
    """Displacements (count, L, 2) in each slot's box intersected with its disc: uniform in the box (rejected
    outside the disc), the box's corners inside the disc, and points of the disc's circle inside the box."""
    L = pc.shape[0]
    out = np.zeros((count, L, 2))
    for n in range(L):
        pts = pc[n] + pb[n] * rng.uniform(-1.0, 1.0, (8 * count, 2))
        corners = pc[n] + pb[n] * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
        ang = rng.uniform(0.0, 2.0 * np.pi, 8 * count)
        circle = eps * SHRINK * np.column_stack((np.cos(ang), np.sin(ang)))
        circle = circle[np.all(np.abs(circle - pc[n]) <= pb[n], axis=1)]
        cand = np.vstack((corners, circle, pts))
        cand = cand[np.linalg.norm(cand, axis=1) <= eps * SHRINK]
        if cand.shape[0] == 0:  # the box only touches the disc: its point nearest the pose
            cand = (np.clip(np.zeros(2), pc[n] - pb[n], pc[n] + pb[n]) * SHRINK)[None]
        pick = np.concatenate((np.arange(min(cand.shape[0], count // 4)), rng.integers(0, cand.shape[0], count)))
        out[:, n] = cand[pick[:count]]
    return out


@settings(max_examples=60, deadline=None, derandomize=True)
@given(case=windows(), half=st.sampled_from((1.0, 0.1, 0.0)), eps=st.sampled_from(EPS_CHOICES), kind=st.integers(0, 3),
       k_level=st.sampled_from((0.9, 1.0, 1.1, 1.5)))
def test_piece_bound_is_at_least_f_at_dense_samples_of_the_piece(base_model, case, half, eps, kind, k_level):
    """``_piece_below_level``'s bound of ``trace - level det`` over a piece (a box per slot meeting its disc) is
    never below the exact value at samples of the piece: inside, on the disc's circle, at the box's corners."""
    from uav_isac_ros.certificate.robust import _piece_below_level

    L, h, eta, q, rng = case
    model = _model(base_model, L, h, eta)
    p = _cell_centre(q, rng, kind)
    phi_c = exact_phi(q, p, h, eta)
    if phi_c == float("inf"):
        return
    lam = float(phi_c) * k_level
    pc, pb = _random_piece(rng, L, eps)
    ok, share, f_hi, probe = _piece_below_level(model, q[None], p[None], half, eps, np.array([lam]), pc[None], pb[None])
    assert share.shape == (1, L) and np.all(share >= 0.0)
    assert probe.shape == (1, L, 2) and np.all(np.linalg.norm(probe[0], axis=1) <= eps)  # the probe flight: in the discs
    samples = 400
    deltas = _piece_samples(rng, pc, pb, eps, samples)
    targets = p + half * SHRINK * rng.uniform(-1.0, 1.0, (samples, 2))
    qs = q[None] + deltas
    phi, _ = phi_and_grad(qs, targets, h, eta)
    # the float f of the samples, then the best few exactly
    a = qs - targets[:, None, :]
    t = (a * a).sum(-1) + h * h
    w = eta / t**3 + 8.0 / t**2
    jm = np.einsum("rl,rli,rlj->rij", w, a, a)
    f = jm[:, 0, 0] + jm[:, 1, 1] - lam * (jm[:, 0, 0] * jm[:, 1, 1] - jm[:, 0, 1] ** 2)
    for r in np.argsort(-f)[:3]:
        assert within_exactly(qs[r], q, eps)
        ex = _exact_f(qs[r], targets[r], h, eta, lam)
        scale = abs(float(ex)) + float(jm[r, 0, 0] + jm[r, 1, 1]) + lam * abs(float(jm[r, 0, 0] * jm[r, 1, 1]))
        assert ex <= Fraction(float(f_hi[0])) + Fraction(1e-9 * scale), (
            "UNSOUND piece bound", q.tolist(), p.tolist(), half, eps, lam, pc.tolist(), pb.tolist(), float(ex), f_hi[0])
        if ok[0]:
            assert ex <= 0, ("UNSOUND piece proven", q.tolist(), p.tolist(), half, eps, lam, float(ex))
    if np.isfinite(f_hi[0]):
        STATS[("piece bound - best sample", eps)].append(float(f_hi[0]) - float(f.max()))


def test_displacement_branch_and_bound_proves_only_levels_above_the_found_maximum(base_model):
    """``split_displacements_below_level`` against the independent search (targets x all L displacements, exact
    Phi at the best point found) and ``worst_displacements`` (an attained value): the smallest level of a ladder
    that it proves is an upper bound, so ``worst <= found <= proven level``; its attained values are flights in the
    discs with Phi above them; and at 1 to 5 m it proves levels that the whole-disc Taylor test
    (``taylor_below_level``) cannot."""
    from uav_isac_ros.certificate.robust import split_displacements_below_level

    counts = {"cases": 0, "split_only": 0}

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(case=windows(), half=st.sampled_from((0.5, 0.05)), eps=st.sampled_from((1.0, 2.0, 5.0)),
           kind=st.integers(0, 3))
    def run(case, half, eps, kind):
        L, h, eta, q, rng = case
        model = _model(base_model, L, h, eta)
        p = _cell_centre(q, rng, kind)
        found, qb, sb = _search_cell(model, q, p, half, eps, rng)
        if found == float("inf"):
            return
        _, worst = worst_displacements(model, q[None], p[None], eps)
        assert worst[0] <= found
        ks = np.array([-1e-3, 1e-3, 1e-2, 3e-2, 0.1, 0.3])
        levels = float(found) * (1.0 + ks)
        n = ks.size
        reps = (np.repeat(q[None], n, 0), np.repeat(p[None], n, 0))
        ok, att, att_q = split_displacements_below_level(model, *reps, half, eps, levels, piece_budget=64, max_depth=8,
                                                         centre_in_d=np.ones(n, bool))
        for r in np.flatnonzero(np.isfinite(att)):  # the attained values: flights in the discs, Phi there above them
            assert within_exactly(att_q[r], q, eps)
            assert att[r] <= exact_phi(att_q[r], p, h, eta)
            assert not ok[r] or att[r] <= levels[r]
        ok_t = taylor_below_level(model, *reps, half, eps, levels)
        counts["cases"] += 1
        assert not ok[0], ("UNSOUND: a level below the found maximum proven", q.tolist(), p.tolist(), half, eps)
        for lvl, yes in zip(levels, ok):
            if yes:
                assert found <= Fraction(lvl), ("UNSOUND split_displacements_below_level", q.tolist(), p.tolist(),
                                                half, eps, h, eta, lvl, float(found), qb.tolist(), sb.tolist())
        if np.any(ok):
            upper = levels[np.argmax(ok)]
            assert worst[0] <= found <= upper
            STATS[("split: proven level / found", eps, half)].append(upper / float(found))
        if np.any(ok & ~ok_t):
            counts["split_only"] += 1

    run()
    STATS[("split: cases, with a level only the split proves", counts["cases"], counts["split_only"])].append(1.0)
    assert counts["split_only"] >= 5, counts  # not vacuous: the split decides where the whole-disc test cannot


# -- the interval Hessian of f = trace J - lambda det J ----------------------------------------------


def _f_of_offsets(a: np.ndarray, h: float, eta: float, lam: float) -> float:
    """f = trace J - lam det J at offsets a (L, 2), J = sum_n w(t_n) a_n a_n^T (independent of the module)."""
    t = (a * a).sum(-1) + h * h
    w = eta / t**3 + 8.0 / t**2
    jm = np.einsum("l,li,lj->ij", w, a, a)
    return float(jm[0, 0] + jm[1, 1] - lam * (jm[0, 0] * jm[1, 1] - jm[0, 1] ** 2))


def test_the_interval_hessian_holds_the_hessian_at_every_sampled_point_of_its_box(base_model):
    """``_hessian_interval`` (lo, hi) over the box ``a_n in (u_n, v_n) +- rho_n`` contains the Hessian of f at
    points of the box (central second differences of an independent f, to their rounding). Boxes from 6 m down to
    0.1 mm: on the small ones the interval is tight, so a wrong term (a factor 2 of any one) falls outside."""
    from uav_isac_ros.certificate.robust import _hessian_interval

    rng = np.random.default_rng(24)
    for case in range(16):
        L = int(rng.integers(3, 6))
        model = _model(base_model, L, float(rng.uniform(10.0, 40.0)), base_model.eta_m2)
        u, v = rng.normal(0.0, 40.0, (1, L)), rng.normal(0.0, 40.0, (1, L))
        rho = rng.uniform(0.1, 6.0, (1, L)) if case % 2 else 10.0 ** rng.uniform(-4.0, -2.0, (1, L))
        lam = np.array([rng.uniform(0.5, 5.0)])
        lo, hi = _hessian_interval(model, u, v, rho, lam)
        scale = float(np.max(np.maximum(np.abs(lo), np.abs(hi))))
        for _ in range(6):
            a = np.column_stack((u[0], v[0])) + rng.uniform(-1.0, 1.0, (L, 2)) * rho[0][:, None]
            step = 1e-2
            hess = np.zeros((2 * L, 2 * L))
            for k in range(2 * L):
                for m in range(2 * L):
                    vals = []
                    for sk, sm in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                        b = a.copy().ravel()
                        b[k] += sk * step
                        b[m] += sm * step
                        vals.append(sk * sm * _f_of_offsets(b.reshape(L, 2), model.altitude_m, model.eta_m2, lam[0]))
                    hess[k, m] = sum(vals) / (4.0 * step * step)
            slack = 1e-7 * scale
            assert np.all(hess >= lo[0] - slack) and np.all(hess <= hi[0] + slack)
