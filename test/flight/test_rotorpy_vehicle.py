"""The RotorPy vehicle (``uav_isac_ros.flight.rotorpy_vehicle``): hover, a setpoint step, the tilt limit, wind,
reproducibility, parameter checks. Short flights (a few seconds of simulated time each)."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from uav_isac_ros.flight import rotorpy_vehicle as rv  # noqa: E402

ALT_M = 20.0


def fly(vehicle: rv.RotorPyVehicle, setpoint: rv.VehicleSetpoint, seconds: float, dt_s: float = 0.01):
    """States every dt_s for ``seconds``."""
    return [vehicle.step(setpoint, dt_s) for _ in range(int(round(seconds / dt_s)))]


def hold(xy, alt=ALT_M) -> rv.VehicleSetpoint:
    return rv.VehicleSetpoint.horizontal(xy, (0.0, 0.0), (0.0, 0.0), alt)


def test_hover_stays_put():
    v = rv.RotorPyVehicle(initial_position_m=(3.0, -2.0, ALT_M))
    states = fly(v, hold((3.0, -2.0)), 3.0)
    drift = max(float(np.linalg.norm(s.position_m - [3.0, -2.0, ALT_M])) for s in states)
    assert drift < 0.01
    assert max(s.tilt_rad for s in states) < math.radians(0.5)


def test_a_step_in_setpoint_converges_and_holds_the_altitude():
    v = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M))
    states = fly(v, hold((5.0, 0.0)), 6.0)
    end = states[-1]
    assert np.linalg.norm(end.position_m[:2] - [5.0, 0.0]) < 0.05
    assert end.speed_mps < 0.05
    assert max(abs(s.position_m[2] - ALT_M) for s in states) < 0.5


def test_the_tilt_limit_holds_on_a_large_step():
    for tilt_max_deg in (20.0, 45.0):
        v = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M), tilt_max_deg=tilt_max_deg)
        states = fly(v, hold((60.0, 0.0)), 2.0)
        flown = max(s.tilt_rad for s in states)
        assert math.degrees(flown) > tilt_max_deg - 1.0  # the limit binds ...
        assert math.degrees(flown) <= tilt_max_deg + 0.5  # ... and holds (the attitude loop barely overshoots)
    unlimited = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M), tilt_max_deg=89.0)
    assert math.degrees(max(s.tilt_rad for s in fly(unlimited, hold((60.0, 0.0)), 1.0))) > 50.0


def test_limit_tilt_keeps_the_vertical_force_and_the_direction():
    f = np.array([[3.0, 4.0, 5.0], [0.1, 0.0, 5.0], [1.0, 0.0, -2.0]])
    out = rv.limit_tilt(f, math.radians(45.0), 0.5)
    np.testing.assert_allclose(out[0], [3.0, 4.0, 5.0])  # exactly 45 degrees: unchanged
    np.testing.assert_allclose(out[1], f[1])
    assert out[2, 2] == 0.5 and math.isclose(math.hypot(out[2, 0], out[2, 1]), 0.5)
    out30 = rv.limit_tilt(f[:1], math.radians(30.0), 0.5)[0]
    assert math.isclose(math.degrees(math.atan2(math.hypot(out30[0], out30[1]), out30[2])), 30.0)
    assert math.isclose(out30[1] / out30[0], 4.0 / 3.0)


def test_wind_is_felt_as_a_steady_downwind_offset():
    """No integral action in RotorPy's SE(3) controller: a steady wind leaves a steady offset downwind."""
    calm = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M))
    windy = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M), wind_mps=(5.0, 0.0))
    end_calm = fly(calm, hold((0.0, 0.0)), 6.0)[-1]
    windy_states = fly(windy, hold((0.0, 0.0)), 6.0)
    end = windy_states[-1]
    assert np.linalg.norm(end_calm.position_m[:2]) < 1e-3
    assert end.position_m[0] > 0.01  # blown downwind (+x)
    assert abs(end.position_m[1]) < 0.2 * end.position_m[0]
    assert abs(windy_states[-1].position_m[0] - windy_states[-100].position_m[0]) < 0.01  # steady: settled
    assert end.speed_mps < 0.05


def test_a_flight_is_reproducible_bit_for_bit():
    def flight():
        v = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M), wind_mps=(2.0, -1.0))
        sp = rv.VehicleSetpoint.horizontal((4.0, 3.0), (1.0, 0.5), (0.2, 0.0), ALT_M, yaw_rad=0.3)
        return np.array([np.r_[s.position_m, s.velocity_mps, s.quaternion_xyzw] for s in fly(v, sp, 1.0)])
    np.testing.assert_array_equal(flight(), flight())


def circle_errors_m(feed_forward: bool, seconds: float = 8.0) -> np.ndarray:
    """Errors flying a 20 m circle at 5 m/s, with or without the velocity + acceleration feed-forward."""
    radius, omega = 20.0, 0.25
    v = rv.RotorPyVehicle(initial_position_m=(radius, 0.0, ALT_M), initial_velocity_mps=(0.0, radius * omega, 0.0))
    errors = []
    for k in range(int(round(seconds / 0.01))):
        t = k * 0.01
        c, s = math.cos(omega * t), math.sin(omega * t)
        vel = (-radius * omega * s, radius * omega * c) if feed_forward else (0.0, 0.0)
        acc = (-radius * omega**2 * c, -radius * omega**2 * s) if feed_forward else (0.0, 0.0)
        st = v.step(rv.VehicleSetpoint.horizontal((radius * c, radius * s), vel, acc, ALT_M), 0.01)
        errors.append(np.hypot(st.position_m[0] - radius * math.cos(omega * (t + 0.01)),
                               st.position_m[1] - radius * math.sin(omega * (t + 0.01))))
    return np.array(errors)


def test_feed_forward_flies_a_moving_setpoint_with_a_small_error_and_position_only_lags():
    """Drag on and no integral action: with feed-forward a 5 m/s circle is flown within 0.5 m (the drag's
    offset); position only lags by metres (about K_d/K_p * speed)."""
    assert circle_errors_m(True).max() < 0.5
    assert circle_errors_m(False)[-100:].min() > 1.5


def test_step_carries_a_remainder_of_a_control_period():
    a = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M))
    b = rv.RotorPyVehicle(initial_position_m=(0.0, 0.0, ALT_M))
    sp = hold((1.0, 0.0))
    for _ in range(20):
        a.step(sp, 0.005)
    b.step(sp, 0.1)
    assert math.isclose(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.state.position_m, b.state.position_m)


@pytest.mark.parametrize("kwargs", [{"airframe": "nope"}, {"wind_mps": [1.0]}, {"wind_mps": [math.nan, 0.0]},
                                    {"tilt_max_deg": 0.0}, {"tilt_max_deg": 90.0}, {"control_rate_hz": 0.0}])
def test_parameters_out_of_range_are_refused(kwargs):
    with pytest.raises(ValueError):
        rv.RotorPyVehicle(**kwargs)


def test_every_airframe_preset_loads_and_hovers():
    for name in rv.AIRFRAMES:
        v = rv.RotorPyVehicle(airframe=name, initial_position_m=(0.0, 0.0, ALT_M))
        end = fly(v, hold((0.0, 0.0)), 0.5)[-1]
        assert np.linalg.norm(end.position_m - [0.0, 0.0, ALT_M]) < 0.05, name


def test_a_setpoint_moves_on_at_constant_acceleration_and_holds_without_feed_forward():
    sp = rv.VehicleSetpoint.horizontal((1.0, 2.0), (3.0, -1.0), (0.5, 0.25), ALT_M, 0.7)
    moved = sp.moved_on(2.0)
    np.testing.assert_allclose(moved.position_m, [1.0 + 6.0 + 1.0, 2.0 - 2.0 + 0.5, ALT_M])
    np.testing.assert_allclose(moved.velocity_mps, [4.0, -0.5, 0.0])
    np.testing.assert_array_equal(moved.acceleration_mps2, sp.acceleration_mps2)
    assert moved.yaw_rad == 0.7
    np.testing.assert_array_equal(sp.moved_on(-1.0).position_m, sp.position_m)  # a stamp from the future: as is
    held = sp.held()
    np.testing.assert_array_equal(held.position_m, sp.position_m)
    assert not held.velocity_mps.any() and not held.acceleration_mps2.any()


# -- the integrator: fixed-step RK4 on RotorPy's own dynamics against RotorPy's solve_ivp ------------------------

def test_the_state_derivative_is_rotorpys_at_random_states():
    """``StateDerivative`` is ``Multirotor._s_dot_fn`` (every preset, aero on and off, random states including a
    slightly non-unit quaternion as RK4's stages see it)."""
    rng = np.random.default_rng(7)
    for name in rv.AIRFRAMES:
        for aero in (True, False):
            multirotor = rv.RotorPyVehicle(airframe=name, aero=aero)._vehicle
            derivative = rv.StateDerivative(multirotor)
            n = multirotor.num_rotors
            for _ in range(50):
                q = rng.normal(size=4)
                s = np.concatenate([rng.normal(size=3) * 10, rng.normal(size=3) * 8,
                                    q / np.linalg.norm(q) * (1.0 + 1e-3 * rng.normal()), rng.normal(size=3) * 3,
                                    rng.normal(size=3) * 5,
                                    rng.uniform(multirotor.rotor_speed_min, multirotor.rotor_speed_max, n)])
                cmd = rng.uniform(multirotor.rotor_speed_min, multirotor.rotor_speed_max, n)
                expected = multirotor._s_dot_fn(0.0, s.copy(), cmd)
                np.testing.assert_allclose(derivative(s, cmd), expected, rtol=1e-11, atol=1e-11 * np.abs(expected).max())


def commanded_flight(integrator: str, airframe: str = "hummingbird", seconds: float = 5.0, wind=(5.0, 0.0),
                     solve_ivp_kwargs=None) -> np.ndarray:
    """Positions every 10 ms flying a 30 m circle at 9 m/s (position, velocity, acceleration feed-forward) with an
    8 m step of the setpoint at 2 s (the tilt limit binds), in wind."""
    radius, omega = 30.0, 0.3
    v = rv.RotorPyVehicle(airframe=airframe, wind_mps=wind, initial_position_m=(radius, 0.0, ALT_M),
                          initial_velocity_mps=(0.0, radius * omega, 0.0), integrator=integrator)
    if solve_ivp_kwargs is not None:
        v._vehicle.integrator_kwargs = dict(solve_ivp_kwargs)
    out = []
    for k in range(int(round(seconds / 0.01))):
        t = k * 0.01
        c, s = math.cos(omega * t), math.sin(omega * t)
        sp = rv.VehicleSetpoint.horizontal((radius * c + (8.0 if t > 2.0 else 0.0), radius * s),
                                           (-radius * omega * s, radius * omega * c),
                                           (-radius * omega**2 * c, -radius * omega**2 * s), ALT_M)
        out.append(v.step(sp, 0.01).position_m)
    return np.array(out)


TIGHT_RK45 = {"method": "RK45", "rtol": 1e-10, "atol": 1e-10}


def test_rk4_flies_the_same_flight_as_solve_ivp():
    """The Hummingbird (tau_m 5 ms: two RK4 substeps of 5 ms per 10 ms period) flies the same commanded 5 s within
    1 mm of RotorPy's own solve_ivp at tight tolerances, and of the RK23 it used before (measured 3.8e-4 m and
    4e-4 m); the other presets for 1.5 s likewise."""
    rk4 = commanded_flight("rk4")
    assert np.abs(rk4 - commanded_flight("solve_ivp", solve_ivp_kwargs=TIGHT_RK45)).max() < 1e-3
    assert np.abs(rk4 - commanded_flight("solve_ivp")).max() < 1e-3
    assert np.linalg.norm(np.diff(rk4, axis=0), axis=1).sum() > 30.0  # it flew (not a hover any integrator gets right)
    for name in ("crazyflie", "crazyflie_brushless", "px4_sih_quadx"):
        diff = np.abs(commanded_flight("rk4", name, 1.5) - commanded_flight("solve_ivp", name, 1.5, solve_ivp_kwargs=TIGHT_RK45))
        assert diff.max() < 1e-3, name


def test_rk4_substeps_follow_the_motor_time_constant():
    assert rv.substeps_for(0.01, 0.005) == 2  # the Hummingbird: h = 5 ms = tau_m
    assert rv.substeps_for(0.01, 0.002) == 5  # a faster motor: h = 2 ms
    assert rv.substeps_for(0.01, 0.05) == 2  # a slow motor: h capped at 5 ms
    assert rv.substeps_for(0.001, 0.05) == 1
    assert rv.RotorPyVehicle().rk4_substeps == 2
    with pytest.raises(ValueError):
        rv.RotorPyVehicle(integrator="euler")


def test_the_motor_speeds_are_rotorpys_se3_controllers_at_random_states():
    """``MotorSpeedsSE3`` is ``SE3Control.update``'s ``cmd_motor_speeds`` (every preset; random states, setpoints,
    yaw and yaw rate)."""
    rng = np.random.default_rng(11)
    for name in rv.AIRFRAMES:
        controller = rv.RotorPyVehicle(airframe=name)._controller
        fast = rv.MotorSpeedsSE3(controller)
        for _ in range(50):
            q = rng.normal(size=4)
            state = {"x": rng.normal(size=3) * 5, "v": rng.normal(size=3) * 5, "q": q / np.linalg.norm(q),
                     "w": rng.normal(size=3) * 2}
            flat = {"x": rng.normal(size=3) * 5, "x_dot": rng.normal(size=3) * 5, "x_ddot": rng.normal(size=3) * 2,
                    "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": rng.uniform(-3.0, 3.0), "yaw_dot": rng.normal()}
            expected = controller.update(0.0, state, flat)["cmd_motor_speeds"]
            np.testing.assert_allclose(fast.cmd_motor_speeds(state, flat), expected, rtol=1e-10,
                                       atol=1e-10 * np.abs(expected).max())
