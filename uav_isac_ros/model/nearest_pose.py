"""The flown pose of each slot: the pose nearest the slot's time, and whether it lies in its tolerance disc.

Both judges of flown positions use these rules, so they cannot disagree: the tracking monitor
(``flight/tracking_monitor.py``, which slots left their discs) and the sensing node's flown answers
(``operations/flown.py``, what a window's answer gains).

Slots in time. A loop (period start t0, slot delta, N poses) repeats: its global slot k >= 0 is slot ``k mod N``
of period occurrence ``k div N``, at the time ``t_k = t0 + k delta``. A pose stamped t counts for the global slot
whose time is nearest (``k = rint((t - t0) / delta)``), if it lies within half a slot of it; poses more than half
a slot before t0 belong to no slot. ``NearestPoses`` keeps, per slot n, the pose nearest the time of slot n in its
latest occurrence: a later occurrence replaces an earlier one, a pose farther from the slot's time never replaces a
nearer one of the same occurrence, and of equally near poses the first is kept.

The disc rule (the boundary case). The plan's guarantee holds for every position within eps of pose n (CONTRACT
section 5), the closed disc. A flown position is *inside* when its distance to pose n is at most
``eps + TOLERANCE_SLACK_M`` (1 nm): a position exactly on the edge, or one whose distance rounds differently in
another formula (``hypot`` and ``norm`` differ by an ulp; a subnormal offset squares to 0 in one and not the other),
is inside; 1 nm is below every tracking error that matters and above the rounding of coordinates up to 10^6 m.
"""
from __future__ import annotations

import numpy as np

TOLERANCE_SLACK_M = 1e-9  # a flown position within this of its disc's edge (or on it) is inside


def outside_disc(distance_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Distances beyond the disc ``radius_m`` by more than ``TOLERANCE_SLACK_M`` (NaN, no position: not outside)."""
    d = np.asarray(distance_m, float)
    return np.isfinite(d) & (d > radius_m + TOLERANCE_SLACK_M)


def slot_times_ns(global_slots: np.ndarray, start_ns: int, slot_ns: float) -> np.ndarray:
    """``t0 + k delta`` of global slots k (int64 ns: the Path's pose stamps in the first occurrence)."""
    k = np.asarray(global_slots, np.int64)
    return np.int64(start_ns) + np.rint(k * slot_ns).astype(np.int64)


def nearest_slots(stamps_ns: np.ndarray, start_ns: int, slot_ns: float) -> tuple[np.ndarray, np.ndarray]:
    """The global slot whose time is nearest each stamp (int64) and ``|stamp - its time|`` (float ns)."""
    t = np.asarray(stamps_ns, np.int64)
    k = np.rint((t - np.int64(start_ns)).astype(float) / slot_ns).astype(np.int64)
    return k, np.abs((t - slot_times_ns(k, start_ns, slot_ns)).astype(float))


class NearestPoses:
    """Per slot n of a loop (N entries) which pose is its flown pose: the global slot it counts for
    (``global_slot``, -1: none yet) and its distance in time to that slot's time (``offset_ns``).
    The caller keeps what it needs of the pose (its position, or whether it left its disc) beside it."""

    def __init__(self, start_ns: int, slot_ns: float, num_slots: int):
        self.start_ns, self.slot_ns, self.num_slots = int(start_ns), float(slot_ns), int(num_slots)
        self.global_slot = np.full(self.num_slots, -1, np.int64)
        self.offset_ns = np.full(self.num_slots, np.inf)

    def update(self, stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Take a batch of poses by their stamps (P,); returns the slots n whose flown pose changed and, for
        each, the index in the batch of its new pose (at most one per slot)."""
        k, offset = nearest_slots(np.asarray(stamps_ns, np.int64).reshape(-1), self.start_ns, self.slot_ns)
        idx = np.flatnonzero((k >= 0) & (offset <= 0.5 * self.slot_ns))
        k, offset = k[idx], offset[idx]
        n = k % self.num_slots
        order = np.lexsort((offset, -k, n))  # per slot n: the latest occurrence first, then the nearest pose
        n_sorted = n[order]
        best = order[np.r_[True, n_sorted[1:] != n_sorted[:-1]]] if order.size else order
        nb, kb, ob = n[best], k[best], offset[best]
        better = (kb > self.global_slot[nb]) | ((kb == self.global_slot[nb]) & (ob < self.offset_ns[nb]))
        sel, slots = best[better], nb[better]
        self.global_slot[slots], self.offset_ns[slots] = k[sel], offset[sel]
        return slots, idx[sel]
