"""The sensing node's flown poses (CONTRACT section 5), without ROS: one ``FlownRecord`` per slot grid, the
pose counters, and when a dropped pose is worth a warning.

``follow(key, record)`` starts a new record when the active trajectory's slot grid or frame changes
(``sensing_activation.flown_key``): its slots are times at or after its own start, so no window of it uses
a pose of the trajectory before; the same trajectory again (a restored plan) or a change of parameters
only keeps the record. A pose before any active trajectory is ``ignored``; a bad pose is ``dropped`` and
warned at once for a new reason, else at most once per ``warn_interval_s``. Thread-safe.
"""
from __future__ import annotations

import math
import threading
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.operations.flown import FlownPositions, FlownRecord

POSE_WARNING_INTERVAL_S = 1.0  # a stream of bad poses warns once a second per reason, not at its rate


class SensingPoses:
    """The flown poses of the active trajectory's slots (one period of them)."""

    def __init__(self, warn_interval_s: float = POSE_WARNING_INTERVAL_S):
        self._lock = threading.Lock()
        self._record: Optional[FlownRecord] = None
        self._key: Optional[tuple] = None
        self._warn_interval_s = warn_interval_s
        self._last_warning: tuple[str, float] = ("", -math.inf)  # (reason, monotonic time)
        self.counts = {"recorded": 0, "dropped": 0, "ignored": 0}

    def follow(self, key: tuple, make: Callable[[], FlownRecord]) -> bool:
        """Use the record of ``key`` (start ns, slot s, N, frame): a new one from ``make`` if the key changed.
        True if a new record was started."""
        with self._lock:
            if key == self._key:
                return False
            self._record, self._key = make(), key
            return True

    def add(self, key: Optional[tuple], stamp_ns: int, xy_m: np.ndarray) -> bool:
        """Record one flown position judged in the frame of ``key``'s trajectory; False (counted ``ignored``)
        before any active trajectory, or when another one became active meanwhile."""
        with self._lock:
            if self._record is None or key != self._key:
                self.counts["ignored"] += 1
                return False
            self._record.add(np.array([stamp_ns], np.int64), np.asarray(xy_m, float)[None, :])
            self.counts["recorded"] += 1
            return True

    def drop(self, reason: str, now_s: float) -> Optional[int]:
        """Count a dropped pose; the number dropped so far if this one is to be warned about, else None."""
        with self._lock:
            self.counts["dropped"] += 1
            last_reason, last_s = self._last_warning
            if reason != last_reason or now_s - last_s >= self._warn_interval_s:
                self._last_warning = (reason, now_s)
                return self.counts["dropped"]
            return None

    def lookup(self, key: tuple, global_slots: np.ndarray) -> FlownPositions:
        """The flown positions of ``global_slots`` from the record of ``key`` (none if another became active)."""
        with self._lock:
            if self._record is None or key != self._key:
                return FlownPositions.nothing(global_slots.shape)
            return self._record.lookup(global_slots)
