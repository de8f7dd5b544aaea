"""An independent vehicle: RotorPy's multirotor under RotorPy's SE(3) controller, with a tilt limit and wind.

The follower's ``vehicle_model: rotorpy`` and ``bench/bench_flight.py`` fly this (CONTRACT section 6). It is
RotorPy's own rigid-body model (``rotorpy.vehicles.multirotor.Multirotor``: motor dynamics, parasitic and rotor
drag, translational lift with ``aero`` on) and RotorPy's own controller (``rotorpy.controllers.quadrotor_control
.SE3Control``, Lee et al. 2010: PD on position with acceleration feed-forward, attitude PD, no integral action),
fed by a setpoint ``(position, velocity, acceleration, yaw)`` as ``setpoint_trajectory`` carries it. Two
departures from RotorPy's defaults, both what a real autopilot does:

- **Tilt limit** (PX4's ``MPC_TILTMAX_AIR``): the controller's desired force
  ``F = m (-K_p e_p - K_d e_v + a_ff + g e_z)`` is limited to ``tilt_max_deg`` from vertical by scaling its
  horizontal part to ``F_z tan(tilt_max)`` (the vertical part, i.e. the altitude, has priority, as in PX4).
  The SE(3) controller is linear in ``a_ff``, so the limit is applied by handing it the feed-forward
  ``a_ff + (F_limited - F) / m``: its own attitude loop and motor mixing then fly the limited force.
  ``F_z`` is kept above ``MIN_VERTICAL_FORCE_FRACTION`` of the weight so the direction stays defined.
- **Wind** ``wind_mps`` [x, y]: RotorPy's ``ConstantWind``; the drag then acts on the airspeed. The controller
  has no integral action, so a steady wind leaves a steady position offset (RotorPy's behaviour, kept).

The vehicle holds the altitude of its setpoint (the plan's fixed altitude). ``step`` advances by any time in
control periods of ``1 / control_rate_hz`` (the controller runs once per period on the state at its start, the
motor command is held over it and RotorPy integrates the period with ``solve_ivp``), so the flight does not
depend on the caller's rate beyond rounding to whole periods. The motor noise of the preset is RotorPy's
(zero for every preset shipped); with it zero a flight is reproducible bit for bit.

RotorPy is imported here only (lazily, when a vehicle is made), so nothing else in the package needs it.
Nothing here imports ROS.
"""
from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# RotorPy's presets (rotorpy/vehicles/<name>_params.py) by the follower's ``airframe`` name
AIRFRAMES = {
    "hummingbird": "rotorpy.vehicles.hummingbird_params",
    "crazyflie": "rotorpy.vehicles.crazyflie_params",
    "crazyflie_brushless": "rotorpy.vehicles.crazyfliebrushless_params",
    "px4_sih_quadx": "rotorpy.vehicles.px4_sihsim_quadx_params",
}
DEFAULT_AIRFRAME = "hummingbird"
DEFAULT_TILT_MAX_DEG = 45.0  # PX4's MPC_TILTMAX_AIR default
DEFAULT_CONTROL_RATE_HZ = 100.0
MIN_VERTICAL_FORCE_FRACTION = 0.1  # F_z of the limited force is at least this fraction of the weight
GRAVITY_MPS2 = 9.81  # RotorPy's g
# solve_ivp settings of every control period: RK23 (RotorPy's default is RK45) flies the same 3 s step within
# 1e-6 m of RK45 and 1.7 times as fast (measured on the bench machine), which the bench's 300 to 600 s flights need
INTEGRATOR_KWARGS = {"method": "RK23"}


def check_parameters(airframe: str, wind_mps, tilt_max_deg: float, control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ) -> None:
    """Raise ``ValueError`` naming the parameter when one is out of range: ``airframe`` one of ``AIRFRAMES``,
    ``wind_mps`` two finite numbers, ``tilt_max_deg`` in (0, 90), ``control_rate_hz`` finite > 0."""
    if airframe not in AIRFRAMES:
        raise ValueError(f"airframe must be one of {', '.join(sorted(AIRFRAMES))}, got {airframe!r}")
    w = np.asarray(wind_mps, float).reshape(-1)
    if w.shape != (2,) or not np.all(np.isfinite(w)):
        raise ValueError(f"wind_mps must be two finite numbers [x, y] in m/s, got {wind_mps!r}")
    t = float(tilt_max_deg)
    if not (math.isfinite(t) and 0.0 < t < 90.0):
        raise ValueError(f"tilt_max_deg must be in (0, 90) degrees, got {tilt_max_deg!r}")
    r = float(control_rate_hz)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"control_rate_hz must be a finite number > 0, got {control_rate_hz!r}")


def limit_tilt(force_n: np.ndarray, tilt_max_rad: float, min_vertical_n: float) -> np.ndarray:
    """The force ``force_n`` (..., 3) with its angle from vertical limited to ``tilt_max_rad``: F_z raised to at
    least ``min_vertical_n``, then the horizontal part scaled down to at most ``F_z tan(tilt_max)``."""
    f = np.array(force_n, float, copy=True)
    f[..., 2] = np.maximum(f[..., 2], min_vertical_n)
    horizontal = np.hypot(f[..., 0], f[..., 1])
    limit = f[..., 2] * math.tan(tilt_max_rad)
    scale = np.where(horizontal > limit, limit / np.where(horizontal > 0.0, horizontal, 1.0), 1.0)
    f[..., 0] *= scale
    f[..., 1] *= scale
    return f


def tilt_rad(quaternion_xyzw: np.ndarray) -> float:
    """The angle between the body z axis and the vertical, from a unit quaternion [x, y, z, w]."""
    x, y, _, _ = (float(c) for c in quaternion_xyzw)
    r22 = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
    return math.acos(max(-1.0, min(1.0, r22)))


@dataclass(frozen=True)
class VehicleSetpoint:
    """What the vehicle flies to: position (3,), velocity (3,), acceleration (3,) and yaw (the content of one
    ``setpoint_trajectory`` point)."""

    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    yaw_rad: float = 0.0

    @classmethod
    def horizontal(cls, xy_m, vxy_mps, axy_mps2, altitude_m: float, yaw_rad: float = 0.0) -> "VehicleSetpoint":
        """A setpoint at the fixed altitude ``altitude_m`` with no vertical velocity or acceleration."""
        p = np.array([*np.asarray(xy_m, float).reshape(2), float(altitude_m)])
        v = np.array([*np.asarray(vxy_mps, float).reshape(2), 0.0])
        a = np.array([*np.asarray(axy_mps2, float).reshape(2), 0.0])
        return cls(p, v, a, float(yaw_rad))

    def moved_on(self, age_s: float) -> "VehicleSetpoint":
        """The setpoint ``age_s`` after its stamp, moved on at constant acceleration (between two messages of a
        stream); a negative age is read as 0."""
        t = max(float(age_s), 0.0)
        a = self.acceleration_mps2
        return VehicleSetpoint(self.position_m + self.velocity_mps * t + 0.5 * a * t * t, self.velocity_mps + a * t,
                               a, self.yaw_rad)

    def held(self) -> "VehicleSetpoint":
        """Hold this position: no velocity or acceleration feed-forward."""
        return VehicleSetpoint(self.position_m, np.zeros(3), np.zeros(3), self.yaw_rad)


@dataclass(frozen=True)
class VehicleState:
    """The flown state: position (3,), velocity (3,), attitude quaternion [x, y, z, w], tilt from vertical."""

    time_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_xyzw: np.ndarray
    tilt_rad: float

    @property
    def speed_mps(self) -> float:
        """The horizontal speed."""
        return float(np.hypot(self.velocity_mps[0], self.velocity_mps[1]))


class RotorPyVehicle:
    """RotorPy's multirotor (``airframe`` preset, drag as RotorPy models it with ``aero``) under its SE(3)
    controller with a tilt limit, in a constant wind, stepped in fixed control periods."""

    def __init__(self, airframe: str = DEFAULT_AIRFRAME, wind_mps=(0.0, 0.0), tilt_max_deg: float = DEFAULT_TILT_MAX_DEG,
                 initial_position_m=(0.0, 0.0, 0.0), initial_velocity_mps=(0.0, 0.0, 0.0),
                 control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ, aero: bool = True, yaw_rad: float = 0.0):
        """A vehicle at rest attitude (level, rotors at hover speed) at ``initial_position_m`` moving with
        ``initial_velocity_mps``. Raises ``ValueError`` for a parameter out of range (``check_parameters``)
        and ``ImportError`` without RotorPy."""
        check_parameters(airframe, wind_mps, tilt_max_deg, control_rate_hz)
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.multirotor import Multirotor
        from rotorpy.wind.default_winds import ConstantWind

        params: dict[str, Any] = importlib.import_module(AIRFRAMES[airframe]).quad_params
        self.airframe = airframe
        self.tilt_max_rad = math.radians(float(tilt_max_deg))
        self.control_period_s = 1.0 / float(control_rate_hz)
        self.mass_kg = float(params["mass"])
        self._min_vertical_n = MIN_VERTICAL_FORCE_FRACTION * self.mass_kg * GRAVITY_MPS2
        w = np.asarray(wind_mps, float).reshape(2)
        self._wind = ConstantWind(float(w[0]), float(w[1]), 0.0)
        self._vehicle = Multirotor(params, control_abstraction="cmd_motor_speeds", aero=aero,
                                   integrator_kwargs=dict(INTEGRATOR_KWARGS))
        self._time_s = 0.0
        self.reset(initial_position_m, initial_velocity_mps, yaw_rad)
        self._controller = SE3Control(params)
        self.last_commanded_tilt_rad = 0.0

    def reset(self, position_m, velocity_mps=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> None:
        """Put the vehicle at ``position_m`` moving with ``velocity_mps``, level with heading ``yaw_rad``, body
        rates zero and rotors at hover speed (the state a new vehicle starts in)."""
        hover = math.sqrt(self.mass_kg * GRAVITY_MPS2 / (self._vehicle.num_rotors * self._vehicle.k_eta))
        self._state = {"x": np.asarray(position_m, float).reshape(3).copy(),
                       "v": np.asarray(velocity_mps, float).reshape(3).copy(),
                       "q": np.array([0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)]),
                       "w": np.zeros(3), "wind": self._wind.update(self._time_s, np.asarray(position_m, float)),
                       "rotor_speeds": np.full(self._vehicle.num_rotors, hover)}
        self._carry_s = 0.0

    @property
    def time_s(self) -> float:
        return self._time_s

    @property
    def state(self) -> VehicleState:
        s = self._state
        return VehicleState(self._time_s, s["x"].copy(), s["v"].copy(), s["q"].copy(), tilt_rad(s["q"]))

    def limited_flat_output(self, setpoint: VehicleSetpoint) -> dict[str, Any]:
        """The flat output handed to the SE(3) controller: the setpoint with its acceleration feed-forward
        changed so that the controller's desired force is the tilt-limited one (module docstring)."""
        s, c = self._state, self._controller
        accel = np.asarray(setpoint.acceleration_mps2, float)
        force = self.mass_kg * (-c.kp_pos * (s["x"] - setpoint.position_m) - c.kd_pos * (s["v"] - setpoint.velocity_mps)
                                + accel + np.array([0.0, 0.0, c.g]))
        limited = limit_tilt(force, self.tilt_max_rad, self._min_vertical_n)
        self.last_commanded_tilt_rad = math.atan2(math.hypot(limited[0], limited[1]), limited[2])
        return {"x": np.asarray(setpoint.position_m, float), "x_dot": np.asarray(setpoint.velocity_mps, float),
                "x_ddot": accel + (limited - force) / self.mass_kg, "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3),
                "yaw": float(setpoint.yaw_rad), "yaw_dot": 0.0}

    def step(self, setpoint: VehicleSetpoint, dt_s: float) -> VehicleState:
        """Fly ``setpoint`` for ``dt_s`` seconds (whole control periods; a remainder is carried to the next
        call) and return the state reached."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be a finite number >= 0, got {dt_s!r}")
        self._carry_s += dt_s
        periods = int(math.floor(self._carry_s / self.control_period_s + 1e-9))
        self._carry_s = max(0.0, self._carry_s - periods * self.control_period_s)
        for _ in range(periods):
            self._state["wind"] = self._wind.update(self._time_s, self._state["x"])
            control = self._controller.update(self._time_s, self._state, self.limited_flat_output(setpoint))
            self._state = self._vehicle.step(self._state, control, self.control_period_s)
            self._time_s += self.control_period_s
        return self.state

