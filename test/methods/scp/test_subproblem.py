"""The convex subproblems (P2) and (P4) (``subproblem.py``).

The problems are captured by a subclass whose ``_solve`` records the
``cp.Problem`` before solving it (the core is not modified).
"""
from __future__ import annotations

import numpy as np
import pytest

from uav_isac_ros.model import crb
from uav_isac_ros.methods.scp import surrogates as sg
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.methods.scp.initialization import circle
from uav_isac_ros.methods.scp.subproblem import Subproblem, SubproblemSettings
from uav_isac_ros.scenario import model_of


class CapturingSubproblem(Subproblem):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.problems = []

    def _solve(self, prob, time_limit_s):
        self.problems.append(prob)
        return super()._solve(prob, time_limit_s)


@pytest.fixture(scope="module")
def setup(small_scenario):
    model = model_of(small_scenario)
    omega = Omega.of(small_scenario.region, model.detection_radius_m)
    sub = CapturingSubproblem(model, small_scenario.users_m, omega)
    xy_r = circle(np.zeros(2), 25.0, model.num_slots)  # inside Omega (radius 100 m), steps 15.5 m < 40 m
    targets = np.array([[0.0, 0.0], [20.0, 0.0], [0.0, -20.0], [-14.0, 14.0]])
    return model, omega, sub, xy_r, targets


def _all_rows(sub, targets):
    n = sub.model.num_slots
    return sub.rows(targets, np.tile(np.arange(n), len(targets)), np.repeat(np.arange(len(targets)), n))


def test_local_point_rows_equal_normalised_crb_minus_one_minus_margin(setup):
    """Row values at r (NUMPY ops) are Phi_r/xi - (1 - margin): <= 0 exactly when Phi_r <= (1 - margin) xi."""
    model, _, sub, xy_r, targets = setup
    rows = _all_rows(sub, targets)
    u = sub.sc.unit_m
    k = sg.crb_coeffs(sub.sc, rows, xy_r / u, sub.settings.psi_floor)
    xi = model.crb_max_m2 / u**2
    margin = sub.settings.margin
    vals = sg.crb_row_values(sg.NUMPY, sub.sc, rows, k, xy_r[:, 0] / u, xy_r[:, 1] / u, xi, xi * (1 - margin))
    phi = crb.crb_m2(model, xy_r, targets)[rows.start_slot, rows.target]
    assert vals == pytest.approx(phi / model.crb_max_m2 - (1 - margin), rel=1e-8, abs=1e-9)
    assert np.all(phi <= model.crb_max_m2 * (1 - margin))  # this local point meets the limit...
    assert np.all(vals <= 0)  # ...so it is feasible for (P2)'s CRB rows


def test_p2_is_dcp_and_its_solution_improves_the_exact_objective_and_keeps_the_crb(setup):
    model, omega, sub, xy_r, targets = setup
    k_users = sub.users.shape[0]
    a_r = np.full((model.num_slots, k_users), 1.0 / k_users)
    rows = _all_rows(sub, targets)
    sub.problems.clear()
    res = sub.solve_p2(xy_r, a_r, rows)
    (prob,) = sub.problems
    assert prob.is_dcp()
    assert res.ok, res.status
    u0 = model.throughput_bits_per_hz(xy_r, a_r, sub.users * sub.sc.unit_m).min()
    u1 = model.throughput_bits_per_hz(res.xy_m, res.schedule, sub.users * sub.sc.unit_m)
    # the surrogate is a lower bound tight at r: the solution's bound >= the local point's exact value,
    # and the exact objective >= the bound (solver tolerance 1e-6 relative)
    assert res.value >= u0 * (1 - 1e-6)
    assert u1.min() >= res.value * (1 - 1e-6)
    assert u1.min() > u0 * 1.01  # a real improvement on this case
    # the CRB rows are a convex restriction: the exact CRB of every constrained window holds
    phi = crb.crb_m2(model, res.xy_m, targets)
    assert phi.max() <= model.crb_max_m2 * (1 + 1e-6)
    assert np.all(omega.max_violation_m(res.xy_m) <= 1e-6)
    assert model.step_lengths_m(res.xy_m).max() <= model.max_step_m * (1 + 1e-6)
    assert np.allclose(res.schedule.sum(1), 1.0) and np.all(res.schedule >= 0)


def test_p2_without_windows_is_dcp_and_dpp(setup):
    model, _, sub, xy_r, _ = setup
    k_users = sub.users.shape[0]
    sub.problems.clear()
    res = sub.solve_p2(xy_r, np.full((model.num_slots, k_users), 1.0 / k_users), None)
    (prob,) = sub.problems
    assert prob.is_dcp()
    assert prob.is_dpp()  # compiled once and re-solved with new parameter values
    assert res.ok


def test_p4_is_dcp_and_does_not_increase_the_largest_row(setup):
    model, _, sub, xy_r, targets = setup
    rows = _all_rows(sub, targets)
    sub.problems.clear()
    res = sub.solve_p4(xy_r, rows)
    (prob,) = sub.problems
    assert prob.is_dcp()
    assert res.ok, res.status
    phi_r = crb.crb_m2(model, xy_r, targets).max()
    # the rows are upper bounds tight at r, so min max row <= its value at r = Phi_r/xi - (1 - margin)
    assert res.value <= phi_r / model.crb_max_m2 - 1 + 1e-6
    # each row bounds (trace - xi' det)/(xi det_r) from above, exactly evaluated at the new point
    # (the normalisation is unit-free, so it can be evaluated in metres)
    f = crb.fisher(model, res.xy_m, targets)
    xi = model.crb_max_m2
    tr, det = f.trace[rows.start_slot, rows.target], f.det[rows.start_slot, rows.target]
    det_r = crb.fisher(model, xy_r, targets).det[rows.start_slot, rows.target]
    exact_rows = (tr - xi * (1 - sub.settings.margin) * det) / (xi * det_r)
    assert exact_rows.max() <= res.value + 1e-6


def test_projection_meets_speed_and_omega_and_keeps_feasible_points(setup):
    model, omega, sub, xy_r, _ = setup
    far = circle(np.zeros(2), 300.0, model.num_slots)  # outside Omega and too fast
    p = sub.project(far)
    assert p is not None
    assert np.all(omega.max_violation_m(p) <= 1e-5)
    assert model.step_lengths_m(p).max() <= model.max_step_m * (1 + 1e-6)
    q = sub.project(xy_r)
    assert q == pytest.approx(xy_r, abs=1e-4)  # metres: already feasible (solver tolerance)


def test_subproblem_settings_floors_are_relative():
    s = SubproblemSettings()
    assert 0 < s.a_floor <= 1e-3 and 0 < s.psi_floor <= 1e-3 and 0 < s.margin < 1e-3


def test_a_clarabel_numerical_failure_is_retried_with_other_settings(monkeypatch):
    """Measured: the paper's first (P2) at a 40 m disc failed with Clarabel's defaults (the method then stopped at
    its initial loop, 89 instead of 155 bits/Hz) and solves with a larger static regularization."""
    import cvxpy as cp

    from uav_isac_ros.methods.scp.subproblem import CLARABEL_RETRIES, Subproblem

    x = cp.Variable()
    prob = cp.Problem(cp.Minimize(cp.square(x - 1.0)))
    calls = []
    real = cp.Problem.solve

    def flaky(self, *args, **kwargs):
        calls.append(dict(kwargs))
        if "static_regularization_constant" not in kwargs:
            raise cp.error.SolverError("Solver 'CLARABEL' failed.")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", flaky)
    status, _ = Subproblem._solve(None, prob, 10.0)
    assert status == "optimal" and abs(float(x.value) - 1.0) < 1e-6
    assert len(calls) == 2 and calls[1]["static_regularization_constant"] == CLARABEL_RETRIES[0]["static_regularization_constant"]
    assert all(0.0 < c["time_limit"] <= 10.0 for c in calls)


def test_a_clarabel_failure_with_every_setting_is_a_solver_error_naming_the_last(monkeypatch):
    import cvxpy as cp

    from uav_isac_ros.methods.scp.subproblem import CLARABEL_RETRIES, Subproblem

    x = cp.Variable()
    prob = cp.Problem(cp.Minimize(cp.square(x)))
    calls = []

    def broken(self, *args, **kwargs):
        calls.append(kwargs)
        raise cp.error.SolverError("Solver 'CLARABEL' failed.")

    monkeypatch.setattr(cp.Problem, "solve", broken)
    status, _ = Subproblem._solve(None, prob, None)
    assert len(calls) == 1 + len(CLARABEL_RETRIES)
    assert status.startswith("solver_error: Solver 'CLARABEL' failed.") and "equilibrate_enable" in status
