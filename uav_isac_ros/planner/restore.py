"""A PlanResult from a PLAN.json, proven again: a kept plan is never taken on trust.

A restarted planner node re-publishes the plan it kept on disk (``operations/plan_store.py``).
The file could be stale, partial or edited, so the trajectory is judged again here with the exact
check (speed, detection over D, the certificate at the published gap): only a trajectory that
passes becomes a ``PlanResult`` again, with the fresh certificate; anything else is a
``ValueError`` that names what is wrong.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, exact_check, min_echo_snr
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.regions import canonical_region
from uav_isac_ros.model.system import Model
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus
from uav_isac_ros.scenario import Scenario, ScenarioError


def _array(plan: Mapping[str, Any], path: str, shape: tuple) -> np.ndarray:
    node: Any = plan
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ValueError(f"kept plan: '{path}' is missing")
        node = node[part]
    try:
        out = np.asarray(node, float)
    except (TypeError, ValueError):
        raise ValueError(f"kept plan: '{path}' is not an array of numbers") from None
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise ValueError(f"kept plan: '{path}' must be {shape} finite numbers, got shape {out.shape}")
    return out


def result_from_plan_json(plan: Mapping[str, Any]) -> PlanResult:
    """The PlanResult of a PLAN.json dict whose trajectory passes the exact check again (else ``ValueError``)."""
    if not isinstance(plan, Mapping):
        raise ValueError("kept plan: not a JSON object")
    status = plan.get("status")
    if status not in (PlanStatus.CONVERGED, PlanStatus.ITERATION_LIMIT, PlanStatus.TIME_LIMIT):
        raise ValueError(f"kept plan: 'status' {status!r} is not a plan with a trajectory")
    try:
        scenario = Scenario.from_dict(plan.get("scenario"))
    except ScenarioError as exc:
        raise ValueError(f"kept plan: 'scenario': {exc}") from None
    except (TypeError, AttributeError):
        raise ValueError("kept plan: 'scenario' is not a scenario mapping") from None
    n, k = scenario.num_slots, scenario.num_users
    xy = np.column_stack((_array(plan, "trajectory.x_m", (n,)), _array(plan, "trajectory.y_m", (n,))))
    schedule = _array(plan, "schedule", (n, k))
    if np.any(schedule < -1e-9) or np.any(np.abs(schedule.sum(axis=1) - 1.0) > 1e-6):
        raise ValueError("kept plan: 'schedule' rows must be shares that sum to 1")
    reference = np.asarray(plan.get("reference_targets_m") or np.empty((0, 2)), float).reshape(-1, 2)
    model = Model.from_scenario(scenario)
    region = canonical_region(scenario.region)
    omega = Omega.of(region, model.guaranteed_detection_radius_m)
    chk = exact_check(model, RegionAudit(region), xy, tolerance=PUBLISHED_TOLERANCE)
    if not chk.ok:
        raise ValueError("kept plan: its trajectory fails the exact check: " + "; ".join(chk.failures()))
    method = plan.get("method") if isinstance(plan.get("method"), str) else scenario.method
    elapsed = plan.get("elapsed_s")
    res = PlanResult(status=PlanStatus(status), method=method, scenario=scenario, omega=omega,
                     reason=str(plan.get("reason") or ""), reference_targets_m=reference,
                     elapsed_s=float(elapsed) if isinstance(elapsed, (int, float)) and math.isfinite(elapsed) else 0.0)
    res.attach_trajectory(xy, schedule, model.throughput_bits_per_hz(xy, schedule, scenario.users_m), chk.certificate,
                          10.0 * np.log10(min_echo_snr(model, region, xy).min()))
    res.start = str(plan.get("start") or "")
    return res
