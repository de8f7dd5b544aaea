"""What an export reads: a feasible PLAN.json's trajectory, scenario and origin (CONTRACT sections 2, 5).

The file is read by ``plan_json``'s readers; their ``PlanFileError`` becomes an ``ExportError`` naming the same
field, so the command's bad-input answer (exit 2) names it."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.plan_json import PlanFileError, load_document, read_origin, read_scenario, read_trajectory
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.scenario import Scenario


class ExportError(ValueError):
    """Bad export input; ``field`` names it (a PLAN.json key, from ``plan_json.PlanFileError``, or a command-line
    option)."""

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
    def problem(self) -> PlanProblem:
        """The plan's problem (model, canonical region, Omega), built once."""
        return PlanProblem.from_scenario(self.scenario)

    @property
    def omega(self) -> Omega:
        """The deployment region of the plan (Lemma 1 at d0_bar - eps): where detection of all of D holds."""
        return self.problem.omega


def load_plan(path: str | Path, origin: Optional[Sequence[float]] = None) -> ExportPlan:
    """Read a PLAN.json (``plan_json``); ``origin`` (lat, lon, alt) replaces the plan's own ``origin``."""
    try:
        doc = load_document(path)
        traj = read_trajectory(doc)
        scenario = read_scenario(doc)
        own = read_origin(doc) if origin is None else None
    except PlanFileError as exc:
        raise ExportError(exc.field, exc.problem) from None
    if origin is not None:
        try:
            geo = Origin(*origin)
        except (TypeError, ValueError) as exc:
            raise ExportError("--origin", str(exc)) from None
    elif own is not None:
        geo = own
    elif scenario.origin is not None:
        geo = scenario.origin
    else:
        raise ExportError("origin", "the plan has no origin: give --origin LAT LON ALT (degrees, degrees, metres AMSL)")
    kind = traj.interpolation or Interpolation.LINEAR
    velocities = traj.velocities_mps if kind is Interpolation.CUBIC_SPLINE else None
    return ExportPlan(traj.xy_m, traj.altitude_m, traj.slot_s, geo, scenario, kind, velocities)
