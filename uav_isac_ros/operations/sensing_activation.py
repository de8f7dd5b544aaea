"""Which trajectory the sensing node answers for, judged with which model (CONTRACT section 4), without ROS.

The activation rule: with ``use_plan_parameters`` (the default) the latest valid Path becomes active
together with the planner's ``plan_parameters`` of the **same stamp**, whose ``frame_id`` it must
carry, judged with the model of those parameters (they must agree with the Path on N, period and
altitude); a Path without them yet waits. Otherwise the Path must be in the node's own ``frame_id``
and is judged with the node's own parameters, the Path's N, period and altitude winning (the keys that
differ are said). A Path that breaks the rule is dropped (the previous one stays): ``ActivationKind``.

Also here: the flown record's key (a new record when the slot grid or the frame changes) and the
sensing region of the frame in force, with its point-location indexes built at once (so the first
request after a large region arrives does not build them in the answering callback).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Mapping, Optional

import numpy as np

from uav_isac_ros.model.loop import TimedTrajectory
from uav_isac_ros.model.regions import Polygon, Region
from uav_isac_ros.model.system import Model
from uav_isac_ros.operations.sensing import plan_model, sensing_model, trajectory_mismatches
from uav_isac_ros.scenario import ScenarioError


class ParameterSource(StrEnum):
    """What the active trajectory is judged with (answers' ``parameters``)."""

    PLAN = "plan_parameters"  # the planner's, for this trajectory
    OWN = "own parameters"  # the sensing node's (``use_plan_parameters`` false)


@dataclass(frozen=True)
class Active:
    """The trajectory requests are answered for, with the model and frame it is judged with."""

    trajectory: TimedTrajectory
    model: Model
    frame_id: str
    source: ParameterSource


class ActivationKind(StrEnum):
    ACTIVE = "active"  # a new active trajectory (or a new model for it)
    UNCHANGED = "unchanged"  # the same trajectory, source and model as the active one
    WAITING = "waiting"  # no Path yet, or a Path whose plan_parameters have not arrived
    DROPPED = "dropped"  # the Path breaks the rule (frame, parameters): the previous one stays


@dataclass(frozen=True)
class Activation:
    kind: ActivationKind
    active: Optional[Active] = None  # with ACTIVE and UNCHANGED
    why: str = ""  # with DROPPED
    differs: tuple[str, ...] = ()  # own parameters: the keys the Path's values replaced


def own_model(values: Mapping[str, Any], traj: TimedTrajectory) -> Model:
    """The model of the node's own scalar values for ``traj`` (its N, period and altitude win); raises
    ``ScenarioError`` naming a bad key."""
    return sensing_model(values, traj.num_slots, traj.period_s, traj.altitude_m)


def waits_for_plan(path: Optional[TimedTrajectory], plan: Optional[tuple[int, dict]], follow_plan: bool) -> bool:
    """A Path is known whose ``plan_parameters`` have not arrived yet (none, or only older ones)."""
    return path is not None and follow_plan and (plan is None or plan[0] < path.start_ns)


def activate(path: Optional[TimedTrajectory], path_frame: str, plan: Optional[tuple[int, dict]], follow_plan: bool,
             own_values: Mapping[str, Any], own_frame: str, current: Optional[Active]) -> Activation:
    """The activation rule (module docstring). ``plan``: (stamp ns, scenario values) of the latest
    ``plan_parameters``; ``own_values``: the node's scalar scenario values (detection keys resolved)."""
    if path is None:
        return Activation(ActivationKind.WAITING)
    differs: tuple[str, ...] = ()
    try:
        if follow_plan:
            if plan is None or plan[0] != path.start_ns:
                return Activation(ActivationKind.WAITING)
            values = plan[1]
            if path_frame != values.get("frame_id", path_frame):
                raise ValueError(f"trajectory: header.frame_id is '{path_frame}', the plan's frame_id is "
                                 f"'{values.get('frame_id')}'")
            active = Active(path, plan_model(values, path.num_slots, path.period_s, path.altitude_m), path_frame,
                            ParameterSource.PLAN)
        else:
            if path_frame != own_frame:
                raise ValueError(f"trajectory: header.frame_id is '{path_frame}', expected '{own_frame}' "
                                 f"(the frame_id parameter; use_plan_parameters is false)")
            active = Active(path, own_model(own_values, path), path_frame, ParameterSource.OWN)
            differs = tuple(trajectory_mismatches(own_values, path.num_slots, path.period_s, path.altitude_m))
    except (ValueError, ScenarioError) as exc:  # ScenarioError is a ValueError
        return Activation(ActivationKind.DROPPED, why=str(exc))
    if current is not None and current.trajectory is path and current.source == active.source and \
            current.model == active.model:
        return Activation(ActivationKind.UNCHANGED, current)
    return Activation(ActivationKind.ACTIVE, active, differs=differs)


def flown_key(active: Active) -> tuple:
    """The flown record a trajectory uses: a new one for another slot grid (start, slot, N) or frame."""
    traj = active.trajectory
    return traj.start_ns, traj.slot_s, traj.num_slots, active.frame_id


def prepared(polygon: Polygon) -> Polygon:
    """``polygon`` with its point-location indexes built (they are otherwise built at its first query)."""
    polygon.contains(polygon.vertices[:1])
    return polygon


class SensingRegions:
    """The sensing regions by id with their frames, and the region in force (those of the frame in force).
    ``set`` validates nothing (the adapter did) but builds the polygon's indexes before it is used; the region in
    force changes only when its parts or its frame do, and then its audit is dropped. Thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.by_id: dict[int, tuple[str, Polygon]] = {}
        self.region: Optional[Region] = None  # the region in force
        self.frame_id = ""  # its frame
        self.audit: Any = None  # the RegionAudit of ``region`` (built by the first ~/check_region)

    def set(self, region_id: int, frame_id: str, polygon: Optional[Polygon], frame_in_force: str) -> Optional[Region]:
        """Replace region ``region_id`` (None: remove it) and refresh the region in force; returns it."""
        if polygon is not None:
            prepared(polygon)
        with self._lock:
            if polygon is None:
                self.by_id.pop(region_id, None)
            else:
                self.by_id[region_id] = (frame_id, polygon)
        return self.refresh(frame_in_force)

    def refresh(self, frame_in_force: str) -> Optional[Region]:
        """The region in force for ``frame_in_force`` (kept, with its audit, if its parts are the same)."""
        with self._lock:
            region = region_in_frame(self.by_id, frame_in_force)
            if frame_in_force != self.frame_id or region is None or self.region is None or \
                    region.parts != self.region.parts:
                self.region, self.frame_id, self.audit = region, frame_in_force, None
            return self.region

    def in_force(self) -> tuple[Optional[Region], Any]:
        """The region in force and its audit (None until built), read together."""
        with self._lock:
            return self.region, self.audit

    def keep_audit(self, region: Region, audit: Any) -> None:
        """Keep ``audit`` if ``region`` is still the one in force."""
        with self._lock:
            if self.region is region:
                self.audit = audit


def region_in_frame(regions: Mapping[int, tuple[str, Polygon]], frame_id: str) -> Optional[Region]:
    """The union of the regions (id -> (frame, polygon)) in ``frame_id``, in id order; None if there is none."""
    polys = [p for _, (f, p) in sorted(regions.items()) if f == frame_id]
    return Region(polys) if polys else None


def warm_region_indexes() -> None:
    """Build the indexes of a polygon with many edges once, so their imports (the k-d tree's SciPy) happen at
    start-up and not when the first large region arrives."""
    ang = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    prepared(Polygon(tuple(zip(np.cos(ang), np.sin(ang)))))
