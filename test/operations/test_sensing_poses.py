"""The sensing node's flown poses (``operations.sensing_poses``): one record per slot grid, counters, throttled warnings."""
from __future__ import annotations

import numpy as np

from uav_isac_ros.operations.flown import FlownRecord
from uav_isac_ros.operations.sensing_poses import SensingPoses

KEY = (1_000_000_000, 4.0, 25, "map")


def record():
    return FlownRecord(KEY[0], KEY[1], KEY[2])


def test_a_pose_before_any_trajectory_is_ignored_then_recorded_and_looked_up():
    poses = SensingPoses()
    assert poses.add(None, KEY[0], np.array([1.0, 2.0])) is False and poses.counts["ignored"] == 1
    assert poses.follow(KEY, record) is True
    assert poses.add(KEY, KEY[0], np.array([1.0, 2.0])) is True and poses.counts["recorded"] == 1
    got = poses.lookup(KEY, np.array([[0]]))
    assert got.has_pose[0, 0] and np.array_equal(got.xy_m[0, 0], [1.0, 2.0])
    assert not poses.lookup((2, 4.0, 25, "map"), np.array([[0]])).has_pose.any()  # another trajectory: nothing


def test_the_same_key_keeps_the_record_and_another_starts_a_new_one():
    poses = SensingPoses()
    poses.follow(KEY, record)
    poses.add(KEY, KEY[0], np.array([1.0, 2.0]))
    assert poses.follow(KEY, record) is False and poses.lookup(KEY, np.array([[0]])).has_pose.all()
    other = (KEY[0], KEY[1], KEY[2], "odom")
    assert poses.add(other, KEY[0], np.array([1.0, 2.0])) is False  # judged for a trajectory not yet active
    assert poses.follow(other, record) is True and not poses.lookup(other, np.array([[0]])).has_pose.any()


def test_a_dropped_pose_warns_at_once_for_a_new_reason_and_then_once_per_interval():
    poses = SensingPoses(warn_interval_s=1.0)
    assert poses.drop("frame", 10.0) == 1
    assert poses.drop("frame", 10.5) is None
    assert poses.drop("nan", 10.6) == 3  # a new reason: at once
    assert poses.drop("nan", 11.7) == 4  # the interval passed
    assert poses.counts["dropped"] == 4
