"""The FIM of one localization window without cancellation (Cauchy-Binet form).

For a target s and the L echo positions q_n of a window (``eq:crb_a`` to ``eq:crb_c``), with
``t_n = |s - q_n|^2 + H^2`` (``eq:dist_def``, ``t = d^2``) and the slot weight
``w(t) = eta/t^3 + 8/t^2`` of ``crb.slot_weights``:

* ``trace J = Theta_a + Theta_b = sum_n w(t_n) (t_n - H^2) = sum_n g(t_n)``, ``g(t) = w(t) (t - H^2)``;
* ``det J = Theta_a Theta_b - Theta_c^2 = sum_{i<j} w(t_i) w(t_j) c_ij(s)^2`` (Cauchy-Binet, the
  seed's ``eq:crb_c_new`` with ``psi = c_ij^2``), where ``c_ij(s) = cross(q_i - s, q_j - s)
  = cross(q_i, q_j) + cross(q_j - q_i, s)`` is affine in s.

Every term is non-negative, so sums of bounds of terms bound the sums, and the determinant is
computed without the cancellation of ``Theta_a Theta_b - Theta_c^2`` (which loses every digit
when the echoes are nearly collinear with s). ``Phi = trace / det`` (``eq:crb``).

``g`` has one maximum over t > H^2, at the positive root ``t*`` of
``8 t^2 + (2 eta - 16 H^2) t - 3 eta H^2 = 0`` (from ``g'(t) t^4 = -8 t^2 - (2 eta - 16 H^2) t
+ 3 eta H^2``), so its range over an interval of t is exact.
"""
from __future__ import annotations

import math

import numpy as np

from uav_isac_ros.model.crb import window_indices
from uav_isac_ros.model.system import Model

EPS = float(np.finfo(float).eps)


def pair_indices(window: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (i, j), i < j, inside a window of L slots: L(L-1)/2 pairs (the terms of det J)."""
    i, j = np.triu_indices(window, k=1)
    return i, j


def peak_t_m2(model: Model) -> float:
    """t* = argmax of g(t) = w(t) (t - H^2) over t >= H^2 (closed form, module docstring)."""
    eta, h2 = model.eta_m2, model.altitude_m**2
    b = 2.0 * eta - 16.0 * h2
    return (-b + math.sqrt(b * b + 96.0 * eta * h2)) / 16.0


def weight(model: Model, t: np.ndarray) -> np.ndarray:
    """w(t) = eta/t^3 + 8/t^2 (decreasing in t)."""
    inv = 1.0 / t
    return inv * inv * (model.eta_m2 * inv + 8.0)


def weight_slope(model: Model, t: np.ndarray) -> np.ndarray:
    """w'(t) = -3 eta/t^4 - 16/t^3 (negative, increasing in t)."""
    inv = 1.0 / t
    return -(inv * inv * inv) * (3.0 * model.eta_m2 * inv + 16.0)


def trace_term(model: Model, t: np.ndarray) -> np.ndarray:
    """g(t) = w(t) (t - H^2): one slot's share of trace J."""
    return weight(model, t) * (t - model.altitude_m**2)


def window_positions(model: Model, xy_m: np.ndarray, start_slots: np.ndarray) -> np.ndarray:
    """Echo positions q_n of the windows of ``start_slots``, shape (len, L, 2)."""
    xy = np.asarray(xy_m, float)
    return xy[window_indices(xy.shape[0], model.localization_slots, start_slots)]


def trace_det(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trace J and det J in the Cauchy-Binet form for paired rows (start slot, point), shapes (R,), (R,)."""
    q = window_positions(model, xy_m, np.asarray(start_slots, int))  # (R, L, 2)
    s = np.asarray(points_m, float).reshape(-1, 2)
    u = q[:, :, 0] - s[:, 0:1]
    v = q[:, :, 1] - s[:, 1:2]
    t = u * u + v * v + model.altitude_m**2
    w = weight(model, t)
    i, j = pair_indices(model.localization_slots)
    c = u[:, i] * v[:, j] - u[:, j] * v[:, i]
    return (w * (t - model.altitude_m**2)).sum(1), (w[:, i] * w[:, j] * c * c).sum(1)


def crb_bounds(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous lower and upper bounds of Phi at given points (rounding included), shapes (R,), (R,).

    The trace is a sum of positive terms (relative error a few ulps, covered by ``rel``); the
    affine cross products c_ij are widened by their rounding error ``4 eps (|u_i v_j| + |u_j v_i|)``
    before squaring, so a nearly collinear window cannot round its determinant up. +inf above
    where the widened determinant may vanish.
    """
    return crb_bounds_of_positions(model, window_positions(model, xy_m, np.asarray(start_slots, int)), points_m)


def crb_bounds_of_positions(model: Model, q_m: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``crb_bounds`` for explicit echo positions ``q_m`` (R, L, 2) of each row (e.g. displaced within the
    tracking tolerance) and the rows' points (R, 2)."""
    q = np.asarray(q_m, float)
    s = np.asarray(points_m, float).reshape(-1, 2)
    u = q[:, :, 0] - s[:, 0:1]
    v = q[:, :, 1] - s[:, 1:2]
    t = u * u + v * v + model.altitude_m**2
    w = weight(model, t)
    i, j = pair_indices(model.localization_slots)
    a, b = u[:, i] * v[:, j], u[:, j] * v[:, i]
    c = a - b
    err = 4.0 * EPS * (np.abs(a) + np.abs(b))
    c_lo = np.maximum(np.abs(c) - err, 0.0)
    c_hi = np.abs(c) + err
    ww = w[:, i] * w[:, j]
    rel = 64.0 * EPS * model.localization_slots**2
    tr = (w * (t - model.altitude_m**2)).sum(1)
    det_lo = (ww * c_lo * c_lo).sum(1) * (1.0 - rel)
    det_hi = (ww * c_hi * c_hi).sum(1) * (1.0 + rel)
    with np.errstate(divide="ignore"):
        lo = tr * (1.0 - rel) / det_hi
        hi = np.where(det_lo > 0.0, tr * (1.0 + rel) / np.where(det_lo > 0.0, det_lo, 1.0), np.inf)
    return lo, hi
