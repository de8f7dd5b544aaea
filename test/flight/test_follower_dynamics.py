"""The simulated vehicle (``uav_isac_ros.flight.follower_dynamics``): the second-order response against its
closed form, the lag it has without feed-forward, the acceleration limit, vectorization and the noise."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_isac_ros.flight import follower_dynamics as fd


def run(reference, feedforward, seconds, dt, bandwidth_hz, a_max, q0=(0.0, 0.0), v0=(0.0, 0.0)):
    """Positions (K, 2) and times (K,) of one vehicle following reference(t) with feed-forward(t) (or None)."""
    q, v = np.array(q0, float), np.array(v0, float)
    out, times = [], []
    for k in range(int(round(seconds / dt))):
        t = k * dt
        ff = None if feedforward is None else feedforward(t)
        q, v = fd.step(q, v, reference(t), ff, dt, bandwidth_hz, a_max)
        out.append(q)
        times.append(t + dt)
    return np.array(out), np.array(times)


def test_a_step_is_the_critically_damped_response_without_overshoot():
    bw = 1.0
    w = 2 * math.pi * bw
    q, t = run(lambda t: np.array([1.0, 0.0]), None, 3.0, 0.05, bw, 1e9)
    closed = 1.0 - (1.0 + w * t) * np.exp(-w * t)
    np.testing.assert_allclose(q[:, 0], closed, atol=0.01)
    assert np.all(np.diff(q[:, 0]) >= -1e-12) and q[:, 0].max() <= 1.0 + 1e-9  # critically damped: no overshoot
    assert np.all(q[:, 1] == 0.0)


def test_without_feedforward_a_ramp_is_followed_two_speeds_over_omega_behind():
    speed, bw = 8.0, 0.5
    q, t = run(lambda t: np.array([speed * t, 0.0]), None, 10.0, 0.05, bw, 1e9)
    # the reference is held over each step (a staircase half a step behind the ramp on average): 2 v / omega + v dt / 2
    lag = speed * t[-1] - q[-1, 0]
    assert lag == pytest.approx(fd.steady_lag_m(speed, bw) + speed * 0.05 / 2, rel=0.005)


def test_with_feedforward_a_ramp_is_followed_without_lag():
    speed, bw = 8.0, 0.5
    q, t = run(lambda t: np.array([speed * t, 0.0]), lambda t: np.array([speed, 0.0]), 10.0, 0.05, bw, 1e9,
               v0=(speed, 0.0))
    np.testing.assert_allclose(q[:, 0], speed * t, atol=1e-9)


def test_the_response_does_not_depend_on_the_step_length():
    ref = lambda t: np.array([10.0 * math.sin(0.3 * t), 5.0])  # noqa: E731
    coarse, _ = run(ref, None, 5.0, 0.1, 2.0, 5.0)
    fine, _ = run(ref, None, 5.0, 0.01, 2.0, 5.0)
    # the reference is held per step, so the two differ by the hold only (about half a step of its motion)
    np.testing.assert_allclose(coarse[-1], fine[-1], atol=0.2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=8, max_size=8), st.floats(0.1, 3.0), st.floats(0.5, 10.0),
       st.floats(0.005, 0.2))
def test_the_velocity_never_changes_faster_than_the_acceleration_limit(values, bw, a_max, dt):
    q, v, r, ff = (np.array(values[i:i + 2]) for i in range(0, 8, 2))
    _, v_new = fd.step(q, v, r, ff, dt, bw, a_max)
    assert np.linalg.norm(v_new - v) <= a_max * dt * (1 + 1e-9)


def test_many_vehicles_step_at_once_as_each_alone():
    rng = np.random.default_rng(3)
    q, v, r, ff = (rng.normal(0, 10, (4, 2)) for _ in range(4))
    bw = np.array([0.5, 1.0, 2.0, 1.0])
    a_max = np.array([5.0, 5.0, 2.0, 100.0])
    q_all, v_all = fd.step(q, v, r, ff, 0.05, bw, a_max)
    for i in range(4):
        # each alone takes the sub-steps of its own bandwidth: equal within the integration error
        q_i, v_i = fd.step(q[i], v[i], r[i], ff[i], 0.05, bw[i], a_max[i])
        np.testing.assert_allclose(q_all[i], q_i, atol=1e-3)
        np.testing.assert_allclose(v_all[i], v_i, atol=2e-2)


def test_the_noise_is_seeded_gaussian_and_zero_noise_is_exact():
    q = np.zeros((20000, 2))
    a = fd.observe(q, 0.5, np.random.default_rng(7))
    b = fd.observe(q, 0.5, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert a.std(axis=0) == pytest.approx([0.5, 0.5], rel=0.03) and np.abs(a.mean(axis=0)).max() < 0.02
    np.testing.assert_array_equal(fd.observe(q[:3] + 1.0, 0.0, np.random.default_rng(7)), q[:3] + 1.0)


def test_a_simulated_vehicle_starts_at_rest_on_its_first_reference():
    veh = fd.SimulatedVehicle(bandwidth_hz=1.0, max_acceleration_mps2=5.0)
    assert not veh.started
    pose = veh.advance([3.0, 4.0], None, 0.05)
    np.testing.assert_array_equal(pose, [3.0, 4.0])
    np.testing.assert_array_equal(veh.velocity_mps, [0.0, 0.0])
    same = [fd.SimulatedVehicle(1.0, 5.0, noise_std_m=0.5, random_seed=11).advance([0.0, 0.0], None, 0.05)
            for _ in range(2)]
    np.testing.assert_array_equal(same[0], same[1])


@pytest.mark.parametrize("kwargs, name", [({"bandwidth_hz": 0.0}, "bandwidth_hz"),
                                          ({"max_acceleration_mps2": -1.0}, "max_acceleration_mps2"),
                                          ({"noise_std_m": float("nan")}, "noise_std_m")])
def test_bad_parameters_are_refused_naming_them(kwargs, name):
    args = {"bandwidth_hz": 1.0, "max_acceleration_mps2": 5.0, "noise_std_m": 0.0, **kwargs}
    with pytest.raises(ValueError, match=name):
        fd.SimulatedVehicle(**args)


def test_a_bad_step_length_is_refused():
    with pytest.raises(ValueError, match="dt_s"):
        fd.step(np.zeros(2), np.zeros(2), np.ones(2), None, 0.0, 1.0, 5.0)
