"""The commanded trajectory (model/commanded.py): the periodic cubic spline and its proven bounds."""
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.interpolate import CubicSpline

from uav_isac_ros.model.commanded import (CommandedTrajectory, Interpolation, hodograph_middle_matrix,
                                          spline_acceleration_matrix, spline_velocity_matrix)


def _loop(seed: int, n: int, scale_m: float = 100.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale_m, scale_m, size=(n, 2))


@pytest.mark.parametrize("n", [3, 4, 7, 25])
def test_spline_is_scipys_periodic_cubic_spline(n):
    xy, slot = _loop(n, n), 4.0
    ref = CubicSpline(np.arange(n + 1) * slot, np.vstack([xy, xy[:1]]), bc_type="periodic")
    traj = CommandedTrajectory.spline(xy, slot)
    t = np.linspace(-3 * slot, 2 * n * slot, 997)
    p, v, a = traj.state_at(t)
    tm = np.mod(t, n * slot)
    np.testing.assert_allclose(p, ref(tm), atol=1e-9)
    np.testing.assert_allclose(v, ref(tm, 1), atol=1e-9)
    np.testing.assert_allclose(a, ref(tm, 2), atol=1e-9)
    np.testing.assert_allclose(spline_acceleration_matrix(n, slot) @ xy, ref(np.arange(n) * slot, 2), atol=1e-9)
    np.testing.assert_allclose(spline_velocity_matrix(n, slot) @ xy, ref(np.arange(n) * slot, 1), atol=1e-9)
    np.testing.assert_allclose(hodograph_middle_matrix(n, slot) @ xy, traj.velocity_control_points_mps[:, 1], atol=1e-9)


def test_spline_passes_through_the_poses_and_is_continuous_across_the_closure():
    xy, slot = _loop(1, 9), 2.5
    traj = CommandedTrajectory.spline(xy, slot)
    p, _, _ = traj.state_at(np.arange(9) * slot)
    np.testing.assert_allclose(p, xy, atol=1e-9)
    before = traj.state_at(9 * slot - 1e-9)
    after = traj.state_at(9 * slot)
    for b, c in zip(before, after):
        np.testing.assert_allclose(b, c, atol=1e-5)


def test_linear_is_the_seeds_interpolation():
    xy, slot = _loop(2, 5), 4.0
    traj = CommandedTrajectory.from_poses(xy, slot, "linear")
    assert traj.interpolation is Interpolation.LINEAR
    p, v, a = traj.state_at(np.array([1.0, 5.0]))
    np.testing.assert_allclose(p[0], xy[0] + 0.25 * (xy[1] - xy[0]))
    np.testing.assert_allclose(v[1], (xy[2] - xy[1]) / slot)
    assert np.all(a == 0.0)
    np.testing.assert_allclose(traj.speed_bound_mps, np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1) / slot * (1 + 1e-9))
    assert np.all(np.isinf(traj.acceleration_bound_mps2))


def test_too_few_poses_is_refused_naming_the_key():
    with pytest.raises(ValueError, match="num_slots"):
        CommandedTrajectory.spline(np.zeros((2, 2)), 1.0)


def _exact_segment_extrema(xy, v, slot, n, samples=64):
    """Max |p'|^2 and |p''|^2 on segment n by exact rational evaluation of the Hermite cubic at samples."""
    d = [Fraction(float(xy[(n + 1) % len(xy)][i])) - Fraction(float(xy[n][i])) for i in range(2)]
    v0 = [Fraction(float(v[n][i])) for i in range(2)]
    v1 = [Fraction(float(v[(n + 1) % len(xy)][i])) for i in range(2)]
    h = Fraction(float(slot))
    a0 = [6 * d[i] / h**2 - (4 * v0[i] + 2 * v1[i]) / h for i in range(2)]
    a1 = [-6 * d[i] / h**2 + (2 * v0[i] + 4 * v1[i]) / h for i in range(2)]
    best_v2 = best_a2 = Fraction(0)
    for k in range(samples + 1):
        s = h * k / samples
        vel = [v0[i] + a0[i] * s + (a1[i] - a0[i]) / h * s * s / 2 for i in range(2)]
        acc = [a0[i] + (a1[i] - a0[i]) / h * s for i in range(2)]
        best_v2 = max(best_v2, vel[0] ** 2 + vel[1] ** 2)
        best_a2 = max(best_a2, acc[0] ** 2 + acc[1] ** 2)
    return best_v2, best_a2


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 12), seed=st.integers(0, 2**31 - 1), slot=st.floats(0.2, 20.0),
       scale=st.floats(1.0, 500.0))
def test_bounds_hold_against_dense_sampling_and_exact_arithmetic(n, seed, slot, scale):
    xy = _loop(seed, n, scale)
    traj = CommandedTrajectory.spline(xy, slot)
    t = np.linspace(0.0, traj.period_s, 40 * n + 1)
    _, v, a = traj.state_at(t)
    seg, _ = traj.segment_at(t)
    assert np.all(np.linalg.norm(v, axis=1) <= traj.speed_bound_mps[seg])
    assert np.all(np.linalg.norm(a, axis=1) <= traj.acceleration_bound_mps2[seg])
    for m in range(n):
        v2, a2 = _exact_segment_extrema(xy, traj.pose_velocities_mps, slot, m)
        assert v2 <= Fraction(float(traj.speed_bound_mps[m])) ** 2
        assert a2 <= Fraction(float(traj.acceleration_bound_mps2[m])) ** 2
    # the acceleration bound is attained (p'' is linear on a segment): it is tight up to the safety factor
    ends = np.linalg.norm(traj.state_at(np.arange(n) * slot)[2], axis=1)
    assert np.max(traj.acceleration_bound_mps2) <= np.max(ends) * (1 + 1e-6) + 1e-12


def test_loop_in_nanoseconds_commands_the_same_trajectory():
    from uav_isac_ros.model.loop import NS_PER_S, Loop
    xy, slot = _loop(5, 6), 4.0
    start = 1_700_000_000 * NS_PER_S
    loop = Loop(xy, start, slot, Interpolation.CUBIC_SPLINE)
    t_ns = start + np.array([0, 3_000_000_000, 27_500_000_000, -1_000_000_000])
    p, v, a = loop.state_at(t_ns)
    ref = CommandedTrajectory.spline(xy, slot).state_at(np.array([0.0, 3.0, 3.5, 23.0]))
    for x, y in zip((p, v, a), ref):
        np.testing.assert_allclose(x, y, atol=1e-9)
    np.testing.assert_allclose(loop.position_at(t_ns), p)
    lin = Loop(xy, start, slot)
    np.testing.assert_allclose(lin.state_at(t_ns)[0], lin.position_at(t_ns), atol=1e-9)
