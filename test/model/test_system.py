"""The SI model of Section II (``model.py``): unit conversions and the exact formulas."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model.system import Model, db_to_linear, dbm_to_watt


def test_db_and_dbm_conversions():
    assert db_to_linear(0.0) == 1.0 and db_to_linear(30.0) == pytest.approx(1000.0)
    assert dbm_to_watt(30.0) == pytest.approx(1.0) and dbm_to_watt(20.0) == pytest.approx(0.1)
    assert dbm_to_watt(-100.0) == pytest.approx(1e-13)


def test_paper_constants(paper_model):
    m = paper_model
    # g0 = beta*P/sigma^2 = 1e-6 * 0.1 W / 1e-13 W = 1e6 m^2
    assert m.g0_m2 == pytest.approx(1e6, rel=1e-12)
    # eta = sigma_r*G_r*beta*P/(alpha_t*sigma_0^2) = 10^5.3 * 1e6 / 100 m^2 (ERRATA 4: units of m^2)
    assert m.eta_m2 == pytest.approx(10**5.3 * 1e6 / 100, rel=1e-12)
    assert m.radar_m4 == pytest.approx(100 * m.eta_m2, rel=1e-12)
    assert m.slot_s == 4.0 and m.max_step_m == 40.0
    assert m.detection_radius_m == 250.0
    assert m.detection_snr_threshold == pytest.approx(m.radar_m4 / (250.0**2 + 20.0**2) ** 2, rel=1e-12)


def test_rates_and_throughput(paper_model):
    m = paper_model
    xy = np.array([[0.0, 0.0], [30.0, 40.0], [-10.0, 5.0]])
    users = np.array([[0.0, 0.0], [100.0, 0.0]])
    d2 = ((xy[:, None, :] - users[None]) ** 2).sum(-1) + 20.0**2
    assert m.squared_distance_m2(xy, users) == pytest.approx(d2)
    r = np.log2(1 + m.g0_m2 / d2)
    assert m.rates_bits_per_s_hz(xy, users) == pytest.approx(r, rel=1e-14)
    a = np.array([[1.0, 0.0], [0.25, 0.75], [0.5, 0.5]])
    assert m.throughput_bits_per_hz(xy, a, users) == pytest.approx(4.0 * (a * r).sum(0), rel=1e-14)


def test_step_lengths_close_the_loop(paper_model):
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])
    assert paper_model.step_lengths_m(xy) == pytest.approx([5.0, 6.0, np.hypot(3.0, 10.0)])


def test_model_is_frozen(paper_model):
    with pytest.raises(Exception):
        paper_model.eta_m2 = 1.0  # type: ignore[misc]
    assert isinstance(paper_model, Model)
