"""The trajectory server's decisions (CONTRACT section 6): which curve the setpoint stream follows at time t.

Modes (``StreamMode``, diagnostics ``mode``):

- ``idle``: nothing to stream (no trajectory yet, or stopped after a deactivation): no setpoint.
- ``transfer``: a proven curve from where the stream started onto the loop (operations/transfer.py): the first
  setpoint is the start position, speed <= V and acceleration <= A all the way, joining the loop with its
  position and velocity at ``join_ns``; from then on the mode is ``loop``.
- ``loop``: the active trajectory's commanded state p(t), v(t), a(t) (model/loop.py).
- ``hold``: from the commanded state when asked, decelerate at A along the current velocity to a stop
  (``transfer.stop_piece``), then hold that position (velocity and acceleration 0), streaming on.

Events:

- a trajectory (``take``): it takes over at its ``start_ns`` (the header stamp: section 4's continuous switch,
  the planner makes p_new(t_s) = p_old(t_s)); one stamped in the past takes over at once. The first one starts a
  transfer from the vehicle's pose if one fresher than ``FRESH_POSE_S`` is known, else the stream starts on the
  loop (``StreamEvent.STARTED_WITHOUT_POSE``: the node warns). A trajectory equal to the active one (same stamp,
  poses and velocities: a restarted planner publishing its kept plan) changes nothing. A trajectory taking over
  during a transfer re-plans the transfer onto it from the commanded state at that time (continuous).
- ``hold``; ``resume``: a transfer back onto the loop from the vehicle's fresh pose (its velocity taken as the
  commanded one at that time: the vehicle follows it) or, without a fresh pose, from the commanded state;
- ``deactivate``: a hold whose end (the stop) ends the stream (mode ``idle`` then); ``activate`` resumes.

Limits: V is the trajectory's ``max_speed_mps`` (else its own proven speed bound); A its
``max_acceleration_mps2`` if the plan has one, else the server's ``transfer_acceleration_mps2``.
Not thread-safe (the node holds one lock around it); nothing here imports ROS; times are integer ns.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.operations.transfer import HermitePiece, Transfer, plan_transfer, stop_piece

FRESH_POSE_S = 1.0  # a vehicle pose younger than this starts a transfer
STILL_MPS = 1e-3  # below this commanded speed the heading is kept


class StreamMode(enum.StrEnum):
    IDLE = "idle"
    TRANSFER = "transfer"
    LOOP = "loop"
    HOLD = "hold"


class StreamEvent(enum.Enum):
    """What a call changed, for the node to log (typed: no code reads message text)."""

    NONE = "none"
    TRANSFER_STARTED = "transfer_started"
    STARTED_WITHOUT_POSE = "started_without_pose"  # WARN: the first setpoint is the loop's, not the vehicle's
    SCHEDULED = "scheduled"  # a trajectory waits for its stamp
    SAME_TRAJECTORY = "same_trajectory"
    HOLDING = "holding"
    NOT_HOLDING = "not_holding"  # resume without a hold
    NO_TRAJECTORY = "no_trajectory"  # hold/resume before any trajectory
    RESUMED = "resumed"
    TRANSFER_FAILED = "transfer_failed"  # WARN: no proven transfer (the loop is faster than V): onto the loop at once
    WAITING = "waiting"  # a trajectory was taken while the stream is not enabled (an inactive node)


@dataclass(frozen=True)
class StreamTarget:
    """A trajectory to stream: its loop (timing, interpolation), altitude, frame and limits."""

    loop: Loop
    altitude_m: float
    frame_id: str
    max_speed_mps: float
    max_acceleration_mps2: float
    tolerance_m: float = 0.0

    def same_as(self, other: Optional["StreamTarget"]) -> bool:
        if other is None:
            return False
        a, b = self.loop, other.loop
        va = a.commanded.pose_velocities_mps
        vb = b.commanded.pose_velocities_mps
        return (a.start_ns == b.start_ns and a.slot_s == b.slot_s and a.xy_m.shape == b.xy_m.shape
                and np.array_equal(a.xy_m, b.xy_m) and np.array_equal(va, vb) and self.frame_id == other.frame_id
                and self.altitude_m == other.altitude_m)


@dataclass(frozen=True)
class VehicleState:
    """The vehicle's last pose: position (2,) and its stamp."""

    xy_m: np.ndarray
    stamp_ns: int

    def fresh(self, now_ns: int) -> bool:
        return int(now_ns) - int(self.stamp_ns) < FRESH_POSE_S * NS_PER_S


@dataclass(frozen=True)
class Setpoint:
    """One setpoint: commanded position, velocity, acceleration (2,) each, heading, altitude, frame, mode."""

    xy_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    yaw_rad: float
    altitude_m: float
    frame_id: str
    mode: StreamMode


class Stream:
    """The setpoint stream's state machine (module docstring)."""

    def __init__(self, default_acceleration_mps2: float, enabled: bool = True):
        if not (math.isfinite(default_acceleration_mps2) and default_acceleration_mps2 > 0):
            raise ValueError(f"transfer_acceleration_mps2 must be finite and > 0, got {default_acceleration_mps2!r}")
        self.default_acceleration_mps2 = float(default_acceleration_mps2)
        self.active: Optional[StreamTarget] = None
        self.pending: Optional[StreamTarget] = None  # takes over at its start_ns
        self.transfer: Optional[Transfer] = None
        self.hold_piece: Optional[HermitePiece] = None
        self.mode = StreamMode.IDLE
        self.stop_after_hold = False
        self.enabled = bool(enabled)  # False: trajectories are kept, nothing streams (an inactive node)
        self._yaw = 0.0
        self._on_loop_from_ns: Optional[int] = None  # since when (or from when: a transfer's join) the loop is streamed
        self._off_loop_at_ns: Optional[int] = None  # when a hold left the loop (None: not held)

    def loop_span_ns(self) -> tuple[Optional[int], Optional[int]]:
        """The times ``[from, until)`` over which the stream commands the active loop, as far as known now
        (``until`` None: open; ``from`` None: not yet). The tracking monitor judges only the poses flown there: a
        transfer or a hold is not the loop, so its poses say nothing about the plan's guarantee."""
        if self.mode == StreamMode.TRANSFER:
            return self.transfer.join_ns, None
        if self.mode == StreamMode.LOOP:
            return self._on_loop_from_ns, None
        return self._on_loop_from_ns, self._off_loop_at_ns

    # -- limits ---------------------------------------------------------------------------------------
    def limits(self, target: StreamTarget) -> tuple[float, float]:
        """(V, A) of the stream onto ``target``."""
        V = target.max_speed_mps
        if not (math.isfinite(V) and V > 0):
            V = target.loop.commanded.max_speed_bound_mps
        A = target.max_acceleration_mps2
        if not (math.isfinite(A) and A > 0):
            A = self.default_acceleration_mps2
        return float(V), float(A)

    # -- events ---------------------------------------------------------------------------------------
    def take(self, target: StreamTarget, now_ns: int, vehicle: Optional[VehicleState]) -> StreamEvent:
        """A received trajectory (module docstring)."""
        if target.same_as(self.pending) or (self.pending is None and target.same_as(self.active)):
            return StreamEvent.SAME_TRAJECTORY
        if self.active is None:
            self.active = target
            return self._start(now_ns, vehicle) if self.enabled else StreamEvent.WAITING
        self.pending = target
        self.advance(now_ns)
        return StreamEvent.SCHEDULED if self.pending is not None else StreamEvent.NONE

    def hold(self, now_ns: int) -> StreamEvent:
        """Decelerate to a stop from the commanded state and hold there."""
        if self.active is None:
            return StreamEvent.NO_TRAJECTORY
        self.advance(now_ns)
        if self.mode == StreamMode.HOLD:
            return StreamEvent.HOLDING
        p, v, _ = self._state(now_ns)
        self.hold_piece = stop_piece(p, v, now_ns, self.limits(self.active)[1])
        if self.mode == StreamMode.TRANSFER:  # held before joining: the loop was never streamed
            self._on_loop_from_ns = None
        self._off_loop_at_ns = int(now_ns)
        self.transfer = None
        self.mode = StreamMode.HOLD
        return StreamEvent.HOLDING

    def resume(self, now_ns: int, vehicle: Optional[VehicleState]) -> StreamEvent:
        """A transfer back onto the loop (from a hold, or a restart after a deactivation)."""
        if self.active is None:
            return StreamEvent.NO_TRAJECTORY
        self.advance(now_ns)
        if self.mode not in (StreamMode.HOLD, StreamMode.IDLE):
            return StreamEvent.NOT_HOLDING
        self.stop_after_hold = False
        return self._start(now_ns, vehicle, resumed=True)

    def deactivate(self, now_ns: int) -> None:
        """Hold, and end the stream once stopped (mode ``idle``); trajectories are kept meanwhile."""
        self.enabled = False
        if self.active is None or self.mode == StreamMode.IDLE:
            return
        self.hold(now_ns)
        self.stop_after_hold = True

    def activate(self, now_ns: int, vehicle: Optional[VehicleState]) -> StreamEvent:
        """Stream again: a transfer onto the loop (as ``resume``), or wait for the first trajectory."""
        self.enabled = True
        self.stop_after_hold = False
        if self.active is None:
            return StreamEvent.NO_TRAJECTORY
        self.advance(now_ns)
        if self.mode in (StreamMode.HOLD, StreamMode.IDLE):
            return self._start(now_ns, vehicle, resumed=self.hold_piece is not None)
        return StreamEvent.NONE

    # -- the setpoint ---------------------------------------------------------------------------------
    def advance(self, now_ns: int) -> None:
        """Move the state to ``now_ns``: a pending trajectory whose stamp passed takes over, a finished transfer
        joins the loop, a finished hold of a deactivation ends the stream."""
        pend = self.pending
        if pend is not None and now_ns >= pend.loop.start_ns:
            self.pending = None
            if self.mode == StreamMode.TRANSFER:
                p, v, _ = self._state(pend.loop.start_ns)
                self.active = pend
                try:
                    self._transfer_from(p, v, pend.loop.start_ns)
                except ValueError:  # no proven transfer onto the new loop: onto it at once
                    self.mode, self.transfer = StreamMode.LOOP, None
                    self._on_loop_from_ns, self._off_loop_at_ns = int(pend.loop.start_ns), None
            else:
                self.active = pend
        if self.mode == StreamMode.TRANSFER and now_ns >= self.transfer.join_ns:
            self.mode, self.transfer = StreamMode.LOOP, None
        if self.mode == StreamMode.HOLD and self.stop_after_hold and now_ns >= self.hold_piece.end_ns:
            self.mode = StreamMode.IDLE

    def setpoint(self, now_ns: int) -> Optional[Setpoint]:
        """The setpoint at ``now_ns`` (None in ``idle``)."""
        self.advance(now_ns)
        if self.mode == StreamMode.IDLE or self.active is None:
            return None
        p, v, a = self._state(now_ns)
        if float(np.hypot(*v)) > STILL_MPS:
            self._yaw = float(math.atan2(v[1], v[0]))
        t = self.active
        return Setpoint(p, v, a, self._yaw, t.altitude_m, t.frame_id, self.mode)

    # -- internals ------------------------------------------------------------------------------------
    def _state(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.mode == StreamMode.TRANSFER:
            return self.transfer.state_at(t_ns)
        if self.mode in (StreamMode.HOLD, StreamMode.IDLE) and self.hold_piece is not None:
            if t_ns >= self.hold_piece.end_ns:
                return self.hold_piece.p1.copy(), np.zeros(2), np.zeros(2)
            return self.hold_piece.state_at(t_ns)
        return self.active.loop.state_at(t_ns)

    def _transfer_from(self, p, v, t_ns: int) -> None:
        V, A = self.limits(self.active)
        self.transfer = plan_transfer(p, v, t_ns, self.active.loop, V, A)
        self.hold_piece = None
        self.mode = StreamMode.TRANSFER
        self._on_loop_from_ns, self._off_loop_at_ns = int(self.transfer.join_ns), None

    def _start(self, now_ns: int, vehicle: Optional[VehicleState], resumed: bool = False) -> StreamEvent:
        """Onto the active loop: a transfer from the vehicle (fresh pose) or the commanded state, or the loop."""
        try:
            if vehicle is not None and vehicle.fresh(now_ns):
                v = self._state(now_ns)[1] if self.hold_piece is not None else np.zeros(2)
                self._transfer_from(vehicle.xy_m, v, now_ns)
                return StreamEvent.RESUMED if resumed else StreamEvent.TRANSFER_STARTED
            if self.hold_piece is not None:
                p, v, _ = self._state(now_ns)
                self._transfer_from(p, v, now_ns)
                return StreamEvent.RESUMED
        except ValueError:
            self.transfer, self.hold_piece, self.mode = None, None, StreamMode.LOOP
            self._on_loop_from_ns, self._off_loop_at_ns = int(now_ns), None
            return StreamEvent.TRANSFER_FAILED
        self.mode = StreamMode.LOOP
        self._on_loop_from_ns, self._off_loop_at_ns = int(now_ns), None
        return StreamEvent.STARTED_WITHOUT_POSE
