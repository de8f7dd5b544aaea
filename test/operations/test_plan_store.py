"""The planner's kept plan (``operations.plan_store``): written atomically, restored proven, refused with a reason."""
from __future__ import annotations

import json

import numpy as np
import pytest

from msg_adapters.parameters import MODEL_KEYS, load_params_file, parameter_defaults
from uav_isac_ros.operations import plan_store as ps
from uav_isac_ros.paths import default_params_path
from uav_isac_ros.planner import plan
from uav_isac_ros.scenario import load_scenario


@pytest.fixture(scope="module")
def paper_plan():
    return plan(load_scenario(default_params_path().parent / "paper.yaml"))


@pytest.fixture
def node_values():
    return parameter_defaults(load_params_file(default_params_path(), "planner"), MODEL_KEYS)


def test_a_kept_plan_comes_back_with_the_same_poses_shares_and_period_start_and_is_proven_again(tmp_path, paper_plan,
                                                                                             node_values):
    start_ns = 1_734_000_000_123_456_789
    path = ps.save_plan(tmp_path, paper_plan, start_ns)
    assert path == tmp_path / ps.PLAN_FILE and not list(tmp_path.glob(".plan-*"))  # no temporary file left
    kept, why = ps.load_plan(tmp_path, node_values)
    assert why == "" and kept.start_ns == start_ns
    np.testing.assert_array_equal(kept.result.xy_m, paper_plan.xy_m)
    np.testing.assert_array_equal(kept.result.schedule, paper_plan.schedule)
    assert kept.result.certificate.proven and kept.result.max_crb_m2 == pytest.approx(paper_plan.max_crb_m2, rel=1e-9)
    assert kept.result.min_throughput_bits_per_hz == pytest.approx(paper_plan.min_throughput_bits_per_hz, rel=1e-12)


def test_no_file_is_said_and_nothing_is_restored(tmp_path, node_values):
    kept, why = ps.load_plan(tmp_path, node_values)
    assert kept is None and str(tmp_path) in why


@pytest.mark.parametrize("damage", ["truncated", "not json", "other format", "bad stamp", "no trajectory"])
def test_a_corrupt_or_partial_file_is_reported_and_ignored(tmp_path, paper_plan, node_values, damage):
    path = ps.save_plan(tmp_path, paper_plan, 5)
    text = path.read_text()
    body = json.loads(text)
    if damage == "truncated":
        path.write_text(text[: len(text) // 2])
    elif damage == "not json":
        path.write_bytes(b"\x00\xff garbage")
    elif damage == "other format":
        body["version"] = 99
        path.write_text(json.dumps(body))
    elif damage == "bad stamp":
        body["period_start_ns"] = "yesterday"
        path.write_text(json.dumps(body))
    else:
        del body["plan"]["trajectory"]["x_m"]
        path.write_text(json.dumps(body))
    kept, why = ps.load_plan(tmp_path, node_values)
    assert kept is None and "ignored" in why and str(path) in why


def test_a_plan_made_with_other_parameters_is_ignored_naming_the_key(tmp_path, paper_plan, node_values):
    ps.save_plan(tmp_path, paper_plan, 5)
    node_values = dict(node_values, crb_max_m2=5.0)
    kept, why = ps.load_plan(tmp_path, node_values)
    assert kept is None and "crb_max_m2" in why and "other parameters" in why


def test_an_edited_trajectory_that_breaks_a_constraint_is_never_restored(tmp_path, paper_plan, node_values):
    path = ps.save_plan(tmp_path, paper_plan, 5)
    body = json.loads(path.read_text())
    body["plan"]["trajectory"]["x_m"][3] += 400.0  # a 400 m jump: speed and Omega fail
    path.write_text(json.dumps(body))
    kept, why = ps.load_plan(tmp_path, node_values)
    assert kept is None and "fails the exact check" in why


def test_the_default_state_dir_follows_ros_home_and_the_node_name():
    assert ps.default_state_dir("/uav1/planner", {"ROS_HOME": "/r"}) == ps.Path("/r/uav_isac_ros/uav1/planner")
    assert ps.default_state_dir("/planner", {"HOME": "/home/u"}) == ps.Path("/home/u/.ros/uav_isac_ros/planner")


def test_the_store_answers_none_restored_or_ignored_typed(tmp_path, paper_plan, node_values):
    store = ps.PlanStore(tmp_path / "state")
    assert store.load(node_values).state == ps.KeptState.NONE and store.load(node_values).plan is None
    path = store.save(paper_plan, 42)
    assert path == tmp_path / "state" / ps.PLAN_FILE  # the folder is made on the first save
    load = store.load(node_values)
    assert load.state == ps.KeptState.RESTORED and load.plan.start_ns == 42
    np.testing.assert_array_equal(load.plan.result.xy_m, paper_plan.xy_m)
    ignored = store.load(dict(node_values, crb_max_m2=5.0))
    assert ignored.state == ps.KeptState.IGNORED and ignored.plan is None and "crb_max_m2" in ignored.why


def test_the_store_never_raises_on_a_kept_plan_it_cannot_read(tmp_path, node_values):
    store = ps.PlanStore(tmp_path)
    (tmp_path / ps.PLAN_FILE).mkdir()  # a folder where the file should be: reading it raises
    load = store.load(node_values)
    assert load.state == ps.KeptState.IGNORED and load.plan is None


def test_a_save_replaces_the_kept_plan_atomically(tmp_path, paper_plan, node_values):
    store = ps.PlanStore(tmp_path)
    store.save(paper_plan, 1)
    store.save(paper_plan, 2)
    assert store.load(node_values).plan.start_ns == 2 and [p.name for p in tmp_path.iterdir()] == [ps.PLAN_FILE]
