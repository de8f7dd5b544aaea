"""How the sensing node judges a request (``operations.sensing``), without ROS: the model of the plan's
parameters, the slot of a request time (CONTRACT section 3), and the detection and localization verdicts
of a batch against the model's echo SNR and the CRB of ``model/crb.py``."""
from __future__ import annotations

import math

import numpy as np
import pytest

from uav_isac_ros.model import crb
from uav_isac_ros.model.localization import simulate_ranges, wls_estimate
from uav_isac_ros.model.loop import NS_PER_S
from uav_isac_ros.model.regions import Circle, Polygon, Region
from uav_isac_ros.operations import sensing as ops
from uav_isac_ros.scenario import Scenario, ScenarioError, model_of

START_NS = 1_715_000_000_123_456_789


def _circle(center, radius_m: float, n: int) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return np.asarray(center, float) + radius_m * np.column_stack((np.cos(ang), np.sin(ang)))


def _plan_values(scenario_dict: dict) -> dict:
    """The scalar values of a scenario, as the planner's ``plan_parameters`` carries them (no lists)."""
    return {k: v for k, v in Scenario.from_dict(scenario_dict).to_dict().items() if not isinstance(v, list)}


@pytest.fixture
def xy(paper_model):
    return _circle([0.0, 0.0], 60.0, paper_model.num_slots)


# -- the model of the plan's parameters ------------------------------------------------------------
def test_the_model_of_the_plan_parameters_is_the_scenario_model_whatever_the_users_and_regions(paper_scenario_dict,
                                                                                             paper_model):
    values = _plan_values(paper_scenario_dict)
    got = ops.plan_model(values, 25, 100.0, 20.0)
    assert got == paper_model
    # users and regions never enter it: another scenario with other users and region, the same model
    other = dict(paper_scenario_dict, users=[[1.0, 2.0]], sensing_regions=[{"polygon": [[0, 0], [9, 0], [0, 9]]}])
    assert model_of(Scenario.from_dict(other)) == got


def test_the_trajectory_gives_n_period_and_altitude_and_other_keys_are_ignored(paper_scenario_dict):
    values = dict(_plan_values(paper_scenario_dict), method="scp", max_iterations=3, something_else="x")
    m = ops.sensing_model(values, 10, 30.0, 35.0)
    want = model_of(Scenario.from_dict(dict(paper_scenario_dict, num_slots=10, period_s=30.0, altitude_m=35.0)))
    assert m == want and (m.num_slots, m.slot_s, m.altitude_m) == (10, 3.0, 35.0)


def test_an_snr_threshold_replaces_the_detection_radius(paper_scenario_dict):
    values = _plan_values(paper_scenario_dict)
    del values["detection_radius_m"]
    values["detection_snr_db"] = 20.0
    m = ops.sensing_model(values, 25, 100.0, 20.0)
    assert ops.db(m.detection_snr_threshold) == pytest.approx(20.0, abs=1e-12)


@pytest.mark.parametrize("key, value", [("num_slots", 24), ("period_s", 100.001), ("altitude_m", 25.0)])
def test_a_plan_that_disagrees_with_its_trajectory_is_refused_naming_the_key(paper_scenario_dict, key, value):
    values = dict(_plan_values(paper_scenario_dict), **{key: value})
    with pytest.raises(ValueError, match=f"plan_parameters: '{key}' is {value}, the trajectory's is"):
        ops.plan_model(values, 25, 100.0, 20.0)
    # within 1e-6 relative it agrees
    assert ops.trajectory_mismatches({"period_s": 100.0 * (1 + 1e-7)}, 25, 100.0, 20.0) == []
    assert ops.trajectory_mismatches({key: value}, 25, 100.0, 20.0) == [key]


def test_a_window_longer_than_the_trajectory_is_a_scenario_error_naming_localization_slots(paper_scenario_dict):
    values = _plan_values(paper_scenario_dict)
    with pytest.raises(ScenarioError, match="localization_slots") as info:
        ops.sensing_model(values, 4, 100.0, 20.0)  # L = 5 > N = 4
    assert info.value.key == "localization_slots"


# -- request time -> slot --------------------------------------------------------------------------
def _contract_slot(t_ns: int, start_ns: int, slot_ns: int, n: int) -> int:
    """floor(((t - start) mod T) / slot) in exact integer arithmetic (Python's % is >= 0 for T > 0)."""
    return ((t_ns - start_ns) % (n * slot_ns)) // slot_ns


@pytest.mark.parametrize("with_pose_stamps", [False, True])
def test_a_request_time_maps_to_the_contract_slot_at_every_boundary_and_before_the_start(with_pose_stamps):
    n, slot_ns = 25, 4 * NS_PER_S
    period = n * slot_ns
    offsets = np.arange(n, dtype=np.int64) * slot_ns if with_pose_stamps else None
    times = [START_NS + k * slot_ns + d for k in range(-n - 1, 2 * n + 1) for d in (-1, 0, 1)]
    times += [START_NS - 1, START_NS - period, START_NS - 7 * period - 1, START_NS + 123 * period + slot_ns // 2, 1]
    got = ops.request_slots(np.array(times), START_NS, slot_ns / NS_PER_S, n, offsets)
    assert got.dtype == np.int64
    assert got.tolist() == [_contract_slot(t, START_NS, slot_ns, n) for t in times]
    assert got[times.index(START_NS - 1)] == n - 1  # just before the start: the last slot of the previous period


def test_with_pose_stamps_a_request_at_pose_n_gets_slot_n_when_the_slot_is_not_whole_nanoseconds():
    n, slot_s = 3, 4.0 / 3.0  # poses at start + 0, 1333333333, 2666666667 ns (rounded)
    offsets = np.array([round(k * slot_s * NS_PER_S) for k in range(n)], dtype=np.int64)
    at_poses = START_NS + offsets
    assert ops.request_slots(at_poses, START_NS, slot_s, n, offsets).tolist() == [0, 1, 2]
    assert ops.request_slots(at_poses - 1, START_NS, slot_s, n, offsets).tolist() == [2, 0, 1]
    # without the stamps the boundaries are start + n*slot exactly (1333333333.3 ns, 2666666666.7 ns): pose 1,
    # stamped 1333333333 ns, falls just before its slot, which is why the node passes the Path's stamps
    assert ops.request_slots(at_poses, START_NS, slot_s, n).tolist() == [0, 0, 2]


def test_a_zero_stamp_means_now():
    assert ops.request_times(np.array([0, 5, START_NS]), 42).tolist() == [42, 5, START_NS]


# -- detection --------------------------------------------------------------------------------------
def test_detection_verdicts_are_the_models_echo_snr_of_the_slots_position_against_the_threshold(paper_model, xy):
    m = paper_model
    d0 = m.detection_radius_m
    slots = np.array([0, 3, 7, 24, 24, 12])
    # inside and outside the detection radius of the slot's position (horizontal), and far away
    targets = np.array([xy[0] + [0.9 * d0, 0.0], xy[3] + [0.0, -1.1 * d0], xy[7], xy[24] + [0.5 * d0, 0.5 * d0],
                        [400.0, 400.0], [0.0, 0.0]])
    v = ops.detection_verdicts(m, xy, slots, targets, None)
    want = np.array([m.echo_snr(xy[s:s + 1], t[None, :])[0, 0] for s, t in zip(slots, targets)])
    np.testing.assert_allclose(v.snr, want, rtol=1e-12)
    np.testing.assert_allclose(v.snr_db, 10 * np.log10(want), rtol=0, atol=1e-9)
    assert v.threshold == m.detection_snr_threshold and v.threshold_db == pytest.approx(10 * math.log10(v.threshold))
    assert v.detected.tolist() == [True, False, True, True, False, True] == (want >= m.detection_snr_threshold).tolist()
    assert v.slot.tolist() == slots.tolist()
    texts = v.texts()
    assert texts[0] == (f"slot 0: echo SNR {10 * math.log10(want[0]):.2f} dB >= {10 * math.log10(v.threshold):.2f} dB: "
                        f"detected (outside the sensing region)")
    assert texts[1].startswith("slot 3: echo SNR ") and " < " in texts[1] and ": not detected" in texts[1]


def test_detection_at_the_detection_radius_is_at_the_threshold(paper_model, xy):
    target = xy[5] + paper_model.detection_radius_m * np.array([0.6, 0.8])
    v = ops.detection_verdicts(paper_model, xy, np.array([5]), target[None, :], None)
    assert v.snr[0] == pytest.approx(paper_model.detection_snr_threshold, rel=1e-12)


def test_db_of_zero_or_less_is_minus_infinity():
    assert ops.db(0.0) == -math.inf and ops.db(-1.0) == -math.inf and ops.db(100.0) == 20.0
    np.testing.assert_array_equal(ops.db_array(np.array([0.0, 10.0, 1e-3])), [-np.inf, 10.0, -30.0])


# -- localization -----------------------------------------------------------------------------------
def test_localization_verdicts_are_the_crb_of_the_window_against_the_limit(paper_model, xy, physics):
    m = paper_model
    rng = np.random.default_rng(7)
    slots = np.array([0, 4, 20, 21, 24, 24, 11])  # windows 20.. to 24.. wrap around N
    targets = np.vstack(([0.0, 0.0], rng.uniform(-60, 60, size=(4, 2)), [[300.0, -250.0], [45.0, 10.0]]))
    v = ops.localization_verdicts(m, xy, slots, targets, None)
    L, n = m.localization_slots, xy.shape[0]
    assert v.slots.tolist() == [[(s + i) % n for i in range(L)] for s in slots]
    assert v.start_slot.tolist() == slots.tolist() and v.crb_max_m2 == m.crb_max_m2
    phi = crb.crb_m2(m, xy, targets)  # (N, P)
    np.testing.assert_allclose(v.crb_m2, phi[slots, np.arange(len(slots))], rtol=1e-12)
    assert v.satisfied.tolist() == (v.crb_m2 <= m.crb_max_m2).tolist()
    assert v.satisfied.any() and not v.satisfied.all()  # the far target is not localized within the limit
    assert v.has_estimate.all()
    for k, (s, t) in enumerate(zip(slots, targets)):
        cov = v.crb_matrix_m2[k]
        np.testing.assert_allclose(cov, crb.crb_matrix_m2(m, xy, t, int(s)), rtol=1e-9)
        assert np.array_equal(cov, cov.T)
        # and against the independent FIM of the conftest (measurement model only)
        window = xy[(s + np.arange(L)) % n]
        np.testing.assert_allclose(cov, np.linalg.inv(physics.exact_fim(window, t, m.altitude_m, m.eta_m2)), rtol=1e-9)
    texts = v.texts()
    k = int(np.flatnonzero(v.satisfied)[0])
    assert texts[k] == (f"slots {v.slots[k][0]}..{v.slots[k][-1]}: CRB {v.crb_m2[k]:.4g} m^2 <= {m.crb_max_m2:g} m^2: "
                        f"satisfied (outside the sensing region)")
    k = int(np.flatnonzero(~v.satisfied)[0])
    assert f" > {m.crb_max_m2:g} m^2: not satisfied" in texts[k]


def test_a_target_on_the_line_of_collinear_echoes_has_no_estimate_and_is_not_satisfied(paper_model):
    xy = np.column_stack((np.linspace(-80.0, 80.0, paper_model.num_slots), np.zeros(paper_model.num_slots)))
    v = ops.localization_verdicts(paper_model, xy, np.array([3, 3]), np.array([[10.0, 0.0], [10.0, 30.0]]), None)
    assert v.has_estimate.tolist() == [False, True]
    assert v.satisfied[0] == np.False_ and not np.isfinite(v.crb_m2[0])


# -- inside the region ------------------------------------------------------------------------------
def test_inside_region_flags_follow_the_region_and_are_false_before_one_is_known(paper_model, xy):
    region = Region([Circle((0.0, 0.0), 50.0), Polygon(((100.0, 100.0), (140.0, 100.0), (100.0, 140.0)))])
    targets = np.array([[0.0, 0.0], [49.0, 0.0], [51.0, 0.0], [110.0, 110.0], [130.0, 130.0]])
    slots = np.zeros(len(targets), np.int64)
    inside = [True, True, False, True, False]
    det = ops.detection_verdicts(paper_model, xy, slots, targets, region)
    loc = ops.localization_verdicts(paper_model, xy, slots, targets, region)
    assert det.inside_region.tolist() == inside and loc.inside_region.tolist() == inside
    for texts in (det.texts(), loc.texts()):
        assert [t.endswith(" (outside the sensing region)") for t in texts] == [not i for i in inside]
    assert not ops.detection_verdicts(paper_model, xy, slots, targets, None).inside_region.any()
    assert not ops.localization_verdicts(paper_model, xy, slots, targets, None).inside_region.any()


# -- simulated measurements -------------------------------------------------------------------------
def test_simulated_ranges_draw_as_one_simulate_ranges_call_per_request_and_the_estimates_are_wls(paper_model, xy):
    m = paper_model
    targets = np.array([[10.0, 20.0], [-30.0, 5.0], [0.0, 0.0]])
    windows = crb.window_indices(xy.shape[0], m.localization_slots, np.array([2, 23, 9]))
    measured = ops.simulated_ranges(m, xy, windows, targets, np.random.default_rng(5))
    rng = np.random.default_rng(5)
    one_by_one = np.array([simulate_ranges(m, xy[w], t, rng) for w, t in zip(windows, targets)])
    np.testing.assert_array_equal(measured, one_by_one)
    est = ops.simulated_estimates(m, xy, windows, measured, targets)
    want = np.array([wls_estimate(m, xy[w], d, t) for w, d, t in zip(windows, measured, targets)])
    np.testing.assert_array_equal(est, want)
    cov = ops.localization_verdicts(m, xy, windows[:, 0], targets, None).crb_matrix_m2
    sigma = np.sqrt(np.trace(cov, axis1=1, axis2=2))
    assert np.all(np.linalg.norm(est - targets, axis=1) < 10.0 * sigma)
