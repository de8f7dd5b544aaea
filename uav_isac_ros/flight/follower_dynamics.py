"""The simulated vehicle: a critically damped second-order response per axis to a position reference.

Per horizontal axis, with natural frequency ``omega = 2*pi*bandwidth_hz`` and damping ratio 1::

    a = omega**2 * (r - q) + 2 * omega * (v_ff - v),   |a| <= max_acceleration_mps2 (the norm of (a_x, a_y))

q, v the vehicle's position and velocity, r the reference position and v_ff the feed-forward velocity
(``setpoint_velocity``; zero without it). Within a step the reference moves with v_ff (``r + v_ff * tau``:
a setpoint extrapolated along its leg) and stays put without it (the last setpoint is held, as an
autopilot holds its last position target). Without feed-forward a reference moving at speed s is
followed with the steady lag ``2 s / omega`` (``steady_lag_m``); with it, only the corners of the loop
(a new leg velocity every slot) and the acceleration limit leave an error.

The step integrates with the classical Runge-Kutta method (RK4) in sub-steps of at most
``MAX_OMEGA_DT / omega`` seconds, so the response does not depend on the caller's rate (the clipped law is
continuous in the state, and each RK4 velocity increment is a weighted mean of clipped accelerations, so
the velocity never changes faster than the limit). Every function takes arrays of any leading shape
(``(..., 2)``; parameters broadcast against ``(...,)``), so many vehicles or many parameter sets step at
once (the benchmark). The published pose is the position plus Gaussian noise of ``noise_std_m`` per axis
(``observe``), from a generator seeded by ``random_seed``. Nothing here imports ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

MAX_OMEGA_DT = 0.2  # sub-step length * omega: RK4 at 0.2 rad is within 1e-4 of the continuous response


def natural_frequency_rad_s(bandwidth_hz) -> np.ndarray:
    """omega = 2*pi*bandwidth_hz (rad/s), elementwise."""
    return 2.0 * np.pi * np.asarray(bandwidth_hz, float)


def steady_lag_m(speed_mps: float, bandwidth_hz: float) -> float:
    """The distance a critically damped follower without feed-forward trails a reference moving at
    constant ``speed_mps``: 2 * speed / omega."""
    return 2.0 * float(speed_mps) / float(natural_frequency_rad_s(bandwidth_hz))


def check_parameters(bandwidth_hz: float, max_acceleration_mps2: float, noise_std_m: float) -> None:
    """Raise ``ValueError`` naming the parameter when one is out of range (bandwidth and acceleration
    finite > 0, noise finite >= 0)."""
    for name, value, low_ok in (("bandwidth_hz", bandwidth_hz, False), ("max_acceleration_mps2", max_acceleration_mps2, False),
                                ("noise_std_m", noise_std_m, True)):
        v = float(value)
        if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not low_ok):
            raise ValueError(f"{name} must be a finite number {'>= 0' if low_ok else '> 0'}, got {value!r}")


def clip_norm(a: np.ndarray, limit) -> np.ndarray:
    """``a`` (..., 2) scaled down where its norm exceeds ``limit`` (broadcast against (...,))."""
    norm = np.hypot(a[..., 0], a[..., 1])
    limit = np.asarray(limit, float)
    scale = np.where(norm > limit, limit / np.where(norm > 0.0, norm, 1.0), 1.0)
    return a * scale[..., None]


def acceleration_mps2(position_m: np.ndarray, velocity_mps: np.ndarray, reference_m: np.ndarray,
                      feedforward_mps: np.ndarray, omega_rad_s, max_acceleration_mps2) -> np.ndarray:
    """The commanded acceleration (..., 2): the critically damped law, clipped to the norm limit."""
    w = np.asarray(omega_rad_s, float)[..., None]
    a = w * w * (reference_m - position_m) + 2.0 * w * (feedforward_mps - velocity_mps)
    return clip_norm(a, max_acceleration_mps2)


def substeps_for(dt_s: float, omega_rad_s) -> int:
    """How many sub-steps a step of ``dt_s`` takes (the fastest omega decides)."""
    return max(1, int(math.ceil(float(dt_s) * float(np.max(omega_rad_s)) / MAX_OMEGA_DT)))


def step(position_m: np.ndarray, velocity_mps: np.ndarray, reference_m: np.ndarray, feedforward_mps: Optional[np.ndarray],
         dt_s: float, bandwidth_hz, max_acceleration_mps2) -> tuple[np.ndarray, np.ndarray]:
    """Advance the vehicle(s) by ``dt_s`` seconds: (new position, new velocity), each (..., 2).

    ``reference_m`` is the reference at the start of the step; it moves with ``feedforward_mps`` (None: no
    feed-forward, the reference is held) during the step. ``bandwidth_hz`` and ``max_acceleration_mps2``
    broadcast against the leading shape."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    q = np.array(position_m, float)
    v = np.array(velocity_mps, float)
    r = np.array(reference_m, float)
    ff = np.zeros_like(q) if feedforward_mps is None else np.broadcast_to(np.asarray(feedforward_mps, float), q.shape)
    omega = natural_frequency_rad_s(bandwidth_hz)
    k = substeps_for(dt_s, omega)
    h = dt_s / k
    def accel(q_, v_, r_):
        return acceleration_mps2(q_, v_, r_, ff, omega, max_acceleration_mps2)

    for _ in range(k):
        a1 = accel(q, v, r)
        a2 = accel(q + 0.5 * h * v, v + 0.5 * h * a1, r + 0.5 * h * ff)
        a3 = accel(q + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, r + 0.5 * h * ff)
        a4 = accel(q + h * (v + 0.5 * h * a2), v + h * a3, r + h * ff)
        q = q + h * v + h * h / 6.0 * (a1 + a2 + a3)
        v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        r = r + h * ff
    return q, v


def observe(position_m: np.ndarray, noise_std_m, rng: np.random.Generator) -> np.ndarray:
    """The published position: ``position_m`` plus independent Gaussian noise of ``noise_std_m`` per axis."""
    q = np.asarray(position_m, float)
    std = np.asarray(noise_std_m, float)
    if not np.any(std > 0.0):
        return q.copy()
    return q + rng.standard_normal(q.shape) * std[..., None]


@dataclass
class SimulatedVehicle:
    """One simulated vehicle with its parameters and noise generator (what the ``follower`` node steps).

    ``position_m`` and ``velocity_mps`` are None until ``start_at`` puts it at its first reference (at rest)."""

    bandwidth_hz: float
    max_acceleration_mps2: float
    noise_std_m: float = 0.0
    random_seed: int = 0
    position_m: Optional[np.ndarray] = None
    velocity_mps: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        check_parameters(self.bandwidth_hz, self.max_acceleration_mps2, self.noise_std_m)
        self.rng = np.random.default_rng(int(self.random_seed))

    @property
    def started(self) -> bool:
        return self.position_m is not None

    def start_at(self, position_m) -> None:
        """Put the vehicle at rest at ``position_m`` (its first setpoint)."""
        self.position_m = np.array(position_m, float).reshape(2)
        self.velocity_mps = np.zeros(2)

    def advance(self, reference_m, feedforward_mps: Optional[np.ndarray], dt_s: float) -> np.ndarray:
        """Step by ``dt_s`` toward the reference (starting there if not started); returns the published
        (noisy) position (2,)."""
        if not self.started:
            self.start_at(reference_m)
        self.position_m, self.velocity_mps = step(self.position_m, self.velocity_mps, np.asarray(reference_m, float),
                                                  feedforward_mps, dt_s, self.bandwidth_hz, self.max_acceleration_mps2)
        return observe(self.position_m, self.noise_std_m, self.rng)
