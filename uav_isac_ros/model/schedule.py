"""The user schedule for a fixed trajectory, exactly (a linear program).

With the trajectory fixed, (P1) in the shares a is the LP
``max tau  s.t.  sum_n a_{n,k}*delta*R_{n,k} >= tau, sum_k a_{n,k} = 1, a >= 0``.
``default`` (the NLP) and ``scp`` value every accepted iterate at this optimum (it can
only raise the objective); the initial loop is ranked with it.

The LP is solved by HiGHS, the build that ``scipy.optimize.linprog(method='highs')`` runs (SciPy's
own ``scipy.optimize._highspy._core``), with the model, the options and the acceptance test that
``linprog`` passes it, so the shares are bit for bit ``linprog``'s (test/model/test_schedule.py compares
them on random instances; test/planner/test_stored_plans.py on the stored plans). The extension is
loaded from its file, without the package ``scipy.optimize`` (about 0.3 s of pure-Python imports, the
largest part of a plan's start-up, for one LP). Not the PyPI ``highspy``: cvxpy needs highspy >= 1.14
while SciPy 1.17 bundles HiGHS 1.12, and with the same model and options the two versions return
another optimal vertex of a degenerate LP (rates with zeros or ties: 31 and 52 of 60 random instances
each, the value itself in 12 and 34; none of 180 smooth ones), so linprog's answer would no longer be
guaranteed. A SciPy without that module (before 1.15, or a new layout) falls back to ``linprog`` itself.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys

import numpy as np

_CORE = "scipy.optimize._highspy._core"  # SciPy's HiGHS (pybind11), what linprog(method='highs') calls
_core_cache: list = []  # [module or None], filled by the first call of _highs_core
# scipy.optimize._linprog_util._check_result: linprog's status 4 when the solution misses its constraints by more
# than sqrt(tol) * 10 with linprog's default tol 1e-9
_LINPROG_RESIDUAL_TOL = float(np.sqrt(1e-9) * 10)


def to_simplex(shares: np.ndarray) -> np.ndarray:
    """Shares clipped at 0 and each row scaled to sum 1 (solver round-off, extrapolated steps)."""
    a = np.clip(np.asarray(shares, float), 0.0, None) + 0.0  # + 0.0: no -0.0 in the output
    return a / a.sum(axis=1, keepdims=True)


def _highs_core():
    """SciPy's HiGHS extension module, loaded from its file without importing ``scipy.optimize``; None if absent.

    Already imported (``scipy.optimize`` loaded), it is taken from ``sys.modules``; else it is loaded under its
    own name and registered there, so that a later ``import scipy.optimize`` finds this one module (a pybind11
    module is initialised once per process).
    """
    if _core_cache:
        return _core_cache[0]
    module = sys.modules.get(_CORE)
    if module is None:
        spec = importlib.util.find_spec("scipy")  # a top-level name: found, not imported
        folder = os.path.join(os.path.dirname(spec.origin), "optimize", "_highspy") if spec and spec.origin else ""
        paths = [os.path.join(folder, "_core" + s) for s in importlib.machinery.EXTENSION_SUFFIXES]
        path = next((p for p in paths if os.path.isfile(p)), None)
        if path is not None:
            try:
                loader = importlib.machinery.ExtensionFileLoader(_CORE, path)
                module = importlib.util.module_from_spec(importlib.util.spec_from_file_location(_CORE, path, loader=loader))
                loader.exec_module(module)
                sys.modules.setdefault(_CORE, module)
                module = sys.modules[_CORE]
            except ImportError:
                module = None
    if module is not None and not all(hasattr(module, n) for n in ("_Highs", "HighsLp", "HighsOptions", "MatrixFormat",
                                                                 "HighsModelStatus", "HighsStatus")):
        module = None  # another layout of SciPy's wrapper: linprog decides
    _core_cache.append(module)
    return module


def schedule_lp_csc(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The constraint matrix of the schedule LP, column-wise (start, index, value), for rates ``r`` (N, K).

    Columns: a row-major (column ``n*K + k`` is a_{n,k}), then tau; rows: the K throughput rows
    ``tau - sum_n a_{n,k} r_{n,k} <= 0``, then the N rows ``sum_k a_{n,k} = 1``. The arrays are the ones
    ``linprog`` hands HiGHS for ``best_schedule_linprog``'s sparse input (``csc_array(vstack((A_ub, A_eq)))``:
    row indices ascending in each column, explicit zeros and the sign of ``-0.0`` kept); the test checks it.
    """
    n, k = r.shape
    nk = n * k
    start = np.empty(nk + 2, np.int32)
    start[:nk + 1] = np.arange(0, 2 * nk + 1, 2)
    start[nk + 1] = 2 * nk + k
    index = np.empty(2 * nk + k, np.int32)
    value = np.empty(2 * nk + k)
    index[0:2 * nk:2] = np.tile(np.arange(k), n)  # a_{n,k} in throughput row k ...
    index[1:2 * nk:2] = k + np.repeat(np.arange(n), k)  # ... and in share row n
    index[2 * nk:] = np.arange(k)  # tau in every throughput row
    value[0:2 * nk:2] = -r.ravel()
    value[1:2 * nk:2] = 1.0
    value[2 * nk:] = 1.0
    return start, index, value


def _solve_highs(core, r: np.ndarray) -> np.ndarray:
    """The LP's x (a row-major, then tau) by HiGHS, as ``scipy.optimize._linprog_highs`` sets it up."""
    n, k = r.shape
    nk = n * k
    start, index, value = schedule_lp_csc(r)
    lp = core.HighsLp()
    lp.num_col_ = nk + 1
    lp.num_row_ = k + n
    lp.a_matrix_.num_col_ = nk + 1
    lp.a_matrix_.num_row_ = k + n
    lp.a_matrix_.format_ = core.MatrixFormat.kColwise
    cost = np.zeros(nk + 1)
    cost[-1] = -1.0  # minimize -tau
    lp.col_cost_ = cost
    lp.col_lower_ = np.concatenate((np.zeros(nk), [-np.inf]))
    lp.col_upper_ = np.concatenate((np.ones(nk), [np.inf]))
    row_upper = np.concatenate((np.zeros(k), np.ones(n)))
    lp.row_lower_ = np.concatenate((np.full(k, -np.inf), np.ones(n)))
    lp.row_upper_ = row_upper
    lp.a_matrix_.start_ = start
    lp.a_matrix_.index_ = index
    lp.a_matrix_.value_ = value
    # linprog's options with its defaults (_linprog_highs: presolve True, dual simplex strategy, debug off, no output;
    # solver, tolerances, limits and edge weights None, so HiGHS's own defaults, as here)
    options = core.HighsOptions()
    options.presolve = "on"
    options.simplex_strategy = 1  # kSimplexStrategyDual
    options.highs_debug_level = 0  # kHighsDebugLevelNone
    options.log_to_console = False
    options.output_flag = False
    highs = core._Highs()
    if highs.passOptions(options) == core.HighsStatus.kError or highs.passModel(lp) == core.HighsStatus.kError:
        raise RuntimeError("schedule LP failed: HiGHS refused the options or the model")
    if highs.run() == core.HighsStatus.kError or highs.getModelStatus() != core.HighsModelStatus.kOptimal:
        raise RuntimeError(f"schedule LP failed: {highs.modelStatusToString(highs.getModelStatus())}")
    solution = highs.getSolution()
    x = np.array(solution.col_value)
    residual = row_upper - np.array(solution.row_value)  # linprog's slack (throughput rows) and con (share rows)
    tol = _LINPROG_RESIDUAL_TOL
    if (np.isnan(x).any() or np.isnan(residual).any() or (residual[:k] < -tol).any() or (np.abs(residual[k:]) > tol).any()
            or (x[:nk] < -tol).any() or (x[:nk] > 1.0 + tol).any()):
        raise RuntimeError("schedule LP failed: the solution does not satisfy the constraints within linprog's tolerance")
    return x


def best_schedule_linprog(slot_rates_bits_per_hz: np.ndarray) -> tuple[np.ndarray, float]:
    """``best_schedule`` through ``scipy.optimize.linprog(method='highs')``: the fallback and the reference."""
    import scipy.sparse as sp
    from scipy.optimize import linprog

    r = np.asarray(slot_rates_bits_per_hz, float)
    n, k = r.shape
    # variables: a (row-major n*k), tau; minimize -tau
    c = np.zeros(n * k + 1)
    c[-1] = -1.0
    # tau - sum_n a_{n,k} r_{n,k} <= 0 for each k
    rows = np.repeat(np.arange(k), n)
    cols = (np.arange(n)[None, :] * k + np.arange(k)[:, None]).ravel()
    a_ub = sp.hstack([sp.csr_matrix((-r.T.ravel(), (rows, cols)), shape=(k, n * k)), sp.csr_matrix(np.ones((k, 1)))])
    a_eq = sp.hstack([sp.kron(sp.eye(n), np.ones((1, k))), sp.csr_matrix((n, 1))])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(k), A_eq=a_eq, b_eq=np.ones(n),
                  bounds=[(0.0, 1.0)] * (n * k) + [(None, None)], method="highs")
    if res.status != 0:
        raise RuntimeError(f"schedule LP failed: {res.message}")
    a = to_simplex(res.x[:-1].reshape(n, k))
    return a, float(np.min((a * r).sum(axis=0)))


def best_schedule(slot_rates_bits_per_hz: np.ndarray) -> tuple[np.ndarray, float]:
    """Max-min schedule for per-slot rates ``delta*R`` of shape (N, K); returns (a, min U)."""
    core = _highs_core()
    if core is None:
        return best_schedule_linprog(slot_rates_bits_per_hz)
    r = np.asarray(slot_rates_bits_per_hz, float)
    if not np.isfinite(r).all():  # as linprog refuses a matrix with inf or nan
        raise ValueError("schedule LP: the slot rates must be finite")
    n, k = r.shape
    a = to_simplex(_solve_highs(core, r)[:-1].reshape(n, k))
    return a, float(np.min((a * r).sum(axis=0)))
