"""The FIM of one localization window without cancellation (Cauchy-Binet form).

For a target s and the L echo positions q_n of a window (``eq:crb_a`` to ``eq:crb_c``), with
``t_n = |s - q_n|^2 + H^2`` (``eq:dist_def``, ``t = d^2``) and the slot weight
``w(t) = eta/t^3 + 8/t^2`` of ``crb.slot_weights`` (the form itself is ``model.crb.WindowTerms``; this module
holds what the bounds add: the peak of g, the monotone parts of g', the rounding-widened determinant):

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

from uav_isac_ros.model.crb import (WindowTerms, pair_indices, slot_weight_slopes, slot_weights, window_positions,
                                    window_terms)
from uav_isac_ros.model.system import Model

EPS = float(np.finfo(float).eps)
__all__ = ["EPS", "pair_indices", "peak_t_m2", "weight", "weight_slope", "trace_term", "trace_slope_parts",
           "window_positions", "trace_det", "rigorous_trace_det", "crb_bounds", "crb_bounds_of_positions"]

# the model's definitions, under the names the bounds use (``model/crb.py`` is their one definition)
weight = slot_weights  # w(t) = eta/t^3 + 8/t^2 (decreasing in t)
weight_slope = slot_weight_slopes  # w'(t) = -3 eta/t^4 - 16/t^3 (negative, increasing in t)


def peak_t_m2(model: Model) -> float:
    """t* = argmax of g(t) = w(t) (t - H^2) over t >= H^2 (closed form, module docstring)."""
    eta, h2 = model.eta_m2, model.altitude_m**2
    b = 2.0 * eta - 16.0 * h2
    return (-b + math.sqrt(b * b + 96.0 * eta * h2)) / 16.0


def trace_term(model: Model, t: np.ndarray) -> np.ndarray:
    """g(t) = w(t) (t - H^2): one slot's share of trace J."""
    return weight(model, t) * (t - model.altitude_m**2)


def trace_slope_parts(model: Model, inv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g'(t) = w'(t) (t - H^2) + w(t) = pos - neg as two positive parts, both decreasing in t, at ``inv = 1/t``:
    ``pos = H^2 (3 eta/t^4 + 16/t^3)``, ``neg = 2 eta/t^3 + 8/t^2``. So over ``[t_lo, t_hi]``,
    ``g' in [pos(t_hi) - neg(t_lo), pos(t_lo) - neg(t_hi)]`` (the interval slope of ``bounds`` and ``robust``)."""
    h2, eta = model.altitude_m**2, model.eta_m2
    return h2 * inv**3 * (3.0 * eta * inv + 16.0), inv**2 * (2.0 * eta * inv + 8.0)


def trace_det(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trace J and det J in the Cauchy-Binet form for paired rows (start slot, point), shapes (R,), (R,)."""
    wt = window_terms(model, window_positions(model, xy_m, np.asarray(start_slots, int)), points_m)
    return wt.trace, wt.det


def rigorous_trace_det(wt: WindowTerms, rel: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """trace J and a rigorous interval of det J of ``WindowTerms``: the cross products ``c_ij`` widened by their
    rounding error ``4 eps (|u_i v_j| + |u_j v_i|)`` before squaring, the sums by the relative ``rel``."""
    c = np.abs(wt.a - wt.b)
    err = 4.0 * EPS * (np.abs(wt.a) + np.abs(wt.b))
    ww = wt.w[:, wt.i] * wt.w[:, wt.j]
    lo = np.maximum(c - err, 0.0)
    hi = c + err
    return wt.trace, ((ww * lo * lo).sum(1) * (1.0 - rel), (ww * hi * hi).sum(1) * (1.0 + rel))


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
    rel = 64.0 * EPS * model.localization_slots**2
    tr, (det_lo, det_hi) = rigorous_trace_det(window_terms(model, np.asarray(q_m, float), points_m), rel)
    with np.errstate(divide="ignore"):
        lo = tr * (1.0 - rel) / det_hi
        hi = np.where(det_lo > 0.0, tr * (1.0 + rel) / np.where(det_lo > 0.0, det_lo, 1.0), np.inf)
    return lo, hi
