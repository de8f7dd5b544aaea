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


def slot_weights(model: Model, d2_m2: np.ndarray) -> np.ndarray:
    """w = eta/d^6 + 8/d^4 for squared distances d^2 (any shape)."""
    inv = 1.0 / d2_m2
    return inv * inv * (model.eta_m2 * inv + 8.0)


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
    w = model.eta_m2 / t**3 + 8.0 / t**2
    dw = -3.0 * model.eta_m2 / t**4 - 16.0 / t**3  # dw/dt; dt/dx = 2u, dt/dy = 2v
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
    xy = np.asarray(xy_m, float)
    p = np.asarray(points_m, float).reshape(-1, 2)
    idx = window_indices(xy.shape[0], model.localization_slots, start_slots)
    u = xy[idx, 0] - p[:, 0:1]
    v = xy[idx, 1] - p[:, 1:2]
    w = slot_weights(model, u * u + v * v + model.altitude_m**2)
    return Fisher((w * u * u).sum(1), (w * v * v).sum(1), (w * u * v).sum(1))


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
