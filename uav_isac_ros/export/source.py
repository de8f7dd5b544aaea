"""What an export reads: a feasible PLAN.json's trajectory, scenario and origin (CONTRACT sections 2, 5)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.model.system import Model
from uav_isac_ros.scenario import Scenario, ScenarioError


class ExportError(ValueError):
    """Bad export input; ``field`` names it (a PLAN.json key or a command-line option)."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


@dataclass(frozen=True)
class ExportPlan:
    """A planned loop in the ENU plane of ``origin``: pose n at ``xy_m[n]``, reached at ``n * slot_s``."""

    xy_m: np.ndarray
    altitude_m: float
    slot_s: float
    origin: Origin
    scenario: Scenario
    interpolation: Interpolation = Interpolation.LINEAR  # PLAN.json trajectory.interpolation (CONTRACT section 6)
    velocities_mps: Optional[np.ndarray] = None  # (N, 2) the spline's pose velocities when PLAN.json carries them

    @property
    def spline(self) -> bool:
        """The commanded path is the periodic cubic spline (the plan has ``max_acceleration_mps2``)."""
        return self.interpolation is Interpolation.CUBIC_SPLINE or self.scenario.max_acceleration_mps2 is not None

    @property
    def max_acceleration_mps2(self) -> Optional[float]:
        """The plan's acceleration limit A (None: the seed's linear path, no limit)."""
        return self.scenario.max_acceleration_mps2

    @cached_property
    def segment_speed_bound_mps(self) -> Optional[np.ndarray]:
        """(N,) a spline plan's proven speed bound on every segment (pose n to n+1), as ``uav-isac-verify`` proves it
        (the file's pose velocities when carried); None for the linear path."""
        if not self.spline:
            return None
        traj = (CommandedTrajectory.spline(self.xy_m, self.slot_s) if self.velocities_mps is None
                else CommandedTrajectory.hermite(self.xy_m, self.velocities_mps, self.slot_s))
        return traj.speed_bound_mps

    @property
    def num_slots(self) -> int:
        return int(self.xy_m.shape[0])

    @property
    def period_s(self) -> float:
        return self.num_slots * self.slot_s

    @cached_property
    def latlon_deg(self) -> np.ndarray:
        """(lat, lon) of every pose, (N, 2)."""
        return self.origin.to_geodetic(self.xy_m)

    @cached_property
    def omega(self) -> Omega:
        """The deployment region of the plan's scenario (Lemma 1): where detection of all of D holds."""
        return Omega.of(self.scenario.region, Model.from_scenario(self.scenario).detection_radius_m)


def _number(doc: dict, key: str, where: str) -> float:
    v = doc.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ExportError(f"{where}.{key}", f"must be a finite number, got {v!r}")
    return float(v)


def load_plan(path: str | Path, origin: Optional[Sequence[float]] = None) -> ExportPlan:
    """Read a PLAN.json; ``origin`` (lat, lon, alt) replaces the plan's own ``origin``."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ExportError("PLAN.json", f"cannot read {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise ExportError("PLAN.json", f"{path} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ExportError("PLAN.json", "must be a JSON object (uav-isac-plan --output)")
    if "trajectory" not in doc:
        raise ExportError("status", f"the plan has no trajectory to export (status {doc.get('status')!r}: "
                          f"{doc.get('reason', '')})")
    traj = doc["trajectory"]
    if not isinstance(traj, dict):
        raise ExportError("trajectory", "must be an object with x_m, y_m, altitude_m, slot_s")
    x, y = traj.get("x_m"), traj.get("y_m")
    if not isinstance(x, list) or not isinstance(y, list) or len(x) != len(y) or len(x) < 3:
        raise ExportError("trajectory.x_m", "x_m and y_m must be lists of the same length >= 3")
    xy = np.column_stack((np.asarray(x, float), np.asarray(y, float)))
    if not np.all(np.isfinite(xy)):
        raise ExportError("trajectory.x_m", "every coordinate must be finite")
    altitude_m, slot_s = _number(traj, "altitude_m", "trajectory"), _number(traj, "slot_s", "trajectory")
    if altitude_m <= 0 or slot_s <= 0:
        raise ExportError("trajectory.slot_s" if slot_s <= 0 else "trajectory.altitude_m", "must be > 0")
    try:
        scenario = Scenario.from_dict(doc.get("scenario") or {})
    except ScenarioError as exc:
        raise ExportError(f"scenario.{exc.key}", exc.problem) from None
    if origin is not None:
        try:
            geo = Origin(*origin)
        except (TypeError, ValueError) as exc:
            raise ExportError("--origin", str(exc)) from None
    elif isinstance(doc.get("origin"), dict):
        lat, lon, alt = (_number(doc["origin"], k, "origin") for k in ("lat_deg", "lon_deg", "alt_m"))
        try:
            geo = Origin(lat, lon, alt)
        except ValueError as exc:
            raise ExportError("origin", str(exc)) from None
    elif scenario.origin is not None:
        geo = scenario.origin
    else:
        raise ExportError("origin", "the plan has no origin: give --origin LAT LON ALT (degrees, degrees, metres AMSL)")
    kind = traj.get("interpolation", Interpolation.LINEAR.value)
    if kind not in {i.value for i in Interpolation}:
        raise ExportError("trajectory.interpolation", f"must be one of {sorted(i.value for i in Interpolation)}, got {kind!r}")
    velocities = None
    vx, vy = traj.get("vx_mps"), traj.get("vy_mps")
    if Interpolation(kind) is Interpolation.CUBIC_SPLINE and vx is not None and vy is not None:
        if not isinstance(vx, list) or not isinstance(vy, list) or len(vx) != len(x) or len(vy) != len(x):
            raise ExportError("trajectory.vx_mps", "vx_mps and vy_mps must be lists as long as x_m")
        velocities = np.column_stack((np.asarray(vx, float), np.asarray(vy, float)))
        if not np.all(np.isfinite(velocities)):
            raise ExportError("trajectory.vx_mps", "every velocity must be finite")
    return ExportPlan(xy, altitude_m, slot_s, geo, scenario, Interpolation(kind), velocities)
