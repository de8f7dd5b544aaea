"""Typed outcomes of a plan: the status (PLAN.json ``status``), why a plan ended, and the CLI's exit code.

A caller decides on these values, never on the wording of a message (``PlanResult.reason`` is for
people; ``PlanResult.reason_code`` is for code).
"""
from __future__ import annotations

from enum import StrEnum


class PlanStatus(StrEnum):
    """PLAN.json ``status`` (CONTRACT sections 2 and 4; ``failed`` and ``cancelled`` are the project's)."""

    CONVERGED = "converged"
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    INFEASIBLE = "infeasible"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def exit_code(self) -> int:
        """The offline CLI's exit code (CONTRACT section 2: 0 planned, 3 infeasible, 4 solver failure)."""
        return EXIT_CODES[self]


EXIT_CODES = {PlanStatus.CONVERGED: 0, PlanStatus.ITERATION_LIMIT: 0, PlanStatus.TIME_LIMIT: 0,
              PlanStatus.INFEASIBLE: 3, PlanStatus.FAILED: 4, PlanStatus.CANCELLED: 4}


class ReasonCode(StrEnum):
    """Why a plan ended without a trajectory, or why the returned one is not the best found."""

    NONE = "none"  # a plan that ended on its own terms (converged, iteration or time limit with a trajectory)
    EMPTY_DEPLOYMENT_REGION = "empty_deployment_region"  # Omega is empty (detection, Lemma 1)
    SINGLE_POINT_DEPLOYMENT_REGION = "single_point_deployment_region"  # Omega is one point: the CRB cannot be met
    FIXED_START_OUTSIDE = "fixed_start_outside"  # a continuous switch's pinned first pose is outside Omega
    CRB_LIMIT = "crb_limit"  # no loop the method can find meets the CRB limit
    LOOP_CANNOT_SPREAD = "loop_cannot_spread"  # the speed limit keeps every window too small to localize (a proven bound)
    SOLVER_FAILURE = "solver_failure"  # a solver failed before any feasible trajectory
    TIME_LIMIT = "time_limit"  # the time limit came before any feasible trajectory
    NO_CHECKED_START = "no_checked_start"  # ``default``: no start gave a trajectory that passes the exact check
    FINAL_CHECK = "final_check"  # the final check refused the best iterate (and every fallback, if no trajectory)
    CANCELLED = "cancelled"  # the caller asked the plan to stop
    WORKER_DIED = "worker_died"  # the planning process died (a signal, the out-of-memory killer, an abort)
    OUT_OF_MEMORY = "out_of_memory"  # the plan ran out of the planning process's memory cap
    STOPPED_EARLY = "stopped_early"  # an iterating method stopped on something other than its tolerance
