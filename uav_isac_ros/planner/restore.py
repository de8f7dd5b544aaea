"""A PlanResult from a PLAN.json, proven again: a kept plan is never taken on trust.

A restarted planner node re-publishes the plan it kept on disk (``operations/plan_store.py``).
The file could be stale, partial or edited, so it is read with ``plan_json.read_plan`` and its
trajectory judged again here with the exact check of its ``PlanProblem`` (speed, detection over D,
the certificate at the published gap; with ``max_acceleration_mps2`` the spline's speed and acceleration
bounds): only a trajectory that passes becomes a ``PlanResult`` again, with the fresh certificate; anything
else is a ``PlanFileError`` (a ``ValueError``) naming the field. A spline plan's carried pose velocities
(``vx_mps``, ``vy_mps``) must be the periodic spline's through its poses: the republished plan commands the
spline (``PlanResult.commanded``), so a file whose velocities say otherwise is refused, not re-interpreted.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, exact_check
from uav_isac_ros.model.commanded import CommandedTrajectory
from uav_isac_ros.plan_json import PlanFileError, read_plan
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus

TRAJECTORY_STATUSES = (PlanStatus.CONVERGED, PlanStatus.ITERATION_LIMIT, PlanStatus.TIME_LIMIT)  # plans with a trajectory


def result_from_plan_json(plan: Mapping[str, Any]) -> PlanResult:
    """The PlanResult of a PLAN.json dict whose trajectory passes the exact check again (else ``PlanFileError``)."""
    if not isinstance(plan, Mapping):
        raise PlanFileError("PLAN.json", "not a JSON object")
    status = plan.get("status")
    if status not in TRAJECTORY_STATUSES:
        raise PlanFileError("status", f"{status!r} is not a plan with a trajectory")
    kept = read_plan(plan)
    problem = PlanProblem.from_scenario(kept.scenario)
    xy, schedule = kept.trajectory.xy_m, kept.schedule
    _check_carried_velocities(problem, kept.trajectory)
    chk = exact_check(problem.model, problem.audit, xy, tolerance=PUBLISHED_TOLERANCE, workers=problem.scenario.plan_workers)
    if not chk.ok:
        raise PlanFileError("trajectory", "fails the exact check: " + "; ".join(chk.failures()))
    res = PlanResult(status=PlanStatus(status), method=kept.method or kept.scenario.method, scenario=kept.scenario,
                     omega=problem.omega, reason=kept.reason, reference_targets_m=kept.reference_targets_m,
                     elapsed_s=kept.elapsed_s)
    res.attach_trajectory(xy, schedule, problem.model.throughput_bits_per_hz(xy, schedule, problem.users_m),
                          chk.certificate, 10.0 * np.log10(chk.min_snr))
    res.start = kept.start
    return res


VELOCITY_RTOL = 1e-9  # carried velocities against the re-derived spline's (JSON keeps doubles to 17 digits)


def _check_carried_velocities(problem: PlanProblem, trajectory) -> None:
    """A spline plan's carried velocities are the periodic spline's through its poses (module docstring)."""
    carried = trajectory.velocities_mps
    if not problem.model.spline or carried is None:
        return
    spline = CommandedTrajectory.spline(trajectory.xy_m, problem.model.slot_s).pose_velocities_mps
    gap = np.hypot(*(np.asarray(carried, float) - spline).T)
    bad = np.flatnonzero(gap > VELOCITY_RTOL * max(1.0, float(np.abs(spline).max())))
    if bad.size:
        raise PlanFileError("trajectory.vx_mps", f"pose {int(bad[0])}: the velocity is not the periodic spline's "
                            f"through the poses (off by {gap[bad[0]]:.3g} m/s)")
