"""Monte Carlo: the WLS estimate from simulated ranges attains the CRB (``eq:crb_theory``).

At the paper's SNR the range noise is centimetres over tens of metres, so the
Gauss-Newton WLS estimator is efficient: its mean squared error (trace) equals the
CRB up to sampling error. The information carried by the range-dependent variance
(the 8/d^2 term of the FIM, which WLS does not use) is ~1e-5 of the total here, far
below the sampling error.
"""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model import crb, localization

DRAWS = 4000


@pytest.mark.parametrize("center, radius, start_slot", [
    ((0.0, 0.0), 40.0, 7),  # a window wrapping around N = 9, ranges 33..43 m
    ((90.0, 0.0), 90.0, 0),  # ranges 35..174 m: weighting by 1/variance matters (1/d^2 weights lose ~35 %)
])
def test_wls_mean_squared_error_matches_crb(paper_model, center, radius, start_slot):
    n = 9
    ang = 2 * np.pi * np.arange(n) / n
    xy = np.asarray(center) + np.column_stack((radius * np.cos(ang), radius * np.sin(ang)))
    target = np.array([6.0, -4.0])
    pos = localization.window_positions(paper_model, xy, start_slot)
    assert pos == pytest.approx(xy[(start_slot + np.arange(paper_model.localization_slots)) % n])
    rng = np.random.default_rng(12345 + start_slot)
    meas = localization.simulate_ranges(paper_model, pos, target, rng, count=DRAWS)
    assert meas.shape == (DRAWS, paper_model.localization_slots)
    # the simulated noise has the model's variance d^4/eta
    d = localization.ranges_m(paper_model, pos, target)
    sd = (meas - d).std(0)
    assert sd == pytest.approx(d**2 / np.sqrt(paper_model.eta_m2), rel=5 * np.sqrt(0.5 / DRAWS))
    est = np.array([localization.wls_estimate(paper_model, pos, z, target + np.array([0.5, -0.5])) for z in meas])
    sq = ((est - target) ** 2).sum(1)
    mse, se = sq.mean(), sq.std(ddof=1) / np.sqrt(DRAWS)
    phi = crb.crb_m2(paper_model, xy, target[None, :])[start_slot, 0]
    # 4 standard errors of the sample mean: a false failure has probability ~6e-5
    assert abs(mse - phi) <= 4 * se, (mse, phi, se)
    # unbiased at this SNR: the mean error is within 4 standard errors per axis
    err = est - target
    assert np.all(np.abs(err.mean(0)) <= 4 * err.std(0, ddof=1) / np.sqrt(DRAWS))
    # the sample covariance matches the full 2 x 2 CRB matrix
    cov = np.cov(err.T)
    ref = crb.crb_matrix_m2(paper_model, xy, target, start_slot)
    assert cov == pytest.approx(ref, rel=0.15, abs=0.15 * np.sqrt(ref[0, 0] * ref[1, 1]))


def test_wls_recovers_target_from_noiseless_ranges(paper_model):
    pos = np.array([[0.0, 50.0], [40.0, -30.0], [-45.0, -20.0], [10.0, 10.0]])
    target = np.array([17.0, -9.0])
    est = localization.wls_estimate(paper_model, pos, localization.ranges_m(paper_model, pos, target), np.zeros(2))
    assert est == pytest.approx(target, abs=1e-7)
