"""The planner's scenario from its inputs (``msg_adapters.scenario_inputs``) and the rule between keys."""
from __future__ import annotations

import numpy as np

from msg_adapters.parameters import PLANNER_KEYS
from msg_adapters.scenario_inputs import scenario_from_inputs
from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.scenario import Scenario, combination_error


def _parameters(d: dict) -> dict:
    out = {k: d[k] for k in PLANNER_KEYS if k in d}
    out["detection_snr_db"] = float("nan")  # the node's "unused" value
    return out


def test_the_scenario_of_the_inputs_equals_the_scenario_file_with_those_users_and_regions(small_scenario_dict):
    square = Polygon(np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]]))
    users = np.asarray(small_scenario_dict["users"], float)
    sc, why = scenario_from_inputs(_parameters(small_scenario_dict), users, {4: square})
    assert why == "" and isinstance(sc, Scenario)
    np.testing.assert_array_equal(sc.users_m, users)
    np.testing.assert_array_equal(sc.region.polygons[0].vertices_m, square.vertices_m)
    assert sc.detection_radius_m == small_scenario_dict["detection_radius_m"]


def test_regions_enter_in_the_order_of_their_ids(small_scenario_dict):
    a = Polygon(np.array([[-30.0, -30.0], [-10.0, -30.0], [-10.0, -10.0]]))
    b = Polygon(np.array([[10.0, 10.0], [30.0, 10.0], [30.0, 30.0]]))
    sc, _ = scenario_from_inputs(_parameters(small_scenario_dict), np.array([[100.0, 0.0]]), {7: b, 2: a})
    np.testing.assert_array_equal(sc.region.polygons[0].vertices_m, a.vertices_m)


def test_missing_or_empty_users_and_no_region_are_said_naming_the_topic(small_scenario_dict):
    p = _parameters(small_scenario_dict)
    sq = {1: Polygon(np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0]]))}
    sc, why = scenario_from_inputs(p, None, sq, users_topic="/uav1/users")
    assert sc is None and why.startswith("no users") and "/uav1/users" in why and "empty" not in why
    sc, why = scenario_from_inputs(p, np.empty((0, 2)), sq)
    assert sc is None and "the last users message was empty" in why
    sc, why = scenario_from_inputs(p, np.array([[0.0, 1.0]]), {}, regions_topic="/uav1/sensing_regions")
    assert sc is None and why.startswith("no region") and "/uav1/sensing_regions" in why


def test_a_scenario_the_core_refuses_is_a_bad_scenario_naming_the_key(small_scenario_dict):
    p = _parameters(small_scenario_dict)
    p["localization_slots"] = p["num_slots"] + 1
    sq = {1: Polygon(np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0]]))}
    sc, why = scenario_from_inputs(p, np.array([[0.0, 1.0]]), sq)
    assert sc is None and why.startswith("bad scenario") and "localization_slots" in why


def test_the_rule_between_keys_names_localization_slots_and_ignores_missing_keys():
    assert combination_error({"num_slots": 25, "localization_slots": 5}) is None
    assert combination_error({"num_slots": 25}) is None
    err = combination_error({"num_slots": 4, "localization_slots": 5})
    assert err is not None and err.key == "localization_slots" and "<= num_slots (4)" in str(err)


def test_origin_parameters_all_three_make_a_geo_referenced_scenario_and_one_alone_is_refused(small_scenario_dict):
    sq = {1: Polygon(np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0]]))}
    p = _parameters(small_scenario_dict)
    p.update(origin_lat_deg=47.3977, origin_lon_deg=8.5456, origin_alt_m=488.0)
    sc, why = scenario_from_inputs(p, np.array([[0.0, 1.0]]), sq)
    assert why == "" and sc.origin is not None and sc.origin.lat_deg == 47.3977
    p.update(origin_lon_deg=float("nan"), origin_alt_m=float("nan"))
    sc, why = scenario_from_inputs(p, np.array([[0.0, 1.0]]), sq)
    assert sc is None and "origin_lon_deg" in why and "all three" in why
    p.update(origin_lat_deg=float("nan"))
    sc, why = scenario_from_inputs(p, np.array([[0.0, 1.0]]), sq)
    assert why == "" and sc.origin is None


def test_an_origin_parameter_is_nan_or_a_double_in_range():
    from msg_adapters.parameters import origin_parameter_error

    assert origin_parameter_error("origin_lat_deg", float("nan")) is None
    assert origin_parameter_error("origin_lat_deg", 47.4) is None
    assert "origin_lat_deg" in origin_parameter_error("origin_lat_deg", 95.0)
    assert "double" in origin_parameter_error("origin_alt_m", 488)
    assert "origin_lon_deg" in origin_parameter_error("origin_lon_deg", float("inf"))
