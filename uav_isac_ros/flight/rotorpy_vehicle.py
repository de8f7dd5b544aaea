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
motor command is held over it and the period is integrated), so the flight does not depend on the caller's rate
beyond rounding to whole periods.

**The integrator** (``integrator``): ``"rk4"`` (the default) integrates RotorPy's own equations of motion
(``Multirotor._s_dot_fn``, re-expressed in floats by ``StateDerivative``, which a test checks equal to it to
1e-12 at random states: the same rigid body, motors, drag and lift) over each control period with the motor
command held, as RotorPy does: the motor lag ``d omega/dt = (omega_cmd - omega) / tau_m`` (linear, decoupled,
the stiff mode: tau_m = 5 ms for the Hummingbird) is solved exactly, ``omega(t) = omega_cmd + (omega_0 -
omega_cmd) exp(-t / tau_m)``, and the rest by classic fixed-step RK4 in ``substeps_for`` substeps of at most
``RK4_MAX_STEP_TAU`` tau_m and ``RK4_MAX_STEP_S``, with omega(t) exact at every stage; the quaternion is
normalised after each substep, then RotorPy's motor noise and clip follow as in ``Multirotor.step``. With the
motor lag exact the fastest remaining mode is slow (|lambda| at most 5.6 1/s over the presets, hover to
15 m/s, numerical Jacobian: |lambda h| < 0.03 at h = 5 ms, far inside RK4's stability region, |lambda h| <
2.78 on the real axis); the substep bounds the quadrature error of the motor transient in the thrust.
With ``"rk4"`` the controller's motor speeds are ``MotorSpeedsSE3``'s: RotorPy's ``SE3Control.update``, the same
law and gains, in floats (a test checks it equal to ``SE3Control.update`` to 1e-10). ``"solve_ivp"`` is RotorPy
as shipped: ``SE3Control.update`` and ``Multirotor.step`` (``scipy.integrate.solve_ivp``, RK23 at its default
tolerances). The fast path is this package's departure from RotorPy's code (not from its model or control law), made for
cost: the follower node steps RotorPy in real time, and on a 2-core machine under load the shipped code (about
3 ms of CPU per 10 ms period, the controller's scipy rotations and ``solve_ivp``'s set-up most of it) made it fall
behind. ``test/flight/test_rotorpy_vehicle.py`` flies the same commanded flight with both and
with a tight RK45 reference and bounds the differences; docs/flight.md gives the measured cost per control
period. The motor noise of the preset is RotorPy's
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
INTEGRATORS = ("rk4", "solve_ivp")
DEFAULT_INTEGRATOR = "rk4"
RK4_MAX_STEP_TAU = 1.0  # an RK4 substep is at most this many motor time constants tau_m (module docstring) ...
RK4_MAX_STEP_S = 0.005  # ... and at most this long


def substeps_for(control_period_s: float, tau_m_s: float) -> int:
    """RK4 substeps per control period: the fewest with ``h <= min(RK4_MAX_STEP_TAU * tau_m, RK4_MAX_STEP_S)``
    (at least one)."""
    return max(1, math.ceil(control_period_s / min(RK4_MAX_STEP_TAU * tau_m_s, RK4_MAX_STEP_S) - 1e-9))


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


def rotation_matrix(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion [x, y, z, w], normalised first (as ``scipy``'s ``Rotation.from_quat``,
    which RotorPy's ``_s_dot_fn`` uses)."""
    x, y, z, w = np.asarray(quaternion_xyzw, float) / np.linalg.norm(quaternion_xyzw)
    return np.array([[1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
                     [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
                     [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)]])


class StateDerivative:
    """RotorPy's ``Multirotor._s_dot_fn`` (rotorpy 3.0.0, ``enable_ground`` off), the same equations with the
    constants taken from the ``Multirotor`` once and without its per-call dict, ``scipy`` rotation and
    ``hat_map`` arrays (about 10 times cheaper; ``test_rotorpy_vehicle.py`` checks it equals ``_s_dot_fn`` at
    random states): motor lag, quaternion kinematics, rotor thrust with translational lift, parasitic drag,
    rotor (H-force) drag, flapping moment, yaw moments, rigid-body rotation. State vector and derivative in
    RotorPy's packing ``[x(3), v(3), q(4) xyzw, w(3), wind(3), rotor_speeds(n)]``."""

    def __init__(self, vehicle: Any):
        if getattr(vehicle, "_enable_ground", False):
            raise ValueError("StateDerivative: ground contact is not modelled (enable_ground must be off)")
        self.n = int(vehicle.num_rotors)
        self.mass_kg = float(vehicle.mass)
        self.weight_n = [float(c) for c in vehicle.weight]
        self.tau_m_s = float(vehicle.tau_m)
        self.aero = bool(vehicle.aero)
        self.rotors = [(float(x), float(y), float(z), float(d))  # hub in the body frame, yaw direction
                       for (x, y, z), d in zip(np.asarray(vehicle.rotor_geometry, float), np.asarray(vehicle.rotor_dir, float))]
        self.k_eta, self.k_m = float(vehicle.k_eta), float(vehicle.k_m)
        self.k_d, self.k_z = float(vehicle.rotor_drag_matrix[0, 0]), float(vehicle.rotor_drag_matrix[2, 2])  # rotor drag
        self.c_d = [float(c) for c in np.diag(vehicle.drag_matrix)]  # parasitic (c_Dx, c_Dy, c_Dz)
        self.k_h, self.k_flap = float(vehicle.k_h), float(vehicle.k_flap)
        self.inertia = np.asarray(vehicle.inertia, float)
        self.inv_inertia = np.asarray(vehicle.inv_inertia, float)

    def __call__(self, s: np.ndarray, cmd_rotor_speeds: np.ndarray) -> np.ndarray:
        n = self.n
        _, _, _, v0, v1, v2, q0, q1, q2, q3, wx, wy, wz, u0, u1, u2 = s[:16].tolist()  # floats: cheaper than numpy's
        vx, vy, vz = v0 - u0, v1 - u1, v2 - u2  # airspeed (inertial)
        qn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        qx, qy, qz, qw = q0 / qn, q1 / qn, q2 / qn, q3 / qn
        omega = s[16:16 + n].tolist()
        r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qz * qw), 2.0 * (qx * qz + qy * qw)
        r10, r11, r12 = 2.0 * (qx * qy + qz * qw), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qx * qw)
        r20, r21, r22 = 2.0 * (qx * qz - qy * qw), 2.0 * (qy * qz + qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy)
        ax, ay, az = (r00 * vx + r10 * vy + r20 * vz, r01 * vx + r11 * vy + r21 * vz,  # R^T airspeed: body frame
                      r02 * vx + r12 * vy + r22 * vz)
        # the n rotors one by one in floats (n = 4: cheaper than numpy on arrays of 4): thrust with translational
        # lift, rotor (H-force) drag at the hub; moments r x F, the yaw moment, the flapping moment
        aero, k_eta, k_h, k_d, k_z, k_flap, k_m = self.aero, self.k_eta, self.k_h, self.k_d, self.k_z, self.k_flap, self.k_m
        bx = by = bz = mx = my = mz = 0.0
        for (px, py, pz, direction), om in zip(self.rotors, omega):
            fx = fy = 0.0
            fz = k_eta * om * om
            if aero:
                lx, ly, lz = ax + (wy * pz - wz * py), ay + (wz * px - wx * pz), az + (wx * py - wy * px)  # at the hub
                fz += k_h * (lx * lx + ly * ly) - om * k_z * lz
                fx, fy = -om * k_d * lx, -om * k_d * ly
                mx -= k_flap * om * ly  # hat(l) e_z = l x e_z = (l_y, -l_x, 0)
                my += k_flap * om * lx
            bx, by, bz = bx + fx, by + fy, bz + fz
            mx += py * fz - pz * fy
            my += pz * fx - px * fz
            mz += px * fy - py * fx + direction * k_m * om * om
        if aero:  # parasitic drag at the centre of mass
            speed = math.sqrt(ax * ax + ay * ay + az * az)
            bx -= speed * self.c_d[0] * ax
            by -= speed * self.c_d[1] * ay
            bz -= speed * self.c_d[2] * az
        out = np.empty_like(s)
        out[0:3] = s[3:6]
        m = self.mass_kg
        out[3] = (self.weight_n[0] + r00 * bx + r01 * by + r02 * bz) / m
        out[4] = (self.weight_n[1] + r10 * bx + r11 * by + r12 * bz) / m
        out[5] = (self.weight_n[2] + r20 * bx + r21 * by + r22 * bz) / m
        qx, qy, qz, qw = q0, q1, q2, q3  # the kinematics on the quaternion as it is (RotorPy's quat_dot)
        out[6] = 0.5 * (qw * wx - qz * wy + qy * wz)
        out[7] = 0.5 * (qz * wx + qw * wy - qx * wz)
        out[8] = 0.5 * (-qy * wx + qx * wy + qw * wz)
        out[9] = 0.5 * (-qx * wx - qy * wy - qz * wz)
        iw0, iw1, iw2 = (self.inertia @ s[10:13]).tolist()
        gyro = np.array([mx - (wy * iw2 - wz * iw1), my - (wz * iw0 - wx * iw2), mz - (wx * iw1 - wy * iw0)])
        out[10:13] = self.inv_inertia @ gyro
        out[13:16] = 0.0
        out[16:] = (cmd_rotor_speeds - s[16:16 + n]) / self.tau_m_s
        return out


class MotorSpeedsSE3:
    """The motor speeds of RotorPy's ``SE3Control.update`` (rotorpy 3.0.0; Lee et al. 2010), the same law, gains
    and mixing read from the controller once, computed in floats without its scipy rotations, unused outputs
    (commanded attitude quaternion, velocity, ...) and per-call arrays (about 10 times cheaper; the controller
    was most of a control period's cost). ``test_rotorpy_vehicle.py`` checks it equals ``SE3Control.update``'s
    ``cmd_motor_speeds`` at random states and setpoints. Only ``cmd_motor_speeds`` is computed: the vehicle's
    ``control_abstraction``."""

    def __init__(self, controller: Any):
        self.controller = controller  # RotorPy's, kept: its gains and mixing are read from it
        c = controller
        self.mass_kg, self.g = float(c.mass), float(c.g)
        self.kp = [float(k) for k in c.kp_pos]
        self.kd = [float(k) for k in c.kd_pos]
        self.kp_att, self.kd_att = float(c.kp_att), float(c.kd_att)
        self.inertia = np.asarray(c.inertia, float)
        self.tm_to_f = np.asarray(c.TM_to_f, float)
        self.k_eta = float(c.k_eta)

    def cmd_motor_speeds(self, state: dict, flat_output: dict) -> np.ndarray:
        x0, x1, x2 = np.asarray(state["x"], float).tolist()
        v0, v1, v2 = np.asarray(state["v"], float).tolist()
        q0, q1, q2, q3 = np.asarray(state["q"], float).tolist()
        w0, w1, w2 = np.asarray(state["w"], float).tolist()
        d0, d1, d2 = np.asarray(flat_output["x"], float).tolist()
        e0, e1, e2 = np.asarray(flat_output["x_dot"], float).tolist()
        a0, a1, a2 = np.asarray(flat_output["x_ddot"], float).tolist()
        m, kp, kd = self.mass_kg, self.kp, self.kd
        f0 = m * (-kp[0] * (x0 - d0) - kd[0] * (v0 - e0) + a0)  # F_des
        f1 = m * (-kp[1] * (x1 - d1) - kd[1] * (v1 - e1) + a1)
        f2 = m * (-kp[2] * (x2 - d2) - kd[2] * (v2 - e2) + a2 + self.g)
        qn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)  # scipy's from_quat normalises
        qx, qy, qz, qw = q0 / qn, q1 / qn, q2 / qn, q3 / qn
        r = ((1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qz * qw), 2.0 * (qx * qz + qy * qw)),
             (2.0 * (qx * qy + qz * qw), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qx * qw)),
             (2.0 * (qx * qz - qy * qw), 2.0 * (qy * qz + qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy)))
        u1 = f0 * r[0][2] + f1 * r[1][2] + f2 * r[2][2]  # F_des . b3
        fn = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        b3 = (f0 / fn, f1 / fn, f2 / fn)  # b3_des
        yaw = float(flat_output["yaw"])
        c1 = (math.cos(yaw), math.sin(yaw), 0.0)
        b2 = (b3[1] * c1[2] - b3[2] * c1[1], b3[2] * c1[0] - b3[0] * c1[2], b3[0] * c1[1] - b3[1] * c1[0])
        bn = math.sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2])
        b2 = (b2[0] / bn, b2[1] / bn, b2[2] / bn)
        b1 = (b2[1] * b3[2] - b2[2] * b3[1], b2[2] * b3[0] - b2[0] * b3[2], b2[0] * b3[1] - b2[1] * b3[0])
        rd = ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))  # R_des, columns b1, b2, b3

        def rdt_r(i: int, j: int) -> float:  # (R_des^T R)[i, j]
            return rd[0][i] * r[0][j] + rd[1][i] * r[1][j] + rd[2][i] * r[2][j]

        # att_err = vee(0.5 (R_des^T R - R^T R_des)), vee(S) = (-S[1,2], S[0,2], -S[0,1])
        att = (-0.5 * (rdt_r(1, 2) - rdt_r(2, 1)), 0.5 * (rdt_r(0, 2) - rdt_r(2, 0)), -0.5 * (rdt_r(0, 1) - rdt_r(1, 0)))
        we = (w0, w1, w2 - float(flat_output["yaw_dot"]))
        inertia = self.inertia
        tau = np.array([-self.kp_att * att[0] - self.kd_att * we[0], -self.kp_att * att[1] - self.kd_att * we[1],
                        -self.kp_att * att[2] - self.kd_att * we[2]])
        iw0, iw1, iw2 = (inertia @ np.array([w0, w1, w2])).tolist()
        u2 = inertia @ tau + np.array([w1 * iw2 - w2 * iw1, w2 * iw0 - w0 * iw2, w0 * iw1 - w1 * iw0])
        f = self.tm_to_f @ np.array([u1, u2[0], u2[1], u2[2]]) / self.k_eta
        return np.sign(f) * np.sqrt(np.abs(f))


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
                 control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ, aero: bool = True, yaw_rad: float = 0.0,
                 integrator: str = DEFAULT_INTEGRATOR):
        """A vehicle at rest attitude (level, rotors at hover speed) at ``initial_position_m`` moving with
        ``initial_velocity_mps``, integrated by ``integrator`` (``INTEGRATORS``, module docstring). Raises
        ``ValueError`` for a parameter out of range (``check_parameters``) and ``ImportError`` without RotorPy."""
        check_parameters(airframe, wind_mps, tilt_max_deg, control_rate_hz)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        self.integrator = integrator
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
        self.rk4_substeps = substeps_for(self.control_period_s, float(params["tau_m"]))
        self._derivative = StateDerivative(self._vehicle)
        self._time_s = 0.0
        self.reset(initial_position_m, initial_velocity_mps, yaw_rad)
        self._controller = SE3Control(params)
        self._motor_speeds = MotorSpeedsSE3(self._controller)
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
            flat = self.limited_flat_output(setpoint)
            if self.integrator == "rk4":  # the fast path: RotorPy's control law in floats (MotorSpeedsSE3)
                control = {"cmd_motor_speeds": self._motor_speeds.cmd_motor_speeds(self._state, flat)}
            else:  # RotorPy as shipped: its controller and solve_ivp
                control = self._controller.update(self._time_s, self._state, flat)
            if self.integrator == "rk4":
                self._state = self._step_rk4(control)
            else:
                self._state = self._vehicle.step(self._state, control, self.control_period_s)
            self._time_s += self.control_period_s
        return self.state

    def _step_rk4(self, control: dict[str, Any]) -> dict[str, np.ndarray]:
        """One control period of ``Multirotor.step`` with ``solve_ivp`` replaced by fixed-step RK4 on RotorPy's own
        ``_s_dot_fn`` (module docstring): the motor command clipped as RotorPy does, held over the period."""
        from rotorpy.vehicles.multirotor import Multirotor

        vehicle = self._vehicle
        cmd = np.clip(vehicle.get_cmd_motor_speeds(self._state, control), vehicle.rotor_speed_min, vehicle.rotor_speed_max)
        f = self._derivative
        s = Multirotor._pack_state(self._state)
        omega0 = s[16:].copy()
        tau_s = vehicle.tau_m
        h = self.control_period_s / self.rk4_substeps

        def rotor_speeds(t_s: float) -> np.ndarray:  # the motor lag with a held command, solved exactly
            return cmd + (omega0 - cmd) * math.exp(-t_s / tau_s)

        def derivative(t_s: float, y: np.ndarray) -> np.ndarray:
            y = y.copy()
            y[16:] = rotor_speeds(t_s)
            return f(y, cmd)

        t = 0.0
        for _ in range(self.rk4_substeps):
            k1 = derivative(t, s)
            k2 = derivative(t + 0.5 * h, s + 0.5 * h * k1)
            k3 = derivative(t + 0.5 * h, s + 0.5 * h * k2)
            k4 = derivative(t + h, s + h * k3)
            s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            t += h
            s[6:10] /= np.linalg.norm(s[6:10])
            s[16:] = rotor_speeds(t)
        state = {k: np.array(v, copy=True) for k, v in Multirotor._unpack_state(s).items()}
        if vehicle.motor_noise:  # RotorPy's motor-speed noise (zero for every preset shipped), as Multirotor.step
            state["rotor_speeds"] += np.random.normal(scale=abs(vehicle.motor_noise), size=(vehicle.num_rotors,))
        state["rotor_speeds"] = np.clip(state["rotor_speeds"], vehicle.rotor_speed_min, vehicle.rotor_speed_max)
        return state

