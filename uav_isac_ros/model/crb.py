"""Fisher information and localization CRB (``eq:crb_step0`` to ``eq:crb``).

A localization request that starts in slot m uses the L echoes of slots
m, ..., m+L-1 (cyclic). Each range measurement has variance ``d^4/eta``, so the
range FIM is diagonal with ``eta/d^4 + 8/d^2`` (``eq:crb_step2``: the second term
comes from the distance-dependent variance). With the Jacobian of
``eq:crb_step1`` this gives, per slot, the weight ``w_n = eta/d^6 + 8/d^4`` and

    Theta_a = sum w_n u_n^2, Theta_b = sum w_n v_n^2, Theta_c = sum w_n u_n v_n

with ``u = x_n - s_x``, ``v = y_n - s_y`` (``eq:crb_a`` to ``eq:crb_c``). The CRB is
``Phi = (Theta_a + Theta_b) / (Theta_a Theta_b - Theta_c^2)`` (``eq:crb``).

Everything is vectorized over start slots m (axis 0) and target points (axis 1).

This module is the one definition of these formulas: the slot weight and its derivatives, the window positions,
the FIM (the Theta entries, and the Cauchy-Binet form ``WindowTerms`` that the certificate bounds), and the CRB's
gradient (by the trajectory, ``crb_gradient``; by a window's echo positions, ``crb_position_gradient``). The
methods, the check and the certificate use them; ``certificate/`` holds only their interval versions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_isac_ros.model.system import Model


def window_matrix(num_slots: int, window: int) -> np.ndarray:
    """W[m, n] = 1 if slot n is among the L slots m..m+L-1 (cyclic), shape (N, N)."""
    m = np.arange(num_slots)[:, None]
    n = np.arange(num_slots)[None, :]
    return ((n - m) % num_slots < window).astype(float)


def window_indices(num_slots: int, window: int, start_slots: np.ndarray) -> np.ndarray:
    """Slot indices m, ..., m+L-1 (cyclic) of each start slot, shape (len(start_slots), L)."""
    return (np.asarray(start_slots, int)[..., None] + np.arange(window)) % num_slots


def window_sum(per_slot: np.ndarray, window: int) -> np.ndarray:
    """out[m] = sum of per_slot[m], ..., per_slot[m+L-1] (cyclic along axis 0); same as window_matrix @ per_slot."""
    out = per_slot.copy()
    for i in range(1, window):
        out += np.roll(per_slot, -i, axis=0)
    return out


def window_positions(model: Model, xy_m: np.ndarray, start_slots) -> np.ndarray:
    """Echo positions q_n of the windows of ``start_slots`` (the L poses m, ..., m+L-1, cyclic), shape
    (len, L, 2); (L, 2) for one start slot."""
    xy = np.asarray(xy_m, float)
    return xy[window_indices(xy.shape[0], model.localization_slots, start_slots)]


def slot_weights(model: Model, d2_m2: np.ndarray) -> np.ndarray:
    """w = eta/d^6 + 8/d^4 for squared distances d^2 (any shape), evaluated as (1/d^2)^2 (eta/d^2 + 8)."""
    inv = 1.0 / d2_m2
    return inv * inv * (model.eta_m2 * inv + 8.0)


def slot_weight_slopes(model: Model, d2_m2: np.ndarray) -> np.ndarray:
    """w'(t) = -3 eta/t^4 - 16/t^3 (t = d^2; negative, increasing in t)."""
    inv = 1.0 / d2_m2
    return -(inv * inv * inv) * (3.0 * model.eta_m2 * inv + 16.0)


def slot_weight_curvatures(model: Model, d2_m2: np.ndarray) -> np.ndarray:
    """w''(t) = 12 eta/t^5 + 48/t^4 (positive, decreasing in t)."""
    inv = 1.0 / d2_m2
    return inv**4 * (12.0 * model.eta_m2 * inv + 48.0)


def slot_weights_by_powers(model: Model, d2_m2) -> tuple[np.ndarray, np.ndarray]:
    """The same w and w' (``slot_weights``, ``slot_weight_slopes``) evaluated term by term, ``eta/t^3 + 8/t^2``
    and ``-3 eta/t^4 - 16/t^3``: the operation order of ``crb_gradient`` (the Taylor benchmarks) and of the
    planner's speed bound, kept so their results stay bit for bit (the reciprocal form differs in the last bits;
    a test keeps the two within a few ulps)."""
    eta = model.eta_m2
    return eta / d2_m2**3 + 8.0 / d2_m2**2, -3.0 * eta / d2_m2**4 - 16.0 / d2_m2**3


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def pair_indices(window: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (i, j), i < j, inside a window of L slots: L(L-1)/2 pairs (the terms of det J); made once per L
    (the certificate asks for them at every level) and read-only."""
    if window not in _PAIRS:
        i, j = np.triu_indices(window, k=1)
        i.flags.writeable = j.flags.writeable = False
        _PAIRS[window] = (i, j)
    return _PAIRS[window]


_INCIDENCE: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def pair_incidence(window: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, L) matrices with a 1 at (pair, its first slot) and at (pair, its second slot): ``x @ inc`` sums the
    pair terms of each slot."""
    if window not in _INCIDENCE:
        i, j = pair_indices(window)
        ei, ej = np.zeros((i.size, window)), np.zeros((i.size, window))
        ei[np.arange(i.size), i] = 1.0
        ej[np.arange(i.size), j] = 1.0
        _INCIDENCE[window] = (ei, ej)
    return _INCIDENCE[window]


@dataclass(frozen=True)
class Fisher:
    """FIM entries per start slot and target, each of shape (N, S)."""

    theta_a: np.ndarray
    theta_b: np.ndarray
    theta_c: np.ndarray

    @property
    def trace(self) -> np.ndarray:
        return self.theta_a + self.theta_b

    @property
    def det(self) -> np.ndarray:
        return self.theta_a * self.theta_b - self.theta_c**2

    @property
    def crb_m2(self) -> np.ndarray:
        """Phi = tr(J^-1); +inf where the FIM is singular."""
        det = self.det
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(det > 0.0, self.trace / np.where(det > 0, det, 1.0), np.inf)

    @property
    def inverse_m2(self) -> np.ndarray:
        """J^-1 per entry, shape (..., 2, 2); NaN where the FIM is singular."""
        a, b, c = self.theta_a, self.theta_b, self.theta_c
        det = a * b - c * c
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(det > 0.0, 1.0 / np.where(det > 0.0, det, 1.0), np.nan)
        return np.stack((np.stack((b, -c), -1), np.stack((-c, a), -1)), -2) * inv[..., None, None]


def fisher(model: Model, xy_m: np.ndarray, targets_m: np.ndarray) -> Fisher:
    """FIM entries for every start slot m and every target (``eq:crb_a``-``eq:crb_c``)."""
    xy = np.asarray(xy_m, float)
    s = np.atleast_2d(np.asarray(targets_m, float))
    u = xy[:, None, 0] - s[None, :, 0]
    v = xy[:, None, 1] - s[None, :, 1]
    w = slot_weights(model, u * u + v * v + model.altitude_m**2)
    wu = w * u
    lw = model.localization_slots
    return Fisher(window_sum(wu * u, lw), window_sum(w * v * v, lw), window_sum(wu * v, lw))


def crb_m2(model: Model, xy_m: np.ndarray, targets_m: np.ndarray) -> np.ndarray:
    """Phi_s^[m] for every start slot m (rows) and target s (columns), m^2."""
    return fisher(model, xy_m, targets_m).crb_m2


def crb_matrix_m2(model: Model, xy_m: np.ndarray, target_m: np.ndarray, start_slot: int) -> np.ndarray:
    """The 2 x 2 CRB matrix J^-1 for one target and one start slot (``eq:crb``)."""
    f = fisher(model, xy_m, np.asarray(target_m, float).reshape(1, 2))
    a, b, c = f.theta_a[start_slot, 0], f.theta_b[start_slot, 0], f.theta_c[start_slot, 0]
    return np.linalg.inv(np.array([[a, c], [c, b]]))


def crb_matrices_for_windows(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """The 2 x 2 CRB matrices J^-1 of paired (start slot, point) rows, (P, 2, 2); NaN where the FIM is singular."""
    return fisher_for_windows(model, xy_m, start_slots, points_m).inverse_m2


def crb_gradient(model: Model, xy_m: np.ndarray, targets_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phi and its gradient with respect to the trajectory.

    Returns ``(phi, dphi_dx, dphi_dy)`` with shapes (N, S), (N, S, N), (N, S, N):
    ``dphi_dx[m, s, n]`` is the derivative of Phi_s^[m] by x_n. Used by the
    first-order Taylor benchmarks of Section V (not by the proposed scheme).
    """
    xy = np.asarray(xy_m, float)
    s = np.atleast_2d(np.asarray(targets_m, float))
    u = xy[:, None, 0] - s[None, :, 0]  # (N, S)
    v = xy[:, None, 1] - s[None, :, 1]
    t = u * u + v * v + model.altitude_m**2
    w, dw = slot_weights_by_powers(model, t)  # w and dw/dt; dt/dx = 2u, dt/dy = 2v
    win = window_matrix(xy.shape[0], model.localization_slots)
    ta, tb, tc = win @ (w * u * u), win @ (w * v * v), win @ (w * u * v)
    # per-slot partial derivatives of the slot's contributions (N, S)
    da_dx = 2 * u * (w + dw * u * u)
    db_dx = 2 * u * dw * v * v
    dc_dx = 2 * u * dw * u * v + w * v
    da_dy = 2 * v * dw * u * u
    db_dy = 2 * v * (w + dw * v * v)
    dc_dy = 2 * v * dw * u * v + w * u
    tr, det = ta + tb, ta * tb - tc * tc
    phi = tr / det

    def grad(da, db, dc):
        # d/dx_n of window sums: win[m, n] * d_contrib[n, s]  -> (N_m, S, N_n)
        gA = win[:, None, :] * da.T[None, :, :]
        gB = win[:, None, :] * db.T[None, :, :]
        gC = win[:, None, :] * dc.T[None, :, :]
        dtr = gA + gB
        ddet = gA * tb[..., None] + ta[..., None] * gB - 2.0 * tc[..., None] * gC
        return (dtr * det[..., None] - tr[..., None] * ddet) / det[..., None] ** 2

    return phi, grad(da_dx, db_dx, dc_dx), grad(da_dy, db_dy, dc_dy)


def fisher_for_windows(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> Fisher:
    """FIM entries of paired (start slot, point) rows, each of shape (P,): row i is window ``start_slots[i]``
    at ``points_m[i]``."""
    return fisher_for_positions(model, window_positions(model, xy_m, start_slots), points_m)


def crb_for_windows(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Phi for paired (start slot, point) rows: ``out[i] = Phi_{points[i]}^[start_slots[i]]``."""
    return fisher_for_windows(model, xy_m, start_slots, points_m).crb_m2


def fisher_for_positions(model: Model, window_xy_m: np.ndarray, points_m: np.ndarray) -> Fisher:
    """FIM entries (``eq:crb_a`` to ``eq:crb_c``) of paired rows from explicit window positions, each of shape
    (P,): row i sums the L positions ``window_xy_m[i]`` (P, L, 2) seen from ``points_m[i]`` (P, 2). The positions
    need not be poses of one trajectory (e.g. the positions flown in a window's slots)."""
    q = np.asarray(window_xy_m, float)
    p = np.asarray(points_m, float).reshape(-1, 2)
    u = q[..., 0] - p[:, 0:1]
    v = q[..., 1] - p[:, 1:2]
    w = slot_weights(model, u * u + v * v + model.altitude_m**2)
    return Fisher((w * u * u).sum(1), (w * v * v).sum(1), (w * u * v).sum(1))


def crb_for_positions(model: Model, window_xy_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Phi (``eq:crb``) of paired rows from explicit window positions (P, L, 2) and points (P, 2), (P,);
    +inf where the FIM is singular."""
    return fisher_for_positions(model, window_xy_m, points_m).crb_m2


# -- the Cauchy-Binet form of the FIM and the CRB's slopes by the echo positions -------------------------------
@dataclass(frozen=True)
class WindowTerms:
    """The terms of one window's FIM per row (``eq:crb_a`` to ``eq:crb_c`` in the Cauchy-Binet form): offsets
    ``u, v`` of the echo positions from the target (R, L), ``t = u^2 + v^2 + H^2``, the weights ``w(t)``, and per
    pair (i < j, ``pair_indices``) the halves ``a = u_i v_j``, ``b = u_j v_i`` of the cross product
    ``c_ij = a - b``. ``trace J = sum_n w_n (t_n - H^2)``, ``det J = sum_{i<j} w_i w_j c_ij^2``: every term
    non-negative, so the determinant has no cancellation (``Theta_a Theta_b - Theta_c^2`` loses every digit when
    the echoes are nearly collinear with the target)."""

    u: np.ndarray
    v: np.ndarray
    t: np.ndarray
    w: np.ndarray
    a: np.ndarray
    b: np.ndarray
    altitude_m2: float
    i: np.ndarray
    j: np.ndarray

    @property
    def cross(self) -> np.ndarray:
        return self.a - self.b

    @property
    def trace(self) -> np.ndarray:
        return (self.w * (self.t - self.altitude_m2)).sum(1)

    @property
    def det(self) -> np.ndarray:
        c = self.cross
        return (self.w[:, self.i] * self.w[:, self.j] * c * c).sum(1)


def window_terms_of_offsets(model: Model, u: np.ndarray, v: np.ndarray) -> WindowTerms:
    """``WindowTerms`` from the offsets ``q_n - s`` (R, L) each."""
    h2 = model.altitude_m**2
    t = u * u + v * v + h2
    i, j = pair_indices(model.localization_slots)
    return WindowTerms(u, v, t, slot_weights(model, t), u[:, i] * v[:, j], u[:, j] * v[:, i], h2, i, j)


def window_terms(model: Model, q_m: np.ndarray, points_m: np.ndarray) -> WindowTerms:
    """``WindowTerms`` of windows of echo positions ``q_m`` (R, L, 2) seen from the rows' points (R, 2)."""
    s = np.asarray(points_m, float).reshape(-1, 2)
    return window_terms_of_offsets(model, q_m[:, :, 0] - s[:, 0:1], q_m[:, :, 1] - s[:, 1:2])


def fim_position_slopes(model: Model, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d trace J / d q_n and d det J / d q_n at offsets ``q_n - s = (u, v)`` (R, L): (R, L, 2) each.

    trace: ``g'(t_n) 2 a_n`` with ``g(t) = w(t) (t - H^2)``; det: ``w'_n A_n 2 a_n + 2 sum_{pairs with n} w_i w_j
    c_ij dc_ij/dq_n`` with ``A_n = sum_{pairs with n} w_other c^2``, ``dc_ij/dq_i = (v_j, -u_j)``,
    ``dc_ij/dq_j = (-v_i, u_i)``."""
    h2 = model.altitude_m**2
    t = u * u + v * v + h2
    w, wp = slot_weights(model, t), slot_weight_slopes(model, t)
    i, j = pair_indices(model.localization_slots)
    inc_i, inc_j = pair_incidence(model.localization_slots)
    c = u[:, i] * v[:, j] - u[:, j] * v[:, i]
    ww = w[:, i] * w[:, j]
    gslope = wp * (t - h2) + w
    big_a = (w[:, j] * c * c) @ inc_i + (w[:, i] * c * c) @ inc_j
    wc = ww * c
    dx = 2.0 * wp * u * big_a + 2.0 * ((wc * v[:, j]) @ inc_i - (wc * v[:, i]) @ inc_j)
    dy = 2.0 * wp * v * big_a + 2.0 * (-(wc * u[:, j]) @ inc_i + (wc * u[:, i]) @ inc_j)
    return np.stack((2.0 * gslope * u, 2.0 * gslope * v), -1), np.stack((dx, dy), -1)


def crb_position_gradient(model: Model, q_m: np.ndarray, targets_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Phi (R,) and dPhi/dq_n (R, L, 2) for windows of echo positions ``q_m`` (R, L, 2) and targets (R, 2)
    (``eq:crb`` in the Cauchy-Binet form, the slopes of ``fim_position_slopes`` by the quotient rule; +inf and
    NaN slopes where the FIM is singular). ``crb_gradient`` is the same derivative by the trajectory's poses."""
    wt = window_terms(model, q_m, targets_m)
    tr, det = wt.trace, wt.det
    dtr, ddet = fim_position_slopes(model, wt.u, wt.v)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.where(det > 0.0, tr / np.where(det > 0.0, det, 1.0), np.inf)
        grad = (dtr * det[:, None, None] - tr[:, None, None] * ddet) / det[:, None, None] ** 2
    return phi, grad
