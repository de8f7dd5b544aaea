"""A tilt budget for the plan: the fastest ground speed a multirotor can hold in a wind, within its tilt limit.

A plan's ``max_speed_mps`` V and ``max_acceleration_mps2`` A bound the commanded trajectory (CONTRACT section 6);
what the vehicle needs to fly it is a force: at ground velocity ``v`` in a wind ``w`` the airspeed is ``v - w``
and the airframe's drag acts on it, so the thrust must tilt to hold the speed against the drag *and* to give the
acceleration. This module finds, from the airframe's mass and drag model (RotorPy's, ``Airframe``), the largest V
such that the steady force balance of every heading at ground speed V in a wind of speed ``wind_mps`` (from any
direction relative to the heading), plus an acceleration of norm A in any horizontal direction, needs a thrust
direction at most ``tilt_max`` from vertical and rotor speeds at most the airframe's maximum (``max_ground_speed``).

**The force model** is RotorPy's ``Multirotor.compute_body_wrench`` (rotorpy 3.0.0) in steady flight: body rates
zero (so every rotor sees the body airspeed ``v_b = R^T (v - w)``) and all rotors at one speed omega:

* thrust along body z: ``n (k_eta omega^2 + k_h (v_bx^2 + v_by^2) - k_z omega v_bz)`` (translational lift and the
  induced-inflow term of the rotor drag);
* rotor (H-force) drag: ``-n k_d omega (v_bx, v_by)`` in the body plane;
* parasitic drag: ``-|v_b| diag(c_Dx, c_Dy, c_Dz) v_b``.

**The trim** (``trim``): the attitude (yaw 0; the presets' drag is isotropic in the body plane, ``c_Dx = c_Dy``,
so the heading does not matter) and omega with ``R F_b + m g (-e_z) = m a``, solved by Newton's method on the
thrust direction (b3_x/b3_z, b3_y/b3_z) and omega, vectorised over all the cases. The tilt needed is the angle of
b3 from vertical: the SE(3) controller aligns b3 with its desired force, which is what ``rotorpy_vehicle``'s tilt
limit bounds, so a trim within ``tilt_max`` is flyable in steady state without the limit binding.

**What it is, and what it is not.** V_w is a sizing rule, not a proof: the headings (``HEADINGS``) and the
acceleration's directions (``ACCELERATION_DIRECTIONS``) are sampled on grids, the feedback that corrects tracking
errors needs force on top of the trim, the attitude loop overshoots, and a gust is not a constant wind. The
flight judges it (``bench/bench_flight.py --tilt-budget``: the tilt flown, the speed, the error at the slot
times); a margin in ``tilt_max`` covers the feedback. Nothing here imports ROS or RotorPy (``Airframe.from_rotorpy``
reads a RotorPy ``quad_params`` dict).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_MPS2 = 9.81  # RotorPy's g
HEADINGS = 360  # ground-velocity headings sampled (1 degree); the wind is along +x, so this is every wind angle
ACCELERATION_DIRECTIONS = 72  # horizontal acceleration directions sampled per heading (5 degrees)
NEWTON_ITERATIONS = 50
NEWTON_TOLERANCE_N = 1e-9  # the trim's force residual [N]
SPEED_TOLERANCE_MPS = 1e-3  # the bisection on V stops within this of the largest feasible V


@dataclass(frozen=True)
class Airframe:
    """The airframe constants of the steady force model (module docstring), RotorPy's names and units."""

    mass_kg: float
    num_rotors: int
    k_eta: float  # thrust coefficient [N/(rad/s)^2]
    k_d: float  # rotor drag coefficient [N/(rad/s)/(m/s)]
    k_z: float  # induced inflow coefficient [N/(rad/s)/(m/s)]
    k_h: float  # translational lift coefficient [N/(m/s)^2]
    c_d: tuple[float, float, float]  # parasitic drag (c_Dx, c_Dy, c_Dz) [N/(m/s)^2]
    rotor_speed_max_radps: float
    aero: bool = True

    @classmethod
    def from_rotorpy(cls, quad_params: dict, aero: bool = True) -> "Airframe":
        """From a RotorPy preset's ``quad_params`` (e.g. ``rotorpy.vehicles.hummingbird_params.quad_params``),
        the defaults of ``Multirotor`` for keys it lacks."""
        p = quad_params
        return cls(float(p["mass"]), int(p["num_rotors"]), float(p["k_eta"]), float(p.get("k_d", 0.0)),
                   float(p.get("k_z", 0.0)), float(p.get("k_h", 0.0)),
                   (float(p.get("c_Dx", 0.0)), float(p.get("c_Dy", 0.0)), float(p.get("c_Dz", 0.0))),
                   float(p["rotor_speed_max"]), bool(aero))


def rotation_yaw0(b3: np.ndarray) -> np.ndarray:
    """(K, 3, 3): the rotations with third column the unit vectors ``b3`` (K, 3) (b3_z > 0) and no yaw (the
    smallest rotation taking e_z to b3)."""
    bx, by, bz = b3[:, 0], b3[:, 1], b3[:, 2]
    c = 1.0 / (1.0 + bz)
    return np.stack([np.stack([1.0 - bx * bx * c, -bx * by * c, bx], -1),
                     np.stack([-bx * by * c, 1.0 - by * by * c, by], -1),
                     np.stack([-bx, -by, bz], -1)], -2)


def body_force_n(airframe: Airframe, rotation: np.ndarray, rotor_speed_radps: np.ndarray,
                 airspeed_world_mps: np.ndarray) -> np.ndarray:
    """(K, 3) the airframe's force in the world frame (thrust, rotor drag, parasitic drag; not the weight) at
    attitudes ``rotation`` (K, 3, 3), all rotors at ``rotor_speed_radps`` (K,), airspeed ``v - w`` (K, 3), body
    rates zero (module docstring)."""
    af = airframe
    vb = np.einsum("kji,kj->ki", rotation, airspeed_world_mps)  # R^T (v - w)
    om = np.asarray(rotor_speed_radps, float)
    fb = np.zeros_like(vb)
    fb[:, 2] = af.num_rotors * af.k_eta * om * om
    if af.aero:
        fb[:, 0] = -af.num_rotors * af.k_d * om * vb[:, 0]
        fb[:, 1] = -af.num_rotors * af.k_d * om * vb[:, 1]
        fb[:, 2] += af.num_rotors * (af.k_h * (vb[:, 0] ** 2 + vb[:, 1] ** 2) - af.k_z * om * vb[:, 2])
        fb -= np.linalg.norm(vb, axis=1)[:, None] * np.asarray(af.c_d) * vb
    return np.einsum("kij,kj->ki", rotation, fb)


@dataclass(frozen=True)
class Trim:
    """Steady flight: the thrust direction b3 (K, 3), its tilt from vertical (K,), the rotor speed (K,), and
    whether Newton's method converged (K,)."""

    b3: np.ndarray
    tilt_rad: np.ndarray
    rotor_speed_radps: np.ndarray
    converged: np.ndarray


def trim(airframe: Airframe, airspeed_world_mps: np.ndarray, acceleration_mps2: np.ndarray) -> Trim:
    """The steady attitude (yaw 0) and rotor speed with ``R F_b + m g (-e_z) = m a`` for every airspeed (K, 3)
    and acceleration (K, 3) (module docstring)."""
    af = airframe
    air = np.atleast_2d(np.asarray(airspeed_world_mps, float))
    acc = np.atleast_2d(np.asarray(acceleration_mps2, float))
    air, acc = np.broadcast_arrays(air, acc)
    m = af.mass_kg
    need = m * (acc + np.array([0.0, 0.0, GRAVITY_MPS2]))  # what the airframe's force must be
    hover = math.sqrt(m * GRAVITY_MPS2 / (af.num_rotors * af.k_eta))
    # unknowns (b3_x/b3_z, b3_y/b3_z, log omega): omega > 0 on every iterate (the lift k_h grows the thrust with the
    # airspeed, and an unconstrained Newton step can leave for the negative branch)
    u = np.column_stack([need[:, 0] / need[:, 2], need[:, 1] / need[:, 2], np.full(len(air), math.log(hover))])

    def residual(u: np.ndarray) -> np.ndarray:
        d = np.column_stack([u[:, 0], u[:, 1], np.ones(len(u))])
        b3 = d / np.linalg.norm(d, axis=1)[:, None]
        return body_force_n(af, rotation_yaw0(b3), np.exp(u[:, 2]), air) - need

    scale = 1e-7  # finite-difference step of each unknown
    r = residual(u)
    ok = np.ones(len(u), bool)  # False once a Jacobian is singular (no trim near there: not converged)
    for _ in range(NEWTON_ITERATIONS):
        if np.all(np.abs(r[ok]) < NEWTON_TOLERANCE_N):
            break
        jac = np.stack([(residual(u + scale * np.eye(3)[j]) - r) / scale for j in range(3)], axis=-1)
        ok &= np.abs(np.linalg.det(jac)) > 1e-15
        step = np.zeros_like(u)
        step[ok] = np.linalg.solve(jac[ok], r[ok][..., None])[..., 0]
        step *= np.minimum(1.0, 0.5 / np.maximum(np.abs(step).max(axis=1), 1e-300))[:, None]  # damped: |step| <= 0.5
        u = u - step
        r = residual(u)
    d = np.column_stack([u[:, 0], u[:, 1], np.ones(len(u))])
    b3 = d / np.linalg.norm(d, axis=1)[:, None]
    converged = ok & np.all(np.abs(r) < 1e3 * NEWTON_TOLERANCE_N, axis=1)
    u = np.column_stack([u[:, 0], u[:, 1], np.exp(u[:, 2])])
    return Trim(b3, np.arccos(np.clip(b3[:, 2], -1.0, 1.0)), u[:, 2], converged)


def worst_trim(airframe: Airframe, ground_speed_mps: float, wind_mps: float, acceleration_mps2: float,
               headings: int = HEADINGS, directions: int = ACCELERATION_DIRECTIONS) -> Trim:
    """The trims of every sampled heading at ``ground_speed_mps`` in a wind ``wind_mps`` along +x, with an
    acceleration of norm ``acceleration_mps2`` in every sampled horizontal direction (``headings`` x
    ``directions`` cases, heading-major)."""
    heading = np.repeat(np.linspace(0.0, 2.0 * math.pi, headings, endpoint=False), directions)
    direction = np.tile(np.linspace(0.0, 2.0 * math.pi, directions, endpoint=False), headings)
    zero = np.zeros_like(heading)
    air = np.column_stack([ground_speed_mps * np.cos(heading) - wind_mps, ground_speed_mps * np.sin(heading), zero])
    acc = np.column_stack([acceleration_mps2 * np.cos(direction), acceleration_mps2 * np.sin(direction), zero])
    return trim(airframe, air, acc)


def fits(airframe: Airframe, ground_speed_mps: float, wind_mps: float, acceleration_mps2: float,
         tilt_max_deg: float, headings: int = HEADINGS, directions: int = ACCELERATION_DIRECTIONS) -> bool:
    """Whether every sampled case of ``worst_trim`` converges with tilt <= ``tilt_max_deg`` and rotor speed <=
    the airframe's maximum."""
    t = worst_trim(airframe, ground_speed_mps, wind_mps, acceleration_mps2, headings, directions)
    return bool(np.all(t.converged) and np.all(t.tilt_rad <= math.radians(tilt_max_deg))
                and np.all(t.rotor_speed_radps <= airframe.rotor_speed_max_radps))


def max_ground_speed(airframe: Airframe, wind_mps: float, tilt_max_deg: float, acceleration_mps2: float,
                     upper_mps: float = 40.0, headings: int = HEADINGS, directions: int = ACCELERATION_DIRECTIONS) -> float:
    """The largest ground speed V (to ``SPEED_TOLERANCE_MPS``, rounded down) at which ``fits`` holds: every
    heading in a wind of ``wind_mps`` with an acceleration of norm ``acceleration_mps2`` in any direction within
    ``tilt_max_deg`` (module docstring). 0.0 if not even hovering in that wind with that acceleration fits; at
    most ``upper_mps``. The sampled cases grow with V only through the drag, so the feasible speeds are an
    interval from 0 and bisection finds its end."""
    if not (math.isfinite(tilt_max_deg) and 0.0 < tilt_max_deg < 90.0):
        raise ValueError(f"tilt_max_deg must be in (0, 90), got {tilt_max_deg!r}")
    if not (math.isfinite(wind_mps) and wind_mps >= 0.0 and math.isfinite(acceleration_mps2) and acceleration_mps2 >= 0.0):
        raise ValueError(f"wind_mps and acceleration_mps2 must be finite and >= 0, got {wind_mps!r}, {acceleration_mps2!r}")
    def ok(v: float) -> bool:
        return fits(airframe, v, wind_mps, acceleration_mps2, tilt_max_deg, headings, directions)

    if not ok(0.0):
        return 0.0
    if ok(upper_mps):
        return float(upper_mps)
    lo, hi = 0.0, float(upper_mps)
    while hi - lo > SPEED_TOLERANCE_MPS:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return math.floor(lo / SPEED_TOLERANCE_MPS) * SPEED_TOLERANCE_MPS
