"""The positions the vehicle flew, and what the sensing answers make of them (CONTRACT section 5), without ROS.

Slots in time. The active trajectory (period start t0, slot delta, N poses) repeats: its global slot k >= 0
is slot ``k mod N`` of period occurrence ``k div N``, and *the slot's time* is ``t_k = t0 + k*delta`` (the
stamp of pose ``k mod N`` in that occurrence). A request at time t mapped to start slot m (``model.loop.
slots_at``) uses the L global slots ``K0, ..., K0+L-1`` with ``K0 = c*N + m`` and c the occurrence that
contains t (``window_global_slots``); a window reaching past pose N-1 goes on into the next occurrence.

The flown position of global slot k is the vehicle pose nearest ``t_k`` within half a slot (horizontal
position only; the altitude is the plan's; ``model.nearest_pose``, the tracking monitor's rule too).
``FlownRecord`` keeps, per slot n of the trajectory, the pose nearest the time of slot n in the latest
occurrence seen: N entries, so memory is one period of poses however long the vehicle flies (an occurrence
replaces the one before it, a pose farther from the slot's time never replaces a nearer one of the same
occurrence). A slot has a flown position only once its time is not after the latest pose's stamp (so a pose
arriving later can no longer be nearer; with poses in order the answer is final), and only while its
occurrence is the latest recorded one (a window more than a period older than the latest pose is forgotten).

What a window's answer gains (``flown_state``, ``tracking_errors_m``, ``within_tolerance``, ``flown_crb_m2``,
``flown_snr``), vectorized over a batch of P requests:

* ``flown``: ``complete`` (every slot of the window has a flown position), ``partial`` (some but not all),
  ``none`` (no slot has one: no pose yet, the window is still to come, or forgotten).
* ``within_tolerance``: every flown position used is within ``tracking_tolerance_m`` of its planned pose
  (true for ``none``: no position was used, so none left its disc). False means the window was flown
  outside its discs, which the plan's certificate does not cover: the node answers WARN.
* ``crb_flown_m2`` (``eq:crb``): the CRB of the positions flown in the window's slots. For ``partial``
  the missing slots count with their *planned* poses: a window under way (a request for now) then gets the
  CRB of what was flown so far completed by the plan, the best prediction there is, and if every flown
  position is within tolerance, the certificate still bounds it by ``crb_max_m2`` (a planned pose is in its
  own disc). NaN for ``none``: nothing was flown, and repeating the planned value would hide that.
* ``snr_flown_db`` (``eq:snr_detect``): the echo SNR from the flown position of the request's slot (a window
  of one slot); NaN without one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.crb import crb_for_positions
from uav_isac_ros.model.loop import NS_PER_S, slots_at
from uav_isac_ros.model.nearest_pose import NearestPoses, outside_disc, slot_times_ns
from uav_isac_ros.model.nearest_pose import TOLERANCE_SLACK_M  # noqa: F401 (the disc rule's slack, re-exported)
from uav_isac_ros.model.system import Model

FLOWN_COMPLETE, FLOWN_PARTIAL, FLOWN_NONE = "complete", "partial", "none"
FLOWN_STATES = (FLOWN_COMPLETE, FLOWN_PARTIAL, FLOWN_NONE)


def window_global_slots(times_ns: np.ndarray, start_ns: int, slot_s: float, num_slots: int, window: int,
                        pose_offsets_ns: Optional[np.ndarray] = None) -> np.ndarray:
    """The global slots ``K0 .. K0+window-1`` of each request time (P, window) int64: ``K0 = c*N + m`` with m
    the request's slot (``slots_at``, the same boundaries as the planned answer) and c the period occurrence that
    contains the time (negative before the trajectory's start)."""
    t = np.asarray(times_ns, dtype=np.int64).reshape(-1)
    m = slots_at(t, start_ns, slot_s, num_slots, pose_offsets_ns)
    slot_ns = slot_s * NS_PER_S
    rel = (t - np.int64(start_ns)).astype(float)
    # (t - t0) - m*delta lies in [c*T, c*T + delta); half a slot keeps the floor away from both ends
    c = np.floor((rel - m * slot_ns + 0.5 * slot_ns) / (num_slots * slot_ns)).astype(np.int64)
    return (c * num_slots + m)[:, None] + np.arange(window, dtype=np.int64)


@dataclass(frozen=True)
class FlownPositions:
    """The flown positions of some global slots: ``xy_m`` (..., 2), NaN where ``has_pose`` (...) is false."""

    xy_m: np.ndarray
    has_pose: np.ndarray

    @classmethod
    def nothing(cls, shape: tuple[int, ...]) -> "FlownPositions":
        """No flown position for any slot (before a trajectory, or a record, exists)."""
        return cls(np.full((*shape, 2), np.nan), np.zeros(shape, bool))


class FlownRecord:
    """Per slot n of the active trajectory the vehicle pose nearest the time of slot n in its latest occurrence
    (N entries: one period of poses). Not thread-safe: the node holds its lock around ``add`` and ``lookup``."""

    def __init__(self, start_ns: int, slot_s: float, num_slots: int):
        if not (num_slots >= 1 and slot_s > 0):
            raise ValueError(f"a flown record needs num_slots >= 1 and slot_s > 0, got {num_slots} and {slot_s}")
        self.start_ns, self.slot_s, self.num_slots = int(start_ns), float(slot_s), int(num_slots)
        self._slot_ns = self.slot_s * NS_PER_S
        self._nearest = NearestPoses(self.start_ns, self._slot_ns, self.num_slots)  # which pose each entry holds
        self._stamp_ns = np.zeros(num_slots, np.int64)
        self._xy_m = np.full((num_slots, 2), np.nan)
        self.latest_stamp_ns = 0  # the latest pose's stamp (0: no pose yet)
        self.poses_added = 0

    def matches(self, start_ns: int, slot_s: float, num_slots: int) -> bool:
        """Whether this record's slot grid is that of a trajectory (then its poses stay valid for it)."""
        return (self.start_ns, self.slot_s, self.num_slots) == (int(start_ns), float(slot_s), int(num_slots))

    @property
    def size(self) -> int:
        """Entries kept: N, whatever the number of poses added."""
        return int(self._nearest.global_slot.shape[0])

    @property
    def nbytes(self) -> int:
        near = self._nearest
        return int(near.global_slot.nbytes + self._stamp_ns.nbytes + near.offset_ns.nbytes + self._xy_m.nbytes)

    def slot_times_ns(self, global_slots: np.ndarray) -> np.ndarray:
        """``t0 + k*delta`` of global slots (int64 ns, the Path's pose stamps in the first occurrence)."""
        return slot_times_ns(global_slots, self.start_ns, self._slot_ns)

    def add(self, stamps_ns: np.ndarray, xy_m: np.ndarray) -> int:
        """Record poses (stamps int64 ns (P,), horizontal positions (P, 2)); returns how many slot entries
        changed (at most one per slot in a batch). Each pose counts for the slot whose time is nearest (within
        half a slot); a slot keeps the nearest pose of its latest occurrence (of equally near poses the first).
        Poses more than half a slot before the trajectory's start belong to no slot of it and only advance
        ``latest_stamp_ns``."""
        t = np.asarray(stamps_ns, np.int64).reshape(-1)
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        if t.shape[0] != xy.shape[0]:
            raise ValueError(f"{t.shape[0]} stamps for {xy.shape[0]} positions")
        if t.size == 0:
            return 0
        self.latest_stamp_ns = max(self.latest_stamp_ns, int(t.max()))
        self.poses_added += int(t.size)
        slots, pick = self._nearest.update(t)  # ``model.nearest_pose``: the rule the tracking monitor uses too
        self._stamp_ns[slots], self._xy_m[slots] = t[pick], xy[pick]
        return int(slots.size)

    def lookup(self, global_slots: np.ndarray) -> FlownPositions:
        """The flown positions of global slots (any shape): a slot has one if its entry holds that very global
        slot and the slot's time is not after the latest pose. New arrays (the record may change after)."""
        k = np.asarray(global_slots, np.int64)
        n = k % self.num_slots
        has = (k >= 0) & (self._nearest.global_slot[n] == k) & (self.slot_times_ns(k) <= self.latest_stamp_ns)
        return FlownPositions(np.where(has[..., None], self._xy_m[n], np.nan), has)


# -- what an answer gains ----------------------------------------------------------------------------
def flown_state(has_pose: np.ndarray) -> np.ndarray:
    """``complete`` / ``partial`` / ``none`` per row of ``has_pose`` (P, L), (P,) str."""
    has = np.asarray(has_pose, bool)
    count = has.sum(axis=-1)
    return np.where(count == has.shape[-1], FLOWN_COMPLETE, np.where(count > 0, FLOWN_PARTIAL, FLOWN_NONE))


def tracking_errors_m(planned_xy_m: np.ndarray, flown: FlownPositions) -> np.ndarray:
    """|q - p| of every slot between its flown position q and its planned pose p, (P, L); NaN without a pose."""
    d = np.asarray(flown.xy_m, float) - np.asarray(planned_xy_m, float)
    return np.where(flown.has_pose, np.hypot(d[..., 0], d[..., 1]), np.nan)


def outside_tolerance(errors_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Slots whose flown position left its disc of radius ``tolerance_m`` (``model.nearest_pose.outside_disc``: on
    the edge, or within 1 nm of it, is inside; the tracking monitor's rule), (P, L) bool."""
    return outside_disc(errors_m, tolerance_m)


def within_tolerance(errors_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Every flown position of the row within its disc (true for a row with no flown position), (P,) bool."""
    return ~outside_tolerance(errors_m, tolerance_m).any(axis=-1)


def flown_crb_m2(model: Model, planned_xy_m: np.ndarray, flown: FlownPositions, points_m: np.ndarray) -> np.ndarray:
    """The CRB (``eq:crb``) of each window (P, L) from its flown positions, a missing slot counted with its
    planned pose; NaN for a window with no flown position (see the module docstring), (P,)."""
    has = np.asarray(flown.has_pose, bool)
    positions = np.where(has[..., None], flown.xy_m, np.asarray(planned_xy_m, float))
    crb = crb_for_positions(model, positions, points_m)
    return np.where(has.any(axis=-1), crb, np.nan)


def flown_snr(model: Model, flown: FlownPositions, points_m: np.ndarray) -> np.ndarray:
    """The echo SNR (``eq:snr_detect``, linear) from each request's flown position (P, 2) to its point; NaN
    without one, (P,)."""
    has = np.asarray(flown.has_pose, bool).reshape(-1)
    xy = np.where(has[:, None], np.asarray(flown.xy_m, float).reshape(-1, 2), 0.0)
    return np.where(has, model.echo_snr_paired(xy, points_m), np.nan)
