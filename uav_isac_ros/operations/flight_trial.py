"""A flight trial: RotorPy flies a commanded trajectory for a few periods, judged at the slot times.

``fly`` feeds ``RotorPyVehicle`` (``flight/rotorpy_vehicle.py``) the commanded trajectory
(``model/commanded.CommandedTrajectory.state_at``) as setpoints at ``setpoint_rate_hz``, with one of three
feed-forwards (``FeedForward``): the position only (what a position-only setpoint stream gives), the position
and velocity (``setpoint`` + ``setpoint_velocity``), or position, velocity and acceleration
(``setpoint_trajectory``). The vehicle starts on the trajectory at t = 0 with the fed velocity. ``judge`` looks
at the periods from ``judge_from_period`` on (the first is the start-up transient): the error at every slot
time against the plan's pose, the flown tilt and horizontal speed, and the CRB (``eq:crb``) of every window of
``L`` slots from the positions flown at its slot times, bounded over the whole region D by the certificate
(``certify`` at tracking tolerance 0 on the flown positions: proven upper bounds and attained lower bounds).
Nothing here imports ROS; RotorPy only through ``RotorPyVehicle``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np

from uav_isac_ros.flight.rotorpy_vehicle import DEFAULT_AIRFRAME, DEFAULT_TILT_MAX_DEG, RotorPyVehicle, VehicleSetpoint
from uav_isac_ros.model.commanded import CommandedTrajectory


class FeedForward(str, Enum):
    """What the setpoint stream carries besides the position."""

    POSITION = "position"
    VELOCITY = "position+velocity"
    FULL = "position+velocity+acceleration"


@dataclass(frozen=True)
class Flight:
    """A flown trial: positions at every slot time (K, 2) from t = 0 (slot k at ``k * slot_s``), and per control
    sample after the first period's start: times (S,), tilt (S,) and horizontal speed (S,); the wall time."""

    slot_xy_m: np.ndarray
    sample_times_s: np.ndarray
    tilt_rad: np.ndarray
    speed_mps: np.ndarray
    simulated_s: float
    wall_s: float

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def setpoints(trajectory: CommandedTrajectory, feed: FeedForward, times_s: np.ndarray) -> tuple[np.ndarray, ...]:
    """(position, velocity, acceleration) (K, 2) each fed at ``times_s``: the trajectory's, with the parts the
    feed does not carry zero."""
    p, v, a = trajectory.state_at(np.asarray(times_s, float))
    if feed is FeedForward.POSITION:
        v = np.zeros_like(v)
    if feed is not FeedForward.FULL:
        a = np.zeros_like(a)
    return p, v, a


def fly(trajectory: CommandedTrajectory, feed: FeedForward, altitude_m: float, periods: int = 3,
        wind_mps=(0.0, 0.0), airframe: str = DEFAULT_AIRFRAME, tilt_max_deg: float = DEFAULT_TILT_MAX_DEG,
        setpoint_rate_hz: float = 100.0) -> Flight:
    """Fly ``periods`` periods of ``trajectory`` (setpoints held between updates at ``setpoint_rate_hz``, the
    vehicle's control rate too) and record the positions at the slot times and the tilt and speed after the
    first period. The slot duration must be a whole number of setpoint periods (it is for 4 s at 100 Hz)."""
    dt = 1.0 / float(setpoint_rate_hz)
    per_slot = int(round(trajectory.slot_s / dt))
    if not math.isclose(per_slot * dt, trajectory.slot_s, rel_tol=0.0, abs_tol=1e-9):
        raise ValueError(f"the slot ({trajectory.slot_s} s) is not a whole number of setpoint periods ({dt} s)")
    slots = periods * trajectory.num_slots
    steps = slots * per_slot
    times = np.arange(steps) * dt
    p, v, a = setpoints(trajectory, feed, times)
    vehicle = RotorPyVehicle(airframe, wind_mps, tilt_max_deg, initial_position_m=(*p[0], altitude_m),
                             initial_velocity_mps=(*v[0], 0.0), control_rate_hz=setpoint_rate_hz)
    slot_xy = np.empty((slots + 1, 2))
    slot_xy[0] = p[0]
    first = trajectory.num_slots * per_slot  # samples from the start of the second period
    tilt, speed = np.empty(steps - first), np.empty(steps - first)
    t0 = time.perf_counter()
    for k in range(steps):
        state = vehicle.step(VehicleSetpoint.horizontal(p[k], v[k], a[k], altitude_m), dt)
        if (k + 1) % per_slot == 0:
            slot_xy[(k + 1) // per_slot] = state.position_m[:2]
        if k >= first:
            tilt[k - first], speed[k - first] = state.tilt_rad, state.speed_mps
    wall = time.perf_counter() - t0
    return Flight(slot_xy, times[first:] + dt, tilt, speed, steps * dt, wall)


@dataclass(frozen=True)
class FlownCrb:
    """The whole-region CRB of every judged window from its flown positions: proven upper bounds (W,) and
    attained lower bounds (W,), the windows' global start slots (W,), the limit."""

    start_slots: np.ndarray
    upper_bound_m2: np.ndarray
    lower_bound_m2: np.ndarray
    limit_m2: float

    @property
    def windows_over(self) -> int:
        """Windows whose CRB provably exceeds the limit (attained at a point of D)."""
        return int(np.sum(self.lower_bound_m2 > self.limit_m2))

    @property
    def windows_not_proven(self) -> int:
        """Windows whose upper bound is above the limit (over it, or undecided)."""
        return int(np.sum(self.upper_bound_m2 > self.limit_m2))


def flown_crb(scenario, flown_xy_m: np.ndarray, first_slot: int, last_start_slot: int) -> FlownCrb:
    """Certify every window starting at global slots ``first_slot .. last_start_slot`` from the flown positions
    ``flown_xy_m`` (K, 2) (global slot k at row k; a window uses rows k .. k+L-1, no wrap). The certificate works
    on an N-pose loop, so blocks of N flown rows are certified at the start slots whose windows do not wrap."""
    from uav_isac_ros.certificate import certify
    from uav_isac_ros.scenario import model_of

    sc = scenario.with_updates(tracking_tolerance_m=0.0)
    model = model_of(sc)
    n, window = model.num_slots, model.localization_slots
    starts = np.arange(first_slot, last_start_slot + 1)
    if starts.size == 0 or last_start_slot + window > flown_xy_m.shape[0]:
        raise ValueError("no judged window, or a judged window runs past the flight")
    upper, lower = np.full(starts.size, np.nan), np.full(starts.size, np.nan)
    done = np.zeros(starts.size, bool)
    while not done.all():
        k0 = int(starts[~done][0])
        base = min(k0, flown_xy_m.shape[0] - n)  # the block of N rows the windows are read from
        local = starts - base
        take = ~done & (local >= 0) & (local <= n - window)
        cert = certify(model, sc.region, flown_xy_m[base:base + n], limit_m2=model.crb_max_m2, tolerance=1e-3,
                       slots=local[take], tracking_tolerance_m=0.0)
        upper[take] = cert.per_slot_upper_bound_m2[local[take]]
        lower[take] = cert.per_slot_lower_bound_m2[local[take]]
        done |= take
    return FlownCrb(starts, upper, lower, float(model.crb_max_m2))


@dataclass(frozen=True)
class Verdict:
    """A flight judged from ``judge_from_period``: slot-time errors (max, median), max tilt (deg), max speed,
    the flown CRB."""

    max_error_m: float
    median_error_m: float
    max_tilt_deg: float
    max_speed_mps: float
    crb: FlownCrb

    def to_dict(self) -> dict:
        c = self.crb
        return {"max_error_m": self.max_error_m, "median_error_m": self.median_error_m, "max_tilt_deg": self.max_tilt_deg,
                "max_speed_mps": self.max_speed_mps, "windows_judged": int(c.start_slots.size),
                "windows_over_xi": c.windows_over, "windows_not_proven": c.windows_not_proven,
                "worst_flown_crb_m2": float(np.max(c.lower_bound_m2)),
                "worst_flown_crb_upper_bound_m2": float(np.max(c.upper_bound_m2)), "xi_m2": c.limit_m2}


def judge(scenario, trajectory: CommandedTrajectory, flight: Flight, judge_from_period: int = 1) -> Verdict:
    """Errors at the slot times of periods ``judge_from_period ..`` (global slots ``c N .. K-1``) against the
    plan's poses, tilt and speed over the same time, and the flown CRB of every window inside it."""
    n = trajectory.num_slots
    k = np.arange(judge_from_period * n, flight.slot_xy_m.shape[0])
    err = np.hypot(*(flight.slot_xy_m[k] - trajectory.xy_m[k % n]).T)
    judged = flight.sample_times_s >= judge_from_period * trajectory.period_s
    window = scenario.localization_slots
    crb = flown_crb(scenario, flight.slot_xy_m, judge_from_period * n, flight.slot_xy_m.shape[0] - window)
    return Verdict(float(err.max()), float(np.median(err)), float(np.degrees(flight.tilt_rad[judged].max())),
                   float(flight.speed_mps[judged].max()), crb)
