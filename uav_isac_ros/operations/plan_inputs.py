"""The planner's inputs as they arrive (CONTRACT section 3), without ROS: the latest users and the regions by id.

``users`` replaces the previous set (None: never received; an empty (0, 2) array: the empty set); a region
``id`` is replaced, or removed by ``None`` (an empty polygon). Each setter says whether anything changed, so
the node restarts the auto-replan debounce only for a real change; ``snapshot`` copies both for a plan.
Thread-safe.
"""
from __future__ import annotations

import threading
from typing import Optional

import numpy as np

from uav_isac_ros.model.regions import Polygon


class PlanInputs:
    """The latest valid users and regions."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.users: Optional[np.ndarray] = None
        self.regions: dict[int, Polygon] = {}

    def set_users(self, users_m: np.ndarray) -> bool:
        """Replace the users; True if they differ from the previous set (or there was none)."""
        with self._lock:
            changed = self.users is None or not np.array_equal(self.users, users_m)
            self.users = users_m
        return changed

    def set_region(self, region_id: int, polygon: Optional[Polygon]) -> tuple[bool, int]:
        """Replace region ``region_id`` (None: remove it); (changed, how many regions now)."""
        with self._lock:
            before = self.regions.get(region_id)
            if polygon is None:
                self.regions.pop(region_id, None)
            else:
                self.regions[region_id] = polygon
            return before != polygon, len(self.regions)

    def snapshot(self) -> tuple[Optional[np.ndarray], dict[int, Polygon]]:
        """Copies of the users and the regions, taken together."""
        with self._lock:
            return (None if self.users is None else self.users.copy()), dict(self.regions)
