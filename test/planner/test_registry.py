"""Methods are plug-ins of the pipeline: registered by name, found by name, the pipeline does the rest."""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.methods import METHOD_NAMES
from uav_isac_ros.methods.scp.initialization import initial_trajectory
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.planner import PlanStatus, ReasonCode, plan
from uav_isac_ros.planner.context import Outcome
from uav_isac_ros.planner.errors import PlanEnded
from uav_isac_ros.planner.registry import PlanningMethod, method_for, registered_methods
from uav_isac_ros.scenario import METHODS, Scenario


class InitialLoop(PlanningMethod, name="test-initial-loop"):
    """A minimal plug-in: the seed's initial loop at its LP shares, if the exact check passes it."""

    def run(self, ctx, warm_xy_m):
        xy = initial_trajectory(ctx)
        chk = ctx.check(xy)
        if not chk.ok:
            raise PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.CRB_LIMIT, "the initial loop fails: " + "; ".join(chk.failures()))
        ctx.accept(ctx.iterate(xy, best_schedule(ctx.slot_rates(xy))[0], optimal_schedule=False, check=chk))
        return Outcome(PlanStatus.CONVERGED)


@pytest.mark.parametrize("name", METHOD_NAMES)
def test_every_built_in_method_is_registered_under_its_name(name):
    assert method_for(name).name == name
    assert name in registered_methods()


def test_the_scenario_accepts_exactly_the_built_in_methods():
    assert METHODS == METHOD_NAMES == ("default", "scp", "paper", "taylor-adaptive", "taylor-fixed")


def test_an_unknown_method_is_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown method 'nope'.*default, scp, paper, taylor-adaptive, taylor-fixed"):
        method_for("nope")


def test_a_name_cannot_be_registered_twice():
    with pytest.raises(ValueError, match="registered twice"):
        class Again(PlanningMethod, name="test-initial-loop"):  # noqa: F841
            def run(self, ctx, warm_xy_m):
                return Outcome(PlanStatus.CONVERGED)


def test_a_plug_in_plans_through_the_pipeline_and_its_plan_is_proven(small_scenario_dict):
    res = plan(Scenario.from_dict(small_scenario_dict), method="test-initial-loop")
    assert res.status == PlanStatus.CONVERGED and res.method == "test-initial-loop"
    assert res.certificate is not None and res.certificate.proven  # the pipeline's final check ran
    assert np.all(res.certificate.per_slot_upper_bound_m2 <= small_scenario_dict["crb_max_m2"])


class Refuses(PlanningMethod, name="test-refuses"):
    """A plug-in whose solver always fails."""

    def run(self, ctx, warm_xy_m):
        raise PlanEnded(PlanStatus.FAILED, ReasonCode.SOLVER_FAILURE, "the test solver refuses every plan")


def test_a_plug_in_that_ends_the_plan_gives_its_status_and_typed_reason(small_scenario_dict):
    res = plan(Scenario.from_dict(small_scenario_dict), method="test-refuses")
    assert res.status == PlanStatus.FAILED and res.reason_code == ReasonCode.SOLVER_FAILURE and not res.feasible
    assert res.exit_code == 4 and res.reason == "the test solver refuses every plan" and res.method == "test-refuses"
