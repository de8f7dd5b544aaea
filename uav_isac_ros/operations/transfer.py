"""Curves the trajectory server flies off the loop: the transfer onto it and the stop of a hold, with proven
speed and acceleration bounds (CONTRACT section 6, "The trajectory server").

Every such curve is a cubic Hermite piece: position p0, velocity v0 at t0; position p1, velocity v1 at
t0 + T. With s = (t - t0)/T in [0, 1] its velocity is the quadratic Bezier curve (the hodograph)

    q(s) = c0 (1-s)^2 + 2 c1 s (1-s) + c2 s^2,   c0 = v0,  c1 = 3 (p1 - p0)/T - v0 - v1,  c2 = v1,

and its acceleration is linear in s, from ``a0 = 6 (p1-p0)/T^2 - (4 v0 + 2 v1)/T`` to
``a1 = -6 (p1-p0)/T^2 + (2 v0 + 4 v1)/T`` (the formulas of model/commanded.py's spline segments).

**The proof of the limits** (a bound, never a sample):

- acceleration: a linear function of s attains its largest norm at an end, so
  ``max_t |p''(t)| = max(|a0|, |a1|)`` exactly;
- speed: restricted to a sub-interval [s_a, s_b], q is again a quadratic Bezier curve whose control points
  are ``q(s_a), q(s_a) + (s_b - s_a) q'(s_a) / 2, q(s_b)`` (exact: q' is linear), and a Bezier curve lies in
  the convex hull of its control points, so ``|q(s)| <= max`` of their norms there. Splitting [0, 1] into
  ``SPEED_PIECES`` equal sub-intervals tightens the hull bound (it converges quadratically to the true
  maximum: for a rest-to-rest transfer the 3 d/T of the undivided hull becomes the exact 1.5 d/T).

Both bounds are evaluated in floating point and widened by model/commanded.py's ``BOUND_SAFETY``; a curve
is accepted only if ``speed_bound <= V`` and ``acceleration_bound <= A``.

**The transfer** from (p0, v0) at t0 onto a loop joins it at t_j = t0 + T with the loop's position and
velocity there, ``(p1, v1) = loop.state_at(t_j)`` (so position and velocity are continuous at the join).
The duration is searched upward: a geometric grid of T (vectorized over the grid: one loop evaluation),
the first T whose bounds hold, then a bisection between it and the grid point before it that keeps the
invariant "the upper end is proven" (the result is always a proven T, the loop need not make
feasibility monotone in T). A start velocity above V is scaled down to V (the first setpoint must obey the
limit). If no duration on the grid is proven (large end velocities pointing apart), the transfer first
stops within A along v0 (a Hermite piece with constant deceleration, see ``stop_piece``) and then searches
from rest, which is proven for a long enough T whenever the loop's speed is at most V (the hodograph from
rest tends to ``v1 (3 s^2 - 2 s)``, of norm <= |v1|). Nothing here imports ROS; times are integer ns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.commanded import BOUND_SAFETY, hermite_end_accelerations, hermite_state
from uav_isac_ros.model.loop import NS_PER_S, Loop

SPEED_PIECES = 16  # sub-intervals of the hodograph's hull bound
GRID_POINTS = 240  # durations tried (geometric) before refining
GRID_MIN_S = 0.05
REFINE_STEPS = 24  # bisection steps between the first proven grid point and the one before
ACCEPT_MARGIN = 1.0 - 1e-12  # a bound recomputed for one piece may differ from the batch's by an ulp


@dataclass(frozen=True)
class HermitePiece:
    """A cubic from (p0, v0) at ``t0_ns`` to (p1, v1) at ``t0_ns + duration_s``; before t0 it is at
    (p0, v0), after its end it holds p1 (with velocity v1: a caller switches to what follows)."""

    t0_ns: int
    duration_s: float
    p0: np.ndarray
    v0: np.ndarray
    p1: np.ndarray
    v1: np.ndarray

    @property
    def end_ns(self) -> int:
        return int(self.t0_ns + round(self.duration_s * NS_PER_S))

    def state_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) (2,) each at t (clamped to the piece)."""
        T = self.duration_s
        if T <= 0:
            return self.p1.copy(), self.v1.copy(), np.zeros(2)
        tau = min(max((int(t_ns) - self.t0_ns) / NS_PER_S, 0.0), T)
        a0, a1 = end_accelerations(self.p0, self.v0, self.p1, self.v1, T)
        return hermite_state(self.p0, self.v0, a0, a1, T, tau)

    @property
    def speed_bound_mps(self) -> float:
        return float(speed_bounds(self.p0, self.v0, self.p1[None], self.v1[None], np.array([self.duration_s]))[0])

    @property
    def acceleration_bound_mps2(self) -> float:
        return float(acceleration_bounds(self.p0, self.v0, self.p1[None], self.v1[None], np.array([self.duration_s]))[0])


def end_accelerations(p0, v0, p1, v1, T):
    """(a0, a1): the Hermite cubic's acceleration at its start and end (broadcasts over leading axes)."""
    T = np.asarray(T, float)[..., None] if np.ndim(T) else T
    return hermite_end_accelerations(p0, v0, p1, v1, T)


def acceleration_bounds(p0, v0, p1, v1, T) -> np.ndarray:
    """(K,): max |p''| of K Hermite pieces from the same (p0, v0) to (p1, v1) (K, 2) in T (K,): exact (the
    acceleration is linear in time), widened by ``BOUND_SAFETY``."""
    a0, a1 = end_accelerations(p0, v0, p1, v1, T)
    return np.maximum(np.linalg.norm(a0, axis=-1), np.linalg.norm(a1, axis=-1)) * BOUND_SAFETY


def speed_bounds(p0, v0, p1, v1, T, pieces: int = SPEED_PIECES) -> np.ndarray:
    """(K,): a proven upper bound of |p'| of each Hermite piece: the largest control-point norm of the
    hodograph split into ``pieces`` sub-intervals (module docstring), widened by ``BOUND_SAFETY``."""
    T = np.asarray(T, float)
    c0 = np.broadcast_to(np.asarray(v0, float), np.shape(p1))
    c2 = np.asarray(v1, float)
    c1 = 3.0 * (p1 - p0) / T[:, None] - c0 - c2
    s = np.linspace(0.0, 1.0, pieces + 1)  # (S+1,)
    b0, b1, b2 = (1 - s) ** 2, 2 * s * (1 - s), s**2
    q = c0[:, None] * b0[None, :, None] + c1[:, None] * b1[None, :, None] + c2[:, None] * b2[None, :, None]  # (K, S+1, 2)
    dq = 2.0 * ((c1 - c0)[:, None] * (1 - s)[None, :, None] + (c2 - c1)[:, None] * s[None, :, None])
    mid = q[:, :-1] + (0.5 / pieces) * dq[:, :-1]  # the middle control point of every sub-interval
    norms = np.concatenate([np.linalg.norm(q, axis=-1), np.linalg.norm(mid, axis=-1)], axis=1)
    return norms.max(axis=1) * BOUND_SAFETY


def stop_piece(p0, v0, t0_ns: int, max_acceleration_mps2: float) -> HermitePiece:
    """Decelerate from (p0, v0) to a stop along v0 at exactly ``max_acceleration_mps2``: the Hermite piece to
    (p0 + v0 tau / 2, 0) in tau = |v0| / A, whose acceleration is the constant -v0 / tau (a0 = a1 there), so
    |p''| = A and the speed falls linearly from |v0| to 0 (tau = 0 for a vehicle at rest)."""
    p0, v0 = np.asarray(p0, float).reshape(2), np.asarray(v0, float).reshape(2)
    # a hair below A, so that the widened bound of the piece is still <= A
    tau = float(np.linalg.norm(v0)) / (float(max_acceleration_mps2) / BOUND_SAFETY**2)
    return HermitePiece(int(t0_ns), tau, p0, v0, p0 + v0 * tau / 2.0, np.zeros(2))


@dataclass(frozen=True)
class Transfer:
    """The pieces flown from the start to the join with the loop (at ``join_ns``), their proven bounds."""

    pieces: tuple[HermitePiece, ...]
    speed_bound_mps: float
    acceleration_bound_mps2: float

    @property
    def start_ns(self) -> int:
        return self.pieces[0].t0_ns

    @property
    def join_ns(self) -> int:
        return self.pieces[-1].end_ns

    def state_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for piece in self.pieces:
            if t_ns < piece.end_ns:
                return piece.state_at(t_ns)
        return self.pieces[-1].state_at(t_ns)


def _search(p0: np.ndarray, v0: np.ndarray, t0_ns: int, loop: Loop, V: float, A: float) -> Optional[HermitePiece]:
    """The shortest proven Hermite piece onto the loop on the grid (refined), or None."""
    reach_m = float(np.max(np.linalg.norm(loop.xy_m - p0, axis=1))) + float(np.dot(v0, v0)) / (2.0 * A)
    t_max = 6.0 * (reach_m / V + 2.0 * V / A) + 2.0 * loop.num_slots * loop.slot_s + 1.0
    grid = np.geomspace(GRID_MIN_S, t_max, GRID_POINTS)

    def proven(T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t_ns = t0_ns + np.round(T * NS_PER_S).astype(np.int64)
        T = (t_ns - t0_ns) / NS_PER_S  # the duration the piece really has (whole ns)
        p1, v1, _ = loop.state_at(t_ns)
        ok = ((speed_bounds(p0, v0, p1, v1, T) <= V * ACCEPT_MARGIN)
              & (acceleration_bounds(p0, v0, p1, v1, T) <= A * ACCEPT_MARGIN))
        return ok, T, t_ns

    ok, grid, _ = proven(grid)
    hits = np.flatnonzero(ok)
    if hits.size == 0:
        return None
    k = int(hits[0])
    hi = float(grid[k])
    lo = float(grid[k - 1]) if k > 0 else 0.0
    for _ in range(REFINE_STEPS):
        mid = 0.5 * (lo + hi)
        if mid <= 0 or not proven(np.array([mid]))[0][0]:
            lo = mid
        else:
            hi = mid
    _, T, t_ns = proven(np.array([hi]))
    p1, v1, _ = loop.state_at(int(t_ns[0]))
    return HermitePiece(int(t0_ns), float(T[0]), p0, v0, p1, v1)


def plan_transfer(p0, v0, t0_ns: int, loop: Loop, max_speed_mps: float, max_acceleration_mps2: float) -> Transfer:
    """The transfer from (p0, v0) at t0 onto ``loop`` within speed V and acceleration A (module docstring);
    ValueError if none is proven (the loop itself is faster than V)."""
    V, A = float(max_speed_mps), float(max_acceleration_mps2)
    if not (math.isfinite(V) and V > 0 and math.isfinite(A) and A > 0):
        raise ValueError(f"transfer limits must be finite and > 0, got V={V!r} m/s, A={A!r} m/s^2")
    p0 = np.asarray(p0, float).reshape(2)
    v0 = np.asarray(v0, float).reshape(2)
    speed0 = float(np.linalg.norm(v0))
    if speed0 > V:
        v0 = v0 * (V / speed0) / BOUND_SAFETY**2  # its widened bound (the stop piece's |v0| * BOUND_SAFETY) stays <= V
    pieces: list[HermitePiece] = []
    piece = _search(p0, v0, t0_ns, loop, V, A)
    if piece is None:
        stop = stop_piece(p0, v0, t0_ns, A)
        piece = _search(stop.p1, np.zeros(2), stop.end_ns, loop, V, A)
        pieces.append(stop)
    if piece is None:
        raise ValueError(f"no transfer onto the loop within V={V:g} m/s and A={A:g} m/s^2 was proven (is the loop's "
                         f"speed above V?)")
    pieces.append(piece)
    transfer = Transfer(tuple(pieces), max(p.speed_bound_mps for p in pieces),
                        max(p.acceleration_bound_mps2 for p in pieces))
    if transfer.speed_bound_mps > V or transfer.acceleration_bound_mps2 > A:  # never an unproven curve
        raise ValueError(f"the transfer's bounds {transfer.speed_bound_mps:g} m/s, {transfer.acceleration_bound_mps2:g} "
                         f"m/s^2 exceed V={V:g}, A={A:g}")
    return transfer
