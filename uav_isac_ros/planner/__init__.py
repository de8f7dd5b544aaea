"""The planner: one entry, ``plan(scenario)``, for every method.

``pipeline`` (the entry: Omega, the method, the final check, the result), ``registry`` (methods as
plug-ins, found by name), ``problem`` (``PlanProblem``: one scenario's model, region, Omega, audit, users
and pin, built once), ``context`` (the solve state of one plan every method shares), ``records``
(one iteration's record), ``status`` (typed status and reason), ``errors`` (how a method ends a
plan early), ``result`` (``PlanResult``; its PLAN.json is written by ``uav_isac_ros.plan_json``).
"""
from uav_isac_ros.planner.pipeline import plan
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode

__all__ = ["plan", "PlanResult", "PlanStatus", "ReasonCode"]
