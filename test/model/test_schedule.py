"""The exact schedule LP for a fixed trajectory (``schedule.best_schedule``)."""
from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from uav_isac_ros.model.schedule import best_schedule

HSET = settings(max_examples=40, deadline=None, derandomize=True)


def _lp_value_cvxpy(r):
    n, k = r.shape
    a = cp.Variable((n, k), nonneg=True)
    tau = cp.Variable()
    prob = cp.Problem(cp.Maximize(tau), [cp.sum(a, axis=1) == 1, cp.sum(cp.multiply(a, r), axis=0) >= tau])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return float(prob.value)


@HSET
@given(r=arrays(np.float64, st.tuples(st.integers(1, 12), st.integers(1, 5)), elements=st.floats(0.0, 50.0)))
def test_best_schedule_is_the_lp_optimum(r):
    a, val = best_schedule(r)
    assert a.shape == r.shape
    assert np.all(a >= 0) and np.allclose(a.sum(1), 1.0, atol=1e-12)
    assert val == pytest.approx(np.min((a * r).sum(0)), rel=1e-12, abs=1e-12)
    # LP optimum: equal to an independent solve (Clarabel, tolerance ~1e-8 relative)
    assert val == pytest.approx(_lp_value_cvxpy(r), rel=1e-6, abs=1e-6)
    # and no random feasible schedule does better
    rng = np.random.default_rng(0)
    for _ in range(50):
        b = rng.dirichlet(np.ones(r.shape[1]) * rng.choice([0.1, 1.0, 10.0]), size=r.shape[0])
        assert np.min((b * r).sum(0)) <= val + 1e-9 * (1 + val)


def test_best_schedule_single_user_takes_every_slot():
    r = np.array([[3.0], [1.0], [2.0]])
    a, val = best_schedule(r)
    assert np.all(a == 1.0) and val == pytest.approx(6.0)


def test_best_schedule_two_users_known_optimum():
    """User 0 rates (4, 1), user 1 rates (1, 4): each takes its good slot, min throughput 4;
    with user 1 at (0, 0) the optimum splits nothing and is 0."""
    a, val = best_schedule(np.array([[4.0, 1.0], [1.0, 4.0]]))
    assert val == pytest.approx(4.0) and a == pytest.approx(np.eye(2), abs=1e-9)
    a, val = best_schedule(np.array([[2.0, 0.0], [2.0, 0.0]]))
    assert val == pytest.approx(0.0, abs=1e-12)
    # symmetric equal rates: the value is N*r/K whatever the split
    a, val = best_schedule(np.full((5, 2), 3.0))
    assert val == pytest.approx(7.5)
