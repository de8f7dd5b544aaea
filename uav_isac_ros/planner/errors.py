"""How a method's iterations end early: typed exceptions the pipeline maps to a status and a reason."""
from __future__ import annotations

from uav_isac_ros.planner.status import PlanStatus, ReasonCode


class PlanTimeout(Exception):
    """The time limit was reached."""


class PlanStopped(PlanTimeout):
    """The caller's ``should_stop`` returned True (a cancelled plan)."""


class Infeasible(Exception):
    """(P1) has no feasible point that the method can find; the message is the reason (the CRB limit)."""

    code = ReasonCode.CRB_LIMIT


class SolverFailure(Exception):
    """A solver failed before any feasible trajectory was found."""

    code = ReasonCode.SOLVER_FAILURE


class PlanEnded(Exception):
    """A method ends the plan with no trajectory: ``status`` and a typed reason with its message."""

    def __init__(self, status: PlanStatus, code: ReasonCode, message: str):
        super().__init__(message)
        self.status, self.code, self.message = status, code, message
