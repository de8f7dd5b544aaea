"""The commanded position along a periodic trajectory, and the warm start of a plan switch.

A trajectory of N poses with slot length delta and period start t0 (the Path's
``header.stamp``) commands, at time t, the linear interpolation between pose n and
pose n+1 (cyclically: pose N-1 goes back to pose 0), with ``n = floor(phase/delta)``
and ``phase = (t - t0) mod (N*delta)``. Since every pose pair is at most
``delta*V`` apart, the commanded position never moves faster than V, and since
Omega is convex it stays in Omega.

A continuous switch at time ts: the new trajectory starts at ts with pose 0 =
p_old(ts); its warm start is the old loop sampled from ts, ``p_old(ts + n*delta_new)``.
Times are integer nanoseconds (ROS stamps); nothing here imports ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import numpy as np

from .commanded import CommandedTrajectory, Interpolation

NS_PER_S = 1_000_000_000


def headings_rad(xy_m: np.ndarray) -> np.ndarray:
    """Yaw of each pose toward the next one (cyclic: the last points at the first), (N,).

    A pose whose next pose coincides with it keeps the previous heading (0 if none).
    """
    xy = np.asarray(xy_m, float)
    d = np.roll(xy, -1, axis=0) - xy
    yaw = np.arctan2(d[:, 1], d[:, 0])
    still = np.hypot(d[:, 0], d[:, 1]) <= 1e-9
    for n in np.flatnonzero(still):
        yaw[n] = yaw[n - 1] if n > 0 and not still[n - 1] else 0.0
    return yaw


def leg_velocities_mps(xy_m: np.ndarray, slot_s: float) -> np.ndarray:
    """(p_{n+1} - p_n) / slot for every pose, cyclic, (N, 2): the constant velocity commanded during slot n
    (the derivative of the linear interpolation above; ``setpoint_velocity``, the export's leg speeds)."""
    xy = np.asarray(xy_m, float).reshape(-1, 2)
    return (np.roll(xy, -1, axis=0) - xy) / slot_s


@dataclass(frozen=True)
class Loop:
    """A periodic trajectory in time: poses ``xy_m`` (N, 2), pose n at ``start_ns + n*slot_s``, flown as
    ``interpolation`` says (linear by default; a spline may carry its pose velocities, as received)."""

    xy_m: np.ndarray
    start_ns: int
    slot_s: float
    interpolation: Interpolation = Interpolation.LINEAR
    pose_velocities_mps: Optional[np.ndarray] = None

    @cached_property
    def commanded(self) -> CommandedTrajectory:
        """The commanded trajectory of one period (model/commanded.py), times from ``start_ns``."""
        if Interpolation(self.interpolation) is Interpolation.LINEAR:
            return CommandedTrajectory.linear(self.xy_m, self.slot_s)
        if self.pose_velocities_mps is not None:
            return CommandedTrajectory.hermite(self.xy_m, self.pose_velocities_mps, self.slot_s)
        return CommandedTrajectory.spline(self.xy_m, self.slot_s)

    def state_at(self, t_ns) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) commanded at integer-nanosecond time(s): (2,) each for a
        scalar, (k, 2) each for an array (the phase is taken in integer nanoseconds, then seconds)."""
        phase_ns = np.mod(np.asarray(t_ns, dtype=np.int64) - int(self.start_ns), self.period_ns)
        return self.commanded.state_at(phase_ns / NS_PER_S)

    @property
    def num_slots(self) -> int:
        return int(self.xy_m.shape[0])

    @property
    def period_ns(self) -> float:
        return self.num_slots * self.slot_s * NS_PER_S

    def _segment(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(slot index n, fraction in [0, 1) of the way to pose n+1) for each time."""
        phase = np.mod(np.asarray(t_ns, dtype=np.int64) - int(self.start_ns), self.period_ns)
        s = phase / (self.slot_s * NS_PER_S)
        n = np.minimum(np.floor(s).astype(int), self.num_slots - 1)
        return n, np.clip(s - n, 0.0, 1.0)

    def position_at(self, t_ns) -> np.ndarray:
        """The commanded position(s) at integer-nanosecond time(s): (2,) for a scalar, (k, 2) for an array."""
        if Interpolation(self.interpolation) is not Interpolation.LINEAR:
            return self.state_at(t_ns)[0]
        n, f = self._segment(np.atleast_1d(t_ns))
        xy = self.xy_m
        p = (1.0 - f)[:, None] * xy[n] + f[:, None] * xy[(n + 1) % self.num_slots]
        return p[0] if np.ndim(t_ns) == 0 else p

    @cached_property
    def headings_rad(self) -> np.ndarray:
        """Yaw of every segment, (N,): computed once per loop (the setpoint timer asks at 10 Hz)."""
        return headings_rad(self.xy_m)

    def heading_at(self, t_ns: int) -> float:
        """The yaw of the segment flown at time t (toward the next pose), radians."""
        return self.pose_at(t_ns)[1]

    def pose_at(self, t_ns: int) -> tuple[np.ndarray, float]:
        """(commanded position (2,), yaw of the segment flown) at time t, from one slot lookup."""
        n, f = self._segment(np.atleast_1d(t_ns))
        p = (1.0 - f[0]) * self.xy_m[n[0]] + f[0] * self.xy_m[(n[0] + 1) % self.num_slots]
        return p, float(self.headings_rad[n[0]])

    def resampled(self, t0_ns: int, num_slots: int, slot_s: float) -> np.ndarray:
        """``p(t0 + n*slot_s)`` for n = 0..num_slots-1: this loop seen from t0 with another slot grid, (num_slots, 2).

        With the same slot and N, consecutive samples are chords of this loop over one slot, so
        they keep its speed limit; every sample is a convex combination of two poses, so it stays
        in any convex set that holds the poses (Omega).
        """
        t = int(t0_ns) + np.round(np.arange(num_slots) * slot_s * NS_PER_S).astype(np.int64)
        return self.position_at(t)

    def next_pose_time(self, not_before_ns: int) -> int:
        """The first pose time ``start + n*slot`` (any period) at or after ``not_before_ns``: a switch there
        makes the re-sampled loop (same slot) the old poses themselves, shifted."""
        slot_ns = self.slot_s * NS_PER_S
        k = np.ceil((int(not_before_ns) - int(self.start_ns)) / slot_ns)
        return int(self.start_ns + round(k * slot_ns))


def slots_at(times_ns: np.ndarray, start_ns: int, slot_s: float, num_slots: int,
             pose_offsets_ns: Optional[np.ndarray] = None) -> np.ndarray:
    """The slot each time falls in, ``floor(((t - start) mod T) / slot)`` with ``T = N * slot`` (times
    before the start wrap too), (P,) int (CONTRACT section 3).

    With ``pose_offsets_ns`` (pose stamps - start, as a Path carries them: start + n*slot rounded to
    whole nanoseconds) the slot boundaries are those stamps, so a time stamped exactly at pose n gets
    slot n even when the slot is not a whole number of nanoseconds.
    """
    t = np.asarray(times_ns, dtype=np.int64).reshape(-1)
    period_ns = num_slots * slot_s * NS_PER_S
    phase = np.fmod((t - np.int64(start_ns)).astype(float), period_ns)
    phase = np.where(phase < 0, phase + period_ns, phase)
    if pose_offsets_ns is None:
        n = np.floor_divide(phase, slot_s * NS_PER_S).astype(np.int64)
    else:
        n = np.searchsorted(np.asarray(pose_offsets_ns), phase, side="right") - 1
    return np.clip(n, 0, num_slots - 1).astype(np.int64)


@dataclass(frozen=True)
class TimedTrajectory:
    """A periodic trajectory as the planner's messages carry it: the loop's poses and timing, its altitude
    and headings; from a Path the pose stamps as received (which set the slot boundaries), from
    ``trajectory_timed`` the leg velocities."""

    xy_m: np.ndarray  # (N, 2)
    altitude_m: float
    start_ns: int  # period start (header.stamp)
    slot_s: float
    headings_rad: np.ndarray  # (N,)
    pose_offsets_ns: Optional[np.ndarray] = None  # (N,) pose stamps - start, as received (whole ns)
    velocities_mps: Optional[np.ndarray] = None  # (N, 2): leg n's constant velocity, pose n to pose n+1 (cyclic)

    @property
    def num_slots(self) -> int:
        return int(self.xy_m.shape[0])

    @property
    def period_s(self) -> float:
        return self.num_slots * self.slot_s

    def loop(self) -> Loop:
        """The commanded position in time (linear between poses, cyclic)."""
        return Loop(self.xy_m, self.start_ns, self.slot_s)

    def slot_at(self, t_ns: int) -> int:
        """The slot a time falls in (``slots_at``, with the Path's pose stamps as slot boundaries)."""
        return int(slots_at(np.array([t_ns]), self.start_ns, self.slot_s, self.num_slots, self.pose_offsets_ns)[0])
