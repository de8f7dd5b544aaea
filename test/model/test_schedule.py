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


# --- SciPy's HiGHS without scipy.optimize (issue 24, point 5): linprog's answer, bit for bit ---------------------

def _random_rates(seed: int) -> np.ndarray:
    """Rates of the shapes and kinds the planner meets: smooth, sparse (users out of reach), integer ties
    (degenerate optima, where another vertex would show), log-rates over decades and near-constant."""
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(1, 90)), int(rng.integers(1, 16))
    kind = seed % 5
    if kind == 0:
        return rng.uniform(0.0, 50.0, (n, k))
    if kind == 1:
        return rng.exponential(5.0, (n, k)) * (rng.random((n, k)) > 0.3)
    if kind == 2:
        return np.round(rng.uniform(0.0, 5.0, (n, k)))
    if kind == 3:
        return 0.5 * np.log2(1.0 + 10.0 ** rng.uniform(-2.0, 4.0, (n, k)))
    return np.full((n, k), 2.0) + (rng.random((n, k)) < 0.1)


def test_the_schedule_lp_runs_scipys_highs_without_scipy_optimize():
    """In a fresh interpreter: a schedule loads SciPy's HiGHS extension but not the package scipy.optimize
    (about 0.3 s of imports), and a later ``import scipy.optimize`` finds that same module and solves with it."""
    import subprocess
    import sys

    code = ("import sys, json, numpy as np\n"
            "from uav_isac_ros.model import schedule\n"
            "a, v = schedule.best_schedule(np.array([[4.0, 1.0], [1.0, 4.0]]))\n"
            "before = sorted(m for m in sys.modules if m.split('.')[:2] == ['scipy', 'optimize'])\n"
            "from scipy.optimize import linprog\n"
            "same = sys.modules['scipy.optimize._highspy._core'] is schedule._highs_core()\n"
            "res = linprog([1.0, 1.0], A_ub=[[-1.0, -1.0]], b_ub=[-1.0], method='highs')\n"
            "print(json.dumps({'value': v, 'before': before, 'same': same, 'linprog': res.fun}))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["value"] == pytest.approx(4.0)
    # the extension (and the submodules pybind11 registers under it), never the package or linprog's modules
    assert out["before"] and all(m.startswith("scipy.optimize._highspy._core") for m in out["before"]), out["before"]
    assert out["same"] and out["linprog"] == pytest.approx(1.0)


def test_the_lp_matrix_is_the_one_linprog_hands_highs():
    """``schedule_lp_csc`` against what linprog builds from best_schedule_linprog's input (``_linprog_highs``:
    ``csc_array(vstack((coo_array(A_ub), coo_array(A_eq))))``): the same start, index and value arrays, zeros
    and the sign of -0.0 included."""
    import scipy.sparse as sp

    from uav_isac_ros.model.schedule import schedule_lp_csc

    for seed in range(40):
        r = _random_rates(seed)
        n, k = r.shape
        rows = np.repeat(np.arange(k), n)
        cols = (np.arange(n)[None, :] * k + np.arange(k)[:, None]).ravel()
        a_ub = sp.hstack([sp.csr_matrix((-r.T.ravel(), (rows, cols)), shape=(k, n * k)), sp.csr_matrix(np.ones((k, 1)))])
        a_eq = sp.hstack([sp.kron(sp.eye(n), np.ones((1, k))), sp.csr_matrix((n, 1))])
        ref = sp.csc_array(sp.vstack((sp.coo_array(a_ub, dtype=float), sp.coo_array(a_eq, dtype=float))))
        start, index, value = schedule_lp_csc(r)
        np.testing.assert_array_equal(start, ref.indptr)
        np.testing.assert_array_equal(index, ref.indices)
        np.testing.assert_array_equal(value, ref.data)
        np.testing.assert_array_equal(np.signbit(value), np.signbit(ref.data))


def test_best_schedule_is_linprogs_bit_for_bit_on_random_instances():
    """The shares and the value equal linprog(method='highs')'s to the last bit on 150 instances; the PyPI
    highspy (HiGHS 1.16 against SciPy's 1.12) returned another optimal vertex on most of the degenerate
    ones (zeros, ties), which is why SciPy's build is loaded."""
    from uav_isac_ros.model import schedule

    assert schedule._highs_core() is not None, "SciPy's HiGHS was not found: best_schedule is linprog itself"
    for seed in range(150):
        r = _random_rates(seed)
        a, value = schedule.best_schedule(r)
        a_ref, value_ref = schedule.best_schedule_linprog(r)
        np.testing.assert_array_equal(a, a_ref, err_msg=f"seed {seed}, shape {r.shape}")
        assert value == value_ref, f"seed {seed}"


def test_without_scipys_highs_the_schedule_is_linprogs(monkeypatch):
    """A SciPy without the extension (before 1.15, another layout): ``linprog`` solves, same answer."""
    from uav_isac_ros.model import schedule

    r = _random_rates(3)
    expected = schedule.best_schedule(r)
    monkeypatch.setattr(schedule, "_core_cache", [None])
    calls = []
    real = schedule.best_schedule_linprog
    monkeypatch.setattr(schedule, "best_schedule_linprog", lambda rates: calls.append(1) or real(rates))
    a, value = schedule.best_schedule(r)
    assert calls == [1]
    np.testing.assert_array_equal(a, expected[0])
    assert value == expected[1]


def test_non_finite_rates_are_refused_as_linprog_refuses_them():
    for bad in (np.nan, np.inf):
        r = np.ones((3, 2))
        r[1, 0] = bad
        with pytest.raises(ValueError):
            best_schedule(r)
