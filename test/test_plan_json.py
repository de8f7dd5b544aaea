"""PLAN.json (``uav_isac_ros.plan_json``): the writer and the readers agree; every reader error names its field."""
from __future__ import annotations

import json

import numpy as np
import pytest

from uav_isac_ros import plan_json as pj
from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.plan_json import PlanFileError, PlanTrajectory
from uav_isac_ros.planner.restore import result_from_plan_json
from uav_isac_ros.scenario import Scenario


@pytest.fixture
def scenario(small_scenario_dict):
    return Scenario.from_dict(small_scenario_dict)


def _document(sc: Scenario, seed: int = 0) -> tuple[dict, dict]:
    """A PLAN.json as the writer writes it (made-up but well-formed values) and the values it was made of."""
    rng = np.random.default_rng(seed)
    n, k = sc.num_slots, sc.num_users
    shares = rng.random((n, k))
    values = dict(xy=rng.normal(size=(n, 2)) * 10.0, schedule=shares / shares.sum(axis=1, keepdims=True),
                  reference=rng.normal(size=(4, 2)))
    doc = pj.plan_document(
        status="converged", reason="", method="scp", scenario=sc,
        trajectory=PlanTrajectory(values["xy"], sc.altitude_m, sc.period_s / n), schedule=values["schedule"],
        throughput_bits_per_hz=rng.random(k), min_throughput_bits_per_hz=0.5, max_crb_m2=1.0,
        per_slot_max_crb_m2=rng.random(n), certificate={"proven": True}, min_echo_snr_db=12.0,
        reference_targets_m=values["reference"], iterations=[{"iteration": 1}], start="warm", elapsed_s=2.5)
    return json.loads(json.dumps(doc, allow_nan=False)), values  # through JSON text, as a file holds it


def test_writer_then_reader_round_trip(scenario):
    doc, v = _document(scenario)
    kept = pj.read_plan(doc)
    assert kept.scenario == scenario and kept.status == "converged" and kept.method == "scp"
    assert kept.start == "warm" and kept.elapsed_s == 2.5 and kept.reason == ""
    np.testing.assert_array_equal(kept.trajectory.xy_m, v["xy"])  # float -> JSON -> float is exact
    np.testing.assert_array_equal(kept.schedule, v["schedule"])
    np.testing.assert_array_equal(kept.reference_targets_m, v["reference"])
    assert kept.trajectory.altitude_m == scenario.altitude_m and kept.trajectory.slot_s == scenario.period_s / scenario.num_slots
    # without a scenario the file's own altitude and slot length are read (as an export does)
    alone = pj.read_trajectory(doc)
    np.testing.assert_array_equal(alone.xy_m, v["xy"])
    assert (alone.altitude_m, alone.slot_s) == (kept.trajectory.altitude_m, kept.trajectory.slot_s)
    assert list(doc) == ["status", "reason", "method", "scenario", "trajectory", "schedule", "throughput_bits_per_hz",
                         "min_throughput_bits_per_hz", "max_crb_m2", "per_slot_max_crb_m2", "certificate", "min_echo_snr_db",
                         "reference_targets_m", "iterations", "feasibility_iterations", "continuation_iterations", "start",
                         "elapsed_s"]


def test_a_plan_without_trajectory_has_status_and_reason_only(scenario):
    assert pj.plan_document(status="infeasible", reason="CRB limit", scenario=scenario) == {
        "status": "infeasible", "reason": "CRB limit"}


def test_an_origin_is_written_and_read_back(small_scenario_dict):
    sc = Scenario.from_dict(dict(small_scenario_dict, origin_lat_deg=47.0, origin_lon_deg=8.0, origin_alt_m=400.0))
    doc, _ = _document(sc)
    assert pj.read_origin(doc) == Origin(47.0, 8.0, 400.0) == pj.read_scenario(doc).origin
    assert pj.read_origin({}) is None


def test_the_planners_result_round_trips_through_the_restore_reader(scenario):
    """A real plan's PLAN.json (the writer of planner/result.py) read back: the same trajectory, shares and F."""
    from uav_isac_ros.planner import plan

    res = plan(scenario.with_updates(max_iterations=2), method="scp")
    assert res.feasible
    back = result_from_plan_json(json.loads(json.dumps(res.to_json_dict())))
    np.testing.assert_array_equal(back.xy_m, res.xy_m)
    np.testing.assert_array_equal(back.schedule, res.schedule)
    np.testing.assert_array_equal(back.reference_targets_m, res.reference_targets_m)
    assert back.status == res.status and back.method == res.method and back.start == res.start
    assert back.to_json_dict()["trajectory"] == res.to_json_dict()["trajectory"]


def _broken(doc: dict, path: str, value) -> dict:
    """A copy of ``doc`` with the dotted ``path`` set to ``value`` (deleted when ``value`` is ``...``)."""
    out = json.loads(json.dumps(doc))
    node = out
    *parents, last = path.split(".")
    for part in parents:
        node = node[part]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return out


@pytest.mark.parametrize("path, value, field", [
    ("trajectory.x_m", ..., "trajectory.x_m"),
    ("trajectory.y_m", "no", "trajectory.y_m"),
    ("trajectory.y_m", [0.0] * 3, "trajectory.y_m"),
    ("trajectory.x_m", [0.0] * 9 + [True], "trajectory.x_m[9]"),
    ("trajectory.altitude_m", 12345.0, "trajectory.altitude_m"),
    ("trajectory.slot_s", "4", "trajectory.slot_s"),
    ("trajectory", [1, 2], "trajectory"),
    ("trajectory", ..., "status"),
    ("scenario", ..., "scenario"),
    ("scenario.num_slots", 2, "scenario.num_slots"),
    ("scenario.crb_max_m2", ..., "scenario.crb_max_m2"),
    ("schedule", ..., "schedule"),
    ("schedule", [[0.5, 0.5]], "schedule"),
    ("schedule", [["a", 1.0]] * 10, "schedule"),
    ("reference_targets_m", [[0.0, 1.0, 2.0]], "reference_targets_m"),
])
def test_each_plan_reader_error_names_the_field(scenario, path, value, field):
    doc, _ = _document(scenario)
    with pytest.raises(PlanFileError) as info:
        pj.read_plan(_broken(doc, path, value))
    assert info.value.field == field and str(info.value).startswith(field + ": ")
    assert isinstance(info.value, ValueError)


def test_shares_that_do_not_sum_to_one_are_refused_naming_schedule(scenario):
    doc, v = _document(scenario)
    bad = v["schedule"].copy()
    bad[3] *= 2.0
    with pytest.raises(PlanFileError) as info:
        pj.read_plan(dict(doc, schedule=bad.tolist()))
    assert info.value.field == "schedule"


@pytest.mark.parametrize("body, field", [
    ({"x_m": [0.0] * 10}, "y_m"),
    ({"x_m": [0.0, 1.0, 2.0], "y_m": [0.0, 1.0, 2.0]}, "x_m"),  # 3 poses, the scenario has 10
    ({"x_m": [0.0] * 10, "y_m": [0.0] * 9 + [float("nan")]}, "y_m[9]"),
    ({"status": "infeasible", "reason": "CRB limit"}, "status"),
    ({}, "trajectory"),
])
def test_a_bare_trajectory_file_is_read_against_its_scenario(scenario, body, field):
    assert scenario.num_slots == 10
    with pytest.raises(PlanFileError) as info:
        pj.read_trajectory(body, scenario, bare=True)
    assert info.value.field == field
    xy = pj.read_trajectory({"x_m": list(range(10)), "y_m": [0.0] * 10}, scenario, bare=True).xy_m
    assert xy.shape == (10, 2) and xy[:, 0].tolist() == list(range(10))


@pytest.mark.parametrize("change, field", [
    ({"altitude_m": ...}, "trajectory.altitude_m"),
    ({"slot_s": 0.0}, "trajectory.slot_s"),
    ({"x_m": [0.0, 1.0], "y_m": [0.0, 1.0]}, "trajectory.x_m"),
    ({"y_m": [0.0] * 11}, "trajectory.x_m"),
])
def test_without_a_scenario_the_trajectory_says_its_own_timing(scenario, change, field):
    doc, _ = _document(scenario)
    traj = dict(doc["trajectory"])
    for k, v in change.items():
        if v is ...:
            del traj[k]
        else:
            traj[k] = v
    with pytest.raises(PlanFileError) as info:
        pj.read_trajectory({"trajectory": traj})
    assert info.value.field == field


def test_origin_errors_name_the_field():
    with pytest.raises(PlanFileError) as info:
        pj.read_origin({"origin": {"lat_deg": 47.0, "lon_deg": "8", "alt_m": 0.0}})
    assert info.value.field == "origin.lon_deg"
    with pytest.raises(PlanFileError) as info:
        pj.read_origin({"origin": {"lat_deg": 95.0, "lon_deg": 8.0, "alt_m": 0.0}})
    assert info.value.field == "origin"


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(PlanFileError) as info:
        pj.load_document(tmp_path / "missing.json")
    assert info.value.field == "PLAN.json" and "missing.json" in info.value.problem
    for text in ("{not json", "[1, 2, 3]"):
        (tmp_path / "bad.json").write_text(text)
        with pytest.raises(PlanFileError) as info:
            pj.load_document(tmp_path / "bad.json", field="<file>")
        assert info.value.field == "<file>" and "bad.json" in info.value.problem
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(PlanFileError) as info:
        pj.load_document(tmp_path / "bin.json")
    assert info.value.field == "PLAN.json"
    (tmp_path / "ok.json").write_text('{"status": "infeasible"}')
    assert pj.load_document(tmp_path / "ok.json") == {"status": "infeasible"}


def test_the_restore_reader_refuses_a_plan_without_trajectory_naming_status(scenario):
    with pytest.raises(PlanFileError) as info:
        result_from_plan_json({"status": "infeasible", "reason": "CRB limit"})
    assert info.value.field == "status"
    with pytest.raises(PlanFileError) as info:
        result_from_plan_json([1, 2])
    assert info.value.field == "PLAN.json"


def test_the_restore_reader_judges_the_trajectory_again_naming_it(scenario):
    doc, _ = _document(scenario)  # made-up poses: far faster than the speed limit
    with pytest.raises(PlanFileError) as info:
        result_from_plan_json(doc)
    assert info.value.field == "trajectory" and "exact check" in info.value.problem
