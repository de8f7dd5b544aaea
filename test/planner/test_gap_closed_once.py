"""With a tracking tolerance the last relaxed pass closes its best candidates' gap in their own check, and the final
check takes that certificate (``PlanContext.check(close_gap=True)``, ``pipeline._gap_closed``): the plan's
certificate is the final check's, computed once."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import uav_isac_ros.planner.context as context_module
import uav_isac_ros.planner.pipeline as pipeline_module
from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, exact_check
from uav_isac_ros.planner import plan
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.pipeline import _gap_closed
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"


@pytest.fixture(scope="module")
def paper_2m():
    return load_scenario(PAPER).with_updates(crb_max_m2=2.5, tracking_tolerance_m=2.0)


def _counting(monkeypatch, module):
    """Record the ``tolerance`` of every ``exact_check`` the module makes."""
    calls: list = []

    def counted(*args, **kwargs):
        calls.append(kwargs.get("tolerance"))
        return exact_check(*args, **kwargs)

    monkeypatch.setattr(module, "exact_check", counted)
    return calls


@pytest.fixture(scope="module")
def planned_2m(paper_2m):
    with pytest.MonkeyPatch.context() as mp:
        iteration_checks = _counting(mp, context_module)
        final_checks = _counting(mp, pipeline_module)
        res = plan(paper_2m)
    return res, iteration_checks, final_checks


def test_the_2m_plans_final_check_is_its_last_relaxed_candidates_check(paper_2m, planned_2m):
    res, iteration_checks, final_checks = planned_2m
    assert res.feasible
    assert final_checks == []  # the final check took the certificate of the plan's own check
    assert iteration_checks.count(PUBLISHED_TOLERANCE) >= 1 and iteration_checks.count(None) >= 1
    cert = res.certificate
    assert cert.proven and cert.tolerance == PUBLISHED_TOLERANCE and cert.tracking_tolerance_m == 2.0
    assert cert.max_upper_bound_m2 <= paper_2m.crb_max_m2
    # what the final check would have computed, bit for bit
    problem = PlanProblem.from_scenario(paper_2m)
    fresh = exact_check(problem.model, problem.audit, res.xy_m, tolerance=PUBLISHED_TOLERANCE).certificate
    np.testing.assert_array_equal(fresh.per_slot_upper_bound_m2, cert.per_slot_upper_bound_m2)
    np.testing.assert_array_equal(fresh.per_slot_lower_bound_m2, cert.per_slot_lower_bound_m2)
    np.testing.assert_array_equal(fresh.per_slot_witness_positions_m, cert.per_slot_witness_positions_m)
    assert list(fresh.per_slot_status) == list(cert.per_slot_status) and fresh.cells == cert.cells


def test_only_a_passed_robust_check_with_the_gap_closed_is_a_final_check(paper_2m, planned_2m):
    res = planned_2m[0]
    problem = PlanProblem.from_scenario(paper_2m)
    model, audit = problem.model, problem.audit
    assert _gap_closed(exact_check(model, audit, res.xy_m, tolerance=PUBLISHED_TOLERANCE))
    assert not _gap_closed(exact_check(model, audit, res.xy_m))  # decide mode only: the gap is not closed
    assert not _gap_closed(exact_check(model, audit, res.xy_m, tolerance=0.01))  # a wider gap than the plan's
    eps0 = PlanProblem.from_scenario(paper_2m.with_updates(tracking_tolerance_m=0.0))
    # at eps 0 the final check also refines ``worst`` by pattern search, as its deadline allows: never taken
    assert not _gap_closed(exact_check(eps0.model, eps0.audit, res.xy_m, tolerance=PUBLISHED_TOLERANCE))


def test_close_gap_is_ignored_at_eps_0(paper_2m, planned_2m):
    ctx = PlanContext(PlanProblem.from_scenario(paper_2m.with_updates(tracking_tolerance_m=0.0)))
    chk = ctx.check(planned_2m[0].xy_m, close_gap=True)
    assert chk.ok and chk.certificate.tolerance is None


def test_a_gap_check_the_deadline_cuts_is_decided_again_without_the_gap(monkeypatch, paper_2m, planned_2m):
    calls = _counting(monkeypatch, context_module)
    ctx = PlanContext(PlanProblem.from_scenario(paper_2m.with_updates(time_limit_s=1e-3)),
                      t0=time.perf_counter() - 10.0)  # every end of this clock has passed: the certificate is cut
    chk = ctx.check(planned_2m[0].xy_m, close_gap=True)
    assert calls == [PUBLISHED_TOLERANCE, None]  # the gap check, cut, then the decision alone
    assert not chk.ok and chk.crb_undecided and chk.certificate.tolerance is None
    calls.clear()
    assert PlanContext(ctx.problem).check(planned_2m[0].xy_m, close_gap=True).ok and calls == [PUBLISHED_TOLERANCE]

