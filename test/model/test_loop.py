"""The commanded position of a periodic trajectory and the warm start of a switch (``loop.py``)."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model.loop import Loop, headings_rad

SQUARE = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]])
S = 1_000_000_000


def test_poses_at_their_stamps_and_linear_between():
    loop = Loop(SQUARE, 7 * S, 4.0)
    for n in range(4):
        np.testing.assert_allclose(loop.position_at(7 * S + n * 4 * S), SQUARE[n], atol=1e-12)
    np.testing.assert_allclose(loop.position_at(7 * S + 1 * S), [10.0, 0.0])  # a quarter of the way to pose 1
    np.testing.assert_allclose(loop.position_at(7 * S + 14 * S), [0.0, 20.0])  # half way from pose 3 back to pose 0
    assert loop.position_at(np.array([7 * S, 9 * S])).shape == (2, 2)


def test_the_loop_is_cyclic_before_and_after_its_period():
    loop = Loop(SQUARE, 100 * S, 4.0)
    for t in (100 * S + 5 * S, 100 * S + 5 * S + 16 * S, 100 * S + 5 * S - 16 * S, 100 * S + 5 * S + 160 * S):
        np.testing.assert_allclose(loop.position_at(t), [40.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(loop.position_at(100 * S - S), [0.0, 10.0], atol=1e-9)  # before start: end of the loop


def test_heading_is_the_segment_flown():
    loop = Loop(SQUARE, 0, 4.0)
    assert loop.heading_at(1 * S) == pytest.approx(0.0)
    assert loop.heading_at(5 * S) == pytest.approx(np.pi / 2)
    assert loop.heading_at(15 * S) == pytest.approx(-np.pi / 2)
    still = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(headings_rad(still)[:3], [0.0, 0.0, 0.75 * np.pi])  # pose 1 stays: keeps pose 0's heading


def test_resampled_at_a_pose_time_is_the_old_poses_shifted():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-50, 50, size=(9, 2))
    loop = Loop(xy, 3 * S, 4.0)
    np.testing.assert_allclose(loop.resampled(3 * S + 2 * 4 * S, 9, 4.0), np.roll(xy, -2, axis=0), atol=1e-9)
    assert loop.next_pose_time(3 * S + 5 * S) == 3 * S + 8 * S and loop.next_pose_time(3 * S) == 3 * S


def test_resampled_between_poses_keeps_the_speed_limit_and_the_hull():
    """Samples one slot apart are chords of the loop over one slot: never longer than a step of it."""
    rng = np.random.default_rng(1)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 12))
    xy = np.column_stack((60 * np.cos(ang), 60 * np.sin(ang)))
    loop = Loop(xy, 0, 4.0)
    step = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1).max()
    for t0 in rng.integers(0, 48 * S, size=20):
        w = loop.resampled(int(t0), 12, 4.0)
        np.testing.assert_allclose(w[0], loop.position_at(int(t0)))
        assert np.linalg.norm(np.roll(w, -1, axis=0) - w, axis=1).max() <= step + 1e-9
        assert np.all(np.linalg.norm(w, axis=1) <= 60.0 + 1e-9)  # inside the circle through the poses
