"""The commanded trajectory p(t) of a plan: linear between poses, or the periodic cubic spline (CONTRACT 6).

A plan's N poses ``p_n`` sit at the slot times ``n*delta`` of a period ``T = N*delta`` and repeat with
it. Two ways to fly between them:

- ``linear`` (the seed's model, Section II): ``p(t) = p_n + (t - n delta) (p_{n+1} - p_n) / delta`` on
  segment n. The velocity is the leg velocity and jumps at every pose (an unbounded acceleration).
- ``cubic_spline``: the periodic cubic spline through the poses, ``p``, ``p'`` and ``p''`` continuous,
  also across the loop's closure. Its second derivatives at the poses solve the cyclic tridiagonal system

      M_{n-1} + 4 M_n + M_{n+1} = 6 (p_{n+1} - 2 p_n + p_{n-1}) / delta^2,

  whose matrix is circulant, so ``M = A p`` and the pose velocities
  ``v_n = (p_{n+1} - p_n)/delta - delta (2 M_n + M_{n+1}) / 6 = V p`` are *linear in the poses*
  (``spline_acceleration_matrix``, ``spline_velocity_matrix``): a planner constrains them directly.

A spline segment is stored (and streamed) as the cubic Hermite curve with the end positions and end
velocities ``(p_n, v_n), (p_{n+1}, v_{n+1})``, so position and velocity are continuous by construction
whatever rounding did to ``v``. In Bezier form its control points are ``p_n, p_n + delta v_n / 3,
p_{n+1} - delta v_{n+1} / 3, p_{n+1}``. Hence, on segment n:

- the velocity is the quadratic Bezier curve with control points
  ``c0 = v_n, c1 = 3 (p_{n+1} - p_n)/delta - v_n - v_{n+1}, c2 = v_{n+1}``; it lies in their convex hull,
  so ``|p'(t)| <= max(|c0|, |c1|, |c2|)`` at every t of the segment (a bound, not a sample);
- the acceleration is linear in t between ``a0 = 6 (p_{n+1} - p_n)/delta^2 - (4 v_n + 2 v_{n+1})/delta``
  and ``a1 = -6 (p_{n+1} - p_n)/delta^2 + (2 v_n + 4 v_{n+1})/delta``, so ``max |p''| = max(|a0|, |a1|)``
  exactly (for the exact spline a0 = M_n, a1 = M_{n+1}).

Both bounds are convex in the control points, which are linear in the poses: ``|c_i| <= V`` and
``|M_n| <= A`` are second-order-cone constraints of the plan. Evaluated in floating point here they are
widened by a relative ``BOUND_SAFETY`` so that rounding never makes them under-state the true value.
Times are seconds from the period start (any real: the trajectory is periodic); nothing here imports ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property, lru_cache

import numpy as np

# Relative widening of every bound computed in floating point: the norms of a few sums of O(1) terms
# are off by far less than 1e-12 relative; 1e-9 is the certificate's own safety factor.
BOUND_SAFETY = 1.0 + 1e-9


class Interpolation(str, Enum):
    """How the commanded position moves between poses (PLAN.json ``trajectory.interpolation``)."""

    LINEAR = "linear"
    CUBIC_SPLINE = "cubic_spline"


def hermite_end_accelerations(p0, v0, p1, v1, T):
    """(a0, a1): the acceleration at the start and the end of the cubic Hermite curve from (p0, v0) to (p1, v1) in
    time T (the spline's segments, the trajectory server's transfers; broadcasts over leading axes)."""
    d = p1 - p0
    return 6.0 * d / T**2 - (4.0 * v0 + 2.0 * v1) / T, -6.0 * d / T**2 + (2.0 * v0 + 4.0 * v1) / T


def hermite_state(p0, v0, a0, a1, T, tau):
    """(position, velocity, acceleration) at time ``tau`` into the cubic from (p0, v0) with end accelerations
    (a0, a1) over T (its jerk (a1 - a0) / T is constant)."""
    jerk = (a1 - a0) / T
    return (p0 + v0 * tau + a0 * tau**2 / 2.0 + jerk * tau**3 / 6.0, v0 + a0 * tau + jerk * tau**2 / 2.0,
            a0 + jerk * tau)


def _circulant(first_column: np.ndarray) -> np.ndarray:
    """The circulant matrix C with ``C[i, j] = first_column[(i - j) mod N]``."""
    n = first_column.shape[0]
    idx = (np.arange(n)[:, None] - np.arange(n)[None, :]) % n
    return first_column[idx]


def _read_only_cache(build):
    """Each (num_slots, slot_s) map is built once (a dense N x N solve; the SCP's subproblems, the exact check and
    every start ask again) and shared read-only."""
    @lru_cache(maxsize=64)
    def cached(num_slots: int, slot_s: float) -> np.ndarray:
        out = build(int(num_slots), float(slot_s))
        out.flags.writeable = False
        return out

    cached.__doc__ = build.__doc__
    return cached


@_read_only_cache
def spline_acceleration_matrix(num_slots: int, slot_s: float) -> np.ndarray:
    """A (N, N) with ``M = A @ p`` (per axis): the periodic cubic spline's second derivatives at the poses.

    Solves ``M_{n-1} + 4 M_n + M_{n+1} = 6 (p_{n+1} - 2 p_n + p_{n-1}) / delta^2`` (cyclic). Both sides are
    circulant, so A is the circulant whose eigenvalues are ``6 (2 cos w - 2) / (delta^2 (4 + 2 cos w))``;
    it is computed by a dense solve (N is at most a few hundred) for exactness of the linear map.
    """
    n = int(num_slots)
    if n < 3:
        raise ValueError(f"num_slots: a periodic cubic spline needs at least 3 poses, got {n}")
    c = np.zeros(n)
    c[0], c[1], c[-1] = 4.0, 1.0, 1.0
    d2 = np.zeros(n)
    d2[0], d2[1], d2[-1] = -2.0, 1.0, 1.0
    return np.linalg.solve(_circulant(c), _circulant(d2)) * (6.0 / slot_s**2)


@_read_only_cache
def spline_velocity_matrix(num_slots: int, slot_s: float) -> np.ndarray:
    """V (N, N) with ``v = V @ p`` (per axis): the periodic cubic spline's velocity at every pose,
    ``v_n = (p_{n+1} - p_n)/delta - delta (2 M_n + M_{n+1}) / 6``."""
    n = int(num_slots)
    a = spline_acceleration_matrix(n, slot_s)
    forward = np.roll(np.eye(n), 1, axis=1) - np.eye(n)  # (p_{n+1} - p_n)
    return forward / slot_s - slot_s * (2.0 * a + np.roll(a, -1, axis=0)) / 6.0


@_read_only_cache
def hodograph_middle_matrix(num_slots: int, slot_s: float) -> np.ndarray:
    """H (N, N) with ``c1 = H @ p``: the middle velocity control point of every spline segment,
    ``3 (p_{n+1} - p_n)/delta - v_n - v_{n+1}`` (the outer ones are the pose velocities ``V @ p``)."""
    n = int(num_slots)
    v = spline_velocity_matrix(n, slot_s)
    forward = np.roll(np.eye(n), 1, axis=1) - np.eye(n)
    return 3.0 * forward / slot_s - v - np.roll(v, -1, axis=0)


@dataclass(frozen=True)
class CommandedTrajectory:
    """One period of the commanded trajectory: poses ``xy_m`` (N, 2) at ``n * slot_s`` and how to fly
    between them. ``pose_velocities_mps`` (N, 2) is p'(n delta) for a spline (the Hermite end velocities);
    for ``linear`` it is the leg velocity flown from pose n (the velocity just after the pose)."""

    xy_m: np.ndarray
    slot_s: float
    interpolation: Interpolation
    pose_velocities_mps: np.ndarray = field(repr=False)

    # --- construction -------------------------------------------------------------------------------
    @classmethod
    def linear(cls, xy_m, slot_s: float) -> "CommandedTrajectory":
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        return cls(xy, float(slot_s), Interpolation.LINEAR, (np.roll(xy, -1, axis=0) - xy) / slot_s)

    @classmethod
    def spline(cls, xy_m, slot_s: float) -> "CommandedTrajectory":
        """The periodic cubic spline through the poses."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        return cls(xy, float(slot_s), Interpolation.CUBIC_SPLINE, spline_velocity_matrix(xy.shape[0], slot_s) @ xy)

    @classmethod
    def hermite(cls, xy_m, velocities_mps, slot_s: float) -> "CommandedTrajectory":
        """A spline given by its pose velocities (as ``trajectory_timed`` or PLAN.json carry them)."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        v = np.asarray(velocities_mps, float).reshape(xy.shape)
        return cls(xy, float(slot_s), Interpolation.CUBIC_SPLINE, v)

    @classmethod
    def from_poses(cls, xy_m, slot_s: float, interpolation) -> "CommandedTrajectory":
        kind = Interpolation(interpolation)
        return cls.spline(xy_m, slot_s) if kind is Interpolation.CUBIC_SPLINE else cls.linear(xy_m, slot_s)

    # --- shape --------------------------------------------------------------------------------------
    @property
    def num_slots(self) -> int:
        return int(self.xy_m.shape[0])

    @property
    def period_s(self) -> float:
        return self.num_slots * self.slot_s

    @cached_property
    def _next_xy_m(self) -> np.ndarray:
        return np.roll(self.xy_m, -1, axis=0)

    @cached_property
    def _next_velocities_mps(self) -> np.ndarray:
        return np.roll(self.pose_velocities_mps, -1, axis=0)

    @cached_property
    def _segment_accelerations_mps2(self) -> tuple[np.ndarray, np.ndarray]:
        """(a0, a1) (N, 2) each: p'' at the start and at the end of every segment (zero for linear)."""
        if self.interpolation is Interpolation.LINEAR:
            zero = np.zeros_like(self.xy_m)
            return zero, zero
        return hermite_end_accelerations(self.xy_m, self.pose_velocities_mps, self._next_xy_m,
                                         self._next_velocities_mps, self.slot_s)

    @property
    def pose_accelerations_mps2(self) -> np.ndarray:
        """p''(n delta) (N, 2): the start of segment n (PLAN.json ``ax_mps2``/``ay_mps2``; 0 for linear)."""
        return self._segment_accelerations_mps2[0]

    # --- evaluation ---------------------------------------------------------------------------------
    def segment_at(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(segment index n, time into it in [0, delta)) for times from the period start (periodic)."""
        phase = np.mod(np.asarray(t_s, float), self.period_s)
        n = np.minimum(np.floor(phase / self.slot_s).astype(int), self.num_slots - 1)
        return n, np.clip(phase - n * self.slot_s, 0.0, self.slot_s)

    def state_at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at time(s) t from the period start: (2,) each for a scalar,
        (k, 2) each for an array. Vectorized; one segment lookup."""
        scalar = np.ndim(t_s) == 0
        n, tau = self.segment_at(np.atleast_1d(t_s))
        p0, p1 = self.xy_m[n], self._next_xy_m[n]
        if self.interpolation is Interpolation.LINEAR:
            v = (p1 - p0) / self.slot_s
            p = p0 + tau[:, None] * v
            a = np.zeros_like(p)
        else:
            a0, a1 = (x[n] for x in self._segment_accelerations_mps2)
            p, v, a = hermite_state(p0, self.pose_velocities_mps[n], a0, a1, self.slot_s, tau[:, None])
            # the segment's end is exactly the next pose (Hermite end condition), whatever rounding did above
            at_end = tau >= self.slot_s
            p = np.where(at_end[:, None], p1, p)
        if scalar:
            return p[0], v[0], a[0]
        return p, v, a

    # --- proven bounds ------------------------------------------------------------------------------
    @property
    def velocity_control_points_mps(self) -> np.ndarray:
        """(N, 3, 2): the quadratic Bezier control points of p' on every segment (linear: the leg velocity
        three times)."""
        if self.interpolation is Interpolation.LINEAR:
            leg = (self._next_xy_m - self.xy_m) / self.slot_s
            return np.stack([leg, leg, leg], axis=1)
        v0, v1 = self.pose_velocities_mps, self._next_velocities_mps
        c1 = 3.0 * (self._next_xy_m - self.xy_m) / self.slot_s - v0 - v1
        return np.stack([v0, c1, v1], axis=1)

    @property
    def speed_bound_mps(self) -> np.ndarray:
        """(N,): an upper bound of |p'(t)| on every segment, proven (convex hull of the hodograph's
        control points), widened by ``BOUND_SAFETY`` against rounding. For ``linear``: the leg speed."""
        return np.max(np.linalg.norm(self.velocity_control_points_mps, axis=2), axis=1) * BOUND_SAFETY

    @property
    def acceleration_bound_mps2(self) -> np.ndarray:
        """(N,): the maximum of |p''(t)| on every segment (exact: p'' is linear in t there), widened by
        ``BOUND_SAFETY``. For ``linear``: 0 on a segment whose velocity equals both neighbours', else inf
        (the velocity jumps at a pose)."""
        if self.interpolation is Interpolation.LINEAR:
            leg = (self._next_xy_m - self.xy_m) / self.slot_s
            jumps = np.any(leg != np.roll(leg, 1, axis=0), axis=1) | np.any(leg != np.roll(leg, -1, axis=0), axis=1)
            return np.where(jumps, np.inf, 0.0)
        a0, a1 = self._segment_accelerations_mps2
        return np.maximum(np.linalg.norm(a0, axis=1), np.linalg.norm(a1, axis=1)) * BOUND_SAFETY

    @property
    def max_speed_bound_mps(self) -> float:
        return float(np.max(self.speed_bound_mps))

    @property
    def max_acceleration_bound_mps2(self) -> float:
        return float(np.max(self.acceleration_bound_mps2))
