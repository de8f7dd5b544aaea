"""Leg speeds of a mission and the lap an autopilot would fly with them (CONTRACT section 5).

A mission keeps the path, not the timing. Leg n (pose n to pose n+1, cyclic) gets the commanded
speed ``v_n = L_n / slot`` (DO_CHANGE_SPEED), so that at constant speed every leg takes one slot and
a lap one period. An autopilot does not fly constant speeds: it slows down at each waypoint to turn
within the acceptance radius, and accelerates again. The prediction here (``predict_lap``):

- corner speed at pose n: the turn through angle theta between leg n-1 and leg n on the arc tangent
  to both legs that stays within the acceptance radius R of the waypoint, radius
  ``r = R cos(theta/2) / (1 - cos(theta/2))``, at lateral acceleration A: ``c_n = sqrt(A r)``, capped by
  both legs' speeds (a straight continuation keeps the lower speed; a reversal or a hold stops);
- the corner speeds made reachable with acceleration A along every leg (forward and backward passes
  around the loop), and each leg flown with a trapezoidal speed profile from c_n to c_{n+1} at most
  v_n (a hold of one slot for a leg of length 0: NAV_WAYPOINT's hold time).

Jerk limits, wind and the cut corners' shorter paths are left out: it says how far the timing goes,
not where the vehicle is. The slots drift by the difference between when pose n is reached and
``n * slot``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STILL_M = 1e-6  # a leg shorter than this is a hold, not a motion


@dataclass(frozen=True)
class LapTiming:
    """One lap of the mission flown at acceleration ``acceleration_mps2`` (see the module docstring)."""

    leg_length_m: np.ndarray  # (N,) leg n from pose n to pose n+1 (cyclic)
    leg_speed_mps: np.ndarray  # (N,) the commanded speed L_n / slot (0 for a hold)
    corner_speed_mps: np.ndarray  # (N,) predicted speed when passing pose n
    leg_time_s: np.ndarray  # (N,) predicted time of leg n
    slot_s: float
    acceleration_mps2: float
    acceptance_radius_m: float

    @property
    def period_s(self) -> float:
        return self.slot_s * self.leg_length_m.size

    @property
    def lap_s(self) -> float:
        return float(self.leg_time_s.sum())

    @property
    def arrival_s(self) -> np.ndarray:
        """(N+1,) predicted time pose n is reached, from pose 0; the last entry is the lap."""
        return np.concatenate(([0.0], np.cumsum(self.leg_time_s)))

    @property
    def drift_s(self) -> np.ndarray:
        """(N+1,) predicted arrival minus planned arrival ``n * slot``."""
        return self.arrival_s - self.slot_s * np.arange(self.leg_length_m.size + 1)

    @property
    def max_drift_s(self) -> float:
        return float(np.max(np.abs(self.drift_s)))

    def summary(self) -> str:
        """What ``uav-isac-export`` prints."""
        excess = self.lap_s - self.period_s
        return (f"predicted lap {self.lap_s:.2f} s against the period {self.period_s:.2f} s ({excess:+.2f} s, "
                f"{100.0 * excess / self.period_s:+.1f} %) at acceleration {self.acceleration_mps2:g} m/s^2 and acceptance "
                f"radius {self.acceptance_radius_m:g} m; the slots drift by up to {self.max_drift_s:.2f} s over a lap "
                f"(slot {self.slot_s:.2f} s).\n"
                "A mission keeps the path but not the slot timing (the autopilot slows down at every waypoint); "
                "the planner's setpoint stream keeps both.")


def leg_lengths_m(xy_m: np.ndarray) -> np.ndarray:
    """|p_{n+1} - p_n| of every leg, cyclic, (N,)."""
    xy = np.asarray(xy_m, float)
    return np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)


def leg_speeds_mps(xy_m: np.ndarray, slot_s: float) -> np.ndarray:
    """The DO_CHANGE_SPEED of every leg: L_n / slot, so that each leg takes one slot (0: a hold)."""
    length = leg_lengths_m(xy_m)
    return np.where(length > STILL_M, length / slot_s, 0.0)


def _corner_caps(xy_m: np.ndarray, speed: np.ndarray, accel: float, radius_m: float) -> np.ndarray:
    """Corner speed cap at every pose from its turn angle, the acceptance radius and the acceleration."""
    xy = np.asarray(xy_m, float)
    out_dir = np.roll(xy, -1, axis=0) - xy
    in_dir = xy - np.roll(xy, 1, axis=0)
    n_out, n_in = np.hypot(*out_dir.T), np.hypot(*in_dir.T)
    moving = (n_out > STILL_M) & (n_in > STILL_M)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_t = np.where(moving, (out_dir * in_dir).sum(1) / (n_out * n_in), -1.0)
        half = np.sqrt(np.clip(0.5 * (1.0 + cos_t), 0.0, 1.0))  # cos(theta / 2)
        r = np.where(half >= 1.0 - 1e-12, np.inf, radius_m * half / (1.0 - half))
        cap = np.sqrt(accel * r)
    cap = np.minimum(cap, np.minimum(speed, np.roll(speed, 1)))
    return np.where(moving, cap, 0.0)


def _leg_time_s(length: float, v: float, v0: float, v1: float, accel: float) -> float:
    """Trapezoidal profile over ``length`` from v0 to v1, cruise at most v (v0, v1 <= v, reachable)."""
    d_acc, d_dec = (v * v - v0 * v0) / (2 * accel), (v * v - v1 * v1) / (2 * accel)
    if d_acc + d_dec <= length:
        return (v - v0) / accel + (v - v1) / accel + (length - d_acc - d_dec) / v
    peak = np.sqrt(max((2 * accel * length + v0 * v0 + v1 * v1) / 2, max(v0, v1) ** 2))
    return (peak - v0) / accel + (peak - v1) / accel


def predict_lap(xy_m: np.ndarray, slot_s: float, acceleration_mps2: float, acceptance_radius_m: float) -> LapTiming:
    """The steady lap of the mission (every leg at L_n / slot) as an autopilot would fly it."""
    length = leg_lengths_m(xy_m)
    speed = leg_speeds_mps(xy_m, slot_s)
    a = float(acceleration_mps2)
    c = _corner_caps(xy_m, speed, a, float(acceptance_radius_m))
    n = length.size
    for _ in range(3):  # around the loop: each pass can only lower speeds, two settle a cycle
        for k in range(n):  # forward: c_{k+1} reachable from c_k
            c[(k + 1) % n] = min(c[(k + 1) % n], np.sqrt(c[k] ** 2 + 2 * a * length[k]))
        for k in range(n - 1, -1, -1):  # backward: c_k can slow down to c_{k+1}
            c[k] = min(c[k], np.sqrt(c[(k + 1) % n] ** 2 + 2 * a * length[k]))
    t = np.array([slot_s if speed[k] == 0.0 else _leg_time_s(length[k], speed[k], c[k], c[(k + 1) % n], a) for k in range(n)])
    return LapTiming(length, speed, c, t, float(slot_s), a, float(acceptance_radius_m))
