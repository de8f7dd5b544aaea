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

A plan with ``max_acceleration_mps2`` (its commanded path the periodic cubic spline, CONTRACT section 6) is
timed at its limits (``predict_lap(..., speed_cap_mps=...)``): the acceleration is the plan's A, and a leg
may cruise faster than L_n / slot, to make up what its corners cost, up to the spline's proven speed bound
on that segment (``model/commanded.py``; at most ``max_speed_mps`` for a proven plan): the cruise speed is
the lowest that flies the leg in one slot, or that bound when none does. The profile then never goes above
the plan's speed and acceleration limits. Without ``speed_cap_mps`` (the seed's linear path) a leg cruises
at L_n / slot.

Jerk limits, wind and the cut corners' shorter paths are left out: it says how far the timing goes,
not where the vehicle is. The slots drift by the difference between when pose n is reached and
``n * slot``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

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
    cruise_speed_mps: Optional[np.ndarray] = None  # (N,) with speed caps: each leg's cruise (else leg_speed_mps)
    speed_cap_mps: Optional[np.ndarray] = None  # (N,) the caps (the spline's proven speed bound per segment)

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
        if self.speed_cap_mps is not None:
            return (f"predicted lap {self.lap_s:.2f} s against the period {self.period_s:.2f} s ({excess:+.2f} s, "
                    f"{100.0 * excess / self.period_s:+.1f} %) at the plan's limits: acceleration "
                    f"{self.acceleration_mps2:g} m/s^2, each leg cruising at most at the commanded spline's proven speed "
                    f"bound on it (up to {float(np.max(self.speed_cap_mps)):.2f} m/s; cruise up to "
                    f"{float(np.max(self.cruise_speed_mps)):.2f} m/s), acceptance radius {self.acceptance_radius_m:g} m; "
                    f"the slots drift by up to {self.max_drift_s:.2f} s over a lap (slot {self.slot_s:.2f} s).\n"
                    "A mission keeps the path but not the slot timing (the autopilot slows down at every waypoint); "
                    "the trajectory server's setpoint stream keeps both.")
        return (f"predicted lap {self.lap_s:.2f} s against the period {self.period_s:.2f} s ({excess:+.2f} s, "
                f"{100.0 * excess / self.period_s:+.1f} %) at acceleration {self.acceleration_mps2:g} m/s^2 and acceptance "
                f"radius {self.acceptance_radius_m:g} m; the slots drift by up to {self.max_drift_s:.2f} s over a lap "
                f"(slot {self.slot_s:.2f} s).\n"
                "A mission keeps the path but not the slot timing (the autopilot slows down at every waypoint); "
                "the trajectory server's setpoint stream keeps both.")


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


def _cruise_for_one_slot(length: float, v0: float, v1: float, accel: float, slot_s: float, cap: float, floor: float) -> float:
    """The lowest cruise speed in [floor, cap] whose trapezoid from v0 to v1 covers ``length`` in ``slot_s``; ``cap`` when
    none does. With a cruise v reached, the time is (v - v0 - v1)/a + (L + (v0^2 + v1^2)/(2a))/v, decreasing in v:
    the lower root of v^2 - (v0 + v1 + a slot) v + a (L + (v0^2 + v1^2)/(2a)) = 0."""
    if _leg_time_s(length, floor, v0, v1, accel) <= slot_s:
        return floor
    b = v0 + v1 + accel * slot_s
    k = accel * length + 0.5 * (v0 * v0 + v1 * v1)
    disc = b * b - 4.0 * k
    if disc < 0.0:
        return cap
    v = 0.5 * (b - np.sqrt(disc))
    return float(min(cap, max(floor, v))) if v * v <= k else cap  # beyond sqrt(k) the cruise is not reached


def predict_lap(xy_m: np.ndarray, slot_s: float, acceleration_mps2: float, acceptance_radius_m: float,
                speed_cap_mps: Optional[np.ndarray] = None) -> LapTiming:
    """The steady lap of the mission as an autopilot would fly it: every leg at L_n / slot, or, with
    ``speed_cap_mps`` (N,) (a spline plan's proven per-segment speed bounds), each leg at the lowest cruise speed
    in [L_n / slot, cap_n] that flies it in one slot (cap_n when none does)."""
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
    if speed_cap_mps is None:
        t = np.array([slot_s if speed[k] == 0.0 else _leg_time_s(length[k], speed[k], c[k], c[(k + 1) % n], a)
                      for k in range(n)])
        return LapTiming(length, speed, c, t, float(slot_s), a, float(acceptance_radius_m))
    cap = np.maximum(np.asarray(speed_cap_mps, float).reshape(n), speed)  # a cap is >= L_n / slot (mean value)
    cruise = np.array([0.0 if speed[k] == 0.0 else
                       _cruise_for_one_slot(length[k], c[k], c[(k + 1) % n], a, slot_s, cap[k], speed[k]) for k in range(n)])
    t = np.array([slot_s if speed[k] == 0.0 else _leg_time_s(length[k], cruise[k], c[k], c[(k + 1) % n], a)
                  for k in range(n)])
    return LapTiming(length, speed, c, t, float(slot_s), a, float(acceptance_radius_m), cruise, cap)
