"""Scenario schema (CONTRACT section 1): validation errors name the key; the round trip is exact."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from uav_isac_ros.model.regions import Circle, Polygon
from uav_isac_ros.scenario import METHODS, Scenario, ScenarioError


def _set(d, key, value):
    d = copy.deepcopy(d)
    d[key] = value
    return d


def _drop(d, key):
    d = copy.deepcopy(d)
    del d[key]
    return d

def test_bad_scenario_raises_scenario_error_naming_the_key(bad_scenario_case):
    """``bad_scenario_case`` (conftest): every kind of bad input, with the key the error must name."""
    _, data, key = bad_scenario_case
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(data)
    assert exc.value.key == key
    assert key in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_bad_case_list_is_complete(physics):
    ids = [c[0] for c in physics.bad_scenario_cases()]
    assert len(ids) == len(set(ids)) > 80
    for key in physics.required_keys:
        assert f"missing-{key}" in ids


def test_both_and_neither_detection_keys_name_both_keys(small_scenario_dict):
    for d in (_set(small_scenario_dict, "detection_snr_db", 10.0), _drop(small_scenario_dict, "detection_radius_m")):
        with pytest.raises(ScenarioError) as exc:
            Scenario.from_dict(d)
        assert "detection_radius_m" in str(exc.value) and "detection_snr_db" in str(exc.value)


def test_not_a_mapping_is_refused():
    with pytest.raises(ScenarioError):
        Scenario.from_dict([1, 2, 3])


def test_valid_scenario_types_and_defaults(small_scenario_dict):
    sc = Scenario.from_dict(small_scenario_dict)
    assert isinstance(sc.num_slots, int) and isinstance(sc.altitude_m, float)
    assert sc.users_m.shape == (3, 2) and sc.num_users == 3
    assert isinstance(sc.region.parts[0], Circle)
    assert sc.method == "default" and sc.tolerance > 0 and sc.time_limit_s > 0
    assert sc.max_iterations == 15
    assert "default" in METHODS and set(METHODS) == {"default", "scp", "paper", "taylor-adaptive", "taylor-fixed"}
    # integers for float keys and integral floats for int keys are accepted
    sc2 = Scenario.from_dict(_set(_set(small_scenario_dict, "altitude_m", 20), "num_slots", 10.0))
    assert sc2.altitude_m == 20.0 and sc2.num_slots == 10 and isinstance(sc2.num_slots, int)


def _mixed(d):
    d = copy.deepcopy(d)
    d["sensing_regions"] = [{"circle": {"center": [1.5, -2.0], "radius": 12.0}},
                            {"polygon": [[30.0, 0.0], [45.0, 0.0], [45.0, 10.0], [35.0, 4.0]]}]
    d.update(method="paper", tolerance=1e-3, time_limit_s=30.0)
    return d


@pytest.mark.parametrize("detection", ["radius", "snr"])
def test_round_trip_through_to_dict_is_exact(small_scenario_dict, detection):
    d = _mixed(small_scenario_dict)
    if detection == "snr":
        del d["detection_radius_m"]
        d["detection_snr_db"] = 20.0
    sc = Scenario.from_dict(d)
    out = sc.to_dict()
    sc2 = Scenario.from_dict(out)
    assert sc2.to_dict() == out
    for f in ("altitude_m", "num_slots", "crb_max_m2", "frame_id", "random_seed", "method", "tolerance", "time_limit_s",
              "detection_radius_m", "detection_snr_db", "max_iterations"):
        assert getattr(sc2, f) == getattr(sc, f)
    assert np.array_equal(sc2.users_m, sc.users_m)
    assert sc2.region.parts == sc.region.parts  # Circle and Polygon are value objects
    assert isinstance(sc2.region.parts[1], Polygon)
    # every key of the input is in the effective scenario, with the same value
    for k, v in d.items():
        assert out[k] == v


def test_scenario_equality_after_round_trip(small_scenario_dict):
    """``Scenario`` is a dataclass with ``eq``: a round-tripped scenario must compare equal (and a
    changed one unequal). Fails while the generated ``__eq__`` compares numpy arrays and a Region
    without ``__eq__``."""
    sc = Scenario.from_dict(_mixed(small_scenario_dict))
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert sc.with_updates(crb_max_m2=1.0) != sc


def test_with_updates_validates_and_switches_detection_key(small_scenario_dict):
    sc = Scenario.from_dict(small_scenario_dict)
    sc2 = sc.with_updates(detection_snr_db=20.0)
    assert sc2.detection_radius_m is None and sc2.detection_snr_db == 20.0
    sc3 = sc2.with_updates(detection_radius_m=50.0)
    assert sc3.detection_snr_db is None and sc3.detection_radius_m == 50.0
    with pytest.raises(ScenarioError) as exc:
        sc.with_updates(localization_slots=2)
    assert exc.value.key == "localization_slots"
