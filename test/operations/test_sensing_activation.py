"""The sensing node's activation rule (``operations.sensing_activation``) and a batch of requests
(``operations.sensing_batch``), without ROS."""
from __future__ import annotations

import numpy as np
import pytest

from msg_adapters.parameters import MODEL_KEYS, load_params_file, parameter_defaults, scenario_values
from uav_isac_ros.model.loop import TimedTrajectory
from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.operations.flown import FlownRecord
from uav_isac_ros.operations.sensing_activation import (Activation, ActivationKind, ParameterSource, SensingRegions,
                                                        activate, flown_key, region_in_frame, waits_for_plan)
from uav_isac_ros.operations.sensing_batch import judge_batch
from uav_isac_ros.operations.sensing_poses import SensingPoses
from uav_isac_ros.paths import default_params_path

START_NS = 5_000_000_000


@pytest.fixture(scope="module")
def values():
    return scenario_values(parameter_defaults(load_params_file(default_params_path(), "sensing"), MODEL_KEYS))


def path(n=25, slot_s=4.0, altitude_m=20.0, start_ns=START_NS) -> TimedTrajectory:
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return TimedTrajectory(np.column_stack((100 * np.cos(ang), 100 * np.sin(ang))), altitude_m, start_ns, slot_s,
                           np.zeros(n))


def plan(values, stamp_ns=START_NS, **changes):
    return stamp_ns, {**values, "frame_id": "map", **changes}


def test_without_a_path_or_before_its_plan_parameters_it_waits(values):
    p = path()
    assert activate(None, "map", plan(values), True, values, "map", None).kind == ActivationKind.WAITING
    assert activate(p, "map", None, True, values, "map", None).kind == ActivationKind.WAITING
    assert activate(p, "map", plan(values, START_NS - 1), True, values, "map", None).kind == ActivationKind.WAITING
    assert waits_for_plan(p, None, True) and waits_for_plan(p, plan(values, START_NS - 1), True)
    assert not waits_for_plan(p, plan(values, START_NS + 1), True)  # newer parameters: its Path is on its way
    assert not waits_for_plan(p, None, False) and not waits_for_plan(None, None, True)


def test_a_path_with_the_plan_parameters_of_its_stamp_is_judged_with_them(values):
    got = activate(path(), "map", plan(values, crb_max_m2=2.5), True, dict(values, crb_max_m2=99.0), "odom", None)
    assert got.kind == ActivationKind.ACTIVE and got.active.source == ParameterSource.PLAN
    assert got.active.model.crb_max_m2 == 2.5 and got.active.frame_id == "map"  # the plan's, not the node's


def test_a_path_in_another_frame_than_its_plan_or_disagreeing_with_it_is_dropped(values):
    got = activate(path(), "odom", plan(values), True, values, "odom", None)
    assert got.kind == ActivationKind.DROPPED and "frame_id" in got.why and got.active is None
    got = activate(path(n=20), "map", plan(values), True, values, "map", None)  # the plan says 25 slots
    assert got.kind == ActivationKind.DROPPED and "num_slots" in got.why


def test_with_own_parameters_the_frame_must_be_the_nodes_and_the_paths_values_win(values):
    got = activate(path(altitude_m=30.0), "map", None, False, values, "map", None)
    assert got.kind == ActivationKind.ACTIVE and got.active.source == ParameterSource.OWN
    assert got.active.model.altitude_m == 30.0 and got.differs == ("altitude_m",)
    got = activate(path(), "odom", None, False, values, "map", None)
    assert got.kind == ActivationKind.DROPPED and "use_plan_parameters is false" in got.why
    bad = dict(values, localization_slots=40)  # L > N
    assert activate(path(), "map", None, False, bad, "map", None).kind == ActivationKind.DROPPED


def test_the_same_path_source_and_model_is_unchanged_and_a_new_model_is_active(values):
    p = path()
    first = activate(p, "map", plan(values), True, values, "map", None)
    again = activate(p, "map", plan(values), True, values, "map", first.active)
    assert again == Activation(ActivationKind.UNCHANGED, first.active)
    other = activate(p, "map", None, False, dict(values, crb_max_m2=1.0), "map", first.active)
    assert other.kind == ActivationKind.ACTIVE and other.active.source == ParameterSource.OWN


def test_the_flown_key_is_the_slot_grid_and_the_frame(values):
    a = activate(path(), "map", plan(values), True, values, "map", None).active
    assert flown_key(a) == (START_NS, 4.0, 25, "map")


SQUARE = Polygon(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)))
BIG = Polygon(tuple((50.0 + 20.0 * np.cos(t), 20.0 * np.sin(t)) for t in np.linspace(0, 2 * np.pi, 200, endpoint=False)))


def test_the_region_in_force_is_the_frames_union_in_id_order_kept_with_its_audit_while_unchanged():
    regions = SensingRegions()
    assert regions.set(2, "map", BIG, "map").parts == (BIG,)
    first = regions.set(1, "map", SQUARE, "map")
    assert first.parts == (SQUARE, BIG)
    assert regions.set(9, "odom", SQUARE, "map") is first  # another frame: kept, not used
    regions.keep_audit(first, "audit")
    assert regions.in_force() == (first, "audit") and regions.refresh("map") is first
    assert regions.refresh("odom").parts == (SQUARE,) and regions.in_force()[1] is None  # a new frame: a new audit
    regions.keep_audit(first, "stale")  # no longer in force: not kept
    assert regions.in_force()[1] is None
    assert regions.set(9, "odom", None, "odom") is None and region_in_frame(regions.by_id, "map").parts == (SQUARE, BIG)


def test_a_batch_is_judged_at_the_slot_of_each_request_with_the_flown_positions(values):
    a = activate(path(), "map", plan(values), True, values, "map", None).active
    poses = SensingPoses()
    poses.follow(flown_key(a), lambda: FlownRecord(START_NS, 4.0, 25))
    poses.add(flown_key(a), START_NS + 4_000_000_000, a.trajectory.xy_m[1])  # slot 1 flown exactly
    targets = np.array([[0.0, 0.0], [0.0, 0.0]])
    stamps = np.array([START_NS + 4_500_000_000, 0])  # slot 1; zero: now (slot 2)
    got = judge_batch(False, a, targets, stamps, START_NS + 9_000_000_000, None, poses)
    assert got.verdicts.slot.tolist() == [1, 2] and got.times_ns[1] == START_NS + 9_000_000_000
    assert got.verdicts.flown.tolist() == ["complete", "none"] and got.points_m is targets
    loc = judge_batch(True, a, targets, stamps, START_NS + 9_000_000_000, None, poses, simulate=True,
                      rng=np.random.default_rng(0))
    assert loc.verdicts.slots.shape == (2, a.model.localization_slots)
    moved = np.linalg.norm(loc.points_m - targets, axis=1)
    assert np.all(moved[loc.verdicts.has_estimate] > 0)  # the simulated WLS estimates, not the true points
