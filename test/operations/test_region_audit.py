"""The ``~/check_region`` audit (``operations.audit``), without ROS: the exact check of a trajectory over the
whole region and its one-line summary, on a loop that passes and on loops that violate the CRB or the speed."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.model.regions import Circle, Region
from uav_isac_ros.operations import audit as au

NUMBER = r"(-?[0-9.]+(?:e[+-]?[0-9]+)?)"


def _circle(center, radius_m: float, n: int) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return np.asarray(center, float) + radius_m * np.column_stack((np.cos(ang), np.sin(ang)))


@pytest.fixture(scope="module")
def region():
    return Region([Circle((0.0, 0.0), 50.0)])  # the paper's D


@pytest.fixture(scope="module")
def audit(region):
    return RegionAudit(region)


def _number(text: str, before: str) -> float:
    return float(re.search(re.escape(before) + " " + NUMBER, text).group(1))


def test_a_loop_around_the_region_passes_with_the_proven_bound_the_worst_crb_and_the_worst_snr(paper_model, audit, physics):
    m = paper_model
    xy = _circle([0.0, 0.0], 60.0, m.num_slots)
    report = au.audit_region(m, audit, xy)
    ok, text = au.audit_summary(report)
    assert ok and report.ok and text.startswith("pass: worst CRB ")
    assert "at every point of the region for every start slot; limit 10)" in text
    worst, bound = _number(text, "worst CRB"), _number(text, "proven <=")
    # against brute force over dense samples of D: the bound is above every sample, the worst CRB within the
    # published gap (1e-3) of the largest sample
    grid = physics.exact_crb_grid(xy, physics.circle_points((0.0, 0.0), 50.0, 1.0), m.altitude_m, m.eta_m2,
                                  m.localization_slots).max()
    assert bound >= grid and worst <= bound + 1e-4 and worst >= grid / (1 + 1e-3) - 1e-4
    # the worst echo SNR over D is at the farthest point: 60 m + 50 m horizontally
    snr = m.radar_m4 / (110.0**2 + m.altitude_m**2) ** 2
    assert f"worst echo SNR {10 * math.log10(snr):.2f} dB (threshold {10 * math.log10(m.detection_snr_threshold):.2f} dB)" in text
    step = 2 * 60.0 * math.sin(math.pi / m.num_slots)
    assert text.endswith(f"max step {step:.3f} m (limit {m.max_step_m:.3f} m)")


def test_a_tiny_loop_fails_the_crb_and_the_summary_starts_with_the_violation(paper_model, audit):
    m = paper_model
    xy = _circle([5.0, 0.0], 2.0, m.num_slots)  # the echoes of a 2 m loop cannot localize 50 m away
    report = au.audit_region(m, audit, xy)
    ok, text = au.audit_summary(report)
    assert not ok and not report.ok and report.speed_ok and report.detection_ok
    assert text.startswith("fail: CRB: ") and f"> {m.crb_max_m2:.6g} m^2 at (" in text
    assert f"not proven ({m.num_slots} start slots violated, 0 undecided); limit 10)" in text
    assert _number(text, "worst CRB") > m.crb_max_m2
    assert report.failures() and text.startswith("fail: " + "; ".join(report.failures()) + "; worst CRB ")


def test_a_loop_too_fast_for_the_speed_limit_fails_on_speed_first(paper_model, audit):
    m = paper_model
    xy = _circle([0.0, 0.0], 200.0, m.num_slots)  # steps of 50 m > 40 m
    ok, text = au.audit_summary(au.audit_region(m, audit, xy))
    assert not ok and text.startswith(f"fail: speed: step {2 * 200.0 * math.sin(math.pi / m.num_slots):.6g} m > 40 m")
    assert text.endswith(f"(limit {m.max_step_m:.3f} m)")


def test_the_audit_samples_are_kept_for_the_same_region_and_rebuilt_for_another(region, audit):
    assert au.audit_for(region, audit) is audit
    assert au.audit_for(region, None).region is region
    other = Region([Circle((0.0, 0.0), 50.0)])  # equal, but a new region message: new samples
    fresh = au.audit_for(other, audit)
    assert fresh is not audit and fresh.region is other
