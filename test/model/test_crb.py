"""crb.py against an independent Fisher information (``eq:local_d`` to ``eq:crb``).

The reference FIM is built from the measurement model alone: ranges
``d_hat_n ~ N(d_n(s), d_n(s)^4/eta)``, independent, so for a Gaussian with mean mu(s)
and diagonal covariance C(s)

    J_ij = sum_n dmu_n/ds_i dmu_n/ds_j / C_n + 1/2 dC_n/ds_i dC_n/ds_j / C_n^2

with every derivative taken by central finite differences of mu and C in s
(nothing of the paper's closed form is reused).
"""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model import crb

RNG_SEED = 20240611


def _fd_fim(model, positions_m, target_m, h=1e-4):
    """Gaussian FIM of the L ranges of ``positions_m`` with finite-difference derivatives in s."""
    p = np.asarray(positions_m, float)
    H = model.altitude_m

    def mean(s):
        return np.sqrt(((p - s) ** 2).sum(1) + H**2)

    def var(s):
        return mean(s) ** 4 / model.eta_m2

    s0 = np.asarray(target_m, float)
    dmu, dvar = [], []
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        dmu.append((mean(s0 + e) - mean(s0 - e)) / (2 * h))
        dvar.append((var(s0 + e) - var(s0 - e)) / (2 * h))
    c = var(s0)
    j = np.empty((2, 2))
    for a in range(2):
        for b in range(2):
            j[a, b] = np.sum(dmu[a] * dmu[b] / c) + 0.5 * np.sum(dvar[a] * dvar[b] / c**2)
    return j


def _window(xy, m, L):
    return xy[(m + np.arange(L)) % xy.shape[0]]


def _trajectories(rng):
    """A circle, an ellipse off-centre, a random closed walk and a near-line (ill-conditioned) path."""
    n = 10
    ang = 2 * np.pi * np.arange(n) / n
    circle = 60.0 * np.column_stack((np.cos(ang), np.sin(ang)))
    ellipse = np.array([30.0, -20.0]) + np.column_stack((90.0 * np.cos(ang + 0.3), 25.0 * np.sin(ang + 0.3)))
    walk = np.cumsum(rng.normal(0.0, 20.0, size=(n, 2)), axis=0)
    walk -= walk.mean(0)
    line = np.column_stack((np.linspace(-80.0, 80.0, n), 3.0 * np.sin(ang)))
    return {"circle": circle, "ellipse": ellipse, "walk": walk, "near_line": line}


@pytest.mark.parametrize("name", ["circle", "ellipse", "walk", "near_line"])
def test_crb_equals_inverse_of_finite_difference_fisher_information(paper_model, name, physics):
    rng = np.random.default_rng(RNG_SEED)
    xy = _trajectories(rng)[name]
    targets = np.vstack(([0.0, 0.0], [45.0, -10.0], [-30.0, 35.0], rng.uniform(-50, 50, size=(3, 2))))
    L = paper_model.localization_slots
    phi = crb.crb_m2(paper_model, xy, targets)
    assert phi.shape == (xy.shape[0], targets.shape[0])
    for m in range(xy.shape[0]):  # includes the windows that wrap around N (m > N - L)
        for j, s in enumerate(targets):
            fim = _fd_fim(paper_model, _window(xy, m, L), s)
            # the paper's J = Q J_d Q^T (eq:crb_step0-2, analytic J_d) is the same matrix
            assert physics.exact_fim(_window(xy, m, L), s, paper_model.altitude_m, paper_model.eta_m2) == pytest.approx(
                fim, rel=1e-6, abs=1e-9 * np.abs(fim).max())
            ref = np.linalg.inv(fim)
            # central differences with h = 1e-4 m of functions varying on the 10 m scale: relative error ~1e-8
            assert phi[m, j] == pytest.approx(np.trace(ref), rel=1e-6)
            assert crb.crb_matrix_m2(paper_model, xy, s, m) == pytest.approx(ref, rel=1e-6, abs=1e-9 * np.trace(ref))


def test_wrapped_window_uses_slots_m_to_m_plus_L_minus_1_cyclically(paper_model):
    """The window of start slot m >= N-L+1 continues with slots 1, 2, ... (x_{N+n} = x_n)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    xy = rng.uniform(-80, 80, size=(7, 2))
    L = paper_model.localization_slots
    s = np.array([[5.0, -3.0]])
    for m in range(7):
        idx = [(m + i) % 7 for i in range(L)]
        single = crb.crb_m2(paper_model, xy[idx], s)  # a trajectory of exactly the L window positions
        # for an L-slot trajectory, every start slot's window is the same set of positions
        assert crb.crb_m2(paper_model, xy, s)[m, 0] == pytest.approx(single[0, 0], rel=1e-12)
    w = crb.window_matrix(7, L)
    assert np.all(w.sum(1) == L) and np.all(w.sum(0) == L)
    assert w[6, 0] == 1 and w[6, 6] == 1 and w[6, 5] == 0  # last window wraps


@pytest.mark.parametrize("N,L", [(6, 3), (10, 5), (9, 9)])
def test_window_sum_equals_window_matrix_product(N, L):
    rng = np.random.default_rng(RNG_SEED + N)
    a = rng.normal(size=(N, 4))
    assert crb.window_sum(a, L) == pytest.approx(crb.window_matrix(N, L) @ a, rel=1e-12, abs=1e-12)


def test_crb_is_inf_when_fim_is_singular(paper_model):
    """All echoes on the x axis and a target on it: Theta_b = Theta_c = 0, det = 0, CRB = inf."""
    xy = np.column_stack((np.linspace(-50, 50, 8), np.zeros(8)))
    phi = crb.crb_m2(paper_model, xy, np.array([[10.0, 0.0], [10.0, 5.0]]))
    assert np.all(np.isinf(phi[:, 0]))
    assert np.all(np.isfinite(phi[:, 1]))


def test_crb_gradient_matches_central_differences(paper_model):
    rng = np.random.default_rng(RNG_SEED + 2)
    n = 8
    ang = 2 * np.pi * np.arange(n) / n
    xy = np.column_stack((70 * np.cos(ang), 40 * np.sin(ang))) + rng.normal(0, 5, size=(n, 2))
    targets = np.array([[0.0, 0.0], [30.0, -20.0], [-45.0, 10.0]])
    phi, gx, gy = crb.crb_gradient(paper_model, xy, targets)
    assert phi == pytest.approx(crb.crb_m2(paper_model, xy, targets), rel=1e-12)
    assert gx.shape == gy.shape == (n, 3, n)
    h = 1e-3  # metres; Phi varies on the 10 m scale, central-difference error ~ (h/10 m)^2 ~ 1e-8
    for k in range(n):
        for axis, g in ((0, gx), (1, gy)):
            e = np.zeros_like(xy)
            e[k, axis] = h
            fd = (crb.crb_m2(paper_model, xy + e, targets) - crb.crb_m2(paper_model, xy - e, targets)) / (2 * h)
            scale = np.abs(phi).max() / 10.0  # gradient scale: Phi per 10 m
            assert g[:, :, k] == pytest.approx(fd, rel=1e-5, abs=1e-6 * scale)
    # a slot outside window m has no influence on Phi^[m]
    L = paper_model.localization_slots
    outside = (np.arange(n)[None, :] - np.arange(n)[:, None]) % n >= L
    assert np.all(gx[np.broadcast_to(outside[:, None, :], gx.shape)] == 0.0)


def test_crb_for_windows_equals_crb_m2_entrywise(paper_model):
    rng = np.random.default_rng(RNG_SEED + 3)
    xy = rng.uniform(-100, 100, size=(11, 2))
    pts = rng.uniform(-50, 50, size=(40, 2))
    slots = rng.integers(0, 11, size=40)
    full = crb.crb_m2(paper_model, xy, pts)
    out = crb.crb_for_windows(paper_model, xy, slots, pts)
    assert out == pytest.approx(full[slots, np.arange(40)], rel=1e-12)


def test_fisher_trace_and_det_match_closed_form_sums(paper_model):
    """Theta_a, Theta_b, Theta_c (``eq:crb_a``-``eq:crb_c``) and det by Cauchy-Binet over pairs (``eq:crb_c_new``)."""
    rng = np.random.default_rng(RNG_SEED + 4)
    xy = rng.uniform(-100, 100, size=(6, 2))
    s = np.array([12.0, -7.0])
    f = crb.fisher(paper_model, xy, s[None, :])
    eta, H, L = paper_model.eta_m2, paper_model.altitude_m, paper_model.localization_slots
    for m in range(6):
        w = _window(xy, m, L) - s
        d2 = (w**2).sum(1) + H**2
        ta = np.sum(eta * w[:, 0] ** 2 / d2**3 + 8 * w[:, 0] ** 2 / d2**2)
        tb = np.sum(eta * w[:, 1] ** 2 / d2**3 + 8 * w[:, 1] ** 2 / d2**2)
        tc = np.sum(eta * w[:, 0] * w[:, 1] / d2**3 + 8 * w[:, 0] * w[:, 1] / d2**2)
        assert (f.theta_a[m, 0], f.theta_b[m, 0], f.theta_c[m, 0]) == pytest.approx((ta, tb, tc), rel=1e-12)
        h2 = lambda t1, t2: eta**2 / (t1**3 * t2**3) + 8 * eta / (t1**3 * t2**2) + 8 * eta / (t1**2 * t2**3) + 64 / (t1**2 * t2**2)
        cb = sum(h2(d2[i], d2[j]) * (w[i, 0] * w[j, 1] - w[j, 0] * w[i, 1]) ** 2 for i in range(L) for j in range(i + 1, L))
        assert f.det[m, 0] == pytest.approx(cb, rel=1e-9)


def test_paired_crb_matrices_and_echo_snr_equal_the_one_at_a_time_values(paper_model):
    from uav_isac_ros.model.crb import crb_for_windows, crb_matrices_for_windows, crb_matrix_m2

    rng = np.random.default_rng(4)
    ang = np.linspace(0, 2 * np.pi, paper_model.num_slots, endpoint=False)
    xy = np.column_stack((100 * np.cos(ang), 100 * np.sin(ang)))
    pts = rng.uniform(-80, 80, size=(9, 2))
    slots = rng.integers(0, paper_model.num_slots, size=9)
    mats = crb_matrices_for_windows(paper_model, xy, slots, pts)
    for k in range(9):
        np.testing.assert_allclose(mats[k], crb_matrix_m2(paper_model, xy, pts[k], int(slots[k])), rtol=1e-12)
    np.testing.assert_allclose(np.trace(mats, axis1=1, axis2=2), crb_for_windows(paper_model, xy, slots, pts), rtol=1e-12)
    snr = paper_model.echo_snr_paired(xy[slots], pts)
    np.testing.assert_allclose(snr, [paper_model.echo_snr(xy[s:s + 1], pts[k:k + 1])[0, 0] for k, s in enumerate(slots)],
                               rtol=1e-15)
    still = np.zeros((paper_model.num_slots, 2))  # every echo from right above the target: the FIM is zero
    assert np.all(np.isnan(crb_matrices_for_windows(paper_model, still, slots[:2], np.zeros((2, 2)))))
