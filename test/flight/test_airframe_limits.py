"""The tilt budget (``uav_isac_ros.flight.airframe_limits``) against RotorPy's own force model and flight: the
steady force model is ``Multirotor.compute_body_wrench``'s, a trim is an equilibrium of RotorPy's dynamics, the
tilt RotorPy flies in steady wind is the trim's, and the speed limit behaves (monotone in wind, the tilt
limit binds at it, no drag: no limit)."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from rotorpy.vehicles.hummingbird_params import quad_params  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402

from uav_isac_ros.flight import airframe_limits as al  # noqa: E402
from uav_isac_ros.flight import rotorpy_vehicle as rv  # noqa: E402

AIRFRAME = al.Airframe.from_rotorpy(quad_params)
GRID = {"headings": 36, "directions": 12}  # coarse grids: seconds, not the bench's minutes


def random_rotations(rng, k):
    q = rng.normal(size=(k, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return np.array([rv.rotation_matrix(qi) for qi in q]), q


def test_the_force_model_is_rotorpys_in_steady_flight():
    """Body rates zero and equal rotor speeds: ``body_force_n`` + weight is m * RotorPy's v_dot."""
    rng = np.random.default_rng(3)
    multirotor = Multirotor(quad_params, aero=True)
    rot, q = random_rotations(rng, 40)
    air = rng.normal(size=(40, 3)) * 8.0
    omega = rng.uniform(300.0, 1200.0, 40)
    force = al.body_force_n(AIRFRAME, rot, omega, air)
    for k in range(40):
        s = np.zeros(20)
        s[3:6], s[6:10], s[13:16], s[16:] = air[k] + 1.5, q[k], 1.5, omega[k]  # v - wind = air
        v_dot = multirotor._s_dot_fn(0.0, s, np.full(4, omega[k]))[3:6]
        np.testing.assert_allclose(force[k] + multirotor.weight, multirotor.mass * v_dot, rtol=1e-10, atol=1e-10)


def test_a_trim_is_an_equilibrium_of_rotorpys_dynamics():
    """At the trim's attitude and rotor speed, RotorPy's v_dot is the acceleration asked (flying into, across and
    with a 5 m/s wind, accelerating in several directions), with rotor speeds steady."""
    rng = np.random.default_rng(5)
    speed, angle = rng.uniform(0.0, 15.0, 30), rng.uniform(0.0, 2.0 * math.pi, 30)  # airspeeds up to 10 + 5 m/s
    air = np.column_stack([speed * np.cos(angle), speed * np.sin(angle), np.zeros(30)])
    acc = np.column_stack([rng.uniform(-3, 3, 30), rng.uniform(-3, 3, 30), np.zeros(30)])
    t = al.trim(AIRFRAME, air, acc)
    assert t.converged.all()
    rot = al.rotation_yaw0(t.b3)
    multirotor = Multirotor(quad_params, aero=True)
    for k in range(30):
        quat = _quaternion(rot[k])
        s = np.zeros(20)
        s[3:6], s[6:10], s[16:] = air[k], quat, t.rotor_speed_radps[k]
        d = multirotor._s_dot_fn(0.0, s, np.full(4, t.rotor_speed_radps[k]))
        np.testing.assert_allclose(d[3:6], acc[k], atol=1e-8)
        np.testing.assert_allclose(d[16:], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.cos(t.tilt_rad), t.b3[:, 2])


def _quaternion(r: np.ndarray) -> np.ndarray:
    """[x, y, z, w] of a rotation matrix (w > 0 branch: the trims tilt less than 90 degrees)."""
    w = 0.5 * math.sqrt(1.0 + r[0, 0] + r[1, 1] + r[2, 2])
    return np.array([(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w])


def test_rotorpy_flies_the_trims_tilt_in_steady_wind():
    """RotorPy's Hummingbird under its SE(3) controller flying a straight line at 6 m/s into a 5 m/s wind (11 m/s
    of airspeed) settles at the tilt the trim computes."""
    v = rv.RotorPyVehicle(wind_mps=(5.0, 0.0), initial_position_m=(0.0, 0.0, 20.0), initial_velocity_mps=(-6.0, 0.0, 0.0),
                          tilt_max_deg=80.0)
    for k in range(600):
        state = v.step(rv.VehicleSetpoint.horizontal((-6.0 * k * 0.01, 0.0), (-6.0, 0.0), (0.0, 0.0), 20.0), 0.01)
    expected = al.trim(AIRFRAME, [[-11.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]])
    assert abs(state.speed_mps - 6.0) < 0.01
    assert abs(state.tilt_rad - expected.tilt_rad[0]) < math.radians(0.2)
    assert math.degrees(expected.tilt_rad[0]) > 20.0  # the drag is felt (not a near-hover case)


def test_the_speed_limit_falls_with_the_wind_and_the_tilt_binds_at_it():
    calm = al.max_ground_speed(AIRFRAME, 0.0, 45.0, 3.0, **GRID)
    windy = al.max_ground_speed(AIRFRAME, 5.0, 45.0, 3.0, **GRID)
    assert 0.0 < windy < calm < 40.0
    assert al.max_ground_speed(AIRFRAME, 5.0, 30.0, 3.0, **GRID) < windy  # a lower tilt limit: slower
    assert al.max_ground_speed(AIRFRAME, 5.0, 45.0, 1.0, **GRID) > windy  # less acceleration: faster
    worst = al.worst_trim(AIRFRAME, windy, 5.0, 3.0, **GRID)
    assert math.degrees(worst.tilt_rad.max()) <= 45.0 and math.degrees(worst.tilt_rad.max()) > 44.9
    assert not al.fits(AIRFRAME, windy + 0.01, 5.0, 3.0, 45.0, **GRID)
    # the worst case is flying into the wind: airspeed V + w
    heading = np.repeat(np.linspace(0.0, 2.0 * math.pi, GRID["headings"], endpoint=False), GRID["directions"])
    assert abs(math.cos(heading[np.argmax(worst.tilt_rad)]) + 1.0) < 1e-9


def test_without_drag_only_the_acceleration_tilts_and_nothing_limits_the_speed():
    no_drag = al.Airframe.from_rotorpy(quad_params, aero=False)
    t = al.worst_trim(no_drag, 20.0, 5.0, 3.0, **GRID)
    np.testing.assert_allclose(t.tilt_rad.max(), math.atan2(3.0, al.GRAVITY_MPS2), rtol=1e-9)
    assert al.max_ground_speed(no_drag, 5.0, 45.0, 3.0, upper_mps=40.0, **GRID) == 40.0
    assert al.max_ground_speed(AIRFRAME, 5.0, 10.0, 3.0, **GRID) == 0.0  # 10 deg cannot even give 3 m/s^2 (17 deg)
    with pytest.raises(ValueError):
        al.max_ground_speed(AIRFRAME, 5.0, 90.0, 3.0)
