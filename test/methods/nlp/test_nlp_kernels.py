"""The NLP of ``default`` (``uav_isac_ros/nlp``) against the exact model: kernels, assembled
derivatives, layout and the solver's bounds.

* Kernel values against ``Model`` (throughput) and ``crb.crb_for_windows`` / the conftest's
  independent ``exact_crb_grid`` (CRB rows as log(Phi/xi)), at random points, also where the
  row's point moves with the window (linear and arc rows).
* Kernel Jacobians and Hessians against central finite differences.
* The assembled ``jac_g`` and ``hess_lag`` of a built solver (linear and arc rows, a window that
  wraps around the loop) against finite differences of ``nlp_g`` and of the Lagrangian's gradient
  (``nlp_grad``, CasADi's own AD of the MX graph, which does not use the custom derivatives).
* ``Layout``: the offsets of variables, constraints and parameters tile their vectors.
* What ``TrajectoryNlp.solve`` hands to IPOPT (start, bounds, parameters): every constraint
  block at the start agrees with ``model.py`` / ``crb.py`` / ``Omega``.

All in the scaled unit of ``surrogates.default_unit_m`` (100 m for the paper's parameters).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from uav_isac_ros.model.crb import crb_for_windows
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.system import Model
from uav_isac_ros.methods.nlp import instance as nlp_instance
from uav_isac_ros.methods.nlp.instance import CrbRow, TrajectoryNlp, MATCH_STEPS
from uav_isac_ros.methods.nlp.kernels import arc_row_kernel, linear_row_kernel, slot_kernel, triu_indices
from uav_isac_ros.methods.nlp.maxima import Feature
from uav_isac_ros.methods.nlp.problem import SCALARS, STEP_MARGIN, Layout, build
from uav_isac_ros.scenario import Scenario, model_of
from uav_isac_ros.model.scaling import default_unit_m

FD_STEP = 1e-6  # scaled units (positions are O(1))


def _scaled(model: Model):
    u = default_unit_m(model)
    return u, model.altitude_m / u, model.eta_m2 / u**2, model.g0_m2 / u**2


def _num(f) -> np.ndarray:
    return np.asarray(f, float)


def _scalar(f) -> float:
    return float(np.asarray(f, float).ravel()[0])


def _fd_jacobian(fun, x: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """Central differences of a vector function, (len(f), len(x))."""
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.ravel(fun(x + e)) - np.ravel(fun(x - e))) / (2 * h))
    return np.column_stack(cols)


def _assert_close(actual, expected, rel=1e-6, abs_floor=1e-9):
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    scale = max(float(np.max(np.abs(expected), initial=0.0)), 1.0)
    err = float(np.max(np.abs(actual - expected), initial=0.0))
    assert err <= rel * scale + abs_floor, f"max error {err:.3g} (scale {scale:.3g})"


def _upper_of(full: np.ndarray) -> np.ndarray:
    i, j = triu_indices(full.shape[0])
    return full[i, j]


def _window_xy(rng, n: int, radius_m: float = 60.0) -> np.ndarray:
    """A rough loop of n positions (metres) with random jitter: no three collinear echoes."""
    ang = 2 * np.pi * np.arange(n) / n
    xy = radius_m * np.column_stack((np.cos(ang), np.sin(ang)))
    return xy + rng.normal(scale=8.0, size=xy.shape)


# ---------------------------------------------------------------------------------------------
# slot kernel (throughput)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slot_kernel_value_is_the_models_throughput_term(paper_model, seed):
    rng = np.random.default_rng(seed)
    k = 4
    u, alt, _, g0 = _scaled(paper_model)
    users_m = rng.uniform(-200, 200, size=(k, 2))
    q_m = rng.uniform(-150, 150, size=2)
    a = rng.uniform(0, 1, size=k)
    t_ref = 37.0
    ker = slot_kernel(k)
    v = np.concatenate((q_m / u, a))
    users = np.concatenate((users_m[:, 0], users_m[:, 1])) / u
    c = _num(ker.value(v, users, g0, alt, paper_model.slot_s, t_ref)).ravel()
    rates = paper_model.rates_bits_per_s_hz(q_m[None, :], users_m)[0]
    np.testing.assert_allclose(c, paper_model.slot_s * a * rates / t_ref, rtol=1e-12)
    # and summed over a trajectory it is U_k / t_ref (Model.throughput_bits_per_hz)
    n = 6
    xy_m = rng.uniform(-150, 150, size=(n, 2))
    shares = rng.dirichlet(np.ones(k), size=n)
    total = sum(_num(ker.value(np.concatenate((xy_m[i] / u, shares[i])), users, g0, alt, paper_model.slot_s, t_ref)).ravel()
                for i in range(n))
    np.testing.assert_allclose(total * t_ref, paper_model.throughput_bits_per_hz(xy_m, shares, users_m), rtol=1e-12)


@pytest.mark.parametrize("seed", [3, 4])
def test_slot_kernel_jacobian_and_hessian_match_finite_differences(paper_model, seed):
    rng = np.random.default_rng(seed)
    k = 3
    u, alt, _, g0 = _scaled(paper_model)
    users = rng.uniform(-2, 2, size=2 * k)
    v0 = np.concatenate((rng.uniform(-1.5, 1.5, size=2), rng.uniform(0, 1, size=k)))
    lam = rng.normal(size=k)
    prm = (users, g0, alt, paper_model.slot_s, 50.0)
    ker = slot_kernel(k)
    value = lambda v: _num(ker.value(v, *prm)).ravel()  # noqa: E731
    fd = _fd_jacobian(value, v0)  # (K, 2 + K)
    jac = _num(ker.jacobian(v0, *prm)).ravel()
    _assert_close(jac[:k], fd[:, 0])
    _assert_close(jac[k:2 * k], fd[:, 1])
    _assert_close(jac[2 * k:], np.diag(fd[:, 2:]))
    assert np.allclose(fd[:, 2:] - np.diag(np.diag(fd[:, 2:])), 0.0, atol=1e-9)  # c_k depends on a_k only

    def grad_lag(v):  # exact gradient of sum_k lam_k c_k from the kernel's Jacobian entries
        j = _num(ker.jacobian(v, *prm)).ravel()
        return np.concatenate(([lam @ j[:k], lam @ j[k:2 * k]], lam * j[2 * k:]))

    hfd = _fd_jacobian(grad_lag, v0)
    hfd = 0.5 * (hfd + hfd.T)
    h = _num(ker.hessian(v0, *prm, lam)).ravel()
    _assert_close(h[:3], [hfd[0, 0], hfd[0, 1], hfd[1, 1]], rel=1e-5)
    _assert_close(h[3:3 + k], hfd[0, 2:], rel=1e-5)
    _assert_close(h[3 + k:], hfd[1, 2:], rel=1e-5)
    assert np.allclose(hfd[2:, 2:], 0.0, atol=1e-6)  # linear in the shares: no a-a block


# ---------------------------------------------------------------------------------------------
# CRB row kernels


def _linear_params(rng, qw0: np.ndarray, s0: np.ndarray, motion: float) -> np.ndarray:
    """o, B with s(qw0) = s0 and a random point motion B (2 x 2L) of size ``motion``."""
    two_l = qw0.size
    b = motion * rng.normal(size=(2, two_l))
    o = s0 - b @ qw0
    return np.concatenate((o, b[0], b[1]))


def _arc_params(rng, qw0: np.ndarray, center: np.ndarray, radius: float, theta0: float, motion: float) -> np.ndarray:
    b = motion * rng.normal(size=qw0.size)
    return np.concatenate((center, [radius, theta0 - b @ qw0], b))


def _window(model, xy_m, m, u):
    idx = (m + np.arange(model.localization_slots)) % xy_m.shape[0]
    return np.concatenate((xy_m[idx, 0], xy_m[idx, 1])) / u


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_linear_row_value_is_log_crb_over_xi_at_the_moving_point(paper_model, physics, seed):
    rng = np.random.default_rng(seed)
    model = paper_model
    u, alt, eta, _ = _scaled(model)
    l, n = model.localization_slots, model.num_slots
    xy_m = _window_xy(rng, n)
    m = int(rng.integers(n))
    s0_m = rng.uniform(-40, 40, size=2)
    xi_m2 = 2.5
    qw0 = _window(model, xy_m, m, u)
    prm = _linear_params(rng, qw0, s0_m / u, motion=0.05)
    ker = linear_row_kernel(l)
    val = _scalar(ker.value(qw0, prm, alt, eta, xi_m2 / u**2))
    phi_core = crb_for_windows(model, xy_m, np.array([m]), s0_m[None, :])[0]
    phi_ind = physics.exact_crb_grid(xy_m, s0_m[None, :], model.altitude_m, model.eta_m2, l)[m, 0]
    assert val == pytest.approx(math.log(phi_core / xi_m2), abs=1e-9)
    assert val == pytest.approx(math.log(phi_ind / xi_m2), abs=1e-9)
    # move the window: the point moves to o + B qw, and the row is the CRB there
    moved_m = xy_m.copy()
    idx = (m + np.arange(l)) % n
    moved_m[idx] += rng.normal(scale=5.0, size=(l, 2))
    qw1 = _window(model, moved_m, m, u)
    s1_m = (prm[:2] + np.array([prm[2:2 + 2 * l] @ qw1, prm[2 + 2 * l:] @ qw1])) * u
    assert np.linalg.norm(s1_m - s0_m) > 0.1  # the point did move
    val1 = _scalar(ker.value(qw1, prm, alt, eta, xi_m2 / u**2))
    phi1 = physics.exact_crb_grid(moved_m, s1_m[None, :], model.altitude_m, model.eta_m2, l)[m, 0]
    assert val1 == pytest.approx(math.log(phi1 / xi_m2), abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_arc_row_value_is_log_crb_over_xi_on_the_circle(paper_model, physics, seed):
    rng = np.random.default_rng(10 + seed)
    model = paper_model
    u, alt, eta, _ = _scaled(model)
    l, n = model.localization_slots, model.num_slots
    xy_m = _window_xy(rng, n)
    m = int(rng.integers(n))
    center_m, radius_m = rng.uniform(-20, 20, size=2), 30.0
    th0 = rng.uniform(-np.pi, np.pi)
    qw0 = _window(model, xy_m, m, u)
    prm = _arc_params(rng, qw0, center_m / u, radius_m / u, th0, motion=0.3)
    ker = arc_row_kernel(l)
    xi_m2 = 7.0
    for xy in (xy_m, xy_m + rng.normal(scale=4.0, size=xy_m.shape)):
        qw = _window(model, xy, m, u)
        th = prm[3] + prm[4:] @ qw
        s_m = center_m + radius_m * np.array([math.cos(th), math.sin(th)])
        val = _scalar(ker.value(qw, prm, alt, eta, xi_m2 / u**2))
        phi = physics.exact_crb_grid(xy, s_m[None, :], model.altitude_m, model.eta_m2, l)[m, 0]
        assert val == pytest.approx(math.log(phi / xi_m2), abs=1e-9)
        assert val == pytest.approx(math.log(crb_for_windows(model, xy, np.array([m]), s_m[None, :])[0] / xi_m2), abs=1e-9)
    assert th0 == pytest.approx(prm[3] + prm[4:] @ qw0, abs=1e-12)


def _row_cases(paper_model, seed):
    rng = np.random.default_rng(100 + seed)
    u, alt, eta, _ = _scaled(paper_model)
    l = paper_model.localization_slots
    xy_m = _window_xy(rng, paper_model.num_slots)
    qw0 = _window(paper_model, xy_m, 0, u)
    lin = _linear_params(rng, qw0, rng.uniform(-0.4, 0.4, size=2), motion=0.05)
    arc = _arc_params(rng, qw0, rng.uniform(-0.2, 0.2, size=2), 0.3, rng.uniform(-3, 3), motion=0.3)
    return [("linear", linear_row_kernel(l), lin), ("arc", arc_row_kernel(l), arc)], qw0, alt, eta


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_row_kernel_jacobians_and_hessians_match_finite_differences(paper_model, seed):
    cases, qw0, alt, eta = _row_cases(paper_model, seed)
    xi, lam = 3.0e-4, 0.7
    for name, ker, prm in cases:
        value = lambda q: _num(ker.value(q, prm, alt, eta, xi)).ravel()  # noqa: E731
        grad = lambda q: _num(ker.jacobian(q, prm, alt, eta, xi)).ravel()  # noqa: E731
        g = grad(qw0)
        fd = _fd_jacobian(value, qw0).ravel()
        assert np.max(np.abs(g)) > 1e-3, name  # a non-trivial gradient
        _assert_close(g, fd, rel=1e-6)
        hfd = _fd_jacobian(grad, qw0)
        assert np.max(np.abs(hfd - hfd.T)) <= 1e-4 * max(1.0, np.max(np.abs(hfd))), name
        h = _num(ker.hessian(qw0, prm, alt, eta, xi, lam)).ravel()
        assert h.size == len(triu_indices(qw0.size)[0])
        _assert_close(h, lam * _upper_of(0.5 * (hfd + hfd.T)), rel=1e-5)


# ---------------------------------------------------------------------------------------------
# Layout


@pytest.mark.parametrize("lay", [Layout(10, 3, 3, 1, (0, 9), (4,)), Layout(25, 5, 5, 4, (), (1, 2, 3)),
                                 Layout(7, 1, 4, 2, (6, 6, 0), ())])
def test_layout_offsets_tile_variables_constraints_and_parameters(lay):
    n, k, l, j = lay.n, lay.k, lay.window, lay.discs
    nl, na = len(lay.linear_slots), len(lay.arc_slots)
    var = [(lay.x, n), (lay.y, n), (lay.a, n * k), (slice(lay.tau, lay.tau + 1), 1), (lay.rho, nl + na)]
    con = [(lay.g_throughput, k), (lay.g_simplex, n), (lay.g_speed, n), (lay.g_omega, n * j), (lay.g_linear, nl),
           (lay.g_arc, na)]
    prm = [(lay.p_scalars, len(SCALARS)), (lay.p_users, 2 * k), (lay.p_discs, 3 * j), (lay.p_linear, (2 + 4 * l) * nl),
           (lay.p_arc, (4 + 2 * l) * na)]
    for blocks, total in ((var, lay.num_variables), (con, lay.num_constraints), (prm, lay.num_parameters)):
        pos = 0
        for sl, size in blocks:
            assert sl.start == pos and sl.stop - sl.start == size, (sl, size)
            pos = sl.stop
        assert pos == total
    assert lay.num_fixed_variables == lay.tau + 1 == lay.rho.start
    assert lay.num_rows == nl + na
    cols = lay.window_columns(lay.linear_slots + lay.arc_slots)
    for r, m in enumerate(lay.linear_slots + lay.arc_slots):
        slots = [(m + i) % n for i in range(l)]
        assert cols[r].tolist() == slots + [n + s for s in slots]


# ---------------------------------------------------------------------------------------------
# the assembled derivatives of a built solver


@pytest.fixture(scope="module", params=[0.0, 0.05], ids=["eps0", "robust"])
def built(request):
    """A layout with linear rows (one wrapping around the loop, two on one slot), arc rows, 3 users, 3 discs; with
    and without a tracking tolerance (robust rows, ``kernels._crb_core``; eps in the scaled unit)."""
    eps = request.param
    lay = Layout(8, 3, 3, 3, (0, 6, 7, 7), (2, 5), robust=eps > 0.0)
    comp = build(lay, max_iterations=5)
    rng = np.random.default_rng(7)
    n, k, l = lay.n, lay.k, lay.window
    z = np.zeros(lay.num_variables)
    ang = 2 * np.pi * np.arange(n) / n
    z[lay.x] = 0.5 * np.cos(ang) + rng.normal(scale=0.08, size=n)
    z[lay.y] = 0.5 * np.sin(ang) + rng.normal(scale=0.08, size=n)
    z[lay.a] = rng.uniform(0.05, 1.0, size=n * k)
    z[lay.tau] = 0.8
    z[lay.rho] = rng.uniform(0, 0.3, size=lay.num_rows)
    p = np.zeros(lay.num_parameters)
    p[lay.p_scalars] = [40.0, 1e-3, 100.0, 0.2, 2e5, 4.0, 0.4, 10.0, eps]  # t_ref, xi, g0, alt, eta, slot_s, step, penalty, eps
    p[lay.p_users] = rng.uniform(-1.5, 1.5, size=2 * k)
    p[lay.p_discs] = np.concatenate((rng.uniform(-0.2, 0.2, size=3), rng.uniform(-0.2, 0.2, size=3), [1.0, 1.1, 1.2]))
    lin, arc = [], []
    for m in lay.linear_slots:
        qw = z[lay.window_columns((m,))[0]]
        lin.append(_linear_params(rng, qw, rng.uniform(-0.2, 0.2, size=2), motion=0.05))
    for m in lay.arc_slots:
        qw = z[lay.window_columns((m,))[0]]
        arc.append(_arc_params(rng, qw, rng.uniform(-0.1, 0.1, size=2), 0.2, rng.uniform(-3, 3), motion=0.3))
    p[lay.p_linear] = np.concatenate(lin)
    p[lay.p_arc] = np.concatenate(arc)
    assert l == 3
    return lay, comp, z, p


def test_assembled_jacobian_matches_finite_differences_of_g(built):
    lay, comp, z, p = built
    g_fun = comp.solver.get_function("nlp_g")
    jac_fun = comp.solver.get_function("nlp_jac_g")
    g0, jac = jac_fun(z, p)
    np.testing.assert_allclose(_num(g0).ravel(), _num(g_fun(z, p)).ravel(), rtol=1e-13, atol=1e-13)
    jac = _num(jac)
    assert jac.shape == (lay.num_constraints, lay.num_variables)
    fd = _fd_jacobian(lambda zz: _num(g_fun(zz, p)), z)
    _assert_close(jac, fd, rel=1e-6)
    # every block of rows is exercised: each CRB row has a window of 2L columns and its slack
    for r, m in enumerate(lay.linear_slots + lay.arc_slots):
        row = lay.g_linear.start + r
        nz = set(np.flatnonzero(np.abs(jac[row]) > 0).tolist())
        assert nz == set(lay.window_columns((m,))[0].tolist()) | {lay.rho.start + r}


def test_assembled_hessian_matches_finite_differences_of_the_lagrangian_gradient(built):
    lay, comp, z, p = built
    rng = np.random.default_rng(11)
    lam_g = rng.normal(size=lay.num_constraints)
    lam_f = 1.3
    hess_fun = comp.solver.get_function("nlp_hess_l")
    grad_fun = comp.solver.get_function("nlp_grad")  # CasADi's AD of f and g (not the custom derivatives)
    h = _num(hess_fun(z, p, lam_f, lam_g))
    assert np.allclose(np.tril(h, -1), 0.0)  # the upper triangle
    grad = lambda zz: _num(grad_fun(zz, p, lam_f, lam_g)[2]).ravel()  # noqa: E731
    fd = _fd_jacobian(grad, z)
    fd = 0.5 * (fd + fd.T)
    full = h + np.triu(h, 1).T
    _assert_close(full, fd, rel=1e-5)
    # and the Lagrangian's gradient is the custom Jacobian's transpose times lam_g (+ lam_f grad f)
    _, jac = comp.solver.get_function("nlp_jac_g")(z, p)
    grad_f = _num(comp.solver.get_function("nlp_grad_f")(z, p)[1]).ravel()
    _assert_close(grad(z), _num(jac).T @ lam_g + lam_f * grad_f, rel=1e-10)


def test_constraint_blocks_of_g_are_the_exact_formulas(built):
    """g at the built layout's point: speed, Omega and the CRB rows by independent numpy formulas."""
    lay, comp, z, p = built
    g = _num(comp.solver.get_function("nlp_g")(z, p)).ravel()
    n, k, l = lay.n, lay.k, lay.window
    x, y = z[lay.x], z[lay.y]
    t_ref, xi, g0, alt, eta, slot_s, step, _, eps = p[lay.p_scalars]
    ux, uy = p[lay.p_users][:k], p[lay.p_users][k:]
    a = z[lay.a].reshape(n, k)
    rate = np.log2(1 + g0 / ((x[:, None] - ux) ** 2 + (y[:, None] - uy) ** 2 + alt**2))
    np.testing.assert_allclose(g[lay.g_throughput], (slot_s * a * rate).sum(0) / t_ref - z[lay.tau], rtol=1e-12)
    np.testing.assert_allclose(g[lay.g_simplex], a.sum(1), rtol=1e-13)
    steps2 = (np.roll(x, -1) - x) ** 2 + (np.roll(y, -1) - y) ** 2
    np.testing.assert_allclose(g[lay.g_speed], steps2 / step**2, rtol=1e-12)
    d = p[lay.p_discs].reshape(3, lay.discs)  # cx (J), cy (J), r (J)
    om = ((x[:, None] - d[0]) ** 2 + (y[:, None] - d[1]) ** 2) / d[2] ** 2
    np.testing.assert_allclose(g[lay.g_omega], om.ravel(), rtol=1e-12)

    def phi(q, s):
        u_, v_ = q[:l] - s[0], q[l:] - s[1]
        t = u_ * u_ + v_ * v_ + alt**2
        w = eta / t**3 + 8 / t**2
        ja, jb, jc = (w * u_ * u_).sum(), (w * v_ * v_).sum(), (w * u_ * v_).sum()
        return (ja + jb) / (ja * jb - jc * jc)

    def row(q, s):
        """log(Phi/xi), plus log(1 + eps sum_n |grad_{q_n} log Phi|) at the fixed target (central differences)."""
        val = math.log(phi(q, s) / xi)
        if eps > 0.0:
            h, norms = 1e-6, 0.0
            for n_ in range(l):
                g_ = []
                for c_ in (n_, l + n_):
                    dq = np.zeros(2 * l)
                    dq[c_] = h
                    g_.append((math.log(phi(q + dq, s)) - math.log(phi(q - dq, s))) / (2 * h))
                norms += math.hypot(*g_)
            val += math.log1p(eps * norms)
        return val

    rho = z[lay.rho]
    lin = p[lay.p_linear].reshape(len(lay.linear_slots), 2 + 4 * l)
    for r, m in enumerate(lay.linear_slots):
        q = z[lay.window_columns((m,))[0]]
        s = lin[r, :2] + np.array([lin[r, 2:2 + 2 * l] @ q, lin[r, 2 + 2 * l:] @ q])
        assert g[lay.g_linear][r] == pytest.approx(row(q, s) - rho[r], abs=1e-10 if eps == 0.0 else 1e-7)
    arc = p[lay.p_arc].reshape(len(lay.arc_slots), 4 + 2 * l)
    for r, m in enumerate(lay.arc_slots):
        q = z[lay.window_columns((m,))[0]]
        th = arc[r, 3] + arc[r, 4:] @ q
        s = arc[r, :2] + arc[r, 2] * np.array([math.cos(th), math.sin(th)])
        r_all = len(lay.linear_slots) + r
        assert g[lay.g_arc][r] == pytest.approx(row(q, s) - rho[r_all], abs=1e-10 if eps == 0.0 else 1e-7)
    f = _scalar(comp.solver.get_function("nlp_f")(z, p))
    assert f == pytest.approx(-z[lay.tau] + p[lay.p_scalars][7] * rho.sum(), rel=1e-13)


# ---------------------------------------------------------------------------------------------
# what TrajectoryNlp.solve hands to IPOPT


class _Recorder:
    """Wraps a compiled solver: records the call's arguments, then runs IPOPT."""

    def __init__(self, comp):
        self.comp, self.solver, self.args = comp, comp.solver, None

    def __call__(self, **kw):
        self.args = kw
        return self.solver(**kw)

    def stats(self):
        return self.solver.stats()


@pytest.fixture
def recorded(monkeypatch):
    seen = []
    real = nlp_instance.build

    def spy(lay, max_iterations=3000, warm_start=False):
        comp = real(lay, max_iterations, warm_start)
        rec = _Recorder(comp)
        comp.solver = rec
        seen.append(rec)
        return comp

    monkeypatch.setattr(nlp_instance, "build", spy)
    return seen


def _small(physics_dict):
    sc = Scenario.from_dict(physics_dict)
    return sc, model_of(sc)


def _start_and_rows(sc, model, rng):
    n = sc.num_slots
    ang = 2 * np.pi * np.arange(n) / n
    xy = 40.0 * np.column_stack((np.cos(ang), np.sin(ang))) + rng.normal(scale=2.0, size=(n, 2))
    shares = rng.dirichlet(np.ones(sc.num_users), size=n)
    rows = [CrbRow(1, Feature("interior", np.array([3.0, -4.0]))),
            CrbRow(4, Feature("edge", np.array([0.0, 19.0]), direction=np.array([1.0, 0.0]))),
            CrbRow(9, Feature("arc", np.array([20.0, 0.0]), center_m=np.zeros(2), radius_m=20.0)),
            CrbRow(6, Feature("vertex", np.array([-12.0, 15.0])), tracked=False),
            CrbRow(2, Feature("arc", np.array([0.0, -20.0]), center_m=np.zeros(2), radius_m=20.0), tracked=False)]
    return xy, shares, rows


def test_solver_start_bounds_and_parameters_agree_with_the_model(small_scenario_dict, recorded):
    sc, model = _small(small_scenario_dict)
    omega = Omega.of(sc.region, model.detection_radius_m)
    rng = np.random.default_rng(5)
    xy, shares, rows = _start_and_rows(sc, model, rng)
    margin = 3e-3
    nlp = TrajectoryNlp(model, sc.users_m, omega, margin, max_iterations=0)
    t_ref = 50.0
    sol = nlp.solve(xy, shares, rows, t_ref, time_limit_s=30.0)
    assert len(recorded) == 1
    rec = recorded[0]
    lay, a = rec.comp.layout, rec.args
    u = default_unit_m(model)
    n, k = lay.n, lay.k
    # rows: tracked arcs in the arc block, everything else (fixed arc included) linear, in order
    assert lay.linear_slots == (1, 4, 6, 2) and lay.arc_slots == (9,)
    x0, p = np.asarray(a["x0"], float), np.asarray(a["p"], float)
    np.testing.assert_allclose(np.column_stack((x0[lay.x], x0[lay.y])) * u, xy, rtol=1e-13)
    np.testing.assert_allclose(x0[lay.a].reshape(n, k), shares, rtol=1e-13)
    u_k = model.throughput_bits_per_hz(xy, shares, sc.users_m)
    assert x0[lay.tau] * t_ref == pytest.approx(u_k.min(), rel=1e-12)
    # parameters
    sc_p = dict(zip(SCALARS, p[lay.p_scalars]))
    assert sc_p["xi"] * u**2 == pytest.approx(model.crb_max_m2 * (1 - margin), rel=1e-13)
    assert sc_p["g0"] * u**2 == pytest.approx(model.g0_m2, rel=1e-13)
    assert sc_p["altitude"] * u == pytest.approx(model.altitude_m, rel=1e-13)
    assert sc_p["eta"] * u**2 == pytest.approx(model.eta_m2, rel=1e-13)
    assert sc_p["step"] * u == pytest.approx(model.max_step_m, rel=1e-13)
    assert sc_p["slot_s"] == model.slot_s and sc_p["t_ref"] == t_ref
    # bounds
    lbx, ubx, lbg, ubg = (np.asarray(a[key], float) for key in ("lbx", "ubx", "lbg", "ubg"))
    assert np.all(lbx[lay.a] == 0) and np.all(ubx[lay.a] == 1)
    assert np.all(lbx[lay.rho] == 0) and np.all(np.isinf(ubx[lay.rho]))
    assert np.all(np.isinf(lbx[lay.x])) and np.all(np.isinf(ubx[lay.y]))  # no trust region asked
    assert np.all(lbg[lay.g_throughput] == 0) and np.all(np.isinf(ubg[lay.g_throughput]))
    assert np.all(lbg[lay.g_simplex] == 1) and np.all(ubg[lay.g_simplex] == 1)
    assert np.all(ubg[lay.g_speed] == 1 - STEP_MARGIN) and np.all(ubg[lay.g_omega] == 1 - STEP_MARGIN)
    assert np.all(ubg[lay.g_linear.start:] == 0) and np.all(np.isinf(lbg[lay.g_linear.start:]))
    # every constraint block at the start, against the model
    g = _num(rec.solver.get_function("nlp_g")(x0, p)).ravel()
    np.testing.assert_allclose(g[lay.g_throughput] * t_ref, u_k - u_k.min(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(g[lay.g_simplex], 1.0, rtol=1e-12)
    np.testing.assert_allclose(g[lay.g_speed], (model.step_lengths_m(xy) / model.max_step_m) ** 2, rtol=1e-12)
    d = np.linalg.norm(xy[:, None, :] - omega.centers_m[None], axis=-1)
    np.testing.assert_allclose(g[lay.g_omega], ((d / omega.radii_m) ** 2).ravel(), rtol=1e-12)
    ordered = [rows[i] for i in (0, 1, 3, 4, 2)]
    pts = np.array([r.feature.point_m for r in ordered])
    phi = crb_for_windows(model, xy, np.array([r.slot for r in ordered]), pts)
    over = np.log(phi / (model.crb_max_m2 * (1 - margin)))
    rho0 = x0[lay.rho]
    np.testing.assert_allclose(rho0, np.clip(over, 0, None), rtol=1e-12, atol=1e-14)
    # the row at the start is log(Phi/xi') at its own point (a tracked point starts at its feature) minus its slack
    np.testing.assert_allclose(g[lay.g_linear.start:] + rho0, over, rtol=1e-9, atol=1e-9)
    assert np.all(g[lay.g_linear.start:] <= 1e-12)  # the elastic start meets every row
    assert sol.rows_used == len(rows) and sol.xy_m.shape == xy.shape and sol.iterations == 0


def test_trust_region_and_fixed_start_bounds(small_scenario_dict, recorded):
    sc, model = _small(small_scenario_dict)
    omega = Omega.of(sc.region, model.detection_radius_m)
    xy, shares, rows = _start_and_rows(sc, model, np.random.default_rng(6))
    pin = xy[0] + np.array([0.5, -0.25])
    nlp = TrajectoryNlp(model, sc.users_m, omega, 0.0, fixed_start_m=pin, max_iterations=0)
    sol = nlp.solve(xy, shares, rows[:2], 40.0, time_limit_s=30.0, trust_region_m=5.0)
    rec = recorded[-1]
    lay, a = rec.comp.layout, rec.args
    u = default_unit_m(model)
    lbx, ubx, ubg = (np.asarray(a[key], float) for key in ("lbx", "ubx", "ubg"))
    for sl, c in ((lay.x, 0), (lay.y, 1)):
        assert lbx[sl.start] == ubx[sl.start] == pytest.approx(pin[c] / u, rel=1e-14)  # pinned
        np.testing.assert_allclose(lbx[sl][1:] * u, xy[1:, c] - 5.0, rtol=1e-12)
        np.testing.assert_allclose(ubx[sl][1:] * u, xy[1:, c] + 5.0, rtol=1e-12)
    assert np.all(np.isinf(ubg[lay.g_omega.start:lay.g_omega.start + lay.discs]))  # slot 0 is the pin
    assert np.all(ubg[lay.g_omega.start + lay.discs:lay.g_omega.stop] == 1 - STEP_MARGIN)
    assert np.array_equal(sol.xy_m[0], pin)


def test_warm_start_multipliers_follow_their_rows(small_scenario_dict, recorded):
    """A warm-started solve takes the previous multipliers: the fixed blocks as they were, each CRB row from
    the old row of the same slot and kind within MATCH_STEPS * delta*V (its slack's bound multiplier too), 0 for a
    new row."""
    sc, model = _small(small_scenario_dict)
    omega = Omega.of(sc.region, model.detection_radius_m)
    xy, shares, rows = _start_and_rows(sc, model, np.random.default_rng(9))
    nlp = TrajectoryNlp(model, sc.users_m, omega, 1e-3, max_iterations=5)
    first = nlp.solve(xy, shares, rows, 40.0, time_limit_s=30.0)
    old = first.duals
    assert old is not None and old.rows == tuple(rows[i] for i in (0, 1, 3, 4, 2))
    moved = CrbRow(rows[0].slot, Feature("interior", rows[0].feature.point_m + np.array([0.3, 0.4])))  # 0.5 m away
    new = CrbRow(7, Feature("interior", np.array([1.0, 1.0])))
    beyond = 3.0 * MATCH_STEPS * model.max_step_m  # farther than a row hands its multipliers
    far = CrbRow(rows[1].slot, Feature("edge", rows[1].feature.point_m + np.array([beyond, 0.0]), direction=np.array([1.0, 0.0])))
    second = [rows[2], new, moved, far]  # arc (tracked), then linear rows
    nlp.solve(first.xy_m, first.shares, second, 40.0, time_limit_s=30.0, warm=old)
    rec = recorded[-1]
    lay, a = rec.comp.layout, rec.args
    lam_g0, lam_x0 = np.asarray(a["lam_g0"], float), np.asarray(a["lam_x0"], float)
    np.testing.assert_array_equal(lam_g0[:lay.g_linear.start], old.lam_fixed)
    np.testing.assert_array_equal(lam_x0[:lay.num_fixed_variables], old.lam_x)
    # layout order: linear (new, moved, far), then arc (rows[2]); old order: rows 0, 1, 3, 4 linear, then rows[2]
    expect_idx = [-1, 0, -1, 4]
    for r, j in enumerate(expect_idx):
        want_g = 0.0 if j < 0 else old.lam_rows[j]
        want_x = 0.0 if j < 0 else old.lam_slack[j]
        assert lam_g0[lay.g_linear.start + r] == want_g
        assert lam_x0[lay.rho.start + r] == want_x


def test_warm_start_from_a_solve_without_rows(small_scenario_dict):
    sc, model = _small(small_scenario_dict)
    omega = Omega.of(sc.region, model.detection_radius_m)
    xy, shares, rows = _start_and_rows(sc, model, np.random.default_rng(10))
    nlp = TrajectoryNlp(model, sc.users_m, omega, 1e-3, max_iterations=3)
    first = nlp.solve(xy, shares, [], 40.0, time_limit_s=30.0)
    assert first.duals.rows == ()
    sol = nlp.solve(first.xy_m, first.shares, rows, 40.0, time_limit_s=30.0, warm=first.duals)
    assert sol.rows_used == len(rows) and np.all(np.isfinite(sol.xy_m))
