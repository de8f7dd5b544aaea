"""Range measurements and the weighted least-squares position estimate.

The measurement model of ``eq:local_d``: ``d_hat_n = d_n + w_n`` with
``w_n ~ N(0, d_n^4/eta)``. The estimate minimizes
``sum_n (d_hat_n - d_n(s))^2 / sigma_n^2`` by Gauss-Newton, with the variances
taken at the current estimate. Used by the sensing node's simulated
measurements and by the Monte Carlo test of the CRB.
"""
from __future__ import annotations

import numpy as np

from uav_isac_ros.model import crb
from uav_isac_ros.model.system import Model


def window_positions(model: Model, xy_m: np.ndarray, start_slot: int) -> np.ndarray:
    """UAV positions of the L slots start_slot, ..., start_slot+L-1 (cyclic), (L, 2) (``crb.window_positions``)."""
    return crb.window_positions(model, xy_m, start_slot)


def ranges_m(model: Model, positions_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
    """Slant ranges d_n(s) from each UAV position to the target."""
    d = np.asarray(positions_m, float) - np.asarray(target_m, float)
    return np.sqrt((d**2).sum(-1) + model.altitude_m**2)


def simulate_ranges(model: Model, positions_m: np.ndarray, target_m: np.ndarray, rng: np.random.Generator,
                    count: int | None = None) -> np.ndarray:
    """Noisy ranges (``eq:local_d``), shape (L,) or (count, L)."""
    d = ranges_m(model, positions_m, target_m)
    shape = d.shape if count is None else (count,) + d.shape
    return d + rng.standard_normal(shape) * d**2 / np.sqrt(model.eta_m2)


def wls_estimate(model: Model, positions_m: np.ndarray, measured_m: np.ndarray, initial_m: np.ndarray,
                 iterations: int = 20) -> np.ndarray:
    """Weighted least-squares target estimate from one set of L ranges (Gauss-Newton), (2,)."""
    p = np.asarray(positions_m, float)
    s = np.asarray(initial_m, float).copy()
    for _ in range(iterations):
        d = ranges_m(model, p, s)
        w = model.eta_m2 / d**4  # 1 / variance
        jac = (s - p) / d[:, None]  # d d_n / d s
        r = measured_m - d
        jw = jac * w[:, None]
        step = np.linalg.lstsq(jac.T @ jw, jw.T @ r, rcond=None)[0]
        s += step
        if np.linalg.norm(step) < 1e-9:
            break
    return s
