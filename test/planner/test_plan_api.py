"""The core entry point's options for re-planning: a fixed first pose (continuous plan
switches), cancellation (``should_stop``) and warm + cold starts."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.scenario import Scenario, model_of
from uav_isac_ros.planner import plan
from uav_isac_ros.check.exact import exact_check


@pytest.fixture(scope="module")
def scenario(small_scenario) -> Scenario:
    return small_scenario.with_updates(max_iterations=6)


@pytest.fixture(scope="module")
def cold(scenario):
    res = plan(scenario, method="default")
    assert res.feasible
    return res


@pytest.mark.parametrize("method", ["default", "paper", "taylor-adaptive"])
def test_fixed_start_with_the_old_loop_as_warm_start(scenario, cold, method):
    """A re-plan: the first pose is pinned to a pose of the active loop, which (re-indexed to start
    there) is the warm start; every method returns a checked plan through the pin."""
    pin = cold.xy_m[3].copy()
    res = plan(scenario, method=method, fixed_start_m=pin, initial_xy_m=np.roll(cold.xy_m, -3, axis=0))
    assert res.feasible, res.reason
    assert np.array_equal(res.xy_m[0], pin)
    chk = exact_check(model_of(scenario), RegionAudit(scenario.region), res.xy_m, fixed_start_m=pin)
    assert chk.ok, chk.failures()
    assert res.min_throughput_bits_per_hz >= cold.min_throughput_bits_per_hz * (1 - 1e-9) or method != "default"


def test_fixed_start_without_warm_start(scenario, cold):
    """Cold starts are loops through the pin (here a pose of a feasible loop)."""
    pin = cold.xy_m[6].copy()
    res = plan(scenario, method="default", fixed_start_m=pin)
    assert res.feasible, res.reason
    assert np.array_equal(res.xy_m[0], pin)
    chk = exact_check(model_of(scenario), RegionAudit(scenario.region), res.xy_m, fixed_start_m=pin)
    assert chk.ok, chk.failures()


def test_a_trajectory_off_the_fixed_start_fails_the_check(scenario, cold):
    model = model_of(scenario)
    pin = cold.xy_m[0] + np.array([0.01, 0.0])
    chk = exact_check(model, RegionAudit(scenario.region), cold.xy_m, fixed_start_m=pin)
    assert chk.speed_ok and chk.detection_ok and chk.crb_ok
    assert not chk.ok and any("fixed start" in f for f in chk.failures())


def test_fixed_start_outside_omega_is_infeasible_and_says_so(scenario):
    model = model_of(scenario)
    far = np.array([10.0 * model.detection_radius_m, 0.0])
    res = plan(scenario, fixed_start_m=far)
    assert res.status == "infeasible" and not res.feasible
    assert "fixed start" in res.reason and "outside the deployment region" in res.reason


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0]), np.zeros(3)])
def test_fixed_start_must_be_a_finite_point(scenario, bad):
    with pytest.raises(ValueError, match="fixed_start_m"):
        plan(scenario, fixed_start_m=bad)


def test_should_stop_cancels_at_once(scenario):
    res = plan(scenario, should_stop=lambda: True)
    assert res.status == "cancelled" and not res.feasible
    assert res.exit_code == 4 and "cancelled" in res.reason


def test_should_stop_cancels_a_running_plan(scenario):
    polls = []

    def stop() -> bool:
        polls.append(1)
        return len(polls) > 5

    res = plan(scenario, should_stop=stop)
    assert len(polls) > 5  # it was polled while the plan ran, and then it stopped
    assert res.status == "cancelled" and res.xy_m is None


def test_warm_and_cold_are_both_tried_and_the_better_wins_scp(scenario, cold):
    # a warm start that is feasible but poor: the cold plan's loop shrunk toward its centroid
    c = cold.xy_m.mean(axis=0)
    model = model_of(scenario)
    audit = RegionAudit(scenario.region)
    warm = None
    for lam in (0.9, 0.8, 0.7):
        trial = c + lam * (cold.xy_m - c)
        if exact_check(model, audit, trial).ok:
            warm = trial
            break
    assert warm is not None
    res = plan(scenario, method="scp", initial_xy_m=warm)
    assert res.feasible and res.start in ("warm", "cold")
    notes = [r.note for r in res.iterations]
    assert "warm start accepted" in notes and "initial loop" in notes  # both starts ran
    # the better of the two runs is returned: at least the cold plan's value (the same cold run, up to F)
    cold_scp = plan(scenario, method="scp")
    assert res.min_throughput_bits_per_hz >= 0.999 * cold_scp.min_throughput_bits_per_hz
    assert res.to_json_dict()["start"] == res.start


def test_default_tries_the_warm_start_and_its_own_starts(scenario, cold):
    """The NLP takes the warm start as one of its starts (first), then its cold ones; the better plan wins."""
    c = cold.xy_m.mean(axis=0)
    res = plan(scenario, initial_xy_m=c + 0.9 * (cold.xy_m - c))
    assert res.feasible and res.start in ("warm", "cold")
    labels = [r.note.split(":")[0] for r in res.iterations if r.phase in ("nlp", "continuation")]
    assert labels[0] == "warm" and "tour" in labels  # the warm start ran first, a cold start after it
    assert res.min_throughput_bits_per_hz >= cold.min_throughput_bits_per_hz * (1 - 1e-3)


def test_warm_start_of_the_wrong_shape_is_refused_with_a_record(scenario):
    res = plan(scenario, initial_xy_m=np.zeros((3, 2)))
    assert res.feasible and res.start == "cold"
    assert any("warm start refused" in r.note and "shape" in r.note for r in res.iterations)
