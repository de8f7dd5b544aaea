"""The judge of the commanded trajectory's speed and acceleration (CONTRACT section 6).

With ``max_acceleration_mps2`` (or a trajectory file that says ``interpolation: cubic_spline``) the
commanded trajectory is the periodic cubic spline through the poses; its speed must be at most
``max_speed_mps`` and its acceleration at most ``max_acceleration_mps2`` at **every** time. Both are
proven per segment by ``CommandedTrajectory`` (``model/commanded.py``): the speed by the convex hull of
the hodograph's Bezier control points, the acceleration exactly (p'' is linear on a segment), widened
against rounding. A verdict is per segment n (pose n to pose n+1): the bound, the limit, and which
segments are over. For the linear model (the seed's) there is nothing here to judge: the per-slot step
is its speed check (``exact.py``) and it has no acceleration limit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.model.system import Model


@dataclass(frozen=True)
class MotionCheck:
    """Per-segment proven bounds of the commanded trajectory against the limits (empty for linear)."""

    interpolation: Interpolation = Interpolation.LINEAR
    speed_limit_mps: float = float("inf")
    acceleration_limit_mps2: Optional[float] = None  # None: no acceleration limit
    segment_speed_bound_mps: Optional[np.ndarray] = None  # (N,), spline only
    segment_acceleration_bound_mps2: Optional[np.ndarray] = None  # (N,), spline only

    @property
    def max_speed_bound_mps(self) -> float:
        b = self.segment_speed_bound_mps
        return float(np.max(b)) if b is not None else float("nan")

    @property
    def max_acceleration_bound_mps2(self) -> float:
        b = self.segment_acceleration_bound_mps2
        return float(np.max(b)) if b is not None else float("nan")

    @property
    def speed_violations(self) -> np.ndarray:
        """The segments whose proven speed bound exceeds the speed limit."""
        b = self.segment_speed_bound_mps
        return np.empty(0, int) if b is None else np.flatnonzero(~(b <= self.speed_limit_mps))

    @property
    def acceleration_violations(self) -> np.ndarray:
        """The segments whose acceleration bound exceeds the acceleration limit (none without a limit)."""
        b = self.segment_acceleration_bound_mps2
        if b is None or self.acceleration_limit_mps2 is None:
            return np.empty(0, int)
        return np.flatnonzero(~(b <= self.acceleration_limit_mps2))

    @property
    def speed_ok(self) -> bool:
        return self.speed_violations.size == 0

    @property
    def acceleration_ok(self) -> bool:
        return self.acceleration_violations.size == 0

    @property
    def ok(self) -> bool:
        return self.speed_ok and self.acceleration_ok

    def failures(self) -> list[str]:
        """One line per limit that fails: the worst segment, its bound, the limit, how many segments are over."""
        out = []
        for what, segs, bound, limit, unit in (
                ("speed", self.speed_violations, self.segment_speed_bound_mps, self.speed_limit_mps, "m/s"),
                ("acceleration", self.acceleration_violations, self.segment_acceleration_bound_mps2,
                 self.acceleration_limit_mps2, "m/s^2")):
            if segs.size:
                m = int(segs[np.argmax(bound[segs])])
                out.append(f"{what}: the commanded spline's proven bound {bound[m]:.6g} {unit} > limit {limit:.6g} {unit} "
                           f"on segment {m} (pose {m} to pose {(m + 1) % bound.size}; {segs.size} segment"
                           f"{'s' if segs.size > 1 else ''} over)")
        return out

    def to_json_dict(self) -> dict:
        """The report's ``motion`` entry (``uav-isac-verify --json``)."""
        def listed(b):
            return None if b is None else b.tolist()
        speed = self.speed_limit_mps if np.isfinite(self.speed_limit_mps) else None  # linear: none judged here
        return {"ok": self.ok, "interpolation": self.interpolation.value, "speed_limit_mps": speed,
                "acceleration_limit_mps2": self.acceleration_limit_mps2,
                "max_speed_bound_mps": None if self.segment_speed_bound_mps is None else self.max_speed_bound_mps,
                "max_acceleration_bound_mps2": (None if self.segment_acceleration_bound_mps2 is None
                                                else self.max_acceleration_bound_mps2),
                "per_segment_speed_bound_mps": listed(self.segment_speed_bound_mps),
                "per_segment_acceleration_bound_mps2": listed(self.segment_acceleration_bound_mps2),
                "speed_violated_segments": self.speed_violations.tolist(),
                "acceleration_violated_segments": self.acceleration_violations.tolist()}


def check_motion(model: Model, xy_m: np.ndarray, interpolation: Optional[Interpolation] = None,
                 velocities_mps: Optional[np.ndarray] = None) -> MotionCheck:
    """The commanded trajectory's bounds against the model's limits. The spline is judged when the model has
    ``max_acceleration_mps2`` or ``interpolation`` says ``cubic_spline``; ``velocities_mps`` (N, 2): the pose
    velocities a file carries (the Hermite curve a follower flies is judged, not a re-derived one)."""
    kind = Interpolation.CUBIC_SPLINE if model.spline else Interpolation(interpolation or Interpolation.LINEAR)
    if kind is Interpolation.LINEAR:
        return MotionCheck()
    xy = np.asarray(xy_m, float)
    traj = (CommandedTrajectory.spline(xy, model.slot_s) if velocities_mps is None
            else CommandedTrajectory.hermite(xy, velocities_mps, model.slot_s))
    return MotionCheck(Interpolation.CUBIC_SPLINE, model.max_speed_mps, model.max_acceleration_mps2,
                       traj.speed_bound_mps, traj.acceleration_bound_mps2)
