"""The decisions of the tracking diagnostics (``trajectory_server: tracking``, with the keys of CONTRACT section 5's
``planner: tracking``), without ROS.

Given the active loop (the published trajectory: pose n at ``start + n*slot``, p(t) linear between poses) and
its ``tracking_tolerance_m`` eps, every flown pose (xy, stamp) gives

* the tracking error ``|q - p(stamp)|`` (``error_m``: the last one; ``max_error_m``: the largest over the last
  period, kept per slot);
* the flown position of a slot: the pose nearest to the slot's time ``start + n*slot`` within half a slot
  (the rule the sensing node's flown answers use, ``model.nearest_pose``), which must lie in the disc of radius
  eps around pose n. The plan's guarantee holds for any position of that disc; a slot whose flown position is
  outside it (farther than eps + 1 nm: on the edge, or within rounding of it, is inside, ``outside_disc``, as in
  the flown answers) is listed in ``slots_outside``. A slot is decided once a pose at or after its time arrived (poses come in
  time order, so no later pose is nearer); a slot without a pose within half a slot is not judged.

(A pose is *not* compared with pose n over the whole slot n: p(t) itself moves from pose n to pose n+1
during slot n, so a vehicle on its setpoint is a whole leg away from pose n at the end of the slot.)

Level: STALE once poses stopped arriving for ``stale_after_s`` (1 s) after one was seen; else WARN while a
slot of the last period left its disc ("the guarantee does not cover slots ..."); else OK. Memory is one
period: a few arrays of N entries, whatever the pose rate. A new plan starts a new record; poses stamped
before its period start belong to the previous plan and are not judged. Poses stamped outside the span over which
the loop is commanded (``set_judged_span``: the trajectory server's transfers and holds are not the loop) are not
judged either: they count only for staleness.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.loop import NS_PER_S, Loop
from uav_isac_ros.model.nearest_pose import NearestPoses, outside_disc

STALE_AFTER_S = 1.0
_NONE = np.iinfo(np.int64).min  # "no entry" in the per-slot absolute indices


class TrackingLevel(enum.IntEnum):
    """The diagnostic level of ``planner: tracking`` (the values of diagnostic_msgs/DiagnosticStatus)."""

    OK = 0
    WARN = 1
    STALE = 3


@dataclass(frozen=True)
class TrackingReport:
    """What ``planner: tracking`` says: the level, one line for people, and the contract's values."""

    level: TrackingLevel
    message: str
    error_m: float  # the last pose's |q - p(stamp)| (nan: none)
    max_error_m: float  # the largest error over the last period (nan: none)
    tolerance_m: float  # eps of the active plan (nan: no plan)
    slots_outside: tuple[int, ...]  # slots of the last period flown outside their disc, in slot order
    poses_judged: int  # poses compared with the active plan since it was set


def slots_text(slots: tuple[int, ...]) -> str:
    """``3, 4, 17`` (the values of ``slots_outside``)."""
    return ", ".join(str(int(s)) for s in slots)


class TrackingMonitor:
    """The record of the flown poses against the active plan (not thread-safe: one caller at a time)."""

    def __init__(self, stale_after_s: float = STALE_AFTER_S):
        if not (math.isfinite(stale_after_s) and stale_after_s > 0):
            raise ValueError(f"stale_after_s must be a finite number > 0, got {stale_after_s!r}")
        self.stale_after_ns = int(round(stale_after_s * NS_PER_S))
        self.loop: Optional[Loop] = None
        self.tolerance_m = float("nan")
        self.last_received_ns: Optional[int] = None  # when the last pose arrived (any plan, even none)
        self._judged_from_ns: Optional[int] = _NONE  # poses stamped before it are not judged (None: none is)
        self._judged_until_ns: Optional[int] = None  # poses stamped at or after it are not judged (None: no bound)
        self._reset(0)

    def set_judged_span(self, from_ns: Optional[int], until_ns: Optional[int]) -> None:
        """Judge only the poses stamped in ``[from_ns, until_ns)``, the stream's ``loop_span_ns`` (``from_ns`` None:
        the loop is not commanded yet, nothing is judged; ``until_ns`` None: open). Until it is first called every
        pose of the plan is judged. The record is kept: a span only filters the poses to come."""
        self._judged_from_ns = None if from_ns is None else int(from_ns)
        self._judged_until_ns = None if until_ns is None else int(until_ns)

    def _reset(self, num_slots: int) -> None:
        self._err_index = np.full(num_slots, _NONE, np.int64)  # absolute slot (floor) whose max error is kept
        self._err_max = np.zeros(num_slots)
        start_ns = 0 if self.loop is None else self.loop.start_ns
        slot_ns = 1.0 if self.loop is None else self.loop.slot_s * NS_PER_S
        self._nearest = NearestPoses(start_ns, slot_ns, num_slots)  # the flown pose of each slot (model.nearest_pose)
        self._near_outside = np.zeros(num_slots, bool)  # whether it left its disc
        self._latest_stamp_ns: Optional[int] = None
        self._last_error_m = float("nan")
        self.poses_judged = 0
        self.poses_not_judged = 0  # of this plan, stamped off the loop (a transfer, a hold)

    def set_plan(self, loop: Loop, tolerance_m: float) -> None:
        """Judge the poses from now on against ``loop`` with disc radius ``tolerance_m`` (>= 0); a new record."""
        if not (math.isfinite(tolerance_m) and tolerance_m >= 0):
            raise ValueError(f"tolerance_m must be a finite number >= 0, got {tolerance_m!r}")
        self.loop = loop
        self.tolerance_m = float(tolerance_m)
        self._reset(loop.num_slots)

    # -- poses ------------------------------------------------------------------------------------------
    def add_pose(self, xy_m, stamp_ns: int, received_ns: int) -> None:
        """One flown pose (see ``add_poses``)."""
        self.add_poses(np.asarray(xy_m, float).reshape(1, 2), np.array([int(stamp_ns)], np.int64), received_ns)

    def add_poses(self, xy_m: np.ndarray, stamps_ns: np.ndarray, received_ns: int) -> None:
        """Flown poses (P, 2) with their stamps (P,) (in time order), received at ``received_ns`` (node clock).

        Every pose counts for staleness; with a plan, those stamped at or after its period start are judged."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        stamps = np.asarray(stamps_ns, np.int64).reshape(-1)
        if xy.shape[0] != stamps.shape[0]:
            raise ValueError(f"{xy.shape[0]} positions but {stamps.shape[0]} stamps")
        if not np.all(np.isfinite(xy)):
            raise ValueError("a flown position has a non-finite coordinate")
        if stamps.size == 0:
            return
        self.last_received_ns = int(received_ns)
        loop = self.loop
        if loop is None:
            return
        of_plan = stamps >= loop.start_ns
        judged_from = self._judged_from_ns
        keep = of_plan & (stamps >= judged_from) if judged_from is not None else np.zeros_like(of_plan)
        if self._judged_until_ns is not None:
            keep &= stamps < self._judged_until_ns
        self.poses_not_judged += int(np.count_nonzero(of_plan) - np.count_nonzero(keep))
        xy, stamps = xy[keep], stamps[keep]
        if stamps.size == 0:
            return
        slot_ns = loop.slot_s * NS_PER_S
        since = (stamps - np.int64(loop.start_ns)).astype(float)
        errors = np.hypot(*(xy - loop.position_at(stamps)).T)
        self._last_error_m = float(errors[-1])
        self.poses_judged += int(stamps.size)
        self._latest_stamp_ns = max(int(stamps.max()), self._latest_stamp_ns or 0)
        # the largest error per slot (absolute slot index j = floor((t - start) / slot))
        j = np.floor(since / slot_ns).astype(np.int64)
        self._merge(self._err_index, j, errors, self._err_max, larger_is_better=True)
        # the pose nearest each slot time (``model.nearest_pose``, the rule of the flown answers), and its disc
        slots, pick = self._nearest.update(stamps)
        self._near_outside[slots] = outside_disc(np.hypot(*(xy[pick] - loop.xy_m[slots]).T), self.tolerance_m)

    @property
    def _near_index(self) -> np.ndarray:
        """Per slot the absolute slot (nearest slot time) of its flown pose, -1: none."""
        return self._nearest.global_slot

    @property
    def _near_dt(self) -> np.ndarray:
        """Per slot |stamp - slot time| of its flown pose, ns."""
        return self._nearest.offset_ns

    @staticmethod
    def _merge(index: np.ndarray, j: np.ndarray, values: np.ndarray, kept: np.ndarray, larger_is_better: bool) -> None:
        """Keep per slot (j mod N) the best value of the newest absolute slot j (a newer j replaces an older)."""
        n_slots = index.size
        order = np.lexsort((-values if larger_is_better else values, j))
        first = np.ones(order.size, bool)
        first[1:] = j[order][1:] != j[order][:-1]
        pick = order[first]
        m = j[pick] % n_slots
        old = index[m]
        newer = old < j[pick]
        same = old == j[pick]
        take = newer | (same & ((values[pick] > kept[m]) if larger_is_better else (values[pick] < kept[m])))
        index[m[take]] = j[pick][take]
        kept[m[take]] = values[pick][take]

    # -- the report -------------------------------------------------------------------------------------
    def max_error_m(self) -> float:
        """The largest error over the last period (the N slots up to the latest pose's); nan without poses."""
        if self.loop is None or self._latest_stamp_ns is None:
            return float("nan")
        latest = int(np.floor((self._latest_stamp_ns - self.loop.start_ns) / (self.loop.slot_s * NS_PER_S)))
        recent = (self._err_index > latest - self.loop.num_slots) & (self._err_index != _NONE)
        return float(self._err_max[recent].max()) if recent.any() else float("nan")

    def slots_outside(self) -> tuple[int, ...]:
        """The slots of the last period whose flown position (decided) was outside its disc, in slot order."""
        if self.loop is None or self._latest_stamp_ns is None:
            return ()
        slot_ns = self.loop.slot_s * NS_PER_S
        since_latest = self._latest_stamp_ns - self.loop.start_ns
        latest = int(np.round(since_latest / slot_ns))
        index = self._near_index
        slot_time = np.round(index.astype(float) * slot_ns)
        decided = (index >= 0) & (index > latest - self.loop.num_slots) & (slot_time <= since_latest)
        return tuple(int(s) for s in np.flatnonzero(decided & self._near_outside))

    def report(self, now_ns: int) -> TrackingReport:
        """The status at ``now_ns`` (node clock): level, message and values."""
        tol = self.tolerance_m
        if self.last_received_ns is not None and int(now_ns) - self.last_received_ns >= self.stale_after_ns:
            quiet_s = (int(now_ns) - self.last_received_ns) / NS_PER_S
            return TrackingReport(TrackingLevel.STALE, f"no vehicle_pose for {quiet_s:.1f} s: the flown positions "
                                  "are unknown", self._last_error_m, self.max_error_m(), tol, self.slots_outside(),
                                  self.poses_judged)
        if self.loop is None:
            return TrackingReport(TrackingLevel.OK, "no trajectory yet: vehicle poses are not judged", float("nan"),
                                  float("nan"), tol, (), 0)
        if self._latest_stamp_ns is None:
            text = ("no vehicle_pose on the loop yet (a transfer or a hold is not judged)" if self.poses_not_judged
                    else "no vehicle_pose of this trajectory yet" if self.last_received_ns is not None
                    else "no vehicle_pose yet")
            return TrackingReport(TrackingLevel.OK, text, float("nan"), float("nan"), tol, (), 0)
        outside = self.slots_outside()
        worst = self.max_error_m()
        if outside:
            return TrackingReport(TrackingLevel.WARN, f"the guarantee does not cover slots {slots_text(outside)}: flown "
                                  f"outside the {tol:g} m tolerance disc of their poses in the last period (max "
                                  f"tracking error {worst:.2f} m)", self._last_error_m, worst, tol, outside,
                                  self.poses_judged)
        return TrackingReport(TrackingLevel.OK, f"within the tolerance: tracking error {self._last_error_m:.2f} m, max "
                              f"{worst:.2f} m over the last period (tolerance {tol:g} m)", self._last_error_m, worst, tol,
                              (), self.poses_judged)
